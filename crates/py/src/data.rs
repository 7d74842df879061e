//! Datasets: load and save (D4MORL pickles and the native safetensors format), the
//! trajectory-dict and flat views, incomplete variants, D4MORL generation and summaries.

use std::path::{Path, PathBuf};

use diffmorl_collect::pgmorl::{
    generate as generate_d4morl, GenerateConfig, PgmorlPolicies, Quality,
};
use diffmorl_core::{LackingRegion, OverwritePolicy, SamplerKind};
use diffmorl_data::{d4morl, Dataset};
use numpy::ndarray::{ArrayView1, ArrayView2};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::{arrays, invalid, py_err, value};

/// A multi-objective offline dataset (one preference per trajectory).
///
/// Read-only: the flat arrays (`observations`, `actions`, …) are views of the dataset's
/// own memory (memory-mapped for native files), valid while any of them is alive.
#[pyclass(frozen, name = "Dataset", module = "diffmorl")]
pub struct PyDataset {
    pub(crate) inner: Dataset,
}

impl PyDataset {
    fn meta(&self) -> &diffmorl_data::DatasetMeta {
        self.inner.meta()
    }
}

/// A read-only numpy view of `data` (`rows × cols`, row-major) owned by `owner`.
fn view2<'py, T: numpy::Element>(
    owner: &Bound<'py, PyDataset>,
    data: &[T],
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    let rows = data.len().checked_div(cols).unwrap_or(0);
    let view = ArrayView2::from_shape((rows, cols), data).map_err(|e| invalid(e.to_string()))?;
    // SAFETY: the dataset is frozen (never mutated) and `owner` keeps it alive for as long
    // as the array exists.
    let a = unsafe { PyArray2::borrow_from_array(&view, owner.clone().into_any()) };
    a.call_method1("setflags", (false,))?;
    Ok(a)
}

fn view1<'py, T: numpy::Element>(
    owner: &Bound<'py, PyDataset>,
    data: &[T],
) -> PyResult<Bound<'py, PyArray1<T>>> {
    let view = ArrayView1::from(data);
    // SAFETY: as in `view2`.
    let a = unsafe { PyArray1::borrow_from_array(&view, owner.clone().into_any()) };
    a.call_method1("setflags", (false,))?;
    Ok(a)
}

