//! `coordinator`: the cluster's scheduler, a library (the `btf coordinator`
//! command and the embedded cluster are thin wrappers around [`serve`]).
//!
//! A job flows one way: [`ingest`] (plan from the slices if none is given,
//! then the measured images re-laid tile-major into the object store, a
//! band of tile rows at a time) → [`scheduler`] (tiles leased to polling
//! workers with deadlines; expired or failed attempts retried with backoff
//! up to a bound) → commit markers and the manifest in the object store
//! ([`job`]), from which a restarted coordinator resumes.

#![warn(missing_docs)]
pub mod claim;
pub mod config;
mod handlers;
pub mod ingest;
pub mod job;
mod persist;
mod recovery;
pub mod scheduler;
pub mod server;
pub mod service;
pub mod spec;
mod state;

pub use config::CoordinatorConfig;
pub use server::{serve, CoordinatorHandle};
pub use spec::JobSpec;
