//! `diffmorl_agent`: trained diffmorl agents (DiffMORL and every baseline) for Python, the
//! part of the Python package that links libtorch (`diffmorl.load_agent` imports it, after
//! `torch` where that is installed, so the process has one libtorch).

use diffmorl_experiments::runs::{self, LoadedAgent, SamplingOverrides};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

pyo3::create_exception!(
    diffmorl_agent,
    AgentError,
    pyo3::exceptions::PyValueError,
    "An error of a diffmorl agent (bad run directory, shapes or call order), with the command line's message."
);

fn invalid(text: impl Into<String>) -> PyErr {
    AgentError::new_err(text.into())
}

/// Lets the agent cross `Python::detach`, which runs the closure on the calling thread: the
/// agent holds no Python object, so nothing is touched without the GIL that needs it.
struct OnThisThread<T>(T);
// SAFETY: `detach` runs its closure synchronously on the current thread; the value never
// moves to another thread.
unsafe impl<T> Send for OnThisThread<T> {}

/// A trained run opened for acting (see `diffmorl.load_agent`).
#[pyclass(unsendable, name = "Agent", module = "diffmorl_agent")]
struct PyAgent {
    loaded: LoadedAgent,
    obs_dim: usize,
    act_dim: usize,
    n_objectives: usize,
    /// Size of the batch started by the last `reset` (None before the first).
    batch: Option<usize>,
}

impl PyAgent {
    fn rows_for(
        &self,
        name: &str,
        active: &Option<Vec<usize>>,
        rows: usize,
    ) -> PyResult<Vec<usize>> {
        let n = self
            .batch
            .ok_or_else(|| invalid(format!("{name}: call reset(preferences, seed) first")))?;
        let active = match active {
            Some(a) => a.clone(),
            None => (0..n).collect(),
        };
        if active.len() != rows {
            return Err(invalid(format!(
                "{name}: has {rows} rows but active lists {} environments",
                active.len()
            )));
        }
        if let Some(w) = active.windows(2).find(|w| w[0] >= w[1]) {
            return Err(invalid(format!(
                "active: must be ascending without repeats, found {} before {}",
                w[0], w[1]
            )));
        }
        if let Some(&i) = active.iter().find(|&&i| i >= n) {
            return Err(invalid(format!(
                "active: index {i} is out of range for a batch of {n}"
            )));
        }
        Ok(active)
    }
}

fn matrix<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f64>, cols: usize) -> PyResult<&'a [f64]> {
    if a.shape()[1] != cols {
        return Err(invalid(format!(
            "{name}: has shape {:?}, expected (n, {cols})",
            a.shape()
        )));
    }
    a.as_slice()
        .map_err(|_| invalid(format!("{name}: expected a C-contiguous array")))
}

#[pymethods]
impl PyAgent {
    /// The task the agent was trained on.
    #[getter]
    fn env_id(&self) -> String {
        self.loaded.data.env_id.clone()
    }
    /// The method (`--algo` name).
    #[getter]
    fn algo(&self) -> String {
        self.loaded.algo.algo().to_string()
    }
    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Action length.
    #[getter]
    fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// Number of objectives.
    #[getter]
    fn n_objectives(&self) -> usize {
        self.n_objectives
    }
    /// The sampler settings in use (DiffMORL), as JSON.
    #[getter]
    fn sampling_json(&self) -> String {
        self.loaded.sampling.to_string()
    }

    /// Starts a batch of episodes: environment `i` is conditioned on `preferences[i]`
    /// (n, n_objectives); `seed` seeds the agent's randomness for the batch.
    #[pyo3(signature = (preferences, seed=0))]
    fn reset(
        &mut self,
        py: Python<'_>,
        preferences: PyReadonlyArray2<'_, f64>,
        seed: u64,
    ) -> PyResult<()> {
        let flat = matrix("preferences", &preferences, self.n_objectives)?;
        let prefs: Vec<Vec<f64>> = flat
            .chunks(self.n_objectives)
            .map(<[f64]>::to_vec)
            .collect();
        if prefs.is_empty() {
            return Err(invalid("preferences: is empty; expected at least one row"));
        }
        for (i, p) in prefs.iter().enumerate() {
            diffmorl_core::validate_preference(p, self.n_objectives)
                .map_err(|e| invalid(format!("preferences: row {i}: {e}")))?;
        }
        let n = prefs.len();
        let agent = OnThisThread(&mut self.loaded.agent);
        py.detach(move || {
            let agent = agent;
            agent.0.reset(&prefs, seed)
        })
        .map_err(|e| invalid(diffmorl_core::error_message(e.as_ref())))?;
        self.batch = Some(n);
        Ok(())
    }

