//! The coordinator's state behind its one mutex: jobs, workers and the
//! lease book, with every transition that touches a lease (grant, extend,
//! release, commit, fail, expire, a lost worker) as one method, so the
//! book and the jobs' tile tables ([`crate::scheduler::TileTable`]) change
//! together. No method awaits: the state is never held across I/O.

use std::collections::{BTreeMap, HashMap};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use btfstore::keys;
use proto::pb;

use crate::config::CoordinatorConfig;
use crate::job::{Job, JobPhase};
use crate::scheduler::AttemptOutcome;
use crate::spec::settings_to_wire;

/// Milliseconds since the Unix epoch (the wire's deadlines).
pub(crate) fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis() as u64
}

/// A registered worker.
#[derive(Debug)]
pub(crate) struct WorkerInfo {
    pub(crate) name: String,
    pub(crate) max_leases: usize,
    pub(crate) last_seen: Instant,
}

/// What a lease id stands for: the tile of a job, leased to a worker.
#[derive(Debug, Clone)]
pub(crate) struct LeaseRef {
    pub(crate) job_id: String,
    pub(crate) tile: usize,
    pub(crate) worker_id: String,
    /// The key this attempt writes (its own: see `keys::tile_output_attempt`).
    pub(crate) output_key: String,
}

/// The coordinator's state: jobs, workers and the one lease book. Every
/// change that touches a lease changes the book and the job's tile table
/// together, here, so the two never disagree; the gRPC handlers only call
/// these methods.
#[derive(Debug, Default)]
pub(crate) struct State {
    pub(crate) jobs: BTreeMap<String, Job>,
    pub(crate) workers: HashMap<String, WorkerInfo>,
    /// Lease id → what it stands for. The job's tile table says which
    /// lease of a tile is current; this book says whose it is.
    leases: HashMap<String, LeaseRef>,
    pub(crate) next_id: u64,
    /// Random per process: ids (and so lease output keys) of two
    /// coordinator processes never collide, even within one millisecond.
    pub(crate) nonce: u32,
}

/// The failure a worker reported, or one the coordinator saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Failure {
    /// Counts against the tile's attempts; retried if `retryable`.
    Counted { retryable: bool },
    /// The object store was unreachable: retried without counting, within
    /// the job's store-outage budget.
    Storage,
}

impl State {
    /// An empty state whose ids carry `nonce`.
    pub(crate) fn new(nonce: u32) -> Self {
        Self {
            nonce,
            ..Self::default()
        }
    }

    /// A fresh id (`w-…`, `job-…`, `lease-…`), unique across restarts.
    pub(crate) fn id(&mut self, prefix: &str) -> String {
        self.next_id += 1;
        let t = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_millis();
        format!("{prefix}-{t:x}{:08x}-{}", self.nonce, self.next_id)
    }

    /// Drops every lease of a job (it ended); their workers are told to
    /// abandon them at the next heartbeat.
    pub(crate) fn drop_job_leases(&mut self, job_id: &str) {
        self.leases.retain(|_, l| l.job_id != job_id);
    }

