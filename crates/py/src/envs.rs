//! Batched multi-objective environments with the Gymnasium vector-env conventions,
//! stepped on Rust threads with the GIL released.

use diffmorl_core::{PreferenceGrid, SeedStream};
use diffmorl_envs::{make_env, VecEnv};
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyAny;
use std::sync::Mutex;

use crate::arrays::matrix;
use crate::{invalid, py_err};

/// `num_envs` copies of one task (see `diffmorl.envs.make`).
#[pyclass(name = "VectorEnv", module = "diffmorl")]
pub struct PyVectorEnv {
    /// In a mutex only to make the class `Sync`; `&mut self` methods reach it without locking.
    inner: Mutex<VecEnv>,
    spec: diffmorl_envs::EnvSpec,
    /// Gymnasium's next-step autoreset: a copy that finished is reset by the next `step`.
    autoreset: bool,
    /// Copy `i` finished on the last step and is reset by the next one (autoreset only).
    pending_reset: Vec<bool>,
    /// Seed of copy `i`'s first episode, and how many episodes it has started since.
    base_seeds: Vec<u64>,
    episodes: Vec<u64>,
    /// The seed copy `i`'s current episode was reset with.
    current_seeds: Vec<u64>,
}

impl PyVectorEnv {
    fn n(&self) -> usize {
        self.base_seeds.len()
    }

    /// The batch, for reading.
    fn env(&self) -> std::sync::MutexGuard<'_, VecEnv> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The seed of copy `i`'s next episode when none is given: a stream of its base seed.
    fn next_seed(&mut self, i: usize) -> u64 {
        self.episodes[i] += 1;
        let seed = SeedStream::new(self.base_seeds[i], "vector-env-episode").seed(self.episodes[i]);
        self.current_seeds[i] = seed;
        seed
    }

    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let obs = self.env().observations().to_vec();
        matrix(py, obs, self.spec.obs_dim)
    }
}

#[pymethods]
impl PyVectorEnv {
    #[new]
    #[pyo3(signature = (id, num_envs=1, seed=0, autoreset_mode="next_step"))]
    fn new(id: &str, num_envs: usize, seed: u64, autoreset_mode: &str) -> PyResult<Self> {
        let autoreset = match autoreset_mode {
            "next_step" => true,
            "disabled" => false,
            other => {
                return Err(invalid(format!(
                    "autoreset_mode '{other}': expected 'next_step' or 'disabled'"
                )))
            }
        };
        // One copy of a task holds its state and, for MuJoCo, its model data: about
        // 0.2 MiB for MO-Ant, the largest (the peak resident memory of `diffmorl bench
        // env` with 10 and 2 000 copies), so 1 MiB a copy bounds num_envs safely.
        diffmorl_core::memory::check_fits(
            || format!("num_envs = {num_envs} copies of {id}"),
            num_envs as u128,
            1 << 20,
        )
        .map_err(py_err)?;
        if num_envs == 0 {
            return Err(invalid("num_envs is 0; expected at least 1"));
        }
        let inner = VecEnv::new(id, num_envs).map_err(py_err)?;
        Ok(Self {
            spec: inner.spec().clone(),
            inner: Mutex::new(inner),
            autoreset,
            pending_reset: vec![false; num_envs],
            base_seeds: (0..num_envs as u64).map(|i| seed.wrapping_add(i)).collect(),
            episodes: vec![0; num_envs],
            current_seeds: vec![0; num_envs],
        })
    }

