//! Adaptive planning: the plan is measured in rounds, and each round is
//! placed with what the rounds before it measured (a departure from the
//! paper, measured in docs/results/2026-12-14-adaptive-planning.md).
//!
//! Why: a plan from slices alone places samples on the slices' product
//! model of the ABRDF. On materials whose ABRDF the model misses (the
//! shared weave: its anisotropic highlight runs off both slice lines, and
//! the model correlates 0.18 with the true mean ABRDF) that placement is no
//! better than a lattice. The hybrid plan measures a lattice anyway; if it
//! is measured *first*, its values say how far the slice model can be
//! trusted, and where the measured ABRDF itself needs samples.
//!
//! Rounds (the budget is the hybrid planner's):
//! 0. the hybrid seed: border, the physical priors sized from the slices
//!    (mirror / retro neighbourhoods, [`super::priors`]), and a lattice over
//!    `lattice_fraction_for` of the rest (0.35 where the slices'
//!    contrast fully trusts their model, else 0.5, towards 0.35 as far as a
//!    basis fitted to the slices takes the one-shot greedy's share);
//! 1. trust `w = max(0, ρ)²`, ρ the correlation between a model and the
//!    measured mean luminance on round 0 (the slices' product model or,
//!    where it explains the slices, the fitted lobe of [`super::lobe`],
//!    whichever correlates better); a share `w` of the remaining budget is
//!    placed by the hybrid greedy on the one-shot plan's model (with
//!    `auto`: the product model, and the lobe beside it where the lobe
//!    explains the slices), so a material the model explains, like the
//!    leather at ρ = 0.97, is planned almost as the hybrid does;
//! 2. … `adaptive_rounds` more rounds share the rest: each goes where the
//!    cubic, linear and natural-neighbour interpolations of everything
//!    measured so far disagree most (the variance of this committee is a
//!    model-free estimate of interpolation error), at most one new pair per
//!    3×3 index neighbourhood per round.
//!
//! That is [`AdaptiveModel::Committee`]. The default,
//! [`AdaptiveModel::Basis`], measures better (79.8 → 86.2 % of the
//! ceiling's gain on average, docs/results/2026-12-17-basis-rounds.md):
//! round 1 places half of the budget left after round 0
//! ([`BASIS_ROUND1_SHARE`]) and each later round its share of the rest, all
//! placed by the greedy on [`super::measured_model`]'s reference — a
//! learned basis refitted to everything measured so far, beside the
//! slices' models, each weighted by its error on the measured pairs. A round
//! whose basis fit fails (too few measured pairs to cross-validate) is
//! placed as the committee places it (round 1 on the models × trust, later
//! rounds by disagreement), and a round the greedy leaves short (no error
//! left on the reference) is topped up by disagreement; the plan records
//! both.
//!
//! Every choice depends only on the slices, the measured values and (with
//! the basis model) the basis, whose fingerprint the plan records, so a
//! rig that re-runs the planner with more of its measurements and the same
//! basis reproduces the earlier rounds exactly and gets the next one.

use std::collections::{BTreeMap, BTreeSet};

use super::approx::approximate;
use super::greedy::{block_neighbourhood, greedy_fill_capped, Reference};
use super::lobe::GreedyModels;
use super::measured_model::measured_reference;
use super::{block_caps, hybrid_budget, plan_steps, AdaptiveModel, Method, PlanReport, PlannerConfig, SliceSet};
use crate::interp::{Interpolation, InterpolationOperator, OutsideHull, ValueClamp};
use crate::layout::Layout;
use crate::plan::{border_samples, SamplingPlan};
use crate::PlanError;

/// What the measurements so far say about pairs: the mean luminance of
/// each pair's image, or `None` where it is not measured yet.
pub type Measure<'a> = dyn FnMut(&[[usize; 2]]) -> Result<Vec<Option<f64>>, PlanError> + 'a;

/// An adaptive plan, complete or up to the round still to be measured.
#[derive(Debug, Clone)]
pub struct AdaptivePlan {
    /// The plan: every pair measured so far plus the next round's (all of
    /// the budget when complete).
    pub plan: SamplingPlan,
    /// What the planner did, step by step.
    pub report: PlanReport,
    /// The pairs of each round, in order (the last one may be unmeasured).
    pub rounds: Vec<Vec<[usize; 2]>>,
    /// Pairs of the current round that are not measured yet (empty when complete).
    pub next_round: Vec<[usize; 2]>,
    /// Trust in the slice model (None until round 0 is measured).
    pub trust: Option<f64>,
}

