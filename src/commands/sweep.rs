//! `btf sweep`: speed against error. Every strategy × sample fraction ×
//! interpolation runs through the simulated measurement (plan → planned
//! images → reconstruction → renders and mean ABRDF against the truth);
//! the results go to report.json, a table in report.md, and SVG plots of
//! reconstruction throughput and planning time against render PSNR and
//! ΔE2000.

use std::path::Path;
use std::time::Instant;

use crate::figures::{Labels, Point};
use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressStyle};
use planner::{Interpolation, SamplingPlan, SceneWeights};
use serde::Serialize;

use crate::cli::{SimStrategy, SweepArgs};
use btfeval::reconstruct::ReconstructOptions;
use btfeval::simulate::Reference;
use btfio::FullBtf;

#[derive(Debug, Clone, Serialize)]
struct Row {
    strategy: String,
    fraction_pct: f64,
    samples: usize,
    interpolation: String,
    plan_s: f64,
    reconstruct_s: f64,
    pixels_per_s: f64,
    render_psnr: Option<f64>,
    render_delta_e2000: f64,
    render_ssim: f64,
    abrdf_psnr: Option<f64>,
    /// Scene-free: per-pixel RMSE over every pair, and over the unmeasured ones.
    btf_rmse: f64,
    btf_rmse_unmeasured: f64,
    /// The unmeasured-pair RMSE estimated from the planned images alone.
    estimated_rmse: Option<f64>,
}

fn list<T>(s: &str, what: &str, parse: impl Fn(&str) -> Result<T>) -> Result<Vec<T>> {
    let v: Vec<T> = s
        .split(',')
        .filter(|x| !x.trim().is_empty())
        .map(|x| parse(x.trim()).with_context(|| format!("--{what}: {x:?}")))
        .collect::<Result<_>>()?;
    if v.is_empty() {
        bail!("--{what} is empty");
    }
    Ok(v)
}

/// Strategies the sweep knows.
const STRATEGIES: [&str; 8] = [
    "basis",
    "paper",
    "hybrid",
    "hybrid-generic",
    "adaptive",
    "uniform",
    "uniform-scene",
    "random",
];

fn plan_for(
    truth: &FullBtf,
    strategy: &str,
    target: usize,
    interp: Interpolation,
    seed: u64,
    scene: Option<&SceneWeights>,
) -> Result<SamplingPlan> {
    let (strategy, scene) = match strategy {
        "hybrid-generic" => (SimStrategy::Hybrid, None),
        s => (
            SimStrategy::from_str(s, false)
                .map_err(|_| anyhow::anyhow!("unknown strategy {s:?} ({})", STRATEGIES.join(", ")))?,
            scene,
        ),
    };
    btfeval::simulate::plan_by_strategy(truth, strategy, Some(target), interp, seed, scene)
}

