//! Validation pairs: a few pairs measured only to know the error (issue 14).
//!
//! Cross-validation holds out *planned* pairs, and a planned pair is not
//! like an unmeasured one: the planner put it where the ABRDF bends. At the
//! same support range a held-out planned pair measured 2–2.7× harder than
//! an unmeasured one (docs/results/2026-12-15-error-estimate.md). Validation
//! pairs are drawn at random from the pairs a plan leaves unmeasured, so
//! their mean error estimates the unmeasured pairs' without that bias.
//!
//! The error of the unmeasured pairs is heavy-tailed: near sharp
//! highlights 1 % of the pairs can hold 90 % of the squared error, and a
//! plain random sample of 64 pairs then misses them and reads low. The draw
//! is therefore **stratified by the half-vector angle** θh (the angle
//! between the surface normal and the half vector of light and view, 0 at
//! the mirror configuration), which is known from the layout alone:
//! [`STRATUM_EDGES_DEG`] cut the pairs into near-mirror, flank and the rest,
//! and [`STRATUM_SHARES`] over-sample the first two, where highlight error
//! sits. The stratified mean (each stratum's mean error weighted by
//! its share of the unmeasured pairs) stays unbiased whatever the
//! allocation. Within a stratum the pairs, in HU order, are cut into equal
//! runs and one is drawn from each run, so every part of the layout is
//! represented.
//!
//! These constants were chosen on the shared and synthetic materials by
//! simulating the draw 100 times per plan (docs/results/2026-12-17-validation-pairs.md);
//! they encode physics (highlights sit at small θh), not a material.

use std::collections::BTreeSet;

use crate::layout::Layout;
use crate::vec3;
use crate::PlanError;

/// θh (degrees) between the strata: near-mirror below the first, flank up to
/// the second, the rest above.
pub const STRATUM_EDGES_DEG: [f64; 2] = [8.0, 20.0];

/// The share of the validation pairs each stratum gets (near-mirror, flank,
/// rest). Of the UBO2003 pairs 2.4 % lie below 8°, 12.1 % between 8° and
/// 20° and 85.5 % above, so the near-mirror stratum is sampled about 18×
/// as densely as the rest, the flank about 3.5×.
pub const STRATUM_SHARES: [f64; 3] = [0.25, 0.25, 0.5];

/// Number of strata.
pub const STRATA: usize = STRATUM_SHARES.len();