    /// The task id.
    #[getter]
    fn id(&self) -> String {
        self.spec.id.clone()
    }
    /// Number of copies.
    #[getter]
    fn num_envs(&self) -> usize {
        self.n()
    }
    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim
    }
    /// Action length.
    #[getter]
    fn act_dim(&self) -> usize {
        self.spec.act_dim
    }
    /// Number of objectives.
    #[getter]
    fn n_objectives(&self) -> usize {
        self.spec.n_objectives
    }
    /// Lower action bounds (actions are clipped to them).
    #[getter]
    fn action_low(&self) -> Vec<f64> {
        self.spec.action_low.clone()
    }
    /// Upper action bounds.
    #[getter]
    fn action_high(&self) -> Vec<f64> {
        self.spec.action_high.clone()
    }
    /// One name per objective.
    #[getter]
    fn objective_names(&self) -> Vec<String> {
        self.spec.objective_names.clone()
    }
    /// Episodes are truncated after this many steps.
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.spec.max_episode_steps
    }
    /// The task's hypervolume reference point.
    #[getter]
    fn hv_reference(&self) -> Vec<f64> {
        self.spec.hv_reference.clone()
    }
    /// Whether finished copies are reset by the next step (Gymnasium's next-step mode).
    #[getter]
    fn autoreset(&self) -> bool {
        self.autoreset
    }

    /// Starts new episodes and returns the first observations (num_envs, obs_dim).
    ///
    /// `seed`: an int `s` seeds copy `i` with `s + i` (Gymnasium's convention), a list
    /// gives one seed per copy, None continues each copy's own seed stream. `mask`
    /// (num_envs bools) resets only those copies.
    #[pyo3(signature = (seed=None, mask=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.n();
        let mask = mask.unwrap_or_else(|| vec![true; n]);
        if mask.len() != n {
            return Err(invalid(format!(
                "mask has {} entries, expected num_envs = {n}",
                mask.len()
            )));
        }
        let given: Option<Vec<u64>> = match seed {
            None => None,
            Some(s) if s.is_none() => None,
            Some(s) => Some(if let Ok(one) = s.extract::<u64>() {
                (0..n as u64).map(|i| one.wrapping_add(i)).collect()
            } else if let Ok(list) = s.extract::<Vec<u64>>() {
                if list.len() != n {
                    return Err(invalid(format!(
                        "seed has {} entries, expected num_envs = {n}",
                        list.len()
                    )));
                }
                list
            } else {
                return Err(invalid(
                    "seed: expected None, a non-negative int or a list of num_envs of them",
                ));
            }),
        };
        let mut seeds = vec![0u64; n];
        for i in (0..n).filter(|&i| mask[i]) {
            seeds[i] = match &given {
                Some(g) => {
                    self.base_seeds[i] = g[i];
                    self.episodes[i] = 0;
                    self.current_seeds[i] = g[i];
                    g[i]
                }
                None => self.next_seed(i),
            };
            self.pending_reset[i] = false;
        }
        let inner = self.inner.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| {
            inner.reset_masked(&seeds, &mask);
        });
        self.observations(py)
    }

    /// Steps every copy with its row of `actions` (num_envs, act_dim), clipped to the
    /// bounds. Returns (observations, vector rewards (num_envs, n_objectives),
    /// terminated, truncated). With autoreset, a copy that finished on the previous step
    /// is reset instead (its action ignored, reward 0, both flags False).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let (n, ad) = (self.n(), self.spec.act_dim);
        if actions.shape() != [n, ad] {
            return Err(invalid(format!(
                "actions: has shape {:?}, expected (num_envs, act_dim) = ({n}, {ad})",
                actions.shape()
            )));
        }
        let a = actions
            .as_slice()
            .map_err(|_| invalid("actions: expected a C-contiguous array"))?;
        finite_actions(a, ad)?;
        let pending = std::mem::replace(&mut self.pending_reset, vec![false; n]);
        let mut seeds = vec![0u64; n];
        for i in (0..n).filter(|&i| pending[i]) {
            seeds[i] = self.next_seed(i);
        }
        let inner = self.inner.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| {
            // Finished copies are skipped by the step, then reset.
            inner.step(a);
            if pending.iter().any(|&p| p) {
                inner.reset_masked(&seeds, &pending);
            }
        });
        if self.autoreset {
            let done = inner.done();
            for i in 0..n {
                self.pending_reset[i] = done[i] && !pending[i];
            }
        }
        let no = self.spec.n_objectives;
        Ok((
            matrix(py, inner.observations().to_vec(), self.spec.obs_dim)?,
            matrix(py, inner.last_rewards().to_vec(), no)?,
            PyArray1::from_slice(py, inner.terminated()),
            PyArray1::from_slice(py, inner.truncated()),
        ))
    }

    /// (num_envs, n_objectives): each copy's undiscounted return since its last reset.
    #[getter]
    fn returns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let returns = self.env().returns().to_vec();
        matrix(py, returns, self.spec.n_objectives)
    }

    /// (num_envs,): the seed each copy's current episode was reset with (what
    /// `single_env_rollout` needs to replay it).
    #[getter]
    fn episode_seeds(&self) -> Vec<u64> {
        self.current_seeds.clone()
    }

    /// (num_envs,): steps since each copy's last reset.
    #[getter]
    fn lengths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let lengths = self.env().lengths().iter().map(|&l| l as i64).collect();
        PyArray1::from_vec(py, lengths)
    }

    fn __repr__(&self) -> String {
        format!(
            "VectorEnv(id='{}', num_envs={}, autoreset_mode='{}')",
            self.spec.id,
            self.n(),
            if self.autoreset {
                "next_step"
            } else {
                "disabled"
            }
        )
    }
}

