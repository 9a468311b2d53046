//! The materials the estimate tables are measured on (shared by
//! `estimate_table`, `estimate_study` and `target_table`): the shared
//! archives, loaded whole, and procedural materials at 24 px.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use btfeval::simulate::adaptive_from_truth;
use btfeval::{MaterialSpec, SynthPreset};
use btfio::{BtfArchive, FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::{plan_from_slices, PlannerConfig, SamplingPlan, SliceSet};

/// The shared archives every table reads.
pub const SHARED: [&str; 5] = [
    "glazed-tile-32.ubo2003.zip",
    "glazed-tile-32.exr.zip",
    "leather-dark-32.ubo2003.zip",
    "weave-gold-32.ubo2003.zip",
    "weave-gold-16.exr.zip",
];

/// The procedural materials of the estimate table: label, preset, seed.
pub const SYNTH: [(&str, SynthPreset, u64); 5] = [
    ("synth default s1", SynthPreset::Default, 1),
    ("synth sharp s2", SynthPreset::Sharp, 2),
    ("synth broad s3", SynthPreset::Broad, 3),
    ("synth anisotropic s4", SynthPreset::Anisotropic, 4),
    ("synth diffuse s5", SynthPreset::Diffuse, 5),
];

/// The shared archives from `data`, then `synth` rendered at 24 px.
pub fn load(data: &Path, synth: &[(&str, SynthPreset, u64)]) -> Result<Vec<(String, FullBtf)>> {
    let mut materials = Vec::new();
    for f in SHARED {
        let a = BtfArchive::open(data.join(f), None)?;
        materials.push((f.to_string(), FullBtf::load(&a, DEFAULT_MEMORY_LIMIT)?));
    }
    for &(label, preset, seed) in synth {
        let s = (MaterialSpec {
            size: 24,
            seed,
            material: preset,
            ..MaterialSpec::default()
        })
        .synthesise()?;
        materials.push((label.to_string(), FullBtf::from_synth(&s)?));
    }
    Ok(materials)
}

/// The estimate tables' arguments: `[--data DIR] [--quick] [--validation K [--validation-seed S] [--validation-within]] [--shares]`.
#[allow(dead_code)] // target_table takes --data alone
pub struct TableArgs {
    /// The data folder (default `../shared/data`).
    pub data: PathBuf,
    /// Measure at 12 % only.
    pub quick: bool,
    /// Validation pairs per plan, on top of its count (0: cross-validation alone).
    pub validation: usize,
    /// Seed of the validation pairs' draw.
    pub validation_seed: u64,
    /// Take the validation pairs from the plans' count instead of adding
    /// them on top (as `btf plan --validation-pairs` does).
    pub validation_within: bool,
    /// Print the bootstrap shares `auto` weighs (estimate_table).
    pub shares: bool,
}

/// Parses [`TableArgs`] from the command line.
#[allow(dead_code)] // target_table takes --data alone
pub fn table_args() -> Result<TableArgs> {
    let mut args = std::env::args().skip(1);
    let mut out = TableArgs {
        data: PathBuf::from("../shared/data"),
        quick: false,
        validation: 0,
        validation_seed: 1,
        validation_within: false,
        shares: false,
    };
    while let Some(a) = args.next() {
        match a.as_str() {
            "--data" => out.data = PathBuf::from(args.next().context("--data needs a value")?),
            "--quick" => out.quick = true,
            "--validation" => out.validation = args.next().context("--validation needs a value")?.parse()?,
            "--validation-within" => out.validation_within = true,
            "--shares" => out.shares = true,
            "--validation-seed" => {
                out.validation_seed = args.next().context("--validation-seed needs a value")?.parse()?
            }
            o => anyhow::bail!("unknown argument {o:?}"),
        }
    }
    Ok(out)
}

/// The plans an estimate table measures at `count` pairs: the hybrid and
/// adaptive plans from the material's slices, a lattice and a random plan
/// (seed 7). With `validation` > 0, each also draws `validation`
/// validation pairs (seeded) on top of its `count`, or, `within`, places
/// `count − validation` pairs first so that it still measures `count`.
#[allow(dead_code)] // target_table plans to a target instead
pub fn table_plans(
    slices: &SliceSet,
    truth: &FullBtf,
    count: usize,
    (validation, seed, within): (usize, u64, bool),
) -> Result<Vec<(&'static str, SamplingPlan)>> {
    let placed = if within {
        count
            .checked_sub(validation)
            .with_context(|| format!("--validation {validation} is more than the plan's {count} pairs"))?
    } else {
        count
    };
    let cfg = PlannerConfig {
        target_samples: Some(placed),
        ..PlannerConfig::default()
    };
    let plans = vec![
        (
            "hybrid",
            plan_from_slices(
                slices,
                &truth.layout,
                &btfio::measured::planner_config(&cfg, &truth.layout, slices)?,
            )?
            .0,
        ),
        ("adaptive", adaptive_from_truth(slices, truth, &cfg)?.plan),
        ("uniform", SamplingPlan::uniform(&truth.layout, placed)),
        ("random", SamplingPlan::random(&truth.layout, placed, 7)),
    ];
    if validation == 0 {
        return Ok(plans);
    }
    plans
        .into_iter()
        .map(|(l, p)| Ok((l, p.with_validation(&truth.layout, validation, seed)?)))
        .collect()
}
