//! `btf estimate`: the error of a plan's reconstruction from its measured
//! images alone, for one interpolation or for each candidate of `auto`
//! (`btfeval::estimate`).

use std::time::Instant;

use anyhow::{ensure, Context, Result};
use btfeval::estimate::{auto_candidates, PlannedCrop};
use btfio::BtfArchive;
use planner::estimate::EstimateConfig;
use planner::{Interpolation, ValueClamp};

use crate::cli::EstimateArgs;

pub fn run(args: EstimateArgs) -> Result<()> {
    let t0 = Instant::now();
    ensure!(args.folds >= 2, "--folds must be at least 2");
    ensure!(args.max_pixels >= 1, "--max-pixels must be at least 1");
    let clamp: ValueClamp = args.clamp;
    let plan = super::reconstruct::read_plan(&args.plan)?;
    let candidates: Vec<Interpolation> = if args.interpolation == "auto" {
        auto_candidates(&plan, args.auto_basis)
    } else {
        vec![args.interpolation.parse()?]
    };
    let archive = BtfArchive::open(&args.input, None)?;
    let (w, h) = archive.image_size();
    let cfg = EstimateConfig {
        folds: args.folds,
        max_pixels: args.max_pixels,
    };
    let context = || format!("archive {}, plan {}", args.input.display(), args.plan.display());
    let crop = PlannedCrop::read(&archive, &plan).with_context(context)?;
    let fit = if candidates.iter().any(|i| i.needs_basis()) {
        Some(crop.fit(archive.layout(), &plan, args.basis.as_deref(), (None, None))?)
    } else {
        None
    };
    if let Some(f) = &fit {
        eprintln!("{}", btfeval::basis::describe(f));
    }
    let estimates = crop
        .estimate(archive.layout(), &plan, &candidates, clamp, cfg, fit.as_ref())
        .with_context(context)?;
    let placed_for = planner::estimate::placed_for(&plan);
    let planner::estimate::AutoPick {
        chosen: best,
        lower_than_placed_for: shares,
    } = planner::estimate::auto_pick(&estimates, placed_for);
    let seconds = t0.elapsed().as_secs_f64();
    if args.json {
        let per: serde_json::Map<String, serde_json::Value> = estimates
            .iter()
            .map(|e| (e.interpolation.clone(), e.estimated_rmse.into()))
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "interpolation": best.interpolation,
                "estimated_rmse": best.estimated_rmse,
                "per_interpolation": per,
                "placed_for": placed_for.map(|i| i.to_string()),
                "lower_than_placed_for": shares.iter().map(|(k, v)| (k.clone(), (*v).into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                "plain_cv_rmse": estimates.iter().map(|e| (e.interpolation.clone(), e.plain_rmse.into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                "folds": best.folds,
                "method": best.method.to_string(),
                "cv_rmse": estimates.iter().map(|e| (e.interpolation.clone(), e.cv_rmse.into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                "validation_rmse": estimates.iter().map(|e| (e.interpolation.clone(), e.validation_rmse.into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                "validation_pairs": best.validation_pairs,
                "held_out": best.held_out,
                "pixels": best.pixels,
                "clamp": clamp.to_string(),
                "seconds": seconds,
            })
        );
        return Ok(());
    }
    for e in &estimates {
        println!(
            "{:<12} estimated RMSE of the unmeasured pairs {:.5} (plain cross-validation {:.5})",
            e.interpolation, e.estimated_rmse, e.plain_rmse
        );
    }
    if let Some(p) = placed_for.filter(|_| candidates.len() > 1) {
        for (other, share) in &shares {
            let how = match share {
                Some(s) => format!(
                    "in {:.1} % of the resamples of the held-out and validation pairs",
                    100.0 * s
                ),
                None => "with no resamples to weigh (taken as clear)".to_string(),
            };
            println!(
                "{other} is estimated lower than {p}, which the plan was placed for, {how} (auto needs {:.0} %)",
                100.0 * planner::estimate::AUTO_CONFIDENCE
            );
        }
    }
    println!(
        "{}: {} with an estimated RMSE of {:.5}; {}, {} of {} px, {:.2} s",
        if candidates.len() > 1 { "best" } else { "estimate" },
        best.interpolation,
        best.estimated_rmse,
        match best.validation_rmse {
            Some(v) => format!(
                "the geometric mean of cross-validation ({} folds, {} held-out pairs: {:.5}) and {} validation pairs ({:.5})",
                best.folds, best.held_out, best.cv_rmse, best.validation_pairs, v
            ),
            None => format!("{} folds, {} held-out pairs", best.folds, best.held_out),
        },
        best.pixels,
        w * h,
        seconds
    );
    Ok(())
}
