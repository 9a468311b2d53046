//! `planner`: the numeric core of sparse BTF sampling and reconstruction.
//!
//! * [`layout`]: direction layouts (UBO2003 built in, any list of (θ, φ));
//! * [`abrdf`]: HU ABRDF images and the HU↔AU resampling;
//! * [`interp`]: Delaunay triangulation of sample positions and the
//!   interpolation operators (Clough–Tocher cubic, linear, natural neighbour);
//! * [`plan`]: the sampling plan as data;
//! * [`basis`]: reconstruction from a learned basis (a low-rank operator);
//! * [`estimate`]: the reconstruction error estimated from the measured samples alone;
//! * [`validation`]: validation pairs, drawn to know the error of the unmeasured pairs;
//! * [`color`]: the sRGB transfer curve and the display exposure rule;
//! * [`vec3`]: small 3-D vector helpers for direction geometry.
//!
//! This crate knows nothing about files, networks or storage.

#![warn(missing_docs)]
// Numeric kernels index several arrays in step; index loops read clearer there.
#![allow(clippy::needless_range_loop)]

pub mod abrdf;
pub mod basis;
pub mod color;
mod dense;
pub mod estimate;
pub mod interp;
pub mod layout;
pub mod plan;
pub mod quantile;
pub mod sampling;
pub mod validation;
pub mod vec3;

pub use abrdf::{AbrdfImage, AuGrid};
pub use interp::{GradientEstimator, Interpolation, InterpolationOperator, OutsideHull, ValueClamp};
pub use layout::{Direction, Layout};
pub use plan::{LayoutSpec, SamplingPlan};
pub use sampling::adaptive::{plan_adaptive, plan_adaptive_until, AdaptivePlan};
pub use sampling::{
    plan_for_scene, plan_from_slices, AdaptiveModel, GreedyModel, LowContrastModel, Method, PlanReport, PlannerConfig,
    SceneWeights, SharedBasis, SliceSet,
};

/// Errors of the numeric core; each message names the offending item.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A layout that is malformed or unsuitable.
    #[error("invalid layout: {0}")]
    InvalidLayout(String),
    /// Lengths or shapes that do not agree.
    #[error("size mismatch: {0}")]
    SizeMismatch(String),
    /// A triangulation, interpolation or basis fit that failed.
    #[error("interpolation: {0}")]
    Interpolation(String),
    /// A sampling plan that is malformed or inconsistent.
    #[error("invalid plan: {0}")]
    InvalidPlan(String),
    /// An argument out of range or otherwise invalid.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}
