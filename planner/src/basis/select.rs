//! The rank and ridge weight of a basis fit, chosen for one material by
//! cross-validation over its measured pairs: the fewest vectors do not
//! span a sharp material, the most overfit a sparse plan; the ridge keeps
//! vectors the plan barely sees from swinging. Each candidate (rank,
//! ridge) predicts held-out measured pairs from the rest; the lowest
//! held-out RMSE wins.

use std::sync::Arc;

use rayon::prelude::*;

use super::{Basis, BasisFit};
use crate::dense::{cholesky, cholesky_solve};
use crate::layout::Layout;
use crate::plan::SamplingPlan;
use crate::PlanError;

/// Candidate ranks (those above the basis's k are skipped).
pub const RANKS: &[usize] = &[8, 16, 24, 32, 48, 64, 96, 128];
/// Candidate relative ridge weights (λ = ridge · tr(BₘᵀBₘ) / rank).
pub const RIDGES: &[f64] = &[1e-5, 1e-4, 1e-3, 1e-2, 1e-1];
const FOLDS: usize = 5;
const MAX_PIXELS: usize = 256;

/// The chosen fit and what the cross-validation measured.
#[derive(Debug, Clone)]
pub struct FitChoice {
    /// The chosen fit (basis, rank, ridge).
    pub fit: BasisFit,
    /// Held-out RMSE of the chosen (rank, ridge), linear units.
    pub cv_rmse: f64,
    /// Every candidate: (rank, ridge, held-out RMSE).
    pub grid: Vec<(usize, f64, f64)>,
}

/// Chooses the rank and ridge of `basis` for `plan` from the measured
/// samples (pixels × plan pairs × 3, pixel-major; `pixels` pixels).
pub fn choose_fit(
    basis: Arc<Basis>,
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
) -> Result<FitChoice, PlanError> {
    basis.check_layout(layout)?;
    let n = layout.len();
    let ns = plan.pairs.len();
    if samples.len() != pixels * ns * 3 || pixels == 0 {
        return Err(PlanError::SizeMismatch(format!(
            "{} sample values for {pixels} pixels × {ns} planned pairs × 3 channels",
            samples.len()
        )));
    }
    let index: Vec<usize> = plan.pairs.iter().map(|p| p[0] * n + p[1]).collect();
    let mandatory: std::collections::BTreeSet<[usize; 2]> = plan.mandatory.iter().copied().collect();
    let candidates: Vec<usize> = (0..ns).filter(|&i| !mandatory.contains(&plan.pairs[i])).collect();
    if candidates.len() < FOLDS {
        return Err(PlanError::InvalidArgument(format!(
            "{} measured pairs outside the border: too few to choose a basis fit by {FOLDS}-fold cross-validation",
            candidates.len()
        )));
    }
    let ranks: Vec<usize> = RANKS.iter().copied().filter(|&r| r <= basis.k).collect();
    let ranks = if ranks.is_empty() { vec![basis.k] } else { ranks };
    let rmax = *ranks.iter().max().expect("non-empty");
    let step = pixels.div_ceil(MAX_PIXELS).max(1);
    let picked: Vec<usize> = (0..pixels).step_by(step).collect();
    let q = picked.len() * 3; // right-hand sides: pixel-channels
    let value = |qi: usize, s: usize| samples[(picked[qi / 3] * ns + s) * 3 + qi % 3] as f64;

    // Per fold: squared error and count of every (rank, ridge).
    let per_fold: Vec<Vec<(f64, usize)>> = (0..FOLDS)
        .into_par_iter()
        .map(|f| {
            let held: Vec<usize> = candidates.iter().copied().skip(f).step_by(FOLDS).collect();
            let is_held: std::collections::HashSet<usize> = held.iter().copied().collect();
            let train: Vec<usize> = (0..ns).filter(|i| !is_held.contains(i)).collect();
            let mut g = vec![0f64; rmax * rmax];
            let mut rhs = vec![0f64; rmax * q];
            for &s in &train {
                let row = &basis.row(index[s])[..rmax];
                // The lower triangle only (mirrored below): the same products
                // in the same order, so the same bits at half the work.
                for i in 0..rmax {
                    let ri = row[i] as f64;
                    for j in 0..=i {
                        g[i * rmax + j] += ri * row[j] as f64;
                    }
                }
                for qi in 0..q {
                    let v = value(qi, s);
                    for i in 0..rmax {
                        rhs[i * q + qi] += row[i] as f64 * v;
                    }
                }
            }
            for i in 0..rmax {
                for j in 0..i {
                    g[j * rmax + i] = g[i * rmax + j];
                }
            }
            let mut out = Vec::with_capacity(ranks.len() * RIDGES.len());
            for &r in &ranks {
                let mut gr: Vec<f64> = (0..r * r).map(|k| g[(k / r) * rmax + k % r]).collect();
                let trace: f64 = (0..r).map(|i| gr[i * r + i]).sum();
                for &ridge in RIDGES {
                    let lambda = (ridge * trace / r as f64).max(1e-12 * trace.max(1e-300));
                    for i in 0..r {
                        gr[i * r + i] += lambda;
                    }
                    let Some(l) = cholesky(&gr, r) else {
                        out.push((f64::INFINITY, 1));
                        for i in 0..r {
                            gr[i * r + i] -= lambda;
                        }
                        continue;
                    };
                    for i in 0..r {
                        gr[i * r + i] -= lambda;
                    }
                    let (mut se, mut count) = (0.0, 0usize);
                    let mut c = vec![0f64; r];
                    for qi in 0..q {
                        for i in 0..r {
                            c[i] = rhs[i * q + qi];
                        }
                        cholesky_solve(&l, r, &mut c);
                        for &h in &held {
                            let row = basis.row(index[h]);
                            let pred: f64 = (0..r).map(|i| row[i] as f64 * c[i]).sum::<f64>().max(0.0);
                            let d = pred - value(qi, h);
                            se += d * d;
                            count += 1;
                        }
                    }
                    out.push((se, count));
                }
            }
            out
        })
        .collect();
    let mut grid = Vec::new();
    let mut best = (f64::INFINITY, ranks[0], RIDGES[0]);
    for (ci, (&r, &ridge)) in ranks
        .iter()
        .flat_map(|r| RIDGES.iter().map(move |l| (r, l)))
        .enumerate()
    {
        let (se, count) = per_fold
            .iter()
            .fold((0.0, 0usize), |(a, b), f| (a + f[ci].0, b + f[ci].1));
        let rmse = (se / count.max(1) as f64).sqrt();
        grid.push((r, ridge, rmse));
        if rmse < best.0 {
            best = (rmse, r, ridge);
        }
    }
    if !best.0.is_finite() {
        return Err(PlanError::Interpolation(
            "no basis fit of this plan is well posed (every normal matrix was singular)".into(),
        ));
    }
    Ok(FitChoice {
        fit: BasisFit {
            basis,
            rank: best.1,
            ridge: best.2,
        },
        cv_rmse: best.0,
        grid,
    })
}