impl AdaptivePlan {
    /// Whether every round is measured (no next round left).
    pub fn complete(&self) -> bool {
        self.next_round.is_empty()
    }
}

/// Pearson correlation; 0 for fewer than three values or no variation.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let m = a.len() as f64;
    if a.len() < 3 {
        return 0.0;
    }
    let (ma, mb) = (a.iter().sum::<f64>() / m, b.iter().sum::<f64>() / m);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let r = sab / (saa * sbb).sqrt();
    if r.is_finite() {
        r
    } else {
        0.0 // a constant model or constant measurements explain nothing
    }
}

/// Interpolates the measured values over the whole HU image.
fn interpolate(n: usize, known: &BTreeMap<[usize; 2], f64>, interp: Interpolation) -> Result<Vec<f64>, PlanError> {
    let tuples: Vec<(usize, usize)> = known.keys().map(|p| (p[0], p[1])).collect();
    let op = InterpolationOperator::for_hu_grid(n, n, &tuples, interp, OutsideHull::Nearest)?
        .with_clamp(ValueClamp::SampleRange);
    let values: Vec<f64> = known.values().copied().collect();
    let mut out = vec![0.0; n * n];
    op.apply_f64(&values, 1, &mut out);
    Ok(out)
}

/// The interpolations whose disagreement places the later rounds.
pub const COMMITTEE: [Interpolation; 3] = [Interpolation::CUBIC, Interpolation::Linear, Interpolation::Natural];

/// The next round: up to `want` unmeasured pairs where the `committee`'s
/// interpolations of the measurements disagree most — their variance, a
/// model-free estimate of where interpolation is unsure (the planner uses
/// [`COMMITTEE`]) — one per 3×3 index neighbourhood (then, if that leaves
/// the round short, in order).
pub fn disagreement_round(
    n: usize,
    known: &BTreeMap<[usize; 2], f64>,
    want: usize,
    committee: &[Interpolation],
) -> Result<Vec<[usize; 2]>, PlanError> {
    let members = committee
        .iter()
        .map(|&i| interpolate(n, known, i))
        .collect::<Result<Vec<_>, _>>()?;
    let k = members.len().max(1) as f64;
    let score: Vec<f64> = (0..n * n)
        .map(|t| {
            let m = members.iter().map(|c| c[t]).sum::<f64>() / k;
            members.iter().map(|c| (c[t] - m) * (c[t] - m)).sum()
        })
        .collect();
    let mut order: Vec<usize> = (0..n * n).filter(|&t| !known.contains_key(&[t / n, t % n])).collect();
    order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
    let mut chosen: BTreeSet<[usize; 2]> = BTreeSet::new();
    let mut blocked: BTreeSet<[usize; 2]> = BTreeSet::new();
    for &t in &order {
        if chosen.len() == want {
            break;
        }
        let p = [t / n, t % n];
        if blocked.contains(&p) {
            continue;
        }
        chosen.insert(p);
        block_neighbourhood(&mut blocked, p, n);
    }
    for &t in &order {
        if chosen.len() >= want {
            break;
        }
        chosen.insert([t / n, t % n]);
    }
    Ok(chosen.into_iter().collect())
}

/// With the basis model, round 1 places this share of the one-shot budget
/// left after round 0, and `adaptive_rounds` more rounds the rest, each on
/// a refit: more refits see more of the material (measured over the 39
/// cells of docs/results/2026-12-17-basis-rounds.md, mean share of the
/// ceiling: all of it in round 1 84.7 %, half 87.0 % with 10 rounds and
/// 86.2 % with 4, a quarter 87.5 % with 10; 10 rounds took up to 2.9 s at
/// 32 px, 4 rounds up to 1.0 s).
pub const BASIS_ROUND1_SHARE: f64 = 0.5;

/// Plans adaptively (see the module documentation). `measure` is asked
/// for each round in turn; planning stops at the first round with a pair
/// not measured yet and returns the plan up to it.
pub fn plan_adaptive(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    measure: &mut Measure,
) -> Result<AdaptivePlan, PlanError> {
    plan_adaptive_until(slices, layout, cfg, measure, &mut |_| Ok(false))
}

