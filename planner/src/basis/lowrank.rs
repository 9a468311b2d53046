//! The basis reconstruction as a low-rank linear operator.
//!
//! With Bₘ the basis rows of the measured pairs (n × r) and the ridge fit
//! `c = (BₘᵀBₘ + λI)⁻¹ Bₘᵀ s = V s` (V: r × n), the basis predicts every
//! pair as `B c`. Beside an interpolation W of the fit's residual
//! `s − Bₘ c` (basis+residual) that is
//!
//! `x = W s + (B − W Bₘ) V s = W s + U (V s)`,
//!
//! and for the basis alone W selects the measured pairs (so they are kept
//! exactly) and the same formula holds: at a measured pair W's row is the
//! identity and U's row is zero. U is targets × r; applying both costs
//! about r · (n + n²) per pixel and channel, two thin matrix products.

use super::BasisFit;
use crate::dense::{cholesky, cholesky_solve};
use crate::PlanError;

/// `U` (targets × rank) and `V` (rank × samples), row-major.
#[derive(Debug, Clone)]
pub struct LowRank {
    /// The rank r (the fit's rank, at most the basis's k).
    pub rank: usize,
    /// `U`: targets × rank, row-major.
    pub u: Vec<f32>,
    /// `V`: rank × samples, row-major (the ridge coefficients map).
    pub v: Vec<f32>,
    /// `U` packed for the tiled kernel ([`super::kernel::pack`]).
    packed: Vec<f32>,
}

impl LowRank {
    /// From `U` (targets × rank) and `V` (rank × samples), row-major.
    pub fn new(rank: usize, u: Vec<f32>, v: Vec<f32>) -> Self {
        let packed = super::kernel::pack(&u, u.len() / rank.max(1), rank);
        Self { rank, u, v, packed }
    }

    /// Targets (rows of `U`).
    pub fn n_targets(&self) -> usize {
        self.u.len() / self.rank.max(1)
    }

    /// `out = coef · Uᵀ` (with `add`, `out += coef · Uᵀ`) over every target
    /// ([`super::kernel::product`]).
    pub fn product(&self, coef: &[f32], ch: usize, out: &mut [f32], add: bool) {
        super::kernel::product(&self.packed, self.n_targets(), self.rank, coef, ch, out, add);
    }
}

/// The ridge coefficients map `V = (BₘᵀBₘ + λI)⁻¹ Bₘᵀ` (rank × samples,
/// row-major, f64) for the measured pair indices `pairs` (`light · n + view`).
pub fn ridge_map(fit: &BasisFit, pairs: &[usize]) -> Result<Vec<f64>, PlanError> {
    let (b, r, ns) = (&fit.basis, fit.rank.min(fit.basis.k), pairs.len());
    if r == 0 || ns == 0 {
        return Err(PlanError::InvalidArgument(
            "a basis fit needs at least one vector and one measured pair".into(),
        ));
    }
    if let Some(&p) = pairs.iter().find(|&&p| p >= b.n_pairs) {
        return Err(PlanError::InvalidPlan(format!(
            "pair index {p} is outside the basis's {} pairs",
            b.n_pairs
        )));
    }
    let mut g = vec![0f64; r * r];
    for &p in pairs {
        let row = &b.row(p)[..r];
        for i in 0..r {
            let ri = row[i] as f64;
            for j in 0..=i {
                g[i * r + j] += ri * row[j] as f64;
            }
        }
    }
    for i in 0..r {
        for j in 0..i {
            g[j * r + i] = g[i * r + j];
        }
    }
    let trace: f64 = (0..r).map(|i| g[i * r + i]).sum();
    let lambda = (fit.ridge.max(0.0) * trace / r as f64).max(1e-12 * trace.max(1e-300));
    for i in 0..r {
        g[i * r + i] += lambda;
    }
    let l = cholesky(&g, r).ok_or_else(|| {
        PlanError::Interpolation(format!(
            "the basis fit's normal matrix (rank {r}, {ns} pairs, ridge {}) is not positive definite",
            fit.ridge
        ))
    })?;
    let mut v = vec![0f64; r * ns];
    let mut col = vec![0f64; r];
    for (s, &p) in pairs.iter().enumerate() {
        for (c, &x) in col.iter_mut().zip(&b.row(p)[..r]) {
            *c = x as f64;
        }
        cholesky_solve(&l, r, &mut col);
        for j in 0..r {
            v[j * ns + s] = col[j];
        }
    }
    Ok(v)
}

/// The low-rank part for an operator whose sparse part has rows `w_row(t)`
/// = (sample indices, weights) over the measured `pairs`, for targets
/// `0..n_targets` (every pair of the basis, HU row-major).
pub fn compile<'a>(
    fit: &BasisFit,
    pairs: &[usize],
    n_targets: usize,
    w_row: impl Fn(usize) -> (&'a [u32], &'a [f64]),
) -> Result<LowRank, PlanError> {
    let b = &fit.basis;
    if n_targets != b.n_pairs {
        return Err(PlanError::SizeMismatch(format!(
            "{n_targets} targets for a basis over {} pairs",
            b.n_pairs
        )));
    }
    let r = fit.rank.min(b.k);
    let v = ridge_map(fit, pairs)?;
    let mut u = vec![0f32; n_targets * r];
    let mut acc = vec![0f64; r];
    for t in 0..n_targets {
        for (a, &x) in acc.iter_mut().zip(&b.row(t)[..r]) {
            *a = x as f64;
        }
        let (cols, weights) = w_row(t);
        for (&s, &w) in cols.iter().zip(weights) {
            for (a, &x) in acc.iter_mut().zip(&b.row(pairs[s as usize])[..r]) {
                *a -= w * x as f64;
            }
        }
        for (o, &a) in u[t * r..(t + 1) * r].iter_mut().zip(&acc) {
            // At a measured pair this is x − 1·x = 0 exactly, so the
            // measured value comes back unchanged.
            *o = a as f32;
        }
    }
    Ok(LowRank::new(r, u, v.iter().map(|&x| x as f32).collect()))
}