    /// A failed attempt; ends the job when the tile is out of attempts (or
    /// the store has been failing for longer than `outage_budget`).
    pub(crate) fn fail_attempt(
        &mut self,
        lease_id: &str,
        failure: Failure,
        message: String,
        outage_budget: std::time::Duration,
    ) {
        let Some(lease) = self.leases.remove(lease_id) else {
            return;
        };
        let Some(job) = self.jobs.get_mut(&lease.job_id) else {
            return;
        };
        // Field by field: the store-trouble clock below is borrowed too.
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

    /// The lease `lease_id` if `worker_id` holds it.
    pub(crate) fn lease_of(&self, lease_id: &str, worker_id: &str) -> Option<LeaseRef> {
        self.leases.get(lease_id).filter(|l| l.worker_id == worker_id).cloned()
    }

    /// Leases a worker holds.
    fn lease_ids_of(&self, worker_id: &str) -> Vec<String> {
        self.leases
            .iter()
            .filter(|(_, l)| l.worker_id == worker_id)
            .map(|(k, _)| k.clone())
            .collect()
    }

    /// Leases the next leasable tile (jobs in submission order) to a
    /// worker below its lease limit: the tile task, or None.
    pub(crate) fn grant_lease(&mut self, worker_id: &str, cfg: &CoordinatorConfig) -> Option<pb::TileTask> {
        let max = self.workers.get(worker_id)?.max_leases;
        if self.leases.values().filter(|l| l.worker_id == worker_id).count() >= max {
            return None;
        }
        let mut order: Vec<(u64, String)> = self
            .jobs
            .values()
            .filter(|j| j.phase == JobPhase::Running)
            .map(|j| (j.seq, j.spec.job_id.clone()))
            .collect();
        order.sort();
        let lease_id = self.id("lease");
        let now = Instant::now();
        for (_, job_id) in order {
            let job = self.jobs.get_mut(&job_id).expect("listed above");
            let store_url = job.location.url().to_string();
            let Some((table, m)) = job.tiles_mut() else { continue };
            let Some((tile, attempt)) = table.lease(now, worker_id, &lease_id, cfg.lease_timeout) else {
                continue;
            };
            let t = &m.tiles[tile];
            let task = pb::TileTask {
                lease_id: lease_id.clone(),
                job_id: job_id.clone(),
                attempt,
                deadline_unix_ms: now_ms() + cfg.lease_timeout.as_millis() as u64,
                tile_row: t.row as u32,
                tile_col: t.col as u32,
                x: t.x as u32,
                y: t.y as u32,
                width: t.width as u32,
                height: t.height as u32,
                store_url,
                plan_key: m.plan_key.clone(),
                plan_blake3: m.plan_blake3.clone(),
                input_key: t.input_key.clone(),
                input_blake3: t.input_blake3.clone(),
                output_key: keys::tile_output_attempt(&job_id, t.row, t.col, &lease_id),
                settings: Some(settings_to_wire(&m.settings)),
            };
            self.leases.insert(
                lease_id,
                LeaseRef {
                    job_id,
                    tile,
                    worker_id: worker_id.into(),
                    output_key: task.output_key.clone(),
                },
            );
            return Some(task);
        }
        None
    }

    /// A heartbeat's leases: each current one of `worker_id` is extended
    /// to `deadline` (within the maximum lifetime); the others are returned,
    /// for the worker to abandon.
    pub(crate) fn extend_leases(
        &mut self,
        worker_id: &str,
        lease_ids: Vec<String>,
        deadline: Instant,
        max_lifetime: std::time::Duration,
    ) -> Vec<String> {
        let mut cancelled = Vec::new();
        for lease_id in lease_ids {
            let extended = self.lease_of(&lease_id, worker_id).is_some_and(|l| {
                self.jobs
                    .get_mut(&l.job_id)
                    .and_then(|j| j.table.as_mut())
                    .is_some_and(|t| t.extend(l.tile, &lease_id, deadline, max_lifetime))
            });
            if !extended {
                cancelled.push(lease_id);
            }
        }
        cancelled
    }

    /// Leases a worker gives back unstarted: free, no attempt counted.
    pub(crate) fn release_leases(&mut self, worker_id: &str, lease_ids: &[String]) {
        let now = Instant::now();
        for lease_id in lease_ids {
            let Some(l) = self.lease_of(lease_id, worker_id) else {
                continue;
            };
            self.leases.remove(lease_id);
            if let Some(t) = self.jobs.get_mut(&l.job_id).and_then(|j| j.table.as_mut()) {
                t.release(l.tile, lease_id, now);
            }
        }
    }

    /// Commits a tile whose output was verified and whose commit marker is
    /// durable: the lease leaves the book, the tile is done, the manifest
    /// names the output. Other leases of the tile (an expired attempt that
    /// was re-leased) are void now; so is every lease of a finished job.
    /// Returns None when the job is gone or ended (the report is refused),
    /// else whether every tile is now done.
    pub(crate) fn commit_tile(&mut self, lease_id: &str, lease: &LeaseRef, done: pb::TileDone) -> Option<bool> {
        self.leases.remove(lease_id);
        let job = self.jobs.get_mut(&lease.job_id)?;
        if job.phase.is_terminal() {
            return None;
        }
        job.store_trouble_since = None;
        let (table, m) = job.tiles_mut()?;
        if !table.complete(lease.tile) {
            return Some(false);
        }
        let all_done = table.all_done();
        let mt = &mut m.tiles[lease.tile];
        let pixels = (mt.width * mt.height) as u64;
        mt.output_key = lease.output_key.clone();
        mt.output_blake3 = Some(done.output_blake3);
        mt.output_bytes = done.output_bytes;
        job.computed_here += 1;
        job.pixels_here += pixels;
        if let Some(t) = done.timings {
            let s = &mut job.timings;
            s.read_s += t.read_s;
            s.operator_s += t.operator_s;
            s.interpolate_s += t.interpolate_s;
            s.encode_s += t.encode_s;
            s.write_s += t.write_s;
        }
        job.touch();
        let (job_id, tile) = (lease.job_id.clone(), lease.tile);
        self.leases
            .retain(|_, l| !(l.job_id == job_id && (all_done || l.tile == tile)));
        Some(all_done)
    }

    /// Workers silent for longer than `timeout` are dropped; their leases
    /// fail (counted, retryable).
    pub(crate) fn drop_silent_workers(
        &mut self,
        now: Instant,
        timeout: std::time::Duration,
        outage_budget: std::time::Duration,
    ) {
        let lost: Vec<String> = self
            .workers
            .iter()
            .filter(|(_, w)| now.duration_since(w.last_seen) > timeout)
            .map(|(id, _)| id.clone())
            .collect();
        for id in lost {
            let w = self.workers.remove(&id).expect("listed above");
            let leases = self.lease_ids_of(&id);
            tracing::warn!(worker = %id, name = %w.name, leases = leases.len(), "worker stopped heartbeating; its leases are retried");
            for lease in leases {
                self.fail_attempt(
                    &lease,
                    Failure::Counted { retryable: true },
                    format!("worker {} ({id}) stopped heartbeating", w.name),
                    outage_budget,
                );
            }
        }
    }

    /// Leases past their deadline fail (counted, retryable).
    pub(crate) fn expire_leases(&mut self, now: Instant, outage_budget: std::time::Duration) {
        let mut expired = Vec::new();
        for job in self.jobs.values() {
            if let (JobPhase::Running, Some(t)) = (job.phase, &job.table) {
                expired.extend(t.expired(now).into_iter().map(|(_, l)| l));
            }
        }
        for lease in expired {
            let worker = self.leases.get(&lease).map(|l| l.worker_id.clone()).unwrap_or_default();
            self.fail_attempt(
                &lease,
                Failure::Counted { retryable: true },
                format!("lease expired: worker {worker} neither reported nor extended it"),
                outage_budget,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::JobSpec;
    use btfstore::{JobManifest, StoreLocation};
    use std::time::Duration;

    /// A job of two 2×2 px tiles, running, and two workers of one lease each.
    fn running() -> (State, CoordinatorConfig) {
        let cfg = CoordinatorConfig::default();
        let mut st = State::new(7);
        for w in ["w1", "w2"] {
            st.workers.insert(
                w.into(),
                WorkerInfo {
                    name: w.into(),
                    max_leases: 1,
                    last_seen: Instant::now(),
                },
            );
        }
        let tile = |col: usize| {
            format!(
                r#"{{"row": 0, "col": {col}, "x": {x}, "y": 0, "width": 2, "height": 2,
                "input_key": "runs/j/input/r0_c{col}.tile", "input_blake3": "{z}",
                "output_key": "runs/j/tiles/r0_c{col}.exr"}}"#,
                x = 2 * col,
                z = "0".repeat(64)
            )
        };
        let manifest = format!(
            r#"{{"format": "btf-cluster-manifest", "format_version": 2, "software_version": "0.1.0",
            "job_id": "j", "state": "running", "layout": "ubo2003", "directions": 81,
            "image_width": 4, "image_height": 2, "tile_size": 2, "grid_rows": 1, "grid_cols": 2,
            "plan_key": "runs/j/plan.json", "plan_blake3": "{z}", "pairs_planned": 3,
            "settings": {{"interpolation": "cubic", "outside_hull": "error", "clamp": "local",
            "tile_compression": "rle"}}, "max_attempts": 2, "tile_encoding": "", "input": "in.zip",
            "ingest_s": 0.1, "tiles": [{}, {}]}}"#,
            tile(0),
            tile(1),
            z = "0".repeat(64)
        );
        let manifest = JobManifest::from_json(manifest.as_bytes(), "manifest.json").unwrap();
        let spec = JobSpec {
            job_id: "j".into(),
            input: "in.zip".into(),
            plan_json: String::new(),
            slices: String::new(),
            planner: "hybrid".into(),
            target_samples: None,
            output: "unused".into(),
            tile_size: 2,
            settings: manifest.settings.clone(),
            max_attempts: 2,
            overwrite: false,
            auto_interpolation: false,
            auto_basis: Default::default(),
            skip_estimate: false,
            submitted_unix_ms: 0,
        };
        let location = StoreLocation::open(std::env::temp_dir().to_str().unwrap()).unwrap();
        let mut job = Job::new(spec, location, 1);
        job.start_running(manifest, &[], &cfg);
        st.jobs.insert("j".into(), job);
        (st, cfg)
    }

