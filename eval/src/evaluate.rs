//! Judging a plan on a full BTF (simulated measurement): per-pixel RMSE of
//! reconstructing every pixel from the planned pairs, between a floor (a
//! regular lattice of the same size) and a ceiling (greedy placement that
//! knows the true mean ABRDF), with the same interpolator.

use anyhow::Result;
use planner::sampling::greedy::{greedy_fill, Reference};
use planner::sampling::lattice;
use planner::{Interpolation, Layout, SamplingPlan};
use serde::Serialize;

use crate::difference::{compare, BtfDifference};
use crate::reconstruct::ReconstructOptions;
use btfio::FullBtf;

/// Reconstructs every pixel of `truth` from the plan's pairs (with the
/// plan's specular pre-interpolation and the options' interpolation,
/// extrapolation and clamping).
pub fn reconstruct_from_truth(truth: &FullBtf, plan: &SamplingPlan, opts: &ReconstructOptions) -> Result<FullBtf> {
    let pairs = plan.pair_tuples();
    let size = (truth.width, truth.height);
    let hidden = indicatif::ProgressBar::hidden();
    let (out, _) = crate::reconstruct::reconstruct_with(&truth.layout, size, plan, opts, &hidden, |rect| {
        Ok(truth.tile_samples(&pairs, rect))
    })?;
    Ok(out)
}

/// The error of reconstructing every pixel of `truth` from the plan's pairs
/// ([`reconstruct_from_truth`]), against `truth`.
pub fn plan_error(truth: &FullBtf, plan: &SamplingPlan, opts: &ReconstructOptions) -> Result<BtfDifference> {
    let rec = reconstruct_from_truth(truth, plan, opts)?;
    compare(truth, &rec, &plan.pair_tuples())
}

/// The ceiling plan: border + a coarse lattice (a quarter of the budget),
/// then greedy placement against the true mean ABRDF (RGB).
pub fn ceiling_plan(truth: &FullBtf, count: usize, interp: Interpolation) -> Result<SamplingPlan> {
    let layout: &Layout = &truth.layout;
    let n = layout.len();
    let mut seed = planner::plan::border_samples(n, n, 40);
    seed.extend(lattice(n, count / 4));
    seed.sort_unstable();
    seed.dedup();
    let mean = truth.mean_abrdf();
    let reference = Reference {
        n,
        ch: 3,
        values: &mean,
        weights: None,
    };
    let pairs = greedy_fill(&seed, count, &reference, interp)?;
    let mut plan = SamplingPlan::all_pairs(layout);
    plan.pairs = pairs;
    plan.mandatory.retain(|m| plan.pairs.binary_search(m).is_ok());
    plan.parameters = serde_json::json!({"strategy": "ceiling (greedy on the true mean ABRDF)"});
    Ok(plan)
}

/// Floor, ceiling and plan for one interpolation.
#[derive(Debug, Clone, Serialize)]
pub struct PlanQuality {
    /// Name of the interpolation.
    pub interpolation: String,
    /// Pairs in the plan (and in the floor and ceiling plans).
    pub samples: usize,
    /// RMSE of the floor (a uniform lattice plan of the same size), linear units.
    pub floor_rmse: f64,
    /// RMSE of the ceiling ([`ceiling_plan`]), linear units.
    pub ceiling_rmse: f64,
    /// RMSE of the plan, linear units.
    pub plan_rmse: f64,
    /// 20 log10(floor / ceiling).
    pub ceiling_gain_db: f64,
    /// 20 log10(floor / plan).
    pub plan_gain_db: f64,
    /// plan gain / ceiling gain.
    pub share_of_ceiling: f64,
}

