//! `btfkit.reconstruct` and `btfkit.render`: a plan's operator compiled
//! once (as `btf reconstruct` compiles it), applied lazily image by image
//! or to the whole BTF, and sphere renders straight from the samples.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use btfeval::estimate::{AutoBasis, PlannedCrop};
use btfeval::output::{OutputArchive, OutputForm};
use btfeval::reconstruct::{compile, plan_pairs_for, reconstruct_archive, ReconstructOptions};
use btfeval::render::{render as render_sphere, BtfLookup, DirectionInterpolator, SparseLookup, LIGHTS};
use btfio::{BtfArchive, FullBtf, Rect};
use numpy::ndarray::{Array3, Array5};
use numpy::{IntoPyArray, PyArray3, PyArray5};
use planner::estimate::EstimateConfig;
use planner::{Interpolation, InterpolationOperator, OutsideHull, SamplingPlan, ValueClamp};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::archive::Archive;
use crate::plan::Plan;
use crate::{BtfError, OrPy};

/// The options of a reconstruction, with `auto` resolved by the estimate
/// on the planned images (as `btf reconstruct --interpolation auto`) and a
/// basis fitted where the reconstruction needs one.
struct Prepared {
    opts: ReconstructOptions,
    /// `auto`'s estimates, (reconstruction, estimated RMSE), lowest first.
    auto_estimates: Vec<(String, f64)>,
}

fn prepare(
    archive: &BtfArchive,
    plan: &SamplingPlan,
    interpolation: &str,
    outside: &str,
    clamp: &str,
) -> anyhow::Result<Prepared> {
    let mut opts = ReconstructOptions {
        outside: outside.parse::<OutsideHull>()?,
        clamp: clamp.parse::<ValueClamp>()?,
        ..ReconstructOptions::default()
    };
    plan_pairs_for(plan, archive.layout())?;
    let mut auto_estimates = Vec::new();
    if interpolation == "auto" {
        let crop = PlannedCrop::read(archive, plan)?;
        let choice = crop
            .choose_auto(
                archive.layout(),
                plan,
                AutoBasis::default(),
                opts.clamp,
                EstimateConfig::default(),
                None,
                (None, None),
            )
            .map_err(|e| e.context("choosing the interpolation (auto)"))?;
        opts.interpolation = choice.interpolation;
        opts.basis = choice.basis;
        auto_estimates = choice
            .estimates
            .iter()
            .map(|e| (e.interpolation.clone(), e.estimated_rmse))
            .collect();
        auto_estimates.sort_by(|a, b| a.1.total_cmp(&b.1));
    } else {
        opts.interpolation = interpolation.parse::<Interpolation>()?;
        if opts.interpolation.needs_basis() {
            let crop = PlannedCrop::read(archive, plan)?;
            opts.basis = Some(crop.fit(archive.layout(), plan, None, (None, None))?);
        }
    }
    Ok(Prepared { opts, auto_estimates })
}

/// A reconstruction of every pair from a plan's measured images. Nothing
/// is computed until asked: `image` reconstructs one pair (the planned
/// images are read once, on the first call), `to_array` and `save` the
/// whole BTF.
#[pyclass(module = "btfkit", frozen)]
pub struct Reconstruction {
    archive: Arc<BtfArchive>,
    plan: SamplingPlan,
    opts: ReconstructOptions,
    op: InterpolationOperator,
    auto_estimates: Vec<(String, f64)>,
    /// The planned images over every pixel, pixel-major (read on first use).
    samples: OnceLock<Vec<f32>>,
}

/// Reconstructs the archive's BTF from the plan's measured images (the
/// archive needs only those), as `btf reconstruct` does. `interpolation`:
/// `auto` (the default: chosen by the errors estimated from the planned
/// images, as `btf reconstruct` chooses), `cubic` (= `cubic-local`),
/// `cubic-global`, `linear`, `natural`, `basis` or `basis+residual`;
/// `outside`: `error` or
/// `nearest`; `clamp`: `local`, `sample-range`, `non-negative` or `none`.
#[pyfunction]
#[pyo3(signature = (archive, plan, interpolation = "auto", outside = "error", clamp = "local"))]
pub fn reconstruct(
    py: Python<'_>,
    archive: &Archive,
    plan: &Plan,
    interpolation: &str,
    outside: &str,
    clamp: &str,
) -> PyResult<Reconstruction> {
    let a = archive.inner.clone();
    let p = plan.plan.clone();
    py.detach(|| -> anyhow::Result<Reconstruction> {
        let pairs = plan_pairs_for(&p, a.layout())?;
        a.require_pairs(&pairs)?;
        let prepared = prepare(&a, &p, interpolation, outside, clamp)?;
        let op = compile(&p, a.layout(), &prepared.opts)?;
        Ok(Reconstruction {
            archive: a,
            plan: p,
            opts: prepared.opts,
            op,
            auto_estimates: prepared.auto_estimates,
            samples: OnceLock::new(),
        })
    })
    .or_py()
}

