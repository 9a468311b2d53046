//! The learned basis on the command line: a basis file or the built-in
//! one (learned from `btfio::synth::basis_library`, cached on first use),
//! and its fit chosen for one material from the measured images.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use btfio::synth::SyntheticBtf;
use planner::basis::{choose_fit, learn, Basis, BasisFit, FitChoice, LearnConfig};
use planner::{Layout, SamplingPlan};

use crate::full_btf::FullBtf;

/// Bumped whenever the built-in library or the learning changes, so a
/// cached built-in basis from an older build is not reused.
pub const BUILTIN_VERSION: u32 = 1;
/// Edge of the built-in library's images (16 px: 768 pixel-channel rows per material).
const BUILTIN_SIZE: usize = 16;
/// Basis vectors of the built-in basis (fits use the first 8–128, chosen per material).
pub const BUILTIN_K: usize = 128;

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

/// Learns the built-in basis for `layout` (a few seconds on two cores).
pub fn learn_builtin(layout: &Layout) -> Result<Basis> {
    let t = Instant::now();
    let mut rows = Vec::new();
    let library = btfio::synth::basis_library(BUILTIN_SIZE);
    let names: Vec<&str> = library.iter().map(|(n, _)| *n).collect();
    for (_, params) in library {
        let full = FullBtf::from_synth(&SyntheticBtf::new(params, layout.clone()))?;
        rows.extend(rows_of(&full, 1));
    }
    let (mut basis, stats) = learn(
        layout,
        &rows,
        LearnConfig {
            k: BUILTIN_K.min(layout.len() * layout.len()),
            ..LearnConfig::default()
        },
    )?;
    if let Some(p) = basis.provenance.as_object_mut() {
        p.insert("name".into(), format!("builtin-v{BUILTIN_VERSION}").into());
        p.insert("library".into(), serde_json::json!(names));
        p.insert("library_size_px".into(), BUILTIN_SIZE.into());
        p.insert("captured_energy".into(), stats.captured_energy.into());
    }
    tracing::info!(
        "learned the built-in basis ({} vectors, {} rows, {:.4} of the energy) in {:.1} s",
        basis.k,
        stats.rows,
        stats.captured_energy,
        t.elapsed().as_secs_f64()
    );
    Ok(basis)
}

/// Where cached built-in bases live: `$BTF_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/btf`, else `~/.cache/btf`, else the temp folder.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("BTF_CACHE_DIR") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("btf");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".cache").join("btf");
    }
    std::env::temp_dir().join("btf-cache")
}

fn layout_tag(layout: &Layout) -> String {
    // FNV-1a over the directions' bits: a stable name per layout.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for d in &layout.directions {
        for b in d
            .theta_deg
            .to_bits()
            .to_le_bytes()
            .into_iter()
            .chain(d.phi_deg.to_bits().to_le_bytes())
        {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    let name: String = layout
        .name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    format!("{name}-{h:016x}")
}

/// The built-in basis for `layout`, from the cache or learned (and cached).
pub fn builtin(layout: &Layout) -> Result<Arc<Basis>> {
    let path = cache_dir().join(format!(
        "builtin-basis-v{BUILTIN_VERSION}-{}.btfbasis",
        layout_tag(layout)
    ));
    if let Ok(bytes) = std::fs::read(&path) {
        match Basis::from_bytes(&bytes).and_then(|b| b.check_layout(layout).map(|_| b)) {
            Ok(b) => return Ok(Arc::new(b)),
            Err(e) => tracing::warn!("ignoring the cached basis {}: {e}", path.display()),
        }
    }
    eprintln!(
        "learning the built-in basis for layout {:?} (once; cached in {})",
        layout.name,
        path.display()
    );
    let basis = learn_builtin(layout)?;
    if let Err(e) = write_atomically(&path, &basis.to_bytes()) {
        tracing::warn!("could not cache the built-in basis in {}: {e:#}", path.display());
    }
    Ok(Arc::new(basis))
}

/// Writes through a temporary file and a rename, so readers never see half a file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("basis"),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// A basis file, or the built-in basis when `path` is None; checked against `layout`.
pub fn load(path: Option<&Path>, layout: &Layout) -> Result<Arc<Basis>> {
    match path {
        None => builtin(layout),
        Some(p) => {
            let bytes = std::fs::read(p).with_context(|| format!("reading basis {}", p.display()))?;
            let b = Basis::from_bytes(&bytes).with_context(|| format!("basis {}", p.display()))?;
            b.check_layout(layout)
                .with_context(|| format!("basis {}", p.display()))?;
            Ok(Arc::new(b))
        }
    }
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
    if let Some(r) = overrides.0 {
        anyhow::ensure!(
            (1..=basis.k).contains(&r),
            "--basis-rank {r} is outside 1..={} (the basis's vectors)",
            basis.k
        );
    }
    if let Some(l) = overrides.1 {
        anyhow::ensure!(
            l.is_finite() && l >= 0.0,
            "--basis-ridge {l} must be a non-negative number"
        );
    }
    if let (Some(rank), Some(ridge)) = overrides {
        basis.check_layout(layout)?;
        return Ok(BasisFit { basis, rank, ridge });
    }
    let choice = choose(basis, layout, plan, samples, pixels)?;
    let best = choice
        .grid
        .iter()
        .filter(|g| overrides.0.is_none_or(|r| g.0 == r) && overrides.1.is_none_or(|l| g.1 == l))
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .copied();
    Ok(match best {
        Some((rank, ridge, _)) => BasisFit {
            basis: choice.fit.basis,
            rank,
            ridge,
        },
        // An override off the candidate grid: keep it, choose the other.
        None => BasisFit {
            rank: overrides.0.unwrap_or(choice.fit.rank),
            ridge: overrides.1.unwrap_or(choice.fit.ridge),
            basis: choice.fit.basis,
        },
    })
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
