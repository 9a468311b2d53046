//! The worker loop: connect, register, heartbeat (own task), lease,
//! execute, report; on shutdown finish the tile in hand, then deregister.

use std::collections::HashSet;
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Result};
use tonic::Code;

use proto::pb;
use proto::{ClientTls, ClusterToken, CoordinatorClient};

use crate::execute::Executor;

/// How a worker reaches the coordinator and works.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// `host:port` (or an http/https URL) of the coordinator.
    pub coordinator: String,
    /// The cluster's shared secret.
    pub token: ClusterToken,
    /// TLS to the coordinator (None: plaintext).
    pub tls: Option<ClientTls>,
    /// Threads of the reconstruction pool.
    pub threads: usize,
    /// The worker's name, sent when it registers.
    pub name: String,
    /// Stores this worker writes to, and how long it waits out an outage.
    pub stores: crate::execute::StorePolicy,
}

/// What a worker did, returned when it stops.
#[derive(Debug, Clone, Copy, Default)]
pub struct WorkerStats {
    /// Tiles executed and reported as done.
    pub tiles_done: u64,
    /// Tiles whose execution failed (reported as failed).
    pub tiles_failed: u64,
}

#[derive(Default)]
struct Shared {
    shutdown: AtomicBool,
    reregister: AtomicBool,
    current: Mutex<Option<String>>,
    cancelled: Mutex<HashSet<String>>,
}

/// Runs a worker until `shutdown` resolves (then it finishes the tile in
/// hand, reports it, and deregisters). Fails only when the coordinator
/// refuses the token or the worker cannot start.
pub async fn run(cfg: WorkerConfig, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<WorkerStats> {
    let exec = Arc::new(Executor::with_policy(cfg.threads, cfg.stores.clone())?);
    let shared = Arc::new(Shared::default());
    let notify = Arc::new(tokio::sync::Notify::new());
    {
        let (shared, notify) = (shared.clone(), notify.clone());
        tokio::spawn(async move {
            shutdown.await;
            shared.shutdown.store(true, Ordering::SeqCst);
            notify.notify_waiters();
        });
    }
    let mut stats = WorkerStats::default();
    let mut client = match connect(&cfg, &shared, &notify).await {
        Some(c) => c,
        None => return Ok(stats),
    };
    'session: loop {
        if shared.shutdown.load(Ordering::SeqCst) {
            return Ok(stats);
        }
        let reg = match client
            .register_worker(pb::RegisterWorkerRequest {
                name: cfg.name.clone(),
                threads: cfg.threads as u32,
                max_leases: 1,
                version: env!("CARGO_PKG_VERSION").into(),
                protocol: proto::PROTOCOL_VERSION,
            })
            .await
        {
            Ok(r) => r.into_inner(),
            Err(s) if s.code() == Code::FailedPrecondition => {
                bail!(
                    "the coordinator at {} refused this worker: {}",
                    cfg.coordinator,
                    s.message()
                )
            }
            Err(s) if s.code() == Code::Unauthenticated => {
                bail!(
                    "the coordinator at {} refused this worker's token: {}",
                    cfg.coordinator,
                    s.message()
                )
            }
            Err(s) if s.message().contains("h2 protocol error") || s.message().contains("invalid HTTP version") => {
                bail!(
                    "the coordinator at {} does not speak this worker's protocol ({}): \
                     a TLS coordinator needs --tls-ca, a plaintext one must not get it",
                    cfg.coordinator,
                    s.message()
                )
            }
            Err(s) => {
                tracing::warn!(error = %s, "registering failed; retrying");
                pause(&shared, &notify, Duration::from_secs(1)).await;
                continue;
            }
        };
        let worker_id = reg.worker_id.clone();
        tracing::info!(worker = %worker_id, name = %cfg.name, threads = cfg.threads, "registered");
        shared.reregister.store(false, Ordering::SeqCst);
        let heartbeat = tokio::spawn(heartbeat_loop(
            client.clone(),
            worker_id.clone(),
            Duration::from_millis(reg.heartbeat_interval_ms.max(50) as u64),
            shared.clone(),
        ));
        loop {
            if shared.shutdown.load(Ordering::SeqCst) {
                let _ = client
                    .release_leases(pb::ReleaseLeasesRequest {
                        worker_id: worker_id.clone(),
                        lease_ids: Vec::new(),
                        deregister: true,
                    })
                    .await;
                heartbeat.abort();
                tracing::info!(worker = %worker_id, done = stats.tiles_done, "worker stopped");
                return Ok(stats);
            }
            if shared.reregister.load(Ordering::SeqCst) {
                heartbeat.abort();
                tracing::warn!(worker = %worker_id, "the coordinator no longer knows this worker; registering again");
                continue 'session;
            }
            let lease = client
                .lease_tile(pb::LeaseTileRequest {
                    worker_id: worker_id.clone(),
                })
                .await;
            let task = match lease {
                Ok(r) => {
                    let r = r.into_inner();
                    match r.task {
                        Some(t) => t,
                        None => {
                            pause(
                                &shared,
                                &notify,
                                Duration::from_millis(r.retry_after_ms.clamp(10, 5000) as u64),
                            )
                            .await;
                            continue;
                        }
                    }
                }
                Err(s) if s.code() == Code::FailedPrecondition => {
                    shared.reregister.store(true, Ordering::SeqCst);
                    continue;
                }
                Err(s) => {
                    tracing::warn!(error = %s, "leasing failed; retrying");
                    pause(&shared, &notify, Duration::from_millis(500)).await;
                    continue;
                }
            };
            *shared.current.lock().unwrap_or_else(|e| e.into_inner()) = Some(task.lease_id.clone());
            tracing::debug!(job = %task.job_id, row = task.tile_row, col = task.tile_col, attempt = task.attempt, "tile leased");
            let outcome = exec.execute(&task).await;
            if shared
                .cancelled
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .remove(&task.lease_id)
            {
                tracing::info!(lease = %task.lease_id, "lease was revoked while working; reporting anyway");
            }
            let outcome = match outcome {
                Ok(done) => {
                    stats.tiles_done += 1;
                    pb::report_tile_request::Outcome::Done(done)
                }
                Err(e) => {
                    stats.tiles_failed += 1;
                    tracing::warn!(job = %task.job_id, row = task.tile_row, col = task.tile_col, error = %e, "tile failed");
                    pb::report_tile_request::Outcome::Failed(pb::TileFailed {
                        retryable: e.retryable(),
                        message: e.to_string(),
                        storage: e.storage(),
                    })
                }
            };
            // The lease stays in the heartbeats until the report is in, so
            // a coordinator that is slow to commit (its store is down) does
            // not see it expire.
            report(
                &mut client,
                &worker_id,
                &task.lease_id,
                outcome,
                cfg.stores.outage_budget,
            )
            .await;
            *shared.current.lock().unwrap_or_else(|e| e.into_inner()) = None;
        }
    }
}

