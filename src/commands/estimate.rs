//! `btf estimate`: the error of a plan's reconstruction from its measured
//! images alone (`planner::estimate`: cross-validation over the measured
//! pairs, range-calibrated), for one interpolation or for each candidate
//! of `auto`.

use std::time::Instant;

use anyhow::{ensure, Context, Result};
use btfio::{BtfArchive, Rect};
use planner::estimate::{estimate_error_with_basis, ErrorEstimate, EstimateConfig};
use planner::{Interpolation, ValueClamp};

use crate::cli::EstimateArgs;

/// The reconstructions `auto` chooses between.
pub const AUTO_CANDIDATES: [Interpolation; 5] = [
    Interpolation::Linear,
    Interpolation::Natural,
    Interpolation::CUBIC,
    Interpolation::Basis,
    Interpolation::BasisResidual,
];

/// The candidates of `auto` for a plan: the interpolations, and the basis
/// reconstructions for plans placed for the material (`--auto-basis
/// material-plans`, the default: strategies basis, hybrid, adaptive and
/// paper, which sample where the slices show highlights). On a sparse
/// plain lattice the basis is fitted from pairs that miss the highlights
/// and mispredicts them while the held-out lattice pairs look fine: at 5 %
/// on the glazed tile it measured 0.115 against linear's 0.093, estimated
/// 0.018 (docs/results/2026-12-16-basis.md).
pub fn auto_candidates(plan: &planner::SamplingPlan, with_basis: crate::cli::AutoBasis) -> Vec<Interpolation> {
    use crate::cli::AutoBasis;
    let offer = match with_basis {
        AutoBasis::MaterialPlans => matches!(
            plan.parameters.get("strategy").and_then(|s| s.as_str()),
            Some("basis" | "hybrid" | "adaptive" | "paper")
        ),
        AutoBasis::Always => true,
        AutoBasis::Never => false,
    };
    AUTO_CANDIDATES
        .iter()
        .copied()
        .filter(|i| offer || !i.needs_basis())
        .collect()
}

/// The pixels an estimate reads: the whole image up to 64×64 px, else a
/// central 64×64 crop (the images are seamless textures: a crop of one
/// period's worth of structure stands for the rest).
pub fn estimate_rect(width: usize, height: usize) -> Rect {
    Rect::centred(width, height, planner::estimate::ESTIMATE_EDGE)
}

/// The planned images over the estimate's pixels ([`estimate_rect`]):
/// what the estimates and the basis fit read, decoded once per command.
pub struct PlannedCrop {
    pub rect: Rect,
    pub samples: btfio::TileSamples,
}

impl PlannedCrop {
    pub fn read(archive: &BtfArchive, plan: &planner::SamplingPlan) -> Result<Self> {
        let pairs = plan.pairs_for(archive.layout())?;
        archive.require_pairs(&pairs)?;
        let (w, h) = archive.image_size();
        let rect = estimate_rect(w, h);
        let samples = archive
            .read_tile(&pairs, rect)
            .with_context(|| format!("reading the {} planned images", pairs.len()))?;
        Ok(Self { rect, samples })
    }

    /// The basis fit for a plan: a basis file or the built-in basis, the
    /// rank and ridge fixed where given, else cross-validated on the crop.
    pub fn fit(
        &self,
        layout: &planner::Layout,
        plan: &planner::SamplingPlan,
        basis: Option<&std::path::Path>,
        overrides: (Option<usize>, Option<f64>),
    ) -> Result<planner::basis::BasisFit> {
        let b = crate::basis::load(basis, layout)?;
        crate::basis::choose_with(b, layout, plan, &self.samples.data, self.rect.pixels(), overrides)
    }

    /// Estimates each of `candidates` (those needing a basis only with
    /// `fit`), in the candidates' order.
    pub fn estimate(
        &self,
        layout: &planner::Layout,
        plan: &planner::SamplingPlan,
        candidates: &[Interpolation],
        clamp: ValueClamp,
        cfg: EstimateConfig,
        fit: Option<&planner::basis::BasisFit>,
    ) -> Result<Vec<ErrorEstimate>> {
        candidates
            .iter()
            .filter(|i| fit.is_some() || !i.needs_basis())
            .map(|&interp| {
                let t = Instant::now();
                let e = estimate_error_with_basis(
                    layout,
                    plan,
                    &self.samples.data,
                    self.rect.pixels(),
                    interp,
                    clamp,
                    cfg,
                    fit,
                )
                .with_context(|| format!("estimating the {interp} reconstruction"))?;
                tracing::info!(
                    "{interp}: estimated RMSE {:.5} in {:.2} s",
                    e.estimated_rmse,
                    t.elapsed().as_secs_f64()
                );
                Ok(e)
            })
            .collect()
    }
}

