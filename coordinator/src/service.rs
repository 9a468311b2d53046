//! The gRPC service: workers register, heartbeat, lease and report tiles;
//! clients submit, watch and cancel jobs. State sits behind one mutex that
//! is never held across an `.await`; object-store writes happen outside it.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use bytes::Bytes;
use tonic::{Request, Response, Status};

use btfstore::manifest::TileCommit;
use btfstore::{keys, StoreLocation};
use proto::pb;

use crate::config::CoordinatorConfig;
use crate::job::{self, Job, JobPhase};
use crate::scheduler::AttemptOutcome;
use crate::spec::{settings_to_wire, JobSpec};

#[derive(Debug)]
struct WorkerInfo {
    name: String,
    max_leases: usize,
    last_seen: Instant,
}

#[derive(Debug, Clone)]
struct LeaseRef {
    job_id: String,
    tile: usize,
    worker_id: String,
    /// The key this attempt writes (its own: see `keys::tile_output_attempt`).
    output_key: String,
}

#[derive(Debug, Default)]
struct Inner {
    jobs: BTreeMap<String, Job>,
    workers: HashMap<String, WorkerInfo>,
    leases: HashMap<String, LeaseRef>,
    next_id: u64,
}

impl Inner {
    fn id(&mut self, prefix: &str) -> String {
        self.next_id += 1;
        let t = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_millis();
        format!("{prefix}-{t:x}-{}", self.next_id)
    }

    /// Drops every lease of a job (it ended); their workers are told to
    /// abandon them at the next heartbeat.
    fn drop_job_leases(&mut self, job_id: &str) {
        self.leases.retain(|_, l| l.job_id != job_id);
    }

    /// A failed attempt; ends the job when the tile is out of attempts.
    fn fail_attempt(&mut self, lease_id: &str, retryable: bool, message: String) {
        let Some(lease) = self.leases.remove(lease_id) else {
            return;
        };
        let Some(job) = self.jobs.get_mut(&lease.job_id) else {
            return;
        };
        let (Some(table), Some(manifest)) = (job.table.as_mut(), job.manifest.as_ref()) else {
            return;
        };
        let t = &manifest.tiles[lease.tile];
        let tile_name = format!(
            "tile r{} c{} (x {}, y {}, {}×{} px)",
            t.row, t.col, t.x, t.y, t.width, t.height
        );
        match table.fail(lease.tile, lease_id, retryable, message.clone(), Instant::now()) {
            AttemptOutcome::Retry { after } => {
                tracing::warn!(job = %lease.job_id, tile = %tile_name, error = %message, ?after, "attempt failed; retrying")
            }
            AttemptOutcome::Exhausted => {
                let attempts = table.tiles[lease.tile].attempts;
                let msg = format!(
                    "{tile_name} failed after {attempts} attempt{}{}: {message}",
                    if attempts == 1 { "" } else { "s" },
                    if retryable { "" } else { " (not retryable)" }
                );
                tracing::error!(job = %lease.job_id, "{msg}");
                job.finish(JobPhase::Failed, msg);
                let id = lease.job_id.clone();
                self.drop_job_leases(&id);
            }
            AttemptOutcome::Stale => {}
        }
    }
}

/// The coordinator's shared state and configuration.
pub struct Shared {
    pub cfg: CoordinatorConfig,
    inner: Mutex<Inner>,
    /// Serialises manifest and job-record writes (see `flush_manifests`).
    writes: tokio::sync::Mutex<()>,
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis() as u64
}

fn internal(e: impl std::fmt::Display) -> Status {
    Status::internal(e.to_string())
}

