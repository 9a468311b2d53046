//! Channels and servers with explicit message-size limits, the token, and
//! optional TLS (rustls) from PEM files.

use std::path::{Path, PathBuf};
use std::time::Duration;

use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity, ServerTlsConfig};

use crate::auth::{ClusterToken, TokenInterceptor};
use crate::pb::coordinator_client;

/// Largest gRPC message either side accepts or sends. The largest message
/// is a job submission with an inline plan (≈ 100 kB for 81 × 81); tile
/// data never travels over gRPC, it goes through the object store.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

pub type CoordinatorClient = coordinator_client::CoordinatorClient<InterceptedService<Channel, TokenInterceptor>>;

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("bad coordinator address {addr:?}: {message}")]
    Address { addr: String, message: String },
    #[error("reading {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("connecting to the coordinator at {addr}: {source}")]
    Connect {
        addr: String,
        source: tonic::transport::Error,
    },
    #[error("TLS setup: {0}")]
    Tls(tonic::transport::Error),
}

fn read(path: &Path) -> Result<Vec<u8>, TransportError> {
    std::fs::read(path).map_err(|source| TransportError::Read {
        path: path.display().to_string(),
        source,
    })
}

/// Server certificate and key (PEM).
#[derive(Debug, Clone)]
pub struct ServerTls {
    pub cert: PathBuf,
    pub key: PathBuf,
}

impl ServerTls {
    pub fn config(&self) -> Result<ServerTlsConfig, TransportError> {
        Ok(ServerTlsConfig::new().identity(Identity::from_pem(read(&self.cert)?, read(&self.key)?)))
    }
}

/// The CA that signed the coordinator's certificate, and the name to check.
#[derive(Debug, Clone)]
pub struct ClientTls {
    pub ca: PathBuf,
    pub domain: Option<String>,
}

/// Connects to a coordinator (`host:port`, `http://…` or `https://…`).
pub async fn connect(
    addr: &str,
    token: &ClusterToken,
    tls: Option<&ClientTls>,
) -> Result<CoordinatorClient, TransportError> {
    let url = if addr.contains("://") {
        addr.to_string()
    } else if tls.is_some() {
        format!("https://{addr}")
    } else {
        format!("http://{addr}")
    };
    let mut endpoint = Endpoint::from_shared(url.clone()).map_err(|e| TransportError::Address {
        addr: addr.into(),
        message: e.to_string(),
    })?;
    endpoint = endpoint
        .connect_timeout(Duration::from_secs(10))
        .timeout(Duration::from_secs(60))
        .tcp_nodelay(true);
    if let Some(tls) = tls {
        let mut cfg = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(read(&tls.ca)?));
        if let Some(d) = &tls.domain {
            cfg = cfg.domain_name(d.clone());
        }
        endpoint = endpoint.tls_config(cfg).map_err(TransportError::Tls)?;
    }
    let channel = endpoint.connect().await.map_err(|source| TransportError::Connect {
        addr: addr.into(),
        source,
    })?;
    Ok(
        coordinator_client::CoordinatorClient::with_interceptor(channel, TokenInterceptor::new(token))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
    )
}
