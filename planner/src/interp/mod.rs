//! Scattered-data interpolation on the HU image, compiled once per sample
//! set into a linear operator (SPEC §7).

pub mod clough_tocher;
mod operator;
pub mod sparse;
pub mod triangulation;

pub use operator::{sample_range, InterpolationOperator, OutsideHull, ValueClamp, VirtualPair};

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::PlanError;

/// How vertex gradients of the cubic scheme are estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GradientEstimator {
    /// Least-squares quadratic over each vertex's neighbours: sparse operator.
    Local,
    /// scipy's global curvature-minimising estimator, solved exactly.
    Global,
}

/// An interpolation scheme, selected by name on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Barycentric (triangle-linear) on the Delaunay triangulation.
    Linear,
    /// Sibson natural-neighbour interpolation.
    Natural,
    /// Clough–Tocher C1 cubic with the given gradient estimator.
    Cubic(GradientEstimator),
    /// A learned basis fitted to the measured pairs (ridge least squares),
    /// measured pairs kept exactly (`crate::basis`). Needs a basis.
    Basis,
    /// The basis fit plus a linear interpolation of its residual at the
    /// measured pairs: falls back towards interpolation where the basis
    /// does not span the material. Needs a basis.
    BasisResidual,
}

impl Interpolation {
    /// The default cubic variant (see docs/decisions for the measurement
    /// behind the choice of gradient estimator).
    pub const CUBIC: Interpolation = Interpolation::Cubic(GradientEstimator::Local);

    /// The interpolations (the schemes that need nothing but the samples).
    pub const ALL_NAMES: &'static [&'static str] = &["cubic", "cubic-local", "cubic-global", "linear", "natural"];
    /// The reconstructions from a learned basis.
    pub const BASIS_NAMES: &'static [&'static str] = &["basis", "basis+residual"];

    /// Whether this reconstruction needs a learned basis.
    pub fn needs_basis(self) -> bool {
        matches!(self, Interpolation::Basis | Interpolation::BasisResidual)
    }
}

impl fmt::Display for Interpolation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Interpolation::Linear => "linear",
            Interpolation::Natural => "natural",
            Interpolation::Cubic(GradientEstimator::Local) => "cubic-local",
            Interpolation::Cubic(GradientEstimator::Global) => "cubic-global",
            Interpolation::Basis => "basis",
            Interpolation::BasisResidual => "basis+residual",
        })
    }
}

impl FromStr for Interpolation {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "cubic" => Ok(Self::CUBIC),
            "cubic-local" => Ok(Self::Cubic(GradientEstimator::Local)),
            "cubic-global" | "cubic-scipy" => Ok(Self::Cubic(GradientEstimator::Global)),
            "linear" | "barycentric" => Ok(Self::Linear),
            "natural" | "natural-neighbour" | "natural-neighbor" => Ok(Self::Natural),
            "basis" => Ok(Self::Basis),
            "basis+residual" | "basis-residual" => Ok(Self::BasisResidual),
            other => Err(PlanError::InvalidArgument(format!(
                "unknown interpolation {other:?}; choose one of {}, {}",
                Self::ALL_NAMES.join(", "),
                Self::BASIS_NAMES.join(", ")
            ))),
        }
    }
}
