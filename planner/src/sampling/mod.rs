//! The planner: from measured slices to a material-dependent sparse
//! sampling plan (SPEC §4–6).
//!
//! Two methods, both from the same slices and approximate ABRDF:
//! * `paper` — the method as published: candidates from slice extrema,
//!   contrast-modulated τ1/τ2 filtering, union and snap to HU, 40 border
//!   samples, Robinson–Ren refinement, specular pre-interpolation flag.
//! * `hybrid` (default) — the paper's analysis decides *how many* samples
//!   the material needs (the filtered candidate count) and which rings have
//!   sharp highlights; placement then departs from the paper where SPEC §11
//!   measured it falls short: physical priors sized from the slices
//!   ([`priors`]: mirror / retro-reflection lines with their HU index-grid
//!   neighbours), a farthest-point lattice over half of the rest (coverage
//!   where the product model is wrong), and the remainder placed greedily
//!   where the approximate ABRDF is reconstructed worst, with the
//!   interpolation that will be used — as far as the slices' contrast says
//!   the model carries anything ([`priors::model_weight`]; else lattice).

pub mod adaptive;
pub mod approx;
pub mod candidates;
pub mod greedy;
pub mod priors;
pub mod refine;
pub mod scene;
pub mod slices;
pub mod specular;

use std::collections::BTreeSet;
use std::fmt;
use std::str::FromStr;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::interp::Interpolation;
use crate::layout::{Direction, Layout};
use crate::plan::{border_samples, LayoutSpec, SamplingPlan, PLANNER_VERSION};
use crate::PlanError;
use approx::{approximate, contrast_at, slices_at, ApproxAbrdf};
pub use scene::SceneWeights;
pub use slices::SliceSet;

/// Planning method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Paper,
    Hybrid,
    /// Hybrid analysis, measured in rounds (see [`adaptive`]).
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

/// Planner parameters (all recorded in the plan).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerConfig {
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
    /// Share of the hybrid budget laid out as a regular lattice.
    pub lattice_fraction: f64,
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
    /// from the slices, [`priors`]); 0 turns them off.
    #[serde(default = "default_prior_share")]
    pub prior_share: f64,
}

fn default_prior_share() -> f64 {
    0.6
}

fn default_adaptive_rounds() -> usize {
    10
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
            border: 40,
            max_block_density: 1.5,
            min_fraction: 0.12,
            max_fraction: 0.30,
            scene_lattice_fraction: default_scene_lattice_fraction(),
            adaptive_rounds: default_adaptive_rounds(),
            prior_share: default_prior_share(),
        }
    }
}

/// What the planner did, step by step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlanReport {
    /// (step, seconds).
    pub timings: Vec<(String, f64)>,
    pub candidates: usize,
    pub after_filter: usize,
    pub threshold_scale: f64,
    /// (θ of ring, diagonal-peak FWHM in degrees, narrow).
    pub ring_peaks: Vec<(f64, f64, bool)>,
    pub refinement: Option<(f64, f64, usize)>,
    pub pairs: usize,
}

/// Threshold modulation by contrast: `m = clamp(sqrt(c_max / c), 1, 4)`.
/// The highest-contrast elevation pair keeps τ1, τ2; lower contrast widens
/// both (fewer samples), up to 4× at a quarter... sixteenth of the contrast.
pub fn contrast_modulation(contrast: f64, max_contrast: f64) -> f64 {
    if max_contrast <= 0.0 {
        return 4.0;
    }
    (max_contrast / contrast.max(max_contrast * 1e-12))
        .sqrt()
        .clamp(1.0, 4.0)
}

struct Candidate {
    /// AU light and view indices.
    au: (usize, usize),
    value: f64,
    /// Modulation of the thresholds at its elevation pair.
    modulation: f64,
}

fn au_direction(grid_thetas: &[f64], n_az: usize, au: usize) -> Direction {
    Direction::new(grid_thetas[au / n_az], 360.0 * (au % n_az) as f64 / n_az as f64)
}