/// Connects, retrying until the coordinator is reachable or shutdown.
async fn connect(cfg: &WorkerConfig, shared: &Shared, notify: &tokio::sync::Notify) -> Option<CoordinatorClient> {
    let mut attempt = 0u32;
    loop {
        if shared.shutdown.load(Ordering::SeqCst) {
            return None;
        }
        match proto::connect(&cfg.coordinator, &cfg.token, cfg.tls.as_ref()).await {
            Ok(c) => return Some(c),
            Err(e) => {
                if attempt.is_multiple_of(10) {
                    tracing::warn!(error = %e, "coordinator not reachable yet; retrying");
                }
                attempt += 1;
                pause(shared, notify, Duration::from_millis(500)).await;
            }
        }
    }
}

async fn report(
    client: &mut CoordinatorClient,
    worker_id: &str,
    lease_id: &str,
    outcome: pb::report_tile_request::Outcome,
    budget: Duration,
) {
    let started = std::time::Instant::now();
    for attempt in 1u32.. {
        let req = pb::ReportTileRequest {
            worker_id: worker_id.into(),
            lease_id: lease_id.into(),
            outcome: Some(outcome.clone()),
        };
        match client.report_tile(req).await {
            Ok(r) => {
                if !r.into_inner().accepted {
                    tracing::info!(lease = lease_id, "report not accepted (lease expired or job ended)");
                }
                return;
            }
            Err(s) if s.code() == Code::InvalidArgument || s.code() == Code::Unauthenticated => {
                tracing::error!(lease = lease_id, error = %s, "the coordinator refused the report");
                return;
            }
            Err(s) if attempt < 5 || started.elapsed() < budget => {
                if attempt < 5 || attempt.is_multiple_of(10) {
                    tracing::warn!(lease = lease_id, attempt, error = %s, "reporting failed; retrying");
                }
                tokio::time::sleep(Duration::from_millis(200 << attempt.min(5))).await;
            }
            Err(s) => {
                tracing::warn!(lease = lease_id, attempt, error = %s, "reporting failed");
                break;
            }
        }
    }
    tracing::error!(
        lease = lease_id,
        "giving up reporting; the lease will expire and the tile be retried"
    );
}

async fn heartbeat_loop(mut client: CoordinatorClient, worker_id: String, every: Duration, shared: Arc<Shared>) {
    let mut interval = tokio::time::interval(every);
    loop {
        interval.tick().await;
        let lease_ids: Vec<String> = shared
            .current
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .cloned()
            .collect();
        match client
            .heartbeat(pb::HeartbeatRequest {
                worker_id: worker_id.clone(),
                lease_ids,
            })
            .await
        {
            Ok(r) => {
                let r = r.into_inner();
                if !r.known {
                    shared.reregister.store(true, Ordering::SeqCst);
                    return;
                }
                shared
                    .cancelled
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .extend(r.cancelled_lease_ids);
            }
            Err(s) => tracing::warn!(error = %s, "heartbeat failed"),
        }
    }
}

async fn pause(shared: &Shared, notify: &tokio::sync::Notify, d: Duration) {
    if shared.shutdown.load(Ordering::SeqCst) {
        return;
    }
    tokio::select! {
        _ = tokio::time::sleep(d) => {}
        _ = notify.notified() => {}
    }
}
