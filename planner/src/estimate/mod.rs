//! The reconstruction error without the truth: cross-validation over the
//! measured pairs (issue 14, SPEC §12).
//!
//! The measured pairs other than the mandatory border are split into `k`
//! interleaved folds. Each fold is held out in turn: the plan's operator is
//! compiled on the rest (with the plan's specular pre-interpolation), the
//! held-out pairs are predicted for every pixel (or an even subsample of
//! the pixels), and each held-out pair `j` gets its mean squared error
//! `e_j` over pixels and channels.
//!
//! Plain averaging of the `e_j` over-estimates where plans cluster, by up
//! to 50–80× on sharp materials (a held-out highlight sample is the peak
//! itself, or its steep flank; the unmeasured pairs lie mostly in smooth
//! regions, SPEC §12). Weighting each held-out pair by the share of the
//! unmeasured pairs it stands for still left 6–10×, and a fit of the error
//! against the distance to the nearest sample did not help further
//! (docs/results/2026-12-15-error-estimate.md). What measured best is a
//! **range calibration**: interpolation error scales with how much the
//! samples around a target vary. For each held-out pair, `R_j²` is the
//! mean over pixels and channels of the squared range (max − min) of the
//! measured samples of its triangle-linear support (the fold's Delaunay
//! triangle). The ratio `q = Σ e_j / Σ R_j²` is then applied to every
//! unmeasured pair's own support range under the full plan:
//! `estimate² = q · mean_u R_u²`. A held-out flank sample has a large
//! range and a large error; an unmeasured pair beside the cluster has a
//! small range; the ratio carries over.
//!
//! **With validation pairs** ([`crate::validation`]; `btf plan
//! --validation-pairs K`): the plan's other pairs predict them, and their
//! stratified mean error is a second, independent estimate. The two fail
//! in opposite ways. Cross-validation reads high where held-out planned
//! pairs are harder than unmeasured ones (lattices and plans on broad and
//! leathery materials, up to 1.9×) and low where the plan's later rounds
//! cluster on a ridge (0.5×); a few dozen validation pairs read low where
//! 1 % of the pairs hold most of the error (a random plan on a sharp HDR
//! material, 0.3×), because they rarely hit those pairs. The reported
//! estimate is their geometric mean, which measured within 0.67–1.5× far
//! more often than either (docs/results/2026-12-17-validation-pairs.md).
//! The validation pairs are measured pairs of the reconstruction, so
//! cross-validation folds them in like any other pair, while their own
//! estimate is of the plan without them and leans slightly high.

use crate::interp::{Interpolation, InterpolationOperator, OutsideHull, ValueClamp};
use crate::layout::Layout;
use crate::plan::SamplingPlan;
use crate::PlanError;

mod auto;
pub use auto::{
    auto_candidates, auto_choice, auto_pick, is_material_plan, lower_than_placed_for, paired_win_share,
    paired_win_shares, placed_for, AutoPick, LowerShares, WinShares, AUTO_CANDIDATES, AUTO_CONFIDENCE, AUTO_REPLICATES,
    BASIS_MARGIN,
};

/// The edge (px) of the central crop an estimate reads from larger images:
/// the images are seamless textures, so one crop stands for the rest.
pub const ESTIMATE_EDGE: usize = 64;

/// Cross-validation settings.
#[derive(Debug, Clone, Copy)]
pub struct EstimateConfig {
    /// Folds (held-out groups).
    pub folds: usize,
    /// At most this many pixels are predicted (an even subsample).
    pub max_pixels: usize,
}

impl Default for EstimateConfig {
    fn default() -> Self {
        Self {
            folds: 10,
            max_pixels: 1024,
        }
    }
}

/// What an estimate is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimateMethod {
    /// Range-calibrated cross-validation over the planned pairs.
    CrossValidation,
    /// The geometric mean of that and the validation pairs' stratified mean.
    CrossValidationAndValidation,
}

impl std::fmt::Display for EstimateMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::CrossValidation => "cross-validation",
            Self::CrossValidationAndValidation => "cross-validation-and-validation",
        })
    }
}

