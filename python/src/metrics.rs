//! `btfkit.compare`: the image metrics of `btf compare` (MSE and PSNR on
//! the 8-bit scale, mean ΔE76 and CIEDE2000, SSIM) for numpy images.

use btfeval::metrics::{compare_images, Rgb8Image};
use std::path::PathBuf;

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{BtfError, OrPy};

/// An `(h, w, 3)` image as 8-bit sRGB: uint8 arrays are taken as they are
/// (sRGB, as PNGs hold them); float arrays are linear RGB, scaled by
/// `exposure`, clipped to [0, 1] and sRGB-encoded (as `btf render` writes
/// its PNGs).
fn as_srgb8(name: &str, x: &Bound<'_, PyAny>, exposure: f64) -> PyResult<Rgb8Image> {
    let shape_err = |shape: &[usize]| {
        BtfError::new_err(format!(
            "{name}: an (h, w, 3) image is needed, not an array of shape {shape:?}"
        ))
    };
    if let Ok(a) = x.extract::<PyReadonlyArray3<'_, u8>>() {
        let shape = a.shape().to_vec();
        if shape[2] != 3 {
            return Err(shape_err(&shape));
        }
        return Ok(Rgb8Image {
            width: shape[1],
            height: shape[0],
            data: a.as_array().iter().copied().collect(),
        });
    }
    let linear: Vec<f64>;
    let shape: Vec<usize>;
    if let Ok(a) = x.extract::<PyReadonlyArray3<'_, f32>>() {
        shape = a.shape().to_vec();
        linear = a.as_array().iter().map(|&v| v as f64).collect();
    } else if let Ok(a) = x.extract::<PyReadonlyArray3<'_, f64>>() {
        shape = a.shape().to_vec();
        linear = a.as_array().iter().copied().collect();
    } else {
        let described = match x.getattr("shape") {
            Ok(s) => format!("{s} {}", x.getattr("dtype").map(|d| d.to_string()).unwrap_or_default()),
            Err(_) => x.get_type().name().map(|n| n.to_string()).unwrap_or_default(),
        };
        return Err(BtfError::new_err(format!(
            "{name}: an (h, w, 3) numpy array of uint8 (sRGB) or float32/float64 (linear) is needed, not {described}"
        )));
    }
    if shape[2] != 3 {
        return Err(shape_err(&shape));
    }
    if let Some(i) = linear.iter().position(|v| !v.is_finite()) {
        return Err(BtfError::new_err(format!(
            "{name}: pixel (x {}, y {}) channel {} is {} (NaN and infinite values cannot be compared)",
            (i / 3) % shape[1],
            (i / 3) / shape[1],
            i % 3,
            linear[i]
        )));
    }
    let data = linear
        .iter()
        .map(|&v| btfeval::render::linear_to_srgb8(v, exposure))
        .collect();
    Ok(Rgb8Image {
        width: shape[1],
        height: shape[0],
        data,
    })
}

/// The metrics of two images of the same size, as `btf compare --json`
/// gives them: `{"mse", "psnr", "delta_e76", "delta_e2000", "ssim"}` (MSE
/// and PSNR on the 8-bit scale; `psnr` is `inf` for identical images).
/// uint8 images are sRGB; float images are linear and are exposed by
/// `exposure`, clipped and sRGB-encoded first.
#[pyfunction]
#[pyo3(signature = (x, y, exposure = 1.0))]
pub fn compare<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    exposure: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if !(exposure.is_finite() && exposure > 0.0) {
        return Err(BtfError::new_err("exposure must be a positive number"));
    }
    let (a, b) = (as_srgb8("x", x, exposure)?, as_srgb8("y", y, exposure)?);
    let m = py.detach(|| compare_images(&a, &b)).or_py()?;
    let d = PyDict::new(py);
    d.set_item("mse", m.mse)?;
    d.set_item("psnr", m.psnr.unwrap_or(f64::INFINITY))?;
    d.set_item("delta_e76", m.delta_e76)?;
    d.set_item("delta_e2000", m.delta_e2000)?;
    d.set_item("ssim", m.ssim)?;
    Ok(d)
}

/// Reads an 8-bit PNG (`btf render`'s, `btf simulate`'s) as an `(h, w, 3)`
/// uint8 sRGB array (alpha dropped, grey expanded).
#[pyfunction]
pub fn read_png<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let img = Rgb8Image::read_png(&path).or_py()?;
    Ok(Array3::from_shape_vec((img.height, img.width, 3), img.data)
        .or_py()?
        .into_pyarray(py))
}

/// Writes an `(h, w, 3)` image as an 8-bit sRGB PNG: uint8 as it is, float
/// (linear) exposed by `exposure`, clipped and sRGB-encoded, as
/// `btf render` writes its renders.
#[pyfunction]
#[pyo3(signature = (path, image, exposure = 1.0))]
pub fn write_png(path: PathBuf, image: &Bound<'_, PyAny>, exposure: f64) -> PyResult<()> {
    if !(exposure.is_finite() && exposure > 0.0) {
        return Err(BtfError::new_err("exposure must be a positive number"));
    }
    as_srgb8("image", image, exposure)?.write_png(&path).or_py()
}
