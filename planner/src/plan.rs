//! The sampling plan as data (SPEC §6): which (light, view) HU index pairs
//! are measured, which are mandatory, and what produced them.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

use crate::layout::{Direction, Layout};
use crate::PlanError;

/// The version written into every plan.
pub const PLANNER_VERSION: &str = env!("CARGO_PKG_VERSION");

/// A layout in a plan: a built-in name or an explicit direction list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum LayoutSpec {
    /// A built-in layout, by name (e.g. `ubo2003`).
    Named(String),
    /// A layout given by its name and direction list.
    Explicit {
        /// Layout name.
        name: String,
        /// The directions in layout order.
        directions: Vec<Direction>,
    },
}

impl LayoutSpec {
    /// The layout this spec stands for; fails on an unknown name or invalid directions.
    pub fn resolve(&self) -> Result<Layout, PlanError> {
        match self {
            LayoutSpec::Named(n) => Layout::by_name(n),
            LayoutSpec::Explicit { name, directions } => Layout::from_directions(name, directions.clone()),
        }
    }

    /// The spec of `layout`: by name if it is the built-in UBO2003, else its
    /// explicit direction list.
    pub fn of(layout: &Layout) -> Self {
        if layout.name == "ubo2003" && *layout == Layout::ubo2003() {
            LayoutSpec::Named(layout.name.clone())
        } else {
            LayoutSpec::Explicit {
                name: layout.name.clone(),
                directions: layout.directions.clone(),
            }
        }
    }
}

/// A sampling plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SamplingPlan {
    /// The layout the pair indices refer to.
    pub layout: LayoutSpec,
    /// Measured pairs `[light, view]`, 0-based HU indices, sorted.
    pub pairs: Vec<[usize; 2]>,
    /// The subset of `pairs` that every plan of this layout must hold
    /// (the border samples).
    #[serde(default)]
    pub mandatory: Vec<[usize; 2]>,
    /// Whether the reconstruction pre-interpolates specular lines (virtual
    /// samples, see [`SamplingPlan::virtual_samples`]).
    #[serde(default)]
    pub specular_preinterpolation: bool,
    /// Ring indices whose specular lines are pre-interpolated (all rings
    /// when empty and `specular_preinterpolation` is set).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub specular_rings: Vec<usize>,
    /// The subset of `pairs` measured to know the error (issue 14): drawn
    /// at random from the pairs the strategy left unmeasured, so they stand
    /// for the unmeasured pairs as no planned pair can. The error estimate
    /// predicts them from the other pairs ([`crate::estimate`]); every
    /// reconstruction uses them as measured samples like any other pair.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation: Vec<[usize; 2]>,
    /// How the plan was made (strategy name, thresholds, …).
    #[serde(default)]
    pub parameters: serde_json::Value,
    /// Version of the planner that made the plan.
    #[serde(default)]
    pub planner_version: String,
}

impl SamplingPlan {
    /// The plan's pairs, after checking that it is valid and made for
    /// `layout` (the archive's): every reconstruction path calls this.
    pub fn pairs_for(&self, layout: &Layout) -> Result<Vec<(usize, usize)>, PlanError> {
        let plan_layout = self.validate()?;
        if plan_layout.directions != layout.directions {
            return Err(PlanError::InvalidLayout(format!(
                "the plan is for layout {:?} ({} directions) but the archive has layout {:?} ({} directions)",
                plan_layout.name,
                plan_layout.len(),
                layout.name,
                layout.len()
            )));
        }
        Ok(self.pair_tuples())
    }

    /// Compiles the plan's interpolation operator for `layout`, with the
    /// plan's specular pre-interpolation (virtual samples folded into the
    /// operator). Shared by every reconstruction path (single process,
    /// cluster workers, direct rendering) so they agree bit for bit.
    pub fn compile_operator(
        &self,
        layout: &Layout,
        interpolation: crate::Interpolation,
        outside: crate::OutsideHull,
        clamp: crate::ValueClamp,
    ) -> Result<crate::InterpolationOperator, PlanError> {
        self.compile_operator_with_basis(layout, interpolation, outside, clamp, None)
    }

