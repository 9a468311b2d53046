//! The learned basis on the command line: a basis file or the built-in
//! one (learned from `btfio::synth::basis_library`, cached on first use),
//! and its fit chosen for one material from the measured images.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use planner::basis::{Basis, BasisFit};
use planner::{Layout, SamplingPlan};

use btfio::FullBtf;

pub use btfio::basis::{builtin, write_atomically};

/// The library rows of a full BTF: one row of n² values per pixel and
/// channel, taking every `stride`-th pixel.
pub fn rows_of(full: &FullBtf, stride: usize) -> Vec<f32> {
    let (np, px, n) = (full.n_pairs(), full.pixels(), full.layout.len());
    let pixels: Vec<usize> = (0..px).step_by(stride.max(1)).collect();
    let mut rows = Vec::new();
    btfio::basis::append_library_rows(&mut rows, np, &pixels, |p| full.pair_slice(p / n, p % n));
    rows
}

/// A basis file, or the built-in basis when `path` is None; checked against `layout`.
pub fn load(path: Option<&Path>, layout: &Layout) -> Result<Arc<Basis>> {
    Ok(btfio::basis::load(path, layout)?)
}

/// The basis fit for a plan, with the rank and/or ridge fixed where given
/// and the rest chosen by cross-validation on measured samples (pixels ×
/// plan pairs × 3; both given: no cross-validation).
pub fn choose_with(
    basis: Arc<Basis>,
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    overrides: (Option<usize>, Option<f64>),
) -> Result<BasisFit> {
    let t = Instant::now();
    let fixed: String = [
        overrides.0.map(|r| format!(" --basis-rank {r}")),
        overrides.1.map(|l| format!(" --basis-ridge {l}")),
    ]
    .into_iter()
    .flatten()
    .collect();
    let fit = planner::basis::choose_fit_with(basis, layout, plan, samples, pixels, overrides.0, overrides.1)
        .with_context(|| format!("choosing the basis fit{fixed}"))?;
    tracing::info!(
        "basis fit: rank {}, ridge {:.0e} in {:.2} s",
        fit.rank,
        fit.ridge,
        t.elapsed().as_secs_f64()
    );
    Ok(fit)
}

/// A one-line description of a fit, for reports.
pub fn describe(fit: &BasisFit) -> String {
    format!(
        "basis {} (rank {} of {}, ridge {:.0e})",
        fit.basis.name(),
        fit.rank,
        fit.basis.k,
        fit.ridge
    )
}