/// The half-vector angle θh of a (light, view) pair, in degrees: 0 at the
/// mirror configuration. A light and view exactly opposite at grazing (no
/// half vector) count as mirror.
pub fn half_angle_deg(layout: &Layout, light: usize, view: usize) -> f64 {
    let h = vec3::add(
        layout.directions[light].unit_vector(),
        layout.directions[view].unit_vector(),
    );
    let len = vec3::norm(h);
    if len < 1e-12 {
        return 0.0;
    }
    (h[2] / len).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The stratum (0 near-mirror, 1 flank, 2 rest) of a pair.
pub fn stratum(layout: &Layout, light: usize, view: usize) -> usize {
    let a = half_angle_deg(layout, light, view);
    STRATUM_EDGES_DEG.iter().filter(|&&e| a >= e).count()
}

/// How many of `count` draws each stratum gets, given how many pairs each
/// holds: in proportion to the shares; a stratum too small for its part
/// gives all it holds and the rest is shared out again among the others
/// (largest remainders round).
pub fn allocate(count: usize, sizes: [usize; STRATA]) -> [usize; STRATA] {
    let mut k = [0usize; STRATA];
    let mut open: Vec<usize> = (0..STRATA).filter(|&s| sizes[s] > 0).collect();
    let mut left = count.min(sizes.iter().sum());
    loop {
        let shares: f64 = open.iter().map(|&s| STRATUM_SHARES[s]).sum();
        let full: Vec<usize> = open
            .iter()
            .copied()
            .filter(|&s| left as f64 * STRATUM_SHARES[s] / shares >= sizes[s] as f64)
            .collect();
        if full.is_empty() {
            break;
        }
        for s in full {
            k[s] = sizes[s];
            left -= sizes[s];
            open.retain(|&o| o != s);
        }
    }
    let shares: f64 = open.iter().map(|&s| STRATUM_SHARES[s]).sum();
    let exact: Vec<(usize, f64)> = open
        .iter()
        .map(|&s| (s, left as f64 * STRATUM_SHARES[s] / shares))
        .collect();
    for &(s, x) in &exact {
        k[s] = x.floor() as usize;
    }
    let mut rest = left - exact.iter().map(|e| e.1.floor() as usize).sum::<usize>();
    let mut by_fraction = exact.clone();
    by_fraction.sort_by(|a, b| (b.1 - b.1.floor()).total_cmp(&(a.1 - a.1.floor())).then(a.0.cmp(&b.0)));
    for &(s, _) in &by_fraction {
        if rest == 0 {
            break;
        }
        k[s] += 1;
        rest -= 1;
    }
    k
}

/// The pairs of `layout` not in `measured`, in HU order, each with its stratum.
fn unmeasured_by_stratum<'a>(
    layout: &'a Layout,
    measured: &'a BTreeSet<[usize; 2]>,
) -> impl Iterator<Item = (usize, [usize; 2])> + 'a {
    let n = layout.len();
    (0..n * n)
        .map(move |t| [t / n, t % n])
        .filter(|p| !measured.contains(p))
        .map(|p| (stratum(layout, p[0], p[1]), p))
}

/// How many pairs of `layout` outside `measured` each stratum holds (the
/// weights of [`stratified_mean`]).
pub fn unmeasured_per_stratum(layout: &Layout, measured: &BTreeSet<[usize; 2]>) -> [usize; STRATA] {
    let mut sizes = [0usize; STRATA];
    for (s, _) in unmeasured_by_stratum(layout, measured) {
        sizes[s] += 1;
    }
    sizes
}

/// `count` validation pairs among the pairs of `layout` not in `measured`,
/// stratified by θh, seeded. Fails when the plan leaves `count` pairs or
/// fewer unmeasured (at least one must stay unmeasured).
pub fn draw(
    layout: &Layout,
    measured: &BTreeSet<[usize; 2]>,
    count: usize,
    seed: u64,
) -> Result<Vec<[usize; 2]>, PlanError> {
    let mut pools: [Vec<[usize; 2]>; STRATA] = Default::default();
    for (s, p) in unmeasured_by_stratum(layout, measured) {
        pools[s].push(p);
    }
    let free: usize = pools.iter().map(Vec::len).sum();
    if count >= free {
        return Err(PlanError::InvalidArgument(format!(
            "{count} validation pairs asked for, but the plan leaves only {free} pairs unmeasured \
             (at least one must stay unmeasured)"
        )));
    }
    let k = allocate(count, [pools[0].len(), pools[1].len(), pools[2].len()]);
    let mut state = seed ^ 0xD1B5_4A32_D192_ED03;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as usize
    };
    let mut out = Vec::with_capacity(count);
    for (pool, &ks) in pools.iter().zip(&k) {
        for j in 0..ks {
            // Run j of the stratum's pairs in HU order: equal lengths to within one.
            let (lo, hi) = (j * pool.len() / ks, (j + 1) * pool.len() / ks);
            out.push(pool[lo + next() % (hi - lo).max(1)]);
        }
    }
    out.sort_unstable();
    Ok(out)
}