/// Asked after each measured round with the plan of the pairs measured so
/// far: `true` ends planning there (e.g. once the error estimated from the
/// measured images reaches a target).
pub type StopRule<'a> = dyn FnMut(&SamplingPlan) -> Result<bool, PlanError> + 'a;

/// [`plan_adaptive`], ending early after the first measured round for
/// which `stop` says so; the budget (`cfg.target_samples`) is then a cap.
/// The plan records `stopped_early` and the round it stopped after.
pub fn plan_adaptive_until(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    measure: &mut Measure,
    stop: &mut StopRule,
) -> Result<AdaptivePlan, PlanError> {
    if cfg.adaptive_rounds == 0 {
        return Err(PlanError::InvalidArgument(
            "adaptive planning needs at least one round after the first".into(),
        ));
    }
    let n = layout.len();
    // The hybrid analysis up to its seed (round 0): budget, narrow rings and
    // everything the plan records.
    let seed_cfg = PlannerConfig {
        method: Method::Adaptive,
        target_samples: if cfg.seed_at_own_budget {
            None
        } else {
            cfg.target_samples
        },
        ..cfg.clone()
    };
    let (mut seed_plan, mut report) = plan_steps(slices, layout, &seed_cfg, None)?;
    if cfg.seed_at_own_budget && cfg.target_samples.is_some_and(|cap| seed_plan.pairs.len() > cap) {
        // A cap below the planner's own budget: the seed is the cap's plan.
        (seed_plan, report) = plan_steps(
            slices,
            layout,
            &PlannerConfig {
                method: Method::Adaptive,
                ..cfg.clone()
            },
            None,
        )?;
    }
    let clock = std::time::Instant::now();
    let border = border_samples(n, n, cfg.border);
    let paper_count = seed_plan.parameters["paper_count"].as_u64().unwrap_or(0) as usize;
    let budget = hybrid_budget(cfg, paper_count, n, border.len());
    // Rounds 0 and 1 fill this much; the rest goes in `adaptive_rounds` batches.
    let first_budget = hybrid_budget(&seed_cfg, paper_count, n, border.len()).min(budget);
    let approx = approximate(slices, layout)?;
    // Round 1's model. `auto`: the product model and, where it explains the
    // slices ([`super::lobe`]), the fitted lobe beside it, as the one-shot plan
    // places (trust from whichever correlates better with what round 0
    // measured; measured against the better one alone: 79.8 % of the ceiling
    // on average against 78.9 %, docs/results/2026-12-17-lobe-model.md);
    // `lobe` and `slices` force one.
    let models = GreedyModels::choose(cfg.greedy_model, slices, layout);
    let reference_values = models.reference_values(&approx.hu.values);
    let seed = seed_plan.pairs.clone();
    let basis = match (cfg.adaptive_model, &cfg.adaptive_basis) {
        (AdaptiveModel::Committee, _) => None,
        (AdaptiveModel::Basis, Some(b)) => {
            b.0.check_layout(layout)?;
            Some(b.0.clone())
        }
        (AdaptiveModel::Basis, None) => {
            return Err(PlanError::InvalidArgument(
                "adaptive planning on a learned basis needs the basis (set adaptive_basis, or \
                 adaptive_model committee)"
                    .into(),
            ))
        }
    };
    // The block-density caps are the budget's, the same for every round.
    let caps = block_caps(layout, budget, cfg.max_block_density);
    // What each basis round fitted (or why it fell back to the committee).
    let mut round_fits: Vec<serde_json::Value> = Vec::new();

    let mut known: BTreeMap<[usize; 2], f64> = BTreeMap::new();
    let mut rounds: Vec<Vec<[usize; 2]>> = Vec::new();
    let mut trust = None;
    let mut next_round = Vec::new();
    let mut round = seed.clone();
    let mut index = 0usize;
    let mut batch = 0usize;
    let mut stopped_early = false;
    // The plan of the pairs in `known` and `pending`, as `stop` and the result see it.
    let plan_of = |known: &BTreeMap<[usize; 2], f64>, pending: &[[usize; 2]]| {
        let mut pairs: BTreeSet<[usize; 2]> = known.keys().copied().collect();
        pairs.extend(pending.iter().copied());
        let pairs: Vec<[usize; 2]> = pairs.into_iter().collect();
        let mut plan = seed_plan.clone();
        plan.mandatory = border
            .iter()
            .copied()
            .filter(|b| pairs.binary_search(b).is_ok())
            .collect();
        plan.pairs = pairs;
        plan
    };
    while !round.is_empty() {
        rounds.push(round.clone());
        let values = measure(&round)?;
        if values.len() != round.len() {
            return Err(PlanError::InvalidArgument(format!(
                "round {index}: {} values for {} pairs",
                values.len(),
                round.len()
            )));
        }
        for (p, v) in round.iter().zip(&values) {
            match v {
                Some(x) if x.is_finite() => {
                    known.insert(*p, *x);
                }
                Some(x) => {
                    return Err(PlanError::InvalidArgument(format!(
                        "round {index}: the measured mean luminance of pair (light {}, view {}) is {x}",
                        p[0], p[1]
                    )))
                }
                None => next_round.push(*p),
            }
        }
        if !next_round.is_empty() {
            break;
        }
        if index == 0 {
            let measured: Vec<f64> = seed.iter().map(|p| known[p]).collect();
            let rho = models
                .candidates(&approx.hu.values)
                .iter()
                .map(|(_, v)| {
                    let model: Vec<f64> = seed.iter().map(|p| v[p[0] * n + p[1]]).collect();
                    correlation(&model, &measured)
                })
                .fold(f64::NEG_INFINITY, f64::max);
            trust = Some(rho.max(0.0).powi(2));
        }
        // Asked at the cap too, so the last round is judged as well.
        if stop(&plan_of(&known, &[]))? {
            stopped_early = true;
            break;
        }
        if known.len() >= budget {
            break;
        }
        let basis_round = match &basis {
            Some(b) => match measured_reference(b, layout, &known, &border, &models, &approx.hu.values) {
                Ok(r) => {
                    round_fits.push(r.record.clone());
                    Some(r)
                }
                Err(e) => {
                    round_fits.push(serde_json::json!({"pairs": known.len(), "fallback": format!("committee: {e}")}));
                    None
                }
            },
            None => None,
        };
        round = if let Some(r) = basis_round {
            // Round 1 places half of the one-shot budget left, every later round its share of the rest.
            let first_target =
                known.len() + (first_budget.saturating_sub(known.len()) as f64 * BASIS_ROUND1_SHARE).ceil() as usize;
            if index == 0 {
                let first = first_target.max(known.len()).min(budget);
                batch = (budget - first).div_ceil(cfg.adaptive_rounds);
            }
            let target = if index == 0 && first_target > known.len() {
                first_target
            } else {
                known.len() + batch.max(1)
            }
            .min(budget);
            let reference = Reference {
                n,
                ch: r.channels,
                values: &r.values,
                weights: None,
            };
            let have: Vec<[usize; 2]> = known.keys().copied().collect();
            let grown = greedy_fill_capped(&have, target, &reference, cfg.interpolation, caps.as_ref())?;
            let mut fresh: Vec<[usize; 2]> = grown.into_iter().filter(|p| !known.contains_key(p)).collect();
            let want = target - known.len();
            if fresh.len() < want {
                // The greedy stops where the reference leaves no error: the
                // rest of the round goes where the committee disagrees, so
                // rounds keep their size and their number stays bounded.
                let short = want - fresh.len();
                let chosen: BTreeSet<[usize; 2]> = fresh.iter().copied().collect();
                let extra = disagreement_round(n, &known, want, &COMMITTEE)?;
                fresh.extend(extra.into_iter().filter(|p| !chosen.contains(p)).take(short));
                fresh.sort_unstable();
                if let Some(f) = round_fits.last_mut() {
                    f["topped_up_by_disagreement"] = short.into();
                }
            }
            fresh
        } else if index == 0 {
            let w = trust.unwrap_or(0.0);
            let target = seed.len() + (first_budget.saturating_sub(seed.len()) as f64 * w) as usize;
            let reference = Reference {
                n,
                ch: models.channels(),
                values: &reference_values,
                weights: None,
            };
            let trusted = greedy_fill_capped(&seed, target, &reference, cfg.interpolation, caps.as_ref())?;
            let fresh: Vec<[usize; 2]> = trusted.into_iter().filter(|p| !known.contains_key(p)).collect();
            batch = (budget - known.len() - fresh.len()).div_ceil(cfg.adaptive_rounds);
            if fresh.is_empty() {
                disagreement_round(n, &known, batch.min(budget - known.len()), &COMMITTEE)?
            } else {
                fresh
            }
        } else {
            disagreement_round(n, &known, batch.max(1).min(budget - known.len()), &COMMITTEE)?
        };
        index += 1;
    }
    report
        .timings
        .push(("adaptive rounds".into(), clock.elapsed().as_secs_f64()));

    let mut plan = plan_of(&known, &next_round);
    report.pairs = plan.pairs.len();
    let p = &mut plan.parameters;
    p["stopped_early"] = stopped_early.into();
    p["stopped_after_round"] = serde_json::json!(stopped_early.then_some(index));
    p["strategy"] = "adaptive".into();
    // Whether any round was placed on the basis (a failed fit falls back).
    let basis_placed = round_fits.iter().any(|f| f.get("fallback").is_none());
    let round1_on_basis = round_fits.first().is_some_and(|f| f.get("fallback").is_none());
    p["greedy_objective"] = match basis {
        Some(_) if basis_placed => "each round: squared interpolation error of the learned basis refitted to the measurements, beside the slices' models (fitted lobe, slice product), each weighted by 1 / its error on the measured pairs",
        _ => "round 1: linear squared error on the model (fitted lobe or slice product) × trust; then disagreement of cubic, linear and natural-neighbour interpolations of the measurements",
    }
    .into();
    p["adaptive_model"] = cfg.adaptive_model.to_string().into();
    p["adaptive_basis"] = serde_json::json!(basis
        .as_ref()
        .map(|b| serde_json::json!({"name": b.name(), "k": b.k, "fnv1a64": b.fingerprint()})));
    if basis.is_some() {
        p["round_fits"] = serde_json::json!(round_fits);
    }
    p["adaptive_rounds"] = cfg.adaptive_rounds.into();
    p["trust"] = serde_json::json!(trust);
    // Round 1 placed on the model only once round 0 was measured and trusted it at all.
    p["round1_model"] = match &basis {
        Some(_) if round1_on_basis => {
            serde_json::json!((rounds.len() > 1).then(|| format!("basis+{}", models.label())))
        }
        _ => serde_json::json!(trust.filter(|&w| w > 0.0 && rounds.len() > 1).map(|_| models.label())),
    };
    p["greedy_model"] = cfg.greedy_model.to_string().into();
    p["lobe_fit"] = serde_json::json!(models.fit.map(|f| f.summary()));
    p["rounds"] = serde_json::json!(rounds);
    p["complete"] = next_round.is_empty().into();
    p["next_round"] = serde_json::json!(next_round);
    plan.validate()?;
    Ok(AdaptivePlan {
        plan,
        report,
        rounds,
        next_round,
        trust,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slices_of(f: impl Fn(usize, usize) -> f64) -> SliceSet {
        let mut v = Vec::new();
        for e in 0..4 {
            for kind in 0..2 {
                for k in 0..24 {
                    v.push(f(e * 2 + kind, k));
                }
            }
        }
        SliceSet::from_values(&v).unwrap()
    }

    /// A glossy material whose true ABRDF is exactly what its slices model.
    fn glossy() -> (SliceSet, Vec<f64>) {
        let layout = Layout::ubo2003();
        let s = slices_of(|_, k| {
            let d = (k as f64 - 12.0).abs().min(k as f64);
            0.05 + (-(d * d) / 3.0).exp()
        });
        let truth = approximate(&s, &layout).unwrap().hu.values;
        (s, truth)
    }

    fn from(truth: &[f64], n: usize) -> impl FnMut(&[[usize; 2]]) -> Result<Vec<Option<f64>>, PlanError> + '_ {
        move |pairs| Ok(pairs.iter().map(|p| Some(truth[p[0] * n + p[1]])).collect())
    }

    #[test]
    fn a_material_the_slices_explain_is_trusted_and_the_budget_is_kept() {
        let layout = Layout::ubo2003();
        let (s, truth) = glossy();
        let cfg = PlannerConfig {
            target_samples: Some(900),
            adaptive_model: AdaptiveModel::Committee,
            ..PlannerConfig::default()
        };
        let a = plan_adaptive(&s, &layout, &cfg, &mut from(&truth, 81)).unwrap();
        assert!(a.complete());
        assert_eq!(a.plan.pairs.len(), 900);
        let w = a.trust.unwrap();
        assert!(w > 0.99, "{w}");
        // Rounds partition the plan.
        let total: usize = a.rounds.iter().map(Vec::len).sum();
        assert_eq!(total, 900);
        assert_eq!(a.plan.parameters["strategy"], "adaptive");
        // What round 1 placed on is recorded, with the mode and the fit.
        assert_eq!(a.plan.parameters["greedy_model"], "auto");
        let on = a.plan.parameters["round1_model"].as_str().unwrap();
        assert!(["slices", "slices+lobe"].contains(&on), "{on}");
        assert_eq!(
            on == "slices+lobe",
            a.plan.parameters["lobe_fit"]["trusted"] == true,
            "{}",
            a.plan.parameters["lobe_fit"]
        );
        let forced = plan_adaptive(
            &s,
            &layout,
            &PlannerConfig {
                greedy_model: crate::sampling::GreedyModel::Slices,
                ..cfg.clone()
            },
            &mut from(&truth, 81),
        )
        .unwrap();
        assert_eq!(forced.plan.parameters["round1_model"], "slices");
        assert!(forced.plan.parameters["lobe_fit"].is_null());
        // Deterministic.
        let b = plan_adaptive(&s, &layout, &cfg, &mut from(&truth, 81)).unwrap();
        assert_eq!(a.plan.to_json(), b.plan.to_json());
    }

    #[test]
    fn a_material_the_slices_miss_gets_no_trust_and_rounds_of_its_own() {
        let layout = Layout::ubo2003();
        let (s, _) = glossy();
        // The true ABRDF has nothing to do with the slices: a ridge along the
        // lights of the 45° ring.
        let n = 81;
        let truth: Vec<f64> = (0..n * n)
            .map(|t| {
                if layout.directions[t / n].theta_deg == 45.0 {
                    1.0
                } else {
                    0.1
                }
            })
            .collect();
        let cfg = PlannerConfig {
            target_samples: Some(900),
            adaptive_rounds: 5,
            adaptive_model: AdaptiveModel::Committee,
            ..PlannerConfig::default()
        };
        let a = plan_adaptive(&s, &layout, &cfg, &mut from(&truth, n)).unwrap();
        assert!(a.trust.unwrap() < 0.1, "{:?}", a.trust);
        assert_eq!(a.plan.pairs.len(), 900);
        // Seed, then five disagreement rounds (the trusted share is empty).
        assert_eq!(
            a.rounds.len(),
            6,
            "{:?}",
            a.rounds.iter().map(Vec::len).collect::<Vec<_>>()
        );
        // The later rounds go to the ridge's edges: the 45° light rows and their neighbours.
        let near_ridge = |p: &[usize; 2]| {
            let t = layout.directions[p[0]].theta_deg;
            (30.0..=60.0).contains(&t)
        };
        let later: Vec<[usize; 2]> = a.rounds[1..].concat();
        let share = later.iter().filter(|p| near_ridge(p)).count() as f64 / later.len() as f64;
        // 30–60° lights are 50 of 81 rows; the ridge pulls more than that share.
        assert!(share > 50.0 / 81.0, "{share}");
    }

    #[test]
    fn planning_stops_at_the_first_unmeasured_round_and_resumes_identically() {
        let layout = Layout::ubo2003();
        let (s, truth) = glossy();
        let cfg = PlannerConfig {
            target_samples: Some(900),
            adaptive_model: AdaptiveModel::Committee,
            ..PlannerConfig::default()
        };
        let full = plan_adaptive(&s, &layout, &cfg, &mut from(&truth, 81)).unwrap();
        // A rig that has measured only round 0 so far.
        let first: BTreeSet<[usize; 2]> = full.rounds[0].iter().copied().collect();
        let mut partial = |pairs: &[[usize; 2]]| {
            Ok(pairs
                .iter()
                .map(|p| first.contains(p).then(|| truth[p[0] * 81 + p[1]]))
                .collect())
        };
        let a = plan_adaptive(&s, &layout, &cfg, &mut partial).unwrap();
        assert!(!a.complete());
        assert_eq!(a.rounds.len(), 2);
        assert_eq!(a.rounds[1], full.rounds[1]);
        assert_eq!(a.next_round, full.rounds[1]);
        assert_eq!(a.plan.parameters["complete"], false);
        // Nothing measured: the plan is round 0, all of it to measure.
        let mut none = |pairs: &[[usize; 2]]| Ok(vec![None; pairs.len()]);
        let b = plan_adaptive(&s, &layout, &cfg, &mut none).unwrap();
        assert_eq!(b.next_round, full.rounds[0]);
        assert!(b.trust.is_none());
        assert!(b.plan.parameters["round1_model"].is_null());
    }

    #[test]
    fn basis_rounds_find_the_peaks_no_sample_touched() {
        let layout = Layout::ubo2003();
        let n = 81;
        let (s, _) = glossy();
        let (basis, flat, peak) = crate::sampling::measured_model::tests::two_vector_basis(&layout);
        // Isolated peaks, every 97th pair: no interpolation of their
        // neighbours sees them, a basis that holds them predicts them.
        let truth: Vec<f64> = flat.iter().zip(&peak).map(|(f, p)| 3.0 * f + 2.0 * p).collect();
        let peaks: BTreeSet<[usize; 2]> = (0..n * n).filter(|&t| peak[t] > 0.0).map(|t| [t / n, t % n]).collect();
        let base = PlannerConfig {
            target_samples: Some(900),
            ..PlannerConfig::default()
        };
        // Peaks found by the rounds after round 0 (the seed, which the
        // slices' prior and lattice lay, may hold a few by chance).
        let hits = |a: &AdaptivePlan| a.rounds[1..].iter().flatten().filter(|p| peaks.contains(*p)).count();
        let cfg = PlannerConfig {
            adaptive_basis: Some(crate::SharedBasis(basis)),
            ..base.clone()
        };
        let a = plan_adaptive(&s, &layout, &cfg, &mut from(&truth, n)).unwrap();
        let c = plan_adaptive(
            &s,
            &layout,
            &PlannerConfig {
                adaptive_model: AdaptiveModel::Committee,
                ..base.clone()
            },
            &mut from(&truth, n),
        )
        .unwrap();
        assert_eq!(a.plan.pairs.len(), 900);
        // Both start from the same seed; the peaks it missed are the rounds' to find.
        assert_eq!(a.rounds[0], c.rounds[0]);
        let unseen = peaks.iter().filter(|p| !a.rounds[0].contains(p)).count();
        assert!(
            unseen * 10 >= peaks.len() * 8,
            "{unseen} of {} peaks left by the seed",
            peaks.len()
        );
        // (The block-density caps hold back some: 50 of 62 found, the 12
        // missed all in the same-ring blocks the mirror prior's
        // neighbourhoods already fill.)
        assert!(
            hits(&a) * 4 >= unseen * 3,
            "basis rounds: {} of {unseen} peaks the seed missed",
            hits(&a)
        );
        assert!(
            hits(&c) < unseen / 2,
            "committee: {} of {unseen} peaks the seed missed",
            hits(&c)
        );
        eprintln!(
            "peaks measured after the seed: basis rounds {}, committee {}, of {unseen}",
            hits(&a),
            hits(&c)
        );
        // What each round fitted is recorded, one entry per placed round.
        let p = &a.plan.parameters;
        assert_eq!(p["adaptive_model"], "basis");
        assert_eq!(p["adaptive_basis"]["name"], "test");
        assert_eq!(p["adaptive_basis"]["fnv1a64"].as_str().unwrap().len(), 16);
        assert_eq!(
            p["round_fits"].as_array().unwrap().len(),
            a.rounds.len() - 1,
            "{}",
            p["round_fits"]
        );
        assert_eq!(p["round_fits"][0]["channels"][0]["model"], "basis");
        assert!(p["round1_model"].as_str().unwrap().starts_with("basis+"));
        assert_eq!(c.plan.parameters["adaptive_model"], "committee");
        assert!(c.plan.parameters["adaptive_basis"].is_null());
        // Deterministic.
        let b = plan_adaptive(&s, &layout, &cfg, &mut from(&truth, n)).unwrap();
        assert_eq!(a.plan.to_json(), b.plan.to_json());
        // The basis model without a basis is refused, not silently replaced.
        let e = plan_adaptive(&s, &layout, &base, &mut from(&truth, n)).unwrap_err();
        assert!(e.to_string().contains("needs the basis"), "{e}");
    }

    #[test]
    fn non_finite_measurements_are_refused_with_the_pair() {
        let layout = Layout::ubo2003();
        let (s, _) = glossy();
        let mut bad = |pairs: &[[usize; 2]]| Ok(pairs.iter().map(|_| Some(f64::NAN)).collect());
        let cfg = PlannerConfig {
            adaptive_model: AdaptiveModel::Committee,
            ..PlannerConfig::default()
        };
        let e = plan_adaptive(&s, &layout, &cfg, &mut bad).unwrap_err();
        assert!(e.to_string().contains("pair (light 0, view"), "{e}");
    }
}