    /// [`Self::compile_operator`] for any reconstruction, the basis ones
    /// included (they need `fit`). A basis reconstruction clamps only
    /// negative values (`local` and `sample-range` become `non-negative`:
    /// the basis may rightly predict a peak above every measured value);
    /// its residual interpolation is linear, with the plan's specular
    /// pre-interpolation.
    pub fn compile_operator_with_basis(
        &self,
        layout: &Layout,
        interpolation: crate::Interpolation,
        outside: crate::OutsideHull,
        clamp: crate::ValueClamp,
        fit: Option<&crate::basis::BasisFit>,
    ) -> Result<crate::InterpolationOperator, PlanError> {
        let fit = match (interpolation.needs_basis(), fit) {
            (false, _) => None,
            (true, None) => {
                return Err(PlanError::InvalidArgument(format!(
                    "interpolation {interpolation} needs a learned basis (the built-in one or --basis FILE)"
                )))
            }
            (true, Some(f)) => {
                f.basis.check_layout(layout)?;
                Some(f)
            }
        };
        let n = layout.len();
        // The basis alone has no interpolation to pre-interpolate for.
        let virtuals = if interpolation == crate::Interpolation::Basis {
            Vec::new()
        } else {
            self.virtual_samples(layout)
        };
        let clamp = match (fit, clamp) {
            (Some(_), crate::ValueClamp::Local | crate::ValueClamp::SampleRange) => crate::ValueClamp::NonNegative,
            (_, c) => c,
        };
        let op = crate::InterpolationOperator::for_hu_grid_with_virtual(
            n,
            n,
            &self.pair_tuples(),
            &virtuals,
            interpolation,
            outside,
        )?
        .with_clamp(clamp);
        match fit {
            Some(f) => op.with_basis(f, &self.pairs.iter().map(|p| p[0] * n + p[1]).collect::<Vec<_>>()),
            None => Ok(op),
        }
    }

    /// Parses and validates a plan from JSON text.
    pub fn from_json(text: &str) -> Result<Self, PlanError> {
        let plan: SamplingPlan =
            serde_json::from_str(text).map_err(|e| PlanError::InvalidPlan(format!("plan JSON does not parse: {e}")))?;
        plan.validate()?;
        Ok(plan)
    }

