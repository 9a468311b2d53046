//! A learned basis fitted to the slices alone: what the one-shot plan can
//! know of the ABRDF beyond the slices' own models, before anything else
//! is measured.
//!
//! Why: the slices' models (the product model, the fitted lobe) only
//! extrapolate what the slices show, so a highlight that runs off both
//! slice lines (the weaves') is invisible to them, and the one-shot plan
//! there got 13 % of the ceiling's gain or less. A basis learned from other
//! materials carries how ABRDFs co-vary between the directions the slices
//! hold and those they do not. Each slice value is a fixed linear
//! combination of HU pairs (its cut weights, [`SliceSet::cut_weights`]),
//! so the fit is a ridge least-squares problem in the basis coefficients:
//! `min ‖W B_r c − s‖² + λ ‖c‖²`, `W` the cut weights, `s` the slices.
//! Rank and ridge are chosen by 5-fold cross-validation over the distinct
//! slice directions, on the same grids as the basis reconstruction.

use std::sync::Arc;

use super::budget::lattice;
use super::greedy::Reference;
use super::priors::basis_share;
use super::slices::{slice_directions, SliceKind, SliceSet};
use crate::basis::{Basis, RANKS, RIDGES};
use crate::interp::Interpolation;
use crate::layout::Layout;
use crate::PlanError;

/// The basis fitted to the slices: its prediction of the mean ABRDF at
/// every HU pair, and what the fit chose.
#[derive(Debug, Clone)]
pub struct SliceBasisFit {
    /// `n × n`, HU order, negatives clamped to 0.
    pub prediction: Vec<f64>,
    /// Basis vectors used.
    pub rank: usize,
    /// Relative ridge (λ = ridge · tr(AᵀA) / rank).
    pub ridge: f64,
    /// Cross-validated RMSE at the slice directions.
    pub cv_rmse: f64,
    /// RMS of the slice values, for scale.
    pub slice_rms: f64,
    /// [`low_contrast_fit`]: the product model's relative lattice error at
    /// the plan's size (NaN from [`fit_slices`] alone).
    pub product_lattice_error: f64,
    /// [`low_contrast_fit`]: the greedy share it gives the basis
    /// ([`super::priors::basis_share`]; 0 from [`fit_slices`] alone).
    pub structure_weight: f64,
}

/// The basis channel's RMS beside the slices' models (each of those at unit
/// RMS or the product model alone): where the contrast does not trust the
/// product model the basis leads. Measured on the weaves
/// (docs/results/2026-12-18-slice-basis.md): 1× 59/51 % of the ceiling on
/// weave-gold-32 at 1312/1968 pairs, 3× 68/55 %, the basis alone (100×) 70/57 %;
/// 3× keeps the product model's say where the basis has no evidence.
pub const BASIS_CHANNEL_WEIGHT: f64 = 3.0;

/// `values` (`ch` channels per pair) with the basis `prediction` beside
/// them as one more channel, scaled to [`BASIS_CHANNEL_WEIGHT`] × their RMS.
pub fn beside(values: &[f64], ch: usize, prediction: &[f64]) -> Vec<f64> {
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let scale = BASIS_CHANNEL_WEIGHT * rms(values) / rms(prediction).max(1e-300);
    let mut out = Vec::with_capacity(prediction.len() * (ch + 1));
    for (t, &p) in prediction.iter().enumerate() {
        out.extend_from_slice(&values[t * ch..(t + 1) * ch]);
        out.push(p * scale);
    }
    out
}

/// [`fit_slices`], with the greedy share the basis gets on a low-contrast
/// material: [`super::priors::basis_share`] of the fit's relative
/// cross-validated error and of the relative error of interpolating the
/// slices' `product` model (HU order) from a lattice of `budget` pairs.
pub fn low_contrast_fit(
    basis: &Arc<Basis>,
    layout: &Layout,
    slices: &SliceSet,
    product: &[f64],
    budget: usize,
    interpolation: Interpolation,
) -> Result<SliceBasisFit, PlanError> {
    let mut fit = fit_slices(basis, layout, slices)?;
    let n = layout.len();
    let reference = Reference {
        n,
        ch: 1,
        values: product,
        weights: None,
    };
    let sq = reference.error(&lattice(n, budget), interpolation)?;
    let total: f64 = product.iter().map(|v| v * v).sum();
    fit.product_lattice_error = if total > 0.0 { (sq / total).sqrt() } else { 0.0 };
    fit.structure_weight = basis_share(fit.relative_error(), fit.product_lattice_error);
    Ok(fit)
}

