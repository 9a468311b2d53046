//! Sharp specular highlights (SPEC §5.7, §11).
//!
//! * **Detection**: the width of the diagonal-slice peak at the two
//!   measured elevation pairs with θi = θv (30/30 and 75/75): full width at
//!   half maximum above the slice's minimum, with linear interpolation of
//!   the half-maximum crossings, in degrees of azimuth step (15° per step).
//!   A ring's width is interpolated linearly in θ between 30° and 75° and
//!   clamped outside. A peak is *narrow* when its FWHM is below
//!   [`NARROW_FWHM_DEG`] (three steps: a lattice with one sample in three
//!   cells then misses it) and the peak stands out (max ≥ 2 × median).
//! * **Specular lines**: in each ring of n directions (n even) the n pairs
//!   (j, j + n/2) with θi = θv and φv = φi + 180°.
//! * **Pre-interpolation**: before the cubic interpolation, unmeasured pairs
//!   on a narrow ring's specular line get values linearly interpolated (in
//!   φi, periodically) from the measured pairs of that line; they join the
//!   sample set as virtual samples (no extra measurement).

use super::slices::{SliceSet, STEPS, STEP_DEG};
use crate::layout::Layout;

/// Peaks narrower than this (FWHM, degrees) are sharp.
pub const NARROW_FWHM_DEG: f64 = 45.0;

/// FWHM (degrees) of the highest peak of a periodic profile, and whether it
/// stands out of the profile (max ≥ 2 × median).
pub fn peak_width_deg(p: &[f64; STEPS]) -> (f64, bool) {
    let (mut lo, mut hi, mut kmax) = (f64::MAX, f64::MIN, 0);
    for (k, &x) in p.iter().enumerate() {
        lo = lo.min(x);
        if x > hi {
            hi = x;
            kmax = k;
        }
    }
    let mut sorted = p.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = 0.5 * (sorted[STEPS / 2 - 1] + sorted[STEPS / 2]);
    let distinct = hi > median * 2.0 && hi > 0.0;
    if hi - lo <= 1e-12 * hi.abs().max(1e-300) {
        return (360.0, false);
    }
    let half = lo + 0.5 * (hi - lo);
    let at = |k: i64| p[k.rem_euclid(STEPS as i64) as usize];
    let walk = |dir: i64| -> f64 {
        let mut k = kmax as i64;
        for step in 1..=STEPS as i64 / 2 {
            let (a, b) = (at(k), at(k + dir));
            if b < half {
                return (step - 1) as f64 + (a - half) / (a - b);
            }
            k += dir;
        }
        STEPS as f64 / 2.0
    };
    ((walk(1) + walk(-1)) * STEP_DEG, distinct)
}

/// Per ring of the layout: the diagonal peak's FWHM and whether it is narrow.
pub fn ring_peaks(slices: &SliceSet, layout: &Layout) -> Vec<(f64, f64, bool)> {
    // ELEVATIONS[0] = (30, 30), ELEVATIONS[3] = (75, 75).
    let (w30, d30) = peak_width_deg(&slices.diagonal[0]);
    let (w75, d75) = peak_width_deg(&slices.diagonal[3]);
    let rings = layout.rings.as_deref().unwrap_or(&[]);
    rings
        .iter()
        .map(|r| {
            let t = ((r.theta_deg.clamp(30.0, 75.0) - 30.0) / 45.0).clamp(0.0, 1.0);
            let width = (1.0 - t) * w30 + t * w75;
            let distinct = if t < 0.5 { d30 } else { d75 };
            (r.theta_deg, width, distinct && width < NARROW_FWHM_DEG)
        })
        .collect()
}

/// The specular pairs (light, view) of each ring, in φi order; rings with
/// an odd number of directions have no exact specular pairs (empty).
pub fn specular_lines(layout: &Layout) -> Vec<Vec<(usize, usize)>> {
    layout
        .rings
        .as_deref()
        .unwrap_or(&[])
        .iter()
        .map(|r| {
            if r.len == 1 {
                vec![(r.start, r.start)]
            } else if r.len.is_multiple_of(2) {
                (0..r.len)
                    .map(|j| (r.start + j, r.start + (j + r.len / 2) % r.len))
                    .collect()
            } else {
                Vec::new()
            }
        })
        .collect()
}

/// The specular pairs of the given rings with their 8 HU index-grid
/// neighbours (clipped to the image), as `[light, view]`.
pub fn specular_neighbourhoods(layout: &Layout, rings: &[usize]) -> Vec<[usize; 2]> {
    let lines = specular_lines(layout);
    let mut out = std::collections::BTreeSet::new();
    for &r in rings {
        super::priors::neighbourhood(
            layout.len(),
            lines.get(r).map(Vec::as_slice).unwrap_or(&[]),
            1,
            &mut out,
        );
    }
    out.into_iter().collect()
}

