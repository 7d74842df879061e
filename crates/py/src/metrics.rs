//! The metrics of `diffmorl_metrics` on numpy arrays (one row per point, maximisation).

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{rows, vector};
use crate::py_err;

/// Exact hypervolume of `points` (n, d) above `reference` (d,); points not above it in
/// every objective add nothing.
#[pyfunction]
fn hypervolume(
    py: Python<'_>,
    points: PyReadonlyArray2<'_, f64>,
    reference: PyReadonlyArray1<'_, f64>,
) -> PyResult<f64> {
    let p = rows("points", &points)?;
    let r = vector("reference", &reference)?;
    py.detach(|| diffmorl_metrics::hypervolume(&p, r))
        .map_err(py_err)
}

/// PGMORL/PEDA sparsity of the non-dominated points (those not above `reference`
/// dropped first, where one is given).
#[pyfunction]
#[pyo3(signature = (points, reference=None))]
fn sparsity(
    points: PyReadonlyArray2<'_, f64>,
    reference: Option<PyReadonlyArray1<'_, f64>>,
) -> PyResult<f64> {
    let p = rows("points", &points)?;
    match &reference {
        Some(r) => diffmorl_metrics::sparsity_with_reference(&p, vector("reference", r)?),
        None => diffmorl_metrics::sparsity(&p),
    }
    .map_err(py_err)
}

/// Indices (ascending) of the strictly non-dominated rows; of equal rows the first.
#[pyfunction]
fn non_dominated<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let p = rows("points", &points)?;
    let idx = diffmorl_metrics::try_non_dominated(&p).map_err(py_err)?;
    Ok(PyArray1::from_vec(
        py,
        idx.into_iter().map(|i| i as i64).collect(),
    ))
}

/// Return Mismatch per evaluated preference: the L1 distance between each evaluated
/// return and the return of the reference trajectory whose preference is L1-nearest (ties
/// to the larger ωᵀR).
#[pyfunction]
fn return_mismatch<'py>(
    py: Python<'py>,
    preferences: PyReadonlyArray2<'_, f64>,
    returns: PyReadonlyArray2<'_, f64>,
    reference_preferences: PyReadonlyArray2<'_, f64>,
    reference_returns: PyReadonlyArray2<'_, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let rm = diffmorl_metrics::return_mismatch_per_preference(
        &rows("preferences", &preferences)?,
        &rows("returns", &returns)?,
        &rows("reference_preferences", &reference_preferences)?,
        &rows("reference_returns", &reference_returns)?,
    )
    .map_err(py_err)?;
    Ok(PyArray1::from_vec(py, rm))
}

/// Expected utility: the mean over `weights` (m, d) of the best point's `w · p`
/// (morl-baselines' `expected_utility` with `utility=np.dot`).
#[pyfunction]
fn expected_utility(
    points: PyReadonlyArray2<'_, f64>,
    weights: PyReadonlyArray2<'_, f64>,
) -> PyResult<f64> {
    diffmorl_metrics::expected_utility(&rows("points", &points)?, &rows("weights", &weights)?)
        .map_err(py_err)
}

/// Inverted generational distance: the mean over the reference front's points of the
/// Euclidean distance to the nearest of `points` (pymoo's IGD, as morl-baselines uses it).
#[pyfunction]
fn igd(
    points: PyReadonlyArray2<'_, f64>,
    reference_front: PyReadonlyArray2<'_, f64>,
) -> PyResult<f64> {
    diffmorl_metrics::igd(
        &rows("reference_front", &reference_front)?,
        &rows("points", &points)?,
    )
    .map_err(py_err)
}

/// Number of distinct strictly non-dominated points.
#[pyfunction]
fn cardinality(points: PyReadonlyArray2<'_, f64>) -> PyResult<usize> {
    diffmorl_metrics::cardinality(&rows("points", &points)?).map_err(py_err)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(hypervolume, m)?)?;
    m.add_function(wrap_pyfunction!(sparsity, m)?)?;
    m.add_function(wrap_pyfunction!(non_dominated, m)?)?;
    m.add_function(wrap_pyfunction!(return_mismatch, m)?)?;
    m.add_function(wrap_pyfunction!(expected_utility, m)?)?;
    m.add_function(wrap_pyfunction!(igd, m)?)?;
    m.add_function(wrap_pyfunction!(cardinality, m)?)?;
    Ok(())
}