impl SliceBasisFit {
    /// What the plan records.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "rank": self.rank,
            "ridge": self.ridge,
            "cv_rmse": self.cv_rmse,
            "relative_cv_rmse": self.relative_error(),
            "product_lattice_error": self.product_lattice_error,
            "structure_weight": self.structure_weight,
        })
    }

    /// Whether the greedy places on it beside a product model of share
    /// `model_weight`: its share is larger and it predicts anything at all.
    pub fn used(&self, model_weight: f64) -> bool {
        self.structure_weight > model_weight && self.prediction.iter().any(|&v| v > 0.0)
    }

    /// The cross-validated error relative to the slices' RMS.
    pub fn relative_error(&self) -> f64 {
        if self.slice_rms > 0.0 {
            self.cv_rmse / self.slice_rms
        } else {
            f64::INFINITY
        }
    }
}

/// `AᵀA` (`k × k`, row-major) and `Aᵀs`.
type NormalEquations = (Vec<f64>, Vec<f64>);

/// The normal equations of the rows `rows` of `a` (`m × k`): `AᵀA` (`k × k`)
/// and `Aᵀs`. A rank-r fit takes their leading block, so one product serves
/// every rank and ridge.
fn normal_equations(a: &[f64], k: usize, s: &[f64], rows: &[usize]) -> NormalEquations {
    let mut g = vec![0.0; k * k];
    let mut rhs = vec![0.0; k];
    for &i in rows {
        let row = &a[i * k..(i + 1) * k];
        for p in 0..k {
            rhs[p] += row[p] * s[i];
            for q in 0..=p {
                g[p * k + q] += row[p] * row[q];
            }
        }
    }
    for p in 0..k {
        for q in 0..p {
            g[q * k + p] = g[p * k + q];
        }
    }
    (g, rhs)
}

/// Ridge coefficients of rank `r` from normal equations of size `k`
/// (λ = `rel` · tr / r over the leading block).
fn ridge(normal: &NormalEquations, k: usize, r: usize, rel: f64) -> Option<Vec<f64>> {
    let (g_full, rhs_full) = normal;
    let mut g: Vec<f64> = (0..r).flat_map(|p| g_full[p * k..p * k + r].iter().copied()).collect();
    let trace: f64 = (0..r).map(|p| g[p * r + p]).sum();
    let lambda = (rel * trace / r as f64).max(1e-300);
    for p in 0..r {
        g[p * r + p] += lambda;
    }
    let l = crate::dense::cholesky(&g, r)?;
    let mut x = rhs_full[..r].to_vec();
    crate::dense::cholesky_solve(&l, r, &mut x);
    Some(x)
}