    /// The plan as pretty-printed JSON, newline-terminated.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a plan always serialises") + "\n"
    }

    /// Checks indices against the layout and rejects duplicates, naming the pair.
    pub fn validate(&self) -> Result<Layout, PlanError> {
        let layout = self.layout.resolve()?;
        let n = layout.len();
        let mut seen = BTreeSet::new();
        for (k, p) in self.pairs.iter().enumerate() {
            if p[0] >= n || p[1] >= n {
                return Err(PlanError::InvalidPlan(format!(
                    "pair {k} = [{}, {}] is outside the {n}-direction layout {:?}",
                    p[0], p[1], layout.name
                )));
            }
            if !seen.insert(*p) {
                return Err(PlanError::InvalidPlan(format!(
                    "pair [{}, {}] is listed twice",
                    p[0], p[1]
                )));
            }
        }
        let rings = layout.rings.as_ref().map_or(0, Vec::len);
        if let Some(r) = self.specular_rings.iter().find(|&&r| r >= rings) {
            return Err(PlanError::InvalidPlan(format!(
                "specular ring {r} does not exist: layout {:?} has {rings} rings",
                layout.name
            )));
        }
        for p in &self.mandatory {
            if !seen.contains(p) {
                return Err(PlanError::InvalidPlan(format!(
                    "mandatory pair [{}, {}] is not among the plan's pairs",
                    p[0], p[1]
                )));
            }
        }
        let mut validation = BTreeSet::new();
        for p in &self.validation {
            if !seen.contains(p) {
                return Err(PlanError::InvalidPlan(format!(
                    "validation pair [{}, {}] is not among the plan's pairs (a validation pair is measured too)",
                    p[0], p[1]
                )));
            }
            if self.mandatory.contains(p) {
                return Err(PlanError::InvalidPlan(format!(
                    "validation pair [{}, {}] is a mandatory border pair: the border is never held out",
                    p[0], p[1]
                )));
            }
            if !validation.insert(*p) {
                return Err(PlanError::InvalidPlan(format!(
                    "validation pair [{}, {}] is listed twice",
                    p[0], p[1]
                )));
            }
        }
        let border: BTreeSet<&[usize; 2]> = self.mandatory.iter().collect();
        if !self.validation.is_empty() && self.validation.len() >= self.pairs.len().saturating_sub(border.len()) {
            return Err(PlanError::InvalidPlan(format!(
                "{} validation pairs leave no planned pair outside the border ({} pairs, {} of them border)",
                self.validation.len(),
                self.pairs.len(),
                border.len()
            )));
        }
        Ok(layout)
    }

    /// Pairs as (light, view) tuples.
    pub fn pair_tuples(&self) -> Vec<(usize, usize)> {
        self.pairs.iter().map(|p| (p[0], p[1])).collect()
    }

    /// A plan holding every pair of the layout.
    pub fn all_pairs(layout: &Layout) -> Self {
        let n = layout.len();
        let pairs = (0..n).flat_map(|l| (0..n).map(move |v| [l, v])).collect();
        Self::from_parts(
            layout,
            pairs,
            border_samples(n, n, 40),
            serde_json::json!({"strategy": "all"}),
        )
    }

    /// A regular lattice on the HU image plus the border samples, with
    /// exactly `target` pairs (clamped to the layout): the largest k×k
    /// lattice that fits, completed by farthest-point samples (each new
    /// pair where the distance to the nearest pair is largest). This is the
    /// reference any smarter plan must beat at the same count.
    pub fn uniform(layout: &Layout, target: usize) -> Self {
        let (pairs, border, target) = masked_lattice(layout, target, |_| true);
        Self::from_parts(
            layout,
            pairs,
            border,
            serde_json::json!({"strategy": "uniform", "target_samples": target}),
        )
    }

    /// [`SamplingPlan::uniform`] restricted to the pairs a scene uses (the
    /// border stays, so nothing is extrapolated): the reference a plan for
    /// that scene must beat — it knows the scene but not the material.
    pub fn uniform_for_scene(layout: &Layout, target: usize, scene: &crate::SceneWeights) -> Self {
        let target = target.min(scene.used() + 40);
        let (pairs, border, target) = masked_lattice(layout, target, |p| scene.uses(p));
        Self::from_parts(
            layout,
            pairs,
            border,
            serde_json::json!({"strategy": "uniform-scene", "scene": scene.name, "target_samples": target}),
        )
    }

    /// `target` pairs: the border samples plus seeded uniformly random
    /// pairs (a reference strategy, reproducible by seed).
    pub fn random(layout: &Layout, target: usize, seed: u64) -> Self {
        let n = layout.len();
        let border = border_samples(n, n, 40);
        let target = target.clamp(border.len().min(n * n), n * n);
        let mut set: BTreeSet<[usize; 2]> = border.iter().copied().collect();
        let mut state = seed ^ 0x9E37_79B9_7F4A_7C15;
        while set.len() < target {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let t = ((state >> 33) as usize) % (n * n);
            set.insert([t / n, t % n]);
        }
        Self::from_parts(
            layout,
            set.into_iter().collect(),
            border,
            serde_json::json!({"strategy": "random", "target_samples": target, "seed": seed}),
        )
    }

    /// This plan with `count` validation pairs added (issue 14): pairs the
    /// plan does not measure, drawn at random, stratified by the
    /// half-vector angle and over the layout ([`crate::validation`]), so
    /// that their errors stand for the unmeasured pairs'. Validation pairs
    /// already in the plan stay; `count` is the number added. To keep a
    /// measurement budget, plan `count` fewer pairs first.
    pub fn with_validation(mut self, layout: &Layout, count: usize, seed: u64) -> Result<Self, PlanError> {
        let measured: BTreeSet<[usize; 2]> = self.pairs.iter().copied().collect();
        let drawn = crate::validation::draw(layout, &measured, count, seed)?;
        self.pairs.extend_from_slice(&drawn);
        self.pairs.sort_unstable();
        self.validation.extend_from_slice(&drawn);
        self.validation.sort_unstable();
        if let serde_json::Value::Object(m) = &mut self.parameters {
            m.insert(
                "validation".into(),
                serde_json::json!({"pairs": self.validation.len(), "seed": seed, "draw": "stratified by half-vector angle"}),
            );
        }
        self.validate()?;
        Ok(self)
    }

    /// The virtual samples of the specular pre-interpolation this plan asks
    /// for (empty when it asks for none), as (pair, weights on `pairs`).
    pub fn virtual_samples(&self, layout: &Layout) -> Vec<crate::interp::VirtualPair> {
        if !self.specular_preinterpolation {
            return Vec::new();
        }
        let rings: Vec<usize> = if self.specular_rings.is_empty() {
            (0..layout.rings.as_ref().map_or(0, Vec::len)).collect()
        } else {
            self.specular_rings.clone()
        };
        crate::sampling::specular::virtual_specular_samples(layout, &self.pair_tuples(), &rings)
            .into_iter()
            .map(|v| (v.pair, v.weights))
            .collect()
    }

    /// A plan of exactly these pairs, `mandatory` (the border) among them:
    /// for placements made outside this module (the basis design).
    pub fn from_pair_set(
        layout: &Layout,
        pairs: Vec<[usize; 2]>,
        mandatory: Vec<[usize; 2]>,
        parameters: serde_json::Value,
    ) -> Self {
        Self::from_parts(layout, pairs, mandatory, parameters)
    }

    fn from_parts(
        layout: &Layout,
        mut pairs: Vec<[usize; 2]>,
        mandatory: Vec<[usize; 2]>,
        parameters: serde_json::Value,
    ) -> Self {
        pairs.sort_unstable();
        pairs.dedup();
        let mut mandatory: Vec<[usize; 2]> = mandatory
            .into_iter()
            .filter(|m| pairs.binary_search(m).is_ok())
            .collect();
        mandatory.sort_unstable();
        Self {
            layout: LayoutSpec::of(layout),
            pairs,
            mandatory,
            specular_preinterpolation: false,
            specular_rings: Vec::new(),
            validation: Vec::new(),
            parameters,
            planner_version: PLANNER_VERSION.to_string(),
        }
    }
}

