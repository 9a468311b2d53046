//! The cluster from the CLI's side: the embedded cluster (coordinator and
//! workers in this process over loopback gRPC), job submission with a
//! progress bar, and export of a job's tiles to a full BTF.

pub mod embedded;
pub mod export;
pub mod submit;

pub use embedded::EmbeddedCluster;
pub use export::{export_job, ExportStats};
pub use submit::{submit_and_wait, wait_for_job};

/// A multi-threaded tokio runtime for the cluster commands: two runtime
/// threads suffice (the heavy work runs on the workers' rayon pools).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// Resolves on SIGTERM or Ctrl-C.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// What one embedded-cluster reconstruction did.
#[derive(Debug, Clone)]
pub struct EmbeddedRun {
    pub status: proto::pb::JobStatusResponse,
    pub export: ExportStats,
    /// Submission to success (ingest included).
    pub job_s: f64,
    pub export_s: f64,
    pub store_url: String,
}

/// How an embedded cluster runs a job.
#[derive(Debug, Clone)]
pub struct ClusterOptions {
    pub workers: usize,
    /// Object store for the tiles (default: a temporary folder).
    pub store: Option<String>,
    pub tile_compression: btfstore::tile_output::TileCompression,
    /// Compression of the exported archive's EXRs.
    pub output_compression: btfio::codec::ExrCompression,
    /// Tile edge; `None`: the coordinator's default for the layout
    /// ([`btfstore::default_tile_edge`]).
    pub tile_size: Option<usize>,
}

/// Reconstructs `input` with `plan` on an embedded cluster, the tiles going
/// through the object store, and exports the result to `out`.
pub fn reconstruct_embedded(
    input: &std::path::Path,
    plan: &planner::SamplingPlan,
    opts: &btfeval::reconstruct::ReconstructOptions,
    cluster: &ClusterOptions,
    out: &std::path::Path,
    form: impl Into<btfeval::output::OutputArchive>,
) -> anyhow::Result<EmbeddedRun> {
    let form = form.into();
    let (workers, store, tile_compression) = (cluster.workers, cluster.store.as_deref(), &cluster.tile_compression);
    let (output_compression, tile_size) = (cluster.output_compression, cluster.tile_size);
    use anyhow::Context;
    let tmp;
    let store_url = match store {
        Some(s) => s.to_string(),
        None => {
            tmp = tempfile::tempdir().context("creating a temporary object store")?;
            tmp.path().display().to_string()
        }
    };
    let input = std::fs::canonicalize(input).with_context(|| format!("input archive {}", input.display()))?;
    // A basis reconstruction ships the fit chosen here: the basis (its
    // first `rank` vectors) as a file the coordinator reads, rank and
    // ridge fixed, so the cluster computes what the single process does.
    let basis_dir = tempfile::tempdir().context("creating a temporary folder for the basis")?;
    let basis = match opts.basis.as_ref().filter(|_| opts.interpolation.needs_basis()) {
        Some(fit) => {
            let path = basis_dir.path().join("basis.btfbasis");
            std::fs::write(&path, fit.basis.truncated(fit.rank).to_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            Some(btfstore::manifest::BasisSettings {
                source: path.display().to_string(),
                rank: Some(fit.rank),
                ridge: Some(fit.ridge),
                key: String::new(),
                blake3: String::new(),
            })
        }
        None => None,
    };
    let settings = btfstore::ReconstructionSettings {
        interpolation: opts.interpolation,
        outside_hull: opts.outside,
        clamp: opts.clamp,
        tile_compression: *tile_compression,
        basis,
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    runtime()?.block_on(async {
        let cluster = EmbeddedCluster::start(workers, threads, coordinator::CoordinatorConfig::default()).await?;
        let mut client = cluster.client().await?;
        let req = proto::pb::SubmitJobRequest {
            input: input.display().to_string(),
            plan_json: plan.to_json(),
            output: store_url.clone(),
            tile_size: u32::try_from(tile_size.unwrap_or(0)).context("tile size too large")?,
            settings: Some(btfstore::wire::to_wire(&settings)),
            // A store given for the embedded run is scratch space: a rerun
            // replaces the previous run's tiles (never other files).
            overwrite: true,
            // `reconstruct` estimates (or skips) the error itself.
            skip_estimate: true,
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let status = submit_and_wait(&mut client, req, &crate::progress::progress_bar()).await;
        let job_s = t.elapsed().as_secs_f64();
        cluster.stop().await?;
        let status = status?;
        let t = std::time::Instant::now();
        let location = btfstore::StoreLocation::open(&store_url)?;
        let export = export_job(&location, out, form, output_compression, opts.memory_limit).await?;
        Ok(EmbeddedRun {
            status,
            export,
            job_s,
            export_s: t.elapsed().as_secs_f64(),
            store_url: store_url.clone(),
        })
    })
}
