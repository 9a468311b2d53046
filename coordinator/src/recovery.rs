//! Bringing jobs back: the records a restarted coordinator resumes from,
//! a job reopened from its output store (manifest, commit markers, lost
//! outputs), and the ingest task.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use btfstore::manifest::TileCommit;
use btfstore::{keys, StoreLocation};

use crate::job::{self, Job, JobPhase};
use crate::service::Shared;
use crate::spec::JobSpec;

impl Shared {
    /// Resumes the unfinished jobs recorded in the state store. A job
    /// recorded as ended (`jobs/<id>.ended`) is listed, not resumed; an
    /// unreadable record is listed as failed with the reason; a job whose
    /// output store cannot be read yet waits for it (see [`Self::spawn_reopen`]).
    pub async fn resume(self: &Arc<Self>) -> anyhow::Result<()> {
        let Some(state) = self.cfg.state.clone() else {
            return Ok(());
        };
        let records = state.list(keys::JOB_RECORDS).await?;
        let mut specs = Vec::new();
        for key in records.iter().filter(|k| k.ends_with(".json")) {
            let bytes = state.get(key).await?;
            let record_id = key
                .trim_start_matches(keys::JOB_RECORDS)
                .trim_start_matches('/')
                .trim_end_matches(".json")
                .to_string();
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
            specs.push(spec);
        }
        // Listed in submission order, as before the restart (the store lists by key).
        specs.sort_by(|a, b| (a.submitted_unix_ms, &a.job_id).cmp(&(b.submitted_unix_ms, &b.job_id)));
        for spec in specs {
            let location = match self.open_output(&spec.output) {
                Ok(l) => l,
                Err(e) => {
                    self.insert_failed(spec, format!("cannot open the job's output: {e}"));
                    continue;
                }
            };
            let id = spec.job_id.clone();
            let ended = state.get_opt(&keys::job_ended(&id)).await?;
            {
                let mut inner = self.lock();
                inner.next_id += 1;
                let seq = inner.next_id;
                let mut job = Job::new(spec, location, seq);
                if let Some(record) = &ended {
                    let r = job::EndedRecord::parse(record);
                    let phase = match JobPhase::from_manifest(r.phase) {
                        // A record says how a job ended; "running" is not an end.
                        JobPhase::Running | JobPhase::Ingesting => JobPhase::Failed,
                        p => p,
                    };
                    job.finish(phase, r.message.clone());
                    job.restored_end = Some(r);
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
    pub(crate) fn insert_unreadable(&self, id: &str, message: String) {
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
            auto_interpolation: false,
            auto_basis: Default::default(),
            skip_estimate: false,
            max_attempts: 1,
            overwrite: false,
            submitted_unix_ms: 0,
        };
        self.insert_failed(spec, message);
    }

    /// Lists a job that cannot be resumed as failed, with the reason. Its
    /// output is never opened, so the job gets a placeholder location (the
    /// temporary folder) that nothing writes to: a job without a manifest
    /// writes no manifest, and its end is not recorded again.
    pub(crate) fn insert_failed(&self, spec: JobSpec, message: String) {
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
                                t.output_blake3 = None;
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

    pub(crate) fn spawn_ingest(self: Arc<Self>, job_id: String) {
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
}

/// A job's manifest, its commit markers, and the committed tiles whose
/// output is not in the store as committed; `None` when the output holds
/// no manifest of this job (its ingest had not finished).
type Reopened = (btfstore::JobManifest, Vec<(usize, TileCommit)>, Vec<(usize, String)>);

pub(crate) async fn load_for_reopen(location: &StoreLocation, job_id: &str) -> anyhow::Result<Option<Reopened>> {
    let Some(manifest) = job::load_manifest(location).await?.filter(|m| m.job_id == job_id) else {
        return Ok(None);
    };
    if manifest.format_version < btfstore::manifest::FORMAT_VERSION {
        // Its digests are of another algorithm than the workers check
        // (SHA-256 in version 1); resuming would fail every tile on a
        // checksum. What it committed still exports.
        anyhow::bail!(
            "the job's manifest is format version {} ({} digests), written by an earlier version; \
             its committed tiles still export (btf export); submit it again as a new job with overwrite to recompute it",
            manifest.format_version,
            manifest.digest_name()
        );
    }
    let commits = job::read_commits(location, &manifest).await?;
    let mut committed: BTreeMap<usize, (String, u64)> = manifest
        .tiles
        .iter()
        .enumerate()
        .filter(|(_, t)| t.output_blake3.is_some())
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
pub(crate) fn is_transient(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<btfstore::StoreError>(),
            Some(btfstore::StoreError::Storage { .. })
        )
    })
}