/// The border plus the largest k×k lattice (its points where `keep`
/// holds) within `target`, completed by farthest-point samples among the
/// kept pairs. Returns (pairs, border, clamped target).
fn masked_lattice(
    layout: &Layout,
    target: usize,
    keep: impl Fn([usize; 2]) -> bool,
) -> (Vec<[usize; 2]>, Vec<[usize; 2]>, usize) {
    let n = layout.len();
    let border = border_samples(n, n, 40);
    let target = target.clamp(border.len().min(n * n), n * n);
    let seed: BTreeSet<[usize; 2]> = border.iter().copied().collect();
    let set = lattice_then_farthest(n, &seed, target, keep);
    (set.into_iter().collect(), border, target)
}

/// `seed` completed to `target` pairs: the densest regular k×k lattice of
/// the HU image (its points where `keep` holds) that fits beside it, then
/// farthest-point fill among the kept pairs. The uniform plan (the border
/// as seed) and the one-shot plan's regular lattice
/// (`sampling::budget::regular_fill`) are both this.
pub fn lattice_then_farthest(
    n: usize,
    seed: &BTreeSet<[usize; 2]>,
    target: usize,
    keep: impl Fn([usize; 2]) -> bool,
) -> BTreeSet<[usize; 2]> {
    let target = target.min(n * n);
    let mut set = seed.clone();
    for k in (2..=n).rev() {
        let axis = lattice_axis(n, k);
        let mut s = seed.clone();
        s.extend(
            axis.iter()
                .flat_map(|&l| axis.iter().map(move |&v| [l, v]))
                .filter(|&p| keep(p)),
        );
        if s.len() <= target {
            set = s;
            break;
        }
    }
    let count = target.saturating_sub(set.len());
    farthest_fill(n, set, count, &keep)
}

