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

/// A coordinator client whose requests carry the cluster token.
pub type CoordinatorClient = coordinator_client::CoordinatorClient<InterceptedService<Channel, TokenInterceptor>>;

/// Why a connection or a TLS configuration could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The coordinator address is not a valid URI.
    #[error("bad coordinator address {addr:?}: {message}")]
    Address {
        /// The address as given.
        addr: String,
        /// Why it was refused.
        message: String,
    },
    /// A certificate or key file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file's path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The connection to the coordinator failed.
    #[error("connecting to the coordinator at {addr}: {source}")]
    Connect {
        /// The address as given.
        addr: String,
        /// The transport error.
        source: tonic::transport::Error,
    },
    /// The client TLS configuration was refused.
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
    /// The certificate file, PEM.
    pub cert: PathBuf,
    /// The private key file, PEM.
    pub key: PathBuf,
}

impl ServerTls {
    /// Reads both files into a tonic server TLS configuration.
    pub fn config(&self) -> Result<ServerTlsConfig, TransportError> {
        Ok(ServerTlsConfig::new().identity(Identity::from_pem(read(&self.cert)?, read(&self.key)?)))
    }
}

/// The CA that signed the coordinator's certificate, and the name to check.
#[derive(Debug, Clone)]
pub struct ClientTls {
    /// The CA certificate file, PEM.
    pub ca: PathBuf,
    /// The name to check the certificate against, if not the address's host.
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
