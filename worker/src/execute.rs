//! One tile: plan (cached) → samples (one GET, checksum-verified) →
//! operator on the worker's rayon pool → tile EXR → one PUT.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use btfio::Rect;
use btfstore::{blake3_hex, tile_input, tile_output, StoreError, StoreLocation};
use bytes::Bytes;
use proto::pb;

use crate::cache::{compile, OperatorCache};
pub use crate::error::TileError;

/// Largest tile edge a worker accepts from the wire.
pub use btfstore::MAX_TILE_EDGE;
/// Largest tile output (values × 4 bytes) a worker allocates.
pub const MAX_TILE_OUTPUT_BYTES: usize = 2 << 30;

/// What a worker keeps between tiles.
pub struct Executor {
    /// The rayon pool tiles are reconstructed on.
    pub pool: Arc<rayon::ThreadPool>,
    /// Compiled operators of recent plans.
    pub cache: OperatorCache,
    stores: Mutex<HashMap<String, StoreLocation>>,
    policy: StorePolicy,
}

/// Which stores a worker writes to, and how long it waits out an outage.
#[derive(Debug, Clone, Default)]
pub struct StorePolicy {
    /// Store URLs (canonical, see `StoreLocation::url`) a task's store must
    /// equal or lie below; empty: any store the coordinator names.
    pub allowed: Vec<String>,
    /// How long a failing store operation is retried before the tile is
    /// reported as failed for storage (the lease is kept alive meanwhile).
    pub outage_budget: std::time::Duration,
}

impl StorePolicy {
    /// Whether `url` (canonical) is one of the allowed stores or below one.
    pub fn allows(&self, url: &str) -> bool {
        self.allowed.is_empty()
            || self
                .allowed
                .iter()
                .any(|a| url == a || url.strip_prefix(a.as_str()).is_some_and(|rest| rest.starts_with('/')))
    }
}

impl Executor {
    /// An executor with `threads` reconstruction threads and the default store
    /// policy (any store, no outage budget).
    pub fn new(threads: usize) -> anyhow::Result<Self> {
        Self::with_policy(threads, StorePolicy::default())
    }