impl Shared {
    pub fn new(cfg: CoordinatorConfig) -> Arc<Self> {
        Arc::new(Self {
            cfg,
            inner: Mutex::new(Inner::default()),
            writes: tokio::sync::Mutex::new(()),
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock is a bug, but the state is plain
        // data: keep serving rather than poisoning every later request.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Resumes the unfinished jobs recorded in the state store. A job
    /// recorded as ended (`jobs/<id>.ended`) is listed, not resumed; a job
    /// whose store cannot be read is listed as failed with the reason, and
    /// the others go on.
    pub async fn resume(self: &Arc<Self>) -> anyhow::Result<()> {
        let Some(state) = self.cfg.state.clone() else {
            return Ok(());
        };
        let records = state.list("jobs").await?;
        for key in records.iter().filter(|k| k.ends_with(".json")) {
            let bytes = state.get(key).await?;
            let spec: JobSpec = match serde_json::from_slice(&bytes) {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!(key, error = %e, "ignoring an unreadable job record");
                    continue;
                }
            };
            let location = match StoreLocation::open(&spec.output) {
                Ok(l) => l,
                Err(e) => {
                    tracing::error!(key, error = %e, "cannot open the job's output; not resumed");
                    continue;
                }
            };
            let id = spec.job_id.clone();
            let ended = state.get_opt(&format!("jobs/{id}.ended")).await?;
            let loaded = async {
                let manifest = job::load_manifest(&location).await?.filter(|m| m.job_id == id);
                let commits = match &manifest {
                    Some(m) => job::read_commits(&location, m).await?,
                    None => Vec::new(),
                };
                anyhow::Ok((manifest, commits))
            }
            .await;
            let mut ingest = false;
            {
                let mut inner = self.lock();
                inner.next_id += 1;
                let seq = inner.next_id;
                let mut job = Job::new(spec, location, seq);
                match (ended, loaded) {
                    (Some(record), _) => {
                        let r: serde_json::Value = serde_json::from_slice(&record).unwrap_or_default();
                        let phase = match r["phase"].as_str() {
                            Some("succeeded") => JobPhase::Succeeded,
                            Some("cancelled") => JobPhase::Cancelled,
                            _ => JobPhase::Failed,
                        };
                        job.finish(phase, r["message"].as_str().unwrap_or_default().to_string());
                        job.ended_recorded = true;
                        job.written = job.version;
                    }
                    (None, Ok((Some(m), commits))) => {
                        job.start_running(m, &commits, &self.cfg);
                        tracing::info!(job = %id, restored = job.restored, phase = ?job.phase, "resumed job");
                    }
                    (None, Ok((None, _))) => ingest = true,
                    (None, Err(e)) => {
                        let msg = format!("cannot resume: {e:#}");
                        tracing::error!(job = %id, "{msg}");
                        job.finish(JobPhase::Failed, msg);
                    }
                }
                inner.jobs.insert(id.clone(), job);
            }
            if ingest {
                tracing::info!(job = %id, "resuming job: its ingest had not finished; ingesting again");
                self.clone().spawn_ingest(id);
            }
        }
        Ok(())
    }

    fn spawn_ingest(self: Arc<Self>, job_id: String) {
        let me = self.clone();
        let id = job_id.clone();
        let task = tokio::spawn(async move {
            let (spec, location) = {
                let inner = self.lock();
                let Some(j) = inner.jobs.get(&job_id) else { return };
                (j.spec.clone(), j.location.clone())
            };
            let me = self.clone();
            let id = job_id.clone();
            let result = async {
                // Nothing of an earlier job at this output may be taken for ours.
                location.delete(keys::MANIFEST).await?;
                job::clear_commits(&location).await?;
                crate::ingest::ingest(&spec, &location, self.cfg.ingest_band_bytes, move |f| {
                    if let Some(j) = me.lock().jobs.get_mut(&id) {
                        j.ingest_progress = f;
                    }
                })
                .await
            }
            .await;
            let mut inner = self.lock();
            let Some(job) = inner.jobs.get_mut(&job_id) else { return };
            if job.phase != JobPhase::Ingesting {
                return; // cancelled meanwhile
            }
            match result {
                Ok(manifest) => job.start_running(manifest, &[], &self.cfg),
                Err(e) => {
                    let msg = format!("ingest failed: {e:#}");
                    tracing::error!(job = %job_id, "{msg}");
                    job.finish(JobPhase::Failed, msg);
                }
            }
            job.ingest_task = None;
        });
        let mut inner = me.lock();
        if let Some(j) = inner.jobs.get_mut(&id) {
            if j.phase == JobPhase::Ingesting {
                j.ingest_task = Some(task.abort_handle());
            }
        }
    }

    /// One scheduler tick: expire leases, drop silent workers.
    pub fn tick(&self) {
        let now = Instant::now();
        let mut inner = self.lock();
        let timeout = self.cfg.heartbeat_timeout;
        let lost: Vec<String> = inner
            .workers
            .iter()
            .filter(|(_, w)| now.duration_since(w.last_seen) > timeout)
            .map(|(id, _)| id.clone())
            .collect();
        for id in lost {
            let w = inner.workers.remove(&id).expect("listed above");
            let leases: Vec<String> = inner
                .leases
                .iter()
                .filter(|(_, l)| l.worker_id == id)
                .map(|(k, _)| k.clone())
                .collect();
            tracing::warn!(worker = %id, name = %w.name, leases = leases.len(), "worker stopped heartbeating; its leases are retried");
            for lease in leases {
                inner.fail_attempt(&lease, true, format!("worker {} ({id}) stopped heartbeating", w.name));
            }
        }
        let mut expired = Vec::new();
        for job in inner.jobs.values() {
            if let (JobPhase::Running, Some(t)) = (job.phase, &job.table) {
                expired.extend(t.expired(now).into_iter().map(|(_, l)| l));
            }
        }
        for lease in expired {
            let worker = inner
                .leases
                .get(&lease)
                .map(|l| l.worker_id.clone())
                .unwrap_or_default();
            inner.fail_attempt(
                &lease,
                true,
                format!("lease expired: worker {worker} neither reported nor extended it"),
            );
        }
    }

    /// Writes the manifests that changed since they were last written,
    /// and records ended jobs in the state store. Writes are serialised and
    /// versioned: a snapshot older than what the store holds is never
    /// written, and a failed write is retried at the next tick. A job whose
    /// tiles are all committed turns `succeeded` only once its final
    /// manifest is in the store.
    pub async fn flush_manifests(&self) {
        let _writing = self.writes.lock().await;
        type Snapshot = (String, StoreLocation, String, u64, bool);
        let (snapshots, ended): (Vec<Snapshot>, Vec<(String, String)>) = {
            let inner = self.lock();
            let snaps = inner
                .jobs
                .values()
                .filter(|j| j.version > j.written)
                .filter_map(|j| {
                    j.manifest.as_ref().map(|m| {
                        let finalizes =
                            j.phase == JobPhase::Running && m.state == btfstore::manifest::ManifestState::Succeeded;
                        (
                            j.spec.job_id.clone(),
                            j.location.clone(),
                            m.to_json(),
                            j.version,
                            finalizes,
                        )
                    })
                })
                .collect();
            let ended = inner
                .jobs
                .values()
                .filter(|j| j.phase.is_terminal() && !j.ended_recorded)
                .map(|j| {
                    let record =
                        serde_json::json!({"phase": format!("{:?}", j.phase).to_lowercase(), "message": j.message});
                    (j.spec.job_id.clone(), record.to_string())
                })
                .collect();
            (snaps, ended)
        };
        for (id, location, json, version, finalizes) in snapshots {
            match location.put(keys::MANIFEST, Bytes::from(json)).await {
                Ok(()) => {
                    if let Some(j) = self.lock().jobs.get_mut(&id) {
                        j.written = j.written.max(version);
                        if finalizes && j.phase == JobPhase::Running {
                            tracing::info!(job = %id, "job succeeded");
                            j.finish(JobPhase::Succeeded, String::new());
                        }
                    }
                }
                Err(e) => tracing::warn!(job = %id, error = %e, "writing the manifest failed; will retry"),
            }
        }
        if let Some(state) = &self.cfg.state {
            for (id, record) in ended {
                match state.put(&format!("jobs/{id}.ended"), Bytes::from(record)).await {
                    Ok(()) => {
                        if let Some(j) = self.lock().jobs.get_mut(&id) {
                            j.ended_recorded = true;
                        }
                    }
                    Err(e) => tracing::warn!(job = %id, error = %e, "recording the job's end failed; will retry"),
                }
            }
        }
    }

    /// Registered workers (for tests and status).
    pub fn worker_count(&self) -> usize {
        self.lock().workers.len()
    }

    fn status_of(&self, job_id: &str) -> Result<pb::JobStatusResponse, Status> {
        let inner = self.lock();
        let workers = inner.workers.len();
        inner
            .jobs
            .get(job_id)
            .map(|j| j.status(workers))
            .ok_or_else(|| Status::not_found(format!("no job {job_id:?}")))
    }
}

/// The tonic service (a cheap handle on [`Shared`]).
#[derive(Clone)]
pub struct CoordinatorService(pub Arc<Shared>);

#[tonic::async_trait]
impl pb::coordinator_server::Coordinator for CoordinatorService {
    async fn register_worker(
        &self,
        req: Request<pb::RegisterWorkerRequest>,
    ) -> Result<Response<pb::RegisterWorkerResponse>, Status> {
        let r = req.into_inner();
        let name: String = r.name.chars().filter(|c| !c.is_control()).take(100).collect();
        let mut inner = self.0.lock();
        let id = inner.id("w");
        tracing::info!(worker = %id, name = %name, threads = r.threads, "worker registered");
        inner.workers.insert(
            id.clone(),
            WorkerInfo {
                name,
                max_leases: r.max_leases.clamp(1, 64) as usize,
                last_seen: Instant::now(),
            },
        );
        let cfg = &self.0.cfg;
        Ok(Response::new(pb::RegisterWorkerResponse {
            worker_id: id,
            heartbeat_interval_ms: cfg.heartbeat_interval.as_millis() as u32,
            heartbeat_timeout_ms: cfg.heartbeat_timeout.as_millis() as u32,
        }))
    }

    async fn heartbeat(&self, req: Request<pb::HeartbeatRequest>) -> Result<Response<pb::HeartbeatResponse>, Status> {
        let r = req.into_inner();
        let mut inner = self.0.lock();
        let Some(w) = inner.workers.get_mut(&r.worker_id) else {
            return Ok(Response::new(pb::HeartbeatResponse {
                known: false,
                cancelled_lease_ids: r.lease_ids,
            }));
        };
        w.last_seen = Instant::now();
        let deadline = Instant::now() + self.0.cfg.lease_timeout;
        let mut cancelled = Vec::new();
        for lease_id in r.lease_ids {
            let current = inner
                .leases
                .get(&lease_id)
                .cloned()
                .filter(|l| l.worker_id == r.worker_id);
            let extended = current.is_some_and(|l| {
                inner
                    .jobs
                    .get_mut(&l.job_id)
                    .and_then(|j| j.table.as_mut())
                    .is_some_and(|t| t.extend(l.tile, &lease_id, deadline, self.0.cfg.max_lease_lifetime))
            });
            if !extended {
                cancelled.push(lease_id);
            }
        }
        Ok(Response::new(pb::HeartbeatResponse {
            known: true,
            cancelled_lease_ids: cancelled,
        }))
    }

    async fn lease_tile(&self, req: Request<pb::LeaseTileRequest>) -> Result<Response<pb::LeaseTileResponse>, Status> {
        let r = req.into_inner();
        let idle = Response::new(pb::LeaseTileResponse {
            task: None,
            retry_after_ms: 100,
        });
        let mut inner = self.0.lock();
        let Some(w) = inner.workers.get_mut(&r.worker_id) else {
            return Err(Status::failed_precondition("unknown worker: register again"));
        };
        w.last_seen = Instant::now();
        let max = w.max_leases;
        if inner.leases.values().filter(|l| l.worker_id == r.worker_id).count() >= max {
            return Ok(idle);
        }
        let mut order: Vec<(u64, String)> = inner
            .jobs
            .values()
            .filter(|j| j.phase == JobPhase::Running)
            .map(|j| (j.seq, j.spec.job_id.clone()))
            .collect();
        order.sort();
        let lease_id = inner.id("lease");
        let now = Instant::now();
        for (_, job_id) in order {
            let job = inner.jobs.get_mut(&job_id).expect("listed above");
            let table = job.table.as_mut().expect("running jobs have a table");
            let Some((tile, attempt)) = table.lease(now, &r.worker_id, &lease_id, self.0.cfg.lease_timeout) else {
                continue;
            };
            let m = job.manifest.as_ref().expect("running jobs have a manifest");
            let t = &m.tiles[tile];
            let task = pb::TileTask {
                lease_id: lease_id.clone(),
                job_id: job_id.clone(),
                attempt,
                deadline_unix_ms: now_ms() + self.0.cfg.lease_timeout.as_millis() as u64,
                tile_row: t.row as u32,
                tile_col: t.col as u32,
                x: t.x as u32,
                y: t.y as u32,
                width: t.width as u32,
                height: t.height as u32,
                store_url: job.location.url().to_string(),
                plan_key: m.plan_key.clone(),
                plan_sha256: m.plan_sha256.clone(),
                input_key: t.input_key.clone(),
                input_sha256: t.input_sha256.clone(),
                output_key: keys::tile_output_attempt(t.row, t.col, attempt),
                settings: Some(settings_to_wire(&m.settings)),
            };
            inner.leases.insert(
                lease_id,
                LeaseRef {
                    job_id,
                    tile,
                    worker_id: r.worker_id,
                    output_key: task.output_key.clone(),
                },
            );
            return Ok(Response::new(pb::LeaseTileResponse {
                task: Some(task),
                retry_after_ms: 0,
            }));
        }
        Ok(idle)
    }

    async fn report_tile(
        &self,
        req: Request<pb::ReportTileRequest>,
    ) -> Result<Response<pb::ReportTileResponse>, Status> {
        let r = req.into_inner();
        let rejected = Response::new(pb::ReportTileResponse { accepted: false });
        let lease = {
            let inner = self.0.lock();
            match inner.leases.get(&r.lease_id) {
                Some(l) if l.worker_id == r.worker_id => l.clone(),
                _ => return Ok(rejected),
            }
        };
        match r.outcome {
            Some(pb::report_tile_request::Outcome::Done(done)) => {
                let (location, tile, attempt) = {
                    let inner = self.0.lock();
                    let Some(job) = inner.jobs.get(&lease.job_id) else {
                        return Ok(rejected);
                    };
                    let m = job
                        .manifest
                        .as_ref()
                        .ok_or_else(|| internal("running job without a manifest"))?;
                    let attempt = job.table.as_ref().map_or(0, |t| t.tiles[lease.tile].attempts);
                    (job.location.clone(), m.tiles[lease.tile].clone(), attempt)
                };
                if done.output_key != lease.output_key || done.output_sha256.len() != 64 {
                    return Err(Status::invalid_argument(format!(
                        "report for tile r{} c{} names output {:?} (expected {:?}) or a malformed checksum",
                        tile.row, tile.col, done.output_key, lease.output_key
                    )));
                }
                // Commit first: once the marker exists the tile is durable,
                // whatever happens to this process.
                let commit = TileCommit {
                    row: tile.row,
                    col: tile.col,
                    output_key: lease.output_key.clone(),
                    output_sha256: done.output_sha256.clone(),
                    output_bytes: done.output_bytes,
                    worker: r.worker_id.clone(),
                    attempt,
                };
                let json = serde_json::to_vec(&commit).map_err(internal)?;
                location
                    .put(&keys::tile_done(tile.row, tile.col), Bytes::from(json))
                    .await
                    .map_err(|e| Status::unavailable(format!("committing tile r{} c{}: {e}", tile.row, tile.col)))?;
                let finalize = {
                    let mut inner = self.0.lock();
                    inner.leases.remove(&r.lease_id);
                    let Some(job) = inner.jobs.get_mut(&lease.job_id) else {
                        return Ok(rejected);
                    };
                    if job.phase.is_terminal() {
                        return Ok(rejected);
                    }
                    let table = job.table.as_mut().expect("running jobs have a table");
                    if !table.complete(lease.tile) {
                        false
                    } else {
                        job.computed_here += 1;
                        job.pixels_here += (tile.width * tile.height) as u64;
                        if let Some(t) = done.timings {
                            let s = &mut job.timings;
                            s.read_s += t.read_s;
                            s.operator_s += t.operator_s;
                            s.interpolate_s += t.interpolate_s;
                            s.encode_s += t.encode_s;
                            s.write_s += t.write_s;
                        }
                        let all_done = table.all_done();
                        let m = job.manifest.as_mut().expect("checked");
                        let mt = &mut m.tiles[lease.tile];
                        mt.output_key = lease.output_key.clone();
                        mt.output_sha256 = Some(done.output_sha256);
                        mt.output_bytes = done.output_bytes;
                        if all_done {
                            m.state = btfstore::manifest::ManifestState::Succeeded;
                        }
                        job.touch();
                        // Other leases of this tile (an expired attempt that
                        // was re-leased) are void now; so is every lease of a
                        // finished job.
                        let (job_id, tile_idx) = (lease.job_id.clone(), lease.tile);
                        inner
                            .leases
                            .retain(|_, l| !(l.job_id == job_id && (all_done || l.tile == tile_idx)));
                        all_done
                    }
                };
                // Success is announced only once the final manifest is
                // durable (flush_manifests turns the job succeeded after its
                // write; a failed write is retried at the next tick).
                if finalize {
                    self.0.flush_manifests().await;
                }
                Ok(Response::new(pb::ReportTileResponse { accepted: true }))
            }
            Some(pb::report_tile_request::Outcome::Failed(f)) => {
                let message: String = f.message.chars().take(2000).collect();
                self.0.lock().fail_attempt(&r.lease_id, f.retryable, message);
                Ok(Response::new(pb::ReportTileResponse { accepted: true }))
            }
            None => Err(Status::invalid_argument("a tile report needs an outcome")),
        }
    }

    async fn release_leases(
        &self,
        req: Request<pb::ReleaseLeasesRequest>,
    ) -> Result<Response<pb::ReleaseLeasesResponse>, Status> {
        let r = req.into_inner();
        let mut inner = self.0.lock();
        let now = Instant::now();
        for lease_id in &r.lease_ids {
            let Some(l) = inner
                .leases
                .get(lease_id)
                .cloned()
                .filter(|l| l.worker_id == r.worker_id)
            else {
                continue;
            };
            inner.leases.remove(lease_id);
            if let Some(t) = inner.jobs.get_mut(&l.job_id).and_then(|j| j.table.as_mut()) {
                t.release(l.tile, lease_id, now);
            }
        }
        if r.deregister {
            inner.workers.remove(&r.worker_id);
            tracing::info!(worker = %r.worker_id, "worker deregistered");
        }
        Ok(Response::new(pb::ReleaseLeasesResponse {}))
    }

    async fn submit_job(&self, req: Request<pb::SubmitJobRequest>) -> Result<Response<pb::SubmitJobResponse>, Status> {
        let generated = self.0.lock().id("job");
        let spec =
            JobSpec::from_request(req.into_inner(), generated).map_err(|e| Status::invalid_argument(e.to_string()))?;
        let id = spec.job_id.clone();
        let location = StoreLocation::open(&spec.output).map_err(|e| Status::invalid_argument(e.to_string()))?;
        {
            // Checked and inserted under one lock: two submits cannot both pass.
            let mut inner = self.0.lock();
            if let Some(existing) = inner.jobs.get(&id) {
                if existing.spec == spec {
                    return Ok(Response::new(pb::SubmitJobResponse { job_id: id }));
                }
                return Err(Status::already_exists(format!("a different job {id:?} exists")));
            }
            let busy = |j: &Job| !j.phase.is_terminal() || j.ingest_task.is_some();
            if inner.jobs.values().any(|j| j.spec.output == spec.output && busy(j)) {
                return Err(Status::already_exists(format!(
                    "another running job writes to {}",
                    spec.output
                )));
            }
            inner.next_id += 1;
            let seq = inner.next_id;
            inner.jobs.insert(id.clone(), Job::new(spec.clone(), location, seq));
        }
        if let Some(state) = &self.0.cfg.state {
            let record = serde_json::to_vec_pretty(&spec).map_err(internal)?;
            if let Err(e) = state.put(&format!("jobs/{id}.json"), Bytes::from(record)).await {
                self.0.lock().jobs.remove(&id);
                return Err(Status::unavailable(format!("recording the job: {e}")));
            }
        }
        tracing::info!(job = %id, "job submitted");
        self.0.clone().spawn_ingest(id.clone());
        Ok(Response::new(pb::SubmitJobResponse { job_id: id }))
    }

    async fn job_status(&self, req: Request<pb::JobStatusRequest>) -> Result<Response<pb::JobStatusResponse>, Status> {
        Ok(Response::new(self.0.status_of(&req.into_inner().job_id)?))
    }

    async fn cancel_job(&self, req: Request<pb::CancelJobRequest>) -> Result<Response<pb::CancelJobResponse>, Status> {
        let id = req.into_inner().job_id;
        let mut inner = self.0.lock();
        let job = inner
            .jobs
            .get_mut(&id)
            .ok_or_else(|| Status::not_found(format!("no job {id:?}")))?;
        if job.phase.is_terminal() {
            return Ok(Response::new(pb::CancelJobResponse { cancelled: false }));
        }
        job.finish(JobPhase::Cancelled, "cancelled by a client".into());
        inner.drop_job_leases(&id);
        tracing::info!(job = %id, "job cancelled");
        Ok(Response::new(pb::CancelJobResponse { cancelled: true }))
    }

    async fn list_jobs(&self, _req: Request<pb::ListJobsRequest>) -> Result<Response<pb::ListJobsResponse>, Status> {
        let inner = self.0.lock();
        let workers = inner.workers.len();
        let mut jobs: Vec<&Job> = inner.jobs.values().collect();
        jobs.sort_by_key(|j| j.seq);
        Ok(Response::new(pb::ListJobsResponse {
            jobs: jobs.into_iter().map(|j| j.status(workers)).collect(),
        }))
    }
}
