//! The job manifest (`manifest.json` below the job's output URL): what a
//! job reconstructs, its tile grid, and per tile the input and output keys
//! with their checksums. The coordinator rewrites it as tiles finish; a
//! restarted coordinator resumes from it (and from the per-tile commit
//! markers, which are written before a tile is acknowledged); `btf export`
//! assembles the full BTF from it.

use serde::{Deserialize, Serialize};

use planner::{Interpolation, OutsideHull, ValueClamp};

use crate::error::{Result, StoreError};
use crate::keys;
use crate::tile_output::TileCompression;

pub const FORMAT: &str = "btf-cluster-manifest";
pub const FORMAT_VERSION: u32 = 1;

/// How each tile's EXR arranges the direction pairs (also in the README).
pub const TILE_ENCODING: &str =
    "one scanline EXR per tile (compression: settings.tile_compression), half-float R,G,B; width = tile width, \
height = tile height × pairs; direction pair p = light × n + view (0-based HU indices) occupies rows \
p × tile height … (p + 1) × tile height − 1, pixel (x, y) of the tile at column x of its row block";

/// How a job reconstructs: the one typed form of the settings, from the
/// submission (`crate::wire` converts the gRPC message) through the
/// manifest (as the settings' names, e.g. `"cubic-local"`, `"local"`) to
/// the workers' operators.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReconstructionSettings {
    #[serde(with = "by_name")]
    pub interpolation: Interpolation,
    #[serde(with = "by_name")]
    pub outside_hull: OutsideHull,
    #[serde(with = "by_name")]
    pub clamp: ValueClamp,
    /// Compression of the tile EXRs.
    #[serde(with = "by_name")]
    pub tile_compression: TileCompression,
    /// The basis of a basis reconstruction (None for interpolations).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basis: Option<BasisSettings>,
}

/// The name the manifest has always used.
pub type Settings = ReconstructionSettings;

impl Default for ReconstructionSettings {
    /// The defaults of every front end: cubic-local, error outside the
    /// hull, the local clamp, RLE tiles, no basis.
    fn default() -> Self {
        Self {
            interpolation: Interpolation::CUBIC,
            outside_hull: OutsideHull::Error,
            clamp: ValueClamp::Local,
            tile_compression: TileCompression::Rle,
            basis: None,
        }
    }
}

/// Serde through `Display` / `FromStr`: settings are stored by name.
mod by_name {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: std::fmt::Display, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(v)
    }

    pub fn deserialize<'de, T, D>(d: D) -> Result<T, D::Error>
    where
        T: std::str::FromStr,
        T::Err: std::fmt::Display,
        D: Deserializer<'de>,
    {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// Where a basis reconstruction's basis comes from and how it is fitted.
/// As submitted, `rank`/`ridge` may be None (chosen at ingest) and `key`
/// empty; in a manifest all are set: the basis (truncated to `rank`
/// vectors) lies at `key` in the job's run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasisSettings {
    /// "builtin", a path on the coordinator's file system, or an object-store URL.
    pub source: String,
    #[serde(default)]
    pub rank: Option<usize>,
    #[serde(default)]
    pub ridge: Option<f64>,
    #[serde(default)]
    pub key: String,
    #[serde(default)]
    pub sha256: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ManifestState {
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestTile {
    pub row: usize,
    pub col: usize,
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
    pub input_key: String,
    pub input_sha256: String,
    pub output_key: String,
    /// Set once the tile's output is committed.
    #[serde(default)]
    pub output_sha256: Option<String>,
    #[serde(default)]
    pub output_bytes: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobManifest {
    pub format: String,
    pub format_version: u32,
    pub software_version: String,
    pub job_id: String,
    pub state: ManifestState,
    #[serde(default)]
    pub message: String,
    pub layout: planner::LayoutSpec,
    pub directions: usize,
    pub image_width: usize,
    pub image_height: usize,
    pub tile_size: usize,
    pub grid_rows: usize,
    pub grid_cols: usize,
    pub plan_key: String,
    pub plan_sha256: String,
    pub pairs_planned: usize,
    pub settings: Settings,
    pub max_attempts: u32,
    pub tile_encoding: String,
    pub input: String,
    pub ingest_s: f64,
    /// The reconstruction's per-pixel RMSE over the unmeasured pairs,
    /// estimated at ingest from the planned images alone (cross-validated
    /// on a central crop of at most 64×64 px; `planner::estimate`).
    #[serde(default)]
    pub estimated_rmse: Option<f64>,
    pub tiles: Vec<ManifestTile>,
}

impl JobManifest {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("manifest serialises")
    }

    /// Parses and checks a manifest: format, grid, keys, tile rectangles.
    pub fn from_json(text: &[u8], key: &str) -> Result<Self> {
        let bad = |message: String| StoreError::Manifest {
            key: key.into(),
            message,
        };
        let m: JobManifest = serde_json::from_slice(text).map_err(|e| bad(e.to_string()))?;
        if m.format != FORMAT || m.format_version != FORMAT_VERSION {
            return Err(bad(format!(
                "format {:?} version {} (expected {FORMAT:?} version {FORMAT_VERSION})",
                m.format, m.format_version
            )));
        }
        keys::validate_job_id(&m.job_id).map_err(|e| bad(e.to_string()))?;
        keys::validate(&m.plan_key).map_err(|e| bad(e.to_string()))?;
        if m.tile_size == 0 || m.tiles.len() != m.grid_rows * m.grid_cols {
            return Err(bad(format!(
                "{} tiles for a {}×{} grid of tile size {}",
                m.tiles.len(),
                m.grid_rows,
                m.grid_cols,
                m.tile_size
            )));
        }
        for t in &m.tiles {
            keys::validate(&t.input_key).map_err(|e| bad(e.to_string()))?;
            keys::validate(&t.output_key).map_err(|e| bad(e.to_string()))?;
            let rect = btfio::Rect {
                x: t.x,
                y: t.y,
                width: t.width,
                height: t.height,
            };
            rect.check_within(m.image_width, m.image_height)
                .map_err(|e| bad(format!("tile r{} c{}: {e}", t.row, t.col)))?;
            if t.row >= m.grid_rows || t.col >= m.grid_cols {
                return Err(bad(format!("tile r{} c{} outside the grid", t.row, t.col)));
            }
        }
        Ok(m)
    }

    pub fn tiles_done(&self) -> usize {
        self.tiles.iter().filter(|t| t.output_sha256.is_some()).count()
    }

    pub fn n_pairs(&self) -> usize {
        self.directions * self.directions
    }
}

/// The commit marker of one finished tile (`done/r{row}_c{col}.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TileCommit {
    pub row: usize,
    pub col: usize,
    pub output_key: String,
    pub output_sha256: String,
    pub output_bytes: u64,
    pub worker: String,
    pub attempt: u32,
}
