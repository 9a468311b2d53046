//! Learning a basis: the leading right singular vectors of a library of
//! pixel ABRDFs (one row per pixel and channel, every pair of the layout),
//! each row normalised to unit length so that bright pixels do not
//! outweigh dark ones (the prototype of issue 19 measured this).
//!
//! A randomised SVD (Halko, Martinsson, Tropp, SIAM Review 2011, §4.4,
//! with power iterations) keeps the cost at a few passes over the library:
//! the library matrix is m × n² (e.g. 9 000 × 6 561), while its Gram matrix
//! would be n² × n² and its full SVD far too slow.

use super::Basis;
use crate::dense::{gemm, jacobi_eigen, orthonormalize_columns};
use crate::layout::Layout;
use crate::plan::LayoutSpec;
use crate::PlanError;

/// Settings of [`learn`].
#[derive(Debug, Clone, Copy)]
pub struct LearnConfig {
    /// Basis vectors kept.
    pub k: usize,
    /// Extra random directions beyond k (accuracy of the trailing vectors).
    pub oversample: usize,
    /// Power iterations (accuracy when the spectrum decays slowly).
    pub power_iterations: usize,
    /// Seed of the random test matrix (the randomised SVD's Gaussian directions).
    pub seed: u64,
}

impl Default for LearnConfig {
    fn default() -> Self {
        Self {
            k: 128,
            oversample: 16,
            power_iterations: 3,
            seed: 1,
        }
    }
}

/// What [`learn`] saw.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct LearnStats {
    /// Rows used (pixel-channel ABRDFs with a non-zero norm).
    pub rows: usize,
    /// Rows skipped (all zero, or not finite).
    pub skipped: usize,
    /// Share of the library's energy (squared Frobenius norm) the k vectors capture.
    pub captured_energy: f64,
}