/// Adds up to `count` pairs of the `n × n` HU image to `set`, among those
/// `keep` accepts, each where the index-grid distance to the nearest pair
/// already in is largest (ties: lowest index): the farthest-point lattice
/// that completes a lattice, or fills the gaps a prior or a border leaves.
pub fn farthest_fill(
    n: usize,
    mut set: BTreeSet<[usize; 2]>,
    count: usize,
    keep: impl Fn([usize; 2]) -> bool,
) -> BTreeSet<[usize; 2]> {
    let target = (set.len() + count).min(n * n);
    let d2 = |t: usize, p: [usize; 2]| (p[0] as f64 - (t / n) as f64).powi(2) + (p[1] as f64 - (t % n) as f64).powi(2);
    let mut dist: Vec<f64> = (0..n * n)
        .map(|t| {
            if !keep([t / n, t % n]) {
                return f64::NEG_INFINITY;
            }
            set.iter().map(|&p| d2(t, p)).fold(f64::INFINITY, f64::min)
        })
        .collect();
    while set.len() < target {
        let t = (0..n * n).fold(0, |b, t| if dist[t] > dist[b] { t } else { b });
        if dist[t] <= 0.0 {
            break; // every kept pair is in
        }
        let p = [t / n, t % n];
        set.insert(p);
        for (u, d) in dist.iter_mut().enumerate() {
            *d = d.min(d2(u, p));
        }
    }
    set
}

/// `k` evenly spaced indices from 0 to n − 1 (both included), k ≥ 2.
pub fn lattice_axis(n: usize, k: usize) -> Vec<usize> {
    (0..k)
        .map(|i| ((i * (n - 1)) as f64 / (k - 1) as f64).round() as usize)
        .collect()
}

