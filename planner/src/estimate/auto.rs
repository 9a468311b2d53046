//! `--interpolation auto`: which reconstruction a plan's measured images
//! support best, from their error estimates ([`super::estimate_error`]).

use super::ErrorEstimate;
use crate::interp::Interpolation;

/// The reconstructions `auto` chooses between.
pub const AUTO_CANDIDATES: [Interpolation; 5] = [
    Interpolation::Linear,
    Interpolation::Natural,
    Interpolation::CUBIC,
    Interpolation::Basis,
    Interpolation::BasisResidual,
];

/// Whether a plan was placed for the material (`basis`, `hybrid`,
/// `adaptive`, `paper`), where `auto` offers the basis reconstructions by
/// default. A lattice or random plan hits few highlights, and the basis
/// fills the unseen ones with a library material's and mispredicts them
/// while the held-out lattice pairs look fine: at 5 % on the glazed tile it
/// measured 0.115 against linear's 0.093, estimated 0.018
/// (docs/results/2026-12-16-basis.md).
pub fn is_material_plan(plan: &crate::SamplingPlan) -> bool {
    matches!(
        plan.parameters.get("strategy").and_then(|s| s.as_str()),
        Some("basis" | "hybrid" | "adaptive" | "paper")
    )
}

/// The candidates of `auto`: the interpolations, and the basis
/// reconstructions when `offer_basis`.
pub fn auto_candidates(offer_basis: bool) -> Vec<Interpolation> {
    AUTO_CANDIDATES
        .iter()
        .copied()
        .filter(|i| offer_basis || !i.needs_basis())
        .collect()
}

/// A basis reconstruction is chosen over the best interpolation only when
/// its estimate is at most this share of the interpolation's: the
/// estimates are within 0.67–1.5× of the truth, so a closer call is not a
/// reliable order. On a procedural diffuse material (hybrid plan, 12 %) the
/// basis was estimated 0.965× cubic's and measured 1.15× it.
pub const BASIS_MARGIN: f64 = 0.8;

/// The interpolation a plan was placed for, which `auto` keeps unless
/// another is clearly better: the one a `hybrid` or `adaptive` plan
/// records (its greedy placed the pairs where that interpolation errs
/// most). None for the other plans (a lattice, a random or a `paper` plan
/// was placed for no interpolation; a `basis` plan for the basis), where
/// the lowest estimate decides.
pub fn placed_for(plan: &crate::SamplingPlan) -> Option<Interpolation> {
    let p = &plan.parameters;
    if !matches!(p.get("strategy").and_then(|s| s.as_str()), Some("hybrid" | "adaptive")) {
        return None;
    }
    let i: Interpolation = p.get("interpolation")?.as_str()?.parse().ok()?;
    (!i.needs_basis()).then_some(i)
}

/// Another interpolation replaces the one a plan was placed for
/// ([`placed_for`]) only when its estimate is the lower one in at least
/// this share of the bootstrap replicates (held-out and validation pairs
/// resampled jointly for both): a one-sided 95 % test of "it is better",
/// instead of trusting any difference. Two estimates a few per cent apart
/// are not an order: on the estimate table the lowest estimate picked
/// natural or linear over a cubic-local that was truly 0.4–1.1 dB better
/// in 5 of the 60 cells of hybrid and adaptive plans, and the test keeps
/// cubic-local in 4 of them; where natural was truly better by 0.5–3 dB
/// the test switched in every cell (docs/results/2026-12-18-auto-choice.md).
pub const AUTO_CONFIDENCE: f64 = 0.95;

/// Bootstrap replicates of [`paired_win_share`].
pub const AUTO_REPLICATES: usize = 1000;

/// A splitmix64 stream: the bootstrap must be the same on every run.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// How often one estimate is below another over bootstrap resamples of
/// the held-out pairs ([`paired_win_shares`]): for the estimate, and for
/// each of its parts alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WinShares {
    /// The estimate (what `auto` weighs).
    pub estimate: f64,
    /// The cross-validation part alone.
    pub cross_validation: f64,
    /// The validation part alone (None without validation pairs).
    pub validation: Option<f64>,
}

