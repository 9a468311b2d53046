//! What the adaptive planner's later rounds place on
//! ([`crate::AdaptiveModel::Basis`], the default): after each measured
//! round, a learned basis ([`crate::basis`]) is fitted to the mean
//! luminances measured so far and predicts the mean ABRDF at every pair;
//! the greedy then places the next round where interpolating that
//! prediction errs most.
//!
//! Why: the quality ceiling is the same greedy on the *true* mean ABRDF
//! (`btfeval::evaluate::ceiling_plan`). The slices' models approximate it
//! from 184 directions and miss what the slices do not see (the weaves'
//! highlights run off both slice lines); an interpolation committee's
//! disagreement cannot see a peak no sample touched. A basis learned from
//! other materials and fitted to the measured rounds predicts such peaks
//! from their flanks. Measured in docs/results/2026-12-17-basis-rounds.md:
//! the adaptive plan's mean share of the ceiling went from 79.8 % to
//! 86.2 %, and on the weaves from 33–51 % to 64–96 %.
//!
//! The basis is not always the better model: on the leather, which the
//! slices' product model explains, the basis alone placed worse. So the
//! slices' models stay beside it as further channels of the reference, each
//! weighted by the evidence of the measurements: a channel's squared error
//! counts in proportion to 1 / e², e its error on the measured pairs — for
//! the basis the cross-validated error of its fit, for a slice model the
//! error of its best affine map onto the measurements (the model is not
//! fitted to them otherwise, so that error is held out as well).

use std::collections::BTreeMap;
use std::sync::Arc;

use super::lobe::GreedyModels;
use crate::basis::{choose_fit, lowrank::ridge_map, Basis};
use crate::layout::Layout;
use crate::plan::SamplingPlan;
use crate::PlanError;

/// The reference of one round: `channels` values per HU position, each
/// channel in luminance units times its evidence weight, and what was fitted.
pub struct MeasuredReference {
    /// `n × n × channels`, HU order, channels interleaved per position.
    pub values: Vec<f64>,
    /// Channels per position (the basis, then the slice models kept).
    pub channels: usize,
    /// What the plan records of the round: pairs fitted, rank, ridge,
    /// cross-validated error, and each channel's error and weight.
    pub record: serde_json::Value,
}

/// The basis prediction of the mean luminance at every pair from the
/// measured pairs `known` (rank and ridge chosen by cross-validation over
/// them, the border pairs never held out): measured pairs kept exactly,
/// negatives clamped to 0. Returns the prediction, the fit's rank and ridge,
/// and its cross-validated RMSE.
pub fn basis_prediction(
    basis: &Arc<Basis>,
    layout: &Layout,
    known: &BTreeMap<[usize; 2], f64>,
    border: &[[usize; 2]],
) -> Result<(Vec<f64>, usize, f64, f64), PlanError> {
    let n = layout.len();
    let mut plan = SamplingPlan::all_pairs(layout);
    plan.pairs = known.keys().copied().collect();
    plan.mandatory = border.iter().copied().filter(|b| known.contains_key(b)).collect();
    // The fit takes three channels per pair; the luminance is one.
    let samples: Vec<f32> = known.values().flat_map(|&v| [v as f32; 3]).collect();
    let choice = choose_fit(basis.clone(), layout, &plan, &samples, 1)?;
    let index: Vec<usize> = plan.pairs.iter().map(|p| p[0] * n + p[1]).collect();
    let v = ridge_map(&choice.fit, &index)?;
    let r = choice.fit.rank.min(basis.k);
    let s: Vec<f64> = known.values().copied().collect();
    let ns = s.len();
    let c: Vec<f64> = (0..r)
        .map(|j| v[j * ns..(j + 1) * ns].iter().zip(&s).map(|(a, b)| a * b).sum())
        .collect();
    let mut out = basis.predict_non_negative(&c);
    for (p, &x) in known {
        out[p[0] * n + p[1]] = x;
    }
    Ok((out, r, choice.fit.ridge, choice.cv_rmse))
}

/// The best map `a·x + b` (a ≥ 0) of a model's values `x` onto the
/// measurements `y`, and its RMSE; None when the model explains nothing
/// (no variation, or a negative relation).
fn affine_map(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64)> {
    let k = x.len() as f64;
    if x.len() < 3 {
        return None;
    }
    let (mx, my) = (x.iter().sum::<f64>() / k, y.iter().sum::<f64>() / k);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    if !(sxx > 0.0 && sxy > 0.0) {
        return None;
    }
    let a = sxy / sxx;
    let b = my - a * mx;
    let e = (x.iter().zip(y).map(|(xi, yi)| (a * xi + b - yi).powi(2)).sum::<f64>() / k).sqrt();
    e.is_finite().then_some((a, b, e))
}