/// `count` samples evenly spaced around the border of an `n_light × n_view`
/// HU image, the four corners included (so the convex hull covers the whole
/// image and nothing is extrapolated). Returns `[light, view]` pairs.
pub fn border_samples(n_light: usize, n_view: usize, count: usize) -> Vec<[usize; 2]> {
    if n_light == 0 || n_view == 0 {
        return Vec::new();
    }
    let per_side = (count / 4).max(1);
    let (hl, hv) = ((n_light - 1) as f64, (n_view - 1) as f64);
    let mut set = BTreeSet::new();
    for i in 0..per_side {
        let t = i as f64 / per_side as f64;
        let v = (t * hv).round() as usize;
        let l = (t * hl).round() as usize;
        set.insert([0, v]); // top edge, left to right
        set.insert([l, n_view - 1]); // right edge, top to bottom
        set.insert([n_light - 1, n_view - 1 - v]); // bottom edge, right to left
        set.insert([n_light - 1 - l, 0]); // left edge, bottom to top
    }
    set.into_iter().collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn validation_pairs_are_drawn_from_the_unmeasured_pairs_over_the_whole_layout() {
        let layout = Layout::ubo2003();
        let n = layout.len();
        let plan = SamplingPlan::uniform(&layout, 788);
        let with = plan.clone().with_validation(&layout, 64, 1).unwrap();
        assert_eq!(with.validation.len(), 64);
        assert_eq!(with.pairs.len(), 788 + 64);
        assert!(with.validation.iter().all(|v| plan.pairs.binary_search(v).is_err()));
        assert!(with.validation.iter().all(|v| with.pairs.binary_search(v).is_ok()));
        // Stratified over the layout: every quarter of the light directions holds some.
        for k in 0..4 {
            assert!(
                with.validation.iter().any(|v| v[0] * 4 / n == k),
                "no validation pair in light band {k}"
            );
        }
        // Seeded and round-tripped through JSON.
        assert_eq!(plan.clone().with_validation(&layout, 64, 1).unwrap(), with);
        assert_ne!(
            plan.clone().with_validation(&layout, 64, 2).unwrap().validation,
            with.validation
        );
        assert_eq!(SamplingPlan::from_json(&with.to_json()).unwrap(), with);
        // A plan without validation pairs writes no field (older plans stay byte-identical).
        assert!(!plan.to_json().contains("validation"));
        // Too many, and inconsistent files, are refused with the pair named.
        let e = plan.clone().with_validation(&layout, n * n, 1).unwrap_err();
        assert!(e.to_string().contains("leaves only"), "{e}");
        let mut bad = with.clone();
        bad.validation.push([0, 0]);
        bad.validation.sort_unstable();
        let e = SamplingPlan::from_json(&bad.to_json()).unwrap_err();
        assert!(e.to_string().contains("[0, 0]"), "{e}");
        let mut bad = plan.clone();
        bad.validation = vec![[n - 1, n - 1]];
        if bad.pairs.binary_search(&[n - 1, n - 1]).is_err() {
            let e = bad.validate().unwrap_err();
            assert!(e.to_string().contains("not among the plan's pairs"), "{e}");
        }
    }

    use super::*;

    #[test]
    fn ubo2003_border_has_40_samples_with_corners() {
        let b = border_samples(81, 81, 40);
        assert_eq!(b.len(), 40);
        for c in [[0, 0], [0, 80], [80, 0], [80, 80]] {
            assert!(b.contains(&c));
        }
        assert!(b.iter().all(|p| p[0] == 0 || p[1] == 0 || p[0] == 80 || p[1] == 80));
        assert!(b.contains(&[0, 8]) && b.contains(&[72, 0]));
    }

    #[test]
    fn uniform_plan_is_near_target_and_keeps_the_border() {
        let l = Layout::ubo2003();
        let p = SamplingPlan::uniform(&l, 1500);
        assert_eq!(p.pairs.len(), 1500);
        assert_eq!(SamplingPlan::uniform(&l, 777).pairs.len(), 777);
        assert_eq!(p.mandatory.len(), 40);
        p.validate().unwrap();
    }

    #[test]
    fn plan_json_round_trips_and_minimal_plans_parse() {
        let p = SamplingPlan::uniform(&Layout::ubo2003(), 300);
        assert_eq!(SamplingPlan::from_json(&p.to_json()).unwrap(), p);
        let minimal = SamplingPlan::from_json(r#"{"layout": "ubo2003", "pairs": [[0, 0], [80, 3]]}"#).unwrap();
        assert_eq!(minimal.pair_tuples(), vec![(0, 0), (80, 3)]);
    }

    #[test]
    fn bad_plans_name_the_pair() {
        let e = SamplingPlan::from_json(r#"{"layout": "ubo2003", "pairs": [[0, 0], [81, 3]]}"#).unwrap_err();
        assert!(e.to_string().contains("pair 1 = [81, 3]"), "{e}");
        let e = SamplingPlan::from_json(r#"{"layout": "ubo2003", "pairs": [[1, 2], [1, 2]]}"#).unwrap_err();
        assert!(e.to_string().contains("[1, 2] is listed twice"), "{e}");
        let e =
            SamplingPlan::from_json(r#"{"layout": "ubo2003", "pairs": [[1, 2]], "mandatory": [[0, 0]]}"#).unwrap_err();
        assert!(e.to_string().contains("mandatory pair [0, 0]"), "{e}");
        let e = SamplingPlan::from_json(r#"{"layout": "nope", "pairs": []}"#).unwrap_err();
        assert!(e.to_string().contains("unknown layout"), "{e}");
        assert!(SamplingPlan::from_json("{").is_err());
    }
}
