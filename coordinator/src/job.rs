//! One job's runtime state: phase, manifest, tile table, counters; how it
//! is reported, and how it is restored from the object store.

use std::time::Instant;

use anyhow::{Context, Result};
use btfstore::manifest::{JobManifest, ManifestState, TileCommit};
use btfstore::{keys, StoreLocation};
use proto::pb;

use crate::config::CoordinatorConfig;
use crate::scheduler::TileTable;
use crate::spec::JobSpec;

/// The state-store record of an ended job (`btfstore::keys::job_ended`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EndedRecord {
    /// How it ended: succeeded, failed or cancelled.
    pub phase: ManifestState,
    /// Why (empty for a success).
    #[serde(default)]
    pub message: String,
    /// The job's tiles, and those done and failed when it ended (0 in
    /// records of older versions): a restarted coordinator's status of the
    /// job shows them.
    #[serde(default)]
    pub tiles_total: u32,
    /// Tiles done when the job ended.
    #[serde(default)]
    pub tiles_done: u32,
    /// Tiles failed when the job ended.
    #[serde(default)]
    pub tiles_failed: u32,
    /// Seconds from submission (or resume) to the end, in the run that ended it.
    #[serde(default)]
    pub elapsed_s: f64,
}

impl EndedRecord {
    /// The record of a job that has ended.
    pub fn of(job: &Job) -> Self {
        let counts = job.table.as_ref().map(|t| t.counts()).unwrap_or_default();
        let restored = job.restored_end.as_ref();
        Self {
            phase: job.phase.to_manifest(),
            message: job.message.clone(),
            tiles_total: job
                .manifest
                .as_ref()
                .map_or(restored.map_or(0, |r| r.tiles_total), |m| m.tiles.len() as u32),
            tiles_done: if job.table.is_some() {
                counts.done as u32
            } else {
                restored.map_or(0, |r| r.tiles_done)
            },
            tiles_failed: if job.table.is_some() {
                counts.failed as u32
            } else {
                restored.map_or(0, |r| r.tiles_failed)
            },
            elapsed_s: job.elapsed_s(),
        }
    }

    /// Reads a record; one that does not parse reads as a failure that
    /// says so (the job is listed, never resumed).
    pub fn parse(bytes: &[u8]) -> Self {
        serde_json::from_slice(bytes).unwrap_or_else(|e| Self {
            phase: ManifestState::Failed,
            message: format!("the job's end record is unreadable: {e}"),
            tiles_total: 0,
            tiles_done: 0,
            tiles_failed: 0,
            elapsed_s: 0.0,
        })
    }
}

/// Where a job is in its life: ingesting, running, or ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobPhase {
    /// Its input is being ingested (or, on a reopen or resume, its committed
    /// tiles checked).
    Ingesting,
    /// Its tiles are being leased to workers.
    Running,
    /// Every tile's output is committed and verified.
    Succeeded,
    /// Ended without a complete output (the job's message says why).
    Failed,
    /// Cancelled by a client.
    Cancelled,
}

impl JobPhase {
    /// Whether the job has ended (succeeded, failed or cancelled).
    pub fn is_terminal(self) -> bool {
        matches!(self, JobPhase::Succeeded | JobPhase::Failed | JobPhase::Cancelled)
    }

    fn wire(self) -> pb::JobState {
        match self {
            JobPhase::Ingesting => pb::JobState::Ingesting,
            JobPhase::Running => pb::JobState::Running,
            JobPhase::Succeeded => pb::JobState::Succeeded,
            JobPhase::Failed => pb::JobState::Failed,
            JobPhase::Cancelled => pb::JobState::Cancelled,
        }
    }

    /// The phase a manifest state stands for.
    pub fn from_manifest(s: ManifestState) -> Self {
        match s {
            ManifestState::Running => JobPhase::Running,
            ManifestState::Succeeded => JobPhase::Succeeded,
            ManifestState::Failed => JobPhase::Failed,
            ManifestState::Cancelled => JobPhase::Cancelled,
        }
    }

    /// The manifest state of this phase (ingesting and running are both
    /// recorded as running).
    pub fn to_manifest(self) -> ManifestState {
        match self {
            JobPhase::Succeeded => ManifestState::Succeeded,
            JobPhase::Failed => ManifestState::Failed,
            JobPhase::Cancelled => ManifestState::Cancelled,
            JobPhase::Ingesting | JobPhase::Running => ManifestState::Running,
        }
    }
}

