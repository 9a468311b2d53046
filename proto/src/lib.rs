//! `proto`: the gRPC contract between coordinator, workers and clients
//! (tonic + prost, generated from `proto/cluster.proto` by protox — no
//! system `protoc`), and the security plumbing both sides share: the
//! shared cluster token and optional TLS.

#![warn(missing_docs)]

pub mod auth;
pub mod transport;

/// Generated messages and services (documented in `proto/cluster.proto`,
/// whose comments prost copies onto the items it can).
pub mod pb {
    #![allow(clippy::all, clippy::pedantic, missing_docs)]
    tonic::include_proto!("btf.cluster.v1");
}

pub use auth::{role_of, ClusterToken, Role, TokenCheck, TokenInterceptor};
pub use transport::{connect, ClientTls, CoordinatorClient, ServerTls, MAX_MESSAGE_BYTES};
