//! Why a tile failed, and whether the coordinator should try it again.

use btfstore::StoreError;

/// A failed tile: fatal (a plan that cannot work however often it is
/// tried), retryable (a corrupt object that a retry may read intact, a
/// panic), or the object store's (kept typed, after the location's own
/// retries and outage budget).
#[derive(Debug, thiserror::Error)]
pub enum TileError {
    /// A failure no retry can fix.
    #[error("{0}")]
    Fatal(String),
    /// A failure another attempt may not repeat.
    #[error("{0}")]
    Retry(String),
    /// An object-store error.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl TileError {
    /// A [`Self::Fatal`] error with `message`.
    pub fn fatal(message: impl Into<String>) -> Self {
        Self::Fatal(message.into())
    }

    /// A [`Self::Retry`] error with `message`.
    pub fn retry(message: impl Into<String>) -> Self {
        Self::Retry(message.into())
    }

    /// Whether another attempt may succeed (everything but [`Self::Fatal`]).
    pub fn retryable(&self) -> bool {
        !matches!(self, Self::Fatal(_))
    }

    /// The object store was unreachable or refused the operation (not a
    /// missing or corrupt object): the coordinator waits the outage out
    /// instead of spending the tile's attempts.
    pub fn storage(&self) -> bool {
        matches!(self, Self::Store(StoreError::Storage { .. }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds() {
        assert!(!TileError::fatal("x").retryable());
        assert!(TileError::retry("x").retryable());
        let missing = TileError::from(StoreError::NotFound {
            store: "file:///s".into(),
            key: "k".into(),
        });
        assert!(missing.retryable() && !missing.storage());
        assert!(missing.to_string().contains('k'), "{missing}");
    }
}
