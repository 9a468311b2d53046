//! `worker`: a library (the `btf worker` command and the embedded cluster
//! are thin wrappers around [`run()`]).
//!
//! A worker registers, heartbeats from its own task (so heartbeats keep
//! flowing while every core reconstructs), pulls tile leases, and for each
//! tile: fetches the plan and compiles its operator once per plan
//! ([`cache`]), reads the tile's samples with one GET, reconstructs on a
//! dedicated rayon pool off the async runtime, writes the tile's EXR, and
//! reports ([`execute`]).

#![warn(missing_docs)]
pub mod cache;
pub mod error;
pub mod execute;
pub mod run;

pub use run::{run, WorkerConfig, WorkerStats};
