//! A job as submitted: what to reconstruct, with what, to where.

use serde::{Deserialize, Serialize};

use btfstore::manifest::Settings;
use proto::pb;

/// When `auto` weighs the basis reconstructions (the CLI's `--auto-basis`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AutoBasisRule {
    /// On plans placed for the material ([`planner::estimate::is_material_plan`]).
    #[default]
    MaterialPlans,
    /// On every plan.
    Always,
    /// Never.
    Never,
}

impl AutoBasisRule {
    /// Whether the basis reconstructions are candidates for this plan.
    pub fn offers(self, plan: &planner::SamplingPlan) -> bool {
        match self {
            Self::MaterialPlans => planner::estimate::is_material_plan(plan),
            Self::Always => true,
            Self::Never => false,
        }
    }
}

impl std::str::FromStr for AutoBasisRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "" | "material-plans" => Ok(Self::MaterialPlans),
            "always" => Ok(Self::Always),
            "never" => Ok(Self::Never),
            o => Err(format!("auto_basis {o:?} is not one of material-plans, always, never")),
        }
    }
}

/// Attempts per tile when a submission gives none.
pub const DEFAULT_MAX_ATTEMPTS: u32 = 3;
/// The most attempts per tile a submission may ask for.
pub const MAX_ATTEMPTS_LIMIT: u32 = 20;

/// A validated job submission, as recorded in the state store
/// (`jobs/<id>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    /// The job's id (chosen by the caller, or generated).
    pub job_id: String,
    /// The measured images: a BTF archive on the coordinator's file system, or
    /// an object-store URL of one.
    pub input: String,
    /// Inline plan JSON; empty means: plan at ingest.
    #[serde(default)]
    pub plan_json: String,
    /// A slice archive to plan from; empty means: slices cut out of the input.
    #[serde(default)]
    pub slices: String,
    /// The planning method: `hybrid`, `paper`, `adaptive`, `uniform` or `all`.
    pub planner: String,
    /// About how many pairs to plan; `None`: the planner's default.
    #[serde(default)]
    pub target_samples: Option<usize>,
    /// Where the output goes (a folder or an object-store URL).
    pub output: String,
    /// Tile edge in pixels; 0: [`btfstore::default_tile_edge`] for the
    /// input's layout, chosen at ingest.
    pub tile_size: usize,
    /// The reconstruction settings, defaults filled in.
    pub settings: Settings,
    /// Choose the interpolation at ingest from the planned images
    /// (`--interpolation auto`); `settings.interpolation` is then replaced.
    #[serde(default)]
    pub auto_interpolation: bool,
    /// With `auto_interpolation`: when the basis reconstructions are weighed
    /// (`material-plans`, `always`, `never`).
    #[serde(default)]
    pub auto_basis: AutoBasisRule,
    /// No error estimate at ingest (`SubmitJobRequest.skip_estimate`).
    #[serde(default)]
    pub skip_estimate: bool,
    /// Attempts per tile before the job fails.
    pub max_attempts: u32,
    /// Replace an earlier job's output (see `SubmitJobRequest.overwrite`).
    #[serde(default)]
    pub overwrite: bool,
    /// When the job was submitted (ms since the Unix epoch; 0 for records
    /// of older versions): a restarted coordinator lists jobs in this order.
    #[serde(default)]
    pub submitted_unix_ms: u64,
}

/// Now, in ms since the Unix epoch (0 if the clock is before it).
pub fn unix_ms_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// A refused submission, with the reason.
#[derive(Debug, thiserror::Error)]
#[error("invalid job: {0}")]
pub struct SpecError(pub String);

fn check_setting(value: &str, default: &str, allowed: &[&str], what: &str) -> Result<String, SpecError> {
    let v = if value.is_empty() { default } else { value };
    if allowed.contains(&v) {
        Ok(v.to_string())
    } else {
        Err(SpecError(format!("{what} {v:?} is not one of {allowed:?}")))
    }
}

/// Validates reconstruction settings from a submission, filling defaults
/// (`btfstore::wire`). The basis copy in the run folder is made at ingest,
/// never named by a client: a submitted key or hash is dropped.
pub fn settings_from_wire(s: Option<&pb::ReconstructionSettings>) -> Result<Settings, SpecError> {
    let mut settings = btfstore::wire::from_wire(s).map_err(|e| SpecError(e.to_string()))?;
    if let Some(b) = &mut settings.basis {
        b.key.clear();
        b.blake3.clear();
    }
    Ok(settings)
}

