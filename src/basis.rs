//! The learned basis on the command line: a basis file or the built-in
//! one (learned from `btfio::synth::basis_library`, cached on first use),
//! and its fit chosen for one material from the measured images.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use planner::basis::{choose_fit, Basis, BasisFit, FitChoice};
use planner::{Layout, SamplingPlan};

use crate::full_btf::FullBtf;

pub use btfio::basis::{builtin, cache_dir, learn_builtin, write_atomically, BUILTIN_K, BUILTIN_VERSION};

/// The library rows of a full BTF: one row of n² values per pixel and
/// channel, taking every `stride`-th pixel.
pub fn rows_of(full: &FullBtf, stride: usize) -> Vec<f32> {
    let (np, px) = (full.n_pairs(), full.pixels());
    let pixels: Vec<usize> = (0..px).step_by(stride.max(1)).collect();
    let mut rows = vec![0f32; pixels.len() * 3 * np];
    for p in 0..np {
        let image = &full.data[p * px * 3..(p + 1) * px * 3];
        for (k, &i) in pixels.iter().enumerate() {
            for c in 0..3 {
                rows[(k * 3 + c) * np + p] = image[i * 3 + c];
            }
        }
    }
    rows
}

/// A basis file, or the built-in basis when `path` is None; checked against `layout`.
pub fn load(path: Option<&Path>, layout: &Layout) -> Result<Arc<Basis>> {
    Ok(btfio::basis::load(path, layout)?)
}

/// The basis fit for a plan, chosen by cross-validation on measured
/// samples (pixels × plan pairs × 3).
pub fn choose(
    basis: Arc<Basis>,
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
) -> Result<FitChoice> {
    let t = Instant::now();
    let choice = choose_fit(basis, layout, plan, samples, pixels).context("choosing the basis fit")?;
    tracing::info!(
        "basis fit: rank {}, ridge {:.0e} (held-out RMSE {:.5}) in {:.2} s",
        choice.fit.rank,
        choice.fit.ridge,
        choice.cv_rmse,
        t.elapsed().as_secs_f64()
    );
    Ok(choice)
}

/// [`choose`], with the rank and/or ridge fixed where given (the other
/// chosen by cross-validation; both given: no cross-validation).
pub fn choose_with(
    basis: Arc<Basis>,
    layout: &Layout,
    plan: &SamplingPlan,
    samples: &[f32],
    pixels: usize,
    overrides: (Option<usize>, Option<f64>),
) -> Result<BasisFit> {
    let t = Instant::now();
    let fit = planner::basis::choose_fit_with(basis, layout, plan, samples, pixels, overrides.0, overrides.1).map_err(
        |e| match overrides {
            (Some(r), _) if e.to_string().contains("basis rank") => anyhow::anyhow!("--basis-rank {r}: {e}"),
            (_, Some(l)) if e.to_string().contains("basis ridge") => anyhow::anyhow!("--basis-ridge {l}: {e}"),
            _ => anyhow::Error::new(e).context("choosing the basis fit"),
        },
    )?;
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
        fit.basis
            .provenance
            .get("name")
            .and_then(|v| v.as_str())
            .unwrap_or("from file"),
        fit.rank,
        fit.basis.k,
        fit.ridge
    )
}
