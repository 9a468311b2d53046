//! The hybrid plan's size and seed: the budget from the paper's count,
//! the per-block caps of the greedy placement, the lattice, and the seed
//! (border, physical priors, farthest-point lattice) that greedy placement
//! and the adaptive rounds start from.

use std::collections::BTreeSet;

use crate::layout::Layout;

use super::{greedy, priors, specular, PlannerConfig, SceneWeights, SliceSet};

/// Capacities of the elevation-pair blocks of the HU image: at most
/// `density` × the budget's uniform share of each block (its area share).
pub(crate) fn block_caps(layout: &Layout, budget: usize, density: f64) -> Option<greedy::RegionCaps> {
    let rings = layout.rings.as_ref()?;
    if !density.is_finite() || density <= 0.0 {
        return None;
    }
    let n = layout.len();
    let ring_of: Vec<usize> = (0..n)
        .map(|i| {
            rings
                .iter()
                .position(|r| r.indices().contains(&i))
                .expect("rings cover the layout")
        })
        .collect();
    let nr = rings.len();
    let region: Vec<usize> = (0..n * n).map(|t| ring_of[t / n] * nr + ring_of[t % n]).collect();
    let cap = (0..nr * nr)
        .map(|b| {
            let area = (rings[b / nr].len * rings[b % nr].len) as f64;
            ((density * budget as f64 * area / (n * n) as f64).ceil() as usize).max(1)
        })
        .collect();
    Some(greedy::RegionCaps { region, cap })
}

/// A regular k×k lattice on the HU image with about `count` points.
pub fn lattice(n: usize, count: usize) -> Vec<[usize; 2]> {
    let k = ((count as f64).sqrt().round() as usize).clamp(2, n);
    let axis = crate::plan::lattice_axis(n, k);
    let mut out: Vec<[usize; 2]> = axis.iter().flat_map(|&l| axis.iter().map(move |&v| [l, v])).collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The hybrid budget: the target, or the paper's count clamped to
/// [min_fraction, max_fraction] of all pairs.
pub(crate) fn hybrid_budget(cfg: &PlannerConfig, paper_count: usize, n: usize, border: usize) -> usize {
    let all = (n * n) as f64;
    cfg.target_samples
        .unwrap_or_else(|| {
            let lo = (cfg.min_fraction * all).ceil() as usize;
            let hi = ((cfg.max_fraction * all).floor() as usize).max(lo);
            paper_count.clamp(lo, hi)
        })
        .clamp(border.max(3), n * n)
}

/// The hybrid seed, and the priors it took (none with a scene).
///
/// * Without a scene: border, the physical priors ([`priors`]: mirror and
///   retro-reflection neighbourhoods sized from the slices, at most
///   `prior_share` of the budget), then a lattice over a `lattice_share`
///   of what is left, laid farthest-point first around what is
///   already there (so the coverage stays even next to a dense prior).
/// * With a scene (unchanged from before the priors): border, the 3×3
///   specular neighbourhoods of the narrow rings where the scene looks
///   (when they fit in half the budget; else the specular pairs alone),
///   then a lattice up to `scene_lattice_fraction` of the budget.
#[allow(clippy::too_many_arguments)] // the seed is the hybrid analysis so far: each input is one of its results
pub(crate) fn hybrid_seed(
    layout: &Layout,
    cfg: &PlannerConfig,
    budget: usize,
    mandatory: &BTreeSet<[usize; 2]>,
    slices: &SliceSet,
    narrow: &[usize],
    scene: Option<&SceneWeights>,
    lattice_share: f64,
) -> (Vec<[usize; 2]>, Option<priors::SeedPriors>) {
    let n = layout.len();
    let mut seed: BTreeSet<[usize; 2]> = mandatory.clone();
    let Some(s) = scene else {
        let taken = priors::seed_priors(layout, slices, cfg.prior_share, budget, &mut seed);
        let rest = budget.saturating_sub(seed.len());
        let lattice_count = (rest as f64 * lattice_share.clamp(0.0, 1.0)).round() as usize;
        let seed = crate::plan::farthest_fill(n, seed, lattice_count, |_| true);
        return (
            seed.into_iter().take(budget.max(mandatory.len())).collect(),
            Some(taken),
        );
    };
    let mut hood = specular::specular_neighbourhoods(layout, narrow);
    hood.retain(|&p| s.uses(p));
    if hood.len() + seed.len() <= budget / 2 {
        seed.extend(hood);
    } else {
        // Too many to afford the neighbourhoods: the specular pairs alone.
        let lines = specular::specular_lines(layout);
        seed.extend(narrow.iter().flat_map(|&r| lines[r].iter().map(|&(l, v)| [l, v])));
    }
    let lattice_count = ((budget as f64 * cfg.scene_lattice_fraction) as usize).saturating_sub(seed.len());
    if lattice_count > 0 {
        seed.extend(lattice(n, lattice_count));
    }
    (seed.into_iter().take(budget.max(mandatory.len())).collect(), None)
}
