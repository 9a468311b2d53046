//! `btf coordinator`, `btf worker`, `btf submit`, `btf status`,
//! `btf cancel`, `btf export`: the cluster's parts run separately.

use std::time::Duration;

use anyhow::{Context, Result};
use btfstore::StoreLocation;
use coordinator::CoordinatorConfig;
use proto::pb::{self, JobState};
use proto::{ClientTls, ClusterToken, ServerTls};

use crate::cli::{
    CancelArgs, ConnectArgs, CoordinatorArgs, ExportArgs, HealthArgs, StatusArgs, SubmitArgs, WorkerArgs,
};
use crate::cluster::{export_job, runtime, shutdown_signal, submit_and_wait};

fn seconds(s: f64, what: &str) -> Result<Duration> {
    anyhow::ensure!(
        s.is_finite() && s > 0.0 && s < 86_400.0,
        "{what} must be a positive number of seconds"
    );
    Ok(Duration::from_secs_f64(s))
}

async fn client(c: &ConnectArgs) -> Result<proto::CoordinatorClient> {
    let token = ClusterToken::load(c.token_file.as_deref())?;
    let tls = c.tls_ca.as_ref().map(|ca| ClientTls {
        ca: ca.clone(),
        domain: c.tls_domain.clone(),
    });
    Ok(proto::connect(&c.coordinator, &token, tls.as_ref()).await?)
}

pub fn coordinator(args: CoordinatorArgs) -> Result<()> {
    let worker_token = ClusterToken::load(args.token_file.as_deref())?;
    let token = match &args.client_token_file {
        Some(f) => {
            let client = ClusterToken::load(Some(f))?;
            anyhow::ensure!(
                client != worker_token,
                "--client-token-file holds the cluster (worker) token: give clients a token of their own"
            );
            proto::TokenCheck::with_roles(worker_token, client)
        }
        None => {
            tracing::info!("one token for workers and clients (--client-token-file separates them)");
            proto::TokenCheck::new(worker_token)
        }
    };
    let state = StoreLocation::open(&args.state)?;
    let cfg = CoordinatorConfig {
        state: Some(state),
        heartbeat_timeout: seconds(args.heartbeat_timeout_s, "--heartbeat-timeout-s")?,
        lease_timeout: seconds(args.lease_timeout_s, "--lease-timeout-s")?,
        store_outage_budget: seconds(args.store_outage_budget_s, "--store-outage-budget-s")?,
        max_leases_per_worker: args.max_leases_per_worker.max(1),
        max_concurrent_ingests: args.max_concurrent_ingests.max(1),
        ..CoordinatorConfig::default()
    };
    let tls = match (args.tls_cert, args.tls_key) {
        (Some(cert), Some(key)) => Some(ServerTls { cert, key }),
        _ => None,
    };
    runtime()?.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&args.listen)
            .await
            .with_context(|| format!("binding {}", args.listen))?;
        let addr = listener.local_addr()?;
        if !addr.ip().is_loopback() && tls.is_none() {
            anyhow::ensure!(
                args.allow_plaintext_network,
                "refusing to listen on {addr} without TLS: the cluster token and every job would cross the \
                 network in the clear. Pass --tls-cert/--tls-key, listen on loopback, or pass \
                 --allow-plaintext-network for a private network"
            );
            tracing::warn!(%addr, "listening on a non-loopback address without TLS (--allow-plaintext-network)");
        }
        let handle = coordinator::serve(cfg, listener, token, tls, shutdown_signal()).await?;
        // Scripts and tests read the bound address (useful with port 0).
        println!("coordinator listening on {}", handle.addr);
        handle.join().await
    })
}