/// Steps 4 (candidates) of the paper for every elevation-pair block.
fn all_candidates(slices: &SliceSet, approx: &ApproxAbrdf) -> Vec<Candidate> {
    let grid = &approx.grid;
    let nr = grid.thetas.len();
    let n = grid.len();
    let contrasts: Vec<f64> = (0..nr * nr)
        .map(|i| contrast_at(slices, grid.thetas[i / nr], grid.thetas[i % nr]))
        .collect();
    let cmax = contrasts.iter().fold(0.0f64, |a, &b| a.max(b));
    let mut out = Vec::new();
    for r in 0..nr {
        for q in 0..nr {
            let (a, d) = slices_at(slices, grid.thetas[r], grid.thetas[q]);
            let ca = candidates::profile_candidates_or_even(&a);
            let cd = candidates::profile_candidates_or_even(&d);
            let m = contrast_modulation(contrasts[r * nr + q], cmax);
            for (ia, ib) in candidates::block_candidates(&ca, &cd) {
                let au = (r * grid.n_az + ia, q * grid.n_az + ib);
                out.push(Candidate {
                    au,
                    value: approx.au.values[au.0 * n + au.1],
                    modulation: m,
                });
            }
        }
    }
    // Strongest reflectance first, then index order: deterministic.
    out.sort_by(|x, y| y.value.total_cmp(&x.value).then(x.au.cmp(&y.au)));
    out
}

/// Step 5: sequential τ1/τ2 filtering with thresholds scaled by `scale`.
fn filter(cands: &[Candidate], approx: &ApproxAbrdf, cfg: &PlannerConfig, scale: f64) -> Vec<(usize, usize)> {
    let grid = &approx.grid;
    let display = display_scale(&approx.au.values);
    let units: Vec<[f64; 3]> = (0..grid.len())
        .map(|i| au_direction(&grid.thetas, grid.n_az, i).unit_vector())
        .collect();
    // Angles between all AU directions, once (the filter asks O(candidates²) times).
    let na = grid.len();
    let table: Vec<f64> = (0..na * na)
        .map(|k| {
            let (u, v) = (units[k / na], units[k % na]);
            crate::vec3::dot(u, v).clamp(-1.0, 1.0).acos().to_degrees()
        })
        .collect();
    let angle = |a: usize, b: usize| table[a * na + b];
    let mut selected: Vec<&Candidate> = Vec::new();
    for c in cands {
        let (t1, t2) = (cfg.tau1_deg * scale * c.modulation, cfg.tau2 * scale * c.modulation);
        let redundant = selected.iter().any(|s| {
            let dist = angle(c.au.0, s.au.0).max(angle(c.au.1, s.au.1));
            dist < t1 && (display(c.value) - display(s.value)).abs() < t2
        });
        if !redundant {
            selected.push(c);
        }
    }
    selected.iter().map(|c| c.au).collect()
}

/// The 0–255 scale τ2 is measured on, as in the paper's 8-bit images:
/// values exposed by the display rule ([`crate::color::display_exposure`]:
/// the 99.5th percentile of the positive values maps to 0.92, the shared
/// data's rule), clipped to [0, 1] and sRGB-encoded, × 255. HDR and 8-bit
/// data are thereby treated alike, relative to the material's range.
pub fn display_scale(values: &[f64]) -> impl Fn(f64) -> f64 {
    let exposure = crate::color::display_exposure(values.iter().copied());
    move |x: f64| 255.0 * crate::color::srgb_encode((x * exposure).clamp(0.0, 1.0))
}

/// Step 6: snap AU pairs to HU, de-duplicate, add the border.
fn snap_union(au_pairs: &[(usize, usize)], approx: &ApproxAbrdf, n: usize, border: &[[usize; 2]]) -> Vec<[usize; 2]> {
    let mut set: BTreeSet<[usize; 2]> = border.iter().copied().collect();
    for &(a, b) in au_pairs {
        set.insert([approx.grid.snap_to_hu(a), approx.grid.snap_to_hu(b)]);
    }
    debug_assert!(set.iter().all(|p| p[0] < n && p[1] < n));
    set.into_iter().collect()
}