/// Fits `basis` to the slices (see the module documentation). Errors when
/// the basis is for another layout or the slices carry nothing to fit.
pub fn fit_slices(basis: &Arc<Basis>, layout: &Layout, slices: &SliceSet) -> Result<SliceBasisFit, PlanError> {
    basis.check_layout(layout)?;
    let n = layout.len();
    let k = basis.k;
    let weights = SliceSet::cut_weights(layout)?;
    const FOLDS: usize = 5;
    // Distinct slice directions: the diagonal's k = 0 and 12 repeat the axial's.
    let mut a = Vec::new();
    let mut s = Vec::new();
    let mut fold_of = Vec::new();
    for (d, w) in slice_directions().iter().zip(&weights) {
        if d.kind == SliceKind::Diagonal && d.k % 12 == 0 {
            continue;
        }
        let mut row = vec![0.0f64; k];
        for &((l, v), c) in w {
            for (x, &b) in row.iter_mut().zip(basis.row(l * n + v)) {
                *x += c * b as f64;
            }
        }
        a.extend(row);
        // Folds interleave along the slices, so each holds every elevation
        // pair. (Holding out a whole elevation pair instead predicted the
        // truth better on most materials but placed worse on the weaves,
        // docs/results/2026-12-18-slice-basis.md.)
        fold_of.push(s.len() % FOLDS);
        s.push(match d.kind {
            SliceKind::Axial => slices.axial[d.elevation][d.k],
            SliceKind::Diagonal => slices.diagonal[d.elevation][d.k],
        });
    }
    let m = s.len();
    // Scaled by the largest value first, so tiny (but valid) slices do not underflow.
    let top = s.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let slice_rms = if top > 0.0 {
        top * (s.iter().map(|x| (x / top).powi(2)).sum::<f64>() / m as f64).sqrt()
    } else {
        0.0
    };
    if slice_rms <= 0.0 || !slice_rms.is_finite() {
        return Err(PlanError::InvalidArgument(
            "the slices are all zero: nothing to fit a basis to".into(),
        ));
    }
    let all: Vec<usize> = (0..m).collect();
    let folds: Vec<(Vec<usize>, NormalEquations)> = (0..FOLDS)
        .map(|f| {
            let train: Vec<usize> = all.iter().copied().filter(|&i| fold_of[i] != f).collect();
            let held: Vec<usize> = all.iter().copied().filter(|&i| fold_of[i] == f).collect();
            (held, normal_equations(&a, k, &s, &train))
        })
        .collect();
    let mut best: Option<(f64, usize, f64)> = None;
    let mut ranks: Vec<usize> = RANKS.iter().map(|&r| r.min(k)).collect();
    ranks.dedup();
    for &r in &ranks {
        for &rel in RIDGES {
            let mut sq = 0.0;
            let mut ok = true;
            for (held, normal) in &folds {
                let Some(c) = ridge(normal, k, r, rel) else {
                    ok = false;
                    break;
                };
                for &i in held {
                    let p: f64 = a[i * k..i * k + r].iter().zip(&c).map(|(x, y)| x * y).sum();
                    sq += (p.max(0.0) - s[i]).powi(2);
                }
            }
            let e = (sq / m as f64).sqrt();
            if ok && best.is_none_or(|b| e < b.0) {
                best = Some((e, r, rel));
            }
        }
    }
    let (cv_rmse, rank, rel) =
        best.ok_or_else(|| PlanError::InvalidArgument("the basis fit to the slices is singular".into()))?;
    let c = ridge(&normal_equations(&a, k, &s, &all), k, rank, rel)
        .ok_or_else(|| PlanError::InvalidArgument("the basis fit to the slices is singular".into()))?;
    let prediction = basis.predict_non_negative(&c);
    Ok(SliceBasisFit {
        prediction,
        rank,
        ridge: rel,
        cv_rmse,
        slice_rms,
        product_lattice_error: f64::NAN,
        structure_weight: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::super::priors::structure_weight;
    use super::*;

    #[test]
    fn a_basis_that_spans_the_material_predicts_it_from_the_slices() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        // A basis of two vectors every slice sees: a constant and a ramp over
        // the view index (orthogonalised, normalised).
        let np = n * n;
        let flat = vec![1.0 / (np as f64).sqrt(); np];
        let ramp: Vec<f64> = (0..np).map(|t| (t % n) as f64).collect();
        let mean = ramp.iter().sum::<f64>() / np as f64;
        let norm = ramp.iter().map(|x| (x - mean).powi(2)).sum::<f64>().sqrt();
        let ramp: Vec<f64> = ramp.iter().map(|x| (x - mean) / norm).collect();
        let basis = Arc::new(Basis {
            layout: crate::plan::LayoutSpec::Named("ubo2003".into()),
            n_pairs: np,
            k: 2,
            vectors: (0..np).flat_map(|t| [flat[t] as f32, ramp[t] as f32]).collect(),
            singular_values: vec![2.0, 1.0],
            provenance: serde_json::json!({"name": "test"}),
        });
        // A material in the basis's span: the slices determine it.
        let truth: Vec<f64> = flat.iter().zip(&ramp).map(|(f, r)| 300.0 * f + 0.5 * r).collect();
        let hu = crate::abrdf::AbrdfImage::new(n, n, truth.clone()).unwrap();
        let slices = SliceSet::cut_from_hu(&hu, &layout).unwrap();
        let fit = fit_slices(&basis, &layout, &slices).unwrap();
        assert_eq!(fit.rank, 2);
        assert!(fit.relative_error() < 1e-3, "{:?}", fit.summary());
        let top = truth.iter().fold(0.0f64, |a, &b| a.max(b));
        let worst = fit
            .prediction
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3 * top, "{worst} of {top}");
        // A basis for another layout is refused.
        let other = Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 24), (75.0, 24)]).unwrap();
        assert!(fit_slices(&basis, &other, &slices).is_err());
    }

    #[test]
    fn the_basis_goes_beside_the_models_at_three_times_their_rms() {
        // Two pairs, two channels at RMS 1; the prediction's RMS is √2.
        let out = beside(&[1.0, 1.0, 1.0, 1.0], 2, &[2.0, 0.0]);
        let s = BASIS_CHANNEL_WEIGHT / 2f64.sqrt();
        let want = [1.0, 1.0, 2.0 * s, 1.0, 1.0, 0.0];
        for (a, b) in out.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{out:?}");
        }
        assert_eq!(out.len(), 6);
    }

    #[test]
    fn the_basis_share_grows_with_the_structure_a_lattice_misses() {
        assert_eq!(structure_weight(0.05), 0.0);
        assert!((structure_weight(0.15) - 0.5).abs() < 1e-12);
        assert_eq!(structure_weight(0.3), 1.0);
        assert_eq!(structure_weight(f64::NAN), 0.0);
    }

    #[test]
    fn a_low_contrast_plan_without_a_basis_falls_back_and_says_so() {
        let layout = Layout::ubo2003();
        let slices = SliceSet::from_values(&vec![0.3; slice_directions().len()]).unwrap();
        let cfg = crate::PlannerConfig::default();
        let (plan, _) = crate::plan_from_slices(&slices, &layout, &cfg).unwrap();
        let sb = &plan.parameters["slice_basis"];
        assert_eq!(sb["used"], false, "{sb}");
        assert!(sb["fallback"].as_str().unwrap().contains("no basis"), "{sb}");
        assert_eq!(plan.parameters["greedy_on"], "slices");
        // With a basis, a flat material shows no structure: the lattice keeps the share.
        let (basis, _, _) = crate::sampling::measured_model::tests::two_vector_basis(&layout);
        let cfg = crate::PlannerConfig {
            adaptive_basis: Some(crate::SharedBasis(basis)),
            ..cfg
        };
        let (with, _) = crate::plan_from_slices(&slices, &layout, &cfg).unwrap();
        assert_eq!(with.parameters["slice_basis"]["used"], false, "{}", with.parameters);
        assert_eq!(with.parameters["slice_basis"]["structure_weight"], 0.0);
        assert_eq!(with.pairs, plan.pairs);
        // The lattice variant records no slice basis at all.
        let cfg = crate::PlannerConfig {
            low_contrast_model: crate::LowContrastModel::Lattice,
            ..cfg
        };
        let (old, _) = crate::plan_from_slices(&slices, &layout, &cfg).unwrap();
        assert!(old.parameters["slice_basis"].is_null());
        assert_eq!(old.pairs, plan.pairs);
    }

    #[test]
    fn low_contrast_slices_with_structure_place_on_the_basis() {
        // A material whose value swings with φi + φv: flat on the diagonal
        // slices (φi + φv = 180°, no contrast at θi = θv), a strong swing on
        // the axial ones (zero at k = 0 and 12, where they cross the
        // diagonal). The product model shows structure a lattice misses and
        // the contrast does not trust it.
        let layout = Layout::ubo2003();
        let n = layout.len();
        let np = n * n;
        let swing: Vec<f64> = (0..np)
            .map(|t| {
                let (l, v) = (&layout.directions[t / n], &layout.directions[t % n]);
                ((l.phi_deg + v.phi_deg - 180.0).to_radians() / 2.0).sin().powi(8)
            })
            .collect();
        let truth: Vec<f64> = swing.iter().map(|s| 1.0 + 4.0 * s).collect();
        let hu = crate::abrdf::AbrdfImage::new(n, n, truth).unwrap();
        let slices = SliceSet::cut_from_hu(&hu, &layout).unwrap();
        // A basis that spans it (a constant and the swing) predicts the
        // slices it did not see: it gets the greedy's share.
        let flat = vec![1.0 / (np as f64).sqrt(); np];
        let mean = swing.iter().sum::<f64>() / np as f64;
        let norm = swing.iter().map(|x| (x - mean).powi(2)).sum::<f64>().sqrt();
        let spanning = Arc::new(Basis {
            layout: crate::plan::LayoutSpec::Named("ubo2003".into()),
            n_pairs: np,
            k: 2,
            vectors: (0..np)
                .flat_map(|t| [flat[t] as f32, ((swing[t] - mean) / norm) as f32])
                .collect(),
            singular_values: vec![2.0, 1.0],
            provenance: serde_json::json!({"name": "test"}),
        });
        // One that does not (a constant and isolated peaks) predicts them
        // worse than a lattice of the plan's size would: no share.
        let (missing, _, _) = crate::sampling::measured_model::tests::two_vector_basis(&layout);
        let cfg = crate::PlannerConfig {
            adaptive_basis: Some(crate::SharedBasis(missing)),
            ..crate::PlannerConfig::default()
        };
        let (without, _) = crate::plan_from_slices(&slices, &layout, &cfg).unwrap();
        let sb = &without.parameters["slice_basis"];
        assert!(
            sb["relative_cv_rmse"].as_f64().unwrap() > sb["product_lattice_error"].as_f64().unwrap(),
            "{sb}"
        );
        assert_eq!(sb["structure_weight"], 0.0, "{sb}");
        assert_eq!(sb["used"], false, "{sb}");
        let cfg = crate::PlannerConfig {
            adaptive_basis: Some(crate::SharedBasis(spanning)),
            ..cfg
        };
        let (plan, _) = crate::plan_from_slices(&slices, &layout, &cfg).unwrap();
        let sb = &plan.parameters["slice_basis"];
        assert!(
            plan.parameters["model_weight"].as_f64().unwrap() < 1.0,
            "{}",
            plan.parameters
        );
        assert!(sb["relative_cv_rmse"].as_f64().unwrap() < 1e-3, "{sb}");
        assert_eq!(sb["structure_weight"], 1.0, "{sb}");
        assert_eq!(sb["used"], true, "{sb}");
        assert!(plan.parameters["greedy_on"].as_str().unwrap().ends_with("+basis"));
        assert_eq!(sb["basis"]["name"], "test");
        assert_eq!(sb["basis"]["fnv1a64"].as_str().unwrap().len(), 16);
        // The lattice variant keeps the contrast's share and records no basis.
        let old = crate::plan_from_slices(
            &slices,
            &layout,
            &crate::PlannerConfig {
                low_contrast_model: crate::LowContrastModel::Lattice,
                ..cfg
            },
        )
        .unwrap()
        .0;
        assert!(old.parameters["slice_basis"].is_null());
        assert_eq!(old.pairs.len(), plan.pairs.len());
        assert_ne!(old.pairs, plan.pairs, "the basis's share placed other pairs");
    }

    #[test]
    fn zero_slices_are_refused() {
        let layout = Layout::ubo2003();
        let (basis, _, _) = crate::sampling::measured_model::tests::two_vector_basis(&layout);
        let slices = SliceSet::from_values(&vec![0.0; slice_directions().len()]).unwrap();
        assert!(fit_slices(&basis, &layout, &slices).is_err());
    }
}
