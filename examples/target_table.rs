//! The quality-target table of docs/results/2026-12-16-target-rmse.md:
//! for every material at hand and two targets each (the true error of the
//! default adaptive plan at 12 % and at 20 % of the pairs, so the targets
//! are reachable and scale with the material), `plan --strategy adaptive
//! --target-rmse` (rounds measured from the truth): the pairs it measured,
//! its true unmeasured-pair RMSE over the target, and the lattice: its
//! error at the same size and the smallest size (in steps of 1 % of the
//! pairs, up to all of them) at which it reaches the plan's true error.
//!
//!     cargo run --release --example target_table -- [--data ../shared/data]

#[path = "common/estimate_materials.rs"]
mod estimate_materials;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use btfeval::evaluate::plan_error;
use btfeval::reconstruct::ReconstructOptions;
use btfeval::SynthPreset;
use btfio::measured::{plan_adaptive_to_target, QualityTarget};
use btfio::slices::cut_slices;
use planner::{Interpolation, PlannerConfig, SamplingPlan, ValueClamp};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let mut data = PathBuf::from("../shared/data");
    while let Some(a) = args.next() {
        match a.as_str() {
            "--data" => data = PathBuf::from(args.next().context("--data needs a value")?),
            o => anyhow::bail!("unknown argument {o:?}"),
        }
    }
    // The estimate table's procedural materials but the broad one.
    let synth: Vec<_> = estimate_materials::SYNTH
        .into_iter()
        .filter(|m| m.1 != SynthPreset::Broad)
        .collect();
    let materials = estimate_materials::load(&data, &synth)?;
    let opts = ReconstructOptions::default();
    println!("| material | target RMSE | pairs measured | true RMSE / target | plan s | lattice RMSE, same size | lattice pairs for the plan's true RMSE | plan pairs / lattice pairs |");
    println!("|---|---|---|---|---|---|---|---|");
    let (mut worst, mut worst_ratio) = (0.0f64, 0.0f64);
    for (name, truth) in &materials {
        let n = truth.layout.len();
        let all = n * n;
        let slices = cut_slices(truth)?;
        let cap = PlannerConfig::default().max_fraction;
        for frac in [0.12, 0.2] {
            let reference = btfeval::simulate::adaptive_from_truth(
                &slices,
                truth,
                &PlannerConfig {
                    method: planner::Method::Adaptive,
                    target_samples: Some((frac * all as f64) as usize),
                    ..PlannerConfig::default()
                },
            )?;
            let target = plan_error(truth, &reference.plan, &opts)?.rmse_unmeasured;
            let cfg = PlannerConfig {
                method: planner::Method::Adaptive,
                target_samples: Some((cap * all as f64) as usize),
                seed_at_own_budget: true,
                adaptive_rounds: 10, // as `btf plan --target-rmse`
                ..PlannerConfig::default()
            };
            let t = Instant::now();
            let (a, _) = plan_adaptive_to_target(
                &slices,
                &truth.layout,
                &cfg,
                Some(truth),
                QualityTarget {
                    rmse: target,
                    interpolation: Interpolation::CUBIC,
                    clamp: ValueClamp::Local,
                },
            )?;
            let secs = t.elapsed().as_secs_f64();
            let plan = &a.plan;
            let reached = plan.parameters["stopped_early"].as_bool().unwrap_or(false);
            let true_rmse = plan_error(truth, plan, &opts)?.rmse_unmeasured;
            let same =
                plan_error(truth, &SamplingPlan::uniform(&truth.layout, plan.pairs.len()), &opts)?.rmse_unmeasured;
            let mut lattice_need = None;
            for pct in 1..=100 {
                let k = (pct as f64 / 100.0 * all as f64) as usize;
                if k < plan.pairs.len() / 2 {
                    continue;
                }
                let u = SamplingPlan::uniform(&truth.layout, k);
                let e = if k >= all {
                    0.0
                } else {
                    plan_error(truth, &u, &opts)?.rmse_unmeasured
                };
                if e <= true_rmse {
                    lattice_need = Some(u.pairs.len());
                    break;
                }
            }
            let ratio = lattice_need.map(|l| plan.pairs.len() as f64 / l as f64);
            worst = worst.max(true_rmse / target);
            worst_ratio = worst_ratio.max(ratio.unwrap_or(0.0));
            println!(
                "| {name} | {target:.5} (adaptive at {:.0} %) | {}{} | {:.2} | {secs:.1} | {same:.5} | {} | {} |",
                100.0 * frac,
                plan.pairs.len(),
                if reached { "" } else { " (cap, not reached)" },
                true_rmse / target,
                lattice_need.map_or("more than all-but-one".into(), |l| l.to_string()),
                ratio.map_or("–".into(), |r| format!("{r:.2}")),
            );
        }
    }
    println!();
    println!("worst true / target {worst:.2}; worst plan / lattice pairs {worst_ratio:.2}");
    Ok(())
}
