//! Physical priors as placements, each sized from the slices (issue 13).
//!
//! A lattice cannot see a highlight narrower than its spacing, and the
//! slices' product model blurs it (SPEC §11). What the slices do show
//! reliably is *where* the peak of each measured elevation pair sits, how
//! wide it is and how far it stands out:
//!
//! * the diagonal slice `D(k) = R(k, 12 − k)` runs across the mirror
//!   configuration at k = 0 and 12 (φv = φi + 180°) and across
//!   retro-reflection at k = 6 and 18 (φv = φi); its highest peak says which
//!   of the two the material has, its full width at half maximum
//!   ([`super::specular::peak_width_deg`]) how wide it is, and peak /
//!   median how much it matters;
//! * widths and prominences are measured at (30°, 30°) and (75°, 75°);
//!   prominence is interpolated linearly in θ per ring (clamped outside),
//!   the width is carried to each ring's elevation as the lobe's angular
//!   extent ([`lobe_extent`], the half-vector's tilt for a mirror peak),
//!   an unresolved reading bounded by the other one (since 2026-12-18: before,
//!   the widths were interpolated in θ as the specular detection does, and
//!   the grazing slice, which cannot resolve a lobe, made every lobe look
//!   narrow on the high rings).
//!
//! A prior is a set of HU pairs: the mirror (or retro) pairs of a ring with
//! their index-grid neighbours one step each side (a 3×3 square:
//! interpolation runs on the index grid, so the neighbours are what keeps a
//! sampled peak from leaking across large triangles). Whether a ring gets
//! it comes from the peak's width in view-index steps of that ring: one
//! diagonal-slice step changes the mutual azimuth by 30°, one view index of
//! a ring with azimuth step `s` by `s`, so a peak whose half-width in mutual
//! azimuth at the ring's elevation is `Δ` (numerically the FWHM in degrees
//! of slice step) spans `Δ / s` indices each side. A ring gets the prior
//! only where that is at most [`MAX_PEAK_HALF_WIDTH_IDX`] (wider peaks are
//! resolved by the lattice and the greedy) and its peak stands out of the
//! slice (peak ≥ 2 × median).
//! Rings are taken sharpest-and-most-prominent first until the prior's
//! share of the budget is spent; a ring is taken whole or not at all (a
//! partial line leaves gaps the pre-interpolation has to bridge anyway).

use super::slices::{SliceSet, ELEVATIONS, STEPS};
use super::specular::{peak_width_deg, specular_lines, NARROW_FWHM_DEG};
use crate::layout::Layout;

/// Widest peak a ring's prior is laid for: 1.5 view-index steps each side
/// of the mirror (or retro) pair. A wider peak spans three or more steps,
/// where the plan's lattice and greedy see it (the default budget, 12 %, is
/// one pair per ~2.9 index steps each way; the lattice alone, about half of
/// what border and priors leave, one per ~4); a dense neighbourhood there
/// takes pairs from both for nothing. Every prior neighbourhood is 3×3 (a
/// half-width of one step): a peak this narrow lies within one step of its
/// line. (Before 2026-12-18 peaks up to 2.5 steps each side were taken, with
/// 5×5 neighbourhoods from 1.5.)
/// Measured with the width read from the lobe's extent ([`ring_evidence`]):
/// 2.5 (what the neighbourhood cap alone allowed) lost up to 2.5 dB against
/// no prior on the broad synthetic materials; 1.0 dropped the rough
/// (α 0.04) and ×3 anisotropic materials by up to 2.4 dB; 1.25 and 1.5
/// were within ±0.9 dB of each other in every cell
/// (docs/results/2026-12-18-lobe-extent.md).
pub const MAX_PEAK_HALF_WIDTH_IDX: f64 = 1.5;

/// Peak / median of the diagonal slice above which a peak stands out.
pub const MIN_PROMINENCE: f64 = 2.0;

