//! `btfkit.plan` and `Plan`: sampling plans made from an archive as
//! `btf plan --input` makes them, and plan files read and written as the
//! CLI does (`btfeval::plan_files`).

use std::path::{Path, PathBuf};

use btfeval::simulate::{plan_by_strategy, SimStrategy};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use planner::{Interpolation, Layout, SamplingPlan};
use pyo3::prelude::*;

use crate::archive::Archive;
use crate::{BtfError, OrPy};

/// The strategies `plan` offers, as `btf plan --strategy` names them.
const STRATEGIES: &str = "hybrid, paper, adaptive, uniform, basis, all";

/// A sampling plan: the (light, view) pairs to measure, for one layout.
#[pyclass(module = "btfkit", frozen)]
pub struct Plan {
    pub(crate) plan: SamplingPlan,
    pub(crate) layout: Layout,
}

impl Plan {
    fn checked(plan: SamplingPlan, origin: &str) -> PyResult<Self> {
        let layout = plan
            .validate()
            .map_err(|e| BtfError::new_err(format!("plan {origin}: {e}")))?;
        Ok(Self { plan, layout })
    }
}

/// Makes a sampling plan for an archive holding (at least) the slices'
/// pairs, as `btf plan --input <archive> --strategy <strategy>
/// [--target-samples <samples>]` does: `hybrid` (the default, the
/// material-based plan), `paper` (the paper's method as published),
/// `adaptive` (measured in rounds, each round's images read from the
/// archive), `uniform` (a lattice plus the border), `basis` (for the
/// learned basis) or `all`. `samples`: the plan's size (None: the
/// planner's own choice; 1500 for `uniform`, 328 for `basis`, as the CLI).
#[pyfunction]
#[pyo3(signature = (archive, strategy = "hybrid", samples = None))]
pub fn plan(py: Python<'_>, archive: &Archive, strategy: &str, samples: Option<usize>) -> PyResult<Plan> {
    let strat = match strategy {
        "hybrid" => SimStrategy::Hybrid,
        "paper" => SimStrategy::Paper,
        "adaptive" => SimStrategy::Adaptive,
        "uniform" => SimStrategy::Uniform,
        "basis" => SimStrategy::Basis,
        "all" => SimStrategy::All,
        other => return Err(BtfError::new_err(format!("strategy {other:?}: one of {STRATEGIES}"))),
    };
    if samples == Some(0) {
        return Err(BtfError::new_err("samples must be at least 1"));
    }
    let samples = match (strat, samples) {
        (SimStrategy::Basis, None) => Some(planner::basis::design::DEFAULT_SAMPLES),
        _ => samples,
    };
    let a = &archive.inner;
    let made = py
        .detach(|| plan_by_strategy(&**a, strat, samples, Interpolation::CUBIC, 0, None))
        .or_py()?;
    if made.parameters.get("complete").and_then(|c| c.as_bool()) == Some(false) {
        // The archive lacks a round's images: say which, not a silent partial plan.
        let next = made.parameters["next_round"].as_array().map_or(0, |r| r.len());
        return Err(BtfError::new_err(format!(
            "{}: the adaptive plan stops at a round whose {next} pairs the archive does not hold (first: {}); \
             an adaptive plan from an archive needs every pair it asks for",
            a.path().display(),
            made.parameters["next_round"]
                .get(0)
                .map_or("?".into(), |p| p.to_string())
        )));
    }
    let layout = a.layout().clone();
    Ok(Plan { plan: made, layout })
}

#[pymethods]
impl Plan {
    /// Reads a plan file (`btf plan`'s JSON), checking it.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Plan> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| BtfError::new_err(format!("reading plan {}: {e}", path.display())))?;
        let plan =
            SamplingPlan::from_json(&text).map_err(|e| BtfError::new_err(format!("plan {}: {e}", path.display())))?;
        Plan::checked(plan, &path.display().to_string())
    }

    /// A plan of the given `(n, 2)` (light, view) index pairs for a built-in
    /// layout (`ubo2003`): for plans made elsewhere.
    #[staticmethod]
    #[pyo3(signature = (pairs, layout = "ubo2003"))]
    fn from_pairs(pairs: Vec<[usize; 2]>, layout: &str) -> PyResult<Plan> {
        let l = Layout::by_name(layout).or_py()?;
        let mut sorted = pairs;
        sorted.sort_unstable();
        sorted.dedup();
        let plan = SamplingPlan {
            layout: planner::plan::LayoutSpec::of(&l),
            pairs: sorted,
            mandatory: Vec::new(),
            specular_preinterpolation: false,
            specular_rings: Vec::new(),
            validation: Vec::new(),
            parameters: serde_json::json!({"strategy": "python"}),
            planner_version: String::new(),
        };
        Plan::checked(plan, "from_pairs")
    }

    /// The pairs to measure: an `(n, 2)` int64 array of (light, view)
    /// indices into the layout, sorted.
    #[getter]
    fn pairs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let p = &self.plan.pairs;
        Array2::from_shape_fn((p.len(), 2), |(i, k)| p[i][k] as i64).into_pyarray(py)
    }

    /// The pairs' directions: an `(n, 4)` float64 array of θi, φi, θv, φv
    /// in degrees (what a rig drives).
    #[getter]
    fn directions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (p, d) = (&self.plan.pairs, &self.layout.directions);
        Array2::from_shape_fn((p.len(), 4), |(i, k)| {
            let dir = &d[p[i][k / 2]];
            if k % 2 == 0 {
                dir.theta_deg
            } else {
                dir.phi_deg
            }
        })
        .into_pyarray(py)
    }

    /// The strategy that made the plan (`hybrid`, `adaptive`, …), if recorded.
    #[getter]
    fn strategy(&self) -> Option<String> {
        self.plan
            .parameters
            .get("strategy")
            .and_then(|s| s.as_str())
            .map(String::from)
    }

    /// The layout's name.
    #[getter]
    fn layout_name(&self) -> String {
        self.layout.name.clone()
    }

    /// Writes the plan as `btf plan` does: JSON with each pair's
    /// directions, or with a `.csv` name (or `format="csv"`) one row per
    /// pair with the image name an archive uses (`image_ext`).
    #[pyo3(signature = (path, format = None, image_ext = "jpg"))]
    fn save(&self, path: PathBuf, format: Option<&str>, image_ext: &str) -> PyResult<()> {
        let csv_name = Path::new(&path)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        let text = match format.unwrap_or(if csv_name { "csv" } else { "json" }) {
            "json" => btfeval::plan_files::plan_json_with_directions(&self.plan, &self.layout),
            "csv" => btfeval::plan_files::plan_csv(&self.plan, &self.layout, image_ext),
            other => return Err(BtfError::new_err(format!("format {other:?}: json or csv"))),
        }
        .or_py()?;
        std::fs::write(&path, text).map_err(|e| BtfError::new_err(format!("writing {}: {e}", path.display())))
    }

    /// The plan's JSON, as `btf plan` writes it.
    fn to_json(&self) -> PyResult<String> {
        btfeval::plan_files::plan_json_with_directions(&self.plan, &self.layout).or_py()
    }

    fn __len__(&self) -> usize {
        self.plan.pairs.len()
    }

    fn __repr__(&self) -> String {
        let n = self.layout.len() * self.layout.len();
        format!(
            "btfkit.Plan({} of {n} pairs ({:.1} %), {}, strategy {})",
            self.plan.pairs.len(),
            100.0 * self.plan.pairs.len() as f64 / n as f64,
            self.layout.name,
            self.strategy().unwrap_or_else(|| "unknown".into())
        )
    }
}