/// An error estimate for one interpolation.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ErrorEstimate {
    /// Name of the interpolation estimated.
    pub interpolation: String,
    /// What the estimate is made of.
    pub method: EstimateMethod,
    /// The range-calibrated cross-validation estimate alone.
    pub cv_rmse: f64,
    /// The validation pairs' stratified RMSE (None without validation pairs).
    pub validation_rmse: Option<f64>,
    /// Validation pairs predicted.
    pub validation_pairs: usize,
    /// Estimated per-pixel RMSE over the unmeasured pairs (linear units).
    pub estimated_rmse: f64,
    /// Plain cross-validation RMSE over the held-out pairs (no correction).
    pub plain_rmse: f64,
    /// Folds held out in turn.
    pub folds: usize,
    /// Held-out pairs, over all folds.
    pub held_out: usize,
    /// Pixels predicted (the even subsample).
    pub pixels: usize,
    /// The per-pair terms behind the figures, for comparing two
    /// reconstructions on the same held-out pairs (`auto`).
    #[serde(skip)]
    pub evidence: EstimateEvidence,
}

/// One held-out pair of a cross-validation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOutPair {
    /// Its target (light · n + view).
    pub target: usize,
    /// Mean squared error of its prediction over pixels and channels.
    pub mse: f64,
    /// Its calibration weight under its fold's operator.
    pub weight: f64,
}

/// The per-pair terms an estimate is computed from. Two reconstructions'
/// estimates of one plan hold out the same pairs in the same order, so
/// `auto` can resample the pairs jointly and see how often the order of
/// the two estimates holds ([`auto_choice`]).
#[derive(Debug, Clone, Default)]
pub struct EstimateEvidence {
    /// Cross-validation's held-out pairs, in fold order.
    pub held: Vec<HeldOutPair>,
    /// The unmeasured pairs' mean calibration weight under the full plan.
    pub unmeasured_weight: f64,
    /// The validation pairs' errors, when the plan has some.
    pub validation: Option<ValidationHoldout>,
}

impl EstimateEvidence {
    fn from_parts(cv: &CrossValidation, validation: Option<&ValidationHoldout>) -> Self {
        let held = (0..cv.held_error.len())
            .map(|j| HeldOutPair {
                target: cv.held_target[j],
                mse: cv.held_error[j],
                weight: cv.held_weight[j],
            })
            .collect();
        Self {
            held,
            unmeasured_weight: cv.unmeasured_weight_mean(),
            validation: validation.cloned(),
        }
    }

    /// The range-calibrated cross-validation RMSE over the held-out pairs
    /// at `held` (indices into [`Self::held`], repeats allowed).
    pub fn cv_over(&self, held: &[usize]) -> f64 {
        let (e, w) = held
            .iter()
            .fold((0.0, 0.0), |(e, w), &j| (e + self.held[j].mse, w + self.held[j].weight));
        range_calibrated(e, w, held.len(), self.unmeasured_weight)
    }

    /// The stratified RMSE of the validation pairs at `validation`
    /// (indices into their errors, repeats allowed); None without them.
    pub fn validation_over(&self, validation: &[usize]) -> Option<f64> {
        self.validation.as_ref().map(|v| {
            let picked: Vec<(usize, f64)> = validation.iter().map(|&i| v.held[i]).collect();
            crate::validation::stratified_mean(v.stratum_sizes, &picked).sqrt()
        })
    }

    /// The estimate from the held-out pairs at `held` and the validation
    /// pairs at `validation`: with every index once, the estimate reported.
    pub fn estimate_over(&self, held: &[usize], validation: &[usize]) -> f64 {
        let cv = self.cv_over(held);
        match self.validation_over(validation) {
            Some(v) => combined_rmse(cv, v),
            None => cv,
        }
    }

    /// Whether `other` holds out the same pairs (the same targets in the
    /// same order, for cross-validation and for the validation pairs), so
    /// the two can be resampled jointly.
    pub fn aligned_with(&self, other: &Self) -> bool {
        fn validation(e: &EstimateEvidence) -> Option<&Vec<usize>> {
            e.validation.as_ref().map(|v| &v.targets)
        }
        self.held.len() == other.held.len()
            && self.held.iter().zip(&other.held).all(|(a, b)| a.target == b.target)
            && validation(self) == validation(other)
    }
}