/// One job known to this coordinator, from submission (or resume) to its end.
#[derive(Debug)]
pub struct Job {
    /// The job as submitted.
    pub spec: JobSpec,
    /// The job's output location.
    pub location: StoreLocation,
    /// Registration order in this coordinator; tiles are leased from jobs in
    /// this order.
    pub seq: u64,
    /// Where the job is in its life.
    pub phase: JobPhase,
    /// Why the job failed or was cancelled, or what it is waiting for (shown in
    /// its status).
    pub message: String,
    /// The job's manifest, from the start of its running phase on.
    pub manifest: Option<JobManifest>,
    /// The job's tile table, from the start of its running phase on.
    pub table: Option<TileTable>,
    /// When the job was submitted, resumed or reopened by this process (its
    /// status's elapsed time).
    pub submitted: Instant,
    /// The fraction of tiles the ingest has written, 0 to 1.
    pub ingest_progress: f64,
    /// When the running phase began in this process (the base of the tile and
    /// pixel rates).
    pub running_since: Option<Instant>,
    /// Tiles finished by this process (not restored at a restart).
    pub computed_here: u32,
    /// Tiles already done when the running phase began (committed by an
    /// earlier run).
    pub restored: u32,
    /// Pixels of the tiles finished by this process.
    pub pixels_here: u64,
    /// Per-stage times in seconds, summed over the tiles finished by this
    /// process.
    pub timings: pb::TileTimings,
    /// Bumped on every manifest change; `written` is the newest version
    /// known to be in the store (writes are serialised and versioned, so a
    /// stale snapshot never overwrites a newer one).
    pub version: u64,
    /// The newest manifest version known to be in the store.
    pub written: u64,
    /// The terminal state is recorded in the state store (`jobs/<id>.ended`).
    pub ended_recorded: bool,
    /// The ingest task, aborted when the job is cancelled.
    pub ingest_task: Option<tokio::task::AbortHandle>,
    /// Since when the object store has been failing this job's tiles (reset
    /// by every committed tile).
    pub store_trouble_since: Option<Instant>,
    /// When the job ended in this process: its status's clock stops there.
    pub ended_at: Option<Instant>,
    /// The end record a restarted coordinator found for the job (its tile
    /// counts and elapsed time, shown while no manifest is loaded).
    pub restored_end: Option<EndedRecord>,
}

impl Job {
    /// A newly registered job, ingesting, with registration number `seq`.
    pub fn new(spec: JobSpec, location: StoreLocation, seq: u64) -> Self {
        Self {
            spec,
            location,
            seq,
            phase: JobPhase::Ingesting,
            message: String::new(),
            manifest: None,
            table: None,
            submitted: Instant::now(),
            ingest_progress: 0.0,
            running_since: None,
            computed_here: 0,
            restored: 0,
            pixels_here: 0,
            timings: pb::TileTimings::default(),
            version: 0,
            written: 0,
            ended_recorded: false,
            ingest_task: None,
            store_trouble_since: None,
            ended_at: None,
            restored_end: None,
        }
    }

    /// Seconds from submission (or resume) to now, or to the end.
    pub fn elapsed_s(&self) -> f64 {
        if let (None, Some(r)) = (&self.table, &self.restored_end) {
            return r.elapsed_s;
        }
        self.ended_at
            .unwrap_or_else(Instant::now)
            .saturating_duration_since(self.submitted)
            .as_secs_f64()
    }

    /// The tile table and the manifest, which a job has from the start of
    /// its running phase on (they stay after it ends, for its status and
    /// its final manifest write).
    pub fn tiles_mut(&mut self) -> Option<(&mut TileTable, &mut JobManifest)> {
        match (&mut self.table, &mut self.manifest) {
            (Some(t), Some(m)) => Some((t, m)),
            _ => None,
        }
    }

    /// Marks the manifest changed.
    pub fn touch(&mut self) {
        self.version += 1;
    }

    /// Enters the running phase with a manifest; tiles already committed
    /// (`done`) are restored, not recomputed.
    pub fn start_running(&mut self, manifest: JobManifest, done: &[(usize, TileCommit)], cfg: &CoordinatorConfig) {
        let now = Instant::now();
        let mut table = TileTable::new(
            manifest.tiles.len(),
            manifest.max_attempts,
            cfg.retry_backoff,
            cfg.max_retry_backoff,
            now,
        );
        let mut manifest = manifest;
        for (i, t) in manifest.tiles.iter().enumerate() {
            if t.output_blake3.is_some() {
                table.mark_done(i);
            }
        }
        for (i, c) in done {
            let t = &mut manifest.tiles[*i];
            t.output_key = c.output_key.clone();
            t.output_blake3 = Some(c.output_blake3.clone());
            t.output_bytes = c.output_bytes;
            table.mark_done(*i);
        }
        self.restored = table.counts().done as u32;
        self.phase = JobPhase::from_manifest(manifest.state);
        self.message = manifest.message.clone();
        if self.phase == JobPhase::Running && table.all_done() {
            self.phase = JobPhase::Succeeded;
            manifest.state = ManifestState::Succeeded;
        }
        if self.phase.is_terminal() {
            self.ended_at.get_or_insert(now);
        }
        self.manifest = Some(manifest);
        self.table = Some(table);
        self.running_since = Some(now);
        self.touch();
    }

    /// Ends the job (failed or cancelled) with a message.
    pub fn finish(&mut self, phase: JobPhase, message: String) {
        if phase.is_terminal() {
            self.ended_at.get_or_insert_with(Instant::now);
        }
        self.phase = phase;
        self.message = message.clone();
        if let Some(m) = &mut self.manifest {
            m.state = phase.to_manifest();
            m.message = message;
        }
        if let Some(t) = self.ingest_task.take() {
            t.abort();
        }
        self.touch();
    }

