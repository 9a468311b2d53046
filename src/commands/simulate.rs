//! `btf simulate`: the simulated measurement of SPEC §9, end to end, with
//! errors of renderings and of the mean ABRDF, and timings.

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::{BtfArchive, ImageFormat};
use clap::ValueEnum;
use planner::{Interpolation, Method, SamplingPlan, SceneWeights};
use serde_json::json;

use crate::cli::{SimStrategy, SimulateArgs};
use crate::full_btf::{FullBtf, DEFAULT_MEMORY_LIMIT};
use crate::metrics::{compare_images, ImageMetrics, Rgb8Image};
use crate::render::{
    difference_map, exposure_for, render, to_srgb8, BtfLookup, DirectionInterpolator, Rendering, LIGHTS,
};

fn mean_metrics(ms: &[ImageMetrics]) -> serde_json::Value {
    let k = ms.len() as f64;
    let mse = ms.iter().map(|m| m.mse).sum::<f64>() / k;
    json!({
        "mse": mse,
        "psnr": if mse > 0.0 { Some(10.0 * (255.0f64 * 255.0 / mse).log10()) } else { None },
        "delta_e76": ms.iter().map(|m| m.delta_e76).sum::<f64>() / k,
        "delta_e2000": ms.iter().map(|m| m.delta_e2000).sum::<f64>() / k,
        "ssim": ms.iter().map(|m| m.ssim).sum::<f64>() / k,
    })
}

fn abrdf_image(mean: &[f64], n: usize, exposure: f64) -> Rgb8Image {
    let r = Rendering {
        size: n,
        data: mean.to_vec(),
    };
    to_srgb8(&r, exposure)
}

fn pattern_image(plan: &SamplingPlan, n: usize) -> Rgb8Image {
    let mut data = vec![20u8; n * n * 3];
    for p in &plan.pairs {
        let i = (p[0] * n + p[1]) * 3;
        data[i..i + 3].copy_from_slice(&[255, 255, 255]);
    }
    for p in &plan.mandatory {
        let i = (p[0] * n + p[1]) * 3;
        data[i..i + 3].copy_from_slice(&[255, 80, 80]);
    }
    Rgb8Image {
        width: n,
        height: n,
        data,
    }
}

/// The reference side of an evaluation, computed once per material: the
/// four renders and the mean ABRDF image, at the material's exposure.
pub struct Reference {
    dirs: DirectionInterpolator,
    size: usize,
    pub exposure: f64,
    abrdf_exposure: f64,
    n: usize,
    pub renders: Vec<Rgb8Image>,
    pub abrdf8: Rgb8Image,
}

/// A reconstruction scored against a [`Reference`].
pub struct Scored {
    pub renders: Vec<ImageMetrics>,
    pub renders8: Vec<Rgb8Image>,
    pub abrdf: ImageMetrics,
    pub abrdf8: Rgb8Image,
}

impl Scored {
    /// Mean over the four lights.
    pub fn render_mean(&self) -> serde_json::Value {
        mean_metrics(&self.renders)
    }
}

impl Reference {
    pub fn new(truth: &FullBtf, eight_bit: bool, render_size: usize) -> Result<Self> {
        let dirs = DirectionInterpolator::new(&truth.layout)?;
        let size = render_size.clamp(8, 4096);
        let mut lt: &FullBtf = truth;
        let ref_renders: Vec<Rendering> = (0..4)
            .map(|i| render(&mut lt as &mut dyn BtfLookup, &dirs, size, i))
            .collect();
        // 8-bit input: its own encoding (exposure 1); HDR: 99.5th percentile of the reference renders → 0.92.
        let exposure = if eight_bit { 1.0 } else { exposure_for(&ref_renders) };
        let n = truth.layout.len();
        let m_ref = truth.mean_abrdf();
        let abrdf_exposure = if eight_bit {
            1.0
        } else {
            exposure_for(&[Rendering {
                size: n,
                data: m_ref.clone(),
            }])
        };
        Ok(Self {
            renders: ref_renders.iter().map(|r| to_srgb8(r, exposure)).collect(),
            abrdf8: abrdf_image(&m_ref, n, abrdf_exposure),
            dirs,
            size,
            exposure,
            abrdf_exposure,
            n,
        })
    }

    pub fn score(&self, rec: &FullBtf) -> Result<Scored> {
        let mut lr: &FullBtf = rec;
        let renders8: Vec<Rgb8Image> = (0..4)
            .map(|i| {
                to_srgb8(
                    &render(&mut lr as &mut dyn BtfLookup, &self.dirs, self.size, i),
                    self.exposure,
                )
            })
            .collect();
        let renders = self
            .renders
            .iter()
            .zip(&renders8)
            .map(|(a, b)| compare_images(a, b))
            .collect::<Result<_>>()?;
        let abrdf8 = abrdf_image(&rec.mean_abrdf(), self.n, self.abrdf_exposure);
        Ok(Scored {
            renders,
            abrdf: compare_images(&self.abrdf8, &abrdf8)?,
            renders8,
            abrdf8,
        })
    }
}

