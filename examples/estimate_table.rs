//! The error-estimate table of docs/results/2026-12-15-error-estimate.md:
//! for every material at hand and the hybrid, adaptive, uniform and random
//! plans at 12, 20 and 30 % of the pairs, the cross-validated estimate of
//! the unmeasured pairs' per-pixel RMSE (from the measured samples only)
//! beside the true one, for linear, natural and cubic-local interpolation,
//! and which interpolation the estimate picks against the truly best one.
//!
//!     cargo run --release --example estimate_table -- [--data ../shared/data] [--quick] [--validation K [--validation-seed S] [--validation-within]]
//!
//! `--shares`: for every cell where linear or natural is estimated below
//! cubic-local, stderr gets a tab-separated line `shares, material, plan,
//! pairs, interpolation, estimate share, cross-validation share,
//! validation share, true dB against cubic-local` (the bootstrap shares
//! `auto` weighs, `planner::estimate::paired_win_shares`).
//!
//! `--validation K`: every plan also draws K validation pairs
//! (`SamplingPlan::with_validation`, as `btf plan --validation-pairs K`;
//! with `--validation-within` it places K pairs fewer first, so it measures
//! the same count); the estimate is then the
//! geometric mean of cross-validation and the validation pairs' stratified
//! RMSE, and each cell also gives both parts over the truth.

#[path = "common/estimate_materials.rs"]
mod estimate_materials;

use std::time::Instant;

use anyhow::Result;
use btfeval::evaluate::plan_error;
use btfeval::reconstruct::ReconstructOptions;
use btfio::slices::cut_slices;
use btfio::Rect;
use planner::estimate::{estimate_error, EstimateConfig};
use planner::{Interpolation, ValueClamp};

