//! Load test of the coordinator against simulated workers on loopback
//! (issue 15 §5): many lightweight workers in one process, each a real
//! gRPC client that registers, heartbeats, leases a tile, "computes" for a
//! fixed time, writes a small output object to the store and reports it
//! (the coordinator verifies the object and commits the tile exactly as for
//! a real worker). Prints the lease+report round trips per second the
//! coordinator sustains (no compute time) and the scheduling efficiency
//! (busy worker-time / (workers × wall time)) for jobs of UBO2003 256² and
//! UBO2014 400² tile counts at 8, 64 and 256 workers.
//!
//!     cargo run --release --example coordinator_load [-- --work-ms 200]
//!
//! The job's input is a small synthetic archive (15 directions) cut into
//! as many tiles as the real job has: what the coordinator schedules is
//! tiles, whatever their pairs.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use btfio::{write_btf, ArchiveForm, RgbImage};
use btfstore::StoreLocation;
use bytes::Bytes;
use planner::{Layout, SamplingPlan};
use proto::pb::{self, JobState};
use proto::ClusterToken;

struct Job {
    name: &'static str,
    /// Image edge and tile edge giving the real job's tile count.
    size: usize,
    tile: usize,
}

const JOBS: [Job; 3] = [
    Job {
        name: "UBO2003 256² (32 px tiles: 64 tiles)",
        size: 256,
        tile: 32,
    },
    Job {
        name: "UBO2014 400² (16 px tiles: 625 tiles)",
        size: 400,
        tile: 16,
    },
    Job {
        name: "throughput job (4096 tiles)",
        size: 256,
        tile: 4,
    },
];

fn archive(dir: &std::path::Path, size: usize) -> Result<(std::path::PathBuf, SamplingPlan)> {
    let layout = Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)])?;
    let path = dir.join(format!("input-{size}"));
    if !path.exists() {
        write_btf(&path, &layout, ArchiveForm::ExrFolder, |l, v| {
            Ok(RgbImage {
                width: size,
                height: size,
                data: vec![0.1 + 0.01 * (l + v) as f32; size * size * 3],
            })
        })?;
    }
    let plan = SamplingPlan::uniform(&layout, 60);
    Ok((path, plan))
}

#[derive(Default)]
struct Totals {
    round_trips: AtomicU64,
    busy_us: AtomicU64,
}

async fn simulated_worker(
    addr: String,
    token: ClusterToken,
    work: Duration,
    totals: Arc<Totals>,
    done: Arc<tokio::sync::Notify>,
    finished: Arc<std::sync::atomic::AtomicBool>,
) -> Result<()> {
    let mut client = proto::connect(&addr, &token, None).await?;
    let reg = client
        .register_worker(pb::RegisterWorkerRequest {
            name: "simulated".into(),
            threads: 1,
            max_leases: 1,
            version: env!("CARGO_PKG_VERSION").into(),
            protocol: proto::PROTOCOL_VERSION,
        })
        .await?
        .into_inner();
    let worker_id = reg.worker_id.clone();
    let heartbeat = {
        let (mut c, id, every) = (
            client.clone(),
            worker_id.clone(),
            Duration::from_millis(reg.heartbeat_interval_ms.max(50) as u64),
        );
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(every).await;
                let _ = c
                    .heartbeat(pb::HeartbeatRequest {
                        worker_id: id.clone(),
                        lease_ids: Vec::new(),
                    })
                    .await;
            }
        })
    };
    let mut stores: std::collections::HashMap<String, StoreLocation> = Default::default();
    while !finished.load(Ordering::Relaxed) {
        let r = client
            .lease_tile(pb::LeaseTileRequest {
                worker_id: worker_id.clone(),
            })
            .await?
            .into_inner();
        let Some(task) = r.task else {
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_millis(r.retry_after_ms.clamp(1, 500) as u64)) => {}
                _ = done.notified() => {}
            }
            continue;
        };
        let t = Instant::now();
        tokio::time::sleep(work).await;
        totals
            .busy_us
            .fetch_add(t.elapsed().as_micros() as u64, Ordering::Relaxed);
        let store = match stores.get(&task.store_url) {
            Some(s) => s.clone(),
            None => {
                let s = StoreLocation::open(&task.store_url)?;
                stores.insert(task.store_url.clone(), s.clone());
                s
            }
        };
        let bytes = Bytes::from(format!("simulated output of {}", task.lease_id).into_bytes());
        let sha = btfstore::blake3_hex(&bytes);
        let len = bytes.len() as u64;
        store.put(&task.output_key, bytes).await?;
        client
            .report_tile(pb::ReportTileRequest {
                worker_id: worker_id.clone(),
                lease_id: task.lease_id.clone(),
                outcome: Some(pb::report_tile_request::Outcome::Done(pb::TileDone {
                    output_key: task.output_key.clone(),
                    output_blake3: sha,
                    output_bytes: len,
                    ..Default::default()
                })),
            })
            .await?;
        totals.round_trips.fetch_add(1, Ordering::Relaxed);
    }
    heartbeat.abort();
    Ok(())
}

