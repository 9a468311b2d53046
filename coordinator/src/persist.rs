//! What the coordinator makes durable: manifests (serialised, versioned
//! writes), ended-job records, and a job's success, announced only once
//! every committed output is verified and the final manifest is written.

use std::time::Instant;

use bytes::Bytes;

use btfstore::{keys, StoreLocation};

use crate::job::{self, JobPhase};
use crate::service::Shared;

impl Shared {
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
                    let record = serde_json::to_string(&job::EndedRecord::of(j)).expect("an ended record serialises");
                    (j.spec.job_id.clone(), record)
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
                match state.put(&keys::job_ended(&id), Bytes::from(record)).await {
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
                    m.tiles[*i].output_blake3 = None;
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
}