/// The shares of `replicates` bootstrap resamples in which `a`'s estimate
/// (and each part) is below `b`'s: the held-out pairs are drawn with
/// replacement, the validation pairs with replacement within their
/// stratum, the same draw for both. None when the two did not hold out
/// the same pairs.
pub fn paired_win_shares(a: &ErrorEstimate, b: &ErrorEstimate, replicates: usize) -> Option<WinShares> {
    let (ea, eb) = (&a.evidence, &b.evidence);
    if !ea.aligned_with(eb) || ea.held.is_empty() || replicates == 0 {
        return None;
    }
    let m = ea.held.len();
    // The validation pairs of each stratum, to draw within it.
    let by_stratum: Vec<Vec<usize>> = match &ea.validation {
        Some(v) => (0..crate::validation::STRATA)
            .map(|s| (0..v.held.len()).filter(|&i| v.held[i].0 == s).collect())
            .collect(),
        None => Vec::new(),
    };
    let mut rng = SplitMix(0x5eed ^ m as u64);
    let (mut held, mut val) = (vec![0usize; m], Vec::new());
    let (mut est, mut cv, mut valid) = (0usize, 0usize, 0usize);
    for _ in 0..replicates {
        for h in held.iter_mut() {
            *h = rng.below(m);
        }
        val.clear();
        for members in by_stratum.iter().filter(|s| !s.is_empty()) {
            for _ in 0..members.len() {
                val.push(members[rng.below(members.len())]);
            }
        }
        est += usize::from(ea.estimate_over(&held, &val) < eb.estimate_over(&held, &val));
        cv += usize::from(ea.cv_over(&held) < eb.cv_over(&held));
        valid += usize::from(ea.validation_over(&val) < eb.validation_over(&val));
    }
    let share = |k: usize| k as f64 / replicates as f64;
    Some(WinShares {
        estimate: share(est),
        cross_validation: share(cv),
        validation: ea.validation.as_ref().map(|_| share(valid)),
    })
}

/// The share of `replicates` bootstrap resamples in which `a`'s estimate
/// is below `b`'s ([`paired_win_shares`]).
pub fn paired_win_share(a: &ErrorEstimate, b: &ErrorEstimate, replicates: usize) -> Option<f64> {
    paired_win_shares(a, b, replicates).map(|s| s.estimate)
}

/// For each interpolation estimated lower than `favourite`'s, the share of
/// the resamples in which it is the lower one ([`paired_win_share`]): what
/// `auto` weighed against [`AUTO_CONFIDENCE`]. Empty without a favourite
/// among the estimates.
pub fn shares_against(estimates: &[ErrorEstimate], favourite: Option<Interpolation>) -> Vec<(String, Option<f64>)> {
    let Some(name) = favourite.map(|f| f.to_string()) else {
        return Vec::new();
    };
    let Some(fav) = estimates.iter().find(|e| e.interpolation == name) else {
        return Vec::new();
    };
    estimates
        .iter()
        .filter(|e| e.estimated_rmse < fav.estimated_rmse)
        .filter(|e| e.interpolation.parse::<Interpolation>().is_ok_and(|i| !i.needs_basis()))
        .map(|e| (e.interpolation.clone(), paired_win_share(e, fav, AUTO_REPLICATES)))
        .collect()
}

