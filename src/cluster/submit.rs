//! Submitting a job and following it to its end with a progress bar.

use std::time::Duration;

use anyhow::{bail, Result};
use indicatif::{ProgressBar, ProgressStyle};
use proto::pb::{self, JobState};
use proto::CoordinatorClient;

/// Submits a job and waits for it to end (see [`wait_for_job`]).
pub async fn submit_and_wait(
    client: &mut CoordinatorClient,
    req: pb::SubmitJobRequest,
    progress: &ProgressBar,
) -> Result<pb::JobStatusResponse> {
    let id = client.submit_job(req).await?.into_inner().job_id;
    wait_for_job(client, &id, progress).await
}

/// Polls a job's status until it ends; errors when it failed or was
/// cancelled (with the coordinator's message, which names the tile).
pub async fn wait_for_job(
    client: &mut CoordinatorClient,
    job_id: &str,
    progress: &ProgressBar,
) -> Result<pb::JobStatusResponse> {
    // Ingest has no tile count yet: a spinner with the coordinator's
    // message; the tile bar once the job runs.
    let ingest_style = ProgressStyle::with_template("{spinner} {msg}, {elapsed}").expect("valid template");
    let tiles_style = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} tiles, {elapsed} (eta {eta})")
        .expect("valid template")
        .progress_chars("=> ");
    progress.set_style(ingest_style.clone());
    let mut showing_tiles = false;
    let mut unreachable = 0;
    loop {
        let status = match client.job_status(pb::JobStatusRequest { job_id: job_id.into() }).await {
            Ok(s) => {
                unreachable = 0;
                s.into_inner()
            }
            // A coordinator restarting is not the job's end.
            Err(s) if s.code() == tonic::Code::Unavailable && unreachable < 120 => {
                unreachable += 1;
                tokio::time::sleep(Duration::from_millis(500)).await;
                continue;
            }
            Err(s) => bail!("job {job_id}: {}", s.message()),
        };
        let state = JobState::try_from(status.state).unwrap_or(JobState::Unspecified);
        if state == JobState::Ingesting || status.tiles_total == 0 {
            if showing_tiles {
                progress.set_style(ingest_style.clone());
                showing_tiles = false;
            }
            progress.tick();
        } else {
            if !showing_tiles {
                progress.set_style(tiles_style.clone());
                showing_tiles = true;
            }
            progress.set_length(status.tiles_total as u64);
            progress.set_position(status.tiles_done as u64);
        }
        progress.set_message(match state {
            JobState::Ingesting => status.message.clone(),
            _ => format!("job {job_id} {} workers", status.workers),
        });
        match state {
            JobState::Succeeded => {
                progress.finish_and_clear();
                return Ok(status);
            }
            JobState::Failed | JobState::Cancelled => {
                progress.finish_and_clear();
                bail!(
                    "job {job_id} {}: {}",
                    state.as_str_name().trim_start_matches("JOB_STATE_").to_lowercase(),
                    status.message
                )
            }
            _ => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}