#[pymethods]
impl PyDataset {
    /// Number of trajectories.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        let m = self.meta();
        format!(
            "Dataset(env_id={}, trajectories={}, steps={}, obs_dim={}, act_dim={}, n_objectives={})",
            m.env_id
                .as_deref()
                .map_or("None".to_string(), |s| format!("'{s}'")),
            self.inner.len(),
            self.inner.n_steps(),
            m.obs_dim,
            m.act_dim,
            m.n_objectives
        )
    }

    /// The task id the dataset records (None for D4MORL pickles, which have no place for it).
    #[getter]
    fn env_id(&self) -> Option<String> {
        self.meta().env_id.clone()
    }

    /// State dimension.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.meta().obs_dim
    }

    /// Action dimension.
    #[getter]
    fn act_dim(&self) -> usize {
        self.meta().act_dim
    }

    /// Number of objectives.
    #[getter]
    fn n_objectives(&self) -> usize {
        self.meta().n_objectives
    }

    /// Objective names (empty where the file records none).
    #[getter]
    fn objective_names(&self) -> Vec<String> {
        self.meta().objective_names.clone()
    }

    /// Total number of steps.
    #[getter]
    fn n_steps(&self) -> usize {
        self.inner.n_steps()
    }

    /// The lacking region recorded with the data: a list of (centre, L1 radius).
    #[getter]
    fn lacking_region(&self) -> Vec<(Vec<f64>, f64)> {
        self.meta()
            .lacking
            .balls
            .iter()
            .map(|b| (b.center.clone(), b.radius))
            .collect()
    }

    /// (n_steps, obs_dim) float32, all trajectories one after another (see `offsets`).
    #[getter]
    fn observations<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let me = slf.get();
        view2(slf, me.inner.observations(), me.meta().obs_dim)
    }

    /// (n_steps, obs_dim) float32: the state after each step.
    #[getter]
    fn next_observations<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let me = slf.get();
        view2(slf, me.inner.next_observations(), me.meta().obs_dim)
    }

    /// (n_steps, act_dim) float32.
    #[getter]
    fn actions<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let me = slf.get();
        view2(slf, me.inner.actions(), me.meta().act_dim)
    }

    /// (n_steps, n_objectives) float64: the unweighted vector rewards.
    #[getter]
    fn raw_rewards<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let me = slf.get();
        view2(slf, me.inner.raw_rewards(), me.meta().n_objectives)
    }

    /// (n_steps,) bool: True on each trajectory's last step.
    #[getter]
    fn terminals<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArray1<bool>>> {
        view1(slf, slf.get().inner.terminals())
    }

    /// (n_trajectories, n_objectives) float64: each trajectory's preference ω.
    #[getter]
    fn preferences<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let me = slf.get();
        view2(slf, me.inner.preferences(), me.meta().n_objectives)
    }

    /// (n_trajectories + 1,) int64: trajectory `i` is rows `offsets[i]:offsets[i+1]` of
    /// the flat arrays.
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_vec(py, self.inner.offsets().iter().map(|&o| o as i64).collect())
    }

    /// (n_trajectories, n_objectives) float64: each trajectory's return (sum of raw rewards).
    fn returns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        arrays::from_rows(py, &self.inner.returns(), self.meta().n_objectives)
    }

    /// Trajectory `i` as a D4MORL dict (`observations`, `next_observations`, `actions`,
    /// `preference`, `terminals`, `raw_rewards`; float64 arrays as in a D4MORL pickle).
    fn trajectory<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.len() as isize;
        let k = if i < 0 { i + n } else { i };
        if k < 0 || k >= n {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "trajectory {i} out of range: the dataset has {n}"
            )));
        }
        value::to_python(
            py,
            d4morl::trajectory_value(self.meta(), self.inner.trajectory(k as usize)),
        )
    }

    /// Every trajectory as a D4MORL dict: the list `pickle.load` gives for the D4MORL
    /// pickle of this dataset.
    fn trajectories<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for t in self.inner.iter() {
            out.append(value::to_python(
                py,
                d4morl::trajectory_value(self.meta(), t),
            )?)?;
        }
        Ok(out)
    }
}

fn policy(overwrite: bool) -> OverwritePolicy {
    if overwrite {
        OverwritePolicy::Replace
    } else {
        OverwritePolicy::Refuse
    }
}

/// Loads a `.pkl` (D4MORL) or `.safetensors` (native) dataset.
#[pyfunction]
fn load_dataset(py: Python<'_>, path: PathBuf) -> PyResult<PyDataset> {
    let inner = py.detach(|| diffmorl_data::load(&path)).map_err(py_err)?;
    Ok(PyDataset { inner })
}

/// A dataset from a list of D4MORL trajectory dicts, checked as a D4MORL pickle is.
#[pyfunction]
#[pyo3(signature = (trajectories, env_id=None))]
fn dataset_from_trajectories(
    trajectories: &Bound<'_, PyAny>,
    env_id: Option<String>,
) -> PyResult<PyDataset> {
    let what = Path::new("trajectories");
    let v = value::to_value(trajectories, "trajectories")?;
    let mut inner = d4morl::from_value(what, v).map_err(py_err)?;
    if let Some(id) = env_id {
        let env = diffmorl_envs::make_env(&id).map_err(py_err)?;
        inner
            .meta()
            .check_fits(env.spec())
            .map_err(|m| invalid(format!("trajectories: labelled {id}, but {m}")))?;
        let meta = inner.meta_mut();
        meta.objective_names = env.spec().objective_names.clone();
        meta.env_id = Some(id);
    }
    Ok(PyDataset { inner })
}

