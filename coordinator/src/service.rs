//! The coordinator service: its shared state behind one mutex that is
//! never held across an `.await` (object-store writes happen outside it),
//! and the scheduler tick. The rest lives by what it does: the gRPC
//! handlers (`handlers.rs`), the lease book and every transition touching
//! it (`state.rs`), resuming and ingesting jobs (`recovery.rs`), and what
//! is made durable (`persist.rs`).

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use tonic::Status;

use btfstore::StoreLocation;
use proto::pb;

use crate::config::CoordinatorConfig;
use crate::state::{Failure, State};

/// The coordinator's shared state and configuration.
pub struct Shared {
    /// The coordinator's configuration.
    pub cfg: CoordinatorConfig,
    inner: Mutex<State>,
    /// Serialises manifest and job-record writes (see `flush_manifests`).
    pub(crate) writes: tokio::sync::Mutex<()>,
    /// Bounds the ingests that run at once (each holds a band of images).
    pub(crate) ingest_slots: Arc<tokio::sync::Semaphore>,
}

pub(crate) fn internal(e: impl std::fmt::Display) -> Status {
    Status::internal(e.to_string())
}

impl Shared {
    /// A coordinator's shared state with no jobs and no workers yet.
    pub fn new(cfg: CoordinatorConfig) -> Arc<Self> {
        // Distinguishes this coordinator's lease ids from an earlier one's
        // (not a secret); a failing OS generator falls back to the clock.
        let nonce = getrandom::u32().unwrap_or_else(|_| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos())
        });
        let slots = cfg.max_concurrent_ingests.max(1);
        Arc::new(Self {
            cfg,
            inner: Mutex::new(State::new(nonce)),
            writes: tokio::sync::Mutex::new(()),
            ingest_slots: Arc::new(tokio::sync::Semaphore::new(slots)),
        })
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock is a bug, but the state is plain
        // data: keep serving rather than poisoning every later request.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Opens a job's output with the configured outage budget.
    pub(crate) fn open_output(&self, url: &str) -> btfstore::Result<StoreLocation> {
        Ok(StoreLocation::open(url)?.with_outage_budget(self.cfg.store_outage_budget))
    }

    /// One scheduler tick: expire leases, drop silent workers.
    pub fn tick(&self) {
        let now = Instant::now();
        let mut state = self.lock();
        state.drop_silent_workers(now, self.cfg.heartbeat_timeout, self.cfg.store_outage_budget);
        state.expire_leases(now, self.cfg.store_outage_budget);
    }

    /// A failed lease (reported, or found by the coordinator).
    pub(crate) fn fail_lease(&self, lease_id: &str, failure: Failure, message: String) {
        self.lock()
            .fail_attempt(lease_id, failure, message, self.cfg.store_outage_budget);
    }

    /// Registered workers (for tests and status).
    pub fn worker_count(&self) -> usize {
        self.lock().workers.len()
    }

    pub(crate) fn status_of(&self, job_id: &str) -> Result<pb::JobStatusResponse, Status> {
        let inner = self.lock();
        let workers = inner.workers.len();
        inner
            .jobs
            .get(job_id)
            .map(|j| j.status(workers))
            .ok_or_else(|| Status::not_found(format!("no job {job_id:?}")))
    }
}

pub use crate::handlers::CoordinatorService;
