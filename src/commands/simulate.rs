//! `btf simulate`: the simulated measurement of SPEC §9, end to end, with
//! errors of renderings and of the mean ABRDF, and timings.

use std::time::Instant;

use anyhow::{Context, Result};
use btfeval::render::{difference_map, LIGHTS};
use btfeval::simulate::{
    basis_fit_from_truth, load_truth, mean_metrics, pattern_image, plan_by_strategy, whole_btf_and_estimate, Reference,
};
use clap::ValueEnum;
use serde_json::json;

use crate::cli::SimulateArgs;

pub fn run(args: SimulateArgs) -> Result<()> {
    let auto = args.interp.interpolation == "auto";
    let mut opts = if auto {
        args.interp.options_for(planner::Interpolation::CUBIC)?
    } else {
        args.interp.options()?
    };
    let (truth, eight_bit, source) = load_truth(args.input.as_deref(), &args.material.spec())?;
    let layout = truth.layout.clone();
    let n = layout.len();
    let scene = btfeval::scene::resolve(&args.scene.scene, &layout)?;
    let t = Instant::now();
    let plan = match (&args.plan, args.strategy) {
        (Some(p), _) => {
            let plan = super::reconstruct::read_plan(p)?;
            btfeval::reconstruct::plan_pairs_for(&plan, &layout)?;
            plan
        }
        (None, strategy) => plan_by_strategy(
            &truth,
            strategy,
            args.samples,
            opts.interpolation,
            args.random_seed,
            scene.as_ref(),
        )?,
    };
    let plan_s = t.elapsed().as_secs_f64();
    if auto {
        // As `reconstruct --interpolation auto`: chosen by the errors estimated from the planned images.
        let crop = btfeval::estimate::PlannedCrop::from_source(&truth, &plan)?;
        let choice = args.interp.apply_auto(&crop, &layout, &plan, &mut opts)?;
        say(args.json, &choice.summary());
    } else if opts.interpolation.needs_basis() {
        // The fit from the planned images alone, as `reconstruct` chooses it.
        opts.basis = Some(basis_fit_from_truth(
            &truth,
            &plan,
            args.interp.basis.as_deref(),
            (args.interp.basis_rank, args.interp.basis_ridge),
        )?);
        say(args.json, &btfeval::basis::describe(opts.basis.as_ref().expect("set")));
    }
    let t = Instant::now();
    let rec = btfeval::evaluate::reconstruct_from_truth(&truth, &plan, &opts)?;
    let reconstruct_s = t.elapsed().as_secs_f64();

    // The scene-free figures beside the renders: every pixel and pair, and
    // the error estimated from the planned images alone (how far a lab
    // without the truth may trust it).
    let (whole, estimate) =
        whole_btf_and_estimate(&truth, &rec, &plan, opts.interpolation, opts.clamp, opts.basis.as_ref())?;
    let estimated = estimate.as_ref().map(|e| e.estimated_rmse);
    let reference = Reference::new(&truth, eight_bit, args.render_size)?;
    let scored = reference.score(&rec)?;
    let (exposure, render_metrics, abrdf) = (reference.exposure, &scored.renders, &scored.abrdf);
    let (ref8, rec8, a_ref, a_rec) = (&reference.renders, &scored.renders8, &reference.abrdf8, &scored.abrdf8);

    let result = json!({
        "source": source,
        "strategy": if args.plan.is_some() { "file".to_string() } else { args.strategy.to_possible_value().map_or_else(String::new, |v| v.get_name().to_string()) },
        "scene": scene.as_ref().map(|s| s.name.clone()),
        "samples": plan.pairs.len(),
        "pairs": n * n,
        "interpolation": opts.interpolation.to_string(),
        "render": mean_metrics(render_metrics),
        "render_per_light": LIGHTS.iter().zip(render_metrics).map(|(l, m)| json!({"light": l, "metrics": m})).collect::<Vec<_>>(),
        "mean_abrdf": {"mse": abrdf.mse, "psnr": abrdf.psnr, "ssim": abrdf.ssim},
        "btf": {
            "rmse": whole.rmse,
            "rmse_unmeasured": whole.rmse_unmeasured,
            "relative_rmse": whole.relative_rmse,
            "psnr_db": whole.psnr_db,
            "estimated_rmse_unmeasured": estimated,
            "estimate_over_true": estimated.filter(|_| whole.rmse_unmeasured > 0.0).map(|e| e / whole.rmse_unmeasured),
        },
        "exposure": exposure,
        "timing": {"plan_s": plan_s, "reconstruct_s": reconstruct_s, "pixels_per_s": truth.pixels() as f64 / reconstruct_s.max(1e-9)},
    });
    if let Some(dir) = &args.report {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        pattern_image(&plan, n).write_png(&dir.join("sampling-pattern.png"))?;
        a_ref.write_png(&dir.join("mean-abrdf-original.png"))?;
        a_rec.write_png(&dir.join("mean-abrdf-reconstructed.png"))?;
        difference_map(a_ref, a_rec).write_png(&dir.join("mean-abrdf-difference-x10.png"))?;
        for (i, name) in LIGHTS.iter().enumerate() {
            ref8[i].write_png(&dir.join(format!("render-{name}-original.png")))?;
            rec8[i].write_png(&dir.join(format!("render-{name}-reconstructed.png")))?;
            difference_map(&ref8[i], &rec8[i]).write_png(&dir.join(format!("render-{name}-difference-x10.png")))?;
        }
        std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&result)?)?;
        std::fs::write(dir.join("plan.json"), plan.to_json())?;
        write_figures(dir, &result, &truth, &rec, ref8, rec8, render_metrics)?;
    }
    let r = &result["render"];
    say(args.json, &format!(
        "simulate ({}, {}): {} of {} pairs; renders: MSE {:.3}, PSNR {}, ΔE76 {:.3}, ΔE2000 {:.3}, SSIM {:.4}; mean ABRDF PSNR {}, SSIM {:.4}; plan {:.2} s, reconstruction {:.2} s",
        result["strategy"].as_str().unwrap_or(""),
        opts.interpolation,
        plan.pairs.len(),
        n * n,
        r["mse"].as_f64().unwrap_or(0.0),
        r["psnr"].as_f64().map(|p| format!("{p:.2} dB")).unwrap_or_else(|| "∞".into()),
        r["delta_e76"].as_f64().unwrap_or(0.0),
        r["delta_e2000"].as_f64().unwrap_or(0.0),
        r["ssim"].as_f64().unwrap_or(0.0),
        abrdf.psnr.map(|p| format!("{p:.2} dB")).unwrap_or_else(|| "∞".into()),
        abrdf.ssim,
        plan_s,
        reconstruct_s
    ));
    say(
        args.json,
        &format!(
            "whole BTF (every pixel and pair): RMSE {:.5}, unmeasured pairs {:.5} ({}), PSNR {:.2} dB",
            whole.rmse,
            whole.rmse_unmeasured,
            match (estimated, result["btf"]["estimate_over_true"].as_f64()) {
                (Some(e), Some(r)) => format!("estimated from the planned images {e:.5}, {r:.2}× the truth"),
                _ => "no estimate for this plan".into(),
            },
            whole.psnr_db
        ),
    );
    if args.json {
        println!("{result}");
    }
    Ok(())
}