/// The interpolation `auto` takes among the estimates of interpolations:
/// `favourite` unless one with a lower estimate beats it in
/// [`AUTO_CONFIDENCE`] of the replicates (the lowest such one); without a
/// favourite among them, the lowest.
fn interpolation_choice<'a>(
    estimates: &[&'a ErrorEstimate],
    favourite: Option<Interpolation>,
) -> Option<&'a ErrorEstimate> {
    let lowest = estimates
        .iter()
        .copied()
        .min_by(|a, b| a.estimated_rmse.total_cmp(&b.estimated_rmse))?;
    let Some(fav) = favourite.and_then(|f| {
        let name = f.to_string();
        estimates.iter().copied().find(|e| e.interpolation == name)
    }) else {
        return Some(lowest);
    };
    let mut clear: Vec<&ErrorEstimate> = Vec::new();
    for &e in estimates {
        if e.estimated_rmse >= fav.estimated_rmse || std::ptr::eq(e, fav) {
            continue;
        }
        match paired_win_share(e, fav, AUTO_REPLICATES) {
            Some(share) if share >= AUTO_CONFIDENCE => clear.push(e),
            Some(share) => tracing::debug!(
                "auto: {} estimated {:.5} against {}'s {:.5}, lower in {:.0} % of the resamples: keeping {}",
                e.interpolation,
                e.estimated_rmse,
                fav.interpolation,
                fav.estimated_rmse,
                100.0 * share,
                fav.interpolation
            ),
            None => clear.push(e), // no evidence to weigh: the estimate decides
        }
    }
    Some(
        clear
            .into_iter()
            .min_by(|a, b| a.estimated_rmse.total_cmp(&b.estimated_rmse))
            .unwrap_or(fav),
    )
}

/// The estimate `auto` takes for a plan placed for `favourite`
/// ([`placed_for`]): among the interpolations, the favourite unless
/// another is clearly better, else the lowest estimate; a basis
/// reconstruction instead when its estimate is at most [`BASIS_MARGIN`] of
/// the lowest interpolation's.
pub fn auto_choice(estimates: &[ErrorEstimate], favourite: Option<Interpolation>) -> &ErrorEstimate {
    let is_basis = |e: &ErrorEstimate| e.interpolation.parse::<Interpolation>().is_ok_and(|i| i.needs_basis());
    let interps: Vec<&ErrorEstimate> = estimates.iter().filter(|e| !is_basis(e)).collect();
    let lowest_interp = interps
        .iter()
        .copied()
        .min_by(|a, b| a.estimated_rmse.total_cmp(&b.estimated_rmse));
    let basis = estimates
        .iter()
        .filter(|e| is_basis(e))
        .min_by(|a, b| a.estimated_rmse.total_cmp(&b.estimated_rmse));
    match (lowest_interp, basis) {
        (Some(i), Some(b)) if b.estimated_rmse <= BASIS_MARGIN * i.estimated_rmse => b,
        (Some(_), _) => interpolation_choice(&interps, favourite).expect("an interpolation among the estimates"),
        (None, Some(b)) => b,
        (None, None) => panic!("auto estimates at least one candidate"),
    }
}
#[cfg(test)]
mod tests {
    use super::super::{EstimateEvidence, EstimateMethod};
    use super::*;

    /// An estimate whose held-out pairs have errors `errors` (weight 1 each).
    fn estimate(interpolation: Interpolation, errors: &[f64]) -> ErrorEstimate {
        let evidence = EstimateEvidence {
            held: errors.iter().enumerate().map(|(t, &e)| (t, e, 1.0)).collect(),
            unmeasured_weight: 1.0,
            validation: None,
        };
        let all: Vec<usize> = (0..errors.len()).collect();
        let rmse = evidence.estimate_over(&all, &[]);
        ErrorEstimate {
            interpolation: interpolation.to_string(),
            method: EstimateMethod::CrossValidation,
            cv_rmse: rmse,
            validation_rmse: None,
            validation_pairs: 0,
            estimated_rmse: rmse,
            plain_rmse: rmse,
            folds: 10,
            held_out: errors.len(),
            pixels: 1,
            evidence,
        }
    }