/// One episode of one copy of `id` stepped with `actions` (T, act_dim) through the plain
/// single-environment interface (no batching, no threads): the reference the tests
/// compare `VectorEnv` with. Returns (observations (T+1, obs_dim), rewards (T, n_obj),
/// terminated (T,), truncated (T,)); stops early where the episode ends.
/// Refuses NaN or infinite actions (rows of `act_dim`), which would step the physics into
/// NaN states without a word.
fn finite_actions(a: &[f64], act_dim: usize) -> PyResult<()> {
    match a.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(invalid(format!(
            "actions: row {}, column {} is {}; expected finite numbers",
            k / act_dim.max(1),
            k % act_dim.max(1),
            a[k]
        ))),
        None => Ok(()),
    }
}

#[pyfunction]
#[allow(clippy::type_complexity)]
fn single_env_rollout<'py>(
    py: Python<'py>,
    id: &str,
    seed: u64,
    actions: PyReadonlyArray2<'py, f64>,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
)> {
    let mut env = make_env(id).map_err(py_err)?;
    let spec = env.spec().clone();
    if actions.shape()[1] != spec.act_dim {
        return Err(invalid(format!(
            "actions: has shape {:?}, expected (T, act_dim = {})",
            actions.shape(),
            spec.act_dim
        )));
    }
    let a = actions
        .as_slice()
        .map_err(|_| invalid("actions: expected a C-contiguous array"))?;
    finite_actions(a, spec.act_dim)?;
    let (mut obs, mut rew, mut term, mut trunc) = (env.reset(seed), vec![], vec![], vec![]);
    for row in a.chunks(spec.act_dim) {
        let s = env.step(row);
        obs.extend(s.obs);
        rew.extend(s.reward);
        term.push(s.terminated);
        trunc.push(s.truncated);
        if s.terminated || s.truncated {
            break;
        }
    }
    Ok((
        matrix(py, obs, spec.obs_dim)?,
        matrix(py, rew, spec.n_objectives)?,
        PyArray1::from_vec(py, term),
        PyArray1::from_vec(py, trunc),
    ))
}

/// The registered environment ids.
#[pyfunction]
fn env_ids() -> Vec<String> {
    diffmorl_envs::env_ids()
        .into_iter()
        .map(String::from)
        .collect()
}

/// The evaluation's preference grid: `count` points of the simplex (default: 501 for two
/// objectives, 325 for three, as `diffmorl eval`).
#[pyfunction]
#[pyo3(signature = (n_objectives, count=None))]
fn preference_grid<'py>(
    py: Python<'py>,
    n_objectives: usize,
    count: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let grid = match count {
        Some(c) => PreferenceGrid::with_count(n_objectives, c).map_err(py_err)?,
        None => {
            if n_objectives < 2 {
                return Err(invalid(format!(
                    "n_objectives {n_objectives}: expected at least 2"
                )));
            }
            PreferenceGrid::default_for(n_objectives)
        }
    };
    crate::arrays::from_rows(py, grid.points(), n_objectives)
}

/// The seeds `diffmorl eval --seed seed` uses for `n` preferences in episode `episode`:
/// (one environment seed per preference, the agent's seed).
#[pyfunction]
#[pyo3(signature = (seed, n, episode=0))]
fn evaluation_seeds(seed: u64, n: usize, episode: usize) -> PyResult<(Vec<u64>, u64)> {
    diffmorl_core::memory::check_fits(|| format!("evaluation_seeds: n = {n} seeds"), n as u128, 8)
        .map_err(py_err)?;
    Ok(diffmorl_eval::episode_seeds(seed, n, episode))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVectorEnv>()?;
    m.add_function(wrap_pyfunction!(single_env_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(env_ids, m)?)?;
    m.add_function(wrap_pyfunction!(preference_grid, m)?)?;
    m.add_function(wrap_pyfunction!(evaluation_seeds, m)?)?;
    Ok(())
}