/// A summary line: on stdout, or on stderr when stdout is for `--json`
/// (so the JSON is all that stdout holds).
fn say(json: bool, line: &str) {
    if json {
        eprintln!("{line}");
    } else {
        println!("{line}");
    }
}

/// `--report`'s figures and its Markdown page: the render sheet (truth,
/// reconstruction, difference per light), per-pixel CIEDE2000 maps of the
/// renders and the scene-free map of the mean-ABRDF error per pair, each
/// with a colour bar, and `report.md` linking them with the numbers.
fn write_figures(
    dir: &std::path::Path,
    result: &serde_json::Value,
    truth: &btfio::FullBtf,
    rec: &btfio::FullBtf,
    ref8: &[btfeval::metrics::Rgb8Image],
    rec8: &[btfeval::metrics::Rgb8Image],
    metrics: &[btfeval::metrics::ImageMetrics],
) -> Result<()> {
    use crate::figures::{error_maps, image_sheet, Field};
    use btfeval::metrics::color::{delta_e2000, srgb8_to_lab};
    let psnr = |p: Option<f64>| p.map_or("∞".to_string(), |p| format!("{p:.2} dB"));
    let diffs: Vec<_> = ref8.iter().zip(rec8).map(|(a, b)| difference_map(a, b)).collect();
    let rows: Vec<(String, Vec<&btfeval::metrics::Rgb8Image>)> = LIGHTS
        .iter()
        .enumerate()
        .map(|(i, l)| {
            (
                format!(
                    "light {l}: PSNR {}, ΔE2000 {:.3}, SSIM {:.4}",
                    psnr(metrics[i].psnr),
                    metrics[i].delta_e2000,
                    metrics[i].ssim
                ),
                vec![&ref8[i], &rec8[i], &diffs[i]],
            )
        })
        .collect();
    image_sheet(
        &dir.join("render-sheet.png"),
        "sphere renders: truth, reconstruction, difference",
        &["truth", "reconstruction", "|difference| × 10"],
        &rows,
    )?;
    let de: Vec<Vec<f64>> = ref8
        .iter()
        .zip(rec8)
        .map(|(a, b)| {
            a.data
                .chunks_exact(3)
                .zip(b.data.chunks_exact(3))
                .map(|(p, q)| delta_e2000(srgb8_to_lab([p[0], p[1], p[2]]), srgb8_to_lab([q[0], q[1], q[2]])))
                .collect()
        })
        .collect();
    let fields: Vec<Field<'_>> = LIGHTS
        .iter()
        .zip(&de)
        .zip(ref8)
        .map(|((l, v), img)| Field {
            title: format!("light {l}"),
            width: img.width,
            height: img.height,
            values: v,
        })
        .collect();
    error_maps(
        &dir.join("render-error-maps.png"),
        "per-pixel CIEDE2000 ΔE of the renders (scene figure)",
        &fields,
        "ΔE2000",
        ("x (render pixel)", "y (render pixel)"),
    )?;
    // Scene-free: the mean ABRDF's error at every (light, view) pair.
    let n = truth.layout.len();
    let (mt, mr) = (truth.mean_abrdf(), rec.mean_abrdf());
    let per_pair: Vec<f64> = mt
        .chunks_exact(3)
        .zip(mr.chunks_exact(3))
        .map(|(a, b)| ((0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>() / 3.0).sqrt())
        .collect();
    error_maps(
        &dir.join("abrdf-error-map.png"),
        "mean-ABRDF error per direction pair (scene-free)",
        &[Field {
            title: format!("{n} × {n} pairs"),
            width: n,
            height: n,
            values: &per_pair,
        }],
        "RMS (linear)",
        ("view direction index", "light direction index"),
    )?;
    let figs = crate::figures::font_available();
    let r = &result["render"];
    let b = &result["btf"];
    let num = |v: &serde_json::Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.5}"));
    let md = format!(
        "# Simulated measurement: {source}\n\n\
         Strategy `{strategy}`, scene {scene}, {samples} of {pairs} pairs measured, reconstructed with `{interp}`.\n\n\
         ## Scene-free (the whole BTF, every pixel and pair)\n\n\
         | RMSE | unmeasured-pair RMSE | estimated (planned images only) | estimate / truth | PSNR |\n|---|---|---|---|---|\n\
         | {rmse} | {rmse_u} | {est} | {ratio} | {bpsnr} |\n\n\
         {abrdf_fig}\
         ## Scene (sphere renders under four lights)\n\n\
         | MSE | PSNR | ΔE76 | ΔE2000 | SSIM |\n|---|---|---|---|---|\n\
         | {mse} | {rpsnr} | {e76} | {e00} | {ssim} |\n\n\
         {render_figs}\
         Also here: `sampling-pattern.png` (measured pairs, light rows × view columns), the mean ABRDF images \
         (`mean-abrdf-*.png`), each render and difference as its own PNG, `report.json` and `plan.json`.\n",
        abrdf_fig = if figs { "![mean-ABRDF error per pair](abrdf-error-map.png)\n\n" } else { "" },
        render_figs = if figs {
            "![renders](render-sheet.png)\n\n![per-pixel ΔE2000](render-error-maps.png)\n\n"
        } else {
            "(No figures: no TrueType font was found for their text; set BTF_FONT=<file.ttf>.)\n\n"
        },
        source = result["source"].as_str().unwrap_or(""),
        strategy = result["strategy"].as_str().unwrap_or(""),
        scene = result["scene"].as_str().map_or("none".to_string(), |s| format!("{s:?}")),
        samples = result["samples"],
        pairs = result["pairs"],
        interp = result["interpolation"].as_str().unwrap_or(""),
        rmse = num(&b["rmse"]),
        rmse_u = num(&b["rmse_unmeasured"]),
        est = num(&b["estimated_rmse_unmeasured"]),
        ratio = b["estimate_over_true"].as_f64().map_or("–".into(), |x| format!("{x:.2}×")),
        bpsnr = b["psnr_db"].as_f64().map_or("∞".into(), |x| format!("{x:.2} dB")),
        mse = r["mse"].as_f64().map_or("–".into(), |x| format!("{x:.3}")),
        rpsnr = psnr(r["psnr"].as_f64()),
        e76 = r["delta_e76"].as_f64().map_or("–".into(), |x| format!("{x:.3}")),
        e00 = r["delta_e2000"].as_f64().map_or("–".into(), |x| format!("{x:.3}")),
        ssim = r["ssim"].as_f64().map_or("–".into(), |x| format!("{x:.4}")),
    );
    std::fs::write(dir.join("report.md"), md)
        .with_context(|| format!("writing {}", dir.join("report.md").display()))?;
    Ok(())
}
