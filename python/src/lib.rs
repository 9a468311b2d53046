//! `btfkit`: the `btf` tools from Python. Every function wraps the same
//! library call the command line makes (btfio for archives, planner for
//! plans, btfeval for reconstruction, renders and metrics), so its values
//! are the CLI's; arrays are numpy, float32, linear values, images
//! `(h, w, 3)`. Heavy work runs with the interpreter detached (other Python
//! threads run meanwhile), and every error is a `btfkit.BtfError` whose
//! message is the one the CLI prints after `error: `.

mod archive;
mod metrics;
mod plan;
mod reconstruct;

use pyo3::prelude::*;

pyo3::create_exception!(
    btfkit,
    BtfError,
    pyo3::exceptions::PyException,
    "An error of the btf tools: a malformed or missing archive, image or plan, or bad arguments. \
     The message names the file, entry, direction pair or argument, as the CLI's does."
);

/// The error as the CLI states it (`btfeval::errors::chain_once`).
pub(crate) fn to_py(e: anyhow::Error) -> PyErr {
    BtfError::new_err(btfeval::errors::chain_once(&e))
}

/// `.map_err(to_py)` for any error the libraries return.
pub(crate) trait OrPy<T> {
    fn or_py(self) -> PyResult<T>;
}

impl<T, E: Into<anyhow::Error>> OrPy<T> for Result<T, E> {
    fn or_py(self) -> PyResult<T> {
        self.map_err(|e| to_py(e.into()))
    }
}

#[pymodule]
fn btfkit(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("BtfError", m.py().get_type::<BtfError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("LIGHTS", btfeval::render::LIGHTS.to_vec())?;
    m.add_class::<archive::Archive>()?;
    m.add_class::<plan::Plan>()?;
    m.add_class::<reconstruct::Reconstruction>()?;
    m.add_function(wrap_pyfunction!(archive::open, m)?)?;
    m.add_function(wrap_pyfunction!(plan::plan, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct::reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct::render, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::compare, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::read_png, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::write_png, m)?)?;
    Ok(())
}
