//! `btfkit.open` and `Archive`: every archive kind `btf` reads (UBO2003
//! JPEG zip, EXR zip or folder, UBO2014 `.btf`), read lazily image by
//! image as `btfio::BtfArchive` does.

use std::path::PathBuf;
use std::sync::Arc;

use btfio::{BtfArchive, ImageFormat, Rect};
use numpy::ndarray::{Array2, Array3, Array5};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArray5};
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::{BtfError, OrPy};

/// A BTF archive, opened lazily: images are decoded when asked for.
#[pyclass(module = "btfkit", frozen)]
pub struct Archive {
    pub(crate) inner: Arc<BtfArchive>,
}

/// Opens a BTF archive: a UBO2003 JPEG zip, an EXR zip or folder (UBO
/// naming), or a UBO2014 `.btf` file. Errors name the file and entry.
#[pyfunction]
pub fn open(py: Python<'_>, path: PathBuf) -> PyResult<Archive> {
    let inner = py.detach(|| BtfArchive::open(&path, None)).or_py()?;
    Ok(Archive { inner: Arc::new(inner) })
}

impl Archive {
    /// The pair's indices, checked against the layout.
    pub(crate) fn check_pair(&self, light: usize, view: usize) -> PyResult<()> {
        let n = self.inner.layout().len();
        if light >= n || view >= n {
            return Err(BtfError::new_err(format!(
                "{}: pair (light {light}, view {view}) is not in layout {:?} ({n} directions, indices 0–{})",
                self.inner.path().display(),
                self.inner.layout().name,
                n - 1
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl Archive {
    /// The archive's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path().to_path_buf()
    }

    /// The layout's directions as an `(n, 2)` float64 array: θ and φ in
    /// degrees, in the layout's (HU) order; light and view share them.
    #[getter]
    fn layout<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let dirs = &self.inner.layout().directions;
        Array2::from_shape_fn((dirs.len(), 2), |(i, k)| {
            if k == 0 {
                dirs[i].theta_deg
            } else {
                dirs[i].phi_deg
            }
        })
        .into_pyarray(py)
    }

    /// The layout's name (`ubo2003`, `ubo2014`, or the one `layout.json` gives).
    #[getter]
    fn layout_name(&self) -> String {
        self.inner.layout().name.clone()
    }

    /// `(lights, views, height, width, 3)`.
    #[getter]
    fn shape(&self) -> (usize, usize, usize, usize, usize) {
        let n = self.inner.layout().len();
        let (w, h) = self.inner.image_size();
        (n, n, h, w, 3)
    }

    /// `"jpeg"` (8-bit sRGB, decoded to linear), `"exr"` (linear values)
    /// or `"ubo2014"` (a DFMF `.btf` file), as `btf info` names them.
    #[getter]
    fn format(&self) -> &'static str {
        if self.inner.dfmf().is_some() {
            return "ubo2014";
        }
        match self.inner.format() {
            ImageFormat::Jpeg => "jpeg",
            ImageFormat::Exr => "exr",
        }
    }

    /// How many pair images the archive holds.
    #[getter]
    fn image_count(&self) -> usize {
        self.inner.image_count()
    }

    /// Whether the archive holds the image of pair (light, view).
    fn has_pair(&self, light: usize, view: usize) -> bool {
        self.inner.has_pair(light, view)
    }

    /// The image of pair (light, view): `(h, w, 3)` float32, linear RGB.
    fn image<'py>(&self, py: Python<'py>, light: usize, view: usize) -> PyResult<Bound<'py, PyArray3<f32>>> {
        self.check_pair(light, view)?;
        let img = py.detach(|| self.inner.read_image(light, view)).or_py()?;
        let array = Array3::from_shape_vec((img.height, img.width, 3), img.data).or_py()?;
        Ok(array.into_pyarray(py))
    }

    /// Pixels `x..x+w`, `y..y+h` of every pair: `(lights, views, h, w, 3)`
    /// float32 (every image is decoded once, in parallel).
    fn tile<'py>(
        &self,
        py: Python<'py>,
        x: usize,
        y: usize,
        w: usize,
        h: usize,
    ) -> PyResult<Bound<'py, PyArray5<f32>>> {
        let a = &self.inner;
        let n = a.layout().len();
        let rect = Rect {
            x,
            y,
            width: w,
            height: h,
        };
        let data = py
            .detach(|| -> anyhow::Result<Vec<f32>> {
                let (iw, ih) = a.image_size();
                rect.check_within(iw, ih)?;
                let bytes = (n * n * rect.pixels() * 3 * 4) as u64;
                anyhow::ensure!(
                    bytes <= btfio::DEFAULT_MEMORY_LIMIT,
                    "tile {rect}: {} pairs × {}×{} px is {:.1} GiB, over the {:.1} GiB limit; ask for a smaller tile",
                    n * n,
                    w,
                    h,
                    bytes as f64 / (1u64 << 30) as f64,
                    btfio::DEFAULT_MEMORY_LIMIT as f64 / (1u64 << 30) as f64
                );
                let pairs: Vec<(usize, usize)> = (0..n).flat_map(|l| (0..n).map(move |v| (l, v))).collect();
                a.require_pairs(&pairs)?;
                // One buffer, each pair's crop written in place (no second copy).
                let chunk = rect.pixels() * 3;
                let mut out = vec![0f32; n * n * chunk];
                out.par_chunks_mut(chunk).zip(pairs.par_iter()).try_for_each(
                    |(dst, &(l, v))| -> btfio::Result<()> {
                        dst.copy_from_slice(&rect.crop(&a.read_image(l, v)?));
                        Ok(())
                    },
                )?;
                Ok(out)
            })
            .or_py()?;
        Ok(Array5::from_shape_vec((n, n, h, w, 3), data).or_py()?.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        let (n, _, h, w, _) = self.shape();
        format!(
            "btfkit.Archive({:?}: {} {n}×{n} pairs, {w}×{h} px, {} images)",
            self.inner.path().display().to_string(),
            self.format(),
            self.inner.image_count()
        )
    }
}
