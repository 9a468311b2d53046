//! Compiled operators, one per (plan, settings): building one takes
//! milliseconds to a second, applying it to a tile about as long, so a
//! worker compiles each plan once and keeps a few.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use planner::{Interpolation, InterpolationOperator, Layout, OutsideHull, SamplingPlan, ValueClamp};

use crate::error::TileError;

const CAPACITY: usize = 4;

/// A compiled plan: its layout, sample count and operator.
pub struct CompiledPlan {
    pub layout: Layout,
    pub n_samples: usize,
    pub operator: InterpolationOperator,
}

type Key = (String, String, String, String);

#[derive(Default)]
pub struct OperatorCache {
    entries: Mutex<VecDeque<(Key, Arc<CompiledPlan>)>>,
}

pub fn parse_settings(
    s: &proto::pb::ReconstructionSettings,
) -> Result<(Interpolation, OutsideHull, ValueClamp), TileError> {
    let interpolation: Interpolation = s
        .interpolation
        .parse()
        .map_err(|e| TileError::fatal(format!("interpolation {:?}: {e}", s.interpolation)))?;
    let outside = match s.outside_hull.as_str() {
        "error" | "" => OutsideHull::Error,
        "nearest" => OutsideHull::Nearest,
        o => return Err(TileError::fatal(format!("outside_hull {o:?} is not error or nearest"))),
    };
    let clamp = match s.clamp.as_str() {
        "" => ValueClamp::Local,
        c => c
            .parse()
            .map_err(|_| TileError::fatal(format!("clamp {c:?} is not sample-range, local or none")))?,
    };
    Ok((interpolation, outside, clamp))
}

impl OperatorCache {
    pub fn get(&self, key: &Key) -> Option<Arc<CompiledPlan>> {
        let mut e = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let pos = e.iter().position(|(k, _)| k == key)?;
        let entry = e.remove(pos).expect("found");
        let plan = entry.1.clone();
        e.push_front(entry);
        Some(plan)
    }

    pub fn insert(&self, key: Key, plan: Arc<CompiledPlan>) {
        let mut e = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        e.retain(|(k, _)| *k != key);
        e.push_front((key, plan));
        e.truncate(CAPACITY);
    }

    pub fn key(store_url: &str, plan_sha256: &str, s: &proto::pb::ReconstructionSettings) -> Key {
        (
            format!("{store_url}#{plan_sha256}"),
            format!(
                "{}|{}|{}|{}",
                s.interpolation, s.basis_sha256, s.basis_rank, s.basis_ridge
            ),
            s.outside_hull.clone(),
            s.clamp.clone(),
        )
    }
}

/// Parses and compiles a plan (blocking: call off the async runtime).
pub fn compile(
    plan_json: &str,
    s: &proto::pb::ReconstructionSettings,
    basis: Option<&[u8]>,
) -> Result<CompiledPlan, TileError> {
    let plan = SamplingPlan::from_json(plan_json).map_err(|e| TileError::fatal(format!("plan: {e}")))?;
    let layout = plan.validate().map_err(|e| TileError::fatal(format!("plan: {e}")))?;
    let (interpolation, outside, clamp) = parse_settings(s)?;
    let fit = match (interpolation.needs_basis(), basis) {
        (false, _) => None,
        (true, None) => {
            return Err(TileError::fatal(format!(
                "interpolation {interpolation} needs a basis, and the task names none"
            )))
        }
        (true, Some(bytes)) => {
            let basis =
                btfio::basis::parse(&s.basis_key, bytes, &layout).map_err(|e| TileError::fatal(e.to_string()))?;
            Some(planner::basis::BasisFit {
                basis: Arc::new(basis),
                rank: s.basis_rank as usize,
                ridge: s.basis_ridge,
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