/// Capacities of the elevation-pair blocks of the HU image: at most
/// `density` × the budget's uniform share of each block (its area share).
pub(crate) fn block_caps(layout: &Layout, budget: usize, density: f64) -> Option<greedy::RegionCaps> {
    let rings = layout.rings.as_ref()?;
    if !density.is_finite() || density <= 0.0 {
        return None;
    }
    let n = layout.len();
    let ring_of: Vec<usize> = (0..n)
        .map(|i| {
            rings
                .iter()
                .position(|r| r.indices().contains(&i))
                .expect("rings cover the layout")
        })
        .collect();
    let nr = rings.len();
    let region: Vec<usize> = (0..n * n).map(|t| ring_of[t / n] * nr + ring_of[t % n]).collect();
    let cap = (0..nr * nr)
        .map(|b| {
            let area = (rings[b / nr].len * rings[b % nr].len) as f64;
            ((density * budget as f64 * area / (n * n) as f64).ceil() as usize).max(1)
        })
        .collect();
    Some(greedy::RegionCaps { region, cap })
}

/// A regular k×k lattice on the HU image with about `count` points.
pub fn lattice(n: usize, count: usize) -> Vec<[usize; 2]> {
    let k = ((count as f64).sqrt().round() as usize).clamp(2, n);
    let axis = crate::plan::lattice_axis(n, k);
    let mut out: Vec<[usize; 2]> = axis.iter().flat_map(|&l| axis.iter().map(move |&v| [l, v])).collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The hybrid budget: the target, or the paper's count clamped to
/// [min_fraction, max_fraction] of all pairs.
pub(crate) fn hybrid_budget(cfg: &PlannerConfig, paper_count: usize, n: usize, border: usize) -> usize {
    let all = (n * n) as f64;
    cfg.target_samples
        .unwrap_or_else(|| {
            let lo = (cfg.min_fraction * all).ceil() as usize;
            let hi = ((cfg.max_fraction * all).floor() as usize).max(lo);
            paper_count.clamp(lo, hi)
        })
        .clamp(border.max(3), n * n)
}

/// The hybrid seed, and the priors it took (none with a scene).
///
/// * Without a scene: border, the physical priors ([`priors`]: mirror and
///   retro-reflection neighbourhoods sized from the slices, at most
///   `prior_share` of the budget), then a lattice over a `lattice_share`
///   of what is left, laid farthest-point first around what is
///   already there (so the coverage stays even next to a dense prior).
/// * With a scene (unchanged from before the priors): border, the 3×3
///   specular neighbourhoods of the narrow rings where the scene looks
///   (when they fit in half the budget; else the specular pairs alone),
///   then a lattice up to `scene_lattice_fraction` of the budget.
#[allow(clippy::too_many_arguments)] // the seed is the hybrid analysis so far: each input is one of its results
pub(crate) fn hybrid_seed(
    layout: &Layout,
    cfg: &PlannerConfig,
    budget: usize,
    mandatory: &BTreeSet<[usize; 2]>,
    slices: &SliceSet,
    narrow: &[usize],
    scene: Option<&SceneWeights>,
    lattice_share: f64,
) -> (Vec<[usize; 2]>, Option<priors::SeedPriors>) {
    let n = layout.len();
    let mut seed: BTreeSet<[usize; 2]> = mandatory.clone();
    let Some(s) = scene else {
        let taken = priors::seed_priors(layout, slices, cfg.prior_share, budget, &mut seed);
        let rest = budget.saturating_sub(seed.len());
        let lattice_count = (rest as f64 * lattice_share.clamp(0.0, 1.0)).round() as usize;
        let seed = crate::plan::farthest_fill(n, seed, lattice_count, |_| true);
        return (
            seed.into_iter().take(budget.max(mandatory.len())).collect(),
            Some(taken),
        );
    };
    let mut hood = specular::specular_neighbourhoods(layout, narrow);
    hood.retain(|&p| s.uses(p));
    if hood.len() + seed.len() <= budget / 2 {
        seed.extend(hood);
    } else {
        // Too many to afford the neighbourhoods: the specular pairs alone.
        let lines = specular::specular_lines(layout);
        seed.extend(narrow.iter().flat_map(|&r| lines[r].iter().map(|&(l, v)| [l, v])));
    }
    let lattice_count = ((budget as f64 * cfg.scene_lattice_fraction) as usize).saturating_sub(seed.len());
    if lattice_count > 0 {
        seed.extend(lattice(n, lattice_count));
    }
    (seed.into_iter().take(budget.max(mandatory.len())).collect(), None)
}

/// Plans from measured (or cut) slices, for any use of the BTF.
pub fn plan_from_slices(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
) -> Result<(SamplingPlan, PlanReport), PlanError> {
    plan_for_scene(slices, layout, cfg, None)
}

/// Plans from slices for the configurations a scene uses (`None`: all
/// alike). With a scene the hybrid placement changes in three ways, each
/// measured (docs/results/2026-12-14-scene-planning.md): the lattice is
/// `scene_lattice_fraction` of the budget; specular neighbourhoods are
/// forced only where the scene looks; the greedy error is weighted by the
/// scene's use and measured on the display scale (the scene is looked at,
/// so an error counts as it is seen), without block caps (the scene's use
/// is itself uneven). The paper's method has no notion of a scene.
pub fn plan_for_scene(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    scene: Option<&SceneWeights>,
) -> Result<(SamplingPlan, PlanReport), PlanError> {
    if cfg.method == Method::Adaptive {
        return Err(PlanError::InvalidArgument(
            "adaptive planning measures in rounds: call plan_adaptive with the measurements \
             (btf plan --strategy adaptive)"
                .into(),
        ));
    }
    plan_steps(slices, layout, cfg, scene)
}

/// The planner's steps for every method; for `Adaptive` they stop at the
/// hybrid seed (round 0), and [`adaptive`] takes over from there.
pub(crate) fn plan_steps(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    scene: Option<&SceneWeights>,
) -> Result<(SamplingPlan, PlanReport), PlanError> {
    let n = layout.len();
    if let Some(s) = scene {
        if cfg.method == Method::Paper {
            return Err(PlanError::InvalidArgument(format!(
                "the paper's method plans for the whole hemisphere; planning for scene {:?} needs the hybrid method",
                s.name
            )));
        }
        if s.n != n {
            return Err(PlanError::InvalidArgument(format!(
                "scene {:?} is for {} directions, the layout has {n}",
                s.name, s.n
            )));
        }
        if !(0.0..=1.0).contains(&cfg.scene_lattice_fraction) {
            return Err(PlanError::InvalidArgument(
                "the scene lattice fraction must lie in [0, 1]".into(),
            ));
        }
    }
    let mut report = PlanReport::default();
    let mut clock = Instant::now();
    let mut lap = |report: &mut PlanReport, name: &str| {
        report.timings.push((name.to_string(), clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };
    slices::check_slice_rings(layout)?;
    let approx = approximate(slices, layout)?;
    lap(&mut report, "slice interpolation + product model");
    let cands = all_candidates(slices, &approx);
    report.candidates = cands.len();
    lap(&mut report, "candidates");
    let border = border_samples(n, n, cfg.border);
    let mandatory: BTreeSet<[usize; 2]> = border.iter().copied().collect();

    // Threshold scale: 1, or searched so that the paper's plan has about the target count.
    let count_at = |scale: f64| snap_union(&filter(&cands, &approx, cfg, scale), &approx, n, &border).len();
    let mut scale = 1.0;
    if let (Method::Paper, Some(target)) = (cfg.method, cfg.target_samples) {
        let (mut lo, mut hi) = (1.0f64 / 64.0, 64.0f64);
        let mut best = (count_at(1.0).abs_diff(target), 1.0);
        for _ in 0..30 {
            let mid = (lo * hi).sqrt();
            let c = count_at(mid);
            if c.abs_diff(target) < best.0 {
                best = (c.abs_diff(target), mid);
            }
            if c > target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        scale = best.1;
    }
    report.threshold_scale = scale;
    let filtered = filter(&cands, &approx, cfg, scale);
    report.after_filter = filtered.len();
    let union = snap_union(&filtered, &approx, n, &border);
    lap(&mut report, "filtering + union/snap/border");

    report.ring_peaks = specular::ring_peaks(slices, layout);
    let narrow: Vec<usize> = report
        .ring_peaks
        .iter()
        .enumerate()
        .filter(|(_, r)| r.2)
        .map(|(i, _)| i)
        .collect();
    lap(&mut report, "specular detection");

    let mut seed_priors: Option<priors::SeedPriors> = None;
    let model_contrast = priors::model_contrast(slices);
    let model_weight = priors::model_weight(model_contrast);
    let pairs = match cfg.method {
        Method::Paper => {
            let r = refine::robinson_ren(&union, &mandatory, &approx.hu, cfg.refine_m)?;
            report.refinement = Some((r.error_before, r.error_after, r.moved));
            lap(&mut report, "Robinson–Ren refinement");
            r.pairs
        }
        // The adaptive planner measures the seed first and goes on from there.
        Method::Adaptive => {
            let budget = hybrid_budget(cfg, union.len(), n, border.len());
            let (seed, taken) = hybrid_seed(
                layout,
                cfg,
                budget,
                &mandatory,
                slices,
                &narrow,
                scene,
                cfg.lattice_fraction,
            );
            seed_priors = taken;
            seed
        }
        Method::Hybrid => {
            let budget = hybrid_budget(cfg, union.len(), n, border.len());
            // One shot: the lattice takes the greedy's share as far as the slices
            // say their model carries nothing a lattice lacks.
            let lattice_share = 1.0 - (1.0 - cfg.lattice_fraction) * model_weight;
            let (seed, taken) = hybrid_seed(layout, cfg, budget, &mandatory, slices, &narrow, scene, lattice_share);
            seed_priors = taken;
            lap(&mut report, "hybrid seed (border, specular neighbourhoods, lattice)");
            // The greedy target: the approximate ABRDF from the mean slices. (Tried and
            // dropped: adding the slices' per-pixel spread as a second channel, and one
            // channel per group of similar pixels; both placed worse on the weave.)
            let generic = greedy::Reference {
                n,
                ch: 1,
                values: &approx.hu.values,
                weights: None,
            };
            let caps = block_caps(layout, budget, cfg.max_block_density);
            let pairs = match scene {
                None => greedy::greedy_fill_capped(&seed, budget, &generic, cfg.interpolation, caps.as_ref())?,
                Some(s) => {
                    let display = display_scale(&approx.hu.values);
                    let shown: Vec<f64> = approx.hu.values.iter().map(|&v| display(v)).collect();
                    let weighted = greedy::Reference {
                        n,
                        ch: 1,
                        values: &shown,
                        weights: Some(&s.weights),
                    };
                    let served = greedy::greedy_fill_capped(&seed, budget, &weighted, cfg.interpolation, None)?;
                    // Once the scene is served (every pair it uses sampled or exact), the
                    // rest of the budget goes where a plan for any use would put it (a
                    // no-op when the budget is spent).
                    greedy::greedy_fill_capped(&served, budget, &generic, cfg.interpolation, caps.as_ref())?
                }
            };
            lap(&mut report, "greedy placement on the approximate ABRDF");
            pairs
        }
    };
    report.pairs = pairs.len();
    let mandatory: Vec<[usize; 2]> = border.into_iter().filter(|b| pairs.binary_search(b).is_ok()).collect();
    let plan = SamplingPlan {
        layout: LayoutSpec::of(layout),
        pairs,
        mandatory,
        specular_preinterpolation: !narrow.is_empty(),
        specular_rings: narrow,
        parameters: serde_json::json!({
            "strategy": cfg.method.to_string(),
            "tau1_deg": cfg.tau1_deg,
            "tau2_of_255": cfg.tau2,
            "threshold_scale": scale,
            "refine_m": cfg.refine_m,
            "target_samples": cfg.target_samples,
            "interpolation": cfg.interpolation.to_string(),
            "lattice_fraction": cfg.lattice_fraction,
            "max_block_density": cfg.max_block_density,
            "min_fraction": cfg.min_fraction,
            "max_fraction": cfg.max_fraction,
            "scene": scene.map(|s| s.name.clone()),
            "scene_pairs_used": scene.map(|s| s.used()),
            "scene_lattice_fraction": scene.map(|_| cfg.scene_lattice_fraction),
            "greedy_objective": match (cfg.method, scene) {
                (Method::Paper, _) => "none (Robinson–Ren refinement)",
                (Method::Hybrid | Method::Adaptive, None) => "linear squared error",
                (Method::Hybrid | Method::Adaptive, Some(_)) => "display-scale squared error × scene use",
            },
            "paper_count": union.len(),
            "contrast_modulation": "clamp(sqrt(c_max / c), 1, 4)",
            "narrow_fwhm_deg": specular::NARROW_FWHM_DEG,
            "ring_peak_fwhm_deg": report.ring_peaks.iter().map(|r| [r.0, r.1]).collect::<Vec<_>>(),
            "prior_share": cfg.prior_share,
            "model_contrast": model_contrast,
            "model_weight": (cfg.method == Method::Hybrid && scene.is_none()).then_some(model_weight),
            "mirror_prior": seed_priors.as_ref().map(|p| p.mirror.summary()),
            "retro_prior": seed_priors.as_ref().map(|p| p.retro.summary()),
        }),
        planner_version: PLANNER_VERSION.to_string(),
    };
    plan.validate()?;
    Ok((plan, report))
}

#[cfg(test)]
mod scene_tests {
    use super::*;

    /// Slices of a material with a sharp highlight on the specular line.
    fn glossy() -> SliceSet {
        let mut v = Vec::new();
        for _pair in 0..4 {
            for _kind in 0..2 {
                for k in 0..24 {
                    let d = (k as f64 - 12.0).abs();
                    v.push(0.05 + (-(d * d) / 2.0).exp());
                }
            }
        }
        SliceSet::from_values(&v).unwrap()
    }

    #[test]
    fn a_scene_pulls_the_greedy_samples_to_where_it_looks() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        // A scene that only looks at views of the 0°–30° rings.
        let w: Vec<f64> = (0..n * n)
            .map(|t| {
                if layout.directions[t % n].theta_deg <= 30.0 {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let scene = SceneWeights::new("low views", n, w).unwrap();
        let cfg = PlannerConfig {
            target_samples: Some(800),
            ..PlannerConfig::default()
        };
        let (generic, _) = plan_from_slices(&glossy(), &layout, &cfg).unwrap();
        let (ours, _) = plan_for_scene(&glossy(), &layout, &cfg, Some(&scene)).unwrap();
        assert_eq!(ours.pairs.len(), 800);
        let inside = |p: &SamplingPlan| p.pairs.iter().filter(|&&q| scene.uses(q)).count();
        // 19 of 81 views: a generic plan puts about a quarter there, the scene plan most.
        assert!(
            inside(&ours) > 2 * inside(&generic),
            "{} vs {}",
            inside(&ours),
            inside(&generic)
        );
        assert!(inside(&ours) >= 800 / 2, "{}", inside(&ours));
        assert_eq!(ours.parameters["scene"], "low views");
        assert_eq!(ours.parameters["scene_pairs_used"], 19 * 81);
        // Deterministic, like every plan.
        let (again, _) = plan_for_scene(&glossy(), &layout, &cfg, Some(&scene)).unwrap();
        assert_eq!(ours.to_json(), again.to_json());
    }

    #[test]
    fn a_scene_for_another_layout_or_the_paper_method_is_refused() {
        let layout = Layout::ubo2003();
        let scene = SceneWeights::new("small", 3, vec![1.0; 9]).unwrap();
        let e = plan_for_scene(&glossy(), &layout, &PlannerConfig::default(), Some(&scene)).unwrap_err();
        assert!(e.to_string().contains("3 directions"), "{e}");
        let n = layout.len();
        let scene = SceneWeights::new("all", n, vec![1.0; n * n]).unwrap();
        let paper = PlannerConfig {
            method: Method::Paper,
            ..PlannerConfig::default()
        };
        assert!(plan_for_scene(&glossy(), &layout, &paper, Some(&scene)).is_err());
    }
}
