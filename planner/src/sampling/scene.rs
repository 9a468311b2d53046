//! What the reconstruction is for: how much each (light, view) pair of
//! the HU image matters to the scenes it will be rendered in.
//!
//! Without a scene every pair counts alike (the plan serves any use). A
//! scene — e.g. SPEC §9's sphere under four point lights — only ever looks
//! at some configurations (the §9 renders touch 30 % of the UBO2003 pairs,
//! light–view separations of 40°–90°), and samples spent elsewhere are
//! lost to it. The planner weights its placement error by the scene's use
//! and keeps a coarse lattice everywhere so the rest of the BTF is still
//! reconstructed (docs/results/2026-12-14-scene-planning.md).

use crate::PlanError;

/// Per-pair importance of a scene, HU order (`light · n + view`).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneWeights {
    /// Short name recorded in the plan ("sphere", a file name, …).
    pub name: String,
    /// Directions per axis (the weights cover n × n pairs).
    pub n: usize,
    /// Non-negative, finite, not all zero; scaled to mean 1.
    pub weights: Vec<f64>,
}

impl SceneWeights {
    /// Checks and normalises raw weights (e.g. barycentric usage counts).
    pub fn new(name: &str, n: usize, weights: Vec<f64>) -> Result<Self, PlanError> {
        if weights.len() != n * n {
            return Err(PlanError::InvalidArgument(format!(
                "scene {name:?}: {} weights for {n}×{n} pairs",
                weights.len()
            )));
        }
        if let Some(t) = weights.iter().position(|w| !w.is_finite() || *w < 0.0) {
            return Err(PlanError::InvalidArgument(format!(
                "scene {name:?}: weight of pair (light {}, view {}) is {} (must be finite and ≥ 0)",
                t / n,
                t % n,
                weights[t]
            )));
        }
        let total: f64 = weights.iter().sum();
        if total <= 0.0 {
            return Err(PlanError::InvalidArgument(format!(
                "scene {name:?} uses none of the layout's direction pairs"
            )));
        }
        let scale = (n * n) as f64 / total;
        Ok(Self {
            name: name.to_string(),
            n,
            weights: weights.into_iter().map(|w| w * scale).collect(),
        })
    }

    /// Pairs the scene uses at all.
    pub fn used(&self) -> usize {
        self.weights.iter().filter(|&&w| w > 0.0).count()
    }

    /// Whether the scene uses `pair` (`[light, view]`) at all.
    pub fn uses(&self, pair: [usize; 2]) -> bool {
        self.weights[pair[0] * self.n + pair[1]] > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalises_to_mean_one() {
        let s = SceneWeights::new("t", 2, vec![0.0, 2.0, 6.0, 0.0]).unwrap();
        assert_eq!(s.weights, vec![0.0, 1.0, 3.0, 0.0]);
        assert_eq!(s.used(), 2);
        assert!(s.uses([1, 0]) && !s.uses([0, 0]));
    }

    #[test]
    fn rejects_bad_weights() {
        assert!(SceneWeights::new("t", 2, vec![1.0; 3]).is_err());
        let e = SceneWeights::new("t", 2, vec![1.0, f64::NAN, 0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("light 0, view 1"), "{e}");
        assert!(SceneWeights::new("t", 2, vec![0.0; 4])
            .unwrap_err()
            .to_string()
            .contains("none"));
        assert!(SceneWeights::new("t", 2, vec![-1.0, 1.0, 1.0, 1.0]).is_err());
    }
}