/// Where a diagonal slice peaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PeakSite {
    /// At the mirror configuration (k ∈ {0, 12} ± 1).
    Mirror,
    /// At retro-reflection (k ∈ {6, 18} ± 1).
    Retro,
    /// Anywhere else, or no peak at all.
    Elsewhere,
}

/// The peak of one measured diagonal slice.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SlicePeak {
    /// Where the slice peaks.
    pub site: PeakSite,
    /// Full width at half maximum, degrees of slice step (15° per step).
    pub fwhm_deg: f64,
    /// max / median of the slice (∞ for a zero median with a positive peak).
    pub prominence: f64,
}

/// The peak of a diagonal slice profile.
pub fn slice_peak(p: &[f64; STEPS]) -> SlicePeak {
    let (fwhm_deg, _) = peak_width_deg(p);
    let kmax = (0..STEPS).fold(0, |b, k| if p[k] > p[b] { k } else { b });
    let near = |c: usize| (kmax + STEPS - c) % STEPS <= 1 || (c + STEPS - kmax) % STEPS <= 1;
    let mut sorted = p.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = 0.5 * (sorted[STEPS / 2 - 1] + sorted[STEPS / 2]);
    let hi = p[kmax];
    // NaN and non-positive peaks alike have no prominence.
    let prominence = if !hi.is_finite() || hi <= 0.0 {
        0.0
    } else if median > 0.0 {
        hi / median
    } else {
        f64::INFINITY
    };
    let site = if fwhm_deg >= 360.0 {
        PeakSite::Elsewhere // a flat slice has no peak
    } else if near(0) || near(STEPS / 2) {
        PeakSite::Mirror
    } else if near(STEPS / 4) || near(3 * STEPS / 4) {
        PeakSite::Retro
    } else {
        PeakSite::Elsewhere
    };
    SlicePeak {
        site,
        fwhm_deg,
        prominence,
    }
}

/// What the slices say about one ring's highlight.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RingEvidence {
    /// Elevation of the ring, degrees.
    pub theta_deg: f64,
    /// Peak site, taken from the nearer of the two measured diagonal slices.
    pub site: PeakSite,
    /// Peak half-width in mutual azimuth at this ring's elevation, degrees
    /// (numerically the FWHM in degrees of slice step, as [`SlicePeak`]
    /// gives it at the measured elevations): from the lobe's extent.
    pub fwhm_deg: f64,
    /// Peak prominence (max / median), interpolated between the two diagonal slices.
    pub prominence: f64,
    /// Half-width of the peak in view-index steps of the ring.
    pub half_width_idx: f64,
}

impl RingEvidence {
    /// Half-width of this ring's prior neighbourhood at `site`, or None
    /// when the ring gets no prior there.
    pub fn prior_half_width(&self, site: PeakSite) -> Option<usize> {
        if self.site != site || self.prominence.is_nan() || self.prominence < MIN_PROMINENCE {
            return None;
        }
        if self.half_width_idx.is_nan() || self.half_width_idx > MAX_PEAK_HALF_WIDTH_IDX {
            return None; // a lattice resolves it (or the width is unknown)
        }
        Some(1)
    }
}

/// The two measured diagonal slices' elevations: ELEVATIONS[0] = (30, 30)
/// and ELEVATIONS[3] = (75, 75).
const DIAGONAL_THETA_DEG: [f64; 2] = [ELEVATIONS[0].0, ELEVATIONS[3].0];

/// A peak's angular extent, the same at every elevation for one lobe, from
/// its half-width `half_width_deg` in mutual azimuth measured at elevation
/// `theta_deg` (light and view both there). For a mirror peak it is
/// tan θh at the half maximum, θh the half-vector's tilt from the normal:
/// with the view `Δ` off the mirror azimuth, tan θh = tan θ · sin(Δ/2).
/// For a retro peak it is sin(γ/2), γ the angle between light and view:
/// sin(γ/2) = sin θ · sin(Δ/2). None elsewhere.
pub fn lobe_extent(site: PeakSite, theta_deg: f64, half_width_deg: f64) -> Option<f64> {
    let s = (0.5 * half_width_deg.clamp(0.0, 180.0)).to_radians().sin();
    extent_scale(site, theta_deg).map(|scale| scale * s)
}