impl Reconstruction {
    fn samples(&self) -> anyhow::Result<&[f32]> {
        if let Some(s) = self.samples.get() {
            return Ok(s);
        }
        let pairs = plan_pairs_for(&self.plan, self.archive.layout())?;
        let (w, h) = self.archive.image_size();
        let read = self.archive.read_tile(&pairs, Rect::full(w, h))?;
        Ok(self.samples.get_or_init(|| read.data))
    }
}

#[pymethods]
impl Reconstruction {
    /// The reconstruction used (for `auto`, the one it chose).
    #[getter]
    fn interpolation(&self) -> String {
        self.opts.interpolation.to_string()
    }

    /// `(lights, views, height, width, 3)` of the reconstructed BTF.
    #[getter]
    fn shape(&self) -> (usize, usize, usize, usize, usize) {
        let n = self.archive.layout().len();
        let (w, h) = self.archive.image_size();
        (n, n, h, w, 3)
    }

    /// For `auto`: each candidate's estimated RMSE of the unmeasured
    /// pairs, `{reconstruction: rmse}`; empty otherwise.
    #[getter]
    fn auto_estimates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in &self.auto_estimates {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// The RMSE of the unmeasured pairs estimated from the planned images
    /// alone (cross-validated, as `btf estimate` reports it), in linear units.
    fn estimated_rmse(&self, py: Python<'_>) -> PyResult<f64> {
        py.detach(|| -> anyhow::Result<f64> {
            let crop = PlannedCrop::read(&self.archive, &self.plan)?;
            let e = crop.estimate(
                self.archive.layout(),
                &self.plan,
                &[self.opts.interpolation],
                self.opts.clamp,
                EstimateConfig::default(),
                self.opts.basis.as_ref(),
            )?;
            Ok(e[0].estimated_rmse)
        })
        .or_py()
    }

    /// The reconstructed image of pair (light, view): `(h, w, 3)` float32,
    /// linear RGB (a measured pair gives its measured image back).
    fn image<'py>(&self, py: Python<'py>, light: usize, view: usize) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let layout = self.archive.layout();
        let n = layout.len();
        if light >= n || view >= n {
            return Err(BtfError::new_err(format!(
                "pair (light {light}, view {view}) is not in layout {:?} ({n} directions)",
                layout.name
            )));
        }
        let (w, h) = self.archive.image_size();
        let data = py
            .detach(|| -> anyhow::Result<Vec<f32>> {
                let samples = self.samples()?;
                let mut lookup = SparseLookup::new(&self.op, samples, layout, (w, h));
                let pair = light * n + view;
                let mut out = Vec::with_capacity(w * h * 3);
                for y in 0..h {
                    for x in 0..w {
                        out.extend(lookup.value(pair, x, y).map(|v| v as f32));
                    }
                }
                Ok(out)
            })
            .or_py()?;
        Ok(Array3::from_shape_vec((h, w, 3), data).or_py()?.into_pyarray(py))
    }

    /// The whole reconstructed BTF as one `(lights, views, h, w, 3)`
    /// float32 array (6561 × h × w × 3 values for UBO2003: 80 MB at 32 px).
    fn to_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray5<f32>>> {
        let full = self.full(py)?;
        let (n, (w, h)) = (full.layout.len(), (full.width, full.height));
        Ok(Array5::from_shape_vec((n, n, h, w, 3), full.data)
            .or_py()?
            .into_pyarray(py))
    }

    /// Writes the reconstructed BTF as `btf reconstruct --output` does:
    /// `form` `exr-folder`, `exr-zip` or `jpeg-zip` (default: from the
    /// name, `.zip` → an EXR zip, else an EXR folder); `exposure` for a
    /// JPEG zip (default: the display rule over the values); `compression`
    /// of the EXRs `zip` (default), `rle` or `none`. Returns the number of
    /// images written.
    #[pyo3(signature = (path, form = None, exposure = None, compression = "zip"))]
    fn save(
        &self,
        py: Python<'_>,
        path: PathBuf,
        form: Option<&str>,
        exposure: Option<f32>,
        compression: &str,
    ) -> PyResult<usize> {
        let compression = compression
            .parse::<btfio::codec::ExrCompression>()
            .map_err(BtfError::new_err)?;
        let form = form.map(|f| f.parse::<OutputForm>()).transpose().or_py()?;
        let archive_form = OutputArchive::for_output(form, &path, exposure).or_py()?;
        let full = self.full(py)?;
        py.detach(|| -> anyhow::Result<usize> {
            let f = archive_form.resolve(&full);
            let stats = btfio::write_btf_with(&path, &full.layout, f, compression, |l, v| Ok(full.image(l, v)))?;
            Ok(stats.images)
        })
        .or_py()
    }

    fn __repr__(&self) -> String {
        let (n, _, h, w, _) = self.shape();
        format!(
            "btfkit.Reconstruction({n}×{n} pairs × {w}×{h} px from {} measured pairs with {})",
            self.plan.pairs.len(),
            self.opts.interpolation
        )
    }
}