/// Scores `plan` with `interp` against the floor and ceiling of the same size.
pub fn plan_quality(truth: &FullBtf, plan: &SamplingPlan, interp: Interpolation) -> Result<PlanQuality> {
    let count = plan.pairs.len();
    let opts = ReconstructOptions {
        interpolation: interp,
        ..ReconstructOptions::default()
    };
    let floor = plan_error(truth, &SamplingPlan::uniform(&truth.layout, count), &opts)?.rmse;
    let ceiling = plan_error(truth, &ceiling_plan(truth, count, interp)?, &opts)?.rmse;
    let ours = plan_error(truth, plan, &opts)?.rmse;
    Ok(quality(interp.to_string(), count, floor, ceiling, ours))
}

/// The per-pixel RMSE of `plan` reconstructed as `--interpolation auto`
/// (the default) reconstructs it: the choice made from the plan's own
/// samples over the estimate crop ([`crate::estimate::PlannedCrop`], the
/// basis reconstructions weighed on material plans), with `opts`' clamp and
/// extrapolation. Returns the RMSE and the choice.
pub fn auto_plan_error(
    truth: &FullBtf,
    plan: &SamplingPlan,
    opts: &ReconstructOptions,
) -> Result<(f64, Interpolation)> {
    let choice = crate::estimate::PlannedCrop::from_source(truth, plan)?.choose_auto(
        &truth.layout,
        plan,
        crate::estimate::AutoBasis::MaterialPlans,
        opts.clamp,
        planner::estimate::EstimateConfig::default(),
        None,
        (None, None),
    )?;
    let o = ReconstructOptions {
        interpolation: choice.interpolation,
        basis: choice.basis.filter(|_| choice.interpolation.needs_basis()),
        ..opts.clone()
    };
    Ok((plan_error(truth, plan, &o)?.rmse, choice.interpolation))
}

/// The interpolations whose oracle plans [`plan_quality_auto`]'s ceiling
/// takes the best of.
pub const CEILING_INTERPOLATIONS: [Interpolation; 3] =
    [Interpolation::CUBIC, Interpolation::Linear, Interpolation::Natural];

/// Scores `plan` under the default reconstruction (`auto`,
/// [`auto_plan_error`]) against a lattice of the same size reconstructed
/// the same way, and a ceiling: the best of the greedy oracle plans placed
/// for each of [`CEILING_INTERPOLATIONS`], each with its own interpolation.
/// `interpolation` reads `auto (<plan's choice>)`.
pub fn plan_quality_auto(truth: &FullBtf, plan: &SamplingPlan) -> Result<PlanQuality> {
    let count = plan.pairs.len();
    let opts = ReconstructOptions::default();
    let (floor, _) = auto_plan_error(truth, &SamplingPlan::uniform(&truth.layout, count), &opts)?;
    let ceiling = best_ceiling_rmse(truth, count, &opts)?;
    let (ours, chosen) = auto_plan_error(truth, plan, &opts)?;
    Ok(quality(format!("auto ({chosen})"), count, floor, ceiling, ours))
}

/// The lowest RMSE of the greedy oracle plans of `count` pairs placed for
/// each of [`CEILING_INTERPOLATIONS`], each reconstructed with its own
/// interpolation (and `opts`' other settings): the ceiling under `auto`.
pub fn best_ceiling_rmse(truth: &FullBtf, count: usize, opts: &ReconstructOptions) -> Result<f64> {
    let mut best = f64::INFINITY;
    for interpolation in CEILING_INTERPOLATIONS {
        let o = ReconstructOptions {
            interpolation,
            ..opts.clone()
        };
        best = best.min(plan_error(truth, &ceiling_plan(truth, count, interpolation)?, &o)?.rmse);
    }
    Ok(best)
}

fn quality(interpolation: String, count: usize, floor: f64, ceiling: f64, ours: f64) -> PlanQuality {
    let db = |x: f64| 20.0 * (floor / x).log10();
    PlanQuality {
        interpolation,
        samples: count,
        floor_rmse: floor,
        ceiling_rmse: ceiling,
        plan_rmse: ours,
        ceiling_gain_db: db(ceiling),
        plan_gain_db: db(ours),
        share_of_ceiling: if db(ceiling) > 0.0 {
            db(ours) / db(ceiling)
        } else {
            f64::NAN
        },
    }
}