/// A sample that is not measured but interpolated from measured ones:
/// its HU position and its weights on the measured samples (plan order).
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualSample {
    /// Its HU position (light, view).
    pub pair: (usize, usize),
    /// Its weights as (measured sample index in plan order, weight).
    pub weights: Vec<(usize, f64)>,
}

/// The specular pre-interpolation's virtual samples for measured `pairs`:
/// along each given ring's specular line, every unmeasured specular pair
/// gets the periodic linear interpolation (in φi) of the two nearest
/// measured specular pairs of the line. Lines with fewer than two
/// measured pairs add nothing.
pub fn virtual_specular_samples(layout: &Layout, pairs: &[(usize, usize)], rings: &[usize]) -> Vec<VirtualSample> {
    let index: std::collections::HashMap<(usize, usize), usize> =
        pairs.iter().enumerate().map(|(i, &p)| (p, i)).collect();
    let lines = specular_lines(layout);
    let mut out = Vec::new();
    for &r in rings {
        let Some(line) = lines.get(r) else { continue };
        let m = line.len();
        let measured: Vec<usize> = (0..m).filter(|&j| index.contains_key(&line[j])).collect();
        if measured.len() < 2 {
            continue;
        }
        for j in 0..m {
            if index.contains_key(&line[j]) {
                continue;
            }
            // Nearest measured positions before and after j, periodically.
            let after = *measured.iter().find(|&&k| k > j).unwrap_or(&measured[0]);
            let before = *measured
                .iter()
                .rev()
                .find(|&&k| k < j)
                .unwrap_or(measured.last().expect("two or more"));
            let gap = (after + m - before) % m;
            let t = ((j + m - before) % m) as f64 / gap.max(1) as f64;
            out.push(VirtualSample {
                pair: line[j],
                weights: vec![(index[&line[before]], 1.0 - t), (index[&line[after]], t)],
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peak(width_steps: f64) -> [f64; STEPS] {
        std::array::from_fn(|k| {
            let d = (k as f64).min(STEPS as f64 - k as f64);
            0.05 + (-(d * d) / (2.0 * width_steps * width_steps)).exp()
        })
    }

    #[test]
    fn a_narrow_peak_is_narrow_and_a_wide_one_is_not() {
        let (w, distinct) = peak_width_deg(&peak(0.8));
        assert!(w < NARROW_FWHM_DEG && distinct, "{w}");
        let (w, _) = peak_width_deg(&peak(4.0));
        assert!(w > 100.0 && w < 160.0, "FWHM of σ = 4 steps ≈ 2.355 × 60° = 141°: {w}");
        let (w, distinct) = peak_width_deg(&[1.0; STEPS]);
        assert!(!distinct && w == 360.0);
    }

    #[test]
    fn ubo2003_has_81_specular_pairs() {
        let l = Layout::ubo2003();
        let lines = specular_lines(&l);
        assert_eq!(lines.iter().map(Vec::len).sum::<usize>(), 81);
        assert!(lines[1].contains(&(1, 4)), "15° ring: φ 0° ↔ 180°");
        for line in &lines {
            for &(a, b) in line {
                let (da, db) = (l.directions[a], l.directions[b]);
                assert_eq!(da.theta_deg, db.theta_deg);
                assert!(
                    da.theta_deg == 0.0
                        || (crate::layout::azimuth_difference_deg(da.phi_deg, db.phi_deg) - 180.0).abs() < 1e-9
                );
            }
        }
        let hood = specular_neighbourhoods(&l, &[5]);
        assert!(hood.len() > 24 * 5 && hood.len() <= 24 * 9);
    }

    #[test]
    fn virtual_samples_interpolate_along_the_line() {
        let l = Layout::ubo2003();
        let line = &specular_lines(&l)[5]; // 75°, 24 pairs
        let pairs = vec![line[0], line[4], (0, 0)];
        let v = virtual_specular_samples(&l, &pairs, &[5]);
        assert_eq!(v.len(), 22);
        let at2 = v.iter().find(|s| s.pair == line[2]).unwrap();
        assert_eq!(at2.weights, vec![(0, 0.5), (1, 0.5)]);
        let at10 = v.iter().find(|s| s.pair == line[10]).unwrap();
        assert_eq!(at10.weights[0].0, 1, "after line[4], periodically before line[0]");
        assert!(virtual_specular_samples(&l, &[line[0]], &[5]).is_empty());
    }
}
