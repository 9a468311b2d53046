//! `btfstore`: how a job lives in object storage, shared by the
//! coordinator (which writes the plan, the tile inputs and the manifest)
//! and the workers (which read tile inputs and write tile EXRs).
//!
//! * [`location`]: store URLs (`file://`, a plain path, `s3://bucket/prefix`)
//!   opened as an `object_store`, with validated keys and bounded retries;
//! * [`keys`]: the key layout of a job;
//! * [`manifest`]: the job manifest JSON;
//! * [`tile_input`]: a tile's measured samples as one object (one GET);
//! * [`tile_output`]: a tile's reconstruction as one half-float EXR;
//! * `wire` (feature `wire`): the one conversion of the reconstruction
//!   settings to and from the gRPC messages.

#![warn(missing_docs)]
pub mod error;
pub mod keys;
#[cfg(feature = "object-store")]
pub mod location;
pub mod manifest;
pub mod tile_input;
pub mod tile_output;
#[cfg(feature = "wire")]
pub mod wire;

pub use error::{Result, StoreError};
#[cfg(feature = "object-store")]
pub use location::StoreLocation;
pub use manifest::{JobManifest, ManifestTile, ReconstructionSettings};

/// Largest tile edge in pixels, for the coordinator (which refuses larger
/// tiles at submission) and the workers (which refuse them from the wire):
/// a tile's output holds edge² × pairs × 3 values, and 256² × 6561 × 12 B
/// ≈ 5 GB is already more than a worker wants.
pub const MAX_TILE_EDGE: usize = 256;

/// Hex SHA-256 of a byte string (object checksums, plan hashes).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}
