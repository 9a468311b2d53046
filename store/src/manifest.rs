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

/// The `format` every manifest names.
pub const FORMAT: &str = "btf-cluster-manifest";
/// The `format_version` this crate writes and accepts.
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
    /// How unmeasured pairs are reconstructed (an interpolation scheme or a basis).
    #[serde(with = "by_name")]
    pub interpolation: Interpolation,
    /// What to do with targets outside the convex hull of the samples.
    #[serde(with = "by_name")]
    pub outside_hull: OutsideHull,
    /// The post-processing clamp of reconstructed values.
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
    /// Number of basis vectors used (None: chosen at ingest).
    #[serde(default)]
    pub rank: Option<usize>,
    /// Relative ridge weight of the fit (None: chosen at ingest).
    #[serde(default)]
    pub ridge: Option<f64>,
    /// Key of the truncated basis below the output (empty as submitted).
    #[serde(default)]
    pub key: String,
    /// Hex SHA-256 of the basis object at `key`.
    #[serde(default)]
    pub sha256: String,
}

/// A job's state as recorded in its manifest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ManifestState {
    /// Tiles are still being reconstructed.
    Running,
    /// Every tile's output is committed.
    Succeeded,
    /// The job failed (`message` says why).
    Failed,
    /// The job was cancelled.
    Cancelled,
}

/// One tile of the grid: its rectangle in the image, its input and its output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestTile {
    /// Grid row of the tile (0-based).
    pub row: usize,
    /// Grid column of the tile (0-based).
    pub col: usize,
    /// Left edge of the tile in the image, in pixels.
    pub x: usize,
    /// Top edge of the tile in the image, in pixels.
    pub y: usize,
    /// Tile width in pixels (smaller at the image's right border).
    pub width: usize,
    /// Tile height in pixels (smaller at the image's bottom border).
    pub height: usize,
    /// Key of the tile's measured samples ([`crate::tile_input`]).
    pub input_key: String,
    /// Hex SHA-256 of the tile input object.
    pub input_sha256: String,
    /// Key of the tile's EXR: the committed lease's object once the tile is done.
    pub output_key: String,
    /// Set once the tile's output is committed.
    #[serde(default)]
    pub output_sha256: Option<String>,
    /// Size of the committed output in bytes (0 until committed).
    #[serde(default)]
    pub output_bytes: u64,
}

/// A job's manifest (`manifest.json`); see the module documentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobManifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`].
    pub format_version: u32,
    /// Version of the coordinator that created the manifest.
    pub software_version: String,
    /// The job's id (also the name of its run folder).
    pub job_id: String,
    /// The job's state.
    pub state: ManifestState,
    /// Why the job failed or was cancelled (empty otherwise).
    #[serde(default)]
    pub message: String,
    /// The direction layout of the input archive.
    pub layout: planner::LayoutSpec,
    /// Number of directions of the layout (the BTF has directions² pairs).
    pub directions: usize,
    /// Image width in pixels.
    pub image_width: usize,
    /// Image height in pixels.
    pub image_height: usize,
    /// Tile edge in pixels (border tiles may be smaller).
    pub tile_size: usize,
    /// Rows of the tile grid (image height / tile size, rounded up).
    pub grid_rows: usize,
    /// Columns of the tile grid (image width / tile size, rounded up).
    pub grid_cols: usize,
    /// Key of the job's sampling plan.
    pub plan_key: String,
    /// Hex SHA-256 of the plan object.
    pub plan_sha256: String,
    /// Number of direction pairs the plan measures (samples per pixel).
    pub pairs_planned: usize,
    /// How the job reconstructs.
    pub settings: Settings,
    /// Most attempts a tile gets before it fails for good.
    pub max_attempts: u32,
    /// How each tile's EXR is arranged ([`TILE_ENCODING`]).
    pub tile_encoding: String,
    /// The input archive, as submitted.
    pub input: String,
    /// Duration of the ingest, in seconds.
    pub ingest_s: f64,
    /// The reconstruction's per-pixel RMSE over the unmeasured pairs,
    /// estimated at ingest from the planned images alone (cross-validated
    /// on a central crop of at most 64×64 px; `planner::estimate`).
    #[serde(default)]
    pub estimated_rmse: Option<f64>,
    /// For a job submitted with `auto_interpolation`: the estimate of every
    /// candidate, from which `settings.interpolation` was chosen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto_estimates: Option<std::collections::BTreeMap<String, f64>>,
    /// One entry per tile of the grid, row by row.
    pub tiles: Vec<ManifestTile>,
}

impl JobManifest {
    /// The manifest as pretty-printed JSON.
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

    /// How many tiles have a committed output.
    pub fn tiles_done(&self) -> usize {
        self.tiles.iter().filter(|t| t.output_sha256.is_some()).count()
    }

    /// Direction pairs of the full BTF (directions²).
    pub fn n_pairs(&self) -> usize {
        self.directions * self.directions
    }
}

/// The commit marker of one finished tile (`done/r{row}_c{col}.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TileCommit {
    /// Grid row of the tile (0-based).
    pub row: usize,
    /// Grid column of the tile (0-based).
    pub col: usize,
    /// Key of the committed tile EXR (the accepted lease's object).
    pub output_key: String,
    /// Hex SHA-256 of the committed output.
    pub output_sha256: String,
    /// Size of the committed output in bytes.
    pub output_bytes: u64,
    /// Id of the worker that reported the tile.
    pub worker: String,
    /// How many times the tile had been leased when it was committed.
    pub attempt: u32,
}