/// Saves a dataset atomically; the extension picks the format. Refuses to replace an
/// existing file unless `overwrite`.
#[pyfunction]
#[pyo3(signature = (dataset, path, overwrite=false))]
fn save_dataset(
    py: Python<'_>,
    dataset: &Bound<'_, PyDataset>,
    path: PathBuf,
    overwrite: bool,
) -> PyResult<()> {
    let d = &dataset.get().inner;
    py.detach(|| diffmorl_data::save(d, &path, policy(overwrite)))
        .map_err(py_err)
}

/// The dataset without the trajectories whose preference lies in any of the L1 balls
/// (`centres[i]`, `radii[i]`); the region is recorded in the result.
#[pyfunction]
fn make_incomplete(
    dataset: &Bound<'_, PyDataset>,
    centres: Vec<Vec<f64>>,
    radii: Vec<f64>,
) -> PyResult<PyDataset> {
    let d = &dataset.get().inner;
    let region = LackingRegion::new(centres, radii, d.meta().n_objectives).map_err(py_err)?;
    let inner = diffmorl_data::make_incomplete(d, &region).map_err(py_err)?;
    Ok(PyDataset { inner })
}

/// A D4MORL-style dataset generated with the PGMORL behaviour policies (see
/// `diffmorl dataset generate`).
#[pyfunction]
#[pyo3(signature = (env_id, quality="expert", preferences="uniform", trajectories=1000, seed=0, policies=None))]
fn generate(
    py: Python<'_>,
    env_id: String,
    quality: &str,
    preferences: &str,
    trajectories: usize,
    seed: u64,
    policies: Option<PathBuf>,
) -> PyResult<PyDataset> {
    let quality: Quality = quality.parse().map_err(invalid)?;
    let kind: SamplerKind = preferences.parse().map_err(invalid)?;
    diffmorl_envs::make_env(&env_id).map_err(py_err)?;
    let file = match policies {
        Some(p) => p,
        None => diffmorl_collect::pgmorl::policy_file_from_env(&env_id).ok_or_else(|| {
            invalid(format!(
                "no PGMORL policies for {env_id}: pass policies=PATH or set DIFFMORL_PGMORL \
                 to the folder of D4MORL's behaviour policies"
            ))
        })?,
    };
    let cfg = GenerateConfig {
        env_id,
        quality,
        preferences: kind,
        n_trajectories: trajectories,
        seed,
    };
    let inner = py
        .detach(|| {
            let policies = PgmorlPolicies::load(&file)?;
            generate_d4morl(&cfg, &policies, &|_| {})
        })
        .map_err(py_err)?;
    Ok(PyDataset { inner })
}

/// The summary of `diffmorl dataset stats --json`, as a JSON string; `reference` is the
/// HV reference point (default: the task's, or the origin for an unlabelled dataset).
#[pyfunction]
#[pyo3(signature = (dataset, reference=None))]
fn stats_json(dataset: &Bound<'_, PyDataset>, reference: Option<Vec<f64>>) -> PyResult<String> {
    let d = &dataset.get().inner;
    let n_obj = d.meta().n_objectives;
    let reference = reference.unwrap_or_else(|| diffmorl_data::stats::default_reference(d));
    if reference.len() != n_obj {
        return Err(invalid(format!(
            "reference has {} values but the dataset has {n_obj} objectives",
            reference.len()
        )));
    }
    let s = diffmorl_data::stats::dataset_stats(d, &reference).map_err(py_err)?;
    serde_json::to_string(&s).map_err(|e| invalid(e.to_string()))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDataset>()?;
    m.add_function(wrap_pyfunction!(load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_from_trajectories, m)?)?;
    m.add_function(wrap_pyfunction!(save_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(make_incomplete, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(stats_json, m)?)?;
    Ok(())
}
