//! Candidate positions from 1D slice profiles (SPEC §5.3).
//!
//! On each periodic 24-step profile: its local extrema, the local extrema
//! of its second derivative (a Laplacian-of-Gaussian ridge/valley detector:
//! second differences of the profile smoothed by a Gaussian of σ = 1 step),
//! and — our addition — the inflection points (sign changes of that second
//! derivative, at the nearer sample), where the profile is steepest and an
//! interpolant needs a node most. Axial × diagonal candidates give the
//! candidate points of a block.

use super::approx::axial_coordinates;
use super::slices::{block_position, SliceKind, STEPS};

/// Periodic Gaussian smoothing with σ = 1 step (kernel radius 3).
fn smooth(p: &[f64; STEPS]) -> [f64; STEPS] {
    let w: Vec<f64> = (-3i32..=3).map(|d| (-(d * d) as f64 / 2.0).exp()).collect();
    let sum: f64 = w.iter().sum();
    std::array::from_fn(|k| {
        (-3i32..=3)
            .zip(&w)
            .map(|(d, wd)| wd * p[(k as i32 + d).rem_euclid(STEPS as i32) as usize])
            .sum::<f64>()
            / sum
    })
}

/// Indices of strict local extrema (plateaus count once, at their first
/// sample) whose prominence over both neighbours exceeds `tol`.
fn extrema(p: &[f64; STEPS], tol: f64) -> Vec<usize> {
    let at = |k: i32| p[k.rem_euclid(STEPS as i32) as usize];
    let mut out = Vec::new();
    for k in 0..STEPS as i32 {
        let x = at(k);
        // Walk over a plateau to its next different value on each side.
        let mut r = 1;
        while r < STEPS as i32 && (at(k + r) - x).abs() <= tol {
            r += 1;
        }
        let mut l = 1;
        while l < STEPS as i32 && (at(k - l) - x).abs() <= tol {
            l += 1;
        }
        if l >= STEPS as i32 || (at(k - 1) - x).abs() <= tol {
            continue; // flat profile, or not the plateau's first sample
        }
        let (left, right) = (at(k - l), at(k + r));
        if (x > left && x > right) || (x < left && x < right) {
            out.push(k as usize);
        }
    }
    out
}

/// Candidate steps of one profile: extrema, second-derivative extrema,
/// inflection points; sorted and unique.
pub fn profile_candidates(p: &[f64; STEPS]) -> Vec<usize> {
    let scale = p.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
    let tol = 1e-9 * scale.max(1e-300);
    let mut out = extrema(p, tol);
    let s = smooth(p);
    let d2: [f64; STEPS] = std::array::from_fn(|k| s[(k + STEPS - 1) % STEPS] - 2.0 * s[k] + s[(k + 1) % STEPS]);
    out.extend(extrema(&d2, tol));
    for k in 0..STEPS {
        let (a, b) = (d2[k], d2[(k + 1) % STEPS]);
        if a.abs() > tol && b.abs() > tol && (a > 0.0) != (b > 0.0) {
            out.push(if a.abs() <= b.abs() { k } else { (k + 1) % STEPS });
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// [`profile_candidates`], or every fourth step (60°) when the profile
/// has none (a flat axial slice of an isotropic material, say): the other
/// slice's structure must still be sampled around the circle, and with no
/// candidates on one slice the combinations would be empty.
pub fn profile_candidates_or_even(p: &[f64; STEPS]) -> Vec<usize> {
    let c = profile_candidates(p);
    if c.is_empty() {
        (0..STEPS).step_by(4).collect()
    } else {
        c
    }
}

/// Block positions (a, b) combining axial candidate u with diagonal
/// candidate k: the point at u along the axial line, offset across it as
/// far as diagonal step k is from its crossing.
pub fn block_candidates(axial: &[usize], diagonal: &[usize]) -> Vec<(usize, usize)> {
    let n = STEPS as i64;
    let mut out = Vec::with_capacity(axial.len() * diagonal.len());
    for &kd in diagonal {
        let (a, b) = block_position(SliceKind::Diagonal, kd);
        let (_, s) = axial_coordinates(a, b);
        let s = s.round() as i64;
        for &u in axial {
            let u = u as i64;
            out.push(((u + s).rem_euclid(n) as usize, (u + 12 - s).rem_euclid(n) as usize));
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gaussian_peak_gives_its_peak_and_inflection_points() {
        let sigma = 2.0;
        let p: [f64; STEPS] =
            std::array::from_fn(|k| 0.1 + (-((k as f64 - 8.0).powi(2)) / (2.0 * sigma * sigma)).exp());
        let c = profile_candidates(&p);
        assert!(c.contains(&8), "peak: {c:?}");
        // Inflection points at 8 ± σ (the smoothing widens σ to √5 ≈ 2.2).
        assert!(c.contains(&6) && c.contains(&10), "inflections: {c:?}");
        // The second-derivative extrema at 8 ± √3σ' ≈ 8 ± 3.9.
        assert!(
            c.iter().any(|&k| k == 4 || k == 5) && c.iter().any(|&k| k == 11 || k == 12),
            "{c:?}"
        );
        // And the profile minimum, opposite the peak.
        assert!(c.contains(&20), "{c:?}");
    }

    #[test]
    fn a_constant_profile_has_no_candidates() {
        assert!(profile_candidates(&[0.7; STEPS]).is_empty());
        assert!(profile_candidates(&[0.0; STEPS]).is_empty());
    }

    #[test]
    fn combinations_place_points_on_the_lines() {
        // Diagonal k = 0 is on the axial line: combinations are axial points.
        let c = block_candidates(&[3, 5], &[0]);
        assert_eq!(c, vec![(3, 15), (5, 17)]);
        // Axial u = 0 with diagonal k = 2: the diagonal slice point itself.
        let c = block_candidates(&[0], &[2]);
        assert_eq!(c, vec![block_position(SliceKind::Diagonal, 2)]);
    }
}
