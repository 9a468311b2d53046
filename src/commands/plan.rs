//! `btf plan`: write a sampling plan.

use anyhow::{Context, Result};
use btfio::BtfArchive;
use planner::{Layout, SamplingPlan};

use crate::cli::{PlanArgs, Strategy};

pub fn run(args: PlanArgs) -> Result<()> {
    let layout = match &args.input {
        Some(p) => BtfArchive::open(p, None)?.layout().clone(),
        None => Layout::by_name(&args.layout)?,
    };
    let plan = match args.strategy {
        Strategy::Uniform => SamplingPlan::uniform(&layout, args.samples),
        Strategy::All => SamplingPlan::all_pairs(&layout),
    };
    std::fs::write(&args.output, plan.to_json())
        .with_context(|| format!("writing {}", args.output.display()))?;
    let n = layout.len() * layout.len();
    println!(
        "plan: {} of {} pairs ({:.1} %), {} mandatory, written to {}",
        plan.pairs.len(),
        n,
        100.0 * plan.pairs.len() as f64 / n as f64,
        plan.mandatory.len(),
        args.output.display()
    );
    Ok(())
}
