//! One module per subcommand.

mod basis;
mod bench;
mod bench_end_to_end;
pub use bench_end_to_end::write_peak_rss_if_asked;
mod cluster;
mod compare;
mod demo;
pub mod estimate;
mod info;
pub mod plan;
pub mod reconstruct;
mod render;
pub mod simulate;
mod slice_directions;
mod sweep;
pub mod synth;

use anyhow::{anyhow, Result};
use planner::Interpolation;

use crate::cli::{Cli, Command, InterpolationArgs};
use btfeval::ReconstructOptions;

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Synth(a) => synth::run(a),
        Command::SliceDirections(a) => slice_directions::run(a),
        Command::SliceArchive(a) => slice_directions::slice_archive(a),
        Command::Plan(a) => plan::run(a, cli.verbose),
        Command::Reconstruct(a) => reconstruct::run(a),
        Command::Estimate(a) => estimate::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Render(a) => render::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Info(a) => info::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Coordinator(a) => cluster::coordinator(a),
        Command::Worker(a) => cluster::worker(a),
        Command::Submit(a) => cluster::submit(a),
        Command::Status(a) => cluster::status(a),
        Command::Cancel(a) => cluster::cancel(a),
        Command::Export(a) => cluster::export(a),
        Command::Health(a) => cluster::health(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Basis(a) => basis::run(a),
    }
}

impl InterpolationArgs {
    /// `--basis-rank` and `--basis-ridge` (None: chosen by cross-validation).
    pub fn basis_overrides(&self) -> (Option<usize>, Option<f64>) {
        (self.basis_rank, self.basis_ridge)
    }

    /// `--interpolation auto`: `crop`'s choice with these arguments'
    /// basis file, overrides and `--auto-basis`, applied to `opts` (the
    /// basis fit kept only for a basis reconstruction). Returns the choice.
    pub fn apply_auto(
        &self,
        crop: &btfeval::estimate::PlannedCrop,
        layout: &planner::Layout,
        plan: &planner::SamplingPlan,
        opts: &mut ReconstructOptions,
    ) -> Result<btfeval::estimate::AutoDecision> {
        use anyhow::Context;
        let mut choice = crop
            .choose_auto(
                layout,
                plan,
                self.auto_basis,
                opts.clamp,
                planner::estimate::EstimateConfig::default(),
                self.basis.as_deref(),
                self.basis_overrides(),
            )
            .context("choosing the interpolation (--interpolation auto)")?;
        opts.interpolation = choice.interpolation;
        opts.basis = choice.basis.take().filter(|_| choice.interpolation.needs_basis());
        Ok(choice)
    }

    pub fn options(&self) -> Result<ReconstructOptions> {
        self.options_for(self.interpolation.parse()?)
    }

    /// The options with `interpolation` in place of the parsed one (for
    /// choices made later, like `auto`).
    pub fn options_for(&self, interpolation: Interpolation) -> Result<ReconstructOptions> {
        let (outside, clamp) = (self.outside, self.clamp);
        if self.tile == Some(0) {
            return Err(anyhow!("--tile must be at least 1 pixel"));
        }
        Ok(ReconstructOptions {
            interpolation,
            tile: self.tile.unwrap_or(64),
            outside,
            clamp,
            memory_limit: self.memory_bytes(12.0)?,
            basis: None,
        })
    }

    /// `--max-memory-gib` in bytes, or `default_gib` (each command's own).
    pub fn memory_bytes(&self, default_gib: f64) -> Result<u64> {
        gib_to_bytes(self.max_memory_gib.unwrap_or(default_gib))
    }
}

/// A positive `--max-memory-gib` in bytes.
pub fn gib_to_bytes(gib: f64) -> Result<u64> {
    if !gib.is_finite() || gib <= 0.0 {
        return Err(anyhow!("--max-memory-gib must be positive"));
    }
    Ok((gib * (1u64 << 30) as f64) as u64)
}

pub use crate::progress::progress_bar;