/// A basis reconstruction is chosen over the best interpolation only when
/// its estimate is at most this share of the interpolation's: the
/// estimates are within 0.67–1.5× of the truth, so a closer call is not a
/// reliable order. On a procedural diffuse material (hybrid plan, 12 %) the
/// basis was estimated 0.965× cubic's and measured 1.15× it.
pub const BASIS_MARGIN: f64 = 0.8;

/// The estimate `auto` takes: the lowest, except that a basis
/// reconstruction must beat the best interpolation by [`BASIS_MARGIN`].
pub fn auto_choice(estimates: &[ErrorEstimate]) -> &ErrorEstimate {
    let is_basis = |e: &ErrorEstimate| e.interpolation.parse::<Interpolation>().is_ok_and(|i| i.needs_basis());
    let min = |basis: bool| {
        estimates
            .iter()
            .filter(|e| is_basis(e) == basis)
            .min_by(|a, b| a.estimated_rmse.total_cmp(&b.estimated_rmse))
    };
    match (min(false), min(true)) {
        (Some(i), Some(b)) => {
            if b.estimated_rmse <= BASIS_MARGIN * i.estimated_rmse {
                b
            } else {
                i
            }
        }
        (Some(e), None) | (None, Some(e)) => e,
        (None, None) => panic!("auto estimates at least one candidate"),
    }
}

pub fn run(args: EstimateArgs) -> Result<()> {
    let t0 = Instant::now();
    ensure!(args.folds >= 2, "--folds must be at least 2");
    ensure!(args.max_pixels >= 1, "--max-pixels must be at least 1");
    let clamp: ValueClamp = args
        .clamp
        .parse()
        .map_err(|_| anyhow::anyhow!("--clamp {:?}: choose local, sample-range or none", args.clamp))?;
    let plan = super::reconstruct::read_plan(&args.plan)?;
    let candidates: Vec<Interpolation> = if args.interpolation == "auto" {
        auto_candidates(&plan, args.auto_basis)
    } else {
        vec![args.interpolation.parse()?]
    };
    let archive = BtfArchive::open(&args.input, None)?;
    let (w, h) = archive.image_size();
    let cfg = EstimateConfig {
        folds: args.folds,
        max_pixels: args.max_pixels,
    };
    let context = || format!("archive {}, plan {}", args.input.display(), args.plan.display());
    let crop = PlannedCrop::read(&archive, &plan).with_context(context)?;
    let fit = if candidates.iter().any(|i| i.needs_basis()) {
        Some(crop.fit(archive.layout(), &plan, args.basis.as_deref(), (None, None))?)
    } else {
        None
    };
    if let Some(f) = &fit {
        eprintln!("{}", crate::basis::describe(f));
    }
    let estimates = crop
        .estimate(archive.layout(), &plan, &candidates, clamp, cfg, fit.as_ref())
        .with_context(context)?;
    let best = auto_choice(&estimates);
    let seconds = t0.elapsed().as_secs_f64();
    if args.json {
        let per: serde_json::Map<String, serde_json::Value> = estimates
            .iter()
            .map(|e| (e.interpolation.clone(), e.estimated_rmse.into()))
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "interpolation": best.interpolation,
                "estimated_rmse": best.estimated_rmse,
                "per_interpolation": per,
                "plain_cv_rmse": estimates.iter().map(|e| (e.interpolation.clone(), e.plain_rmse.into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                "folds": args.folds,
                "held_out": best.held_out,
                "pixels": best.pixels,
                "clamp": clamp.to_string(),
                "seconds": seconds,
            })
        );
        return Ok(());
    }
    for e in &estimates {
        println!(
            "{:<12} estimated RMSE of the unmeasured pairs {:.5} (plain cross-validation {:.5})",
            e.interpolation, e.estimated_rmse, e.plain_rmse
        );
    }
    println!(
        "{}: {} with an estimated RMSE of {:.5}; {} folds, {} held-out pairs, {} of {} px, {:.2} s",
        if candidates.len() > 1 { "best" } else { "estimate" },
        best.interpolation,
        best.estimated_rmse,
        args.folds,
        best.held_out,
        best.pixels,
        w * h,
        seconds
    );
    Ok(())
}
