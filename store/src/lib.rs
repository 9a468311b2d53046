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

/// A tile's output (edge² × pairs × 12 B in `f32`) the default tile edge
/// keeps within: a worker then holds about twice this (the values and their
/// half-float reordering), whatever the layout.
pub const TILE_OUTPUT_BUDGET: usize = 128 << 20;

/// The tile edge of a job that asks for none: the largest power of two up
/// to 64 whose output fits [`TILE_OUTPUT_BUDGET`] — 64 px for 2025 pairs,
/// 32 px for UBO2003's 6561, 16 px for UBO2014's 22801. Smaller tiles
/// also give a cluster more units of work. (Values do not depend on the
/// tile size: the kernels pad a tile's last partial pixel block.)
pub fn default_tile_edge(n_pairs: usize) -> usize {
    let mut edge = 64;
    while edge > 1 && (edge * edge) as u128 * n_pairs.max(1) as u128 * 12 > TILE_OUTPUT_BUDGET as u128 {
        edge /= 2;
    }
    edge
}

#[cfg(test)]
#[test]
fn default_tile_edges() {
    assert_eq!(default_tile_edge(45 * 45), 64);
    assert_eq!(default_tile_edge(81 * 81), 32);
    assert_eq!(default_tile_edge(151 * 151), 16);
    assert_eq!(default_tile_edge(usize::MAX / 1024), 1);
}

/// Hex BLAKE3 of a byte string (object checksums, plan hashes).
pub fn blake3_hex(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}

/// Hex SHA-256 of a byte string: the digest of version-1 manifests, kept so
/// that their outputs still verify and export ([`JobManifest::object_digest`]).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}