/// Mean over pixels and channels of the squared range (max − min) of
/// target `t`'s [`ValueClamp::Local`] support in `op`, over `values`
/// (pixels × `op.n_samples()` × 3).
fn support_range2(op: &InterpolationOperator, t: usize, values: &[f32], pixels: usize) -> f64 {
    let per_pixel = op.n_samples() * 3;
    let mut acc = 0.0;
    for pixel in values.chunks_exact(per_pixel).take(pixels) {
        for c in 0..3 {
            if let Some((lo, hi)) = op.local_bounds(t, pixel, 3, c) {
                acc += ((hi - lo) as f64).powi(2);
            }
        }
    }
    acc / (pixels * 3).max(1) as f64
}

/// The largest distance (HU index units: x = view, y = light) from target
/// `t` of an `n`-wide HU image to a sample of its support in `op`, whose
/// samples are `pairs`.
fn support_spread(op: &InterpolationOperator, t: usize, n: usize, pairs: &[[usize; 2]]) -> f64 {
    let (tl, tv) = ((t / n) as f64, (t % n) as f64);
    op.support(t)
        .iter()
        .map(|&k| {
            let [l, v] = pairs[k as usize];
            ((l as f64 - tl).powi(2) + (v as f64 - tv).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Fails unless `samples` holds `pixels` × `ns` pairs × 3 channels.
fn check_samples(samples: &[f32], pixels: usize, ns: usize) -> Result<(), PlanError> {
    if samples.len() != pixels * ns * 3 {
        return Err(PlanError::SizeMismatch(format!(
            "{} sample values for {pixels} pixels × {ns} planned pairs × 3 channels",
            samples.len()
        )));
    }
    Ok(())
}

/// The pixels an estimate predicts: every one, or an even subsample of at
/// most `cfg.max_pixels`.
fn predicted_pixels(pixels: usize, cfg: EstimateConfig) -> Vec<usize> {
    let step = pixels.div_ceil(cfg.max_pixels.max(1)).max(1);
    (0..pixels).step_by(step).collect()
}

/// The plan restricted to its pairs at indices `keep` (ascending): the
/// border pairs among them, no validation pairs.
fn kept_plan(plan: &SamplingPlan, keep: &[usize]) -> SamplingPlan {
    let mut sub = plan.clone();
    sub.pairs = keep.iter().map(|&i| plan.pairs[i]).collect();
    sub.mandatory.retain(|m| sub.pairs.binary_search(m).is_ok());
    sub.validation.clear();
    sub
}

/// The estimate from both parts: their geometric mean, or the non-zero one
/// when a part is 0 (a flat support, a black material), which would
/// otherwise zero the estimate whatever the other part says.
pub fn combined_rmse(cv_rmse: f64, validation_rmse: f64) -> f64 {
    if cv_rmse > 0.0 && validation_rmse > 0.0 {
        (cv_rmse * validation_rmse).sqrt()
    } else {
        cv_rmse.max(validation_rmse)
    }
}

/// The `keep` pairs of the `picked` pixels (pixels × kept pairs × 3), and
/// `op`'s prediction of every pair from them (pixels × n² × 3).
fn predict_from(
    op: &InterpolationOperator,
    samples: &[f32],
    ns: usize,
    picked: &[usize],
    keep: &[usize],
    n: usize,
) -> Result<(Vec<f32>, Vec<f32>), PlanError> {
    let nk = keep.len();
    let mut train = vec![0f32; picked.len() * nk * 3];
    for (pi, &p) in picked.iter().enumerate() {
        for (ki, &k) in keep.iter().enumerate() {
            let src = (p * ns + k) * 3;
            train[(pi * nk + ki) * 3..(pi * nk + ki) * 3 + 3].copy_from_slice(&samples[src..src + 3]);
        }
    }
    let mut pred = vec![0f32; picked.len() * n * n * 3];
    op.apply_tile(&train, 3, &mut pred)?;
    Ok((train, pred))
}

/// Mean squared error over the `picked` pixels and channels of the
/// prediction `pred` at target `t` against measured pair `j`.
fn held_out_mse(pred: &[f32], samples: &[f32], ns: usize, picked: &[usize], j: usize, t: usize, n: usize) -> f64 {
    let mut se = 0.0;
    for (pi, &p) in picked.iter().enumerate() {
        for c in 0..3 {
            let d = pred[(pi * n * n + t) * 3 + c] as f64 - samples[(p * ns + j) * 3 + c] as f64;
            se += d * d;
        }
    }
    se / (picked.len() * 3) as f64
}

/// Estimates the per-pixel RMSE over the unmeasured pairs of a plan from
/// its measured samples. `samples` is pixels × plan pairs × 3, pixel-major
/// (the layout the reconstruction reads), `pixels` pixels.
pub fn estimate_error(
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    interpolation: Interpolation,
    clamp: ValueClamp,
    cfg: EstimateConfig,
) -> Result<ErrorEstimate, PlanError> {
    estimate_error_with_basis(layout, plan, samples, pixels, interpolation, clamp, cfg, None)
}

/// [`estimate_error`] for any reconstruction, the basis ones included
/// (they need `fit`; each fold refits the same rank and ridge on its
/// training pairs).
#[allow(clippy::too_many_arguments)]
pub fn estimate_error_with_basis(
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    interpolation: Interpolation,
    clamp: ValueClamp,
    cfg: EstimateConfig,
    fit: Option<&crate::basis::BasisFit>,
) -> Result<ErrorEstimate, PlanError> {
    let cv = cross_validate(layout, plan, samples, pixels, interpolation, clamp, cfg, fit)?;
    let holdout = validation_holdout(layout, plan, samples, pixels, interpolation, clamp, cfg, fit)?;
    let evidence = EstimateEvidence::from_parts(&cv, holdout.as_ref());
    // Every pair once: the figures `auto`'s resamples vary.
    let held: Vec<usize> = (0..evidence.held.len()).collect();
    let validation: Vec<usize> = (0..holdout.as_ref().map_or(0, |h| h.held.len())).collect();
    let validation_rmse = evidence.validation_over(&validation);
    Ok(ErrorEstimate {
        interpolation: interpolation.to_string(),
        method: match validation_rmse {
            Some(_) => EstimateMethod::CrossValidationAndValidation,
            None => EstimateMethod::CrossValidation,
        },
        cv_rmse: evidence.cv_over(&held),
        validation_rmse,
        validation_pairs: validation.len(),
        estimated_rmse: evidence.estimate_over(&held, &validation),
        plain_rmse: cv.plain_rmse(),
        folds: cfg.folds,
        held_out: held.len(),
        pixels: cv.pixels.len(),
        evidence,
    })
}

/// What one cross-validation measured, pair by pair: the raw material of
/// the estimate (and of studies of other calibrations).
#[derive(Debug, Clone)]
pub struct CrossValidation {
    /// The pixels predicted (indices into the samples' pixels).
    pub pixels: Vec<usize>,
    /// Each held-out pair's target index (light · n + view).
    pub held_target: Vec<usize>,
    /// Each held-out pair's mean squared error over pixels and channels.
    pub held_error: Vec<f64>,
    /// Each held-out pair's calibration weight under its fold's operator
    /// (`R²` for an interpolation, `1 + ‖w‖²` for a basis).
    pub held_weight: Vec<f64>,
    /// The unmeasured targets, ascending.
    pub unmeasured: Vec<usize>,
    /// Each unmeasured target's calibration weight under the full plan.
    pub unmeasured_weight: Vec<f64>,
    /// Each held-out pair's support spread under its fold: the largest
    /// distance (HU index units) from the target to a support sample.
    pub held_spread: Vec<f64>,
    /// Each unmeasured target's support spread under the full plan.
    pub unmeasured_spread: Vec<f64>,
}

impl CrossValidation {
    /// Plain cross-validation RMSE over the held-out pairs.
    pub fn plain_rmse(&self) -> f64 {
        (self.held_error.iter().sum::<f64>() / self.held_error.len().max(1) as f64).sqrt()
    }

    /// The range-calibrated estimate of the unmeasured pairs' RMSE (the
    /// module's method).
    pub fn calibrated_rmse(&self) -> f64 {
        range_calibrated(
            self.held_error.iter().sum(),
            self.held_weight.iter().sum(),
            self.held_error.len(),
            self.unmeasured_weight_mean(),
        )
    }

    /// The unmeasured pairs' mean calibration weight.
    fn unmeasured_weight_mean(&self) -> f64 {
        self.unmeasured_weight.iter().sum::<f64>() / self.unmeasured_weight.len().max(1) as f64
    }
}

/// The range calibration: `√(Σ e_j / Σ w_j · mean_u w_u)` from the held-out
/// pairs' summed errors and weights (`count` of them) and the unmeasured
/// pairs' mean weight; the plain RMSE when every held-out support is flat
/// (no scale to carry over).
fn range_calibrated(error_sum: f64, weight_sum: f64, count: usize, unmeasured_weight: f64) -> f64 {
    if weight_sum > 0.0 {
        (error_sum / weight_sum * unmeasured_weight).sqrt()
    } else {
        (error_sum / count.max(1) as f64).sqrt()
    }
}

/// What `auto` reconstructs with when the plan cannot be cross-validated
/// ([`not_cross_validated`]): the interpolation the plan was placed for,
/// else cubic-local.
pub fn unestimated_choice(plan: &SamplingPlan) -> Interpolation {
    placed_for(plan).unwrap_or(Interpolation::CUBIC)
}

/// Why `plan` cannot be cross-validated over `layout` with `cfg`'s folds
/// (fewer pairs outside the border than folds, or every pair measured),
/// or None when it can. `auto` then keeps [`unestimated_choice`].
pub fn not_cross_validated(layout: &Layout, plan: &SamplingPlan, cfg: EstimateConfig) -> Option<String> {
    let n = layout.len();
    let ns = plan.pairs.len();
    let mandatory: std::collections::BTreeSet<[usize; 2]> = plan.mandatory.iter().copied().collect();
    let candidates = plan.pairs.iter().filter(|p| !mandatory.contains(*p)).count();
    (candidates < cfg.folds.max(2) || ns >= n * n).then(|| {
        format!(
            "{candidates} measured pairs outside the border ({ns} in all of {}): too few to hold out {} folds, \
             or nothing left unmeasured",
            n * n,
            cfg.folds
        )
    })
}

/// Holds out `cfg.folds` interleaved folds of the measured pairs (the
/// border stays) and records, pair by pair, the held-out error and every
/// calibration weight.
#[allow(clippy::too_many_arguments)]
pub fn cross_validate(
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    interpolation: Interpolation,
    clamp: ValueClamp,
    cfg: EstimateConfig,
    fit: Option<&crate::basis::BasisFit>,
) -> Result<CrossValidation, PlanError> {
    let n = layout.len();
    let ns = plan.pairs.len();
    check_samples(samples, pixels, ns)?;
    if cfg.folds < 2 {
        return Err(PlanError::InvalidArgument(
            "cross-validation needs at least 2 folds".into(),
        ));
    }
    if let Some(why) = not_cross_validated(layout, plan, cfg) {
        return Err(PlanError::InvalidArgument(why));
    }
    let mandatory: std::collections::BTreeSet<[usize; 2]> = plan.mandatory.iter().copied().collect();
    let candidates: Vec<usize> = (0..ns).filter(|&i| !mandatory.contains(&plan.pairs[i])).collect();
    let picked = predicted_pixels(pixels, cfg);

    let measured: std::collections::HashSet<[usize; 2]> = plan.pairs.iter().copied().collect();

    // The calibration weight of a target: what its error scales with. For
    // an interpolation the mean squared range of its support (`R²`); for a
    // basis the least-squares prediction variance factor `1 + ‖w_t‖²` (w_t
    // the target's operator row; the misfit σ² at a pair is what the
    // held-out pairs measure). Where a plan leaves the basis unconstrained
    // (a lattice missing the highlights), ‖w_t‖ is large and so is the
    // estimate.
    let weight = |op: &InterpolationOperator, t: usize, values: &[f32]| {
        if interpolation.needs_basis() {
            1.0 + op.row_norm2(t)
        } else {
            support_range2(op, t, values, picked.len())
        }
    };
    let mut held = Vec::new(); // e_j: mean squared error of each held-out pair
    let mut held_target = Vec::new();
    let mut weights = Vec::new(); // its calibration weight (R_j² for an interpolation)
    let mut held_spread = Vec::new();
    for f in 0..cfg.folds {
        let out: Vec<usize> = candidates.iter().copied().skip(f).step_by(cfg.folds).collect();
        let is_out: std::collections::HashSet<usize> = out.iter().copied().collect();
        let keep: Vec<usize> = (0..ns).filter(|i| !is_out.contains(i)).collect();
        let sub = kept_plan(plan, &keep); // validation pairs count as planned pairs here
        let op = sub.compile_operator_with_basis(layout, interpolation, OutsideHull::Nearest, clamp, fit)?;
        let (train, pred) = predict_from(&op, samples, ns, &picked, &keep, n)?;
        for &j in &out {
            let t = plan.pairs[j][0] * n + plan.pairs[j][1];
            held.push(held_out_mse(&pred, samples, ns, &picked, j, t, n));
            held_target.push(t);
            weights.push(weight(&op, t, &train));
            held_spread.push(support_spread(&op, t, n, &sub.pairs));
        }
    }

    // The full plan's weight at every unmeasured pair. For an interpolation
    // the support is the triangulation's, the same for every scheme: the
    // linear operator is the cheapest that carries it. A basis needs its own
    // rows.
    let full = if interpolation.needs_basis() {
        plan.compile_operator_with_basis(layout, interpolation, OutsideHull::Nearest, clamp, fit)?
    } else {
        plan.compile_operator(layout, Interpolation::Linear, OutsideHull::Nearest, clamp)?
    };
    let mut chosen = vec![0f32; picked.len() * ns * 3];
    for (pi, &p) in picked.iter().enumerate() {
        chosen[pi * ns * 3..(pi + 1) * ns * 3].copy_from_slice(&samples[p * ns * 3..(p + 1) * ns * 3]);
    }
    let unmeasured: Vec<usize> = (0..n * n).filter(|&t| !measured.contains(&[t / n, t % n])).collect();
    let unmeasured_weight = unmeasured.iter().map(|&t| weight(&full, t, &chosen)).collect();
    let unmeasured_spread = unmeasured
        .iter()
        .map(|&t| support_spread(&full, t, n, &plan.pairs))
        .collect();
    Ok(CrossValidation {
        pixels: picked,
        held_target,
        held_error: held,
        held_weight: weights,
        unmeasured,
        unmeasured_weight,
        held_spread,
        unmeasured_spread,
    })
}

/// What predicting a plan's validation pairs from its other pairs measured.
#[derive(Debug, Clone)]
pub struct ValidationHoldout {
    /// (stratum, mean squared error over pixels and channels) of each
    /// validation pair.
    pub held: Vec<(usize, f64)>,
    /// Each validation pair's target (light · n + view), in the order of `held`.
    pub targets: Vec<usize>,
    /// How many pairs each stratum holds that the plan without its
    /// validation pairs leaves unmeasured.
    pub stratum_sizes: [usize; crate::validation::STRATA],
}

/// Predicts the plan's validation pairs from its other pairs (None when
/// the plan has none), on the same pixels as [`cross_validate`].
#[allow(clippy::too_many_arguments)]
pub fn validation_holdout(
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    interpolation: Interpolation,
    clamp: ValueClamp,
    cfg: EstimateConfig,
    fit: Option<&crate::basis::BasisFit>,
) -> Result<Option<ValidationHoldout>, PlanError> {
    if plan.validation.is_empty() {
        return Ok(None);
    }
    let (n, ns) = (layout.len(), plan.pairs.len());
    check_samples(samples, pixels, ns)?;
    // A set: a hand-written plan need not list its validation pairs sorted.
    let validation: std::collections::BTreeSet<[usize; 2]> = plan.validation.iter().copied().collect();
    let is_validation = |p: &[usize; 2]| validation.contains(p);
    let keep: Vec<usize> = (0..ns).filter(|&i| !is_validation(&plan.pairs[i])).collect();
    let held: Vec<usize> = (0..ns).filter(|&i| is_validation(&plan.pairs[i])).collect();
    if held.len() != validation.len() {
        return Err(PlanError::InvalidPlan(
            "a validation pair is not among the plan's pairs".into(),
        ));
    }
    let sub = kept_plan(plan, &keep);
    let op = sub.compile_operator_with_basis(layout, interpolation, OutsideHull::Nearest, clamp, fit)?;
    let picked = predicted_pixels(pixels, cfg);
    let (_, pred) = predict_from(&op, samples, ns, &picked, &keep, n)?;
    let errors = held
        .iter()
        .map(|&j| {
            let [l, v] = plan.pairs[j];
            (
                crate::validation::stratum(layout, l, v),
                held_out_mse(&pred, samples, ns, &picked, j, l * n + v, n),
            )
        })
        .collect();
    let measured: std::collections::BTreeSet<[usize; 2]> = sub.pairs.iter().copied().collect();
    let stratum_sizes = crate::validation::unmeasured_per_stratum(layout, &measured);
    Ok(Some(ValidationHoldout {
        held: errors,
        targets: held.iter().map(|&j| plan.pairs[j][0] * n + plan.pairs[j][1]).collect(),
        stratum_sizes,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth ABRDF per pixel (a bump of varying height), the plan a
    /// lattice: the estimate tracks the true error of the unmeasured pairs,
    /// on the safe side. (A held-out lattice pair sits in a triangle twice
    /// the size of an unmeasured pair's, and on a smooth field the error
    /// grows faster with the size than the range does: measured 1.9× here,
    /// 1.0–1.7× for lattices on the rendered materials.)
    #[test]
    fn the_estimate_tracks_the_true_error_on_a_smooth_field() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        let plan = SamplingPlan::uniform(&layout, 900);
        let pixels = 16;
        let value = |p: usize, t: usize| {
            let (l, v) = ((t / n) as f64, (t % n) as f64);
            let h = 1.0 + p as f64 * 0.1;
            (h * (-((l - 40.0).powi(2) + (v - 30.0).powi(2)) / 300.0).exp() + 0.1 * (l / 9.0).sin()) as f32
        };
        let samples = field_samples(&plan, pixels, n, value);
        let est = estimate_error(
            &layout,
            &plan,
            &samples,
            pixels,
            Interpolation::Linear,
            ValueClamp::Local,
            EstimateConfig::default(),
        )
        .unwrap();
        // The truth: reconstruct and compare at the unmeasured pairs.
        let truth = field_true_rmse(&layout, &plan, &samples, pixels, value);
        let ratio = est.estimated_rmse / truth;
        assert!((1.0..=2.0).contains(&ratio), "estimate {est:?} vs true {truth}");
        // … and closer than plain cross-validation, which ignores that the
        // unmeasured pairs' triangles are smaller than the held-out ones'.
        assert!(est.estimated_rmse < est.plain_rmse, "{est:?}");
    }

    /// The smooth field of the test above, with a sharp ridge on l = v.
    fn ridged(p: usize, t: usize, n: usize) -> f32 {
        let (l, v) = ((t / n) as f64, (t % n) as f64);
        let h = 1.0 + p as f64 * 0.1;
        let smooth = h * (-((l - 40.0).powi(2) + (v - 30.0).powi(2)) / 300.0).exp() + 0.1 * (l / 9.0).sin();
        (smooth + 4.0 * (-(l - v).powi(2) / 2.0).exp()) as f32
    }

    /// `field(pixel, target)` at the plan's pairs, pixel-major.
    fn field_samples(plan: &SamplingPlan, pixels: usize, n: usize, field: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        let ns = plan.pairs.len();
        let mut samples = vec![0f32; pixels * ns * 3];
        for p in 0..pixels {
            for (k, q) in plan.pairs.iter().enumerate() {
                samples[(p * ns + k) * 3..(p * ns + k) * 3 + 3].fill(field(p, q[0] * n + q[1]));
            }
        }
        samples
    }

    /// The true per-pixel RMSE of the plan's linear reconstruction of a
    /// grey `field` over its unmeasured pairs.
    fn field_true_rmse(
        layout: &Layout,
        plan: &SamplingPlan,
        samples: &[f32],
        pixels: usize,
        field: impl Fn(usize, usize) -> f32,
    ) -> f64 {
        let n = layout.len();
        let op = plan
            .compile_operator(layout, Interpolation::Linear, OutsideHull::Error, ValueClamp::Local)
            .unwrap();
        let mut out = vec![0f32; pixels * n * n * 3];
        op.apply_tile(samples, 3, &mut out).unwrap();
        let measured: std::collections::HashSet<usize> = plan.pairs.iter().map(|q| q[0] * n + q[1]).collect();
        let (mut se, mut count) = (0.0, 0usize);
        for p in 0..pixels {
            for t in (0..n * n).filter(|t| !measured.contains(t)) {
                let d = out[(p * n * n + t) * 3] as f64 - field(p, t) as f64;
                se += d * d;
                count += 1;
            }
        }
        (se / count as f64).sqrt()
    }

    /// A lattice plus a cluster on a ridge, with validation pairs: they are
    /// predicted from the other pairs only (a validation pair left in the
    /// operator would predict itself, error 0), their stratified RMSE and
    /// the combined estimate land within the bounds of the truth.
    #[test]
    fn validation_pairs_give_a_second_estimate_that_is_combined() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        let mut plan = SamplingPlan::uniform(&layout, 500);
        let mut pairs: std::collections::BTreeSet<[usize; 2]> = plan.pairs.iter().copied().collect();
        for i in 0..n {
            for d in [-1i64, 0, 1] {
                let v = i as i64 + d;
                if (0..n as i64).contains(&v) {
                    pairs.insert([i, v as usize]);
                }
            }
        }
        plan.pairs = pairs.into_iter().collect();
        let pixels = 8;
        let cfg = EstimateConfig::default();
        let with = plan.clone().with_validation(&layout, 120, 3).unwrap();
        let linear = |plan: &SamplingPlan, s: &[f32]| {
            estimate_error(&layout, plan, s, pixels, Interpolation::Linear, ValueClamp::Local, cfg).unwrap()
        };
        let s = field_samples(&with, pixels, n, |p, t| ridged(p, t, n));
        let est = linear(&with, &s);
        assert_eq!(est.method, EstimateMethod::CrossValidationAndValidation);
        assert_eq!(est.validation_pairs, 120);
        let v = est.validation_rmse.unwrap();
        assert!(v > 1e-3, "the validation pairs were predicted from themselves: {est:?}");
        assert!((est.estimated_rmse - (v * est.cv_rmse).sqrt()).abs() < 1e-12);
        assert_eq!(combined_rmse(0.0, 0.2), 0.2);
        assert_eq!(combined_rmse(0.3, 0.0), 0.3);
        // The evidence kept for `auto` gives back the estimate, and another
        // interpolation's holds out the same pairs (so they can be
        // resampled together).
        let ev = &est.evidence;
        let (held, val): (Vec<usize>, Vec<usize>) = ((0..ev.held.len()).collect(), (0..120).collect());
        assert_eq!(ev.estimate_over(&held, &val), est.estimated_rmse);
        let natural = estimate_error(
            &layout,
            &with,
            &s,
            pixels,
            Interpolation::Natural,
            ValueClamp::Local,
            cfg,
        )
        .unwrap();
        assert!(ev.aligned_with(&natural.evidence));
        assert_eq!(natural.evidence.estimate_over(&held, &val), natural.estimated_rmse);
        let truth = field_true_rmse(&layout, &with, &s, pixels, |p, t| ridged(p, t, n));
        for (what, x) in [
            ("validation", v),
            ("combined", est.estimated_rmse),
            ("cross-validation", est.cv_rmse),
        ] {
            assert!(
                (0.67..=1.5).contains(&(x / truth)),
                "{what} {x} against the truth {truth}"
            );
        }
        // The plan without validation pairs: cross-validation alone.
        let s = field_samples(&plan, pixels, n, |p, t| ridged(p, t, n));
        let est = linear(&plan, &s);
        assert_eq!(
            (est.method, est.validation_rmse),
            (EstimateMethod::CrossValidation, None)
        );
        assert_eq!(est.estimated_rmse, est.cv_rmse);
    }

    #[test]
    fn bad_inputs_are_refused() {
        let layout = Layout::ubo2003();
        let plan = SamplingPlan::uniform(&layout, 300);
        let e = estimate_error(
            &layout,
            &plan,
            &[0.0; 10],
            1,
            Interpolation::Linear,
            ValueClamp::Local,
            EstimateConfig::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("300 planned pairs"), "{e}");
        let all = SamplingPlan::all_pairs(&layout);
        let s = vec![0f32; all.pairs.len() * 3];
        let e = estimate_error(
            &layout,
            &all,
            &s,
            1,
            Interpolation::Linear,
            ValueClamp::Local,
            EstimateConfig::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("nothing left unmeasured"), "{e}");
    }
}
