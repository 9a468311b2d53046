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
/// records (the hybrid greedy, and the adaptive plan's seed and first
/// round, placed the pairs where that interpolation errs most on the
/// slices' models; the adaptive plan's later rounds follow the
/// measurements). None for the other plans (a lattice, a random or a
/// `paper` plan was placed for no interpolation; a `basis` plan for the
/// basis), where the lowest estimate decides.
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
/// resampled, the same draw for both): a one-sided 95 % test against the
/// noise of the held-out pairs, instead of trusting any difference. It does
/// not see a bias of the estimates: where cross-validation reads one
/// interpolation too favourably it is sure of that in every resample.
/// Measured on the estimate table's 60 cells of hybrid and adaptive plans:
/// the lowest estimate picked natural or linear over a cubic-local that was
/// truly 0.4–1.1 dB better in 5 of them; the test keeps cubic-local in 4;
/// where natural or linear was truly better by more than 0.3 dB the test
/// switched in every cell (docs/results/2026-12-18-auto-choice.md, where
/// the limits of that measurement are stated).
pub const AUTO_CONFIDENCE: f64 = 0.95;

/// Bootstrap replicates of [`paired_win_shares`].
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

/// Interpolations estimated lower than the plan's own, each with the share
/// of the resamples in which it is lower (None: not resampled together).
pub type LowerShares = Vec<(String, Option<f64>)>;

/// For each interpolation estimated lower than the one the plan was
/// placed for (`placed`, [`placed_for`]), the share of the resamples in
/// which it is the lower one ([`paired_win_share`]; None when the two
/// cannot be resampled together): what `auto` weighed against
/// [`AUTO_CONFIDENCE`]. Empty when `placed` is not among the estimates or
/// its estimate is not a number.
pub fn lower_than_placed_for(estimates: &[ErrorEstimate], placed: Option<Interpolation>) -> LowerShares {
    let Some(fav) = placed_estimate(estimates.iter(), placed) else {
        return Vec::new();
    };
    estimates
        .iter()
        .filter(|e| e.estimated_rmse < fav.estimated_rmse)
        .filter(|e| e.interpolation.parse::<Interpolation>().is_ok_and(|i| !i.needs_basis()))
        .map(|e| (e.interpolation.clone(), paired_win_share(e, fav, AUTO_REPLICATES)))
        .collect()
}

/// The estimate of `placed` among `estimates`, if it is a finite number
/// (a NaN would win every comparison it is in).
fn placed_estimate<'a>(
    mut estimates: impl Iterator<Item = &'a ErrorEstimate>,
    placed: Option<Interpolation>,
) -> Option<&'a ErrorEstimate> {
    let name = placed?.to_string();
    estimates
        .find(|e| e.interpolation == name)
        .filter(|e| e.estimated_rmse.is_finite())
}

/// The interpolation `auto` takes among the estimates of interpolations:
/// the one the plan was placed for (`placed`) unless one with a lower
/// estimate beats it in [`AUTO_CONFIDENCE`] of the resamples (`shares`, from
/// [`lower_than_placed_for`]; then the lowest such one); without it among
/// them, the lowest.
fn interpolation_choice<'a>(
    estimates: &[&'a ErrorEstimate],
    placed: Option<Interpolation>,
    shares: &[(String, Option<f64>)],
) -> Option<&'a ErrorEstimate> {
    let by_estimate = |a: &&ErrorEstimate, b: &&ErrorEstimate| a.estimated_rmse.total_cmp(&b.estimated_rmse);
    let lowest = estimates.iter().copied().min_by(by_estimate)?;
    let Some(fav) = placed_estimate(estimates.iter().copied(), placed) else {
        return Some(lowest);
    };
    // No share: nothing to weigh, the estimate decides.
    let clear = shares
        .iter()
        .filter(|(_, share)| share.is_none_or(|s| s >= AUTO_CONFIDENCE))
        .filter_map(|(name, _)| estimates.iter().copied().find(|e| &e.interpolation == name))
        .min_by(by_estimate);
    if clear.is_none() && !shares.is_empty() {
        tracing::debug!(
            "auto: keeping {}, which the plan was placed for: {shares:?} of the resamples lower",
            fav.interpolation
        );
    }
    Some(clear.unwrap_or(fav))
}

