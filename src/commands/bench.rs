//! `btf bench`: speed against error for each interpolation, with scipy's
//! `CloughTocher2DInterpolator` measured in the same run as the baseline.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use btfio::{BtfArchive, Rect};
use planner::{Interpolation, InterpolationOperator, OutsideHull, SamplingPlan};
use serde_json::json;

use crate::cli::BenchArgs;
use btfeval::compare;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};

const SCIPY_SCRIPT: &str = include_str!("../../tests/reference/bench_scipy.py");

pub fn run(args: BenchArgs) -> Result<()> {
    if args.end_to_end {
        return super::bench_end_to_end::run(&args);
    }
    let (truth, source) = match &args.input {
        Some(p) => (
            FullBtf::load(&BtfArchive::open(p, None)?, DEFAULT_MEMORY_LIMIT)?,
            p.display().to_string(),
        ),
        None => {
            let s = args.material.spec().synthesise()?;
            (
                FullBtf::from_synth(&s)?,
                format!("synthetic {}px seed {}", s.size(), args.material.seed),
            )
        }
    };
    let n = truth.layout.len();
    let plan = match args.strategy.as_str() {
        "uniform" => SamplingPlan::uniform(&truth.layout, args.samples),
        "basis" => planner::basis::design::plan_for_basis(
            &truth.layout,
            &*btfeval::basis::load(args.basis.as_deref(), &truth.layout)?,
            64,
            args.samples,
        )?,
        s => bail!("--strategy {s:?}: choose uniform or basis"),
    };
    let pairs = plan.pair_tuples();
    let rect = Rect::full(truth.width, truth.height);
    let samples = truth.tile_samples(&pairs, rect);
    // The basis fit (basis reconstructions only), chosen as `reconstruct` does.
    let needs_basis = args
        .interpolations
        .split(',')
        .any(|n| n.trim().parse::<Interpolation>().is_ok_and(|i| i.needs_basis()));
    let fit = if needs_basis {
        Some(btfeval::simulate::basis_fit_from_truth(
            &truth,
            &plan,
            args.basis.as_deref(),
            (args.basis_rank, None),
        )?)
    } else {
        None
    };
    let px = rect.pixels();
    println!(
        "bench: {source}, {}×{} px, {} of {} pairs ({} plan), rayon threads {}",
        truth.width,
        truth.height,
        pairs.len(),
        n * n,
        args.strategy,
        rayon::current_num_threads()
    );

    let mut rows = Vec::new();
    let mut global_out: Option<Vec<f32>> = None;
    for name in args.interpolations.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let interp: Interpolation = name.parse()?;
        let mut build_s = f64::INFINITY;
        let mut op = None;
        for _ in 0..3 {
            let t = Instant::now();
            let o = if interp.needs_basis() {
                plan.compile_operator_with_basis(
                    &truth.layout,
                    interp,
                    OutsideHull::Error,
                    planner::ValueClamp::Local,
                    fit.as_ref(),
                )?
            } else {
                InterpolationOperator::for_hu_grid(n, n, &pairs, interp, OutsideHull::Error)?
            };
            build_s = build_s.min(t.elapsed().as_secs_f64());
            op = Some(o);
        }
        let op = op.expect("built");
        let mut out = vec![0.0f32; px * n * n * 3];
        let (mut runs, t) = (0usize, Instant::now());
        while runs == 0 || t.elapsed().as_secs_f64() < args.min_seconds {
            op.apply_tile(&samples.data, 3, &mut out)?;
            runs += 1;
        }
        let secs = t.elapsed().as_secs_f64() / runs as f64;
        let mut rec = FullBtf::zeros(truth.layout.clone(), truth.width, truth.height, DEFAULT_MEMORY_LIMIT)?;
        rec.scatter_tile(rect, &out);
        let err = compare(&truth, &rec, &pairs)?;
        if interp == Interpolation::Cubic(planner::GradientEstimator::Global) {
            global_out = Some(out.clone());
        }
        rows.push(json!({
            "interpolation": interp.to_string(),
            "operator_build_s": build_s,
            "operator_nnz": op.nnz(),
            "basis_rank": op.basis_rank(),
            "pixels_per_s": px as f64 / secs,
            "rmse": err.rmse,
            "rmse_unmeasured": err.rmse_unmeasured,
            "psnr_db": err.psnr_db,
        }));
    }

    let scipy = if args.no_scipy {
        None
    } else {
        match scipy_reference(&args, &truth, &pairs, &samples.data, global_out.as_deref()) {
            Ok(s) => Some(s),
            Err(e) => {
                println!("scipy reference skipped: {e:#}");
                None
            }
        }
    };

    println!(
        "{:<14} {:>10} {:>9} {:>12} {:>10} {:>10} {:>9}",
        "interpolation", "build ms", "nnz", "pixels/s", "× scipy", "RMSE", "PSNR dB"
    );
    let scipy_rate = scipy.as_ref().and_then(|s| s["pixels_per_s"].as_f64());
    for r in &rows {
        let rate = r["pixels_per_s"].as_f64().unwrap_or(0.0);
        println!(
            "{:<14} {:>10.2} {:>9} {:>12.0} {:>10} {:>10.5} {:>9.2}",
            r["interpolation"].as_str().unwrap_or(""),
            r["operator_build_s"].as_f64().unwrap_or(0.0) * 1e3,
            r["operator_nnz"],
            rate,
            scipy_rate
                .map(|s| format!("{:.0}", rate / s))
                .unwrap_or_else(|| "-".into()),
            r["rmse"].as_f64().unwrap_or(f64::NAN),
            r["psnr_db"].as_f64().unwrap_or(f64::NAN)
        );
    }
    if let Some(s) = &scipy {
        // Our values on scipy's pixels exist only when cubic-global (the same
        // estimator) was among the interpolations measured.
        let against = match (s["ours_global_rmse_subset"].as_f64(), s["max_abs_vs_global"].as_f64()) {
            (Some(ours), Some(diff)) => format!(" vs ours {ours:.5}; max |scipy − cubic-global| {diff:.2e}"),
            _ => "; add cubic-global to --interpolations to compare values".to_string(),
        };
        println!(
            "{:<14} {:>10.2} {:>9} {:>12.1} {:>10} {:>10} {:>9}   (scipy {}, {} px; RMSE on them {:.5}{against})",
            "scipy-ct",
            s["triangulate_s"].as_f64().unwrap_or(0.0) * 1e3,
            "-",
            s["pixels_per_s"].as_f64().unwrap_or(0.0),
            "1",
            "-",
            "-",
            s["scipy"].as_str().unwrap_or("?"),
            s["pixels"],
            s["rmse_subset"].as_f64().unwrap_or(f64::NAN),
        );
    }
    if args.json {
        println!(
            "{}",
            json!({"source": source, "width": truth.width, "height": truth.height, "samples": pairs.len(),
                   "threads": rayon::current_num_threads(), "results": rows, "scipy": scipy})
        );
    }
    Ok(())
}

