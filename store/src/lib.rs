//! `btfstore`: how a job lives in object storage, shared by the
//! coordinator (which writes the plan, the tile inputs and the manifest)
//! and the workers (which read tile inputs and write tile EXRs).
//!
//! * [`location`]: store URLs (`file://`, a plain path, `s3://bucket/prefix`)
//!   opened as an `object_store`, with validated keys and bounded retries;
//! * [`keys`]: the key layout of a job;
//! * [`manifest`]: the job manifest JSON;
//! * [`tile_input`]: a tile's measured samples as one object (one GET);
//! * [`tile_output`]: a tile's reconstruction as one half-float EXR.

pub mod error;
pub mod keys;
#[cfg(feature = "object-store")]
pub mod location;
pub mod manifest;
pub mod tile_input;
pub mod tile_output;

pub use error::{Result, StoreError};
#[cfg(feature = "object-store")]
pub use location::StoreLocation;
pub use manifest::{JobManifest, ManifestTile};

/// Hex SHA-256 of a byte string (object checksums, plan hashes).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}
