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
//!   where the product model is wrong; where the greedy gets nothing, the
//!   farthest-point or a regular lattice, whichever interpolates the
//!   product model better), and the remainder placed greedily
//!   where the approximate ABRDF is reconstructed worst, with the
//!   interpolation that will be used — as far as the slices' contrast says
//!   the model carries anything ([`priors::model_weight`]; else lattice).

pub mod adaptive;
pub mod approx;
mod budget;
pub mod candidates;
mod config;
pub mod greedy;
pub mod lobe;
pub mod measured_model;
mod paper;
pub mod priors;
pub mod refine;
pub mod scene;
pub mod slice_basis;
pub mod slices;
pub mod specular;

use std::collections::BTreeSet;
use std::time::Instant;

use crate::layout::Layout;
use crate::plan::{border_samples, LayoutSpec, SamplingPlan, PLANNER_VERSION};
use crate::PlanError;
use approx::approximate;
pub use budget::lattice;
pub(crate) use budget::{block_caps, hybrid_budget, hybrid_seed};
pub use config::{
    AdaptiveModel, GreedyModel, LowContrastModel, Method, PlanReport, PlannerConfig, SharedBasis,
    DEFAULT_ADAPTIVE_ROUNDS,
};
use paper::{all_candidates, filter, snap_union};
pub use paper::{contrast_modulation, display_scale};
pub use scene::SceneWeights;
pub use slices::SliceSet;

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
    report.ring_evidence = priors::ring_evidence(slices, layout);
    let narrow: Vec<usize> = report
        .ring_peaks
        .iter()
        .enumerate()
        .filter(|(_, r)| r.2)
        .map(|(i, _)| i)
        .collect();
    lap(&mut report, "specular detection");

    let mut seed_priors: Option<priors::SeedPriors> = None;
    // What the hybrid greedy placed on (the lobe fitted to the slices, used or not).
    let mut models: Option<lobe::GreedyModels> = None;
    // The slice basis of a low-contrast material, or why there is none.
    let mut low_contrast: Option<Result<slice_basis::SliceBasisFit, String>> = None;
    // How an all-lattice one-shot plan laid its lattice, and the two lattices'
    // errors on the product model.
    let mut lattice_layout: Option<(budget::LatticeLayout, [f64; 2])> = None;
    let model_contrast = priors::model_contrast(slices);
    let model_weight = priors::model_weight(model_contrast);
    // Where the contrast does not trust the product model, a basis fitted to
    // the slices may take the greedy's share instead (`LowContrastModel`), and
    // as far as it does, the one-shot plan and the adaptive seed (whose
    // rounds refit a basis) lay their lattice as for a trusted model
    // (`PlannerConfig::lattice_fraction_for`).
    // The hybrid and adaptive budget (the paper's method has its own count).
    let budget = hybrid_budget(cfg, union.len(), n, border.len());
    let basis_rounds = cfg.method == Method::Adaptive && cfg.adaptive_model == AdaptiveModel::Basis;
    if cfg.method == Method::Hybrid || basis_rounds {
        low_contrast = match (cfg.low_contrast_model, scene, &cfg.adaptive_basis) {
            (LowContrastModel::Basis, None, Some(b)) if model_weight < 1.0 => Some(
                slice_basis::low_contrast_fit(&b.0, layout, slices, &approx.hu.values, budget, cfg.interpolation)
                    .map_err(|e| e.to_string()),
            ),
            (LowContrastModel::Basis, None, None) if model_weight < 1.0 => {
                Some(Err("no basis in the configuration".to_string()))
            }
            _ => None,
        };
        if low_contrast.is_some() {
            lap(&mut report, "basis fitted to the slices (low contrast)");
        }
    }
    // The slice basis where it takes the greedy's share: (its prediction, its share).
    let basis_channel = match &low_contrast {
        Some(Ok(fit)) if fit.used(model_weight) => Some((fit.prediction.as_slice(), fit.structure_weight)),
        _ => None,
    };
    let lattice_fraction = cfg.lattice_fraction_for(model_weight, basis_channel.map_or(0.0, |(_, w)| w));
    let pairs = match cfg.method {
        Method::Paper => {
            let r = refine::robinson_ren(&union, &mandatory, &approx.hu, cfg.refine_m)?;
            report.refinement = Some((r.error_before, r.error_after, r.moved));
            lap(&mut report, "Robinson–Ren refinement");
            r.pairs
        }
        // The adaptive planner measures the seed first and goes on from there.
        Method::Adaptive => {
            let (seed, taken) = hybrid_seed(
                layout,
                cfg,
                budget,
                &mandatory,
                slices,
                &narrow,
                scene,
                lattice_fraction,
            );
            seed_priors = taken;
            seed
        }
        Method::Hybrid => {
            // The greedy's model: with `auto`, the lobe fitted to the slices where it
            // explains them (it extrapolates by geometry where the product model
            // smears) together with the product model, else the product model.
            let chosen = match scene {
                None => lobe::GreedyModels::choose(cfg.greedy_model, slices, layout),
                Some(_) => lobe::GreedyModels::product_only(),
            };
            // One shot: the lattice takes the greedy's share as far as the slices
            // say their model carries nothing a lattice lacks. (With the lobe's
            // model at a weight of 1 instead, nothing changed: every material the
            // lobe explains has a contrast above 0.7.)
            // (The slice basis, where the contrast does not trust the product
            // model, was fitted above.)
            let greedy_weight = basis_channel.map_or(model_weight, |(_, w)| w);
            let lattice_share = 1.0 - (1.0 - lattice_fraction) * greedy_weight;
            let (seed, taken) = hybrid_seed(layout, cfg, budget, &mandatory, slices, &narrow, scene, lattice_share);
            // Where the greedy gets nothing the seed is the plan: lay its lattice
            // the way the product model says interpolates better.
            let seed = match (&taken, scene) {
                (Some(p), None) if greedy_weight <= 0.0 && cfg.lattice_choice => {
                    let mut before: BTreeSet<[usize; 2]> = mandatory.clone();
                    before.extend(p.mirror.pairs.iter().chain(&p.retro.pairs).copied());
                    let chosen = budget::choose_lattice(n, seed, &before, &approx.hu.values, cfg.interpolation)?;
                    lattice_layout = Some((chosen.layout, chosen.errors));
                    chosen.pairs
                }
                _ => seed,
            };
            seed_priors = taken;
            lap(&mut report, "hybrid seed (border, specular neighbourhoods, lattice)");
            // The greedy target: the approximate ABRDF from the mean slices, and with
            // `auto` beside it the fitted lobe where that explains the slices. (Tried
            // and dropped: adding the slices' per-pixel spread as a second channel,
            // and one channel per group of similar pixels; both placed worse on the
            // weave.)
            let mut placed_on = chosen.reference_values(&approx.hu.values);
            let mut ch = chosen.channels();
            if let Some((prediction, _)) = basis_channel {
                placed_on = std::borrow::Cow::Owned(slice_basis::beside(&placed_on, ch, prediction));
                ch += 1;
            }
            let generic = greedy::Reference {
                n,
                ch,
                values: &placed_on,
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
            models = Some(chosen);
            pairs
        }
    };
    report.pairs = pairs.len();
    let mandatory: Vec<[usize; 2]> = border.into_iter().filter(|b| pairs.binary_search(b).is_ok()).collect();
    // The one-shot and adaptive plans pre-interpolate only the narrow rings
    // whose mirror lines their prior measured: along a line the plan barely
    // samples, the pre-interpolation spreads the few samples it has
    // (docs/results/2026-12-18-slice-basis.md: 0.36 dB lost on a deep-relief
    // sharp material whose narrow rings the prior could not afford). The
    // paper and plans for a scene keep every narrow ring (SPEC §7).
    let pre_rings: Vec<usize> = match &seed_priors {
        Some(p) => narrow
            .iter()
            .copied()
            .filter(|r| p.mirror.rings.iter().any(|m| m.0 == *r))
            .collect(),
        None => narrow.clone(),
    };
    let plan = SamplingPlan {
        layout: LayoutSpec::of(layout),
        pairs,
        mandatory,
        specular_preinterpolation: !pre_rings.is_empty(),
        specular_rings: pre_rings,
        validation: Vec::new(),
        parameters: serde_json::json!({
            "strategy": cfg.method.to_string(),
            "tau1_deg": cfg.tau1_deg,
            "tau2_of_255": cfg.tau2,
            "threshold_scale": scale,
            "refine_m": cfg.refine_m,
            "target_samples": cfg.target_samples,
            "interpolation": cfg.interpolation.to_string(),
            "lattice_fraction": cfg.lattice_fraction,
            "trusted_lattice_fraction": cfg.trusted_lattice_fraction,
            "lattice_fraction_used": (cfg.method != Method::Paper && scene.is_none()).then_some(lattice_fraction),
            "lattice_choice": (cfg.method == Method::Hybrid && scene.is_none()).then_some(cfg.lattice_choice),
            "lattice_layout": lattice_layout.map(|(how, [farthest, regular])| {
                // Relative to the product model's RMS, as the slice basis's figures.
                let total: f64 = approx.hu.values.iter().map(|v| v * v).sum();
                let rel = |e: f64| if total > 0.0 { (e / total).sqrt() } else { 0.0 };
                serde_json::json!({
                    "chosen": how,
                    "product_error_farthest_point": rel(farthest),
                    "product_error_regular": rel(regular),
                })
            }),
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
            "narrow_rings": &narrow,
            "ring_peak_fwhm_deg": report.ring_peaks.iter().map(|r| [r.0, r.1]).collect::<Vec<_>>(),
            // Rounded: the plan file is read by people and diffed across versions.
            "ring_prior_half_width_idx": report.ring_evidence.iter().map(|e| (e.half_width_idx * 1e3).round() / 1e3).collect::<Vec<_>>(),
            "prior_share": cfg.prior_share,
            "model_contrast": model_contrast,
            "model_weight": (matches!(cfg.method, Method::Hybrid | Method::Adaptive) && scene.is_none()).then_some(model_weight),
            "mirror_prior": seed_priors.as_ref().map(|p| p.mirror.summary()),
            "retro_prior": seed_priors.as_ref().map(|p| p.retro.summary()),
            "greedy_model": (cfg.method == Method::Hybrid && scene.is_none()).then(|| cfg.greedy_model.to_string()),
            "lobe_fit": models.as_ref().and_then(|m| m.fit).map(|f| f.summary()),
            "greedy_on": models.as_ref().filter(|_| scene.is_none()).map(|m| match &low_contrast {
                Some(Ok(fit)) if fit.used(model_weight) => format!("{}+basis", m.label()),
                _ => m.label().to_string(),
            }),
            "low_contrast_model": ((cfg.method == Method::Hybrid || basis_rounds) && scene.is_none()).then(|| cfg.low_contrast_model.to_string()),
            "slice_basis": low_contrast.as_ref().map(|r| match r {
                Ok(fit) => {
                    let mut v = fit.summary();
                    v["used"] = fit.used(model_weight).into();
                    if let Some(b) = &cfg.adaptive_basis {
                        // Which basis: a rig re-planning reproduces the plan only with the same one.
                        v["basis"] = serde_json::json!({"name": b.0.name(), "k": b.0.k, "fnv1a64": b.0.fingerprint()});
                    }
                    v
                }
                Err(e) => serde_json::json!({"used": false, "fallback": format!("lattice: {e}")}),
            }),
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
    fn only_the_narrow_rings_the_mirror_prior_measured_are_pre_interpolated() {
        let layout = Layout::ubo2003();
        let slices = glossy();
        let cfg = PlannerConfig::default();
        let (with, _) = plan_from_slices(&slices, &layout, &cfg).unwrap();
        let narrow: Vec<usize> = serde_json::from_value(with.parameters["narrow_rings"].clone()).unwrap();
        assert!(!narrow.is_empty(), "{}", with.parameters);
        let covered: Vec<usize> = with.parameters["mirror_prior"]["rings_half_width"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r[0].as_u64().unwrap() as usize)
            .collect();
        assert!(!covered.is_empty());
        assert!(with.specular_preinterpolation);
        assert!(with
            .specular_rings
            .iter()
            .all(|r| covered.contains(r) && narrow.contains(r)));
        // No prior: the narrow rings are detected but their lines are not
        // measured, so none is pre-interpolated.
        let (without, _) = plan_from_slices(
            &slices,
            &layout,
            &PlannerConfig {
                prior_share: 0.0,
                ..cfg.clone()
            },
        )
        .unwrap();
        assert_eq!(without.parameters["narrow_rings"], with.parameters["narrow_rings"]);
        assert!(!without.specular_preinterpolation);
        assert!(without.specular_rings.is_empty());
        // The paper's method keeps every narrow ring (SPEC §7).
        let (paper, _) = plan_from_slices(
            &slices,
            &layout,
            &PlannerConfig {
                method: Method::Paper,
                ..cfg
            },
        )
        .unwrap();
        assert_eq!(paper.specular_rings, narrow);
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
