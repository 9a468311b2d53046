//! The coordinator's settings (the `btf coordinator` flags).

use std::time::Duration;

use btfstore::StoreLocation;

/// Coordinator settings (the `btf coordinator` flags).
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// Where job records live (`jobs/<id>.json`); a restarted coordinator
    /// with the same state location resumes unfinished jobs. `None`: jobs
    /// live only as long as the process (the embedded cluster).
    pub state: Option<StoreLocation>,
    /// Workers heartbeat this often…
    pub heartbeat_interval: Duration,
    /// …and lose their leases after this long without one.
    pub heartbeat_timeout: Duration,
    /// A lease not extended by a heartbeat expires after this long.
    pub lease_timeout: Duration,
    /// No lease lives longer than this, heartbeats or not (a hung worker).
    pub max_lease_lifetime: Duration,
    /// First retry delay after a failed attempt; doubles per attempt.
    pub retry_backoff: Duration,
    /// The longest retry delay (the doubling stops there).
    pub max_retry_backoff: Duration,
    /// How often lease deadlines, lost workers and dirty manifests are checked.
    pub tick: Duration,
    /// Memory for one ingest band (the tile rows read together).
    pub ingest_band_bytes: usize,
    /// How long an unreachable or failing object store pauses a job (its
    /// ingest, commits, resume, and tiles whose workers report storage
    /// trouble) before the job fails. Faults found at submit (no such
    /// bucket, no permission) fail at once.
    pub store_outage_budget: Duration,
    /// Leases one worker may hold at once (whatever it asks for).
    pub max_leases_per_worker: usize,
    /// Ingests that run at once; later jobs wait in the ingesting state.
    pub max_concurrent_ingests: usize,
    /// An object-store state claim not refreshed for this long belongs to
    /// a coordinator that is gone (see `claim`).
    pub state_claim_stale_after: Duration,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        Self {
            state: None,
            heartbeat_interval: Duration::from_millis(1000),
            heartbeat_timeout: Duration::from_secs(6),
            lease_timeout: Duration::from_secs(30),
            max_lease_lifetime: Duration::from_secs(30 * 60),
            retry_backoff: Duration::from_millis(200),
            max_retry_backoff: Duration::from_secs(10),
            tick: Duration::from_millis(200),
            // With the workers of an embedded cluster in the same process this
            // keeps a 256² UBO2003 job under 1 GiB (1019 MiB peak at 512 MiB).
            ingest_band_bytes: 256 << 20,
            store_outage_budget: Duration::from_secs(300),
            max_leases_per_worker: 4,
            max_concurrent_ingests: 2,
            state_claim_stale_after: Duration::from_secs(15),
        }
    }
}
