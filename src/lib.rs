//! The `btf` command line: it wires the steps together (planner → btfio →
//! btfeval, and the cluster: coordinator and workers over gRPC) so each can
//! run from one command. The numeric core is the `planner` crate, archive
//! input/output is `btfio`, evaluation and the reconstruction driver are
//! `btfeval`; this crate holds the clap definitions, one thin adapter per
//! subcommand, and the embedded cluster.

pub mod cli;
pub mod cluster;
pub mod commands;
pub mod figures;
pub mod progress;
