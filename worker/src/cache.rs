//! Compiled operators, one per (plan, settings): building one takes
//! milliseconds to a second, applying it to a tile about as long, so a
//! worker compiles each plan once and keeps a few.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use btfstore::ReconstructionSettings;
use planner::{InterpolationOperator, Layout, SamplingPlan};

use crate::error::TileError;

const CAPACITY: usize = 4;

/// A compiled plan: its layout, sample count and operator.
pub struct CompiledPlan {
    /// The plan's direction layout.
    pub layout: Layout,
    /// Number of direction pairs the plan measures (samples per pixel).
    pub n_samples: usize,
    /// The operator compiled for the settings.
    pub operator: InterpolationOperator,
}

type Key = (String, String, String, String);

/// The most recently used compiled plans (at most four), by store, plan
/// checksum and settings.
#[derive(Default)]
pub struct OperatorCache {
    entries: Mutex<VecDeque<(Key, Arc<CompiledPlan>)>>,
}

/// The task's settings, typed (`btfstore::wire`, where the defaults are).
pub fn parse_settings(s: &proto::pb::ReconstructionSettings) -> Result<ReconstructionSettings, TileError> {
    btfstore::wire::from_wire(Some(s)).map_err(|e| TileError::fatal(e.to_string()))
}

impl OperatorCache {
    /// The compiled plan of `key`, if cached (it becomes the most recently used).
    pub fn get(&self, key: &Key) -> Option<Arc<CompiledPlan>> {
        let mut e = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let pos = e.iter().position(|(k, _)| k == key)?;
        let entry = e.remove(pos).expect("found");
        let plan = entry.1.clone();
        e.push_front(entry);
        Some(plan)
    }

    /// Caches a compiled plan, dropping the least recently used beyond the capacity.
    pub fn insert(&self, key: Key, plan: Arc<CompiledPlan>) {
        let mut e = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        e.retain(|(k, _)| *k != key);
        e.push_front((key, plan));
        e.truncate(CAPACITY);
    }

    /// The cache key of a plan (store URL and plan checksum) under `s`: interpolation,
    /// basis, outside-hull handling and clamp.
    pub fn key(store_url: &str, plan_blake3: &str, s: &ReconstructionSettings) -> Key {
        let basis = s
            .basis
            .as_ref()
            .map(|b| format!("{}|{:?}|{:?}", b.blake3, b.rank, b.ridge))
            .unwrap_or_default();
        (
            format!("{store_url}#{plan_blake3}"),
            format!("{}|{basis}", s.interpolation),
            s.outside_hull.to_string(),
            s.clamp.to_string(),
        )
    }
}

/// Parses and compiles a plan (blocking: call off the async runtime).
pub fn compile(plan_json: &str, s: &ReconstructionSettings, basis: Option<&[u8]>) -> Result<CompiledPlan, TileError> {
    let plan = SamplingPlan::from_json(plan_json).map_err(|e| TileError::fatal(format!("plan: {e}")))?;
    let layout = plan.validate().map_err(|e| TileError::fatal(format!("plan: {e}")))?;
    let (interpolation, outside, clamp) = (s.interpolation, s.outside_hull, s.clamp);
    let fit = match (&s.basis, basis) {
        (None, _) => None,
        (Some(_), None) => {
            return Err(TileError::fatal(format!(
                "interpolation {interpolation} needs a basis, and the task names none"
            )))
        }
        (Some(b), Some(bytes)) => {
            let basis = btfio::basis::parse(&b.key, bytes, &layout).map_err(|e| TileError::fatal(e.to_string()))?;
            Some(planner::basis::BasisFit {
                basis: Arc::new(basis),
                rank: b.rank.unwrap_or(0),
                ridge: b.ridge.unwrap_or(0.0),
            })
        }
    };
    let operator = plan
        .compile_operator_with_basis(&layout, interpolation, outside, clamp, fit.as_ref())
        .map_err(|e| TileError::fatal(format!("compiling the plan's operator: {e}")))?;
    Ok(CompiledPlan {
        n_samples: plan.pairs.len(),
        layout,
        operator,
    })
}
