//! Measurements for adaptive planning (`planner::sampling::adaptive`): each
//! round's pairs are measured by the images of an archive that holds what a
//! rig has measured so far (any subset of pairs, UBO naming). A pair's
//! value is its image's mean luminance, as for slices. Shared by the CLI
//! (`btf plan --strategy adaptive --measured`) and the coordinator (a job
//! with planner `adaptive`).

use planner::{plan_adaptive, AdaptivePlan, Layout, PlannerConfig, SliceSet};

use crate::error::Result;
use crate::slices::mean_luminance;
use crate::source::PairImages;

/// Most pairs a layout may have for the adaptive planner to learn the
/// built-in basis on its own (6561, UBO2003: ~240 MB of library rows, ~9 s
/// once, then cached); larger layouts need `--basis FILE` or fall back to
/// the committee rounds.
pub const BUILTIN_ADAPTIVE_MAX_PAIRS: usize = 6561;

/// `cfg` as the adaptive planner runs it: with the basis model
/// ([`planner::AdaptiveModel::Basis`]) and no basis set, the built-in basis
/// for `layout` (cached on first use); where the layout is too large for it
/// ([`BUILTIN_ADAPTIVE_MAX_PAIRS`]), the committee rounds, with a warning
/// (the plan records `adaptive_model`).
pub fn adaptive_config(cfg: &PlannerConfig, layout: &Layout) -> Result<PlannerConfig> {
    let mut cfg = cfg.clone();
    if cfg.adaptive_model == planner::AdaptiveModel::Basis && cfg.adaptive_basis.is_none() {
        let pairs = layout.len() * layout.len();
        if pairs <= BUILTIN_ADAPTIVE_MAX_PAIRS {
            cfg.adaptive_basis = Some(planner::SharedBasis(crate::basis::builtin(layout)?));
        } else {
            tracing::warn!(
                "layout {:?} has {pairs} pairs, more than the built-in basis is learned for \
                 ({BUILTIN_ADAPTIVE_MAX_PAIRS}): the adaptive rounds use the committee \
                 (give --basis FILE to plan them on a basis)",
                layout.name
            );
            cfg.adaptive_model = planner::AdaptiveModel::Committee;
        }
    }
    Ok(cfg)
}

/// `cfg` as the one-shot (hybrid) planner runs it on `slices`: with
/// [`planner::LowContrastModel::Basis`], no basis set and slices whose
/// contrast does not trust the product model (the only case the plan uses a
/// basis, [`planner::sampling::slice_basis`]), the built-in basis for
/// `layout` (cached on first use). A layout too large for it
/// ([`BUILTIN_ADAPTIVE_MAX_PAIRS`]) plans as before, with a warning (the
/// plan records `slice_basis.fallback`). Other methods: `cfg` unchanged,
/// except that the adaptive planner gets [`adaptive_config`].
pub fn planner_config(cfg: &PlannerConfig, layout: &Layout, slices: &SliceSet) -> Result<PlannerConfig> {
    use planner::sampling::priors::{model_contrast, model_weight};
    match cfg.method {
        planner::Method::Adaptive => adaptive_config(cfg, layout),
        planner::Method::Hybrid
            if cfg.low_contrast_model == planner::LowContrastModel::Basis
                && cfg.adaptive_basis.is_none()
                && model_weight(model_contrast(slices)) < 1.0 =>
        {
            let mut cfg = cfg.clone();
            let pairs = layout.len() * layout.len();
            if pairs <= BUILTIN_ADAPTIVE_MAX_PAIRS {
                // The basis only sharpens the plan: without it the plan is the
                // one before the slice basis, and records why.
                match crate::basis::builtin(layout) {
                    Ok(b) => cfg.adaptive_basis = Some(planner::SharedBasis(b)),
                    Err(e) => tracing::warn!(
                        "the built-in basis is not available ({e}): the one-shot plan gives the lattice \
                         the greedy's share on this low-contrast material"
                    ),
                }
            } else {
                tracing::warn!(
                    "layout {:?} has {pairs} pairs, more than the built-in basis is learned for \
                     ({BUILTIN_ADAPTIVE_MAX_PAIRS}): the one-shot plan gives the lattice the greedy's share \
                     on this low-contrast material (give --basis FILE to fit a basis to its slices)",
                    layout.name
                );
            }
            Ok(cfg)
        }
        _ => Ok(cfg.clone()),
    }
}

/// An adaptive plan measured by `measured` (None: nothing measured yet, so
/// the plan is round 0): an archive of the images a rig has measured so
/// far, or the truth in memory for a simulated measurement. Planning stops
/// at the first round with a pair the source does not hold; an image that
/// does not decode is an error naming its entry.
pub fn plan_adaptive_measured<S: PairImages>(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    measured: Option<&S>,
) -> Result<AdaptivePlan> {
    let mut failure = None;
    let mut measure = |pairs: &[[usize; 2]]| {
        Ok(pairs
            .iter()
            .map(|p| match measured {
                Some(a) if failure.is_none() && a.has_pair(p[0], p[1]) => match a.pair_image(p[0], p[1]) {
                    Ok(img) => Some(mean_luminance(&img)),
                    Err(e) => {
                        failure = Some(e);
                        None
                    }
                },
                _ => None,
            })
            .collect())
    };
    let cfg = adaptive_config(cfg, layout)?;
    let planned = plan_adaptive(slices, layout, &cfg, &mut measure);
    // A read failure stops planning at its round; it, not the plan, is the answer.
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(planned?)
}

