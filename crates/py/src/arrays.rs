//! numpy arrays in and out: C-contiguous inputs are read in place, outputs hand their
//! `Vec` to numpy without a copy.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::invalid;

/// The rows of a C-contiguous (n, d) float64 array, borrowed.
pub(crate) fn rows<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f64>) -> PyResult<Vec<&'a [f64]>> {
    let d = a.shape()[1];
    let flat = a
        .as_slice()
        .map_err(|_| invalid(format!("{name}: expected a C-contiguous array")))?;
    if d == 0 {
        return Err(invalid(format!(
            "{name}: has shape {:?}, expected at least one column",
            a.shape()
        )));
    }
    Ok(flat.chunks(d).collect())
}

/// A 1-D float64 array, borrowed.
pub(crate) fn vector<'a>(name: &str, a: &'a PyReadonlyArray1<'_, f64>) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| invalid(format!("{name}: expected a contiguous array")))
}

/// `data` (row-major, `cols` wide) as an (n, cols) array, without a copy.
pub(crate) fn matrix<T: numpy::Element>(
    py: Python<'_>,
    data: Vec<T>,
    cols: usize,
) -> PyResult<Bound<'_, PyArray2<T>>> {
    let n = data.len().checked_div(cols).unwrap_or(0);
    PyArray1::from_vec(py, data).reshape([n, cols])
}

/// `rows` (all of length `cols`) as an (n, cols) float64 array.
pub(crate) fn from_rows<'py>(
    py: Python<'py>,
    rows: &[Vec<f64>],
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    matrix(py, rows.iter().flatten().copied().collect(), cols)
}