    fn done(sha: char) -> pb::TileDone {
        pb::TileDone {
            output_blake3: sha.to_string().repeat(64),
            output_bytes: 10,
            ..Default::default()
        }
    }

    #[test]
    fn leases_are_granted_extended_and_committed_with_the_table_in_step() {
        let (mut st, cfg) = running();
        let a = st.grant_lease("w1", &cfg).expect("a tile for w1");
        assert!(st.grant_lease("w1", &cfg).is_none(), "w1 is at its lease limit");
        let b = st.grant_lease("w2", &cfg).expect("the other tile for w2");
        assert_ne!((a.tile_col, &a.output_key), (b.tile_col, &b.output_key));
        assert_eq!(st.jobs["j"].table.as_ref().unwrap().counts().leased, 2);
        // A heartbeat extends its own leases and cancels the others.
        let deadline = Instant::now() + Duration::from_secs(60);
        let cancelled = st.extend_leases(
            "w1",
            vec![a.lease_id.clone(), b.lease_id.clone()],
            deadline,
            cfg.max_lease_lifetime,
        );
        assert_eq!(cancelled, vec![b.lease_id.clone()]);
        // Committing a tile: lease gone from the book, tile done, manifest names the output.
        let la = st.lease_of(&a.lease_id, "w1").unwrap();
        assert!(st.lease_of(&a.lease_id, "w2").is_none(), "a lease is its worker's only");
        assert_eq!(st.commit_tile(&a.lease_id, &la, done('a')), Some(false));
        assert!(st.lease_of(&a.lease_id, "w1").is_none());
        let m = st.jobs["j"].manifest.as_ref().unwrap();
        assert_eq!(m.tiles[a.tile_col as usize].output_key, a.output_key);
        assert_eq!(
            m.tiles[a.tile_col as usize].output_blake3.as_deref(),
            Some(&*"a".repeat(64))
        );
        let lb = st.lease_of(&b.lease_id, "w2").unwrap();
        assert_eq!(st.commit_tile(&b.lease_id, &lb, done('b')), Some(true), "the last tile");
        let job = &st.jobs["j"];
        assert_eq!((job.computed_here, job.pixels_here), (2, 8));
        assert!(st.leases.is_empty());
    }

