//! Store URLs opened as an `object_store`, with validated keys and bounded
//! retries, so every error names the store and the key.
//!
//! * a plain path or `file:///abs/path`: the local file system (the folder
//!   is created); writes go to a temporary file renamed into place, so a
//!   reader never sees a torn object;
//! * `s3://bucket/prefix`: S3 or any S3-compatible server. Endpoint,
//!   credentials and region come from the usual environment variables
//!   (`AWS_ENDPOINT_URL`, `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`,
//!   `AWS_REGION`/`AWS_DEFAULT_REGION`, `AWS_ALLOW_HTTP`); requests are
//!   path-style unless `AWS_VIRTUAL_HOSTED_STYLE_REQUEST=true`. S3 PUTs
//!   are atomic.

use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use futures::TryStreamExt;
use object_store::aws::AmazonS3Builder;
use object_store::local::LocalFileSystem;
use object_store::path::Path;
use object_store::{BackoffConfig, ObjectStore, ObjectStoreExt, PutPayload, RetryConfig};

use crate::error::{Result, StoreError};
use crate::keys;

/// Attempts per operation for errors other than "not found" (storage
/// hiccups). This is the one retry policy of a location: object_store's own
/// S3 retries are switched off (`max_retries: 0` below), so an operation
/// makes at most this many requests (it made up to 3 × 4 = 12 when both
/// retried). A location with an outage budget
/// ([`StoreLocation::with_outage_budget`]) goes on retrying beyond these
/// until the budget is spent.
const ATTEMPTS: u32 = 3;
/// The longest pause between two retries during an outage.
const MAX_RETRY_PAUSE: Duration = Duration::from_secs(2);

/// An opened store URL: the store and the key prefix inside it.
#[derive(Clone)]
pub struct StoreLocation {
    url: String,
    store: Arc<dyn ObjectStore>,
    prefix: Option<Path>,
    outage_budget: Duration,
}

impl std::fmt::Debug for StoreLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StoreLocation({})", self.url)
    }
}

fn url_error(url: &str, message: impl Into<String>) -> StoreError {
    StoreError::Url {
        url: url.into(),
        message: message.into(),
    }
}

impl StoreLocation {
    /// Opens `url` (see the module documentation for the forms).
    pub fn open(url: &str) -> Result<Self> {
        let url = url.trim();
        if url.is_empty() {
            return Err(url_error(url, "empty"));
        }
        if let Some(rest) = url.strip_prefix("s3://") {
            return Self::open_s3(url, rest);
        }
        if url.contains("://") && !url.starts_with("file://") {
            return Err(url_error(url, "only file://, s3:// and plain paths are supported"));
        }
        let path = match url.strip_prefix("file://") {
            Some(p) => {
                let parsed = url::Url::parse(url).map_err(|e| url_error(url, e.to_string()))?;
                if !p.starts_with('/') {
                    return Err(url_error(url, "a file:// URL needs an absolute path (file:///…)"));
                }
                parsed
                    .to_file_path()
                    .map_err(|_| url_error(url, "not a local file path"))?
            }
            None => std::path::PathBuf::from(url),
        };
        std::fs::create_dir_all(&path).map_err(|e| url_error(url, format!("creating the folder: {e}")))?;
        let path = path
            .canonicalize()
            .map_err(|e| url_error(url, format!("resolving the folder: {e}")))?;
        let fs = LocalFileSystem::new_with_prefix(&path).map_err(|e| url_error(url, e.to_string()))?;
        let file_url = url::Url::from_file_path(&path)
            .map_err(|_| url_error(url, "not an absolute local path"))?
            .to_string();
        Ok(Self {
            url: file_url.trim_end_matches('/').to_string(),
            store: Arc::new(fs),
            prefix: None,
            outage_budget: Duration::ZERO,
        })
    }