/// What `auto` took, and the shares it weighed ([`lower_than_placed_for`]).
#[derive(Debug, Clone)]
pub struct AutoPick<'a> {
    /// The estimate taken.
    pub chosen: &'a ErrorEstimate,
    /// Each interpolation estimated lower than the plan's own, with the
    /// share of the resamples in which it is lower.
    pub lower_than_placed_for: LowerShares,
}

/// The estimate `auto` takes for a plan placed for `placed`
/// ([`placed_for`]): among the interpolations, that one unless another is
/// clearly better, else the lowest estimate; a basis reconstruction
/// instead when its estimate is at most [`BASIS_MARGIN`] of the lowest
/// interpolation's (the basis rule predates the test and compares with
/// the lowest, not with the one kept).
pub fn auto_pick(estimates: &[ErrorEstimate], placed: Option<Interpolation>) -> AutoPick<'_> {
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
    let shares = lower_than_placed_for(estimates, placed);
    let chosen = match (lowest_interp, basis) {
        (Some(i), Some(b)) if b.estimated_rmse <= BASIS_MARGIN * i.estimated_rmse => b,
        (Some(_), _) => interpolation_choice(&interps, placed, &shares).expect("an interpolation among the estimates"),
        (None, Some(b)) => b,
        (None, None) => panic!("auto estimates at least one candidate"),
    };
    AutoPick {
        chosen,
        lower_than_placed_for: shares,
    }
}

/// The estimate of [`auto_pick`].
pub fn auto_choice(estimates: &[ErrorEstimate], placed: Option<Interpolation>) -> &ErrorEstimate {
    auto_pick(estimates, placed).chosen
}

#[cfg(test)]
mod tests {
    use super::super::{EstimateEvidence, EstimateMethod, HeldOutPair, ValidationHoldout};
    use super::*;

    /// An estimate from held-out pairs with errors `errors` (weight 1 each)
    /// and, when given, validation pairs (stratum, error).
    fn estimate_with(
        interpolation: Interpolation,
        errors: &[f64],
        validation: Option<&[(usize, f64)]>,
    ) -> ErrorEstimate {
        let evidence = EstimateEvidence {
            held: errors
                .iter()
                .enumerate()
                .map(|(target, &mse)| HeldOutPair {
                    target,
                    mse,
                    weight: 1.0,
                })
                .collect(),
            unmeasured_weight: 1.0,
            validation: validation.map(|v| ValidationHoldout {
                held: v.to_vec(),
                targets: (0..v.len()).map(|i| 10_000 + i).collect(),
                stratum_sizes: [100, 400, 3000],
            }),
        };
        let (all, val): (Vec<usize>, Vec<usize>) = (
            (0..errors.len()).collect(),
            (0..validation.map_or(0, |v| v.len())).collect(),
        );
        let rmse = evidence.estimate_over(&all, &val);
        ErrorEstimate {
            interpolation: interpolation.to_string(),
            method: EstimateMethod::CrossValidation,
            cv_rmse: evidence.cv_over(&all),
            validation_rmse: evidence.validation_over(&val),
            validation_pairs: val.len(),
            estimated_rmse: rmse,
            plain_rmse: rmse,
            folds: 10,
            held_out: errors.len(),
            pixels: 1,
            evidence,
        }
    }

    fn estimate(interpolation: Interpolation, errors: &[f64]) -> ErrorEstimate {
        estimate_with(interpolation, errors, None)
    }

    /// Uniform numbers in [0, 1) from a seeded stream.
    fn uniforms(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix(seed);
        (0..n)
            .map(|_| (rng.next() >> 11) as f64 / (1u64 << 53) as f64)
            .collect()
    }

