//! The errors of this crate: bad URLs and keys, missing objects, failed
//! store operations, and corrupt objects or manifests.

use thiserror::Error;

/// A `Result` whose error defaults to [`StoreError`].
pub type Result<T, E = StoreError> = std::result::Result<T, E>;

/// An error of a store URL, an object key, a store operation or an object read.
#[derive(Debug, Error)]
pub enum StoreError {
    /// A store URL that is malformed or of an unsupported kind.
    #[error("bad store URL {url:?}: {message}")]
    Url {
        /// The URL as given.
        url: String,
        /// What is wrong with it.
        message: String,
    },
    /// An object key (or job id) that fails validation.
    #[error("bad object key {key:?}: {message}")]
    Key {
        /// The refused key (possibly truncated).
        key: String,
        /// Why it was refused.
        message: String,
    },
    /// No object exists at the key.
    #[error("object {key} not found in {store}")]
    NotFound {
        /// The store's URL.
        store: String,
        /// The missing object's key.
        key: String,
    },
    /// A store operation that still failed after its retries.
    #[error("{op} {key} in {store} failed after {attempts} attempts: {source}")]
    Storage {
        /// The operation, e.g. `"reading"` or `"writing"`.
        op: &'static str,
        /// The store's URL.
        store: String,
        /// The object's key (or the listed prefix).
        key: String,
        /// Requests made before giving up.
        attempts: u32,
        /// The last error of the object store.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An object that does not decode as what it should hold (or a tile
    /// output that could not be encoded).
    #[error("object {key} is corrupt: {message}")]
    Corrupt {
        /// The object's key.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// An object whose BLAKE3 differs from the one expected.
    #[error("object {key}: checksum mismatch (expected {expected}, found {found})")]
    Checksum {
        /// The object's key.
        key: String,
        /// The expected hex BLAKE3.
        expected: String,
        /// The hex BLAKE3 of the bytes read.
        found: String,
    },
    /// A manifest that does not parse or fails its checks.
    #[error("manifest {key}: {message}")]
    Manifest {
        /// The manifest's key.
        key: String,
        /// What is wrong with it.
        message: String,
    },
}
