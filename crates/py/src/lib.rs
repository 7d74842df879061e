//! `diffmorl._core`: the Python module over diffmorl's data, metric and environment
//! crates. It links MuJoCo but not libtorch, so `import diffmorl` works without torch;
//! trained agents live in the separate `diffmorl_agent` module (`crates/py-agent`).
//!
//! The Python package in `python/diffmorl/` wraps these functions (dtype conversion,
//! Gymnasium spaces, docstrings); this crate does every check, so a bad argument raises
//! `diffmorl.DiffmorlError` with the one-line message the command line prints, and no
//! input reaches a Rust `panic!`.

use pyo3::prelude::*;

mod arrays;
mod data;
mod envs;
mod metrics;
mod value;

pyo3::create_exception!(
    diffmorl,
    DiffmorlError,
    pyo3::exceptions::PyValueError,
    "An error of diffmorl (bad file, field or argument), with the command line's one-line message."
);

/// `e` as a [`DiffmorlError`].
pub(crate) fn py_err(e: impl std::error::Error + 'static) -> PyErr {
    DiffmorlError::new_err(diffmorl_core::error_message(&e))
}

/// A [`DiffmorlError`] with `text`.
pub(crate) fn invalid(text: impl Into<String>) -> PyErr {
    DiffmorlError::new_err(text.into())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("DiffmorlError", m.py().get_type::<DiffmorlError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    data::register(m)?;
    metrics::register(m)?;
    envs::register(m)?;
    Ok(())
}