    #[test]
    fn a_silent_worker_loses_its_leases_and_a_late_commit_voids_the_retry() {
        let (mut st, cfg) = running();
        let a = st.grant_lease("w1", &cfg).unwrap();
        let la = st.lease_of(&a.lease_id, "w1").unwrap();
        // w1 falls silent: its lease fails (counted, retryable) and leaves the book.
        st.workers.get_mut("w1").unwrap().last_seen = Instant::now() - Duration::from_secs(3600);
        st.drop_silent_workers(Instant::now(), cfg.heartbeat_timeout, cfg.store_outage_budget);
        assert!(!st.workers.contains_key("w1"));
        assert!(st.lease_of(&a.lease_id, "w1").is_none());
        let slot = &st.jobs["j"].table.as_ref().unwrap().tiles[a.tile_col as usize];
        assert_eq!(slot.attempts, 1);
        assert!(slot.last_error.as_deref().unwrap().contains("stopped heartbeating"));
        // The tile is leased again to w2 after its backoff ...
        let retry_at = Instant::now() + Duration::from_secs(120);
        let t = st.jobs.get_mut("j").unwrap().table.as_mut().unwrap();
        let (idx, attempt) = t.lease(retry_at, "w2", "lease-retry", cfg.lease_timeout).unwrap();
        assert_eq!((idx, attempt), (a.tile_col as usize, 2));
        // ... and the first attempt's durable output, reported late, still
        // commits the tile (the commit marker decides) and voids the retry.
        st.leases.insert(
            "lease-retry".into(),
            LeaseRef {
                job_id: "j".into(),
                tile: idx,
                worker_id: "w2".into(),
                output_key: "runs/j/tiles/r0_c0.lease-retry.exr".into(),
            },
        );
        assert_eq!(st.commit_tile(&a.lease_id, &la, done('a')), Some(false));
        assert!(st.lease_of("lease-retry", "w2").is_none(), "the retry's lease is void");
        assert_eq!(st.jobs["j"].table.as_ref().unwrap().counts().done, 1);
    }

    #[test]
    fn an_exhausted_tile_fails_the_job_and_drops_its_leases() {
        let (mut st, cfg) = running();
        let a = st.grant_lease("w1", &cfg).unwrap();
        let b = st.grant_lease("w2", &cfg).unwrap();
        st.fail_attempt(
            &a.lease_id,
            Failure::Counted { retryable: false },
            "bad plan".into(),
            cfg.store_outage_budget,
        );
        let job = &st.jobs["j"];
        assert_eq!(job.phase, JobPhase::Failed);
        assert!(
            job.message.contains("bad plan") && job.message.contains("not retryable"),
            "{}",
            job.message
        );
        assert!(
            st.lease_of(&b.lease_id, "w2").is_none(),
            "every lease of an ended job is dropped"
        );
        assert!(
            st.grant_lease("w1", &cfg).is_none(),
            "nothing to lease from a failed job"
        );
    }
}
