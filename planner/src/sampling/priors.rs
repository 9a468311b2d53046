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
//! * widths and prominences are measured at (30°, 30°) and (75°, 75°) and
//!   interpolated linearly in θ per ring (clamped outside), as the
//!   specular detection does.
//!
//! A prior is a set of HU pairs: the mirror (or retro) pairs of a ring with
//! their index-grid neighbours out to a half-width `h` (a (2h+1)² square:
//! interpolation runs on the index grid, so the neighbours are what keeps
//! a sampled peak from leaking across large triangles). The half-width
//! comes from the peak's width in view-index steps of that ring: one
//! diagonal-slice step changes the mutual azimuth by 30°, one view index of
//! a ring with azimuth step `s` by `s`, so the peak's half-width is
//! `FWHM / s` indices. A ring gets the prior only where its peak is
//! narrower than [`MAX_HALF_WIDTH`] indices each side (wider peaks are
//! resolved by a lattice) and stands out of the slice (peak ≥ 2 × median).
//! Rings are taken sharpest-and-most-prominent first until the prior's
//! share of the budget is spent; a ring is taken whole or not at all (a
//! partial line leaves gaps the pre-interpolation has to bridge anyway).

use super::slices::{SliceSet, STEPS};
use super::specular::{peak_width_deg, specular_lines};
use crate::layout::Layout;

/// Widest prior neighbourhood: 2 index steps each side of the line.
pub const MAX_HALF_WIDTH: usize = 2;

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
    /// Peak FWHM, degrees of slice step, interpolated between the two diagonal slices.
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
        let h = self.half_width_idx.round().max(1.0);
        (h <= MAX_HALF_WIDTH as f64).then_some(h as usize)
    }
}

/// Per ring of the layout: the interpolated peak evidence of the
/// diagonal slices at (30°, 30°) and (75°, 75°).
pub fn ring_evidence(slices: &SliceSet, layout: &Layout) -> Vec<RingEvidence> {
    // ELEVATIONS[0] = (30, 30), ELEVATIONS[3] = (75, 75).
    let (p30, p75) = (slice_peak(&slices.diagonal[0]), slice_peak(&slices.diagonal[3]));
    layout
        .rings
        .as_deref()
        .unwrap_or(&[])
        .iter()
        .map(|r| {
            let t = ((r.theta_deg.clamp(30.0, 75.0) - 30.0) / 45.0).clamp(0.0, 1.0);
            let fwhm_deg = (1.0 - t) * p30.fwhm_deg + t * p75.fwhm_deg;
            // Between the two measurements a ring takes the nearer one's site.
            let site = if t < 0.5 { p30.site } else { p75.site };
            let prominence = if p30.prominence.is_finite() && p75.prominence.is_finite() {
                (1.0 - t) * p30.prominence + t * p75.prominence
            } else if t < 0.5 {
                p30.prominence
            } else {
                p75.prominence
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
        // FWHM ≈ 141° of slice step: 9 view indices each side on the 75° ring
        // (a lattice resolves it), 2.4 on the 15° ring and under one at the pole.
        let broad = ring_evidence(&slices(profile(0.0, 4.0, 0.02)), &l);
        let p = prior(&l, &broad, PeakSite::Mirror, usize::MAX, &BTreeSet::new());
        assert_eq!(p.rings, vec![(0, 1), (1, 2)], "only the coarse rings: {:?}", p.rings);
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

    #[test]
    fn a_retro_peak_gets_the_retro_lines() {
        let l = Layout::ubo2003();
        let ev = ring_evidence(&slices(profile(6.0, 0.5, 0.02)), &l);
        let p = prior(&l, &ev, PeakSite::Retro, usize::MAX, &BTreeSet::new());
        assert!((0..81).all(|i| p.pairs.binary_search(&[i, i]).is_ok()));
    }
}