/// The message a tile task carries.
pub fn settings_to_wire(s: &Settings) -> pb::ReconstructionSettings {
    btfstore::wire::to_wire(s)
}

impl JobSpec {
    /// Whether `other` asks for the same job: every field but the
    /// submission time (a resubmit of the same job is idempotent).
    pub fn same_job(&self, other: &JobSpec) -> bool {
        let mut a = self.clone();
        a.submitted_unix_ms = other.submitted_unix_ms;
        a == *other
    }

    /// Validates a submission and fills its defaults; `generated_id` is the id
    /// when the request names none.
    pub fn from_request(req: pb::SubmitJobRequest, generated_id: String) -> Result<Self, SpecError> {
        let job_id = if req.job_id.is_empty() {
            generated_id
        } else {
            req.job_id
        };
        btfstore::keys::validate_job_id(&job_id).map_err(|e| SpecError(e.to_string()))?;
        if req.input.trim().is_empty() {
            return Err(SpecError("no input archive".into()));
        }
        if req.output.trim().is_empty() {
            return Err(SpecError("no output location".into()));
        }
        // 0: chosen at ingest for the layout (btfstore::default_tile_edge).
        let tile_size = req.tile_size as usize;
        if tile_size > btfstore::MAX_TILE_EDGE {
            return Err(SpecError(format!(
                "tile size {tile_size} over the limit of {}",
                btfstore::MAX_TILE_EDGE
            )));
        }
        let max_attempts = if req.max_attempts == 0 {
            DEFAULT_MAX_ATTEMPTS
        } else {
            req.max_attempts
        };
        if max_attempts > MAX_ATTEMPTS_LIMIT {
            return Err(SpecError(format!(
                "max_attempts {max_attempts} over {MAX_ATTEMPTS_LIMIT}"
            )));
        }
        let planner = check_setting(
            &req.planner,
            "hybrid",
            &["hybrid", "paper", "adaptive", "uniform", "all"],
            "planner",
        )?;
        if !req.plan_json.is_empty() {
            planner::SamplingPlan::from_json(&req.plan_json).map_err(|e| SpecError(format!("plan: {e}")))?;
        }
        Ok(Self {
            job_id,
            input: req.input,
            plan_json: req.plan_json,
            slices: req.slices,
            planner,
            target_samples: (req.target_samples > 0).then_some(req.target_samples as usize),
            output: req.output,
            tile_size,
            settings: settings_from_wire(req.settings.as_ref())?,
            auto_interpolation: req.auto_interpolation,
            auto_basis: req.auto_basis.parse().map_err(SpecError)?,
            skip_estimate: req.skip_estimate,
            max_attempts,
            overwrite: req.overwrite,
            submitted_unix_ms: unix_ms_now(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req() -> pb::SubmitJobRequest {
        pb::SubmitJobRequest {
            input: "in.zip".into(),
            output: "/tmp/out".into(),
            ..Default::default()
        }
    }

    #[test]
    fn a_resubmit_is_the_same_job_whatever_its_time() {
        let a = JobSpec::from_request(req(), "job-1".into()).unwrap();
        let mut b = a.clone();
        b.submitted_unix_ms += 5000;
        assert!(a.same_job(&b) && a != b);
        b.tile_size += 1;
        assert!(!a.same_job(&b));
    }

    #[test]
    fn defaults_and_refusals() {
        let s = JobSpec::from_request(req(), "job-1".into()).unwrap();
        assert_eq!(
            (s.tile_size, s.max_attempts, s.planner.as_str()),
            (0, 3, "hybrid"),
            "tile 0: chosen at ingest for the layout"
        );
        assert_eq!(s.settings, Settings::default());
        for bad in [
            pb::SubmitJobRequest {
                job_id: "../x".into(),
                ..req()
            },
            pb::SubmitJobRequest {
                tile_size: 100_000,
                ..req()
            },
            pb::SubmitJobRequest {
                plan_json: "{".into(),
                ..req()
            },
            pb::SubmitJobRequest {
                settings: Some(pb::ReconstructionSettings {
                    interpolation: 42,
                    ..Default::default()
                }),
                ..req()
            },
            pb::SubmitJobRequest {
                input: String::new(),
                ..req()
            },
        ] {
            assert!(JobSpec::from_request(bad, "j".into()).is_err());
        }
    }
}
