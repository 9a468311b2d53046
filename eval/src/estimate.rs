//! The error of a plan's reconstruction from its measured images alone
//! (`planner::estimate`: cross-validation over the measured pairs,
//! range-calibrated) on the planned images' central crop, and the choice
//! of `auto` between the reconstructions.

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::{BtfArchive, Rect};
use planner::estimate::{estimate_error_with_basis, ErrorEstimate, EstimateConfig};
use planner::{Interpolation, ValueClamp};

/// When `auto` considers the basis reconstructions.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum AutoBasis {
    /// On plans placed for the material (basis, hybrid, adaptive, paper).
    #[default]
    MaterialPlans,
    /// On every plan.
    Always,
    /// Never: interpolations only.
    Never,
}

pub use planner::estimate::{auto_choice, AUTO_CANDIDATES, BASIS_MARGIN};

/// The candidates of `auto` for a plan ([`planner::estimate::auto_candidates`]),
/// with the basis reconstructions offered as `with_basis` says.
pub fn auto_candidates(plan: &planner::SamplingPlan, with_basis: AutoBasis) -> Vec<Interpolation> {
    let offer = match with_basis {
        AutoBasis::MaterialPlans => planner::estimate::is_material_plan(plan),
        AutoBasis::Always => true,
        AutoBasis::Never => false,
    };
    planner::estimate::auto_candidates(offer)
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
    /// The crop ([`estimate_rect`]).
    pub rect: Rect,
    /// The planned images over the crop, pixel-major (pixels × planned pairs × 3).
    pub samples: btfio::TileSamples,
}

impl PlannedCrop {
    /// Reads the plan's images over the estimate crop of `archive`, checking the plan
    /// against the archive's layout and pairs.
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

    /// The planned images over the estimate crop of any source of pair
    /// images (an archive, or the truth in memory for a simulation).
    pub fn from_source(source: &impl btfio::PairImages, plan: &planner::SamplingPlan) -> Result<Self> {
        let pairs = plan.pairs_for(source.layout())?;
        source.require_pairs(&pairs)?;
        let (w, h) = source.image_size();
        let rect = estimate_rect(w, h);
        let mut crops = Vec::with_capacity(pairs.len());
        for &(l, v) in &pairs {
            crops.push(rect.crop_data(&source.pair_image(l, v)?, w));
        }
        Ok(Self {
            rect,
            samples: btfio::TileSamples::from_pair_crops(rect, &crops),
        })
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

/// What `auto` chose for a plan: the reconstruction [`auto_choice`] takes
/// by the estimated errors, every candidate's estimate, and the
/// basis fit when the candidates held a basis reconstruction.
pub struct AutoDecision {
    /// The chosen reconstruction.
    pub interpolation: Interpolation,
    /// Its estimated RMSE of the unmeasured pairs.
    pub estimated_rmse: f64,
    /// Every candidate's estimate, in the candidates' order.
    pub estimates: Vec<ErrorEstimate>,
    /// The basis fit (when a candidate needed one), for the reconstruction.
    pub basis: Option<planner::basis::BasisFit>,
    /// The plan's own interpolation, when it was kept over lower estimates:
    /// it and those estimates with the share of the resamples in which
    /// each was lower ([`planner::estimate::AutoPick`]).
    pub kept_over: Option<(Interpolation, planner::estimate::LowerShares)>,
    /// Why nothing was estimated, when the plan cannot be cross-validated
    /// (too few pairs, or every pair measured): `interpolation` is then the
    /// plan's own (cubic-local unless it records another), `estimated_rmse`
    /// NaN and `estimates` empty.
    pub unestimated: Option<String>,
}

impl AutoDecision {
    /// One line for the user: `auto: <choice> (estimated RMSE of the
    /// unmeasured pairs E)`, or why nothing could be estimated.
    pub fn summary(&self) -> String {
        match &self.unestimated {
            Some(why) => format!("auto: {} (no estimate: {why})", self.interpolation),
            None => format!(
                "auto: {} (estimated RMSE of the unmeasured pairs {:.5}, from the planned images)",
                self.interpolation, self.estimated_rmse
            ),
        }
    }
}

impl PlannedCrop {
    /// `--interpolation auto`: estimates every candidate of
    /// [`auto_candidates`] on the crop and takes [`auto_choice`]'s. The
    /// basis (a file, or the built-in one) is fitted only when a candidate
    /// needs it; `overrides` fix its rank and ridge.
    #[allow(clippy::too_many_arguments)]
    pub fn choose_auto(
        &self,
        layout: &planner::Layout,
        plan: &planner::SamplingPlan,
        with_basis: AutoBasis,
        clamp: ValueClamp,
        cfg: EstimateConfig,
        basis: Option<&std::path::Path>,
        overrides: (Option<usize>, Option<f64>),
    ) -> Result<AutoDecision> {
        if let Some(why) = planner::estimate::not_cross_validated(layout, plan, cfg) {
            return Ok(AutoDecision {
                interpolation: planner::estimate::unestimated_choice(plan),
                estimated_rmse: f64::NAN,
                basis: None,
                estimates: Vec::new(),
                kept_over: None,
                unestimated: Some(why),
            });
        }
        let candidates = auto_candidates(plan, with_basis);
        let fit = match candidates.iter().any(|i| i.needs_basis()) {
            true => Some(self.fit(layout, plan, basis, overrides)?),
            false => None,
        };
        let estimates = self.estimate(layout, plan, &candidates, clamp, cfg, fit.as_ref())?;
        let placed = planner::estimate::placed_for(plan);
        let pick = planner::estimate::auto_pick(&estimates, placed);
        let interpolation: Interpolation = pick.chosen.interpolation.parse()?;
        let estimated_rmse = pick.chosen.estimated_rmse;
        let kept_over = placed
            .filter(|&p| p == interpolation && !pick.lower_than_placed_for.is_empty())
            .map(|p| (p, pick.lower_than_placed_for));
        Ok(AutoDecision {
            interpolation,
            estimated_rmse,
            basis: fit,
            estimates,
            kept_over,
            unestimated: None,
        })
    }
}
