//! Starting a coordinator: the gRPC server (token check, message limits,
//! optional TLS) plus the background ticks (lease expiry, lost workers,
//! manifest flushes). Tests and the embedded cluster bind `127.0.0.1:0`.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::{Context, Result};
use tokio::net::TcpListener;
use tokio::task::JoinHandle;
use tonic::transport::server::TcpIncoming;

use proto::pb::coordinator_server::CoordinatorServer;
use proto::{ServerTls, TokenCheck, MAX_MESSAGE_BYTES};

use crate::config::CoordinatorConfig;
use crate::service::{CoordinatorService, Shared};

/// A running coordinator.
pub struct CoordinatorHandle {
    /// The address the server listens on (with the bound port when `:0`
    /// was asked for).
    pub addr: SocketAddr,
    /// The coordinator's shared state.
    pub shared: Arc<Shared>,
    /// The gRPC server task; it ends once the shutdown future resolves.
    pub server: JoinHandle<Result<()>>,
    ticker: JoinHandle<()>,
    /// The exclusive claim on the state location, released at the end.
    _claim: Option<crate::claim::StateClaim>,
}

impl CoordinatorHandle {
    /// Waits for the server to end (after the shutdown future resolves),
    /// then writes the manifests one last time.
    pub async fn join(self) -> Result<()> {
        let r = self.server.await.context("coordinator server task")?;
        self.ticker.abort();
        self.shared.flush_manifests().await;
        r
    }
}

/// Binds `listener`, resumes the jobs in the state store and serves until
/// `shutdown` resolves.
pub async fn serve(
    cfg: CoordinatorConfig,
    listener: TcpListener,
    token: impl Into<TokenCheck>,
    tls: Option<ServerTls>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<CoordinatorHandle> {
    let addr = listener.local_addr()?;
    let claim = match &cfg.state {
        Some(state) => Some(crate::claim::claim(state, cfg.state_claim_stale_after).await?),
        None => None,
    };
    let shared = Shared::new(cfg);
    shared.resume().await.context("resuming jobs from the state store")?;
    let svc = CoordinatorServer::new(CoordinatorService(shared.clone()))
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let svc = tonic::service::interceptor::InterceptedService::new(svc, token.into());
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &tls {
        builder = builder.tls_config(tls.config()?).context("TLS configuration")?;
    }
    let router = builder.add_service(svc);
    let server = tokio::spawn(async move {
        router
            .serve_with_incoming_shutdown(
                // No Nagle: lease and report are small request/response
                // pairs, and delayed ACKs would add ~40 ms to each.
                TcpIncoming::from(listener)
                    .with_nodelay(Some(true))
                    .with_keepalive(Some(std::time::Duration::from_secs(30))),
                shutdown,
            )
            .await
            .context("coordinator gRPC server")
    });
    let ticker = {
        let shared = shared.clone();
        tokio::spawn(async move {
            let mut interval = tokio::time::interval(shared.cfg.tick);
            interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                interval.tick().await;
                shared.tick();
                shared.flush_manifests().await;
                shared.finalize_ready().await;
            }
        })
    };
    tracing::info!(%addr, tls = tls.is_some(), "coordinator listening");
    Ok(CoordinatorHandle {
        addr,
        shared,
        server,
        ticker,
        _claim: claim,
    })
}
