//! Pairs chosen for a basis: the pairs whose basis rows are the most
//! independent pin the fit down best. Greedy column-pivoted QR on Bᵀ
//! (Businger–Golub; the choice of Nielsen et al., TOG 2015, for BRDF
//! bases): after the border (always measured), repeatedly take the pair
//! whose basis row has the largest component outside the span of the rows
//! already taken, until `rank` pairs are in; then fill the rest of the
//! budget with the farthest-point lattice fill, so the plan still covers
//! the HU image for a residual interpolation and for materials the basis
//! does not span.

use std::collections::BTreeSet;

use super::Basis;
use crate::layout::Layout;
use crate::plan::{border_samples, farthest_fill, SamplingPlan};
use crate::PlanError;

/// The share of a basis plan's budget the slices' priors may take: none
/// by default. At 0.15 (the best of 0.15 / 0.3 / 0.5 on the glazed tile)
/// the glazed tile at 5 % went 0.030 → 0.020, but over 39 cells (17
/// materials × 2–3 budgets, docs/results/2026-12-16-basis.md) it was better
/// in 16, worse in 12 (glazed EXR at 5 %: 0.21 → 0.39), even on average
/// (geometric-mean ratio 1.003). `--basis-prior-share 0.15` selects it.
pub const DEFAULT_PRIOR_SHARE: f64 = 0.0;

/// The basis plan's size when none is asked for: 328 pairs, 5 % of the
/// UBO2003 layout's 6561 (issue 19's operating point).
pub const DEFAULT_SAMPLES: usize = 328;

/// A plan of `target` pairs for `basis` on `layout`: the border, up to
/// `rank` pivoted-QR pairs, then a lattice fill.
pub fn plan_for_basis(layout: &Layout, basis: &Basis, rank: usize, target: usize) -> Result<SamplingPlan, PlanError> {
    plan_for_basis_seeded(layout, basis, rank, target, &BTreeSet::new(), serde_json::Value::Null)
}

/// The basis plan with the slices' evidence (the paper's spirit): the
/// mirror and retro-reflection neighbourhoods the slices show
/// (`crate::sampling::priors`, up to `prior_share` of the budget) are
/// measured first, then the pivots where the basis is still free, then the
/// fill. A sharp highlight is then sampled where it is, not only where the
/// basis' own shapes point.
pub fn plan_for_basis_from_slices(
    layout: &Layout,
    basis: &Basis,
    rank: usize,
    target: usize,
    slices: &crate::SliceSet,
    prior_share: f64,
) -> Result<SamplingPlan, PlanError> {
    let n = layout.len();
    let mut seed: BTreeSet<[usize; 2]> = border_samples(n, n, 40).into_iter().collect();
    let taken = crate::sampling::priors::seed_priors(layout, slices, prior_share, target, &mut seed);
    let (mirror, retro) = (taken.mirror, taken.retro);
    plan_for_basis_seeded(
        layout,
        basis,
        rank,
        target,
        &seed,
        serde_json::json!({"priors": {"mirror": mirror.summary(), "retro": retro.summary()}, "prior_share": prior_share}),
    )
}

fn plan_for_basis_seeded(
    layout: &Layout,
    basis: &Basis,
    rank: usize,
    target: usize,
    seed: &BTreeSet<[usize; 2]>,
    extra: serde_json::Value,
) -> Result<SamplingPlan, PlanError> {
    basis.check_layout(layout)?;
    let n = layout.len();
    let np = n * n;
    let border = border_samples(n, n, 40);
    let target = target.clamp(border.len().min(np), np);
    let r = rank.clamp(1, basis.k);
    // Residual rows, one per pair (r values), and their squared norms.
    let mut res: Vec<f64> = basis.vectors_truncated(r);
    let mut norm2: Vec<f64> = res.chunks_exact(r).map(|x| x.iter().map(|v| v * v).sum()).collect();
    let mut chosen: BTreeSet<[usize; 2]> = BTreeSet::new();
    let project_out = |res: &mut Vec<f64>, norm2: &mut Vec<f64>, p: usize| {
        let pn = norm2[p].sqrt();
        if pn <= 1e-12 {
            return;
        }
        let q: Vec<f64> = res[p * r..(p + 1) * r].iter().map(|v| v / pn).collect();
        for (row, n2) in res.chunks_exact_mut(r).zip(norm2.iter_mut()) {
            let d: f64 = row.iter().zip(&q).map(|(a, b)| a * b).sum();
            for (x, y) in row.iter_mut().zip(&q) {
                *x -= d * y;
            }
            *n2 = row.iter().map(|v| v * v).sum();
        }
    };
    for b in border
        .iter()
        .chain(seed.iter().take(target.saturating_sub(border.len())))
    {
        if chosen.insert(*b) {
            project_out(&mut res, &mut norm2, b[0] * n + b[1]);
        }
    }
    let budget = target.saturating_sub(chosen.len()).min(r);
    let mut pivots = 0;
    while pivots < budget {
        let p = (0..np)
            .filter(|&p| !chosen.contains(&[p / n, p % n]))
            .max_by(|&a, &b| norm2[a].total_cmp(&norm2[b]).then(b.cmp(&a)));
        let Some(p) = p else { break };
        if norm2[p] <= 1e-12 {
            break; // the rows taken already span the basis
        }
        chosen.insert([p / n, p % n]);
        project_out(&mut res, &mut norm2, p);
        pivots += 1;
    }
    let fill = target.saturating_sub(chosen.len());
    let set = farthest_fill(n, chosen, fill, |_| true);
    let mut parameters = serde_json::json!({
        "strategy": "basis",
        "target_samples": target,
        "pivots": pivots,
        "rank": r,
        "basis": basis.provenance.get("name").cloned().unwrap_or(serde_json::Value::Null),
    });
    if let (Some(p), serde_json::Value::Object(e)) = (parameters.as_object_mut(), extra) {
        p.extend(e);
    }
    Ok(SamplingPlan::from_pair_set(
        layout,
        set.into_iter().collect(),
        border,
        parameters,
    ))
}

impl Basis {
    /// The first `r` columns as f64, pair-major.
    fn vectors_truncated(&self, r: usize) -> Vec<f64> {
        (0..self.n_pairs)
            .flat_map(|p| self.row(p)[..r].iter().map(|&v| v as f64))
            .collect()
    }
}
