//! From four measured slice pairs to an approximate ABRDF (SPEC §5.1–5.2).
//!
//! **Slice interpolation.** The (A, D) pairs measured at θ ∈ {30°, 75°}²
//! are interpolated bilinearly in (θi, θv). Elevations outside [30°, 75°]
//! (0° and 15° in UBO2003) are *clamped* to 30°: linear extrapolation from
//! the 30°→75° trend can go negative or explode for the strongly
//! elevation-dependent highlights, while the near-normal rings are
//! closest to the 30° measurement.
//!
//! **Product model.** In an AU block write each position (a, b) as
//! `(u + s, u + 12 − s)`: u is the position along the axial line, s the
//! offset across it (taken in (−6, 6]). The approximation is
//! `R(u, s) = A(u) · [(1 − β) D(s)/D(0) + β D(12 + s)/D(12)]`,
//! where β is u's circular distance from 0 in units of 12 (0 at u = 0,
//! 1 at u = 12): the diagonal slice gives the profile across the highlight
//! at the two crossings, blended along the axial line. It reproduces both
//! slices exactly (c = D(0) = A(0) or D(12) = A(12) normalises).

use super::slices::{SliceSet, ELEVATIONS, STEPS};
use crate::abrdf::{AbrdfImage, AuGrid};
use crate::layout::Layout;
use crate::PlanError;

/// Bilinear weights of the four measured elevation pairs at (θi, θv), with
/// elevations clamped to [30°, 75°].
pub fn elevation_weights(theta_i: f64, theta_v: f64) -> [f64; 4] {
    let t = |x: f64| ((x.clamp(30.0, 75.0) - 30.0) / 45.0).clamp(0.0, 1.0);
    let (u, v) = (t(theta_i), t(theta_v));
    // ELEVATIONS order: (30,30), (30,75), (75,30), (75,75).
    [(1.0 - u) * (1.0 - v), (1.0 - u) * v, u * (1.0 - v), u * v]
}

/// The slices interpolated to an elevation pair.
pub fn slices_at(slices: &SliceSet, theta_i: f64, theta_v: f64) -> ([f64; STEPS], [f64; STEPS]) {
    let w = elevation_weights(theta_i, theta_v);
    let mut a = [0.0; STEPS];
    let mut d = [0.0; STEPS];
    for e in 0..ELEVATIONS.len() {
        for k in 0..STEPS {
            a[k] += w[e] * slices.axial[e][k];
            d[k] += w[e] * slices.diagonal[e][k];
        }
    }
    (a, d)
}

/// Material contrast at an elevation pair: max − min of the diagonal
/// slice at the measured pairs, interpolated like the slices.
pub fn contrast_at(slices: &SliceSet, theta_i: f64, theta_v: f64) -> f64 {
    let w = elevation_weights(theta_i, theta_v);
    (0..4)
        .map(|e| {
            let d = &slices.diagonal[e];
            let (lo, hi) = d.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
            w[e] * (hi - lo)
        })
        .sum()
}

/// Periodic linear interpolation of a 24-step profile at a real index.
pub fn profile_at(p: &[f64; STEPS], x: f64) -> f64 {
    let x = x.rem_euclid(STEPS as f64);
    let i = x.floor() as usize % STEPS;
    let f = x - x.floor();
    (1.0 - f) * p[i] + f * p[(i + 1) % STEPS]
}

/// Splits a block position into (u, s): position along the axial line
/// and offset across it, s ∈ (−6, 6].
pub fn axial_coordinates(a: usize, b: usize) -> (f64, f64) {
    let n = STEPS as f64;
    // a = u + s, b = u + 12 − s  ⇒  s = (a − b + 12)/2 (mod 12), u = a − s.
    let mut s = ((a as f64 - b as f64 + 12.0) / 2.0).rem_euclid(n / 2.0);
    if s > n / 4.0 {
        s -= n / 2.0;
    }
    let u = (a as f64 - s).rem_euclid(n);
    (u, s)
}