/// Learns a `cfg.k`-vector basis over `layout`'s pairs from `rows`
/// (row-major, `rows.len() / n²` rows of n² values each). Deterministic
/// for a given input and seed.
pub fn learn(layout: &Layout, rows: &[f32], cfg: LearnConfig) -> Result<(Basis, LearnStats), PlanError> {
    let n = layout.len();
    let np = n * n;
    if np == 0 || !rows.len().is_multiple_of(np) {
        return Err(PlanError::SizeMismatch(format!(
            "{} library values are not whole rows of {np} pairs",
            rows.len()
        )));
    }
    // Normalise rows; drop empty or broken ones.
    let mut a: Vec<f32> = Vec::with_capacity(rows.len());
    let mut skipped = 0;
    for r in rows.chunks_exact(np) {
        let norm2: f64 = r.iter().map(|&v| (v as f64) * (v as f64)).sum();
        if !norm2.is_finite() || norm2 <= 1e-30 {
            skipped += 1;
            continue;
        }
        let s = (1.0 / norm2.sqrt()) as f32;
        a.extend(r.iter().map(|&v| v * s));
    }
    let m = a.len() / np;
    let l = (cfg.k + cfg.oversample).min(m).min(np);
    if cfg.k == 0 || cfg.k > l {
        return Err(PlanError::InvalidArgument(format!(
            "cannot learn {} basis vectors from {m} usable library rows over {np} pairs",
            cfg.k
        )));
    }
    // Ω: n² × l standard normal (Box–Muller on a splitmix stream).
    let mut state = cfg.seed ^ 0x243F_6A88_85A3_08D3;
    let mut uniform = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut omega = vec![0f32; np * l];
    for v in omega.chunks_mut(2) {
        let (u1, u2) = (uniform().max(1e-300), uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        v[0] = (r * (std::f64::consts::TAU * u2).cos()) as f32;
        if v.len() > 1 {
            v[1] = (r * (std::f64::consts::TAU * u2).sin()) as f32;
        }
    }
    // Y = A Ω (m × l, row-major), then power iterations Y = A (Aᵀ Y).
    let mut y = vec![0f32; m * l];
    gemm(m, np, l, &a, (np, 1), &omega, (l, 1), &mut y, (l, 1));
    drop(omega);
    orthonormalize_columns(&mut y, m, l);
    let mut z = vec![0f32; np * l];
    for _ in 0..cfg.power_iterations {
        // Z = Aᵀ Y (n² × l): A read with swapped strides.
        gemm(np, m, l, &a, (1, np), &y, (l, 1), &mut z, (l, 1));
        orthonormalize_columns(&mut z, np, l);
        gemm(m, np, l, &a, (np, 1), &z, (l, 1), &mut y, (l, 1));
        orthonormalize_columns(&mut y, m, l);
    }
    // Bᵀ = Aᵀ Q (n² × l); the right singular vectors of B = QᵀA are
    // Bᵀ W Σ⁻¹ with BBᵀ = W Σ² Wᵀ (l × l, solved by Jacobi).
    gemm(np, m, l, &a, (1, np), &y, (l, 1), &mut z, (l, 1));
    let mut bbt = vec![0f64; l * l];
    for row in z.chunks_exact(l) {
        for i in 0..l {
            let ri = row[i] as f64;
            for j in i..l {
                bbt[i * l + j] += ri * row[j] as f64;
            }
        }
    }
    for i in 0..l {
        for j in 0..i {
            bbt[i * l + j] = bbt[j * l + i];
        }
    }
    let (eigenvalues, w) = jacobi_eigen(&bbt, l);
    let mut order: Vec<usize> = (0..l).collect();
    order.sort_by(|&i, &j| eigenvalues[j].total_cmp(&eigenvalues[i]));
    let k = cfg.k;
    let mut vectors = vec![0f32; np * k];
    let mut singular_values = Vec::with_capacity(k);
    for (col, &e) in order.iter().take(k).enumerate() {
        let sigma = eigenvalues[e].max(0.0).sqrt();
        singular_values.push(sigma);
        if sigma <= 0.0 {
            continue;
        }
        let mut v: Vec<f64> = z
            .chunks_exact(l)
            .map(|row| (0..l).map(|i| row[i] as f64 * w[i * l + e]).sum::<f64>() / sigma)
            .collect();
        // A fixed sign (the larger half positive) so the basis is reproducible.
        if v.iter().sum::<f64>() < 0.0 {
            v.iter_mut().for_each(|x| *x = -*x);
        }
        for (p, x) in v.into_iter().enumerate() {
            vectors[p * k + col] = x as f32;
        }
    }
    let captured = singular_values.iter().map(|s| s * s).sum::<f64>() / m as f64;
    let basis = Basis {
        layout: LayoutSpec::of(layout),
        n_pairs: np,
        k,
        vectors,
        singular_values,
        provenance: serde_json::json!({
            "method": "randomised SVD of unit-normalised pixel-channel ABRDFs",
            "rows": m,
            "seed": cfg.seed,
            "oversample": cfg.oversample,
            "power_iterations": cfg.power_iterations,
            "planner_version": crate::plan::PLANNER_VERSION,
        }),
    };
    Ok((
        basis,
        LearnStats {
            rows: m,
            skipped,
            captured_energy: captured,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows that are combinations of 3 fixed vectors: a 3-vector basis
    /// captures everything and reproduces every row.
    #[test]
    fn a_rank_three_library_is_captured_exactly() {
        let layout = Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)]).unwrap();
        let np = layout.len() * layout.len();
        let g = |j: usize, p: usize| ((p as f64 * (j + 1) as f64 * 0.37).sin() + 1.1 + j as f64) as f32;
        let rows: Vec<f32> = (0..40)
            .flat_map(|r| {
                let c = [1.0 + r as f32 * 0.1, (r as f32 * 0.7).sin(), 0.3 * (r % 5) as f32];
                (0..np).map(move |p| c[0] * g(0, p) + c[1] * g(1, p) + c[2] * g(2, p))
            })
            .collect();
        let cfg = LearnConfig {
            k: 3,
            oversample: 4,
            power_iterations: 2,
            seed: 3,
        };
        let (basis, stats) = learn(&layout, &rows, cfg).unwrap();
        assert!(stats.captured_energy > 0.9999, "{stats:?}");
        // Orthonormal columns.
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..np).map(|p| basis.row(p)[i] as f64 * basis.row(p)[j] as f64).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-4, "{i} {j} {d}");
            }
        }
        // Each row projects onto the basis without loss.
        for r in rows.chunks_exact(np).take(5) {
            let coef: Vec<f64> = (0..3)
                .map(|j| (0..np).map(|p| basis.row(p)[j] as f64 * r[p] as f64).sum())
                .collect();
            for p in 0..np {
                let v: f64 = (0..3).map(|j| coef[j] * basis.row(p)[j] as f64).sum();
                assert!(
                    (v - r[p] as f64).abs() < 1e-3 * (1.0 + r[p].abs() as f64),
                    "{v} {}",
                    r[p]
                );
            }
        }
        let again = learn(&layout, &rows, cfg).unwrap().0;
        assert_eq!(again, basis, "learning is deterministic");
    }

    #[test]
    fn bad_libraries_are_refused() {
        let layout = Layout::from_ring_spec("rings", &[(0.0, 1), (45.0, 4)]).unwrap();
        assert!(learn(&layout, &[1.0; 7], LearnConfig::default())
            .unwrap_err()
            .to_string()
            .contains("whole rows"));
        let e = learn(&layout, &[0.0; 50], LearnConfig::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 usable library rows"), "{e}");
    }
}
