//! The planner's parameters (every one recorded in the plan), its
//! methods, and its step-by-step report.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::interp::Interpolation;
use crate::PlanError;

/// Planning method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The method as published (see the module doc).
    Paper,
    /// The paper's analysis sizes the plan; physical priors, a lattice and
    /// greedy placement place it (the default).
    Hybrid,
    /// Hybrid analysis, measured in rounds (see [`crate::sampling::adaptive`]).
    Adaptive,
}

impl FromStr for Method {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        match s {
            "paper" => Ok(Method::Paper),
            "hybrid" => Ok(Method::Hybrid),
            "adaptive" => Ok(Method::Adaptive),
            o => Err(PlanError::InvalidArgument(format!(
                "unknown planning method {o:?}: choose paper, hybrid or adaptive"
            ))),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Paper => "paper",
            Method::Hybrid => "hybrid",
            Method::Adaptive => "adaptive",
        })
    }
}

/// The model of the ABRDF the hybrid greedy places its share on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GreedyModel {
    /// The slices' product model (SPEC §5), as before the lobe fit.
    Slices,
    /// The microfacet lobe fitted to the slices ([`crate::sampling::lobe`]).
    Lobe,
    /// Both the product model and the lobe where the lobe explains the slices
    /// ([`crate::sampling::lobe::LobeFit::explains`]), else the product model alone.
    #[default]
    Auto,
}

impl FromStr for GreedyModel {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        match s {
            "slices" => Ok(GreedyModel::Slices),
            "lobe" => Ok(GreedyModel::Lobe),
            "auto" => Ok(GreedyModel::Auto),
            o => Err(PlanError::InvalidArgument(format!(
                "unknown greedy model {o:?}: choose slices, lobe or auto"
            ))),
        }
    }
}

impl fmt::Display for GreedyModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            GreedyModel::Slices => "slices",
            GreedyModel::Lobe => "lobe",
            GreedyModel::Auto => "auto",
        })
    }
}

/// What the one-shot (hybrid) plan does where the slices' contrast does not
/// trust the product model ([`crate::sampling::priors::model_weight`] < 1);
/// with `basis`, the one-shot plan and the adaptive plan with basis rounds
/// also trim their lattice by the slice basis's share
/// ([`PlannerConfig::lattice_fraction_for`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LowContrastModel {
    /// A learned basis fitted to the slices ([`crate::sampling::slice_basis`])
    /// takes the greedy's share, as far as the product model predicts
    /// structure a lattice misses ([`crate::sampling::priors::structure_weight`]);
    /// without a basis in the configuration, as `lattice`.
    #[default]
    Basis,
    /// The lattice takes the greedy's share (as before the slice basis).
    Lattice,
}

impl FromStr for LowContrastModel {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        match s {
            "basis" => Ok(LowContrastModel::Basis),
            "lattice" => Ok(LowContrastModel::Lattice),
            o => Err(PlanError::InvalidArgument(format!(
                "unknown low-contrast model {o:?}: choose basis or lattice"
            ))),
        }
    }
}

impl fmt::Display for LowContrastModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LowContrastModel::Basis => "basis",
            LowContrastModel::Lattice => "lattice",
        })
    }
}

/// What the adaptive planner's rounds after round 0 place on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AdaptiveModel {
    /// Each round refits a learned basis to the mean luminances measured so
    /// far and places greedily on that reconstruction, beside the slices'
    /// models, each weighted by its error on the measured pairs
    /// ([`crate::sampling::measured_model`]).
    #[default]
    Basis,
    /// Round 1 on the slices' models × trust, then the disagreement of an
    /// interpolation committee (as before the basis rounds).
    Committee,
}

impl FromStr for AdaptiveModel {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        match s {
            "basis" => Ok(AdaptiveModel::Basis),
            "committee" => Ok(AdaptiveModel::Committee),
            o => Err(PlanError::InvalidArgument(format!(
                "unknown adaptive model {o:?}: choose basis or committee"
            ))),
        }
    }
}

impl fmt::Display for AdaptiveModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AdaptiveModel::Basis => "basis",
            AdaptiveModel::Committee => "committee",
        })
    }
}

/// A learned basis handed to the planner (not serialised: the plan records
/// its name and size). Its `Debug` names it instead of printing its vectors.
#[derive(Clone, PartialEq)]
pub struct SharedBasis(pub std::sync::Arc<crate::basis::Basis>);

impl fmt::Debug for SharedBasis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SharedBasis({}, k = {})", self.0.name(), self.0.k)
    }
}