fn find_python(args: &BenchArgs) -> Result<PathBuf> {
    if let Some(p) = &args.python {
        return Ok(p.clone());
    }
    for c in [
        PathBuf::from(".venv/bin/python"),
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.venv/bin/python")),
    ] {
        if c.exists() {
            return Ok(c);
        }
    }
    bail!("no Python with scipy found (give --python, or run ./tests/run.sh once to create .venv)")
}

fn write_f64(path: &std::path::Path, v: impl Iterator<Item = f64>) -> Result<()> {
    let bytes: Vec<u8> = v.flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Runs scipy on the first `scipy_pixels` pixels and measures its rate and error.
fn scipy_reference(
    args: &BenchArgs,
    truth: &FullBtf,
    pairs: &[(usize, usize)],
    samples: &[f32],
    ours_global: Option<&[f32]>,
) -> Result<serde_json::Value> {
    let python = find_python(args)?;
    let n = truth.layout.len();
    let ns = pairs.len();
    let p = args.scipy_pixels.clamp(1, truth.pixels());
    let k = p * 3;
    let dir = tempdir()?;
    let file = |s: &str| dir.join(s);
    write_f64(&file("points"), pairs.iter().flat_map(|&(l, v)| [v as f64, l as f64]))?;
    // values: n_samples × (pixel, channel)
    write_f64(
        &file("values"),
        (0..ns).flat_map(|s| (0..p).flat_map(move |px| (0..3).map(move |c| samples[(px * ns + s) * 3 + c] as f64))),
    )?;
    write_f64(
        &file("queries"),
        (0..n * n).flat_map(|t| [(t % n) as f64, (t / n) as f64]),
    )?;
    let meta = json!({"n_samples": ns, "k": k, "n_queries": n * n, "points": file("points"), "values": file("values"),
                      "queries": file("queries"), "output": file("output"), "repeats": 2});
    std::fs::write(file("meta.json"), meta.to_string())?;
    std::fs::write(file("bench_scipy.py"), SCIPY_SCRIPT)?;
    let out = Command::new(&python)
        .arg(file("bench_scipy.py"))
        .arg(file("meta.json"))
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    if !out.status.success() {
        bail!("{} failed: {}", python.display(), String::from_utf8_lossy(&out.stderr));
    }
    let mut res: serde_json::Value = serde_json::from_slice(&out.stdout).context("scipy output")?;
    let bytes = std::fs::read(file("output"))?;
    let vals: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
        .collect();
    anyhow::ensure!(
        vals.len() == n * n * k,
        "scipy wrote {} values, expected {}",
        vals.len(),
        n * n * k
    );
    // vals: target × (pixel, channel); truth: pair-major.
    let (mut se, mut se_ours, mut max_diff, mut cnt) = (0.0, 0.0, 0.0f64, 0usize);
    for t in 0..n * n {
        let tr = truth.pair_slice(t / n, t % n);
        for px in 0..p {
            for c in 0..3 {
                let s = vals[t * k + px * 3 + c];
                let truth_v = tr[px * 3 + c] as f64;
                se += (s - truth_v).powi(2);
                if let Some(g) = ours_global {
                    let o = g[(px * n * n + t) * 3 + c] as f64;
                    se_ours += (o - truth_v).powi(2);
                    max_diff = max_diff.max((o - s).abs());
                }
                cnt += 1;
            }
        }
    }
    let secs = res["interpolate_s"].as_f64().unwrap_or(f64::NAN);
    res["pixels"] = json!(p);
    res["pixels_per_s"] = json!(p as f64 / secs);
    res["rmse_subset"] = json!((se / cnt as f64).sqrt());
    if ours_global.is_some() {
        res["ours_global_rmse_subset"] = json!((se_ours / cnt as f64).sqrt());
        res["max_abs_vs_global"] = json!(max_diff);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(res)
}

fn tempdir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("btf-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}
