//! A coordinator and N workers in this process, over loopback gRPC with a
//! random token: what `btf reconstruct --workers N` and `btf demo` use, and
//! what the integration tests start on `127.0.0.1:0`.

use anyhow::{Context, Result};
use coordinator::{CoordinatorConfig, CoordinatorHandle};
use proto::ClusterToken;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use worker::{WorkerConfig, WorkerStats};

pub struct EmbeddedCluster {
    pub addr: String,
    pub token: ClusterToken,
    coordinator: CoordinatorHandle,
    stop: watch::Sender<bool>,
    workers: Vec<JoinHandle<Result<WorkerStats>>>,
}

async fn stopped(mut rx: watch::Receiver<bool>) {
    let _ = rx.wait_for(|s| *s).await;
}

impl EmbeddedCluster {
    /// Starts a coordinator and `workers` workers sharing `threads` threads.
    pub async fn start(workers: usize, threads: usize, cfg: CoordinatorConfig) -> Result<Self> {
        let token = ClusterToken::random()?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .context("binding a loopback port for the embedded coordinator")?;
        let (stop, rx) = watch::channel(false);
        let coordinator = coordinator::serve(cfg, listener, token.clone(), None, stopped(rx.clone())).await?;
        let addr = coordinator.addr.to_string();
        let per_worker = (threads / workers.max(1)).max(1);
        let workers = (0..workers)
            .map(|i| {
                let cfg = WorkerConfig {
                    coordinator: addr.clone(),
                    token: token.clone(),
                    tls: None,
                    threads: per_worker,
                    name: format!("embedded-{i}"),
                    // In-process workers of an in-process coordinator: any
                    // store it names is one this process chose.
                    stores: worker::execute::StorePolicy {
                        allowed: Vec::new(),
                        outage_budget: std::time::Duration::from_secs(60),
                    },
                };
                tokio::spawn(worker::run(cfg, stopped(rx.clone())))
            })
            .collect();
        Ok(Self {
            addr,
            token,
            coordinator,
            stop,
            workers,
        })
    }

    pub async fn client(&self) -> Result<proto::CoordinatorClient> {
        Ok(proto::connect(&self.addr, &self.token, None).await?)
    }

    /// Stops the workers (each finishes its tile) and the coordinator.
    pub async fn stop(self) -> Result<()> {
        let _ = self.stop.send(true);
        for w in self.workers {
            w.await.context("worker task")??;
        }
        self.coordinator.join().await
    }
}