/// Planner parameters (all recorded in the plan).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerConfig {
    /// Planning method.
    pub method: Method,
    /// Minimum angular distance between redundant samples (degrees).
    pub tau1_deg: f64,
    /// Minimum reflectance difference between redundant samples, on a
    /// 0–255 scale spanning the approximate ABRDF's dynamic range.
    pub tau2: f64,
    /// Trial positions per sample in the Robinson–Ren refinement (paper).
    pub refine_m: usize,
    /// Aim for about this many pairs (scales τ1 and τ2 for `paper`; the
    /// budget for `hybrid`).
    pub target_samples: Option<usize>,
    /// Interpolation the plan is placed for (hybrid) and recorded for.
    pub interpolation: Interpolation,
    /// Share of the hybrid budget (after the border and the priors) laid
    /// out as a lattice where the slices' contrast does not trust their
    /// product model ([`crate::sampling::priors::model_weight`] 0); the
    /// adaptive plan's round 0 likewise (both less where the slice basis
    /// takes a share, [`PlannerConfig::lattice_fraction_for`]).
    pub lattice_fraction: f64,
    /// The same share where the contrast fully trusts the model (model
    /// weight 1, [`PlannerConfig::lattice_fraction_at`]). 0.35 measured better than
    /// 0.5 on the materials the contrast trusts, one-shot and adaptive
    /// (docs/results/2026-12-18-trusted-lattice.md); set it to
    /// `lattice_fraction` for the planner as before.
    #[serde(default = "default_trusted_lattice_fraction")]
    pub trusted_lattice_fraction: f64,
    /// Hybrid without a scene: where the greedy gets no share, lay the
    /// lattice farthest-point first or regular, whichever interpolates the
    /// slices' product model better (`budget::choose_lattice`); `false`
    /// always lays it farthest-point first, as before 2026-12-18.
    #[serde(default = "default_lattice_choice")]
    pub lattice_choice: bool,
    /// Border samples.
    pub border: usize,
    /// Hybrid: no elevation-pair block takes more than this many times its
    /// uniform share of the budget (0 = no cap).
    pub max_block_density: f64,
    /// Hybrid without a target: the paper's count, clamped to this share of
    /// all pairs at least (below it the reconstruction degrades everywhere) …
    pub min_fraction: f64,
    /// … and at most this share (beyond it a lattice is as good).
    pub max_fraction: f64,
    /// Hybrid planning for a scene: share of the budget laid out as a
    /// lattice over the whole HU image (the rest of the BTF stays
    /// reconstructible); the rest goes where the scene looks.
    #[serde(default = "default_scene_lattice_fraction")]
    pub scene_lattice_fraction: f64,
    /// Adaptive: rounds after the first two (the seed and the trusted share).
    #[serde(default = "default_adaptive_rounds")]
    pub adaptive_rounds: usize,
    /// Hybrid (no scene): at most this share of the budget goes to the
    /// physical priors (mirror and retro-reflection neighbourhoods sized
    /// from the slices, [`crate::sampling::priors`]); 0 turns them off.
    #[serde(default = "default_prior_share")]
    pub prior_share: f64,
    /// Adaptive: round 0 is the plan of the planner's own budget (the
    /// paper count within [min_fraction, max_fraction]) rather than of
    /// `target_samples`, which is then only the cap of the later rounds: a
    /// quality target stops measuring early, so the seed must not spend
    /// most of the cap at once.
    #[serde(default)]
    pub seed_at_own_budget: bool,
    /// Hybrid (no scene): the model the greedy places on.
    #[serde(default)]
    pub greedy_model: GreedyModel,
    /// Adaptive: what the rounds after round 0 place on.
    #[serde(default)]
    pub adaptive_model: AdaptiveModel,
    /// Hybrid (no scene): what takes the greedy's share where the slices'
    /// contrast does not trust the product model; adaptive with basis
    /// rounds: whether the slice basis trims round 0's lattice.
    #[serde(default)]
    pub low_contrast_model: LowContrastModel,
    /// The learned basis of the planner's models: refitted each round with
    /// [`AdaptiveModel::Basis`], and fitted to the slices by the one-shot plan
    /// with [`LowContrastModel::Basis`] (`btfio::measured::planner_config`
    /// gives the built-in one where a plan needs it).
    #[serde(skip)]
    pub adaptive_basis: Option<SharedBasis>,
}

fn default_trusted_lattice_fraction() -> f64 {
    0.35
}

fn default_lattice_choice() -> bool {
    true
}

impl PlannerConfig {
    /// The lattice fraction at a [`crate::sampling::priors::model_weight`]:
    /// `trusted_lattice_fraction` where the contrast fully trusts the
    /// product model (weight 1), else `lattice_fraction`. Not linear
    /// between: on a deep-relief material the contrast half-trusts (weight
    /// 0.63) a smaller lattice share lost 0.02–0.17 dB one-shot and
    /// 0.12–0.22 dB adaptive (docs/results/2026-12-18-trusted-lattice.md).
    pub fn lattice_fraction_at(&self, model_weight: f64) -> f64 {
        if model_weight >= 1.0 {
            self.trusted_lattice_fraction
        } else {
            self.lattice_fraction
        }
    }

