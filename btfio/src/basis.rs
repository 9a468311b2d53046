//! Basis files on disk and the built-in basis: learned from the procedural
//! family [`crate::synth::basis_library`] on first use and cached, so that
//! every process (CLI, coordinator) finds the same bytes.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use planner::basis::{learn, Basis, LearnConfig};
use planner::Layout;

use crate::synth::SyntheticBtf;

/// Bumped whenever the built-in library or the learning changes, so a
/// cached built-in basis from an older build is not reused.
pub const BUILTIN_VERSION: u32 = 1;
/// Edge of the built-in library's images (16 px: 768 pixel-channel rows per material).
const BUILTIN_SIZE: usize = 16;
/// Basis vectors of the built-in basis (fits use the first 8–128, chosen per material).
pub const BUILTIN_K: usize = 128;
/// The name a job or a report gives the built-in basis.
pub const BUILTIN: &str = "builtin";

/// Errors of basis files.
#[derive(Debug, thiserror::Error)]
pub enum BasisFileError {
    /// A basis file could not be read.
    #[error("basis {path}: {source}")]
    Io {
        /// The basis file's path.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The basis does not decode or does not fit the layout, or the built-in basis could not be learned.
    #[error("basis {path}: {source}")]
    Invalid {
        /// The basis file's path or URL, or `builtin`.
        path: String,
        /// Why the basis was refused.
        #[source]
        source: planner::PlanError,
    },
}

/// Appends the library rows of one material to `rows`: one row of
/// `n_pairs` values per chosen pixel and channel, the pair-major images
/// coming from `image(pair)` (RGB, pixel-major), of which `pixels` are used.
pub fn append_library_rows<I: AsRef<[f32]>>(
    rows: &mut Vec<f32>,
    n_pairs: usize,
    pixels: &[usize],
    mut image: impl FnMut(usize) -> I,
) {
    let start = rows.len();
    rows.resize(start + pixels.len() * 3 * n_pairs, 0.0);
    let block = &mut rows[start..];
    for p in 0..n_pairs {
        let img = image(p);
        let img = img.as_ref();
        for (k, &i) in pixels.iter().enumerate() {
            for c in 0..3 {
                block[(k * 3 + c) * n_pairs + p] = img[i * 3 + c];
            }
        }
    }
}

/// Learns the built-in basis for `layout` (about 5 s on two cores).
pub fn learn_builtin(layout: &Layout) -> Result<Basis, planner::PlanError> {
    let t = Instant::now();
    let np = layout.len() * layout.len();
    let library = crate::synth::basis_library(BUILTIN_SIZE);
    let names: Vec<&str> = library.iter().map(|(n, _)| *n).collect();
    let pixels: Vec<usize> = (0..BUILTIN_SIZE * BUILTIN_SIZE).collect();
    let mut rows = Vec::with_capacity(library.len() * pixels.len() * 3 * np);
    let n = layout.len();
    for (_, params) in library {
        let s = SyntheticBtf::new(params, layout.clone());
        append_library_rows(&mut rows, np, &pixels, |p| s.image(p / n, p % n).data);
    }
    let (mut basis, stats) = learn(
        layout,
        &rows,
        LearnConfig {
            k: BUILTIN_K.min(np),
            ..LearnConfig::default()
        },
    )?;
    if let Some(p) = basis.provenance.as_object_mut() {
        p.insert("name".into(), format!("{BUILTIN}-v{BUILTIN_VERSION}").into());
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

/// The built-in bases this process has loaded or learned, by cache path.
static BUILTIN_LOADED: std::sync::Mutex<Vec<(PathBuf, Arc<Basis>)>> = std::sync::Mutex::new(Vec::new());

/// The built-in basis for `layout`, from the cache or learned (and cached;
/// a cache that cannot be written only costs the learning next time). A
/// process loads it once: a planner table, a coordinator planning job after
/// job, or threads asking at the same time share one copy (a second thread
/// waits for the first one's learning instead of learning it again).
pub fn builtin(layout: &Layout) -> Result<Arc<Basis>, planner::PlanError> {
    let path = cache_dir().join(format!(
        "builtin-basis-v{BUILTIN_VERSION}-{}.btfbasis",
        layout_tag(layout)
    ));
    // A thread that panicked while holding the lock left the list as it was.
    let mut loaded = BUILTIN_LOADED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, b)) = loaded.iter().find(|(p, _)| *p == path) {
        return Ok(Arc::clone(b));
    }
    let basis = load_or_learn_builtin(&path, layout)?;
    loaded.push((path, Arc::clone(&basis)));
    Ok(basis)
}

fn load_or_learn_builtin(path: &Path, layout: &Layout) -> Result<Arc<Basis>, planner::PlanError> {
    if let Ok(bytes) = std::fs::read(path) {
        match Basis::from_bytes(&bytes).and_then(|b| b.check_layout(layout).map(|_| b)) {
            Ok(b) => return Ok(Arc::new(b)),
            Err(e) => tracing::warn!("ignoring the cached basis {}: {e}", path.display()),
        }
    }
    tracing::warn!(
        "learning the built-in basis for layout {:?} (once; cached in {})",
        layout.name,
        path.display()
    );
    let basis = learn_builtin(layout)?;
    if let Err(e) = write_atomically(path, &basis.to_bytes()) {
        tracing::warn!("could not cache the built-in basis in {}: {e}", path.display());
    }
    Ok(Arc::new(basis))
}

/// Writes through a temporary file and a rename, so readers never see half a file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(
        ".{}.{}.{:?}.tmp",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("basis"),
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Parses a basis file's bytes and checks it against `layout`; `name`
/// (a path or URL) goes into the error.
pub fn parse(name: &str, bytes: &[u8], layout: &Layout) -> Result<Basis, BasisFileError> {
    let invalid = |source| BasisFileError::Invalid {
        path: name.to_string(),
        source,
    };
    let b = Basis::from_bytes(bytes).map_err(invalid)?;
    b.check_layout(layout).map_err(invalid)?;
    Ok(b)
}

/// A basis file, or the built-in basis when `path` is None; checked against `layout`.
pub fn load(path: Option<&Path>, layout: &Layout) -> Result<Arc<Basis>, BasisFileError> {
    match path {
        None => builtin(layout).map_err(|source| BasisFileError::Invalid {
            path: BUILTIN.into(),
            source,
        }),
        Some(p) => {
            let bytes = std::fs::read(p).map_err(|source| BasisFileError::Io {
                path: p.to_path_buf(),
                source,
            })?;
            Ok(Arc::new(parse(&p.display().to_string(), &bytes, layout)?))
        }
    }
}
