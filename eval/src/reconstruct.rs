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

/// The bar of a reconstruction's tiles.
fn tiles_style() -> ProgressStyle {
    ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} tiles, {elapsed} (eta {eta})")
        .expect("valid template")
        .progress_chars("=> ")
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
    progress.set_style(tiles_style());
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

/// Pixels of a tile reconstructed at once when streaming: within a
/// quarter of `budget` bytes of output, and a multiple of 16 so that the
/// operator's pixel blocks (8 px, 16 px for a basis) fall where they fall
/// on the whole tile. (The values would not differ otherwise: a partial
/// block is padded to a whole one; this only saves the padding.)
pub fn streamed_chunk(n_pairs: usize, budget: u64) -> usize {
    let px = (budget / 4 / (n_pairs as u64 * 12).max(1)) as usize;
    (px / 16 * 16).max(16)
}

/// [`reconstruct_with`] for outputs larger than memory: the planned images
/// are read once into a [`btfio::SpilledSamples`] file in `dir`, each
/// tile's output goes to a [`btfio::SpilledBtf`] there, a
/// [`streamed_chunk`] of pixels at a time, and memory is a tile's samples,
/// a chunk's output and one image per thread. The tiles are those of
/// [`reconstruct_with`], and so are the values (stored at `precision`:
/// [`btfio::SpillPrecision::HalfForExr`] when the output is only written
/// as half EXRs, half the file and its disk traffic).
pub fn reconstruct_spilled(
    source: &impl btfio::PairImages,
    plan: &SamplingPlan,
    opts: &ReconstructOptions,
    dir: &std::path::Path,
    budget: u64,
    precision: btfio::SpillPrecision,
    progress: &ProgressBar,
) -> Result<(btfio::SpilledBtf, ReconstructTimings)> {
    let layout = source.layout();
    let size = source.image_size();
    let pairs = plan_pairs_for(plan, layout)?;
    source.require_pairs(&pairs)?;
    let np = layout.len() * layout.len();
    let rects = Rect::grid(size.0, size.1, opts.tile);
    let chunk = streamed_chunk(np, budget);
    let out = btfio::SpilledBtf::create_with(dir, layout.clone(), size.0, size.1, rects.clone(), precision)?;
    let mut timings = ReconstructTimings::default();
    let t0 = Instant::now();
    let op = compile(plan, layout, opts)?;
    timings.operator_build_s = t0.elapsed().as_secs_f64();
    progress.set_length(pairs.len() as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} images, {per_sec}, {elapsed} (eta {eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    progress.set_message("reading the planned images");
    let t = Instant::now();
    let samples = btfio::SpilledSamples::read(source, &pairs, rects.clone(), dir, || progress.inc(1))?;
    timings.read_s += t.elapsed().as_secs_f64();
    progress.set_position(0);
    progress.set_length(rects.len() as u64);
    progress.set_style(tiles_style());
    progress.set_message("reconstructing (through a file on disk)");
    let ns = pairs.len();
    let mut values = Vec::new();
    for rect in rects {
        let t = Instant::now();
        let s = samples.tile(rect)?;
        timings.read_s += t.elapsed().as_secs_f64();
        for first in (0..rect.pixels()).step_by(chunk) {
            let last = (first + chunk).min(rect.pixels());
            let t = Instant::now();
            values.clear();
            values.resize((last - first) * np * 3, 0.0f32);
            op.apply_tile(&s.data[first * ns * 3..last * ns * 3], 3, &mut values)
                .with_context(|| format!("tile {rect}"))?;
            timings.interpolate_s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            out.write_pixel_major(rect, first, &values)?;
            timings.assemble_s += t.elapsed().as_secs_f64();
        }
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
