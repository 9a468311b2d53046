//! An exclusive claim on the coordinator's state location: two
//! coordinators on one `--state` would both run its jobs (and one would
//! undo the other's work), so a coordinator does not start without it.
//!
//! * Local state: an OS lock (`flock`) on `coordinator.lock`, released by
//!   the kernel when the process ends however it ends, so a restart after
//!   a crash takes it at once.
//! * Object-store state: a claim object created with a conditional PUT
//!   and refreshed every `stale_after / 5`; a claim not refreshed for
//!   `stale_after` is taken over (its coordinator is gone). A coordinator
//!   restarted after a crash waits up to that long.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use btfstore::StoreLocation;
use bytes::Bytes;

/// The claim's name in the state location (the lock file or the claim object).
pub const CLAIM_KEY: &str = "coordinator.lock";

/// Held for the coordinator's lifetime; dropping it releases the claim.
pub enum StateClaim {
    /// Local state: the `coordinator.lock` file, locked while it is open.
    Local(#[allow(dead_code)] std::fs::File),
    /// Object-store state: the task that refreshes the claim object, aborted
    /// when the claim is dropped.
    Object(tokio::task::JoinHandle<()>),
}

impl Drop for StateClaim {
    fn drop(&mut self) {
        if let StateClaim::Object(refresher) = self {
            refresher.abort();
        }
    }
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis() as u64
}

fn owner_id() -> String {
    let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
    format!("{}:{}:{:x}", host.trim(), std::process::id(), now_ms())
}

fn record(owner: &str) -> Bytes {
    Bytes::from(serde_json::json!({"owner": owner, "refreshed_unix_ms": now_ms()}).to_string())
}

/// Takes the claim on `state`, or fails naming who holds it.
pub async fn claim(state: &StoreLocation, stale_after: Duration) -> Result<StateClaim> {
    if let Some(dir) = state.local_path() {
        let path = dir.join(CLAIM_KEY);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {
                use std::io::Write;
                let mut f = &file;
                let _ = f.set_len(0);
                let _ = f.write_all(&record(&owner_id()));
                return Ok(StateClaim::Local(file));
            }
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                bail!(
                    "the state {} is in use by another coordinator ({}): two coordinators on one state would \
                     both run its jobs. Stop the other one, or give this one another --state",
                    state.url(),
                    holder.trim()
                )
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
    }
    let owner = owner_id();
    let started = std::time::Instant::now();
    loop {
        if state.put_if_absent(CLAIM_KEY, record(&owner)).await? {
            break;
        }
        let held = state.get_opt(CLAIM_KEY).await?.unwrap_or_default();
        let v: serde_json::Value = serde_json::from_slice(&held).unwrap_or_default();
        let age = Duration::from_millis(now_ms().saturating_sub(v["refreshed_unix_ms"].as_u64().unwrap_or(0)));
        if age > stale_after {
            tracing::warn!(holder = %v["owner"], age_s = age.as_secs_f64(), "taking over a stale state claim");
            state.delete(CLAIM_KEY).await?;
            continue;
        }
        if started.elapsed() > stale_after + Duration::from_secs(1) {
            bail!(
                "the state {} is in use by another coordinator ({}, refreshed {:.0} s ago): two coordinators \
                 on one state would both run its jobs. Stop the other one, or give this one another --state",
                state.url(),
                v["owner"],
                age.as_secs_f64()
            );
        }
        tracing::info!(holder = %v["owner"], "the state is claimed by another coordinator; waiting to see whether it is alive");
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
    let (state, every) = (state.clone(), stale_after / 5);
    let refresher = tokio::spawn(async move {
        loop {
            tokio::time::sleep(every).await;
            let held = state.get_opt(CLAIM_KEY).await.ok().flatten().unwrap_or_default();
            let v: serde_json::Value = serde_json::from_slice(&held).unwrap_or_default();
            if v["owner"].as_str().is_some_and(|o| o != owner) {
                tracing::error!(holder = %v["owner"], "another coordinator took over this state's claim");
            }
            if let Err(e) = state.put(CLAIM_KEY, record(&owner)).await {
                tracing::warn!(error = %e, "refreshing the state claim failed");
            }
        }
    });
    Ok(StateClaim::Object(refresher))
}