    /// The canonical URL `open` would give, worked out without touching the
    /// store or creating a folder: local paths made absolute with `.` and
    /// `..` resolved lexically (symlinks are not followed; check the
    /// opened location's [`url`](Self::url) again for those).
    pub fn lexical_url(url: &str) -> Result<String> {
        let url = url.trim();
        if url.starts_with("s3://") {
            return Ok(url.trim_end_matches('/').to_string());
        }
        let path = match url.strip_prefix("file://") {
            Some(_) => url::Url::parse(url)
                .ok()
                .and_then(|u| u.to_file_path().ok())
                .ok_or_else(|| url_error(url, "not a local file URL"))?,
            None if url.contains("://") || url.is_empty() => return Err(url_error(url, "not a store URL")),
            None => std::path::PathBuf::from(url),
        };
        let abs = if path.is_absolute() {
            path
        } else {
            std::env::current_dir()
                .map_err(|e| url_error(url, e.to_string()))?
                .join(path)
        };
        let mut clean = std::path::PathBuf::from("/");
        for c in abs.components() {
            match c {
                std::path::Component::ParentDir => {
                    clean.pop();
                }
                std::path::Component::Normal(p) => clean.push(p),
                _ => {}
            }
        }
        Ok(url::Url::from_file_path(&clean)
            .map_err(|_| url_error(url, "not an absolute local path"))?
            .to_string()
            .trim_end_matches('/')
            .to_string())
    }

    fn open_s3(url: &str, rest: &str) -> Result<Self> {
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        if bucket.is_empty() {
            return Err(url_error(url, "no bucket"));
        }
        let prefix = prefix.trim_end_matches('/');
        if !prefix.is_empty() {
            keys::validate(prefix).map_err(|e| url_error(url, format!("prefix: {e}")))?;
        }
        let mut builder = AmazonS3Builder::from_env()
            .with_bucket_name(bucket)
            // One retry policy: `retrying` below (ATTEMPTS, the outage
            // budget, "not found" never retried), for S3 and local files alike.
            .with_retry(RetryConfig {
                backoff: BackoffConfig::default(),
                max_retries: 0,
                retry_timeout: Duration::from_secs(20),
            });
        let endpoint = std::env::var("AWS_ENDPOINT_URL")
            .or_else(|_| std::env::var("AWS_ENDPOINT"))
            .ok();
        if let Some(ep) = &endpoint {
            builder = builder.with_endpoint(ep.clone());
            if ep.starts_with("http://") {
                builder = builder.with_allow_http(true);
            }
        }
        let virtual_hosted = std::env::var("AWS_VIRTUAL_HOSTED_STYLE_REQUEST").is_ok_and(|v| v == "true" || v == "1");
        builder = builder.with_virtual_hosted_style_request(virtual_hosted);
        if std::env::var("AWS_REGION").is_err() && std::env::var("AWS_DEFAULT_REGION").is_err() {
            builder = builder.with_region("us-east-1");
        }
        let store = builder.build().map_err(|e| url_error(url, e.to_string()))?;
        Ok(Self {
            url: url.trim_end_matches('/').to_string(),
            store: Arc::new(store),
            prefix: (!prefix.is_empty()).then(|| Path::from(prefix)),
            outage_budget: Duration::ZERO,
        })
    }

    /// The URL in canonical form: local paths (plain, `file://`, with `.`
    /// or `..` segments or symlinks) resolved to one `file:///abs` URL, S3
    /// URLs without a trailing slash. Two spellings of one folder compare
    /// equal.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The folder of a local-file-system location (`None` for S3).
    pub fn local_path(&self) -> Option<std::path::PathBuf> {
        if !self.url.starts_with("file://") {
            return None;
        }
        url::Url::parse(&self.url).ok()?.to_file_path().ok()
    }

    /// The same location, retrying failed operations (other than "not
    /// found") for up to `budget` before giving up: a store that is down or
    /// read-only for a while pauses the work instead of failing it.
    pub fn with_outage_budget(mut self, budget: Duration) -> Self {
        self.outage_budget = budget;
        self
    }

    /// The same location with the default, short retry (no outage budget):
    /// for checks that should fail at once, and for writes that are
    /// retried at a higher level anyway.
    pub fn impatient(&self) -> Self {
        self.clone().with_outage_budget(Duration::ZERO)
    }