    /// An executor with `threads` reconstruction threads (at least one) and `policy`.
    pub fn with_policy(threads: usize, policy: StorePolicy) -> anyhow::Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("btf-worker-{i}"))
            .build()?;
        Ok(Self {
            pool: Arc::new(pool),
            cache: OperatorCache::default(),
            stores: Mutex::new(HashMap::new()),
            policy,
        })
    }

    fn store(&self, url: &str) -> Result<StoreLocation, TileError> {
        let mut stores = self.stores.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = stores.get(url) {
            return Ok(s.clone());
        }
        // Checked before the store is opened (opening a local path creates
        // its folder) and again after (a symlink may lead elsewhere).
        let refuse = |u: &str| {
            TileError::fatal(format!(
                "store {u} is not one this worker may write to (--allow-store: {})",
                self.policy.allowed.join(", ")
            ))
        };
        let lexical = StoreLocation::lexical_url(url).map_err(|e| TileError::fatal(e.to_string()))?;
        if !self.policy.allows(&lexical) {
            return Err(refuse(&lexical));
        }
        let s = StoreLocation::open(url)
            .map_err(|e| TileError::retry(e.to_string()))?
            .with_outage_budget(self.policy.outage_budget);
        if !self.policy.allows(s.url()) {
            return Err(refuse(s.url()));
        }
        stores.insert(url.to_string(), s.clone());
        Ok(s)
    }

    /// Runs one tile task to a `TileDone` report.
    pub async fn execute(&self, task: &pb::TileTask) -> Result<pb::TileDone, TileError> {
        if task.width == 0
            || task.height == 0
            || task.width as usize > MAX_TILE_EDGE
            || task.height as usize > MAX_TILE_EDGE
        {
            return Err(TileError::fatal(format!(
                "tile of {}×{} px outside 1…{MAX_TILE_EDGE}",
                task.width, task.height
            )));
        }
        let rect = Rect {
            x: task.x as usize,
            y: task.y as usize,
            width: task.width as usize,
            height: task.height as usize,
        };
        let store = self.store(&task.store_url)?;
        let settings = crate::cache::parse_settings(&task.settings.clone().unwrap_or_default())?;
        let mut timings = pb::TileTimings::default();

        let t = Instant::now();
        let key = OperatorCache::key(&task.store_url, &task.plan_blake3, &settings);
        let compiled = match self.cache.get(&key) {
            Some(c) => c,
            None => {
                let text = store.get(&task.plan_key).await?;
                verify(&task.plan_key, &text, &task.plan_blake3)?;
                let text = String::from_utf8(text.to_vec())
                    .map_err(|_| TileError::fatal(format!("plan {} is not UTF-8", task.plan_key)))?;
                // A basis reconstruction's basis: fetched once per
                // (store, basis hash), like the plan, and checked.
                let basis = match &settings.basis {
                    Some(b) if !b.key.is_empty() => {
                        let bytes = store.get(&b.key).await?;
                        verify(&b.key, &bytes, &b.blake3)?;
                        Some(bytes)
                    }
                    _ => None,
                };
                let s = settings.clone();
                let c = Arc::new(
                    self.run_blocking(move || compile(&text, &s, basis.as_deref()))
                        .await?
                        .map_err(|e| TileError::fatal(format!("plan {}: {}", task.plan_key, e)))?,
                );
                self.cache.insert(key, c.clone());
                c
            }
        };
        timings.operator_s = t.elapsed().as_secs_f64();
        let n_pairs = compiled.layout.len() * compiled.layout.len();
        if rect.pixels() * n_pairs * 3 * 4 > MAX_TILE_OUTPUT_BYTES {
            return Err(TileError::fatal(format!(
                "tile {rect} × {n_pairs} pairs exceeds the {} GiB output limit",
                MAX_TILE_OUTPUT_BYTES >> 30
            )));
        }

        let t = Instant::now();
        let bytes = store.get(&task.input_key).await?;
        verify(&task.input_key, &bytes, &task.input_blake3)?;
        let n_samples = compiled.n_samples;
        let input_key = task.input_key.clone();
        let samples = self
            .run_blocking(move || tile_input::decode(&bytes, &input_key, rect, n_samples))
            .await??;
        timings.read_s = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let c = compiled.clone();
        let values = self
            .run_blocking(move || {
                let mut out = vec![0f32; rect.pixels() * n_pairs * 3];
                c.operator
                    .apply_tile(&samples.data, 3, &mut out)
                    .map(|_| out)
                    .map_err(|e| TileError::fatal(format!("tile {rect}: {e}")))
            })
            .await??;
        timings.interpolate_s = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let compression = settings.tile_compression;
        let (exr, clamped) = self
            .run_blocking(move || tile_output::encode(&values, rect.width, rect.height, n_pairs, compression))
            .await??;
        timings.encode_s = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let output_blake3 = blake3_hex(&exr);
        let output_bytes = exr.len() as u64;
        // One atomic PUT to the tile's own key: a retried tile replaces its
        // object whole; no reader ever sees a torn one.
        store.put(&task.output_key, Bytes::from(exr)).await?;
        timings.write_s = t.elapsed().as_secs_f64();
        if clamped > 0 {
            tracing::warn!(tile = %rect, clamped, "values beyond the half-float range were clamped");
        }
        Ok(pb::TileDone {
            output_key: task.output_key.clone(),
            output_blake3,
            output_bytes,
            timings: Some(timings),
            clamped_values: clamped as u64,
        })
    }

    /// Runs CPU work on the worker's rayon pool, off the async runtime.
    async fn run_blocking<T: Send + 'static>(&self, f: impl FnOnce() -> T + Send + 'static) -> Result<T, TileError> {
        let pool = self.pool.clone();
        tokio::task::spawn_blocking(move || pool.install(f))
            .await
            .map_err(|e| TileError::retry(format!("tile computation panicked: {e}")))
    }
}

fn verify(key: &str, bytes: &[u8], expected: &str) -> Result<(), TileError> {
    let found = blake3_hex(bytes);
    if found != expected {
        return Err(StoreError::Checksum {
            key: key.into(),
            expected: expected.into(),
            found,
        }
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_worker_writes_only_where_it_is_allowed() {
        let dir = tempfile::tempdir().unwrap();
        let allowed = StoreLocation::open(dir.path().join("jobs").to_str().unwrap())
            .unwrap()
            .url()
            .to_string();
        let exec = Executor::with_policy(
            1,
            StorePolicy {
                allowed: vec![allowed.clone()],
                outage_budget: std::time::Duration::ZERO,
            },
        )
        .unwrap();
        assert!(exec.store(&format!("{allowed}/job-1")).is_ok());
        for outside in [
            dir.path().join("jobsX").display().to_string(),
            dir.path().join("jobs/../elsewhere").display().to_string(),
            "s3://other-bucket/x".to_string(),
        ] {
            let e = exec.store(&outside).unwrap_err();
            assert!(
                !e.retryable() && e.to_string().contains("may write to"),
                "{outside}: {e}"
            );
        }
        // Refused before anything is created.
        assert!(!dir.path().join("elsewhere").exists() && !dir.path().join("jobsX").exists());
    }
}