    /// The job's status for clients, with `workers` the number of
    /// registered workers.
    pub fn status(&self, workers: usize) -> pb::JobStatusResponse {
        let mut counts = self.table.as_ref().map(|t| t.counts()).unwrap_or_default();
        let mut total = self.manifest.as_ref().map_or(0, |m| m.tiles.len());
        if let (None, Some(r)) = (&self.table, &self.restored_end) {
            // Ended before this process started: the end record's counts.
            total = r.tiles_total as usize;
            counts.done = r.tiles_done as usize;
            counts.failed = r.tiles_failed as usize;
        }
        // The clock stops when the job ends: a finished job's rates stay put.
        let until = self.ended_at.unwrap_or_else(Instant::now);
        let run_s = self
            .running_since
            .map_or(0.0, |t| until.saturating_duration_since(t).as_secs_f64());
        let tiles_per_s = if run_s > 0.0 {
            self.computed_here as f64 / run_s
        } else {
            0.0
        };
        let remaining = (counts.pending + counts.leased) as f64;
        pb::JobStatusResponse {
            job_id: self.spec.job_id.clone(),
            state: self.phase.wire() as i32,
            message: if self.phase == JobPhase::Ingesting && self.message.is_empty() {
                format!("ingesting ({:.0} % of tiles written)", 100.0 * self.ingest_progress)
            } else {
                self.message.clone()
            },
            tiles_total: total as u32,
            tiles_pending: counts.pending as u32,
            tiles_leased: counts.leased as u32,
            tiles_done: counts.done as u32,
            tiles_failed: counts.failed as u32,
            tiles_computed_here: self.computed_here,
            retries: self.table.as_ref().map_or(0, |t| t.retries),
            elapsed_s: self.elapsed_s(),
            tiles_per_s,
            pixels_per_s: if run_s > 0.0 {
                self.pixels_here as f64 / run_s
            } else {
                0.0
            },
            eta_s: if self.phase.is_terminal() {
                0.0
            } else if tiles_per_s > 0.0 {
                remaining / tiles_per_s
            } else {
                -1.0
            },
            ingest_s: self.manifest.as_ref().map_or(0.0, |m| m.ingest_s),
            timings: Some(self.timings),
            workers: workers as u32,
            output: self.location.url().to_string(),
            pairs_planned: self.manifest.as_ref().map_or(0, |m| m.pairs_planned as u32),
            estimated_rmse: self.manifest.as_ref().and_then(|m| m.estimated_rmse).unwrap_or(0.0),
        }
    }
}

/// The commit markers of a job's finished tiles, checked against its
/// manifest (a marker for another grid or key is ignored with a warning).
pub async fn read_commits(location: &StoreLocation, manifest: &JobManifest) -> Result<Vec<(usize, TileCommit)>> {
    let job = manifest.job_id.as_str();
    let mut out = Vec::new();
    for key in location.list(&keys::done_prefix(job)).await? {
        let bytes = location.get(&key).await?;
        let commit: TileCommit = match serde_json::from_slice(&bytes) {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(key, error = %e, "ignoring an unreadable commit marker");
                continue;
            }
        };
        let in_grid = commit.row < manifest.grid_rows && commit.col < manifest.grid_cols;
        let idx = if in_grid {
            commit.row * manifest.grid_cols + commit.col
        } else {
            0
        };
        let fits = in_grid
            && keys::is_tile_output(job, &commit.output_key, commit.row, commit.col)
            && key == keys::tile_done(job, commit.row, commit.col);
        if fits {
            out.push((idx, commit));
        } else {
            tracing::warn!(key, "ignoring a commit marker that does not match the manifest");
        }
    }
    Ok(out)
}

/// The committed tiles whose output is not in the store as committed
/// (missing, or of another size): one listing of the job's tile folder.
/// `committed` is `(tile index, output key, output bytes)`.
pub async fn missing_outputs(
    location: &StoreLocation,
    job: &str,
    committed: &[(usize, String, u64)],
) -> Result<Vec<(usize, String)>> {
    let present: std::collections::HashMap<String, u64> = location
        .list_sizes(&keys::tiles_prefix(job))
        .await?
        .into_iter()
        .collect();
    Ok(committed
        .iter()
        .filter_map(|(i, key, bytes)| match present.get(key) {
            Some(size) if size == bytes => None,
            Some(size) => Some((*i, format!("{key} holds {size} bytes, {bytes} were committed"))),
            None => Some((*i, format!("{key} is missing"))),
        })
        .collect())
}

/// Loads a job's manifest, if the ingest got that far.
pub async fn load_manifest(location: &StoreLocation) -> Result<Option<JobManifest>> {
    match location.get_opt(keys::MANIFEST).await? {
        None => Ok(None),
        Some(b) => Ok(Some(
            JobManifest::from_json(&b, keys::MANIFEST).with_context(|| format!("in {}", location.url()))?,
        )),
    }
}