/// The factor between sin(Δ/2) and a lobe's extent at elevation
/// `theta_deg`: tan θ for a mirror peak, sin θ for a retro one.
fn extent_scale(site: PeakSite, theta_deg: f64) -> Option<f64> {
    let t = theta_deg.to_radians();
    match site {
        PeakSite::Mirror => Some(t.tan()),
        PeakSite::Retro => Some(t.sin()),
        PeakSite::Elsewhere => None,
    }
}

/// The half-width in mutual azimuth (degrees, at most 180) at elevation
/// `theta_deg` of a lobe of angular extent `extent` ([`lobe_extent`]).
pub fn half_width_at(site: PeakSite, theta_deg: f64, extent: f64) -> f64 {
    let Some(scale) = extent_scale(site, theta_deg) else {
        return 180.0;
    };
    if scale <= 0.0 || !extent.is_finite() || extent >= scale {
        return 180.0; // the lobe covers every azimuth of this elevation
    }
    2.0 * (extent.max(0.0) / scale).asin().to_degrees()
}

/// A diagonal-slice peak narrower than this (FWHM, degrees of slice step)
/// is not resolved: the slice says only that the lobe is at most that wide
/// there. Three steps, the specular detection's "narrow"
/// ([`super::specular::NARROW_FWHM_DEG`]): below it the half-maximum
/// crossings fall within a step or so of the peak, where the linear
/// interpolation between samples sets the width more than the lobe does.
/// (At two steps, 30°, the broad deep-relief material's 34.6° grazing
/// reading counted as a measurement and its 75° ring lost the prior that
/// gained it 0.3–0.5 dB.)
pub const RESOLVED_FWHM_DEG: f64 = NARROW_FWHM_DEG;

/// The lobe's extent ([`lobe_extent`]) at the fraction `t` of the way from
/// the (30°, 30°) to the (75°, 75°) slice, from the slices peaking at
/// `site`: each resolved reading stands for its elevation, an unresolved
/// one for at most that (the other slice's extent where it is narrower),
/// linear in `t` between. ∞ when neither slice peaks at `site`.
fn ring_extent(peaks: &[SlicePeak; 2], site: PeakSite, t: f64) -> f64 {
    let read = |i: usize| {
        let p = &peaks[i];
        (p.site == site)
            .then(|| lobe_extent(site, DIAGONAL_THETA_DEG[i], p.fwhm_deg))
            .flatten()
            .filter(|e| e.is_finite())
            .map(|e| (e, p.fwhm_deg >= RESOLVED_FWHM_DEG))
    };
    match (read(0), read(1)) {
        (Some((a, ra)), Some((b, rb))) => {
            let a = if ra { a } else { a.min(b) };
            let b = if rb { b } else { b.min(a) };
            (1.0 - t) * a + t * b
        }
        (Some((e, _)), None) | (None, Some((e, _))) => e,
        (None, None) => f64::INFINITY,
    }
}

