//! The `btf` command line: it wires the steps together (planner → btfio →
//! reconstruction) so each can run from one command. The numeric core is
//! the `planner` crate, archive input/output is `btfio`.

pub mod basis;
pub mod cli;
pub mod cluster;
pub mod commands;
pub mod evaluate;
pub mod full_btf;
pub mod metrics;
pub mod reconstruct;
pub mod render;
pub mod scene;
