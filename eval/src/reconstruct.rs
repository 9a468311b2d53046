//! Single-process reconstruction: sparse measured images + plan → full BTF,
//! tile by tile, each tile a parallel sparse product.

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::{BtfArchive, Rect, TileSamples};
use indicatif::{ProgressBar, ProgressStyle};
use planner::{Interpolation, InterpolationOperator, Layout, OutsideHull, SamplingPlan, ValueClamp};

use btfio::FullBtf;

/// How a plan is reconstructed: the interpolation, tile size, extrapolation,
/// clamp, memory limit and basis fit.
#[derive(Debug, Clone)]
pub struct ReconstructOptions {
    /// The interpolation (or basis reconstruction) to use.
    pub interpolation: Interpolation,
    /// Tile edge in pixels (tiles of at most `tile × tile`).
    pub tile: usize,
    /// What to do with targets outside the samples' convex hull.
    pub outside: OutsideHull,
    /// Post-processing of reconstructed values.
    pub clamp: ValueClamp,
    /// Most bytes the full output BTF may take.
    pub memory_limit: u64,
    /// The basis fit of a basis reconstruction (`basis`, `basis+residual`).
    pub basis: Option<planner::basis::BasisFit>,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        Self {
            interpolation: Interpolation::CUBIC,
            tile: 64,
            outside: OutsideHull::Error,
            clamp: ValueClamp::Local,
            memory_limit: btfio::DEFAULT_MEMORY_LIMIT,
            basis: None,
        }
    }
}

/// Timings of a reconstruction, in seconds.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct ReconstructTimings {
    /// Compiling the interpolation operator.
    pub operator_build_s: f64,
    /// Reading the planned images.
    pub read_s: f64,
    /// Applying the operator to the tiles.
    pub interpolate_s: f64,
    /// Copying tile results into the full BTF.
    pub assemble_s: f64,
    /// Pixels reconstructed.
    pub pixels: usize,
}

/// Checks that a plan fits a layout and returns its pairs.
pub fn plan_pairs_for(plan: &SamplingPlan, layout: &Layout) -> Result<Vec<(usize, usize)>> {
    Ok(plan.pairs_for(layout)?)
}

/// Compiles the plan's operator for a layout, with the plan's specular
/// pre-interpolation (virtual samples folded into the operator).
pub fn compile(plan: &SamplingPlan, layout: &Layout, opts: &ReconstructOptions) -> Result<InterpolationOperator> {
    plan.compile_operator_with_basis(
        layout,
        opts.interpolation,
        opts.outside,
        opts.clamp,
        opts.basis.as_ref(),
    )
    .context("compiling the interpolation operator")
}

/// Reconstructs every pair of every pixel from a source of tile samples.
pub fn reconstruct_with(
    layout: &Layout,
    size: (usize, usize),
    plan: &SamplingPlan,
    opts: &ReconstructOptions,
    progress: &ProgressBar,
    mut read_tile: impl FnMut(Rect) -> Result<TileSamples>,
) -> Result<(FullBtf, ReconstructTimings)> {
    let mut timings = ReconstructTimings::default();
    // Allocate (or refuse) the output before spending time on the operator.
    let mut out = FullBtf::zeros(layout.clone(), size.0, size.1, opts.memory_limit)?;
    let t0 = Instant::now();
    let op = compile(plan, layout, opts)?;
    timings.operator_build_s = t0.elapsed().as_secs_f64();
    let tiles = Rect::grid(size.0, size.1, opts.tile);
    progress.set_length(tiles.len() as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} tiles, {elapsed} (eta {eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    progress.set_message("reconstructing");
    let np = out.n_pairs();
    for rect in tiles {
        let t = Instant::now();
        let samples = read_tile(rect)?;
        timings.read_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut values = vec![0.0f32; rect.pixels() * np * 3];
        op.apply_tile(&samples.data, 3, &mut values)
            .with_context(|| format!("tile {rect}"))?;
        timings.interpolate_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        out.scatter_tile(rect, &values);
        timings.assemble_s += t.elapsed().as_secs_f64();
        timings.pixels += rect.pixels();
        progress.inc(1);
    }
    progress.finish_and_clear();
    Ok((out, timings))
}

/// Reconstructs from an archive holding (at least) the planned images.
pub fn reconstruct_archive(
    archive: &BtfArchive,
    plan: &SamplingPlan,
    opts: &ReconstructOptions,
    progress: &ProgressBar,
) -> Result<(FullBtf, ReconstructTimings)> {
    let pairs = plan_pairs_for(plan, archive.layout())?;
    archive.require_pairs(&pairs)?;
    reconstruct_with(archive.layout(), archive.image_size(), plan, opts, progress, |rect| {
        Ok(archive.read_tile(&pairs, rect)?)
    })
}
