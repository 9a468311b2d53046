use thiserror::Error;

pub type Result<T, E = StoreError> = std::result::Result<T, E>;

#[derive(Debug, Error)]
pub enum StoreError {
    #[error("bad store URL {url:?}: {message}")]
    Url { url: String, message: String },
    #[error("bad object key {key:?}: {message}")]
    Key { key: String, message: String },
    #[error("object {key} not found in {store}")]
    NotFound { store: String, key: String },
    #[error("{op} {key} in {store} failed after {attempts} attempts: {source}")]
    Storage {
        op: &'static str,
        store: String,
        key: String,
        attempts: u32,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("object {key} is corrupt: {message}")]
    Corrupt { key: String, message: String },
    #[error("object {key}: checksum mismatch (expected {expected}, found {found})")]
    Checksum {
        key: String,
        expected: String,
        found: String,
    },
    #[error("manifest {key}: {message}")]
    Manifest { key: String, message: String },
}