    /// Actions (k, act_dim) for the environments `active` (ascending indices into the
    /// batch; default all) whose observations are `observations` (k, obs_dim).
    #[pyo3(signature = (observations, active=None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        observations: PyReadonlyArray2<'py, f64>,
        active: Option<Vec<usize>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let obs = matrix("observations", &observations, self.obs_dim)?;
        let active = self.rows_for("observations", &active, obs.len() / self.obs_dim)?;
        let agent = OnThisThread(&mut self.loaded.agent);
        let actions = py
            .detach(move || {
                let agent = agent;
                agent.0.act(&active, obs)
            })
            .map_err(|e| invalid(diffmorl_core::error_message(e.as_ref())))?;
        PyArray1::from_vec(py, actions).reshape([obs.len() / self.obs_dim, self.act_dim])
    }

    /// Vector rewards (k, n_objectives) that the last actions of `active` earned, for agents
    /// that track returns-to-go (MODT(P), MORvS(P)); the others ignore it.
    #[pyo3(signature = (rewards, active=None))]
    fn observe(
        &mut self,
        rewards: PyReadonlyArray2<'_, f64>,
        active: Option<Vec<usize>>,
    ) -> PyResult<()> {
        let r = matrix("rewards", &rewards, self.n_objectives)?;
        let active = self.rows_for("rewards", &active, r.len() / self.n_objectives)?;
        self.loaded.agent.observe(&active, r);
        Ok(())
    }

    fn __repr__(&self) -> String {
        format!(
            "Agent(algo='{}', env_id='{}')",
            self.loaded.algo.algo(),
            self.loaded.data.env_id
        )
    }
}

/// Opens the run directory (or checkpoint) `run_dir` of any trained method.
#[pyfunction]
#[pyo3(signature = (run_dir, device="cpu", sampler=None, steps=None, guidance=None, temperature=None, threads=None, support=None, return_target=None))]
#[allow(clippy::too_many_arguments)]
fn load(
    py: Python<'_>,
    run_dir: std::path::PathBuf,
    device: &str,
    sampler: Option<String>,
    steps: Option<usize>,
    guidance: Option<f64>,
    temperature: Option<f64>,
    threads: Option<i32>,
    support: Option<String>,
    return_target: Option<String>,
) -> PyResult<PyAgent> {
    if let Some(t) = threads {
        if t < 1 {
            return Err(invalid(format!("threads {t}: expected at least 1")));
        }
        tch::set_num_threads(t);
    }
    let device = diffmorl_planner::parse_device(device)
        .map_err(|e| invalid(diffmorl_core::error_message(&e)))?;
    let sampling = SamplingOverrides {
        sampler,
        steps,
        guidance,
        temperature,
        ..Default::default()
    }
    .with_conditioning(return_target.as_deref(), support.as_deref())
    .map_err(|e| invalid(diffmorl_core::error_message(&e)))?;
    let loaded = py
        .detach(|| runs::load_agent(&run_dir, device, &sampling).map(OnThisThread))
        .map_err(|e| invalid(diffmorl_core::error_message(&e)))?
        .0;
    let env = diffmorl_envs::make_env(&loaded.data.env_id)
        .map_err(|e| invalid(diffmorl_core::error_message(&e)))?;
    let spec = env.spec();
    Ok(PyAgent {
        obs_dim: spec.obs_dim,
        act_dim: spec.act_dim,
        n_objectives: spec.n_objectives,
        loaded,
        batch: None,
    })
}

#[pymodule]
fn diffmorl_agent(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("AgentError", m.py().get_type::<AgentError>())?;
    m.add_class::<PyAgent>()?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add(
        "__doc__",
        "Trained diffmorl agents; use diffmorl.load_agent rather than this module directly.",
    )?;
    Ok(())
}