/// The product-model block (24 × 24, `[a][b]`) of one elevation pair.
pub fn product_block(axial: &[f64; STEPS], diagonal: &[f64; STEPS]) -> Vec<[f64; STEPS]> {
    let tiny = 1e-12
        * diagonal
            .iter()
            .chain(axial.iter())
            .fold(0.0f64, |m, &x| m.max(x.abs()))
            .max(1e-300);
    let (d0, d12) = (diagonal[0].max(tiny), diagonal[STEPS / 2].max(tiny));
    let half = (STEPS / 2) as f64;
    let mut block = vec![[0.0; STEPS]; STEPS];
    for (a, row) in block.iter_mut().enumerate() {
        for (b, cell) in row.iter_mut().enumerate() {
            let (u, s) = axial_coordinates(a, b);
            let du = u.min(STEPS as f64 - u); // circular distance from 0, in [0, 12]
            let beta = du / half;
            let across = (1.0 - beta) * profile_at(diagonal, s) / d0 + beta * profile_at(diagonal, half + s) / d12;
            *cell = (profile_at(axial, u) * across).max(0.0);
        }
    }
    block
}

/// The approximate ABRDF in AU (24 azimuths per ring) and HU form.
#[derive(Debug, Clone)]
pub struct ApproxAbrdf {
    /// The AU grid (24 azimuths per ring) of the layout.
    pub grid: AuGrid,
    /// The approximate ABRDF in AU form.
    pub au: AbrdfImage,
    /// The approximate ABRDF resampled to HU.
    pub hu: AbrdfImage,
}

/// Builds the approximate ABRDF of a ring layout from slices.
pub fn approximate(slices: &SliceSet, layout: &Layout) -> Result<ApproxAbrdf, PlanError> {
    slices.validate()?;
    let grid = AuGrid::with_azimuths(layout, STEPS)?;
    let nr = grid.thetas.len();
    let n = grid.len();
    let mut au = AbrdfImage::from_fn(n, n, |_, _| 0.0);
    for r in 0..nr {
        for q in 0..nr {
            let (a, d) = slices_at(slices, grid.thetas[r], grid.thetas[q]);
            let block = product_block(&a, &d);
            for (ia, row) in block.iter().enumerate() {
                for (ib, &v) in row.iter().enumerate() {
                    au.values[(r * STEPS + ia) * n + q * STEPS + ib] = v;
                }
            }
        }
    }
    let hu = grid.au_to_hu(&au, layout.len());
    Ok(ApproxAbrdf { grid, au, hu })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::slices::block_position;
    use crate::sampling::slices::SliceKind;

    fn gaussian(k: f64, centre: f64, width: f64) -> f64 {
        let d = (k - centre).rem_euclid(24.0);
        let d = d.min(24.0 - d);
        (-(d * d) / (2.0 * width * width)).exp()
    }

    #[test]
    fn product_model_reproduces_both_slices() {
        let axial: [f64; 24] = std::array::from_fn(|k| 1.0 + 0.3 * (k as f64 * 0.26).cos());
        let mut diag: [f64; 24] =
            std::array::from_fn(|k| 0.2 + 3.0 * gaussian(k as f64, 0.0, 1.5) + 2.0 * gaussian(k as f64, 12.0, 1.5));
        diag[0] = axial[0];
        diag[12] = axial[12];
        let block = product_block(&axial, &diag);
        for k in 0..24 {
            let (a, b) = block_position(SliceKind::Axial, k);
            assert!((block[a][b] - axial[k]).abs() < 1e-9, "axial {k}");
            let (a, b) = block_position(SliceKind::Diagonal, k);
            assert!(
                (block[a][b] - diag[k]).abs() < 1e-9,
                "diagonal {k}: {} vs {}",
                block[a][b],
                diag[k]
            );
        }
    }

    #[test]
    fn elevations_are_bilinear_inside_and_clamped_outside() {
        assert_eq!(elevation_weights(30.0, 30.0), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(elevation_weights(0.0, 15.0), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(elevation_weights(75.0, 75.0), [0.0, 0.0, 0.0, 1.0]);
        let w = elevation_weights(52.5, 30.0);
        assert!((w[0] - 0.5).abs() < 1e-12 && (w[2] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn axial_coordinates_invert_the_slice_positions() {
        for k in 0..24 {
            let (a, b) = block_position(SliceKind::Axial, k);
            let (u, s) = axial_coordinates(a, b);
            assert!(s.abs() < 1e-12 && (u - k as f64).abs() < 1e-12);
        }
        let (a, b) = block_position(SliceKind::Diagonal, 3);
        assert_eq!(axial_coordinates(a, b), (0.0, 3.0));
        let (a, b) = block_position(SliceKind::Diagonal, 14);
        assert_eq!(axial_coordinates(a, b), (12.0, 2.0));
    }
}
