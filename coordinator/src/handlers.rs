//! The gRPC handlers: each checks the caller's role and its request,
//! calls the state ([`crate::state`]) or the store, and responds.

use std::sync::Arc;
use std::time::Instant;

use bytes::Bytes;
use tonic::{Request, Response, Status};

use btfstore::manifest::TileCommit;
use btfstore::{keys, StoreLocation};
use proto::pb;

use crate::job::{Job, JobPhase};
use crate::service::{internal, Shared};
use crate::spec::JobSpec;
use crate::state::{Failure, WorkerInfo};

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
        if r.protocol != proto::PROTOCOL_VERSION {
            // A worker of another protocol would fail every tile on a
            // digest it computes differently; refuse it by name instead.
            tracing::warn!(name = %name, protocol = r.protocol, "worker of another cluster protocol refused");
            return Err(Status::failed_precondition(format!(
                "worker {name:?} (version {:?}) speaks cluster protocol {}, this coordinator protocol {} \
                 (object digests are BLAKE3 since protocol 2): run workers and coordinator of one release",
                r.version,
                r.protocol,
                proto::PROTOCOL_VERSION
            )));
        }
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
        let cancelled = inner.extend_leases(&r.worker_id, r.lease_ids, deadline, self.0.cfg.max_lease_lifetime);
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
        Ok(match inner.grant_lease(&r.worker_id, &self.0.cfg) {
            Some(task) => Response::new(pb::LeaseTileResponse {
                task: Some(task),
                retry_after_ms: 0,
            }),
            None => idle,
        })
    }

    async fn report_tile(
        &self,
        req: Request<pb::ReportTileRequest>,
    ) -> Result<Response<pb::ReportTileResponse>, Status> {
        worker_only(&req)?;
        let r = req.into_inner();
        let rejected = Response::new(pb::ReportTileResponse { accepted: false });
        let Some(lease) = self.0.lock().lease_of(&r.lease_id, &r.worker_id) else {
            return Ok(rejected);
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
                if done.output_key != lease.output_key || !is_lower_hex_digest(&done.output_blake3) {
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
                    output_blake3: done.output_blake3.clone(),
                    output_bytes: done.output_bytes,
                    worker: r.worker_id.clone(),
                    attempt,
                };
                let json = serde_json::to_vec(&commit).map_err(internal)?;
                location
                    .put(&keys::tile_done(&lease.job_id, tile.row, tile.col), Bytes::from(json))
                    .await
                    .map_err(|e| Status::unavailable(format!("committing tile r{} c{}: {e}", tile.row, tile.col)))?;
                let Some(finalize) = self.0.lock().commit_tile(&r.lease_id, &lease, done) else {
                    return Ok(rejected);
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
        inner.release_leases(&r.worker_id, &r.lease_ids);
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
                if !existing.spec.same_job(&spec) {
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
                if let Err(e) = state.delete(&keys::job_ended(&id)).await {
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
            if let Err(e) = state.put(&keys::job_record(&id), Bytes::from(record)).await {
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

/// Job ids from the wire are checked before use (and never echoed whole).
fn checked_job_id(id: &str) -> Result<(), Status> {
    btfstore::keys::validate_job_id(id).map_err(|e| Status::invalid_argument(e.to_string()))
}

fn is_lower_hex_digest(s: &str) -> bool {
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
/// size and BLAKE3.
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
    let found = tokio::task::spawn_blocking(move || btfstore::blake3_hex(&bytes))
        .await
        .unwrap_or_default();
    if found != done.output_blake3 {
        return Err(Unverified::Checksum {
            key: key.into(),
            found,
            reported: done.output_blake3.clone(),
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