    /// The lattice fraction of the one-shot plan and of the adaptive seed
    /// (round 0): from [`Self::lattice_fraction_at`] towards the trusted one
    /// as far as the basis fitted to the slices takes the greedy's share
    /// (`basis_share`, 0–1: it predicts the slice directions it did not see
    /// better than a lattice interpolates, and shows structure a lattice
    /// misses). The lattice hedges against the model the greedy places on;
    /// a basis that predicts what the slices withheld is a model the slices
    /// trust, as the product model is at weight 1. Adaptive since
    /// 2026-12-18 (afternoon); the one-shot plan since the default
    /// reconstruction became `auto` (evening), under which the two weaves'
    /// one-shot plans gained 0.10–0.38 dB (under cubic-local −0.06 to
    /// +0.24 dB; docs/results/2026-12-18-auto-default.md, lobe-extent.md §2).
    pub fn lattice_fraction_for(&self, model_weight: f64, basis_share: f64) -> f64 {
        let own = self.lattice_fraction_at(model_weight);
        let w = if basis_share.is_finite() {
            basis_share.clamp(0.0, 1.0)
        } else {
            0.0
        };
        own + (self.trusted_lattice_fraction.min(own) - own) * w
    }
}

fn default_prior_share() -> f64 {
    0.6
}

/// Adaptive rounds after round 1 by default: 4 (with the basis model, 10
/// rounds measured 87.0 % of the ceiling's gain against 86.2 % with 4, in
/// up to 2.9 s of planning against 1.0 s; docs/results/2026-12-17-basis-rounds.md).
pub const DEFAULT_ADAPTIVE_ROUNDS: usize = 4;

fn default_adaptive_rounds() -> usize {
    DEFAULT_ADAPTIVE_ROUNDS
}

fn default_scene_lattice_fraction() -> f64 {
    0.25
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            method: Method::Hybrid,
            tau1_deg: 15.0,
            tau2: 5.0,
            refine_m: 10,
            target_samples: None,
            interpolation: Interpolation::CUBIC,
            lattice_fraction: 0.5,
            trusted_lattice_fraction: default_trusted_lattice_fraction(),
            lattice_choice: default_lattice_choice(),
            border: 40,
            max_block_density: 1.5,
            min_fraction: 0.12,
            max_fraction: 0.30,
            scene_lattice_fraction: default_scene_lattice_fraction(),
            adaptive_rounds: default_adaptive_rounds(),
            prior_share: default_prior_share(),
            seed_at_own_budget: false,
            greedy_model: GreedyModel::default(),
            adaptive_model: AdaptiveModel::default(),
            low_contrast_model: LowContrastModel::default(),
            adaptive_basis: None,
        }
    }
}

/// What the planner did, step by step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlanReport {
    /// (step, seconds).
    pub timings: Vec<(String, f64)>,
    /// Candidates from the slice extrema.
    pub candidates: usize,
    /// Candidates left after the τ1/τ2 filter.
    pub after_filter: usize,
    /// Factor applied to τ1 and τ2 (1 unless `paper` searched for a target count).
    pub threshold_scale: f64,
    /// (θ of ring, diagonal-peak FWHM in degrees, narrow): the specular
    /// detection's widths, interpolated in θ between the two slices.
    pub ring_peaks: Vec<(f64, f64, bool)>,
    /// Per ring, the prior's reading of its peak
    /// ([`super::priors::ring_evidence`]): site, prominence and the lobe's
    /// half-width in view-index steps; the prior is laid only where the peak
    /// stands out ([`super::priors::MIN_PROMINENCE`]) and is at most
    /// [`super::priors::MAX_PEAK_HALF_WIDTH_IDX`] wide.
    pub ring_evidence: Vec<super::priors::RingEvidence>,
    /// Robinson–Ren refinement (paper only): (error before, error after, samples moved).
    pub refinement: Option<(f64, f64, usize)>,
    /// Pairs in the plan.
    pub pairs: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lattice_follows_the_slice_basis_share() {
        let cfg = PlannerConfig::default();
        assert_eq!(cfg.lattice_fraction_for(0.0, 0.0), 0.5);
        assert_eq!(cfg.lattice_fraction_for(1.0, 0.0), 0.35);
        assert!((cfg.lattice_fraction_for(0.0, 1.0) - 0.35).abs() < 1e-12);
        assert!((cfg.lattice_fraction_for(0.1, 0.82) - (0.5 - 0.15 * 0.82)).abs() < 1e-12);
        assert_eq!(cfg.lattice_fraction_for(0.0, f64::NAN), 0.5);
        // A trusted fraction above the lattice fraction never widens the lattice.
        let wide = PlannerConfig {
            trusted_lattice_fraction: 0.7,
            ..cfg
        };
        assert_eq!(wide.lattice_fraction_for(0.0, 1.0), 0.5);
    }

    #[test]
    fn the_trusted_lattice_fraction_applies_only_where_the_contrast_fully_trusts_the_model() {
        let cfg = PlannerConfig::default();
        assert_eq!(cfg.lattice_fraction_at(1.0), 0.35);
        assert_eq!(cfg.lattice_fraction_at(0.999), 0.5);
        assert_eq!(cfg.lattice_fraction_at(0.0), 0.5);
        // Set to the untrusted share, the planner is the one before.
        let before = PlannerConfig {
            trusted_lattice_fraction: 0.5,
            ..PlannerConfig::default()
        };
        assert_eq!(before.lattice_fraction_at(1.0), 0.5);
    }
}