/// Per ring of the layout: the peak evidence of the diagonal slices at
/// (30°, 30°) and (75°, 75°).
///
/// The half-width of a ring's peak comes from the lobe's angular extent
/// ([`lobe_extent`]), not from interpolating the two slices' widths in θ:
/// one slice step (30° of mutual azimuth) turns the half-vector by
/// atan(tan θ · sin 15°), 8.5° at 30° and 44° at 75°, so the grazing slice
/// cannot tell a sharp lobe (glazed tile, FWHM 15°) from a broad one
/// (α = 0.3: 15.6°), both under one step, while the 30° slice tells them
/// apart (20.5° against 49.8°). Rings above the grazing slice read its
/// elevation (the mapping grows without bound towards 90°). Undersampling
/// only widens a measured peak, so an unresolved reading
/// ([`RESOLVED_FWHM_DEG`]) is bounded by the other slice's extent
/// (`ring_extent`); the extent is mapped back to the ring's elevation.
/// Prominence is interpolated linearly in θ between the two slices
/// (clamped outside); a ring takes the nearer slice's site.
pub fn ring_evidence(slices: &SliceSet, layout: &Layout) -> Vec<RingEvidence> {
    let peaks = [slice_peak(&slices.diagonal[0]), slice_peak(&slices.diagonal[3])];
    let [p30, p75] = &peaks;
    let [lo, hi] = DIAGONAL_THETA_DEG;
    layout
        .rings
        .as_deref()
        .unwrap_or(&[])
        .iter()
        .map(|r| {
            let t = ((r.theta_deg.clamp(lo, hi) - lo) / (hi - lo)).clamp(0.0, 1.0);
            // Between the two measurements a ring takes the nearer one's site.
            let site = if t < 0.5 { p30.site } else { p75.site };
            let prominence = if p30.prominence.is_finite() && p75.prominence.is_finite() {
                (1.0 - t) * p30.prominence + t * p75.prominence
            } else if t < 0.5 {
                p30.prominence
            } else {
                p75.prominence
            };
            let extent = ring_extent(&peaks, site, t);
            let fwhm_deg = if extent.is_finite() {
                half_width_at(site, r.theta_deg.min(hi), extent)
            } else {
                (1.0 - t) * p30.fwhm_deg + t * p75.fwhm_deg
            };
            let step = 360.0 / r.len.max(1) as f64;
            RingEvidence {
                theta_deg: r.theta_deg,
                site,
                fwhm_deg,
                prominence,
                half_width_idx: fwhm_deg / step,
            }
        })
        .collect()
}