/// The scene-free figures of a reconstruction (every pixel and pair
/// against the truth) and the error estimated from the planned images
/// alone, as a lab without the truth would get it (`None` for a plan the
/// estimate cannot judge: every pair measured, or too few to hold out).
pub fn whole_btf_and_estimate(
    truth: &FullBtf,
    rec: &FullBtf,
    plan: &SamplingPlan,
    interpolation: Interpolation,
    clamp: planner::ValueClamp,
    fit: Option<&planner::basis::BasisFit>,
) -> Result<(crate::full_btf::BtfError, Option<planner::estimate::ErrorEstimate>)> {
    let whole = crate::full_btf::compare(truth, rec, &plan.pair_tuples())?;
    let rect = super::estimate::estimate_rect(truth.width, truth.height);
    let samples = truth.tile_samples(&plan.pair_tuples(), rect);
    let estimate = planner::estimate::estimate_error_with_basis(
        &truth.layout,
        plan,
        &samples.data,
        rect.pixels(),
        interpolation,
        clamp,
        planner::estimate::EstimateConfig::default(),
        fit,
    )
    .ok();
    Ok((whole, estimate))
}

/// The basis fit for a plan, chosen from the planned images of the truth
/// over the estimate's pixels (what a lab's measurement would give).
pub fn basis_fit_from_truth(
    truth: &FullBtf,
    plan: &SamplingPlan,
    basis: Option<&std::path::Path>,
    overrides: (Option<usize>, Option<f64>),
) -> Result<planner::basis::BasisFit> {
    let basis = crate::basis::load(basis, &truth.layout)?;
    let rect = super::estimate::estimate_rect(truth.width, truth.height);
    let samples = truth.tile_samples(&plan.pair_tuples(), rect);
    crate::basis::choose_with(basis, &truth.layout, plan, &samples.data, rect.pixels(), overrides)
}

/// The full BTF to evaluate against: an archive, or the synthetic material.
/// Returns it, whether it is 8-bit (JPEG), and a name for reports.
pub fn load_truth(
    input: Option<&std::path::Path>,
    material: &crate::cli::MaterialArgs,
) -> Result<(FullBtf, bool, String)> {
    Ok(match input {
        Some(p) => {
            let a = BtfArchive::open(p, None)?;
            (
                FullBtf::load(&a, DEFAULT_MEMORY_LIMIT)?,
                a.format() == ImageFormat::Jpeg,
                p.display().to_string(),
            )
        }
        None => {
            let s = super::synth::material(material)?;
            (
                FullBtf::from_synth(&s)?,
                false,
                format!("synthetic {}px seed {}", s.size(), material.seed),
            )
        }
    })
}

/// The plan a strategy makes for a full BTF (simulated measurement: the
/// planners cut their slices out of it). `samples`: the plan's size (the
/// planner's choice when `None`; 1500 for the lattices and random).
pub fn plan_by_strategy(
    truth: &FullBtf,
    strategy: SimStrategy,
    samples: Option<usize>,
    interpolation: Interpolation,
    random_seed: u64,
    scene: Option<&SceneWeights>,
) -> Result<SamplingPlan> {
    let layout = &truth.layout;
    let count = samples.unwrap_or(1500);
    Ok(match strategy {
        SimStrategy::Uniform => SamplingPlan::uniform(layout, count),
        SimStrategy::UniformScene => match scene {
            Some(sc) => SamplingPlan::uniform_for_scene(layout, count, sc),
            None => anyhow::bail!("the uniform-scene strategy needs a scene (--scene sphere or a file)"),
        },
        SimStrategy::Random => SamplingPlan::random(layout, count, random_seed),
        SimStrategy::All => SamplingPlan::all_pairs(layout),
        SimStrategy::Basis => {
            // As `plan --strategy basis --input`: the slices' highlights first.
            let basis = crate::basis::builtin(layout)?;
            planner::basis::design::plan_for_basis_from_slices(
                layout,
                &basis,
                64,
                count,
                &super::plan::cut_slices(truth)?,
                planner::basis::design::DEFAULT_PRIOR_SHARE,
            )?
        }
        SimStrategy::Hybrid => super::plan::plan_from_truth(truth, Method::Hybrid, samples, interpolation, scene)?,
        SimStrategy::Paper => super::plan::plan_from_truth(truth, Method::Paper, samples, interpolation, None)?,
        SimStrategy::Adaptive => super::plan::plan_from_truth(truth, Method::Adaptive, samples, interpolation, None)?,
    })
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let mut opts = args.interp.options()?;
    let (truth, eight_bit, source) = load_truth(args.input.as_deref(), &args.material)?;
    let layout = truth.layout.clone();
    let n = layout.len();
    let scene = crate::scene::resolve(&args.scene.scene, &layout)?;
    let t = Instant::now();
    let plan = match (&args.plan, args.strategy) {
        (Some(p), _) => {
            let plan = super::reconstruct::read_plan(p)?;
            crate::reconstruct::plan_pairs_for(&plan, &layout)?;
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
    if opts.interpolation.needs_basis() {
        // The fit from the planned images alone, as `reconstruct` chooses it.
        opts.basis = Some(basis_fit_from_truth(
            &truth,
            &plan,
            args.interp.basis.as_deref(),
            (args.interp.basis_rank, args.interp.basis_ridge),
        )?);
        println!("{}", crate::basis::describe(opts.basis.as_ref().expect("set")));
    }
    let t = Instant::now();
    let rec = crate::evaluate::reconstruct_from_truth(&truth, &plan, &opts)?;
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
    }
    let r = &result["render"];
    println!(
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
    );
    println!(
        "whole BTF (every pixel and pair): RMSE {:.5}, unmeasured pairs {:.5} ({}), PSNR {:.2} dB",
        whole.rmse,
        whole.rmse_unmeasured,
        match (estimated, result["btf"]["estimate_over_true"].as_f64()) {
            (Some(e), Some(r)) => format!("estimated from the planned images {e:.5}, {r:.2}× the truth"),
            _ => "no estimate for this plan".into(),
        },
        whole.psnr_db
    );
    if args.json {
        println!("{result}");
    }
    Ok(())
}