    /// A location below this one (`s3://b/p` + `job` → `s3://b/p/job`).
    pub fn child(&self, sub: &str) -> Result<Self> {
        keys::validate(sub)?;
        Ok(Self {
            url: format!("{}/{sub}", self.url),
            store: self.store.clone(),
            prefix: Some(self.path(sub)?),
            outage_budget: self.outage_budget,
        })
    }

    fn path(&self, key: &str) -> Result<Path> {
        keys::validate(key)?;
        let rel = Path::parse(key).map_err(|e| StoreError::Key {
            key: key.into(),
            message: e.to_string(),
        })?;
        Ok(match &self.prefix {
            Some(p) => Path::from_iter(p.parts().chain(rel.parts())),
            None => rel,
        })
    }

    fn storage_error(&self, op: &'static str, key: &str, attempts: u32, source: object_store::Error) -> StoreError {
        match source {
            object_store::Error::NotFound { .. } => StoreError::NotFound {
                store: self.url.clone(),
                key: key.into(),
            },
            source => StoreError::Storage {
                op,
                store: self.url.clone(),
                key: key.into(),
                attempts,
                source: Box::new(source),
            },
        }
    }

    async fn retrying<T, F, Fut>(&self, op: &'static str, key: &str, mut f: F) -> Result<T>
    where
        F: FnMut() -> Fut,
        Fut: std::future::Future<Output = object_store::Result<T>>,
    {
        let mut attempt = 1;
        let started = std::time::Instant::now();
        loop {
            match f().await {
                Ok(v) => return Ok(v),
                Err(e @ (object_store::Error::NotFound { .. } | object_store::Error::AlreadyExists { .. })) => {
                    return Err(self.storage_error(op, key, attempt, e))
                }
                Err(e) if attempt >= ATTEMPTS && started.elapsed() >= self.outage_budget => {
                    return Err(self.storage_error(op, key, attempt, e))
                }
                Err(e) => {
                    if attempt < ATTEMPTS || attempt.is_multiple_of(10) {
                        tracing::warn!(store = %self.url, key, attempt, error = %e, "{op} failed; retrying");
                    }
                    let pause = Duration::from_millis(100 << attempt.min(5)).min(MAX_RETRY_PAUSE);
                    tokio::time::sleep(pause).await;
                    attempt += 1;
                }
            }
        }
    }

    /// Reads a whole object.
    pub async fn get(&self, key: &str) -> Result<Bytes> {
        let path = self.path(key)?;
        self.retrying("reading", key, || async { self.store.get(&path).await?.bytes().await })
            .await
    }

    /// Reads an object, or `None` if it does not exist.
    pub async fn get_opt(&self, key: &str) -> Result<Option<Bytes>> {
        match self.get(key).await {
            Ok(b) => Ok(Some(b)),
            Err(StoreError::NotFound { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Writes a whole object atomically (replacing any previous one).
    pub async fn put(&self, key: &str, bytes: Bytes) -> Result<()> {
        let path = self.path(key)?;
        self.retrying("writing", key, || {
            let payload = PutPayload::from(bytes.clone());
            let path = path.clone();
            async move { self.store.put(&path, payload).await.map(|_| ()) }
        })
        .await
    }

    /// Writes an object only if none exists at `key` (a conditional PUT);
    /// `Ok(false)` when one does.
    pub async fn put_if_absent(&self, key: &str, bytes: Bytes) -> Result<bool> {
        let path = self.path(key)?;
        let r = self
            .retrying("creating", key, || {
                let payload = PutPayload::from(bytes.clone());
                let path = path.clone();
                async move {
                    self.store
                        .put_opts(&path, payload, object_store::PutMode::Create.into())
                        .await
                        .map(|_| ())
                }
            })
            .await;
        match r {
            Ok(()) => Ok(true),
            Err(StoreError::Storage { source, .. })
                if matches!(
                    source.downcast_ref::<object_store::Error>(),
                    Some(object_store::Error::AlreadyExists { .. })
                ) =>
            {
                Ok(false)
            }
            Err(e) => Err(e),
        }
    }

    /// An object's size, or `None` if it does not exist.
    pub async fn size(&self, key: &str) -> Result<Option<u64>> {
        let path = self.path(key)?;
        match self.retrying("checking", key, || self.store.head(&path)).await {
            Ok(m) => Ok(Some(m.size)),
            Err(StoreError::NotFound { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Whether an object exists at `key`.
    pub async fn exists(&self, key: &str) -> Result<bool> {
        Ok(self.size(key).await?.is_some())
    }

    /// Keys (relative to this location) of the objects below `prefix`.
    pub async fn list(&self, prefix: &str) -> Result<Vec<String>> {
        Ok(self.list_sizes(prefix).await?.into_iter().map(|(k, _)| k).collect())
    }

    /// Every object of this location: keys and sizes.
    pub async fn list_all(&self) -> Result<Vec<(String, u64)>> {
        self.list_below(None, "").await
    }

    /// Keys (relative to this location) and sizes of the objects below `prefix`.
    pub async fn list_sizes(&self, prefix: &str) -> Result<Vec<(String, u64)>> {
        let path = self.path(prefix)?;
        self.list_below(Some(path), prefix).await
    }

    async fn list_below(&self, path: Option<Path>, prefix: &str) -> Result<Vec<(String, u64)>> {
        let path = match (path, &self.prefix) {
            (Some(p), _) => Some(p),
            (None, p) => p.clone(),
        };
        let base: Vec<String> = self
            .prefix
            .iter()
            .flat_map(|p| p.parts())
            .map(|p| p.as_ref().to_string())
            .collect();
        let metas: Vec<_> = self
            .retrying("listing", prefix, || {
                self.store.list(path.as_ref()).try_collect::<Vec<_>>()
            })
            .await?;
        Ok(metas
            .into_iter()
            .map(|m| {
                let parts: Vec<String> = m.location.parts().map(|p| p.as_ref().to_string()).collect();
                (parts[base.len().min(parts.len())..].join("/"), m.size)
            })
            .collect())
    }

    /// Deletes an object; a missing one is not an error.
    pub async fn delete(&self, key: &str) -> Result<()> {
        let path = self.path(key)?;
        match self.retrying("deleting", key, || self.store.delete(&path)).await {
            Ok(()) | Err(StoreError::NotFound { .. }) => Ok(()),
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn local_round_trip_list_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let loc = StoreLocation::open(dir.path().to_str().unwrap()).unwrap();
        let job = loc.child("job-1").unwrap();
        job.put("tiles/r0_c0.exr", Bytes::from_static(b"abc")).await.unwrap();
        job.put("tiles/r0_c1.exr", Bytes::from_static(b"de")).await.unwrap();
        assert_eq!(&job.get("tiles/r0_c0.exr").await.unwrap()[..], b"abc");
        assert!(dir.path().join("job-1/tiles/r0_c1.exr").is_file());
        let mut listed = job.list("tiles").await.unwrap();
        listed.sort();
        assert_eq!(listed, ["tiles/r0_c0.exr", "tiles/r0_c1.exr"]);
        assert!(job.exists("tiles/r0_c1.exr").await.unwrap());
        assert!(job.get_opt("missing.json").await.unwrap().is_none());
        let err = job.get("missing.json").await.unwrap_err().to_string();
        assert!(err.contains("missing.json") && err.contains("job-1"), "{err}");
        assert!(job.get("../escape").await.is_err());
        job.delete("tiles/r0_c0.exr").await.unwrap();
        assert!(!job.exists("tiles/r0_c0.exr").await.unwrap());
        // A file:// URL names the same folder.
        let same = StoreLocation::open(&format!("file://{}", dir.path().display())).unwrap();
        assert_eq!(
            &same.child("job-1").unwrap().get("tiles/r0_c1.exr").await.unwrap()[..],
            b"de"
        );
    }

    #[test]
    fn bad_urls_are_refused() {
        for bad in ["", "http://x/y", "s3://", "s3://bucket/../x", "file://relative"] {
            assert!(StoreLocation::open(bad).is_err(), "{bad:?} accepted");
        }
    }
}
