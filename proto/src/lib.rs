//! `proto`: the gRPC contract between coordinator, workers and clients
//! (tonic + prost, generated from `proto/cluster.proto` by protox — no
//! system `protoc`), and the security plumbing both sides share: the
//! shared cluster token and optional TLS.

#![warn(missing_docs)]

/// The cluster protocol of this build: what a worker and a coordinator
/// must agree on beyond the message shapes. 2 (2026-12-17): object digests
/// are BLAKE3 (`*_blake3` fields); 1 (unsent, read as 0): SHA-256.
pub const PROTOCOL_VERSION: u32 = 2;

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
