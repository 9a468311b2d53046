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

/// `seed` completed to `budget` pairs the uniform plan's way: the densest
/// regular k×k lattice on the HU image that fits beside it, then
/// farthest-point fill ([`crate::plan::farthest_fill`]). The alternative to
/// laying the whole rest farthest-point first, which [`choose_lattice`]
/// weighs on the slices' product model.
pub(crate) fn regular_fill(n: usize, seed: &BTreeSet<[usize; 2]>, budget: usize) -> BTreeSet<[usize; 2]> {
    crate::plan::lattice_then_farthest(n, seed, budget, |_| true)
}

/// How the lattice of an all-lattice one-shot plan was laid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LatticeLayout {
    /// Farthest-point first around the border and the priors.
    FarthestPoint,
    /// The densest regular lattice that fits, then farthest-point fill.
    Regular,
}

/// Where the slices give the greedy nothing (the plan is the border, the
/// priors and a lattice), which of the two lattices to lay: the one whose
/// plan interpolates the slices' product model with the lower error.
///
/// Why: neither lattice wins everywhere. Against each other they swing by
/// ±0.3–1.1 dB per pixel with the pair count, as one or the other happens
/// to line up with the rings of the HU image, and the product model, crude
/// as it is about highlights, carries those rings. On 6 low-contrast
/// materials at 5 counts each the farthest-point lattice was chosen only
/// where it was truly better than the regular one
/// (docs/results/2026-12-18-crossing-contrast.md). `farthest` is the plan
/// with its lattice laid farthest-point, `before` what it held before the
/// lattice (border and priors); the regular plan has as many pairs.
pub(crate) fn choose_lattice(
    n: usize,
    farthest: Vec<[usize; 2]>,
    before: &BTreeSet<[usize; 2]>,
    product: &[f64],
    interpolation: crate::Interpolation,
) -> Result<LatticeChoice, crate::PlanError> {
    let regular: Vec<[usize; 2]> = regular_fill(n, before, farthest.len()).into_iter().collect();
    debug_assert_eq!(regular.len(), farthest.len().max(before.len()));
    let reference = greedy::Reference {
        n,
        ch: 1,
        values: product,
        weights: None,
    };
    let errors = [
        reference.error(&farthest, interpolation)?,
        reference.error(&regular, interpolation)?,
    ];
    // Ties (and a NaN) keep the farthest-point lattice, the planner before.
    let (pairs, layout) = if errors[1] < errors[0] {
        (regular, LatticeLayout::Regular)
    } else {
        (farthest, LatticeLayout::FarthestPoint)
    };
    Ok(LatticeChoice { pairs, layout, errors })
}

/// What [`choose_lattice`] laid.
#[derive(Debug, Clone)]
pub(crate) struct LatticeChoice {
    /// The plan's pairs.
    pub pairs: Vec<[usize; 2]>,
    /// How its lattice was laid.
    pub layout: LatticeLayout,
    /// The squared errors of interpolating the product model from the
    /// farthest-point and the regular plan.
    pub errors: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Interpolation;

    #[test]
    fn the_regular_fill_keeps_the_seed_and_lays_the_densest_lattice_that_fits() {
        let n = 81;
        let seed: BTreeSet<[usize; 2]> = crate::plan::border_samples(n, n, 40).into_iter().collect();
        for budget in [300, 788, 1312] {
            let out = regular_fill(n, &seed, budget);
            assert_eq!(out.len(), budget);
            assert!(seed.is_subset(&out));
            // Some k×k lattice is in it whole, and the next denser one is not.
            let k = (2..=n)
                .rev()
                .find(|&k| {
                    let axis = crate::plan::lattice_axis(n, k);
                    axis.iter().all(|&l| axis.iter().all(|&v| out.contains(&[l, v])))
                })
                .unwrap();
            assert!(
                k * k <= budget && (k + 1) * (k + 1) > budget - seed.len(),
                "{budget}: k {k}"
            );
        }
        // A budget below the seed adds nothing.
        assert_eq!(regular_fill(n, &seed, 10), seed);
    }

    #[test]
    fn the_lattice_that_interpolates_the_product_model_better_is_laid() {
        let n = 81;
        let seed: BTreeSet<[usize; 2]> = crate::plan::border_samples(n, n, 40).into_iter().collect();
        let budget = 788;
        let farthest: Vec<[usize; 2]> = crate::plan::farthest_fill(n, seed.clone(), budget - seed.len(), |_| true)
            .into_iter()
            .collect();
        let regular: Vec<[usize; 2]> = regular_fill(n, &seed, budget).into_iter().collect();
        let err = |v: &[f64], p: &[[usize; 2]]| {
            greedy::Reference {
                n,
                ch: 1,
                values: v,
                weights: None,
            }
            .error(p, Interpolation::CUBIC)
            .unwrap()
        };
        // Two models: each lattice must lose on one of them for the test to
        // see both choices.
        let ripple: Vec<f64> = (0..n * n)
            .map(|t| 1.0 + 0.5 * ((t / n) as f64 * 0.9).sin() * ((t % n) as f64 * 1.3).cos())
            .collect();
        let rows: Vec<f64> = (0..n * n).map(|t| 1.0 + ((t / n) % 3) as f64).collect();
        let mut seen = BTreeSet::new();
        for model in [&ripple, &rows] {
            let LatticeChoice {
                pairs,
                layout: how,
                errors,
            } = choose_lattice(n, farthest.clone(), &seed, model, Interpolation::CUBIC).unwrap();
            assert_eq!(errors, [err(model, &farthest), err(model, &regular)]);
            let want = if errors[1] < errors[0] {
                LatticeLayout::Regular
            } else {
                LatticeLayout::FarthestPoint
            };
            assert_eq!(how, want, "{errors:?}");
            assert_eq!(
                pairs,
                if how == LatticeLayout::Regular {
                    regular.clone()
                } else {
                    farthest.clone()
                }
            );
            seen.insert(format!("{how:?}"));
        }
        assert_eq!(seen.len(), 2, "both layouts chosen once: {seen:?}");
    }
}