pub fn worker(args: WorkerArgs) -> Result<()> {
    let token = ClusterToken::load(args.connect.token_file.as_deref())?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!((1..=1024).contains(&threads), "--threads must be 1…1024");
    let name = args.name.unwrap_or_else(|| {
        std::fs::read_to_string("/etc/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "worker".into())
    });
    let cfg = worker::WorkerConfig {
        coordinator: args.connect.coordinator.clone(),
        token,
        tls: args.connect.tls_ca.as_ref().map(|ca| ClientTls {
            ca: ca.clone(),
            domain: args.connect.tls_domain.clone(),
        }),
        threads,
        name,
        stores: worker::execute::StorePolicy {
            allowed: args
                .allow_stores
                .iter()
                .filter(|u| !u.trim().is_empty())
                .map(|u| StoreLocation::open(u).map(|l| l.url().to_string()))
                .collect::<Result<_, _>>()
                .context("--allow-store")?,
            outage_budget: seconds(args.store_outage_budget_s, "--store-outage-budget-s")?,
        },
    };
    if cfg.stores.allowed.is_empty() {
        tracing::warn!("this worker writes to any store the coordinator names; restrict it with --allow-store");
    }
    let stats = runtime()?.block_on(worker::run(cfg, shutdown_signal()))?;
    eprintln!(
        "worker stopped: {} tiles done, {} failed",
        stats.tiles_done, stats.tiles_failed
    );
    Ok(())
}

pub fn submit(args: SubmitArgs) -> Result<()> {
    // auto: the coordinator chooses at ingest, from the planned images.
    let auto = args.interp.interpolation == "auto";
    let opts = if auto {
        args.interp.options_for(planner::Interpolation::CUBIC)?
    } else {
        args.interp.options()?
    };
    let named_basis =
        args.interp.basis.is_some() || args.interp.basis_rank.is_some() || args.interp.basis_ridge.is_some();
    let plan_json = match &args.plan {
        Some(p) => super::reconstruct::read_plan(p)?.to_json(),
        None => String::new(),
    };
    let req = pb::SubmitJobRequest {
        job_id: args.job_id.clone().unwrap_or_default(),
        input: args.input.clone(),
        plan_json,
        slices: args.slices.clone().unwrap_or_default(),
        planner: args.planner.clone(),
        target_samples: args.target_samples.unwrap_or(0),
        output: args.output.clone(),
        tile_size: u32::try_from(args.interp.tile.unwrap_or(0)).context("--tile too large")?,
        settings: Some(btfstore::wire::to_wire(&btfstore::ReconstructionSettings {
            interpolation: opts.interpolation,
            outside_hull: opts.outside,
            clamp: opts.clamp,
            tile_compression: args.tile_compression,
            basis: (opts.interpolation.needs_basis() && !auto || auto && named_basis).then(|| {
                btfstore::manifest::BasisSettings {
                    source: args
                        .interp
                        .basis
                        .as_ref()
                        .map_or_else(|| btfio::basis::BUILTIN.to_string(), |p| p.display().to_string()),
                    rank: args.interp.basis_rank,
                    ridge: args.interp.basis_ridge,
                    key: String::new(),
                    blake3: String::new(),
                }
            }),
        })),
        max_attempts: args.max_attempts,
        overwrite: args.overwrite,
        auto_interpolation: auto,
        auto_basis: match args.interp.auto_basis {
            btfeval::estimate::AutoBasis::MaterialPlans => "material-plans",
            btfeval::estimate::AutoBasis::Always => "always",
            btfeval::estimate::AutoBasis::Never => "never",
        }
        .into(),
        skip_estimate: args.no_estimate,
    };
    runtime()?.block_on(async move {
        let mut c = client(&args.connect).await?;
        if args.no_wait {
            let id = c.submit_job(req).await?.into_inner().job_id;
            println!("{id}");
            return Ok(());
        }
        let status = submit_and_wait(&mut c, req, &super::progress_bar()).await?;
        print_status(&status, args.json);
        Ok(())
    })
}

fn status_json(s: &pb::JobStatusResponse) -> serde_json::Value {
    let t = s.timings.unwrap_or_default();
    serde_json::json!({
        "job_id": s.job_id,
        "state": JobState::try_from(s.state).unwrap_or(JobState::Unspecified).as_str_name().trim_start_matches("JOB_STATE_").to_lowercase(),
        "message": s.message,
        "tiles": {"total": s.tiles_total, "pending": s.tiles_pending, "leased": s.tiles_leased,
                  "done": s.tiles_done, "failed": s.tiles_failed, "computed_here": s.tiles_computed_here,
                  "retries": s.retries},
        "pairs_planned": s.pairs_planned,
        "estimated_rmse": (s.estimated_rmse > 0.0).then_some(s.estimated_rmse),
        "workers": s.workers,
        "elapsed_s": s.elapsed_s,
        "ingest_s": s.ingest_s,
        "tiles_per_s": s.tiles_per_s,
        "pixels_per_s": s.pixels_per_s,
        "eta_s": (s.eta_s >= 0.0).then_some(s.eta_s),
        "worker_time_s": {"read": t.read_s, "operator": t.operator_s, "interpolate": t.interpolate_s,
                          "encode": t.encode_s, "write": t.write_s},
        "output": s.output,
    })
}

fn print_status(s: &pb::JobStatusResponse, json: bool) {
    if json {
        println!("{}", status_json(s));
        return;
    }
    let state = JobState::try_from(s.state).unwrap_or(JobState::Unspecified);
    let t = s.timings.unwrap_or_default();
    println!(
        "job {}: {} — tiles {}/{} done ({} pending, {} leased, {} failed, {} retries), {} workers, \
         {:.2} tiles/s, {:.0} px/s, ETA {}; ingest {:.2} s; worker time: read {:.2} s, operator {:.2} s, \
         interpolate {:.2} s, EXR encode {:.2} s, store write {:.2} s; estimated RMSE of the unmeasured pairs {}; output {}{}",
        s.job_id,
        state.as_str_name().trim_start_matches("JOB_STATE_").to_lowercase(),
        s.tiles_done,
        s.tiles_total,
        s.tiles_pending,
        s.tiles_leased,
        s.tiles_failed,
        s.retries,
        s.workers,
        s.tiles_per_s,
        s.pixels_per_s,
        if s.eta_s >= 0.0 {
            format!("{:.0} s", s.eta_s)
        } else {
            "–".into()
        },
        s.ingest_s,
        t.read_s,
        t.operator_s,
        t.interpolate_s,
        t.encode_s,
        t.write_s,
        if s.estimated_rmse > 0.0 {
            format!("{:.5}", s.estimated_rmse)
        } else {
            "–".into()
        },
        s.output,
        if s.message.is_empty() {
            String::new()
        } else {
            format!("\n  {}", s.message)
        }
    );
}

pub fn status(args: StatusArgs) -> Result<()> {
    runtime()?.block_on(async move {
        let mut c = client(&args.connect).await?;
        let jobs = match &args.job {
            Some(id) => vec![c
                .job_status(pb::JobStatusRequest { job_id: id.clone() })
                .await?
                .into_inner()],
            None => c.list_jobs(pb::ListJobsRequest {}).await?.into_inner().jobs,
        };
        if jobs.is_empty() && !args.json {
            println!("no jobs");
        }
        for j in &jobs {
            print_status(j, args.json);
        }
        Ok(())
    })
}

pub fn cancel(args: CancelArgs) -> Result<()> {
    runtime()?.block_on(async move {
        let mut c = client(&args.connect).await?;
        let r = c
            .cancel_job(pb::CancelJobRequest {
                job_id: args.job.clone(),
            })
            .await?
            .into_inner();
        println!(
            "job {}: {}",
            args.job,
            if r.cancelled { "cancelled" } else { "had already ended" }
        );
        Ok(())
    })
}

pub fn export(args: ExportArgs) -> Result<()> {
    let limit = super::gib_to_bytes(args.max_memory_gib)?;
    let form = btfeval::output::OutputArchive::for_output(args.form, &args.output, args.exposure)?;
    runtime()?.block_on(async move {
        let location = StoreLocation::open(&args.from)?;
        let stats = export_job(&location, &args.output, form, args.compression, limit).await?;
        println!(
            "exported {} tiles ({:.1} MB) into {} images at {}",
            stats.tiles,
            stats.bytes_read as f64 / 1e6,
            stats.images,
            args.output.display()
        );
        Ok(())
    })
}

pub fn health(args: HealthArgs) -> Result<()> {
    let timeout = seconds(args.timeout_s, "--timeout-s")?;
    runtime()?.block_on(async move {
        let probe = async {
            match &args.tcp {
                Some(addr) => {
                    tokio::net::TcpStream::connect(addr)
                        .await
                        .with_context(|| format!("connecting to {addr}"))?;
                }
                None => {
                    let mut c = client(&args.connect).await?;
                    c.list_jobs(pb::ListJobsRequest {}).await?;
                }
            }
            anyhow::Ok(())
        };
        tokio::time::timeout(timeout, probe)
            .await
            .map_err(|_| anyhow::anyhow!("no answer within {:.1} s", args.timeout_s))??;
        println!("ok");
        Ok(())
    })
}