/// [`choose_fit`] with the rank and/or the ridge fixed where given (the
/// other chosen by cross-validation among the candidates with the fixed
/// value; both given: no cross-validation, no samples read).
pub fn choose_fit_with(
    basis: Arc<Basis>,
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    rank: Option<usize>,
    ridge: Option<f64>,
) -> Result<BasisFit, PlanError> {
    if let Some(r) = rank {
        if !(1..=basis.k).contains(&r) {
            return Err(PlanError::InvalidArgument(format!(
                "basis rank {r} is outside 1..={} (the basis's vectors)",
                basis.k
            )));
        }
    }
    if let Some(l) = ridge {
        if !(l.is_finite() && l >= 0.0) {
            return Err(PlanError::InvalidArgument(format!(
                "basis ridge {l} must be a non-negative number"
            )));
        }
    }
    if let (Some(rank), Some(ridge)) = (rank, ridge) {
        basis.check_layout(layout)?;
        return Ok(BasisFit { basis, rank, ridge });
    }
    let choice = choose_fit(basis, layout, plan, samples, pixels)?;
    let best = choice
        .grid
        .iter()
        .filter(|g| rank.is_none_or(|r| g.0 == r) && ridge.is_none_or(|l| g.1 == l))
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .copied();
    Ok(match best {
        Some((rank, ridge, _)) => BasisFit {
            basis: choice.fit.basis,
            rank,
            ridge,
        },
        // A fixed value off the candidate grid: keep it, choose the other.
        None => BasisFit {
            rank: rank.unwrap_or(choice.fit.rank),
            ridge: ridge.unwrap_or(choice.fit.ridge),
            basis: choice.fit.basis,
        },
    })
}