impl Reconstruction {
    fn full(&self, py: Python<'_>) -> PyResult<FullBtf> {
        py.detach(|| -> anyhow::Result<FullBtf> {
            let hidden = indicatif::ProgressBar::hidden();
            Ok(reconstruct_archive(&self.archive, &self.plan, &self.opts, &hidden)?.0)
        })
        .or_py()
    }
}

/// Renders the material on a sphere under four lights (`btfkit.LIGHTS`:
/// left, right, top, bottom), as `btf render` does: from the full BTF
/// (`plan=None`; the archive must hold every pair) or straight from a
/// plan's samples with `interpolation`. Returns `{light: (size, size, 3)
/// float32 linear image}`.
#[pyfunction]
#[pyo3(signature = (archive, plan = None, size = 256, interpolation = "auto"))]
pub fn render<'py>(
    py: Python<'py>,
    archive: &Archive,
    plan: Option<&Plan>,
    size: usize,
    interpolation: &str,
) -> PyResult<Bound<'py, PyDict>> {
    if !(8..=4096).contains(&size) {
        return Err(BtfError::new_err("size must be 8..4096 px"));
    }
    let a = &archive.inner;
    let renders = py
        .detach(|| -> anyhow::Result<Vec<btfeval::render::Rendering>> {
            let layout = a.layout();
            let dirs = DirectionInterpolator::new(layout)?;
            match plan {
                None => {
                    let full = FullBtf::load(a, btfio::DEFAULT_MEMORY_LIMIT)?;
                    let mut lookup: &FullBtf = &full;
                    Ok((0..4)
                        .map(|i| render_sphere(&mut lookup as &mut dyn BtfLookup, &dirs, size, i))
                        .collect())
                }
                Some(p) => {
                    let plan = &p.plan;
                    let pairs = plan_pairs_for(plan, layout)?;
                    a.require_pairs(&pairs)?;
                    let prepared = prepare(a, plan, interpolation, "error", "local")?;
                    let op = compile(plan, layout, &prepared.opts)?;
                    let (w, h) = a.image_size();
                    let samples = a.read_tile(&pairs, Rect::full(w, h))?;
                    let mut lookup = SparseLookup::new(&op, &samples.data, layout, (w, h));
                    Ok((0..4).map(|i| render_sphere(&mut lookup, &dirs, size, i)).collect())
                }
            }
        })
        .or_py()?;
    let d = PyDict::new(py);
    for (r, name) in renders.into_iter().zip(LIGHTS) {
        let data: Vec<f32> = r.data.iter().map(|&v| v as f32).collect();
        d.set_item(
            name,
            Array3::from_shape_vec((r.size, r.size, 3), data)
                .or_py()?
                .into_pyarray(py),
        )?;
    }
    Ok(d)
}