/// How much of the material the slices' product model carries: the mean,
/// over the two measured pairs with θi = θv ((30°, 30°) and (75°, 75°)), of
/// the diagonal slice's contrast at the crossing, `(D_c − min) / max`, with
/// `D_c` the larger of its two crossing values (k = 0 and k = 12: the
/// mirror configurations). The model is anchored where the slices cross; a
/// material whose diagonal slices are nearly flat there (matte, deeply
/// shadowed, or with its highlight off both slice lines, like the shared
/// weave's anisotropic X) gives the model nothing a lattice does not
/// already have, and placement on it only takes samples from the lattice.
///
/// Why the crossing and not the slice's maximum (`1 − min / max`, before
/// 2026-12-18): on deep relief the diagonal at (75°, 75°) swings with cast
/// shadows, its maximum off the mirror configuration, and read as a
/// highlight that contrast gave the product model 63 % of the greedy's
/// share where it lost 0.3–0.7 dB to a lattice
/// (docs/results/2026-12-18-crossing-contrast.md). Where the peak is at the
/// crossing (every material of the planner table) the two are the same.
pub fn model_contrast(slices: &SliceSet) -> f64 {
    let c = |p: &[f64; STEPS]| {
        let (lo, hi) = p.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        let crossing = p[0].max(p[STEPS / 2]);
        if hi > 0.0 && hi.is_finite() && crossing.is_finite() {
            ((crossing - lo.max(0.0)) / hi).clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    0.5 * (c(&slices.diagonal[0]) + c(&slices.diagonal[3]))
}

/// The share of the full greedy placement a one-shot plan gives the slice
/// model: 0 below a [`model_contrast`] of 0.5, 1 above 0.7, linear between
/// (docs/results/2026-12-15-planner-priors.md: below 0.5 every material
/// tried lost to a plain lattice fill with greedy placement, above 0.7
/// every one gained from it).
pub fn model_weight(contrast: f64) -> f64 {
    ((contrast - 0.5) / 0.2).clamp(0.0, 1.0)
}

/// Where the slices' contrast does not trust the product model: the share
/// of the greedy placement a learned basis fitted to the slices gets, from
/// the structure the product model predicts a lattice of the plan's size
/// misses. `lattice_error` is the RMSE of interpolating the product model
/// from that lattice over its RMS: 0 below 0.10, 1 above 0.20, linear
/// between. Why the product model's and not the basis's: a basis fitted to
/// the slices of a matte material invents structure (its lattice error is
/// 0.21–0.36 on the synthetic diffuse materials, the truth's 0.06), while
/// the product model reads it as the truth does (0.06–0.07); on the weaves,
/// whose highlight runs off both slice lines, the product model still shows
/// 0.26–0.29 (docs/results/2026-12-18-slice-basis.md).
pub fn structure_weight(lattice_error: f64) -> f64 {
    if lattice_error.is_finite() {
        ((lattice_error - 0.10) / 0.10).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The greedy share a basis fitted to the slices gets: its
/// [`structure_weight`], where the fit predicts the slice directions it
/// did not see (its cross-validated error over the slices' RMS,
/// `relative_cv`) better than a lattice of the plan's size interpolates
/// the product model (`lattice_error`, also relative); else 0, since
/// placing on a model that predicts worse than the lattice it displaces
/// can only lose to that lattice (the deep-relief default material:
/// 23 % against 13–17 %, 0.3–0.5 dB lost; the weaves: 15–16 % against
/// 22–27 %, where the basis is what lifts the plan).
pub fn basis_share(relative_cv: f64, lattice_error: f64) -> f64 {
    if relative_cv < lattice_error {
        structure_weight(lattice_error)
    } else {
        0.0
    }
}

/// The retro-reflection pairs (light = view) of each ring.
pub fn retro_lines(layout: &Layout) -> Vec<Vec<(usize, usize)>> {
    layout
        .rings
        .as_deref()
        .unwrap_or(&[])
        .iter()
        .map(|r| r.indices().map(|i| (i, i)).collect())
        .collect()
}

/// Adds the pairs of `line` with their index-grid neighbours out to `h`
/// (clipped to the `n × n` image) to `out`.
pub(crate) fn neighbourhood(
    n: usize,
    line: &[(usize, usize)],
    h: usize,
    out: &mut std::collections::BTreeSet<[usize; 2]>,
) {
    let (n, h) = (n as i64, h as i64);
    for &(l, v) in line {
        for dl in -h..=h {
            for dv in -h..=h {
                let (a, b) = (l as i64 + dl, v as i64 + dv);
                if (0..n).contains(&a) && (0..n).contains(&b) {
                    out.insert([a as usize, b as usize]);
                }
            }
        }
    }
}

/// A prior chosen for a plan: the rings it covers and its pairs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Prior {
    /// (ring, half-width) of every ring taken.
    pub rings: Vec<(usize, usize)>,
    /// The prior's (light, view) pairs.
    pub pairs: Vec<[usize; 2]>,
}

impl Prior {
    /// What a plan records of it.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({"rings_half_width": self.rings, "pairs": self.pairs.len()})
    }
}

/// The priors a one-shot seed took.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SeedPriors {
    /// The mirror prior.
    pub mirror: Prior,
    /// The retro-reflection prior.
    pub retro: Prior,
}

/// The mirror prior, then the retro-reflection prior, within `share` of
/// `budget` pairs (and what `seed` leaves of it), added to `seed`: the
/// priors of a one-shot plan (the hybrid's seed, the basis plan).
pub fn seed_priors(
    layout: &Layout,
    slices: &SliceSet,
    share: f64,
    budget: usize,
    seed: &mut std::collections::BTreeSet<[usize; 2]>,
) -> SeedPriors {
    let evidence = ring_evidence(slices, layout);
    let cap = ((share.clamp(0.0, 1.0) * budget as f64) as usize).min(budget.saturating_sub(seed.len()));
    let mirror = prior(layout, &evidence, PeakSite::Mirror, cap, seed);
    seed.extend(mirror.pairs.iter().copied());
    let retro = prior(layout, &evidence, PeakSite::Retro, cap - mirror.pairs.len(), seed);
    seed.extend(retro.pairs.iter().copied());
    SeedPriors { mirror, retro }
}

/// The prior at `site` (mirror or retro lines) within `cap` pairs beyond
/// those already in `taken`: rings with a narrow, prominent peak there,
/// most prominent first (ties: sharper, then lower ring), each whole.
pub fn prior(
    layout: &Layout,
    evidence: &[RingEvidence],
    site: PeakSite,
    cap: usize,
    taken: &std::collections::BTreeSet<[usize; 2]>,
) -> Prior {
    let lines = match site {
        PeakSite::Mirror => specular_lines(layout),
        PeakSite::Retro => retro_lines(layout),
        PeakSite::Elsewhere => return Prior::default(),
    };
    let mut order: Vec<(usize, usize)> = evidence
        .iter()
        .enumerate()
        .filter_map(|(r, e)| e.prior_half_width(site).map(|h| (r, h)))
        .filter(|&(r, _)| lines.get(r).is_some_and(|l| !l.is_empty()))
        .collect();
    order.sort_by(|a, b| {
        let (ea, eb) = (&evidence[a.0], &evidence[b.0]);
        eb.prominence
            .total_cmp(&ea.prominence)
            .then(ea.half_width_idx.total_cmp(&eb.half_width_idx))
            .then(a.0.cmp(&b.0))
    });
    let n = layout.len();
    let mut set = taken.clone();
    let mut out = Prior::default();
    for (r, h) in order {
        let mut with = set.clone();
        neighbourhood(n, &lines[r], h, &mut with);
        if with.len() - taken.len() <= cap {
            set = with;
            out.rings.push((r, h));
        }
    }
    out.rings.sort_unstable();
    out.pairs = set.difference(taken).copied().collect();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn profile(centre: f64, width_steps: f64, floor: f64) -> [f64; STEPS] {
        std::array::from_fn(|k| {
            let d = (k as f64 - centre).abs();
            let d = d.min(STEPS as f64 - d);
            floor + (-(d * d) / (2.0 * width_steps * width_steps)).exp()
        })
    }

    fn slices(diag: [f64; STEPS]) -> SliceSet {
        let mut v = Vec::new();
        for _ in 0..4 {
            v.extend_from_slice(&[0.3; STEPS]);
            v.extend_from_slice(&diag);
        }
        SliceSet::from_values(&v).unwrap()
    }

    #[test]
    fn the_models_contrast_is_read_at_the_crossing_not_at_the_slices_maximum() {
        // A mirror peak: the crossing is the maximum, 1 − min / max as before.
        let mirror = profile(0.0, 1.0, 0.25);
        let (lo, hi) = (mirror.iter().cloned().fold(f64::MAX, f64::min), mirror[0]);
        assert!((model_contrast(&slices(mirror)) - (1.0 - lo / hi)).abs() < 1e-12);
        // The same swing with its maximum off the crossing (cast shadows on
        // deep relief, a retro peak) is no highlight for the product model.
        let off = profile(6.0, 1.0, 0.25);
        let c = model_contrast(&slices(off));
        assert!(c < 0.05, "{c}");
        assert_eq!(model_weight(c), 0.0);
        // A flat or zero slice gives nothing (NaN slices are refused by SliceSet).
        assert_eq!(model_contrast(&slices([0.5; STEPS])), 0.0);
        assert_eq!(model_contrast(&slices([0.0; STEPS])), 0.0);
    }

    #[test]
    fn the_slice_basis_gets_a_share_only_where_it_predicts_better_than_the_lattice() {
        // The weaves: 16 % held-out error against a lattice missing 22 %.
        assert_eq!(basis_share(0.16, 0.22), structure_weight(0.22));
        assert!(basis_share(0.16, 0.22) > 0.9);
        // The deep-relief default material: 23 % against 17 %.
        assert_eq!(basis_share(0.23, 0.17), 0.0);
        assert_eq!(basis_share(f64::NAN, 0.3), 0.0);
        assert_eq!(basis_share(0.1, f64::NAN), 0.0);
    }

    #[test]
    fn peaks_are_placed_at_their_site() {
        assert_eq!(slice_peak(&profile(0.0, 0.7, 0.05)).site, PeakSite::Mirror);
        assert_eq!(slice_peak(&profile(12.0, 0.7, 0.05)).site, PeakSite::Mirror);
        assert_eq!(slice_peak(&profile(6.0, 0.7, 0.05)).site, PeakSite::Retro);
        assert_eq!(slice_peak(&profile(3.0, 0.7, 0.05)).site, PeakSite::Elsewhere);
        let flat = slice_peak(&[0.2; STEPS]);
        assert_eq!(flat.site, PeakSite::Elsewhere);
        assert!(flat.prominence <= 1.0 + 1e-12);
        // A zero slice has no peak and no prominence.
        assert_eq!(slice_peak(&[0.0; STEPS]).prominence, 0.0);
    }

    #[test]
    fn a_sharp_mirror_peak_gets_three_by_three_neighbourhoods_on_every_ring() {
        let l = Layout::ubo2003();
        let ev = ring_evidence(&slices(profile(0.0, 0.5, 0.02)), &l);
        assert!(ev.iter().all(|e| e.site == PeakSite::Mirror && e.prominence > 10.0));
        let p = prior(&l, &ev, PeakSite::Mirror, usize::MAX, &BTreeSet::new());
        assert_eq!(p.rings.iter().map(|r| r.1).collect::<Vec<_>>(), vec![1; 6]);
        // Every specular pair with its 8 neighbours (clipped, overlaps merged).
        for line in specular_lines(&l) {
            for (a, b) in line {
                assert!(p.pairs.binary_search(&[a, b]).is_ok());
            }
        }
        assert!(p.pairs.len() > 81 * 5 && p.pairs.len() <= 81 * 9, "{}", p.pairs.len());
        // No retro prior for a mirror peak.
        assert!(prior(&l, &ev, PeakSite::Retro, usize::MAX, &BTreeSet::new())
            .pairs
            .is_empty());
    }

    #[test]
    fn broad_or_faint_peaks_get_no_prior_and_a_cap_takes_whole_rings() {
        let l = Layout::ubo2003();
        // FWHM ≈ 141° of slice step at both elevations: 9 view indices each
        // side on the 75° ring and 4.7 on the 30° one (a lattice resolves
        // it), a lobe covering every azimuth of the 15° ring, and the pole's
        // single pair.
        let broad = ring_evidence(&slices(profile(0.0, 4.0, 0.02)), &l);
        let p = prior(&l, &broad, PeakSite::Mirror, usize::MAX, &BTreeSet::new());
        assert_eq!(p.rings, vec![(0, 1)], "only the pole: {:?}", p.rings);
        assert!(broad[5].half_width_idx > 8.0 && broad[1].fwhm_deg == 180.0, "{broad:?}");
        let faint = ring_evidence(&slices(profile(0.0, 0.5, 5.0)), &l);
        assert!(faint.iter().all(|e| e.prominence < MIN_PROMINENCE));
        assert!(prior(&l, &faint, PeakSite::Mirror, usize::MAX, &BTreeSet::new())
            .pairs
            .is_empty());
        let sharp = ring_evidence(&slices(profile(0.0, 0.5, 0.02)), &l);
        let capped = prior(&l, &sharp, PeakSite::Mirror, 250, &BTreeSet::new());
        assert!(capped.pairs.len() <= 250 && !capped.rings.is_empty());
        let lines = specular_lines(&l);
        for &(r, _) in &capped.rings {
            assert!(lines[r]
                .iter()
                .all(|&(a, b)| capped.pairs.binary_search(&[a, b]).is_ok()));
        }
    }

    /// Slices whose diagonals are `d30` at (30°, 30°) and `d75` at (75°, 75°).
    fn slices_at(d30: [f64; STEPS], d75: [f64; STEPS]) -> SliceSet {
        let mut v = Vec::new();
        for diag in [d30, d30, d75, d75] {
            v.extend_from_slice(&[0.3; STEPS]);
            v.extend_from_slice(&diag);
        }
        SliceSet::from_values(&v).unwrap()
    }

    #[test]
    fn the_lobe_extent_carries_a_width_to_every_elevation() {
        for site in [PeakSite::Mirror, PeakSite::Retro] {
            for theta in [15.0, 30.0, 60.0, 75.0] {
                for w in [5.0, 30.0, 90.0, 170.0] {
                    let e = lobe_extent(site, theta, w).unwrap();
                    assert!((half_width_at(site, theta, e) - w).abs() < 1e-9, "{site:?} {theta} {w}");
                }
            }
        }
        // One mirror lobe (tan θh = 0.243, GGX α ≈ 0.3) is 50° wide in azimuth
        // at 30° and 7.5° at 75°: under one step of the grazing slice.
        let e = lobe_extent(PeakSite::Mirror, 30.0, 49.8).unwrap();
        assert!((e - 0.243).abs() < 1e-3, "{e}");
        assert!((half_width_at(PeakSite::Mirror, 75.0, e) - 7.47).abs() < 0.05);
        // Wider than the elevation allows: every azimuth.
        assert_eq!(half_width_at(PeakSite::Mirror, 15.0, 0.5), 180.0);
        assert_eq!(half_width_at(PeakSite::Mirror, 0.0, 0.1), 180.0);
        assert!(lobe_extent(PeakSite::Elsewhere, 30.0, 10.0).is_none());
    }

    #[test]
    fn the_grazing_slice_does_not_make_a_broad_lobe_narrow() {
        let l = Layout::ubo2003();
        // Resolved and broad at 30° (FWHM ≈ 50°), under one step at 75° (≈ 15°):
        // one rough lobe, as the broad synthetic materials show it.
        let (d30, d75) = (profile(0.0, 1.4, 0.02), profile(0.0, 0.4, 0.02));
        let (p30, p75) = (slice_peak(&d30), slice_peak(&d75));
        assert!(
            p30.fwhm_deg > RESOLVED_FWHM_DEG && p75.fwhm_deg < RESOLVED_FWHM_DEG,
            "{p30:?} {p75:?}"
        );
        let ev = ring_evidence(&slices_at(d30, d75), &l);
        let e = lobe_extent(PeakSite::Mirror, 30.0, p30.fwhm_deg).unwrap();
        for r in &ev[2..] {
            // Every ring from 30° up reads the 30° slice's lobe, not a width
            // interpolated towards the grazing slice's unresolved one.
            assert!(
                (r.fwhm_deg - half_width_at(PeakSite::Mirror, r.theta_deg, e)).abs() < 1e-9,
                "{r:?}"
            );
        }
        // The 30° ring's peak is over 1.5 view indices each side (a lattice
        // resolves it), the 75° ring's under one (it gets the neighbourhood).
        assert!(ev[2].half_width_idx > MAX_PEAK_HALF_WIDTH_IDX && ev[2].prior_half_width(PeakSite::Mirror).is_none());
        assert_eq!(ev[5].prior_half_width(PeakSite::Mirror), Some(1));
        let p = prior(&l, &ev, PeakSite::Mirror, usize::MAX, &BTreeSet::new());
        assert!(
            p.rings.contains(&(5, 1)) && !p.rings.iter().any(|r| r.0 == 2),
            "{:?}",
            p.rings
        );
        // Interpolating the two widths in θ (before 2026-12-18) gave the 45°
        // ring 1.9 indices each side, a 5×5 neighbourhood on every mirror pair.
        let interpolated = (2.0 * p30.fwhm_deg + p75.fwhm_deg) / 3.0 / 20.0;
        assert!(
            interpolated.round() == 2.0 && ev[3].half_width_idx < 1.5,
            "{interpolated} {:?}",
            ev[3]
        );
    }

    #[test]
    fn a_retro_peak_gets_the_retro_lines() {
        let l = Layout::ubo2003();
        let ev = ring_evidence(&slices(profile(6.0, 0.5, 0.02)), &l);
        let p = prior(&l, &ev, PeakSite::Retro, usize::MAX, &BTreeSet::new());
        assert!((0..81).all(|i| p.pairs.binary_search(&[i, i]).is_ok()));
    }
}
