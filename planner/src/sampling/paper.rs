//! The paper's steps 4–6 (SPEC §4–6): candidates from the slices'
//! extrema in every elevation-pair block, sequential τ1/τ2 filtering with
//! contrast-modulated thresholds on the 8-bit display scale, and the union
//! snapped to HU with the border.

use std::collections::BTreeSet;

use crate::layout::Direction;

use super::approx::{contrast_at, slices_at, ApproxAbrdf};
use super::slices::SliceSet;
use super::{candidates, PlannerConfig};

/// Threshold modulation by contrast: `m = clamp(sqrt(c_max / c), 1, 4)`.
/// The highest-contrast elevation pair keeps τ1, τ2; lower contrast widens
/// both (fewer samples), up to 4× at a quarter... sixteenth of the contrast.
pub fn contrast_modulation(contrast: f64, max_contrast: f64) -> f64 {
    if max_contrast <= 0.0 {
        return 4.0;
    }
    (max_contrast / contrast.max(max_contrast * 1e-12))
        .sqrt()
        .clamp(1.0, 4.0)
}

pub(super) struct Candidate {
    /// AU light and view indices.
    au: (usize, usize),
    value: f64,
    /// Modulation of the thresholds at its elevation pair.
    modulation: f64,
}

pub(super) fn au_direction(grid_thetas: &[f64], n_az: usize, au: usize) -> Direction {
    Direction::new(grid_thetas[au / n_az], 360.0 * (au % n_az) as f64 / n_az as f64)
}

/// Steps 4 (candidates) of the paper for every elevation-pair block.
pub(super) fn all_candidates(slices: &SliceSet, approx: &ApproxAbrdf) -> Vec<Candidate> {
    let grid = &approx.grid;
    let nr = grid.thetas.len();
    let n = grid.len();
    let contrasts: Vec<f64> = (0..nr * nr)
        .map(|i| contrast_at(slices, grid.thetas[i / nr], grid.thetas[i % nr]))
        .collect();
    let cmax = contrasts.iter().fold(0.0f64, |a, &b| a.max(b));
    let mut out = Vec::new();
    for r in 0..nr {
        for q in 0..nr {
            let (a, d) = slices_at(slices, grid.thetas[r], grid.thetas[q]);
            let ca = candidates::profile_candidates_or_even(&a);
            let cd = candidates::profile_candidates_or_even(&d);
            let m = contrast_modulation(contrasts[r * nr + q], cmax);
            for (ia, ib) in candidates::block_candidates(&ca, &cd) {
                let au = (r * grid.n_az + ia, q * grid.n_az + ib);
                out.push(Candidate {
                    au,
                    value: approx.au.values[au.0 * n + au.1],
                    modulation: m,
                });
            }
        }
    }
    // Strongest reflectance first, then index order: deterministic.
    out.sort_by(|x, y| y.value.total_cmp(&x.value).then(x.au.cmp(&y.au)));
    out
}

/// Step 5: sequential τ1/τ2 filtering with thresholds scaled by `scale`.
pub(super) fn filter(
    cands: &[Candidate],
    approx: &ApproxAbrdf,
    cfg: &PlannerConfig,
    scale: f64,
) -> Vec<(usize, usize)> {
    let grid = &approx.grid;
    let display = display_scale(&approx.au.values);
    let units: Vec<[f64; 3]> = (0..grid.len())
        .map(|i| au_direction(&grid.thetas, grid.n_az, i).unit_vector())
        .collect();
    // Angles between all AU directions, once (the filter asks O(candidates²) times).
    let na = grid.len();
    let table: Vec<f64> = (0..na * na)
        .map(|k| {
            let (u, v) = (units[k / na], units[k % na]);
            crate::vec3::dot(u, v).clamp(-1.0, 1.0).acos().to_degrees()
        })
        .collect();
    let angle = |a: usize, b: usize| table[a * na + b];
    let mut selected: Vec<&Candidate> = Vec::new();
    for c in cands {
        let (t1, t2) = (cfg.tau1_deg * scale * c.modulation, cfg.tau2 * scale * c.modulation);
        let redundant = selected.iter().any(|s| {
            let dist = angle(c.au.0, s.au.0).max(angle(c.au.1, s.au.1));
            dist < t1 && (display(c.value) - display(s.value)).abs() < t2
        });
        if !redundant {
            selected.push(c);
        }
    }
    selected.iter().map(|c| c.au).collect()
}

/// The 0–255 scale τ2 is measured on, as in the paper's 8-bit images:
/// values exposed by the display rule ([`crate::color::display_exposure`]:
/// the 99.5th percentile of the positive values maps to 0.92, the shared
/// data's rule), clipped to [0, 1] and sRGB-encoded, × 255. HDR and 8-bit
/// data are thereby treated alike, relative to the material's range.
pub fn display_scale(values: &[f64]) -> impl Fn(f64) -> f64 {
    let exposure = crate::color::display_exposure(values.iter().copied());
    move |x: f64| 255.0 * crate::color::srgb_encode((x * exposure).clamp(0.0, 1.0))
}

/// Step 6: snap AU pairs to HU, de-duplicate, add the border.
pub(super) fn snap_union(
    au_pairs: &[(usize, usize)],
    approx: &ApproxAbrdf,
    n: usize,
    border: &[[usize; 2]],
) -> Vec<[usize; 2]> {
    let mut set: BTreeSet<[usize; 2]> = border.iter().copied().collect();
    for &(a, b) in au_pairs {
        set.insert([approx.grid.snap_to_hu(a), approx.grid.snap_to_hu(b)]);
    }
    debug_assert!(set.iter().all(|p| p[0] < n && p[1] < n));
    set.into_iter().collect()
}