/// The stratified mean of held-out errors: each stratum's mean error,
/// weighted by `sizes` (how many unmeasured pairs it holds). A stratum
/// with unmeasured pairs but no held-out pair (a hand-made validation set)
/// takes the mean of all held-out pairs.
pub fn stratified_mean(sizes: [usize; STRATA], held: &[(usize, f64)]) -> f64 {
    let pooled = held.iter().map(|h| h.1).sum::<f64>() / held.len().max(1) as f64;
    let total: usize = sizes.iter().sum();
    if total == 0 {
        return pooled;
    }
    (0..STRATA)
        .map(|s| {
            let (sum, m) = held
                .iter()
                .filter(|h| h.0 == s)
                .fold((0.0, 0usize), |(a, c), h| (a + h.1, c + 1));
            let mean = if m > 0 { sum / m as f64 } else { pooled };
            mean * sizes[s] as f64 / total as f64
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mirror_configuration_has_a_zero_half_angle() {
        let l = Layout::ubo2003();
        // Direction 7 is (30°, 0°); its mirror (30°, 180°) is 7 + 6.
        assert!(half_angle_deg(&l, 7, 13) < 1e-9);
        assert_eq!(stratum(&l, 7, 13), 0);
        // Retro-reflection at 75°: the half vector is the direction itself.
        assert!((half_angle_deg(&l, 80, 80) - 75.0).abs() < 1e-9);
        assert_eq!(stratum(&l, 80, 80), 2);
    }

    #[test]
    fn allocation_respects_shares_and_small_strata() {
        assert_eq!(allocate(64, [1000, 1000, 1000]), [16, 16, 32]);
        // 5 near-mirror pairs: the other 59 go 1 : 2 (19.7 and 39.3, rounded to 64 in all).
        assert_eq!(allocate(64, [5, 1000, 1000]), [5, 20, 39]);
        assert_eq!(allocate(10, [2, 3, 4]), [2, 3, 4]);
        assert_eq!(allocate(0, [10, 10, 10]), [0, 0, 0]);
        assert_eq!(allocate(3, [10, 10, 10]), [1, 1, 1]);
        assert_eq!(allocate(64, [0, 0, 1000]), [0, 0, 64]);
    }

    #[test]
    fn draws_are_stratified_seeded_and_outside_the_plan() {
        let l = Layout::ubo2003();
        let measured: BTreeSet<[usize; 2]> = (0..81).map(|i| [i, i]).collect();
        let v = draw(&l, &measured, 64, 1).unwrap();
        assert_eq!(v.len(), 64);
        assert!(v.iter().all(|p| !measured.contains(p)));
        assert_eq!(v.iter().collect::<BTreeSet<_>>().len(), 64, "no pair twice");
        let per: Vec<usize> = (0..STRATA)
            .map(|s| v.iter().filter(|p| stratum(&l, p[0], p[1]) == s).count())
            .collect();
        assert_eq!(per, vec![16, 16, 32]);
        assert_eq!(draw(&l, &measured, 64, 1).unwrap(), v);
        assert_ne!(draw(&l, &measured, 64, 2).unwrap(), v);
        let e = draw(&l, &measured, 81 * 81 - 81, 1).unwrap_err();
        assert!(e.to_string().contains("leaves only 6480"), "{e}");
    }

    #[test]
    fn the_stratified_mean_weights_strata_by_their_unmeasured_pairs() {
        // Stratum 0 holds 10 % of the pairs at error 10, the rest error 1:
        // 16 + 16 + 32 draws give the population mean, not the sample mean.
        let mut held = vec![(0, 10.0); 16];
        held.extend(vec![(1, 1.0); 16]);
        held.extend(vec![(2, 1.0); 32]);
        let m = stratified_mean([100, 300, 600], &held);
        assert!((m - (0.1 * 10.0 + 0.9)).abs() < 1e-12, "{m}");
        // An empty stratum takes the pooled mean.
        let m = stratified_mean([100, 300, 600], &held[..32]);
        let pooled = (16.0 * 10.0 + 16.0) / 32.0;
        assert!((m - (0.1 * 10.0 + 0.3 + 0.6 * pooled)).abs() < 1e-12, "{m}");
    }
}
