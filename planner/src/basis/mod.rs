//! Reconstruction from a learned basis (issue 19): a material's ABRDF at a
//! pixel is, to a good approximation, a combination of a few dozen basis
//! ABRDFs learned from other materials. A pixel's measured pairs fix the
//! combination (ridge least squares); the basis then predicts every pair.
//!
//! * [`Basis`]: K basis ABRDFs over a layout's pairs, as data
//!   ([`Basis::to_bytes`] documents the file format);
//! * [`learn()`]: the basis of a library of ABRDFs (randomised SVD);
//! * [`BasisFit`]: a basis with its rank and ridge weight, chosen for one
//!   material by cross-validation over its measured pairs ([`choose_fit`]);
//! * [`design`]: pairs chosen for a basis (pivoted QR, then a lattice fill).
//!
//! The fit is linear in the measured values, so a plan's basis
//! reconstruction compiles into the same [`crate::InterpolationOperator`]
//! as the interpolations, with a low-rank part `U · (V · s)` beside the
//! sparse one (see [`lowrank`]).

pub mod design;
mod format;
pub mod kernel;
pub mod learn;
pub mod lowrank;
mod select;

pub use format::{BASIS_FORMAT_VERSION, BASIS_MAGIC};
pub use learn::{learn, LearnConfig, LearnStats};
pub use select::{choose_fit, choose_fit_with, FitChoice, RANKS, RIDGES};

use serde::{Deserialize, Serialize};

use crate::layout::Layout;
use crate::plan::LayoutSpec;
use crate::PlanError;

/// K basis ABRDFs over the `n_pairs` = n² (light, view) pairs of a layout,
/// in the HU row-major pair order (`light · n + view`) every reconstruction
/// uses, ordered by decreasing singular value.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    /// The layout whose pairs the basis covers.
    pub layout: LayoutSpec,
    /// Number of (light, view) pairs, n².
    pub n_pairs: usize,
    /// Number of basis vectors K.
    pub k: usize,
    /// `n_pairs × k`, pair-major: `vectors[p * k + j]` is basis vector j at pair p.
    pub vectors: Vec<f32>,
    /// The singular value of each basis vector in the learning library
    /// (rows normalised to unit length), decreasing.
    pub singular_values: Vec<f64>,
    /// Where the basis came from (materials, pixels, rows, seed, version).
    pub provenance: serde_json::Value,
}

impl Basis {
    /// The name its provenance gives it, or `from file`.
    pub fn name(&self) -> &str {
        self.provenance
            .get("name")
            .and_then(|v| v.as_str())
            .unwrap_or("from file")
    }

    /// A fingerprint of the vectors (FNV-1a, 64 bits, over their f32 bits,
    /// in hex; the numeric core has no cryptographic hash): the adaptive plan
    /// records it, so that a rig resuming a plan can tell whether it plans
    /// with the same basis.
    pub fn fingerprint(&self) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for v in &self.vectors {
            for byte in v.to_bits().to_le_bytes() {
                h ^= byte as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
        format!("{h:016x}")
    }

    /// `B c` at every pair (the first `c.len()` vectors), negatives
    /// clamped to 0: a basis fit's prediction of one ABRDF.
    pub fn predict_non_negative(&self, c: &[f64]) -> Vec<f64> {
        (0..self.n_pairs)
            .map(|t| {
                c.iter()
                    .zip(self.row(t))
                    .map(|(cj, &b)| cj * b as f64)
                    .sum::<f64>()
                    .max(0.0)
            })
            .collect()
    }

    /// The basis vectors of pair `p` (k values).
    pub fn row(&self, p: usize) -> &[f32] {
        &self.vectors[p * self.k..(p + 1) * self.k]
    }

    /// Checks the shape, the values and the layout, naming what is wrong.
    pub fn validate(&self) -> Result<Layout, PlanError> {
        let layout = self.layout.resolve()?;
        let n = layout.len();
        if self.n_pairs != n * n {
            return Err(PlanError::InvalidArgument(format!(
                "the basis has {} pairs but its layout {:?} has {n}×{n} = {}",
                self.n_pairs,
                layout.name,
                n * n
            )));
        }
        if self.k == 0 {
            return Err(PlanError::InvalidArgument("the basis has no vectors (k = 0)".into()));
        }
        if self.vectors.len() != self.n_pairs * self.k {
            return Err(PlanError::SizeMismatch(format!(
                "the basis holds {} values for {} pairs × k = {}",
                self.vectors.len(),
                self.n_pairs,
                self.k
            )));
        }
        if let Some(i) = self.vectors.iter().position(|v| !v.is_finite()) {
            return Err(PlanError::InvalidArgument(format!(
                "basis value {} (pair {}, vector {}) is {}",
                i,
                i / self.k,
                i % self.k,
                self.vectors[i]
            )));
        }
        if self.singular_values.len() != self.k {
            return Err(PlanError::SizeMismatch(format!(
                "the basis lists {} singular values for k = {}",
                self.singular_values.len(),
                self.k
            )));
        }
        Ok(layout)
    }

    /// Checks that the basis is for `layout` (an archive's or a plan's).
    pub fn check_layout(&self, layout: &Layout) -> Result<(), PlanError> {
        let own = self.validate()?;
        if own.directions != layout.directions {
            return Err(PlanError::InvalidLayout(format!(
                "the basis is for layout {:?} ({} directions) but the data has layout {:?} ({} directions); \
                 learn a basis on this layout with `btf basis learn`",
                own.name,
                own.len(),
                layout.name,
                layout.len()
            )));
        }
        Ok(())
    }

    /// The first `k` vectors only (k ≤ self.k).
    pub fn truncated(&self, k: usize) -> Basis {
        let k = k.clamp(1, self.k);
        let mut vectors = Vec::with_capacity(self.n_pairs * k);
        for p in 0..self.n_pairs {
            vectors.extend_from_slice(&self.row(p)[..k]);
        }
        Basis {
            layout: self.layout.clone(),
            n_pairs: self.n_pairs,
            k,
            vectors,
            singular_values: self.singular_values[..k].to_vec(),
            provenance: self.provenance.clone(),
        }
    }
}

/// A basis with the rank and ridge weight a reconstruction uses: the first
/// `rank` vectors, fitted with ridge weight `ridge · tr(BₘᵀBₘ) / rank`
/// (relative, so one value suits any plan size).
#[derive(Debug, Clone)]
pub struct BasisFit {
    /// The learned basis, shared.
    pub basis: std::sync::Arc<Basis>,
    /// Basis vectors used (the first `rank`; capped at the basis's k).
    pub rank: usize,
    /// Relative ridge weight (λ = ridge · tr(BₘᵀBₘ) / rank).
    pub ridge: f64,
}

/// The rank and relative ridge weight, as recorded beside a reconstruction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitParameters {
    /// Basis vectors used.
    pub rank: usize,
    /// Relative ridge weight.
    pub ridge: f64,
}

impl BasisFit {
    /// The fit's rank and ridge weight, for recording.
    pub fn parameters(&self) -> FitParameters {
        FitParameters {
            rank: self.rank,
            ridge: self.ridge,
        }
    }
}