pub fn run(args: SweepArgs) -> Result<()> {
    let strategies = list(&args.strategies, "strategies", |s| {
        if STRATEGIES.contains(&s) {
            Ok(s.to_string())
        } else {
            bail!("not one of {}", STRATEGIES.join(", "))
        }
    })?;
    let fractions = list(&args.fractions, "fractions", |s| {
        let f: f64 = s.parse()?;
        anyhow::ensure!(f > 0.0 && f <= 100.0, "a fraction is a percentage in (0, 100]");
        Ok(f)
    })?;
    let interps = list(&args.interpolations, "interpolations", |s| {
        Ok(s.parse::<Interpolation>()?)
    })?;
    let (truth, eight_bit, source) = btfeval::simulate::load_truth(args.input.as_deref(), &args.material.spec())?;
    std::fs::create_dir_all(&args.report).with_context(|| format!("creating {}", args.report.display()))?;
    let reference = Reference::new(&truth, eight_bit, args.render_size)?;
    let scene = btfeval::scene::resolve(&args.scene.scene, &truth.layout)?;
    let total_pairs = truth.n_pairs();
    let runs = strategies.len() * fractions.len() * interps.len();
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(
        ProgressStyle::with_template("sweep [{bar:30}] {pos}/{len} runs, {elapsed} (eta {eta}) {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut rows = Vec::new();
    for strategy in &strategies {
        for &fraction in &fractions {
            let target = ((fraction / 100.0) * total_pairs as f64).round() as usize;
            for &interp in &interps {
                bar.set_message(format!("{strategy} {fraction}% {interp}"));
                let t = Instant::now();
                let plan = plan_for(&truth, strategy, target, interp, args.random_seed, scene.as_ref())?;
                let plan_s = t.elapsed().as_secs_f64();
                let opts = ReconstructOptions {
                    interpolation: interp,
                    basis: if interp.needs_basis() {
                        Some(btfeval::simulate::basis_fit_from_truth(
                            &truth,
                            &plan,
                            args.basis.as_deref(),
                            (None, None),
                        )?)
                    } else {
                        None
                    },
                    ..ReconstructOptions::default()
                };
                let t = Instant::now();
                let rec = btfeval::evaluate::reconstruct_from_truth(&truth, &plan, &opts)
                    .with_context(|| format!("{strategy} {fraction}% {interp}"))?;
                let reconstruct_s = t.elapsed().as_secs_f64();
                let scored = reference.score(&rec)?;
                let r = scored.render_mean();
                let (whole, estimate) = btfeval::simulate::whole_btf_and_estimate(
                    &truth,
                    &rec,
                    &plan,
                    interp,
                    opts.clamp,
                    opts.basis.as_ref(),
                )?;
                rows.push(Row {
                    strategy: strategy.clone(),
                    fraction_pct: fraction,
                    samples: plan.pairs.len(),
                    interpolation: interp.to_string(),
                    plan_s,
                    reconstruct_s,
                    pixels_per_s: truth.pixels() as f64 / reconstruct_s.max(1e-9),
                    render_psnr: r["psnr"].as_f64(),
                    render_delta_e2000: r["delta_e2000"].as_f64().unwrap_or(0.0),
                    render_ssim: r["ssim"].as_f64().unwrap_or(0.0),
                    abrdf_psnr: scored.abrdf.psnr,
                    btf_rmse: whole.rmse,
                    btf_rmse_unmeasured: whole.rmse_unmeasured,
                    estimated_rmse: estimate.map(|e| e.estimated_rmse),
                });
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    write_report(
        &args.report,
        &source,
        &rows,
        args.render_size,
        scene.as_ref().map(|s| s.name.as_str()),
    )?;
    println!(
        "sweep: {} runs on {source}; report.md, report.json and plots in {}",
        rows.len(),
        args.report.display()
    );
    Ok(())
}

/// One sweep figure: `y` against `x` over the runs, one colour and marker
/// per strategy and one dash pattern per interpolation (SVG and PNG).
fn plot(
    dir: &Path,
    stem: &str,
    rows: &[Row],
    labels: Labels<'_>,
    x: impl Fn(&Row) -> f64,
    y: impl Fn(&Row) -> Option<f64>,
) -> Result<()> {
    let points: Vec<Point<'_>> = rows
        .iter()
        .filter_map(|r| {
            y(r).filter(|v| v.is_finite()).map(|v| Point {
                group: &r.strategy,
                line: &r.interpolation,
                x: x(r),
                y: v,
            })
        })
        .collect();
    crate::figures::scatter(&dir.join(stem), &points, &labels)
}

fn write_report(dir: &Path, source: &str, rows: &[Row], render_size: usize, scene: Option<&str>) -> Result<()> {
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_string_pretty(
            &serde_json::json!({"source": source, "render_size": render_size, "scene": scene, "runs": rows}),
        )?,
    )?;
    let lab = |title, x, y| Labels { title, x, y };
    plot(
        dir,
        "psnr-vs-throughput",
        rows,
        lab(
            "render PSNR against reconstruction throughput",
            "reconstruction throughput (image pixels/s, all pairs of each)",
            "render PSNR (dB)",
        ),
        |r| r.pixels_per_s,
        |r| r.render_psnr,
    )?;
    plot(
        dir,
        "de2000-vs-throughput",
        rows,
        lab(
            "render ΔE2000 against reconstruction throughput",
            "reconstruction throughput (image pixels/s)",
            "mean CIEDE2000 ΔE (lower is better)",
        ),
        |r| r.pixels_per_s,
        |r| Some(r.render_delta_e2000),
    )?;
    plot(
        dir,
        "psnr-vs-plan-time",
        rows,
        lab(
            "render PSNR against planning time",
            "planning time (s)",
            "render PSNR (dB)",
        ),
        |r| r.plan_s,
        |r| r.render_psnr,
    )?;
    plot(
        dir,
        "psnr-vs-samples",
        rows,
        lab(
            "render PSNR against measured pairs",
            "measured pairs (% of all pairs)",
            "render PSNR (dB)",
        ),
        |r| r.fraction_pct,
        |r| r.render_psnr,
    )?;
    // The scene-free figure beside the scene's: the whole BTF over every pair.
    plot(
        dir,
        "btf-psnr-vs-samples",
        rows,
        lab(
            "whole-BTF error against measured pairs (scene-free)",
            "measured pairs (% of all pairs)",
            "BTF PSNR over every pair and pixel (dB, peak 1)",
        ),
        |r| r.fraction_pct,
        |r| (r.btf_rmse > 0.0).then(|| -20.0 * r.btf_rmse.log10()),
    )?;
    let scene_name = scene.map_or("none (every pair alike)".to_string(), |s| format!("{s:?}"));
    // Figures exist only where a font was found (crate::figures).
    let figures = if crate::figures::font_available() {
        "![PSNR against throughput](psnr-vs-throughput.svg)\n![ΔE2000 against throughput](de2000-vs-throughput.svg)\n\
         ![PSNR against planning time](psnr-vs-plan-time.svg)\n![PSNR against samples](psnr-vs-samples.svg)\n\
         ![whole-BTF PSNR against samples (scene-free)](btf-psnr-vs-samples.svg)\n\n\
         Every figure is also a PNG of the same name.\n\n"
    } else {
        "(No figures: no TrueType font was found for their text; set BTF_FONT=<file.ttf>.)\n\n"
    };
    let mut md = format!(
        "# Speed against error: {source}\n\n\
         Renders: sphere under four point lights at {render_size}×{render_size} px, 8-bit sRGB (SPEC §9); \
         PSNR/ΔE2000/SSIM are means over the four lights. Throughput: image pixels reconstructed per second \
         (all pairs of each pixel; operator build included), on this machine, in this run. \
         `hybrid` and `uniform-scene` plan for the scene {scene_name}; `hybrid-generic`, `paper`, `uniform` \
         and `random` for every pair alike.\n\n\
         {figures}\
         Scene-free columns: per-pixel RMSE of the whole BTF over every pair, over the unmeasured pairs, \
         and the unmeasured-pair RMSE estimated from the planned images alone (`btf estimate`).\n\n\
         | strategy | target % | pairs | interpolation | plan s | reconstruct s | px/s | render PSNR dB | ΔE2000 | SSIM | mean-ABRDF PSNR dB | BTF RMSE | unmeasured RMSE | estimated | estimate / true |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    let f = |v: Option<f64>| v.map_or("∞".into(), |p| format!("{p:.2}"));
    for r in rows {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.0} | {} | {:.3} | {:.4} | {} | {:.5} | {:.5} | {} | {} |\n",
            r.strategy,
            r.fraction_pct,
            r.samples,
            r.interpolation,
            r.plan_s,
            r.reconstruct_s,
            r.pixels_per_s,
            f(r.render_psnr),
            r.render_delta_e2000,
            r.render_ssim,
            f(r.abrdf_psnr),
            r.btf_rmse,
            r.btf_rmse_unmeasured,
            r.estimated_rmse.map_or("–".into(), |e| format!("{e:.5}")),
            match r.estimated_rmse {
                Some(e) if r.btf_rmse_unmeasured > 0.0 => format!("{:.2}", e / r.btf_rmse_unmeasured),
                _ => "–".into(),
            }
        ));
    }
    // Best strategy per (fraction, interpolation) by render PSNR.
    md.push_str("\n## Best strategy by render PSNR\n\n| target % | interpolation | best | PSNR dB | runner-up | PSNR dB |\n|---|---|---|---|---|---|\n");
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .map(|r| (format!("{}", r.fraction_pct), r.interpolation.clone()))
        .collect();
    keys.dedup();
    keys.sort();
    keys.dedup();
    for (frac, interp) in keys {
        let mut group: Vec<&Row> = rows
            .iter()
            .filter(|r| format!("{}", r.fraction_pct) == frac && r.interpolation == interp)
            .collect();
        group.sort_by(|a, b| {
            b.render_psnr
                .unwrap_or(f64::INFINITY)
                .total_cmp(&a.render_psnr.unwrap_or(f64::INFINITY))
        });
        if let (Some(a), b) = (group.first(), group.get(1)) {
            md.push_str(&format!(
                "| {frac} | {interp} | {} | {} | {} | {} |\n",
                a.strategy,
                f(a.render_psnr),
                b.map_or("–".into(), |b| b.strategy.clone()),
                b.map_or("–".into(), |b| f(b.render_psnr))
            ));
        }
    }
    std::fs::write(dir.join("report.md"), md)?;
    Ok(())
}