/// The reference for the next round (see the module documentation):
/// the basis prediction and each of the slices' `models` that explains the
/// measurements at all, mapped onto them, weighted by 1 / error.
pub fn measured_reference(
    basis: &Arc<Basis>,
    layout: &Layout,
    known: &BTreeMap<[usize; 2], f64>,
    border: &[[usize; 2]],
    models: &GreedyModels,
    product: &[f64],
) -> Result<MeasuredReference, PlanError> {
    let n = layout.len();
    let (prediction, rank, ridge, cv) = basis_prediction(basis, layout, known, border)?;
    let measured: Vec<f64> = known.values().copied().collect();
    // (label, values, error on the measured pairs)
    let mut channels: Vec<(&str, Vec<f64>, f64)> = vec![("basis", prediction, cv)];
    for (label, m) in models.candidates(product) {
        let x: Vec<f64> = known.keys().map(|p| m[p[0] * n + p[1]]).collect();
        if let Some((a, b, e)) = affine_map(&x, &measured) {
            channels.push((label, m.iter().map(|v| a * v + b).collect(), e));
        }
    }
    // An exact fit (error 0) takes the whole weight; the floor keeps the division finite.
    let floor = 1e-12 * measured.iter().fold(0.0f64, |a, &b| a.max(b.abs())).max(1e-300);
    let best = channels.iter().map(|c| c.2.max(floor)).fold(f64::INFINITY, f64::min);
    let scale: Vec<f64> = channels.iter().map(|c| best / c.2.max(floor)).collect();
    let k = channels.len();
    let mut values = Vec::with_capacity(n * n * k);
    for t in 0..n * n {
        for (c, s) in channels.iter().zip(&scale) {
            values.push(c.1[t] * s);
        }
    }
    let record = serde_json::json!({
        "pairs": known.len(),
        "basis_rank": rank,
        "basis_ridge": ridge,
        "channels": channels
            .iter()
            .zip(&scale)
            .map(|(c, s)| serde_json::json!({"model": c.0, "error": c.2, "weight": s * s}))
            .collect::<Vec<_>>(),
    });
    Ok(MeasuredReference {
        values,
        channels: k,
        record,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::sampling::GreedyModel;
    use crate::SliceSet;

    /// A basis of two vectors over the UBO2003 pairs: a constant and a peak.
    pub(crate) fn two_vector_basis(layout: &Layout) -> (Arc<Basis>, Vec<f64>, Vec<f64>) {
        let np = layout.len() * layout.len();
        let flat = vec![1.0 / (np as f64).sqrt(); np];
        let peak: Vec<f64> = (0..np).map(|t| if t % 97 == 3 { 1.0 } else { 0.0 }).collect();
        let norm = peak.iter().map(|x| x * x).sum::<f64>().sqrt();
        let peak: Vec<f64> = peak.iter().map(|x| x / norm).collect();
        let vectors: Vec<f32> = (0..np).flat_map(|t| [flat[t] as f32, peak[t] as f32]).collect();
        let basis = Basis {
            layout: crate::plan::LayoutSpec::Named("ubo2003".into()),
            n_pairs: np,
            k: 2,
            vectors,
            singular_values: vec![2.0, 1.0],
            provenance: serde_json::json!({"name": "test"}),
        };
        (Arc::new(basis), flat, peak)
    }

    #[test]
    fn a_basis_that_spans_the_measurements_predicts_the_unmeasured_peaks() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        let (basis, flat, peak) = two_vector_basis(&layout);
        let truth: Vec<f64> = flat.iter().zip(&peak).map(|(f, p)| 3.0 * f + 2.0 * p).collect();
        // Every 5th pair measured: most peaks (every 97th pair) are not.
        let known: BTreeMap<[usize; 2], f64> = (0..n * n).step_by(5).map(|t| ([t / n, t % n], truth[t])).collect();
        let (pred, rank, _, cv) = basis_prediction(&basis, &layout, &known, &[]).unwrap();
        assert_eq!(rank, 2);
        assert!(cv < 1e-3, "{cv}");
        let worst = pred.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-3 * truth.iter().fold(0.0f64, |a, &b| a.max(b)), "{worst}");
        // Measured pairs are kept exactly.
        for (p, &x) in &known {
            assert_eq!(pred[p[0] * n + p[1]], x);
        }
    }

    #[test]
    fn the_slice_models_are_weighted_by_their_error_on_the_measurements() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        let (basis, flat, peak) = two_vector_basis(&layout);
        let truth: Vec<f64> = flat.iter().zip(&peak).map(|(f, p)| 3.0 * f + 2.0 * p).collect();
        let known: BTreeMap<[usize; 2], f64> = (0..n * n).step_by(5).map(|t| ([t / n, t % n], truth[t])).collect();
        let slices = SliceSet::from_values(&vec![1.0; 8 * 24]).unwrap();
        let models = GreedyModels::choose(GreedyModel::Slices, &slices, &layout);
        // A product model that is the truth plus a little noise-like error,
        // and one that runs against it.
        let good: Vec<f64> = truth
            .iter()
            .enumerate()
            .map(|(t, v)| v + 1e-3 * ((t % 7) as f64))
            .collect();
        let r = measured_reference(&basis, &layout, &known, &[], &models, &good).unwrap();
        assert_eq!(r.channels, 2);
        let ch = r.record["channels"].as_array().unwrap();
        assert_eq!(ch[0]["model"], "basis");
        assert_eq!(ch[1]["model"], "slices");
        // The basis fits exactly: it takes the weight 1, the model far less.
        assert_eq!(ch[0]["weight"], 1.0);
        assert!(ch[1]["weight"].as_f64().unwrap() < 1e-3, "{}", r.record);
        let against: Vec<f64> = truth.iter().map(|v| -v).collect();
        let r = measured_reference(&basis, &layout, &known, &[], &models, &against).unwrap();
        assert_eq!(r.channels, 1, "a model that runs against the measurements is dropped");
    }
}