/// One job on `workers` simulated workers: (tiles, wall seconds from the
/// job's first lease to its success, round trips, efficiency).
async fn run(dir: &std::path::Path, job: &Job, workers: usize, work: Duration) -> Result<(usize, f64, u64, f64)> {
    let (input, plan) = archive(dir, job.size)?;
    let token = ClusterToken::random()?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let cfg = coordinator::CoordinatorConfig {
        // Room for every simulated worker's heartbeat under load.
        heartbeat_timeout: Duration::from_secs(60),
        lease_timeout: Duration::from_secs(120),
        ..Default::default()
    };
    let handle = coordinator::serve(cfg, listener, token.clone(), None, async move {
        let _ = stop_rx.wait_for(|s| *s).await;
    })
    .await?;
    let addr = handle.addr.to_string();
    let mut client = proto::connect(&addr, &token, None).await?;
    let store = tempfile::tempdir_in(dir)?;
    let id = client
        .submit_job(pb::SubmitJobRequest {
            input: input.display().to_string(),
            plan_json: plan.to_json(),
            output: store.path().display().to_string(),
            tile_size: job.tile as u32,
            ..Default::default()
        })
        .await?
        .into_inner()
        .job_id;
    // Wait for the ingest: the load is the scheduling, not the reading.
    loop {
        let s = client
            .job_status(pb::JobStatusRequest { job_id: id.clone() })
            .await?
            .into_inner();
        if JobState::try_from(s.state)? == JobState::Running {
            break;
        }
        anyhow::ensure!(JobState::try_from(s.state)? == JobState::Ingesting, "job {id}: {s:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let totals = Arc::new(Totals::default());
    let done = Arc::new(tokio::sync::Notify::new());
    let finished = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let t = Instant::now();
    let tasks: Vec<_> = (0..workers)
        .map(|_| {
            tokio::spawn(simulated_worker(
                addr.clone(),
                token.clone(),
                work,
                totals.clone(),
                done.clone(),
                finished.clone(),
            ))
        })
        .collect();
    let s = loop {
        let s = client
            .job_status(pb::JobStatusRequest { job_id: id.clone() })
            .await?
            .into_inner();
        match JobState::try_from(s.state)? {
            JobState::Succeeded => break s,
            JobState::Failed | JobState::Cancelled => anyhow::bail!("job {id} ended: {}", s.message),
            _ => tokio::time::sleep(Duration::from_millis(5)).await,
        }
    };
    let wall = t.elapsed().as_secs_f64();
    finished.store(true, Ordering::Relaxed);
    done.notify_waiters();
    for task in tasks {
        task.await.context("simulated worker")??;
    }
    let _ = stop_tx.send(true);
    handle.join().await?;
    let busy = totals.busy_us.load(Ordering::Relaxed) as f64 / 1e6;
    Ok((
        s.tiles_total as usize,
        wall,
        totals.round_trips.load(Ordering::Relaxed),
        busy / (workers as f64 * wall),
    ))
}

#[tokio::main]
async fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let work_ms: u64 = args
        .iter()
        .position(|a| a == "--work-ms")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(200);
    let dir = tempfile::tempdir()?;
    println!(
        "| job | simulated workers | tiles | work per tile ms | wall s | lease+report round trips/s | efficiency |"
    );
    println!("|---|---|---|---|---|---|---|");
    let row = |job: &Job, workers: usize, work: u64, r: (usize, f64, u64, f64)| {
        let efficiency = if work == 0 {
            "-".to_string()
        } else {
            format!("{:.1} %", 100.0 * r.3)
        };
        println!(
            "| {} | {workers} | {} | {work} | {:.2} | {:.0} | {efficiency} |",
            job.name,
            r.0,
            r.1,
            r.2 as f64 / r.1,
        )
    };
    // Throughput: no compute, as many round trips as the coordinator takes.
    for workers in [8, 64, 256] {
        let r = run(dir.path(), &JOBS[2], workers, Duration::ZERO).await?;
        row(&JOBS[2], workers, 0, r);
    }
    // Efficiency with a fixed compute time per tile.
    for job in &JOBS[..2] {
        for workers in [8, 64, 256] {
            let r = run(dir.path(), job, workers, Duration::from_millis(work_ms)).await?;
            row(job, workers, work_ms, r);
        }
    }
    Ok(())
}