    /// `base` times per-pair factors of mean `ratio` and ±30 % spread,
    /// rescaled so that the sum is exactly `ratio` × `base`'s.
    fn jittered(base: &[f64], ratio: f64, seed: u64) -> Vec<f64> {
        let raw: Vec<f64> = base
            .iter()
            .zip(uniforms(base.len(), seed))
            .map(|(&e, u)| e * (1.0 + 0.6 * (u - 0.5)))
            .collect();
        let scale = ratio * base.iter().sum::<f64>() / raw.iter().sum::<f64>();
        raw.iter().map(|e| e * scale).collect()
    }

    #[test]
    fn a_lower_estimate_within_the_noise_keeps_the_plans_interpolation_and_a_clear_one_replaces_it() {
        // 300 held-out pairs; natural 1 % lower in all, with each pair's
        // error ±30 % apart: the resamples' spread of the ratio is ~1 %,
        // so natural is lower in about 80 % of them (for any seed).
        let cubic: Vec<f64> = uniforms(300, 1).iter().map(|u| 1e-4 * (0.5 + u)).collect();
        let close = jittered(&cubic, 0.99, 2);
        let ests = [
            estimate(Interpolation::Natural, &close),
            estimate(Interpolation::CUBIC, &cubic),
        ];
        assert!(ests[0].estimated_rmse < ests[1].estimated_rmse);
        let share = paired_win_share(&ests[0], &ests[1], AUTO_REPLICATES).unwrap();
        assert!((0.55..0.95).contains(&share), "{share}");
        assert_eq!(
            auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation,
            "cubic-local"
        );
        assert_eq!(
            lower_than_placed_for(&ests, Some(Interpolation::CUBIC)),
            vec![("natural".to_string(), Some(share))]
        );

        // Natural 10 % lower with the same spread: clear.
        let clear = jittered(&cubic, 0.9, 2);
        let ests = [
            estimate(Interpolation::Natural, &clear),
            estimate(Interpolation::CUBIC, &cubic),
        ];
        assert!(paired_win_share(&ests[0], &ests[1], AUTO_REPLICATES).unwrap() >= AUTO_CONFIDENCE);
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
        // A plan's own estimate that is not a number is no favourite.
        let ests = [
            estimate(Interpolation::Natural, &close),
            estimate(Interpolation::CUBIC, &[f64::NAN; 300]),
        ];
        assert_eq!(auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation, "natural");
        assert!(lower_than_placed_for(&ests, Some(Interpolation::CUBIC)).is_empty());
    }

    #[test]
    fn the_validation_pairs_are_resampled_within_their_strata_with_the_held_out_pairs() {
        // The same held-out errors; natural lower only on the validation
        // pairs, by half in every one: the estimate and the validation part
        // are lower in every resample, cross-validation in none.
        let held: Vec<f64> = uniforms(200, 3).iter().map(|u| 1e-4 * (0.5 + u)).collect();
        let strata = [0usize, 1, 2];
        let val: Vec<(usize, f64)> = uniforms(64, 4)
            .iter()
            .enumerate()
            .map(|(i, u)| (strata[i % 3], 1e-4 * (0.5 + u)))
            .collect();
        let halved: Vec<(usize, f64)> = val.iter().map(|&(s, e)| (s, 0.5 * e)).collect();
        let natural = estimate_with(Interpolation::Natural, &held, Some(&halved));
        let cubic = estimate_with(Interpolation::CUBIC, &held, Some(&val));
        let shares = paired_win_shares(&natural, &cubic, 200).unwrap();
        assert_eq!(
            shares,
            WinShares {
                estimate: 1.0,
                cross_validation: 0.0,
                validation: Some(1.0)
            }
        );
        // Other validation pairs: not resampled together.
        let mut other = cubic.clone();
        other.evidence.validation.as_mut().unwrap().targets[0] += 1;
        assert_eq!(paired_win_shares(&natural, &other, 200), None);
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
        let cubic: Vec<f64> = uniforms(200, 5).iter().map(|u| 1e-4 * (0.5 + u)).collect();
        let low: Vec<f64> = cubic.iter().map(|e| 0.3 * e).collect();
        let ests = [
            estimate(Interpolation::CUBIC, &cubic),
            estimate(Interpolation::Basis, &low),
        ];
        assert_eq!(auto_choice(&ests, Some(Interpolation::CUBIC)).interpolation, "basis");
    }
}
