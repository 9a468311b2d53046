//! The oracle behind docs/results/2026-12-14-scene-planning.md: greedy
//! placement against the *true* mean ABRDF (display scale, a quarter of the
//! budget a lattice), once weighting every pair alike and once weighting
//! by the sphere scene's use, scored on the sphere renders beside the
//! lattice. It shows that even perfect knowledge of the material loses the
//! renders when the plan ignores the scene.
//!
//!     cargo run --release --example scene_oracle -- ../shared/data/leather-dark-32.ubo2003.zip 656,1312

use anyhow::{Context, Result};
use btfeval::evaluate::reconstruct_from_truth;
use btfeval::reconstruct::ReconstructOptions;
use btfeval::simulate::Reference as Renders;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::sampling::greedy::{greedy_fill, Reference};
use planner::{Interpolation, SamplingPlan};

/// sRGB encoding × 255 of an exposed linear value (clipped).
fn display(x: f64, exposure: f64) -> f64 {
    255.0 * planner::color::srgb_encode((x * exposure).clamp(0.0, 1.0))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let input = args
        .get(1)
        .context("usage: scene_oracle <full archive> <count,count,…>")?;
    let counts: Vec<usize> = args
        .get(2)
        .map_or("656,1312", String::as_str)
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let archive = btfio::BtfArchive::open(std::path::Path::new(input), None)?;
    let truth = FullBtf::load(&archive, DEFAULT_MEMORY_LIMIT)?;
    let eight_bit = archive.format() == btfio::ImageFormat::Jpeg;
    let layout = &truth.layout;
    let n = layout.len();
    let renders = Renders::new(&truth, eight_bit, 128)?;
    let scene = btfeval::scene::resolve("sphere", layout)?.context("the sphere scene")?;
    let exposure = if eight_bit { 1.0 } else { renders.exposure };
    let shown: Vec<f64> = truth.mean_luminance().iter().map(|&v| display(v, exposure)).collect();
    println!("{input}: the sphere renders use {} of {} pairs", scene.used(), n * n);
    // Share of the scene's use and of all pairs by light–view separation, 10° bins.
    let (mut used, mut all) = ([0.0; 18], [0.0; 18]);
    for t in 0..n * n {
        let (a, b) = (
            layout.directions[t / n].unit_vector(),
            layout.directions[t % n].unit_vector(),
        );
        let sep = planner::vec3::dot(a, b).clamp(-1.0, 1.0).acos().to_degrees();
        let bin = ((sep / 10.0) as usize).min(17);
        used[bin] += scene.weights[t] / (n * n) as f64;
        all[bin] += 1.0 / (n * n) as f64;
    }
    let pct = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{:.1}", 100.0 * x))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    println!("by separation (0°, 10°, … 170°), % of the scene's use: {}", pct(&used));
    println!("by separation (0°, 10°, … 170°), % of the pairs:       {}", pct(&all));
    let opts = ReconstructOptions::default();
    let score = |plan: &SamplingPlan| -> Result<f64> {
        let rec = reconstruct_from_truth(&truth, plan, &opts)?;
        Ok(renders.score(&rec)?.render_mean()["psnr"]
            .as_f64()
            .unwrap_or(f64::INFINITY))
    };
    for &count in &counts {
        let lattice = SamplingPlan::uniform(layout, count);
        let seed = SamplingPlan::uniform(layout, count / 4).pairs;
        let mut row = vec![("lattice", score(&lattice)?)];
        for (name, weights) in [
            ("oracle, pairs alike", None),
            ("oracle, scene-weighted", Some(&scene.weights[..])),
        ] {
            let reference = Reference {
                n,
                ch: 1,
                values: &shown,
                weights,
            };
            let mut plan = SamplingPlan::all_pairs(layout);
            plan.pairs = greedy_fill(&seed, count, &reference, Interpolation::CUBIC)?;
            plan.mandatory.retain(|m| plan.pairs.binary_search(m).is_ok());
            row.push((name, score(&plan)?));
        }
        let cells: Vec<String> = row.iter().map(|(k, v)| format!("{k} {v:.2} dB")).collect();
        println!("{count} pairs, render PSNR: {}", cells.join(", "));
    }
    Ok(())
}
