//! The metrics of `diffmorl_metrics` on numpy arrays (one row per point, maximisation).

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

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

/// Maximum utility loss: the largest, over `weights` (m, d), of the best `w · r` of
/// `reference_set` minus the best `w · p` of `front` (morl-baselines'
/// `maximum_utility_loss` with `utility=np.dot`).
#[pyfunction]
fn maximum_utility_loss(
    front: PyReadonlyArray2<'_, f64>,
    reference_set: PyReadonlyArray2<'_, f64>,
    weights: PyReadonlyArray2<'_, f64>,
) -> PyResult<f64> {
    diffmorl_metrics::maximum_utility_loss(
        &rows("front", &front)?,
        &rows("reference_set", &reference_set)?,
        &rows("weights", &weights)?,
    )
    .map_err(py_err)
}

/// U(ω) = ω·(G − z) / max_p ω·(p − z) per preference (rows of `points` and `preferences`
/// in parallel; `front` the p, `reference_point` z), `None` where undefined.
fn utility_values(
    points: &PyReadonlyArray2<'_, f64>,
    preferences: &PyReadonlyArray2<'_, f64>,
    front: &PyReadonlyArray2<'_, f64>,
    reference_point: &PyReadonlyArray1<'_, f64>,
) -> PyResult<Vec<Option<f64>>> {
    diffmorl_metrics::utility_per_preference(
        &rows("preferences", preferences)?,
        &rows("points", points)?,
        &rows("front", front)?,
        vector("reference_point", reference_point)?,
    )
    .map_err(py_err)
}

/// The utility of every preference against the front, NaN where undefined.
#[pyfunction]
fn utility<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    preferences: PyReadonlyArray2<'_, f64>,
    front: PyReadonlyArray2<'_, f64>,
    reference_point: PyReadonlyArray1<'_, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let u = utility_values(&points, &preferences, &front, &reference_point)?;
    Ok(PyArray1::from_vec(
        py,
        u.into_iter().map(|u| u.unwrap_or(f64::NAN)).collect(),
    ))
}

/// The summary of the utilities as a dict: `mean`, `p10`, `min`, `share_below_0_9`,
/// `share_below_0_5` over the preferences where U is defined (NaN if it is nowhere), and
/// the counts `defined` and `undefined`.
#[pyfunction]
fn utility_summary<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    preferences: PyReadonlyArray2<'_, f64>,
    front: PyReadonlyArray2<'_, f64>,
    reference_point: PyReadonlyArray1<'_, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let u = utility_values(&points, &preferences, &front, &reference_point)?;
    let out = PyDict::new(py);
    let s = diffmorl_metrics::utility_summary(&u);
    let stat = |f: fn(&diffmorl_metrics::UtilitySummary) -> f64| s.as_ref().map_or(f64::NAN, f);
    out.set_item("mean", stat(|s| s.mean))?;
    out.set_item("p10", stat(|s| s.p10))?;
    out.set_item("min", stat(|s| s.min))?;
    out.set_item("share_below_0_9", stat(|s| s.share_below_0_9))?;
    out.set_item("share_below_0_5", stat(|s| s.share_below_0_5))?;
    let defined = s.map_or(0, |s| s.defined);
    out.set_item("defined", defined)?;
    out.set_item("undefined", u.len() - defined)?;
    Ok(out)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(hypervolume, m)?)?;
    m.add_function(wrap_pyfunction!(sparsity, m)?)?;
    m.add_function(wrap_pyfunction!(non_dominated, m)?)?;
    m.add_function(wrap_pyfunction!(return_mismatch, m)?)?;
    m.add_function(wrap_pyfunction!(expected_utility, m)?)?;
    m.add_function(wrap_pyfunction!(igd, m)?)?;
    m.add_function(wrap_pyfunction!(cardinality, m)?)?;
    m.add_function(wrap_pyfunction!(maximum_utility_loss, m)?)?;
    m.add_function(wrap_pyfunction!(utility, m)?)?;
    m.add_function(wrap_pyfunction!(utility_summary, m)?)?;
    Ok(())
}
