//! Simulated measurement (SPEC §9): the truth (an archive or the synthetic
//! material), plans made from it as a rig would (slices cut out of it,
//! adaptive rounds measured from it), and reconstructions scored against
//! it: renders, the mean ABRDF, and the scene-free per-pixel error beside
//! the error estimated from the planned images alone.

use anyhow::{bail, Result};
use btfio::{BtfArchive, FullBtf, ImageFormat, PairImages, DEFAULT_MEMORY_LIMIT};
use planner::{
    plan_for_scene, AdaptivePlan, Interpolation, Method, PlannerConfig, SamplingPlan, SceneWeights, SliceSet,
};
use serde_json::json;

use crate::material::MaterialSpec;
use crate::metrics::{compare_images, ImageMetrics, Rgb8Image};
use crate::render::{exposure_for, render, to_srgb8, BtfLookup, DirectionInterpolator, Rendering};

/// How a simulation plans.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SimStrategy {
    /// The material-based planner (hybrid).
    Hybrid,
    /// The paper's method as published.
    Paper,
    /// The hybrid's analysis measured in rounds (every round measured from the input).
    Adaptive,
    /// A regular lattice plus the border.
    Uniform,
    /// A regular lattice over the pairs the scene uses, plus the border (knows the
    /// scene, not the material).
    UniformScene,
    /// Seeded random pairs plus the border.
    Random,
    /// For the learned basis (--basis): pivoted-QR pairs, then a lattice fill.
    Basis,
    /// Every pair.
    All,
}

/// The mean of each metric over `ms` as JSON (PSNR from the mean MSE, null
/// when that is 0).
pub fn mean_metrics(ms: &[ImageMetrics]) -> serde_json::Value {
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

/// A mean ABRDF (`n × n × 3` linear RGB, HU order) as an 8-bit sRGB image
/// at `exposure`.
pub fn abrdf_image(mean: &[f64], n: usize, exposure: f64) -> Rgb8Image {
    let r = Rendering {
        size: n,
        data: mean.to_vec(),
    };
    to_srgb8(&r, exposure)
}

/// The plan's pairs on the `n × n` HU image: measured pairs white, mandatory
/// ones red, the rest dark.
pub fn pattern_image(plan: &SamplingPlan, n: usize) -> Rgb8Image {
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
    /// Exposure of every render, reference and scored alike (1 for 8-bit input).
    pub exposure: f64,
    abrdf_exposure: f64,
    n: usize,
    /// The four reference renders, 8-bit sRGB, one per light.
    pub renders: Vec<Rgb8Image>,
    /// The reference mean ABRDF, 8-bit sRGB.
    pub abrdf8: Rgb8Image,
}

/// A reconstruction scored against a [`Reference`].
pub struct Scored {
    /// Metrics of each of the four renders against the reference's.
    pub renders: Vec<ImageMetrics>,
    /// The four renders of the reconstruction, 8-bit sRGB.
    pub renders8: Vec<Rgb8Image>,
    /// Metrics of the mean ABRDF image against the reference's.
    pub abrdf: ImageMetrics,
    /// The reconstruction's mean ABRDF, 8-bit sRGB.
    pub abrdf8: Rgb8Image,
}

impl Scored {
    /// Mean over the four lights.
    pub fn render_mean(&self) -> serde_json::Value {
        mean_metrics(&self.renders)
    }
}

impl Reference {
    /// Renders `truth` under the four lights at `render_size` px (clamped to
    /// 8..4096) and images its mean ABRDF, each at its exposure (1 for 8-bit input).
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

    /// Renders and scores a reconstruction against the reference.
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
) -> Result<(
    crate::difference::BtfDifference,
    Option<planner::estimate::ErrorEstimate>,
)> {
    let whole = crate::difference::compare(truth, rec, &plan.pair_tuples())?;
    let rect = crate::estimate::estimate_rect(truth.width, truth.height);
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
    let rect = crate::estimate::estimate_rect(truth.width, truth.height);
    let samples = truth.tile_samples(&plan.pair_tuples(), rect);
    crate::basis::choose_with(basis, &truth.layout, plan, &samples.data, rect.pixels(), overrides)
}

/// The full BTF to evaluate against: an archive, or the synthetic material.
/// Returns it, whether it is 8-bit (JPEG), and a name for reports.
pub fn load_truth(input: Option<&std::path::Path>, material: &MaterialSpec) -> Result<(FullBtf, bool, String)> {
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
            let s = material.synthesise()?;
            (
                FullBtf::from_synth(&s)?,
                false,
                format!("synthetic {}px seed {}", s.size(), material.seed),
            )
        }
    })
}

/// The plan a strategy makes for a full BTF (simulated measurement: the
/// planners cut their slices out of it), or for an archive holding every
/// pair (as `btf plan --input`: only the images planning needs are read). `samples`: the plan's size (the
/// planner's choice when `None`; 1500 for the lattices and random).
pub fn plan_by_strategy(
    truth: &impl PairImages,
    strategy: SimStrategy,
    samples: Option<usize>,
    interpolation: Interpolation,
    random_seed: u64,
    scene: Option<&SceneWeights>,
) -> Result<SamplingPlan> {
    let layout = truth.layout();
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
                &btfio::slices::cut_slices(truth)?,
                planner::basis::design::DEFAULT_PRIOR_SHARE,
            )?
        }
        SimStrategy::Hybrid => plan_from_truth(truth, Method::Hybrid, samples, interpolation, scene)?,
        SimStrategy::Paper => plan_from_truth(truth, Method::Paper, samples, interpolation, None)?,
        SimStrategy::Adaptive => plan_from_truth(truth, Method::Adaptive, samples, interpolation, None)?,
    })
}

/// A plan for a full BTF by the planner (simulated measurement: the
/// slices are cut out of it), as `demo` and `simulate` make them.
pub fn plan_from_truth(
    truth: &impl PairImages,
    method: Method,
    target_samples: Option<usize>,
    interpolation: Interpolation,
    scene: Option<&SceneWeights>,
) -> Result<SamplingPlan> {
    let slices = btfio::slices::cut_slices(truth)?;
    let cfg = PlannerConfig {
        method,
        target_samples,
        interpolation,
        ..PlannerConfig::default()
    };
    if method == Method::Adaptive {
        if let Some(s) = scene {
            bail!(
                "the adaptive planner plans for every pair alike; it cannot plan for scene {:?}",
                s.name
            );
        }
        return Ok(adaptive_from_truth(&slices, truth, &cfg)?.plan);
    }
    let cfg = match scene {
        None => btfio::measured::planner_config(&cfg, truth.layout(), &slices)?,
        Some(_) => cfg,
    };
    Ok(plan_for_scene(&slices, truth.layout(), &cfg, scene)?.0)
}

/// An adaptive plan with every round measured from a full BTF (simulated
/// measurement: the mean luminance of each planned pair).
pub fn adaptive_from_truth(slices: &SliceSet, truth: &impl PairImages, cfg: &PlannerConfig) -> Result<AdaptivePlan> {
    // The same function a rig's images go through (btfio::measured), so a
    // simulated plan and a rig's plan of the same images agree bit for bit.
    Ok(btfio::measured::plan_adaptive_measured(
        slices,
        truth.layout(),
        cfg,
        Some(truth),
    )?)
}