fn main() -> Result<()> {
    let args = estimate_materials::table_args()?;
    let (data, quick) = (args.data.clone(), args.quick);
    let materials = estimate_materials::load(&data, &estimate_materials::SYNTH)?;
    let interps = [Interpolation::Linear, Interpolation::Natural, Interpolation::CUBIC];
    println!("| material | plan | pairs | linear est / true | natural est / true | cubic-local est / true | auto (true best) | auto loss dB | lowest estimate's loss dB | auto against cubic-local dB | estimate s (3 interpolations) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut worst_lo, mut worst_hi, mut worst_pick) = (f64::MAX, 0.0f64, 0.0f64);
    // The lowest estimate alone (auto before the paired test), and auto against cubic-local.
    let (mut lowest_in, mut worst_lowest, mut worst_vs_cubic) = (0usize, 0.0f64, 0.0f64);
    let (mut cells_in, mut cells_all, mut picks_in, mut picks_all) = (0usize, 0usize, 0usize, 0usize);
    // With validation pairs: cells within the bounds for each part alone.
    let (mut cv_in, mut val_in) = (0usize, 0usize);
    let inside = |r: f64| (0.67..=1.5).contains(&r);
    for (name, truth) in &materials {
        let n = truth.layout.len();
        let slices = cut_slices(truth)?;
        let fractions: &[f64] = if quick { &[0.12] } else { &[0.12, 0.2, 0.3] };
        for &frac in fractions {
            let count = (frac * (n * n) as f64).round() as usize;
            let plans = estimate_materials::table_plans(
                &slices,
                truth,
                count,
                (args.validation, args.validation_seed, args.validation_within),
            )?;
            for (label, plan) in plans {
                let pairs = plan.pair_tuples();
                let rect = Rect {
                    x: 0,
                    y: 0,
                    width: truth.width,
                    height: truth.height,
                };
                let samples = truth.tile_samples(&pairs, rect);
                let mut est_s = 0.0;
                let mut cells = Vec::new();
                let (mut best_true, mut best_est) = ((f64::MAX, 0usize), (f64::MAX, 0usize));
                let mut trues = Vec::new();
                let mut estimates = Vec::new();
                for (i, &interp) in interps.iter().enumerate() {
                    let t = Instant::now();
                    let est = estimate_error(
                        &truth.layout,
                        &plan,
                        &samples.data,
                        rect.pixels(),
                        interp,
                        ValueClamp::Local,
                        EstimateConfig::default(),
                    )?;
                    est_s += t.elapsed().as_secs_f64();
                    let opts = ReconstructOptions {
                        interpolation: interp,
                        ..ReconstructOptions::default()
                    };
                    let tr = plan_error(truth, &plan, &opts)?.rmse_unmeasured;
                    let r = est.estimated_rmse / tr;
                    worst_lo = worst_lo.min(r);
                    worst_hi = worst_hi.max(r);
                    cells_all += 1;
                    cells_in += usize::from(inside(r));
                    cv_in += usize::from(inside(est.cv_rmse / tr));
                    val_in += usize::from(est.validation_rmse.is_some_and(|v| inside(v / tr)));
                    cells.push(match est.validation_rmse {
                        Some(v) => format!(
                            "{:.4} / {:.4} ({r:.2}×; cv {:.2}×, validation {:.2}×)",
                            est.estimated_rmse,
                            tr,
                            est.cv_rmse / tr,
                            v / tr
                        ),
                        None => format!(
                            "{:.4} / {:.4} ({r:.2}×; plain {:.2}×)",
                            est.estimated_rmse,
                            tr,
                            est.plain_rmse / tr
                        ),
                    });
                    if tr < best_true.0 {
                        best_true = (tr, i);
                    }
                    if est.estimated_rmse < best_est.0 {
                        best_est = (est.estimated_rmse, i);
                    }
                    trues.push(tr);
                    estimates.push(est);
                }
                if args.shares {
                    // What auto weighs, and each part alone: the share of the
                    // resamples in which linear / natural is below cubic-local.
                    for i in 0..2 {
                        if estimates[i].estimated_rmse < estimates[2].estimated_rmse {
                            if let Some(sh) = planner::estimate::paired_win_shares(
                                &estimates[i],
                                &estimates[2],
                                planner::estimate::AUTO_REPLICATES,
                            ) {
                                eprintln!(
                                    "shares\t{name}\t{label}\t{}\t{}\t{:.3}\t{:.3}\t{}\t{:+.2}",
                                    plan.pairs.len(),
                                    interps[i],
                                    sh.estimate,
                                    sh.cross_validation,
                                    sh.validation.map_or("-".into(), |v| format!("{v:.3}")),
                                    20.0 * (trues[i] / trues[2]).log10()
                                );
                            }
                        }
                    }
                }
                let chosen = planner::estimate::auto_choice(&estimates, planner::estimate::placed_for(&plan))
                    .interpolation
                    .clone();
                let pick = estimates
                    .iter()
                    .position(|e| e.interpolation == chosen)
                    .expect("auto picks a candidate");
                let db = |i: usize| 20.0 * (trues[i] / best_true.0).log10();
                let loss = db(pick);
                let lowest_loss = db(best_est.1);
                let vs_cubic = 20.0 * (trues[pick] / trues[2]).log10();
                worst_pick = worst_pick.max(loss);
                worst_lowest = worst_lowest.max(lowest_loss);
                worst_vs_cubic = worst_vs_cubic.max(vs_cubic);
                picks_all += 1;
                picks_in += usize::from(loss <= 0.3);
                lowest_in += usize::from(lowest_loss <= 0.3);
                println!(
                    "| {name} | {label} | {} | {} | {} ({}) | {loss:.2} | {lowest_loss:.2} | {vs_cubic:+.2} | {:.2} |",
                    plan.pairs.len(),
                    cells.join(" | "),
                    interps[pick],
                    interps[best_true.1],
                    est_s
                );
            }
        }
    }
    println!(
        "\nestimate / true between {worst_lo:.2} and {worst_hi:.2} ({cells_in} of {cells_all} cells within 0.67-1.5); \
         auto loses at most {worst_pick:.2} dB to the best ({picks_in} of {picks_all} within 0.3 dB) \
         and at most {worst_vs_cubic:.2} dB to cubic-local; the lowest estimate alone loses at most {worst_lowest:.2} dB \
         ({lowest_in} within 0.3 dB)"
    );
    if args.validation > 0 {
        println!(
            "the parts alone within 0.67-1.5: cross-validation {cv_in}, the {} validation pairs {val_in} (of {cells_all})",
            args.validation
        );
    }
    Ok(())
}
