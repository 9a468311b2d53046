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
/// The `format_version` this crate writes. Version 2 (2026-12-17): object
/// digests are BLAKE3 (`*_blake3`), about 4× (SHA-NI) to 20× (no SHA-NI)
/// faster than the SHA-256 of version 1 (`*_sha256`), which the cluster
/// computed three times per tile output. Version-1 manifests are still read
/// (their outputs export, verified with SHA-256, [`JobManifest::object_digest`]);
/// the coordinator does not resume a running version-1 job.
pub const FORMAT_VERSION: u32 = 2;

/// The oldest `format_version` this crate reads.
pub const OLDEST_FORMAT_VERSION: u32 = 1;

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
    /// Hex digest of the basis object at `key` (see [`JobManifest::object_digest`]).
    #[serde(default, alias = "sha256")]
    pub blake3: String,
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
    /// Hex digest of the tile input object (see [`JobManifest::object_digest`]).
    #[serde(alias = "input_sha256")]
    pub input_blake3: String,
    /// Key of the tile's EXR: the committed lease's object once the tile is done.
    pub output_key: String,
    /// Hex digest of the committed output, set once it is committed (see
    /// [`JobManifest::object_digest`]).
    #[serde(default, alias = "output_sha256")]
    pub output_blake3: Option<String>,
    /// Size of the committed output in bytes (0 until committed).
    #[serde(default)]
    pub output_bytes: u64,
}

/// A job's manifest (`manifest.json`); see the module documentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobManifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`] when written by this crate; read from
    /// [`OLDEST_FORMAT_VERSION`] on.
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
    /// Hex digest of the plan object (see [`JobManifest::object_digest`]).
    #[serde(alias = "plan_sha256")]
    pub plan_blake3: String,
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
        if m.format != FORMAT || !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&m.format_version) {
            return Err(bad(format!(
                "format {:?} version {} (expected {FORMAT:?} version {OLDEST_FORMAT_VERSION} to {FORMAT_VERSION})",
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

    /// Hex digest of an object of this job, by the algorithm of the
    /// manifest's version: SHA-256 for version 1, BLAKE3 since version 2.
    /// Every digest the manifest and its commit markers hold is of this kind.
    pub fn object_digest(&self, bytes: &[u8]) -> String {
        if self.format_version == 1 {
            crate::sha256_hex(bytes)
        } else {
            crate::blake3_hex(bytes)
        }
    }

    /// The name of [`Self::object_digest`]'s algorithm, for messages.
    pub fn digest_name(&self) -> &'static str {
        if self.format_version == 1 {
            "SHA-256"
        } else {
            "BLAKE3"
        }
    }

    /// How many tiles have a committed output.
    pub fn tiles_done(&self) -> usize {
        self.tiles.iter().filter(|t| t.output_blake3.is_some()).count()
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
    /// Hex digest of the committed output (the algorithm of the job's
    /// manifest, [`JobManifest::object_digest`]).
    #[serde(alias = "output_sha256")]
    pub output_blake3: String,
    /// Size of the committed output in bytes.
    pub output_bytes: u64,
    /// Id of the worker that reported the tile.
    pub worker: String,
    /// How many times the tile had been leased when it was committed.
    pub attempt: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A manifest of `version` with the digest fields named `digest_suffix`.
    fn manifest_json(version: u32, digest_suffix: &str, digest: &str) -> String {
        format!(
            r#"{{"format": "btf-cluster-manifest", "format_version": {version}, "software_version": "0.1.0",
            "job_id": "j", "state": "succeeded", "layout": "ubo2003", "directions": 81,
            "image_width": 2, "image_height": 2, "tile_size": 2, "grid_rows": 1, "grid_cols": 1,
            "plan_key": "runs/j/plan.json", "plan_{digest_suffix}": "{digest}", "pairs_planned": 3,
            "settings": {{"interpolation": "cubic", "outside_hull": "error", "clamp": "local",
            "tile_compression": "rle"}}, "max_attempts": 2, "tile_encoding": "", "input": "in.zip",
            "ingest_s": 0.1, "tiles": [{{"row": 0, "col": 0, "x": 0, "y": 0, "width": 2, "height": 2,
            "input_key": "runs/j/input/r0_c0.tile", "input_{digest_suffix}": "{digest}",
            "output_key": "runs/j/tiles/r0_c0.exr", "output_{digest_suffix}": "{digest}", "output_bytes": 5}}]}}"#
        )
    }

    #[test]
    fn digests_follow_the_manifest_version() {
        let object = b"tile bytes";
        // Version 1 (SHA-256, `*_sha256` fields) is still read, and its
        // digests are checked as SHA-256: a finished job of an earlier
        // version exports.
        let sha = crate::sha256_hex(object);
        let v1 = JobManifest::from_json(manifest_json(1, "sha256", &sha).as_bytes(), "m").unwrap();
        assert_eq!(v1.tiles[0].output_blake3.as_deref(), Some(sha.as_str()));
        assert_eq!(v1.object_digest(object), sha);
        assert_eq!(v1.digest_name(), "SHA-256");
        // Version 2 is BLAKE3.
        let b3 = crate::blake3_hex(object);
        let v2 = JobManifest::from_json(manifest_json(2, "blake3", &b3).as_bytes(), "m").unwrap();
        assert_eq!(v2.object_digest(object), b3);
        assert_eq!(v2.plan_blake3, b3);
        assert_ne!(b3, sha);
        // Versions outside the range are refused, naming the range.
        let e = JobManifest::from_json(manifest_json(3, "blake3", &b3).as_bytes(), "m").unwrap_err();
        assert!(e.to_string().contains("version 3 (expected"), "{e}");
        let e = JobManifest::from_json(manifest_json(0, "blake3", &b3).as_bytes(), "m").unwrap_err();
        assert!(e.to_string().contains("version 1 to 2"), "{e}");
    }

    #[test]
    fn digest_functions_match_published_vectors() {
        // FIPS 180-2 and the BLAKE3 reference test vector of the empty input.
        assert_eq!(
            crate::sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            crate::blake3_hex(b""),
            "af1349b9f5f9a1a6a0404dea36dcc9499bcb25c9adc112b7cc9a93cae41f3262"
        );
    }
}
