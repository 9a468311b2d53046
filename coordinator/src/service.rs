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
    /// Random per process: ids (and so lease output keys) of two
    /// coordinator processes never collide, even within one millisecond.
    nonce: u32,
}

/// The failure a worker reported, or one the coordinator saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Failure {
    /// Counts against the tile's attempts; retried if `retryable`.
    Counted { retryable: bool },
    /// The object store was unreachable: retried without counting, within
    /// the job's store-outage budget.
    Storage,
}

impl Inner {
    fn id(&mut self, prefix: &str) -> String {
        self.next_id += 1;
        let t = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_millis();
        format!("{prefix}-{t:x}{:08x}-{}", self.nonce, self.next_id)
    }

    /// Drops every lease of a job (it ended); their workers are told to
    /// abandon them at the next heartbeat.
    fn drop_job_leases(&mut self, job_id: &str) {
        self.leases.retain(|_, l| l.job_id != job_id);
    }

    /// A failed attempt; ends the job when the tile is out of attempts (or
    /// the store has been failing for longer than `outage_budget`).
    fn fail_attempt(&mut self, lease_id: &str, failure: Failure, message: String, outage_budget: std::time::Duration) {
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
        let now = Instant::now();
        let outcome = match failure {
            Failure::Counted { retryable } => table.fail(lease.tile, lease_id, retryable, message.clone(), now),
            Failure::Storage => {
                let since = *job.store_trouble_since.get_or_insert(now);
                if now.duration_since(since) > outage_budget {
                    let msg = format!(
                        "the object store has failed for {:.0} s (over the --store-outage-budget of {:.0} s); \
                         last error, at {tile_name}: {message}. Resubmit the same job to go on from the tiles already committed",
                        now.duration_since(since).as_secs_f64(),
                        outage_budget.as_secs_f64()
                    );
                    tracing::error!(job = %lease.job_id, "{msg}");
                    job.finish(JobPhase::Failed, msg);
                    let id = lease.job_id.clone();
                    self.drop_job_leases(&id);
                    return;
                }
                table.fail_uncounted(lease.tile, lease_id, message.clone(), now)
            }
        };
        let retryable = !matches!(failure, Failure::Counted { retryable: false });
        match outcome {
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
    /// Bounds the ingests that run at once (each holds a band of images).
    ingest_slots: Arc<tokio::sync::Semaphore>,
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
            inner: Mutex::new(Inner {
                nonce,
                ..Inner::default()
            }),
            writes: tokio::sync::Mutex::new(()),
            ingest_slots: Arc::new(tokio::sync::Semaphore::new(slots)),
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock is a bug, but the state is plain
        // data: keep serving rather than poisoning every later request.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Opens a job's output with the configured outage budget.
    fn open_output(&self, url: &str) -> btfstore::Result<StoreLocation> {
        Ok(StoreLocation::open(url)?.with_outage_budget(self.cfg.store_outage_budget))
    }

    /// Resumes the unfinished jobs recorded in the state store. A job
    /// recorded as ended (`jobs/<id>.ended`) is listed, not resumed; an
    /// unreadable record is listed as failed with the reason; a job whose
    /// output store cannot be read yet waits for it (see [`Self::spawn_reopen`]).
    pub async fn resume(self: &Arc<Self>) -> anyhow::Result<()> {
        let Some(state) = self.cfg.state.clone() else {
            return Ok(());
        };
        let records = state.list("jobs").await?;
        for key in records.iter().filter(|k| k.ends_with(".json")) {
            let bytes = state.get(key).await?;
            let record_id = key.trim_start_matches("jobs/").trim_end_matches(".json").to_string();
            let spec: JobSpec = match serde_json::from_slice::<JobSpec>(&bytes) {
                Ok(s) if s.job_id == record_id => s,
                Ok(s) => {
                    self.insert_unreadable(&record_id, format!("job record {key} names job {:?}", s.job_id));
                    continue;
                }
                Err(e) => {
                    self.insert_unreadable(&record_id, format!("job record {key} is unreadable: {e}"));
                    continue;
                }
            };
            let location = match self.open_output(&spec.output) {
                Ok(l) => l,
                Err(e) => {
                    self.insert_failed(spec, format!("cannot open the job's output: {e}"));
                    continue;
                }
            };
            let id = spec.job_id.clone();
            let ended = state.get_opt(&format!("jobs/{id}.ended")).await?;
            {
                let mut inner = self.lock();
                inner.next_id += 1;
                let seq = inner.next_id;
                let mut job = Job::new(spec, location, seq);
                if let Some(record) = &ended {
                    let r: serde_json::Value = serde_json::from_slice(record).unwrap_or_default();
                    let phase = match r["phase"].as_str() {
                        Some("succeeded") => JobPhase::Succeeded,
                        Some("cancelled") => JobPhase::Cancelled,
                        _ => JobPhase::Failed,
                    };
                    job.finish(phase, r["message"].as_str().unwrap_or_default().to_string());
                    job.ended_recorded = true;
                    job.written = job.version;
                }
                inner.jobs.insert(id.clone(), job);
            }
            if ended.is_none() {
                self.clone().spawn_reopen(id);
            }
        }
        Ok(())
    }

    /// Lists a job whose record cannot be read as failed, with the reason
    /// (it stays visible; nothing of it is touched).
    fn insert_unreadable(&self, id: &str, message: String) {
        let spec = JobSpec {
            job_id: id.chars().take(64).collect(),
            input: String::new(),
            plan_json: String::new(),
            slices: String::new(),
            planner: String::new(),
            target_samples: None,
            output: String::new(),
            tile_size: 0,
            settings: crate::spec::settings_from_wire(None).expect("defaults are valid"),
            max_attempts: 1,
            overwrite: false,
        };
        self.insert_failed(spec, message);
    }

    /// Lists a job that cannot be resumed as failed, with the reason. Its
    /// output is never opened, so the job gets a placeholder location (the
    /// temporary folder) that nothing writes to: a job without a manifest
    /// writes no manifest, and its end is not recorded again.
    fn insert_failed(&self, spec: JobSpec, message: String) {
        tracing::error!(job = %spec.job_id, "{message}");
        let Ok(placeholder) = StoreLocation::open(std::env::temp_dir().to_str().unwrap_or("/tmp")) else {
            return;
        };
        let mut inner = self.lock();
        inner.next_id += 1;
        let seq = inner.next_id;
        let id = spec.job_id.clone();
        let mut job = Job::new(spec, placeholder, seq);
        job.finish(JobPhase::Failed, message);
        job.ended_recorded = true;
        job.written = job.version;
        inner.jobs.insert(id, job);
    }

    /// Brings a job back from its output store: its manifest, and the
    /// committed tiles whose outputs are there as committed (the others are
    /// recomputed). With no manifest of its own yet, the ingest runs again.
    /// While the store cannot be read the job waits (ingesting, with the
    /// cause in its message), for up to the outage budget.
    pub fn spawn_reopen(self: Arc<Self>, job_id: String) {
        let me = self.clone();
        let id = job_id.clone();
        let task = tokio::spawn(async move {
            let Some(location) = self.lock().jobs.get(&job_id).map(|j| j.location.impatient()) else {
                return;
            };
            let started = Instant::now();
            let mut pause = std::time::Duration::from_millis(200);
            let loaded = loop {
                match load_for_reopen(&location, &job_id).await {
                    Ok(r) => break Ok(r),
                    Err(e) if started.elapsed() < self.cfg.store_outage_budget && is_transient(&e) => {
                        tracing::warn!(job = %job_id, error = %format!("{e:#}"), "the job's output store cannot be read; waiting");
                        if let Some(j) = self.lock().jobs.get_mut(&job_id) {
                            j.message = format!("waiting for the output store: {e:#}");
                        }
                        tokio::time::sleep(pause).await;
                        pause = (pause * 2).min(std::time::Duration::from_secs(5));
                    }
                    Err(e) => break Err(e),
                }
            };
            let mut ingest = false;
            {
                let mut inner = self.lock();
                let Some(job) = inner.jobs.get_mut(&job_id) else { return };
                if job.phase != JobPhase::Ingesting {
                    return; // cancelled meanwhile
                }
                job.ingest_task = None;
                match loaded {
                    Ok(Some((mut manifest, commits, lost))) => {
                        for (i, why) in &lost {
                            tracing::warn!(job = %job_id, tile = i, "{why}; recomputing the tile");
                        }
                        let lost: std::collections::HashSet<usize> = lost.into_iter().map(|(i, _)| i).collect();
                        for (i, t) in manifest.tiles.iter_mut().enumerate() {
                            if lost.contains(&i) {
                                t.output_sha256 = None;
                                t.output_bytes = 0;
                            }
                        }
                        let commits: Vec<_> = commits.into_iter().filter(|(i, _)| !lost.contains(i)).collect();
                        if !lost.is_empty() || manifest.state != btfstore::manifest::ManifestState::Running {
                            // A lost output (or a resubmit of an ended job) reopens it.
                            manifest.state = btfstore::manifest::ManifestState::Running;
                            manifest.message.clear();
                        }
                        job.start_running(manifest, &commits, &self.cfg);
                        job.message = if lost.is_empty() {
                            String::new()
                        } else {
                            format!("{} committed tile output(s) were missing; recomputing them", lost.len())
                        };
                        tracing::info!(job = %job_id, restored = job.restored, phase = ?job.phase, "resumed job");
                    }
                    Ok(None) => ingest = true,
                    Err(e) => {
                        let msg = format!(
                            "cannot resume: {e:#}{}",
                            if is_transient(&e) {
                                " (the store stayed unreachable for the whole outage budget; resubmit the same job to try again)"
                            } else {
                                ""
                            }
                        );
                        tracing::error!(job = %job_id, "{msg}");
                        job.finish(JobPhase::Failed, msg);
                    }
                }
            }
            if ingest {
                tracing::info!(job = %job_id, "the job's ingest had not finished; ingesting again");
                self.clone().spawn_ingest(job_id);
            }
        });
        let mut inner = me.lock();
        if let Some(j) = inner.jobs.get_mut(&id) {
            if j.phase == JobPhase::Ingesting {
                j.ingest_task = Some(task.abort_handle());
            }
        }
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
            let slots = self.ingest_slots.clone();
            if slots.available_permits() == 0 {
                if let Some(j) = self.lock().jobs.get_mut(&job_id) {
                    j.message = "waiting for an ingest slot".into();
                }
            }
            let Ok(_slot) = slots.acquire_owned().await else { return };
            if let Some(j) = self.lock().jobs.get_mut(&job_id) {
                j.message.clear();
            }
            let me = self.clone();
            let id = job_id.clone();
            let result = async {
                // Checked again here: a restarted coordinator re-ingests, and
                // the output may have changed since the submit.
                let replaces = crate::ingest::check_output(&spec, &location.impatient()).await?;
                let manifest = crate::ingest::ingest(&spec, &location, self.cfg.ingest_band_bytes, move |f| {
                    if let Some(j) = me.lock().jobs.get_mut(&id) {
                        j.ingest_progress = f;
                    }
                })
                .await?;
                if let Some(old) = replaces {
                    // The new manifest is in place: what the replaced job
                    // owned (its run folder) can go.
                    match crate::ingest::remove_replaced(&location, &old).await {
                        Ok(n) => tracing::info!(job = %spec.job_id, replaced = %old.job_id, objects = n, "removed the replaced job's objects"),
                        Err(e) => tracing::warn!(job = %spec.job_id, replaced = %old.job_id, error = %e, "removing the replaced job's objects failed; they are left in place"),
                    }
                }
                anyhow::Ok(manifest)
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
                inner.fail_attempt(
                    &lease,
                    Failure::Counted { retryable: true },
                    format!("worker {} ({id}) stopped heartbeating", w.name),
                    self.cfg.store_outage_budget,
                );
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
                Failure::Counted { retryable: true },
                format!("lease expired: worker {worker} neither reported nor extended it"),
                self.cfg.store_outage_budget,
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

    /// A failed lease (reported, or found by the coordinator).
    fn fail_lease(&self, lease_id: &str, failure: Failure, message: String) {
        self.lock()
            .fail_attempt(lease_id, failure, message, self.cfg.store_outage_budget);
    }

    /// Finishes a job whose tiles are all committed: every committed
    /// output is checked in the store (one listing) before the manifest
    /// says `succeeded`; a tile whose output is gone is computed again.
    /// A store that cannot be listed leaves the job as it is; the ticker
    /// tries again (see [`Self::finalize_ready`]).
    pub async fn finalize(&self, job_id: &str) {
        let snapshot = {
            let inner = self.lock();
            let Some(j) = inner.jobs.get(job_id) else { return };
            let (Some(m), Some(t)) = (&j.manifest, &j.table) else {
                return;
            };
            if j.phase != JobPhase::Running || !t.all_done() || m.state != btfstore::manifest::ManifestState::Running {
                return;
            }
            let committed: Vec<(usize, String, u64)> = m
                .tiles
                .iter()
                .enumerate()
                .map(|(i, t)| (i, t.output_key.clone(), t.output_bytes))
                .collect();
            (j.location.impatient(), committed)
        };
        let (location, committed) = snapshot;
        let lost = match job::missing_outputs(&location, job_id, &committed).await {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(job = %job_id, error = %e, "verifying the committed tiles failed; will retry");
                return;
            }
        };
        {
            let mut inner = self.lock();
            let Some(j) = inner.jobs.get_mut(job_id) else { return };
            if j.phase != JobPhase::Running {
                return;
            }
            let now = Instant::now();
            let (Some(m), Some(t)) = (j.manifest.as_mut(), j.table.as_mut()) else {
                return;
            };
            if lost.is_empty() {
                m.state = btfstore::manifest::ManifestState::Succeeded;
            } else {
                for (i, why) in &lost {
                    tracing::warn!(job = %job_id, tile = %format!("r{} c{}", m.tiles[*i].row, m.tiles[*i].col), "{why}; recomputing the tile");
                    m.tiles[*i].output_sha256 = None;
                    m.tiles[*i].output_bytes = 0;
                    t.reopen(*i, now, why.clone());
                }
                j.message = format!(
                    "{} committed tile output(s) went missing before the job ended; recomputing them",
                    lost.len()
                );
            }
            j.touch();
        }
        self.flush_manifests().await;
    }

    /// Finalizes the jobs whose tiles are all committed but whose
    /// manifest does not say so yet (a verification that failed earlier).
    pub async fn finalize_ready(&self) {
        let ready: Vec<String> = {
            let inner = self.lock();
            inner
                .jobs
                .values()
                .filter(|j| {
                    j.phase == JobPhase::Running
                        && j.table.as_ref().is_some_and(|t| t.all_done())
                        && j.manifest
                            .as_ref()
                            .is_some_and(|m| m.state == btfstore::manifest::ManifestState::Running)
                })
                .map(|j| j.spec.job_id.clone())
                .collect()
        };
        for id in ready {
            self.finalize(&id).await;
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
        worker_only(&req)?;
        let r = req.into_inner();
        let name: String = r.name.chars().filter(|c| !c.is_control()).take(100).collect();
        let mut inner = self.0.lock();
        let id = inner.id("w");
        tracing::info!(worker = %id, name = %name, threads = r.threads, "worker registered");
        inner.workers.insert(
            id.clone(),
            WorkerInfo {
                name,
                max_leases: (r.max_leases as usize).clamp(1, self.0.cfg.max_leases_per_worker.max(1)),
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
        worker_only(&req)?;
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
        worker_only(&req)?;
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
                output_key: keys::tile_output_attempt(&job_id, t.row, t.col, &lease_id),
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
        worker_only(&req)?;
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
                if done.output_key != lease.output_key || !is_lower_hex_sha256(&done.output_sha256) {
                    let msg = format!(
                        "report for tile r{} c{} names output {:?} (expected {:?}) or a checksum that is not 64 hex digits",
                        tile.row,
                        tile.col,
                        done.output_key.chars().take(200).collect::<String>(),
                        lease.output_key
                    );
                    self.0
                        .fail_lease(&r.lease_id, Failure::Counted { retryable: true }, msg.clone());
                    return Err(Status::invalid_argument(msg));
                }
                // The output must be in the store as reported before it is
                // committed: a worker's word is not enough.
                if let Err(why) = verify_reported(&location, &lease.output_key, &done).await {
                    let msg = format!("tile r{} c{}: {why}", tile.row, tile.col);
                    tracing::warn!(job = %lease.job_id, worker = %r.worker_id, "{msg}");
                    let failure = match why {
                        Unverified::Store(_) => Failure::Storage,
                        _ => Failure::Counted { retryable: true },
                    };
                    self.0.fail_lease(&r.lease_id, failure, msg);
                    return Ok(rejected);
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
                    .put(&keys::tile_done(&lease.job_id, tile.row, tile.col), Bytes::from(json))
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
                    job.store_trouble_since = None;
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
                // Success is announced only once every committed output is
                // verified in the store and the final manifest is durable
                // (flush_manifests turns the job succeeded after its write).
                if finalize {
                    self.0.finalize(&lease.job_id).await;
                }
                Ok(Response::new(pb::ReportTileResponse { accepted: true }))
            }
            Some(pb::report_tile_request::Outcome::Failed(f)) => {
                let message: String = f.message.chars().take(2000).collect();
                let failure = if f.storage {
                    Failure::Storage
                } else {
                    Failure::Counted { retryable: f.retryable }
                };
                self.0.fail_lease(&r.lease_id, failure, message);
                Ok(Response::new(pb::ReportTileResponse { accepted: true }))
            }
            None => Err(Status::invalid_argument("a tile report needs an outcome")),
        }
    }

    async fn release_leases(
        &self,
        req: Request<pb::ReleaseLeasesRequest>,
    ) -> Result<Response<pb::ReleaseLeasesResponse>, Status> {
        worker_only(&req)?;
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
        client_only(&req)?;
        let generated = self.0.lock().id("job");
        let spec =
            JobSpec::from_request(req.into_inner(), generated).map_err(|e| Status::invalid_argument(e.to_string()))?;
        let id = spec.job_id.clone();
        let location = self
            .0
            .open_output(&spec.output)
            .map_err(|e| Status::invalid_argument(e.to_string()))?;
        let reopen = {
            // Checked and inserted under one lock: two submits cannot both pass.
            let mut inner = self.0.lock();
            let busy = |j: &Job| !j.phase.is_terminal() || j.ingest_task.is_some();
            let reopen = if let Some(existing) = inner.jobs.get(&id) {
                if existing.spec != spec {
                    return Err(Status::already_exists(format!("a different job {id:?} exists")));
                }
                if busy(existing) {
                    return Ok(Response::new(pb::SubmitJobResponse { job_id: id }));
                }
                true
            } else {
                false
            };
            // The same folder spelled differently is the same output.
            if inner
                .jobs
                .values()
                .any(|j| j.spec.job_id != id && j.location.url() == location.url() && busy(j))
            {
                return Err(Status::already_exists(format!(
                    "another running job writes to {}",
                    location.url()
                )));
            }
            if reopen {
                // An identical job that ended: verified and reopened, so
                // what is missing from its output is recomputed.
                let job = inner.jobs.get_mut(&id).expect("checked above");
                job.phase = JobPhase::Ingesting;
                job.message = "reopening: checking the committed tiles".into();
                job.ended_recorded = false;
                job.submitted = Instant::now();
                job.touch();
                job.written = job.version;
            } else {
                inner.next_id += 1;
                let seq = inner.next_id;
                inner
                    .jobs
                    .insert(id.clone(), Job::new(spec.clone(), location.clone(), seq));
            }
            reopen
        };
        if reopen {
            if let Some(state) = &self.0.cfg.state {
                if let Err(e) = state.delete(&format!("jobs/{id}.ended")).await {
                    tracing::warn!(job = %id, error = %e, "removing the job's end record failed");
                }
            }
            tracing::info!(job = %id, "job resubmitted; reopening it");
            self.0.clone().spawn_reopen(id.clone());
            return Ok(Response::new(pb::SubmitJobResponse { job_id: id }));
        }
        // Everything a submit can check is checked before the job exists:
        // a refused job leaves no trace and changes nothing at its output.
        let checked = async {
            check_input_exists(&spec.input)?;
            crate::ingest::check_output(&spec, &location.impatient()).await
        }
        .await;
        if let Err(e) = checked {
            self.0.lock().jobs.remove(&id);
            return Err(Status::failed_precondition(format!("{e:#}")));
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
        let id = req.into_inner().job_id;
        checked_job_id(&id)?;
        Ok(Response::new(self.0.status_of(&id)?))
    }

    async fn cancel_job(&self, req: Request<pb::CancelJobRequest>) -> Result<Response<pb::CancelJobResponse>, Status> {
        client_only(&req)?;
        let id = req.into_inner().job_id;
        checked_job_id(&id)?;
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

/// A job's manifest, its commit markers, and the committed tiles whose
/// output is not in the store as committed; `None` when the output holds
/// no manifest of this job (its ingest had not finished).
type Reopened = (btfstore::JobManifest, Vec<(usize, TileCommit)>, Vec<(usize, String)>);

async fn load_for_reopen(location: &StoreLocation, job_id: &str) -> anyhow::Result<Option<Reopened>> {
    let Some(manifest) = job::load_manifest(location).await?.filter(|m| m.job_id == job_id) else {
        return Ok(None);
    };
    let commits = job::read_commits(location, &manifest).await?;
    let mut committed: BTreeMap<usize, (String, u64)> = manifest
        .tiles
        .iter()
        .enumerate()
        .filter(|(_, t)| t.output_sha256.is_some())
        .map(|(i, t)| (i, (t.output_key.clone(), t.output_bytes)))
        .collect();
    for (i, c) in &commits {
        committed.insert(*i, (c.output_key.clone(), c.output_bytes));
    }
    let committed: Vec<(usize, String, u64)> = committed.into_iter().map(|(i, (k, b))| (i, k, b)).collect();
    let lost = job::missing_outputs(location, job_id, &committed).await?;
    Ok(Some((manifest, commits, lost)))
}

/// Whether an error is the store being unreachable (worth waiting for),
/// not a fault in what it holds.
fn is_transient(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<btfstore::StoreError>(),
            Some(btfstore::StoreError::Storage { .. })
        )
    })
}

/// Job ids from the wire are checked before use (and never echoed whole).
fn checked_job_id(id: &str) -> Result<(), Status> {
    btfstore::keys::validate_job_id(id).map_err(|e| Status::invalid_argument(e.to_string()))
}

fn is_lower_hex_sha256(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// Why a reported tile output was not accepted.
#[derive(Debug, thiserror::Error)]
enum Unverified {
    #[error("the reported output {0} is not in the store")]
    Missing(String),
    #[error("the reported output {key} holds {found} bytes, the report says {reported}")]
    Size { key: String, found: u64, reported: u64 },
    #[error("the reported output {key} has checksum {found}, the report says {reported}")]
    Checksum {
        key: String,
        found: String,
        reported: String,
    },
    #[error("checking the reported output: {0}")]
    Store(btfstore::StoreError),
}

/// Checks that a reported tile output is in the store with the reported
/// size and SHA-256.
async fn verify_reported(location: &StoreLocation, key: &str, done: &pb::TileDone) -> Result<(), Unverified> {
    match location.size(key).await.map_err(Unverified::Store)? {
        None => return Err(Unverified::Missing(key.into())),
        Some(found) if found != done.output_bytes => {
            return Err(Unverified::Size {
                key: key.into(),
                found,
                reported: done.output_bytes,
            })
        }
        Some(_) => {}
    }
    let bytes = match location.get(key).await {
        Ok(b) => b,
        Err(btfstore::StoreError::NotFound { .. }) => return Err(Unverified::Missing(key.into())),
        Err(e) => return Err(Unverified::Store(e)),
    };
    let found = tokio::task::spawn_blocking(move || btfstore::sha256_hex(&bytes))
        .await
        .unwrap_or_default();
    if found != done.output_sha256 {
        return Err(Unverified::Checksum {
            key: key.into(),
            found,
            reported: done.output_sha256.clone(),
        });
    }
    Ok(())
}

/// A local input path must exist when the job is submitted (object-store
/// inputs are fetched at ingest).
fn check_input_exists(input: &str) -> anyhow::Result<()> {
    if input.starts_with("s3://") || input.starts_with("file://") {
        return Ok(());
    }
    if !std::path::Path::new(input).exists() {
        anyhow::bail!("the input archive {input} does not exist on the coordinator's machine");
    }
    Ok(())
}

/// Worker RPCs need the workers' token.
fn worker_only<T>(req: &Request<T>) -> Result<(), Status> {
    if proto::role_of(req).may_work() {
        Ok(())
    } else {
        Err(Status::permission_denied(
            "this token is a client's: worker calls need the workers' token",
        ))
    }
}

/// Submitting and cancelling need a client's token (a worker's is refused
/// when the coordinator has a separate client token).
fn client_only<T>(req: &Request<T>) -> Result<(), Status> {
    if proto::role_of(req).may_submit() {
        Ok(())
    } else {
        Err(Status::permission_denied(
            "this token is the workers': submitting and cancelling jobs need the client token",
        ))
    }
}
