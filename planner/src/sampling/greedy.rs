//! Error-driven greedy placement: starting from a seed set, repeatedly add
//! the HU positions where the reconstruction of a reference ABRDF is worst.
//!
//! With the true mean ABRDF as reference this is the quality *ceiling* a
//! single global plan can reach (SPEC §11); with the approximate ABRDF from
//! the slices it is the placement step of the `hybrid` planner. Positions
//! are added in batches (1/20 of the budget), at most one per 3×3 index
//! neighbourhood per batch, and the operator is recompiled between batches.

use std::collections::BTreeSet;

use crate::interp::{Interpolation, InterpolationOperator, OutsideHull, ValueClamp};
use crate::PlanError;

/// A reference to place samples against: `n × n × ch` values, HU order,
/// and optionally a weight per position (how much its error counts; a
/// position of weight 0 never attracts a sample).
pub struct Reference<'a> {
    /// Directions per axis (the HU image is n × n).
    pub n: usize,
    /// Channels per position.
    pub ch: usize,
    /// The reference values, `n × n × ch`, HU order.
    pub values: &'a [f64],
    /// Optional weight per position (n × n); `None` weighs all positions 1.
    pub weights: Option<&'a [f64]>,
}

impl Reference<'_> {
    /// Per-position squared error (summed over channels, times the
    /// position's weight) of reconstructing the reference from `pairs`.
    pub fn error_map(&self, pairs: &[[usize; 2]], interp: Interpolation) -> Result<Vec<f64>, PlanError> {
        let tuples: Vec<(usize, usize)> = pairs.iter().map(|p| (p[0], p[1])).collect();
        let op = InterpolationOperator::for_hu_grid(self.n, self.n, &tuples, interp, OutsideHull::Nearest)?
            .with_clamp(ValueClamp::SampleRange);
        let ch = self.ch;
        let s: Vec<f64> = pairs
            .iter()
            .flat_map(|p| (0..ch).map(move |c| (p[0] * self.n + p[1]) * ch + c))
            .map(|i| self.values[i])
            .collect();
        let mut out = vec![0.0; self.n * self.n * ch];
        op.apply_f64(&s, ch, &mut out);
        Ok((0..self.n * self.n)
            .map(|t| {
                let w = self.weights.map_or(1.0, |w| w[t]);
                w * (0..ch)
                    .map(|c| (out[t * ch + c] - self.values[t * ch + c]).powi(2))
                    .sum::<f64>()
            })
            .collect())
    }

    /// Summed squared error of the reconstruction from `pairs`.
    pub fn error(&self, pairs: &[[usize; 2]], interp: Interpolation) -> Result<f64, PlanError> {
        Ok(self.error_map(pairs, interp)?.iter().sum())
    }
}

/// Caps on how many samples regions of the HU image may hold: `region[t]`
/// is the region of position t, `cap[r]` its capacity.
pub struct RegionCaps {
    /// Region of each HU position (n × n, HU order).
    pub region: Vec<usize>,
    /// Capacity (most samples) of each region.
    pub cap: Vec<usize>,
}

/// Marks the 3×3 index neighbourhood of `p` on the n × n HU image: one new
/// sample per neighbourhood per batch keeps a batch from clustering.
pub(crate) fn block_neighbourhood(blocked: &mut BTreeSet<[usize; 2]>, p: [usize; 2], n: usize) {
    for a in p[0].saturating_sub(1)..=(p[0] + 1).min(n - 1) {
        for b in p[1].saturating_sub(1)..=(p[1] + 1).min(n - 1) {
            blocked.insert([a, b]);
        }
    }
}

/// Grows `seed` to `count` pairs by greedy error-driven placement.
pub fn greedy_fill(
    seed: &[[usize; 2]],
    count: usize,
    reference: &Reference,
    interp: Interpolation,
) -> Result<Vec<[usize; 2]>, PlanError> {
    greedy_fill_capped(seed, count, reference, interp, None)
}

/// [`greedy_fill`] with optional region capacities (a full region takes no
/// more samples; once every region with error left is full the caps are lifted).
pub fn greedy_fill_capped(
    seed: &[[usize; 2]],
    count: usize,
    reference: &Reference,
    interp: Interpolation,
    caps: Option<&RegionCaps>,
) -> Result<Vec<[usize; 2]>, PlanError> {
    let n = reference.n;
    let mut set: BTreeSet<[usize; 2]> = seed.iter().copied().collect();
    let mut load: Vec<usize> = match caps {
        Some(c) => {
            let mut l = vec![0; c.cap.len()];
            for p in &set {
                l[c.region[p[0] * n + p[1]]] += 1;
            }
            l
        }
        None => Vec::new(),
    };
    let mut capped = caps.is_some();
    let count = count.min(n * n);
    let batch = (count / 20).max(1);
    while set.len() < count {
        let pairs: Vec<[usize; 2]> = set.iter().copied().collect();
        let err = reference.error_map(&pairs, interp)?;
        let mut order: Vec<usize> = (0..n * n).filter(|&t| err[t] > 0.0).collect();
        if order.is_empty() {
            break; // the reference is reproduced exactly
        }
        order.sort_by(|&a, &b| err[b].total_cmp(&err[a]).then(a.cmp(&b)));
        let mut blocked: BTreeSet<[usize; 2]> = BTreeSet::new();
        let mut added = 0;
        let want = batch.min(count - set.len());
        for &t in &order {
            let p = [t / n, t % n];
            if set.contains(&p) || blocked.contains(&p) {
                continue;
            }
            if let (true, Some(c)) = (capped, caps) {
                let r = c.region[t];
                if load[r] >= c.cap[r] {
                    continue;
                }
                load[r] += 1;
            }
            set.insert(p);
            added += 1;
            block_neighbourhood(&mut blocked, p, n);
            if added == want {
                break;
            }
        }
        if added == 0 && capped {
            capped = false; // every region with error left is full: lift the caps
            continue;
        }
        if added == 0 {
            // Every remaining error position is next to one just added: take them in order.
            for &t in &order {
                if set.len() >= count {
                    break;
                }
                set.insert([t / n, t % n]);
            }
        }
    }
    Ok(set.into_iter().collect())
}
