//! `btf plan`: slices → sampling plan, with timings per step and (for a
//! full input archive) the plan's quality between a lattice floor and a
//! greedy ceiling.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use btfio::BtfArchive;
use planner::{plan_for_scene, Interpolation, Layout, Method, PlannerConfig, SamplingPlan, SceneWeights, SliceSet};

use crate::cli::{PlanArgs, Strategy};
use crate::evaluate::plan_quality;
use crate::full_btf::{FullBtf, DEFAULT_MEMORY_LIMIT};

/// The slices of a full BTF (simulated measurement), cut from its
/// mean-luminance ABRDF.
pub fn cut_slices(full: &FullBtf) -> Result<SliceSet> {
    let n = full.layout.len();
    let hu = planner::AbrdfImage::new(n, n, full.mean_luminance())?;
    SliceSet::cut_from_hu(&hu, &full.layout).context("cutting slices from the full BTF")
}

/// A plan for a full BTF by the planner (simulated measurement: the
/// slices are cut out of it), as `demo` and `simulate` make them.
pub fn plan_from_truth(
    truth: &FullBtf,
    method: Method,
    target_samples: Option<usize>,
    interpolation: Interpolation,
    scene: Option<&SceneWeights>,
) -> Result<SamplingPlan> {
    let slices = cut_slices(truth)?;
    let cfg = PlannerConfig {
        method,
        target_samples,
        interpolation,
        ..PlannerConfig::default()
    };
    Ok(plan_for_scene(&slices, &truth.layout, &cfg, scene)?.0)
}

pub fn config(args: &PlanArgs) -> Result<PlannerConfig> {
    anyhow::ensure!(
        args.tau1.is_finite() && args.tau1 >= 0.0,
        "--tau1 must be a non-negative number of degrees"
    );
    anyhow::ensure!(args.tau2.is_finite() && args.tau2 >= 0.0, "--tau2 must be non-negative");
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.lattice_fraction),
        "--lattice-fraction must lie in [0, 1]"
    );
    Ok(PlannerConfig {
        method: match args.strategy {
            Strategy::Paper => Method::Paper,
            _ => Method::Hybrid,
        },
        tau1_deg: args.tau1,
        tau2: args.tau2,
        refine_m: args.refine_m,
        target_samples: args.target_samples,
        interpolation: args.interpolation.parse()?,
        lattice_fraction: args.lattice_fraction,
        border: 40,
        max_block_density: args.max_block_density,
        scene_lattice_fraction: args.scene_lattice_fraction,
        ..PlannerConfig::default()
    })
}

pub fn run(args: PlanArgs, verbose: bool) -> Result<()> {
    let t_load = Instant::now();
    let full = match &args.input {
        Some(p) => Some(FullBtf::load(&BtfArchive::open(p, None)?, DEFAULT_MEMORY_LIMIT)?),
        None => None,
    };
    let layout = match &full {
        Some(f) => f.layout.clone(),
        None => Layout::by_name(&args.layout)?,
    };
    let load_s = t_load.elapsed().as_secs_f64();
    let t_plan = Instant::now();
    let scene = crate::scene::resolve(&args.scene, &layout)?;
    if scene.is_some() && !matches!(args.strategy, Strategy::Hybrid) {
        bail!(
            "--scene {} needs --strategy hybrid (the {:?} strategy does not plan for a scene)",
            args.scene,
            args.strategy
        );
    }
    let (plan, report) = match args.strategy {
        Strategy::Uniform => (
            SamplingPlan::uniform(&layout, args.target_samples.unwrap_or(1500)),
            None,
        ),
        Strategy::All => (SamplingPlan::all_pairs(&layout), None),
        Strategy::Hybrid | Strategy::Paper => {
            let slices = match (&full, &args.slices) {
                (Some(f), _) => cut_slices(f)?,
                (None, Some(s)) => btfio::slices::read_slice_archive(s)?,
                (None, None) => bail!(
                    "the {:?} planner needs slices: give --input <full archive> or --slices <slice archive>",
                    args.strategy
                ),
            };
            let cfg = config(&args)?;
            let (plan, report) = plan_for_scene(&slices, &layout, &cfg, scene.as_ref())?;
            (plan, Some(report))
        }
    };
    let plan_s = t_plan.elapsed().as_secs_f64();
    std::fs::write(&args.output, plan.to_json()).with_context(|| format!("writing {}", args.output.display()))?;
    let n = layout.len() * layout.len();
    println!(
        "plan ({:?}): {} of {} pairs ({:.1} %), {} mandatory, specular pre-interpolation {}, in {:.3} s; written to {}",
        args.strategy,
        plan.pairs.len(),
        n,
        100.0 * plan.pairs.len() as f64 / n as f64,
        plan.mandatory.len(),
        if plan.specular_preinterpolation {
            format!("on (rings {:?})", plan.specular_rings)
        } else {
            "off".into()
        },
        plan_s,
        args.output.display()
    );
    let mut json = serde_json::json!({"pairs": plan.pairs.len(), "plan_s": plan_s, "load_s": load_s});
    if let Some(r) = &report {
        json["report"] = serde_json::to_value(r)?;
        if verbose {
            println!(
                "  candidates {}, after filtering {}, threshold scale {:.3}",
                r.candidates, r.after_filter, r.threshold_scale
            );
            for (theta, fwhm, narrow) in &r.ring_peaks {
                println!(
                    "  ring θ={theta:>4}°: diagonal peak FWHM {fwhm:6.1}°{}",
                    if *narrow { " (narrow)" } else { "" }
                );
            }
            if let Some((before, after, moved)) = r.refinement {
                println!("  refinement: error {before:.4e} → {after:.4e}, {moved} samples moved");
            }
            for (step, s) in &r.timings {
                println!("  {:<55} {:8.1} ms", step, s * 1e3);
            }
        }
    }
    if verbose {
        if let Some(full) = &full {
            let first: Interpolation = args.interpolation.parse()?;
            let mut interps = vec![first];
            for other in [Interpolation::CUBIC, Interpolation::Linear] {
                if !interps.contains(&other) {
                    interps.push(other);
                }
            }
            let mut rows = Vec::new();
            println!(
                "  quality on {} (per-pixel RMSE; gains over a lattice of the same {} pairs):",
                args.input.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
                plan.pairs.len()
            );
            println!(
                "  {:<13} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8}",
                "interpolation", "floor", "ceiling", "plan", "ceiling dB", "plan dB", "share"
            );
            for interp in interps {
                let q = plan_quality(full, &plan, interp)?;
                println!(
                    "  {:<13} {:>10.5} {:>10.5} {:>10.5} {:>+10.2} {:>+10.2} {:>7.0}%",
                    q.interpolation,
                    q.floor_rmse,
                    q.ceiling_rmse,
                    q.plan_rmse,
                    q.ceiling_gain_db,
                    q.plan_gain_db,
                    100.0 * q.share_of_ceiling
                );
                rows.push(q);
            }
            if let Some(sc) = &scene {
                println!(
                    "  (over all pairs; this plan was made for scene {:?}, {} pairs used: score it there with `btf simulate --plan`)",
                    sc.name,
                    sc.used()
                );
            }
            json["quality"] = serde_json::to_value(rows)?;
        }
    }
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