    /// Heavy-tailed held-out errors, as near a highlight: most pairs small,
    /// a few large.
    fn heavy_tailed(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix(seed);
        (0..n)
            .map(|_| {
                let u = (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
                1e-4 / (1.0 - u * 0.99).powi(2)
            })
            .collect()
    }

    #[test]
    fn a_lower_estimate_within_the_noise_keeps_the_plans_interpolation_and_a_clear_one_replaces_it() {
        let cubic = heavy_tailed(300, 1);
        // Natural: the same pairs, 3 % lower on average but not on every
        // pair (a different error on each): not an order.
        let mut rng = SplitMix(2);
        let close: Vec<f64> = cubic
            .iter()
            .map(|&e| e * (0.97 + 0.6 * ((rng.next() >> 11) as f64 / (1u64 << 53) as f64 - 0.5)))
            .collect();
        let ests = [
            estimate(Interpolation::Natural, &close),
            estimate(Interpolation::CUBIC, &cubic),
        ];
        assert!(ests[0].estimated_rmse < ests[1].estimated_rmse);
        let share = paired_win_share(&ests[0], &ests[1], AUTO_REPLICATES).unwrap();
        assert!(share < AUTO_CONFIDENCE, "{share}");
        assert_eq!(
            auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation,
            "cubic-local"
        );

        // Natural at half the error on every pair: clear.
        let half: Vec<f64> = cubic.iter().map(|e| 0.5 * e).collect();
        let ests = [
            estimate(Interpolation::Natural, &half),
            estimate(Interpolation::CUBIC, &cubic),
        ];
        assert_eq!(paired_win_share(&ests[0], &ests[1], AUTO_REPLICATES), Some(1.0));
        assert_eq!(auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation, "natural");

        // Without cubic-local among the candidates, or for a plan placed
        // for no interpolation, the lowest estimate.
        let ests = [
            estimate(Interpolation::Natural, &cubic),
            estimate(Interpolation::Linear, &close),
        ];
        assert_eq!(auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation, "linear");
        let ests = [
            estimate(Interpolation::Natural, &close),
            estimate(Interpolation::CUBIC, &cubic),
        ];
        assert_eq!(auto_choice(&ests, None).interpolation, "natural");
    }

    #[test]
    fn the_plans_interpolation_is_the_one_hybrid_and_adaptive_plans_were_placed_for() {
        let layout = crate::Layout::ubo2003();
        let mut plan = crate::SamplingPlan::uniform(&layout, 300);
        assert_eq!(placed_for(&plan), None);
        plan.parameters = serde_json::json!({"strategy": "hybrid", "interpolation": "natural"});
        assert_eq!(placed_for(&plan), Some(Interpolation::Natural));
        plan.parameters = serde_json::json!({"strategy": "adaptive", "interpolation": "cubic-local"});
        assert_eq!(placed_for(&plan), Some(Interpolation::CUBIC));
        plan.parameters = serde_json::json!({"strategy": "paper", "interpolation": "cubic-local"});
        assert_eq!(placed_for(&plan), None);
        plan.parameters = serde_json::json!({"strategy": "hybrid", "interpolation": "basis"});
        assert_eq!(placed_for(&plan), None);
    }

    #[test]
    fn estimates_of_different_held_out_pairs_are_not_resampled_together() {
        let a = estimate(Interpolation::Natural, &[1e-4, 2e-4, 3e-4]);
        let b = estimate(Interpolation::CUBIC, &[1e-3, 2e-3]);
        assert_eq!(paired_win_share(&a, &b, 100), None);
        // Then the estimate alone decides.
        assert_eq!(
            auto_choice(&[a, b], Some(Interpolation::CUBIC)).interpolation,
            "natural"
        );
    }

    #[test]
    fn a_clearly_lower_basis_estimate_still_wins() {
        let cubic = heavy_tailed(200, 3);
        let low: Vec<f64> = cubic.iter().map(|e| 0.3 * e).collect();
        let ests = [
            estimate(Interpolation::CUBIC, &cubic),
            estimate(Interpolation::Basis, &low),
        ];
        assert_eq!(auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation, "basis");
    }
}