/// A quality target for adaptive planning: stop measuring once the error
/// estimated from the measured images (`planner::estimate`, per-pixel RMSE
/// of the unmeasured pairs in linear units) is at most `rmse`.
#[derive(Debug, Clone, Copy)]
pub struct QualityTarget {
    /// The per-pixel RMSE of the unmeasured pairs to reach, linear units.
    pub rmse: f64,
    /// The reconstruction the estimate is for.
    pub interpolation: planner::Interpolation,
    /// Its clamp.
    pub clamp: planner::ValueClamp,
}

/// Measuring stops once the estimate is at most this share of the
/// target. The estimate falls within 0.67–1.5× of the true error in 88 %
/// of the tested cases (docs/results/2026-12-15-error-estimate.md): at
/// 0.8 × target, an estimate at the band's low end (0.67× the truth) still
/// means a true error of at most 1.2 × target. Stopping at the target
/// itself measured 1.36 × target on the glazed tile (target 0.025).
pub const TARGET_MARGIN: f64 = 0.8;

/// One round's estimate: pairs measured, estimated RMSE.
pub type RoundEstimate = (usize, f64);

/// [`plan_adaptive_measured`] until the error estimated from the measured
/// images is at most [`TARGET_MARGIN`] × `target` (or the budget,
/// `cfg.target_samples`, is spent): after each measured round the plan of the pairs measured so
/// far is estimated on the images' central crop (at most 64×64 px, as
/// `btf estimate` reads them). Returns the plan and each round's estimate.
/// A rig's archive that lacks the next round's images stops the plan there
/// (incomplete), as without a target.
pub fn plan_adaptive_to_target<S: PairImages>(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    measured: Option<&S>,
    target: QualityTarget,
) -> Result<(AdaptivePlan, Vec<RoundEstimate>)> {
    use std::collections::HashMap;
    if !(target.rmse.is_finite() && target.rmse > 0.0) {
        return Err(crate::BtfError::Plan(planner::PlanError::InvalidArgument(format!(
            "the target RMSE must be a positive number, not {}",
            target.rmse
        ))));
    }
    let mut failure = None;
    // Each measured pair's crop, kept for the estimates (shared by both closures).
    let crops: std::cell::RefCell<HashMap<[usize; 2], Vec<f32>>> = Default::default();
    let mut estimates: Vec<RoundEstimate> = Vec::new();
    let rect = measured.map(|m| {
        let (w, h) = m.image_size();
        crate::Rect::centred(w, h, planner::estimate::ESTIMATE_EDGE)
    });
    let mut measure = |pairs: &[[usize; 2]]| {
        Ok(pairs
            .iter()
            .map(|p| match measured {
                Some(a) if failure.is_none() && a.has_pair(p[0], p[1]) => match a.pair_image(p[0], p[1]) {
                    Ok(img) => {
                        if let Some(r) = rect {
                            crops.borrow_mut().insert(*p, r.crop_data(&img, a.image_size().0));
                        }
                        Some(mean_luminance(&img))
                    }
                    Err(e) => {
                        failure = Some(e);
                        None
                    }
                },
                _ => None,
            })
            .collect())
    };
    let mut stop = |plan: &planner::SamplingPlan| -> std::result::Result<bool, planner::PlanError> {
        let Some(r) = rect else { return Ok(false) };
        let crops = crops.borrow();
        let px = r.pixels();
        let mut samples = vec![0f32; px * plan.pairs.len() * 3];
        for (s, p) in plan.pairs.iter().enumerate() {
            let Some(c) = crops.get(p) else { return Ok(false) };
            for i in 0..px {
                samples[(i * plan.pairs.len() + s) * 3..][..3].copy_from_slice(&c[i * 3..i * 3 + 3]);
            }
        }
        let e = match planner::estimate::estimate_error_with_basis(
            layout,
            plan,
            &samples,
            px,
            target.interpolation,
            target.clamp,
            planner::estimate::EstimateConfig::default(),
            None,
        ) {
            Ok(e) => e,
            Err(err) => {
                // Not judged this round (e.g. too few pairs to hold out): keep measuring.
                tracing::warn!(pairs = plan.pairs.len(), "no error estimate for this round: {err}");
                return Ok(false);
            }
        };
        tracing::info!(
            pairs = plan.pairs.len(),
            estimated = e.estimated_rmse,
            target = target.rmse,
            "adaptive round estimated"
        );
        estimates.push((plan.pairs.len(), e.estimated_rmse));
        Ok(e.estimated_rmse <= TARGET_MARGIN * target.rmse)
    };
    let cfg = adaptive_config(cfg, layout)?;
    let planned = planner::plan_adaptive_until(slices, layout, &cfg, &mut measure, &mut stop);
    if let Some(e) = failure {
        return Err(e);
    }
    Ok((planned?, estimates))
}
