//! MO-LQR: multi-objective linear-quadratic regulator with an exactly known Pareto front.
//!
//! # Task
//! State `x ∈ Rⁿ`, action `u ∈ Rⁿ`, `n` = number of objectives, dynamics `x' = x + u`.
//! Reward of objective `i` on the step from `x_t` with action `u_t`:
//! `r_i = −x_tᵀ Q_i x_t − u_tᵀ R_i u_t` with
//! `Q_i = diag(0.1, …, 0.9 at i, …, 0.1)` and `R_i = diag(0.9, …, 0.1 at i, …, 0.9)`.
//! The state cost uses the state *before* the step (`x_0` is always paid); this is the
//! convention under which the 2-objective front spans −272.17 … −134.50 (checked against the Riccati solve in the tests).
//! `x_0 = x0_scale · 1` (default 10) plus optional Gaussian reset noise (default std 0),
//! horizon 50, no terminal states (episodes end by truncation).
//!
//! **Observation** = `x` (optionally followed by `t / horizon`, see
//! [`MoLqrConfig::time_feature`]). The exact optimal policy is time varying, but with a
//! horizon of 50 its gains equal the stationary gain to many digits except in the last
//! few steps, so `x` alone is enough for a planner to get within a tiny fraction of the
//! optimum, and keeping the observation equal to the state keeps `s_t` inpainting exact.
//!
//! **Action bounds** `±B` per dimension with `B = 2 · max(1, x0_scale + 4 · reset_noise_std)`
//! (default ±20). Under the optimal policy `u_t = −K_t x_t` with `0 ≤ K_t ≺ I`, so
//! `|u_t| ≤ |x_t| ≤ |x_0|`: the bound is twice the largest optimal action and never binds,
//! yet stays finite and tight enough that a planner scaling actions to [−1, 1] keeps
//! resolution. Override with [`MoLqrConfig::action_bound`].
//!
//! **Hypervolume reference**: 1.3 × the worst coordinate of the optimal front (the
//! expected optimal returns at the corner preferences), rounded to two significant
//! digits: `[−350, −350]` for 2 objectives (worst front coordinate −272.17) and
//! `[−400, −400, −400]` for 3 objectives (worst −307.59). Returns are negative, so the
//! metrics' default reference 0 would drop every point; the 30 % margin keeps noisy
//! behaviour data and imperfect planners inside the box while the front still decides the
//! volume.
//!
//! # Exact solution
//! For a preference ω the scalarised problem has `Q(ω) = Σ ωᵢ Qᵢ`, `R(ω) = Σ ωᵢ Rᵢ`
//! (both positive definite on the simplex), solved by the finite-horizon backward Riccati
//! recursion in [`LqrSolution`]; [`optimal_front`] maps a preference grid to the optimal
//! vector returns and [`stationary_solution`] gives the infinite-horizon gain.
//!
//! The task is here; the exact solution and the optimal (behaviour) policy are in
//! `solution.rs`, re-exported here.

mod solution;
#[cfg(test)]
mod tests;

pub use solution::*;

use diffmorl_core::seed::Rng;
use rand::SeedableRng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::linalg;
use crate::{EnvEntry, EnvError, EnvSpec, MoEnv, Step, StepStatus};

/// Registry id of the 2-objective task.
pub const ID_2OBJ: &str = "MO-LQR-2obj";
/// Registry id of the 3-objective task.
pub const ID_3OBJ: &str = "MO-LQR-3obj";

/// Diagonal weight of objective `i`'s own coordinate in `Q_i` (and of the others in `R_i`).
const HIGH: f64 = 0.9;
/// Diagonal weight of the other coordinates in `Q_i` (and of its own in `R_i`).
const LOW: f64 = 0.1;

/// Configuration of [`MoLqr`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoLqrConfig {
    /// Number of objectives = state and action dimension (≥ 2).
    pub n_objectives: usize,
    /// Episode length (truncation), default 50.
    pub horizon: usize,
    /// Initial state `x0 = x0_scale · 1`, default 10.
    pub x0_scale: f64,
    /// Discount of the objective the exact solution optimises, default 1. The environment
    /// always emits raw per-step rewards; γ only changes [`LqrSolution`] and the
    /// behaviour policy.
    pub gamma: f64,
    /// Standard deviation of Gaussian noise added to every coordinate of `x0` at reset,
    /// default 0 (a deterministic start).
    pub reset_noise_std: f64,
    /// Per-dimension action bound `B` (actions in `[−B, B]`); `None` picks the default
    /// documented in the module docs.
    pub action_bound: Option<f64>,
    /// Append `t / horizon` to the observation (default false: observation = `x`).
    pub time_feature: bool,
}

impl Default for MoLqrConfig {
    fn default() -> Self {
        Self {
            n_objectives: 2,
            horizon: 50,
            x0_scale: 10.0,
            gamma: 1.0,
            reset_noise_std: 0.0,
            action_bound: None,
            time_feature: false,
        }
    }
}

impl MoLqrConfig {
    /// The defaults with `n` objectives (`MO-LQR-2obj` for 2, `MO-LQR-3obj` for 3).
    pub fn with_objectives(n: usize) -> Self {
        Self {
            n_objectives: n,
            ..Self::default()
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |m: String| Err(EnvError::InvalidConfig(m));
        if self.n_objectives < 2 {
            return bad(format!(
                "MO-LQR needs at least 2 objectives, got {}",
                self.n_objectives
            ));
        }
        if self.horizon == 0 {
            return bad("MO-LQR horizon must be positive".into());
        }
        if !self.x0_scale.is_finite() {
            return bad(format!("MO-LQR x0_scale {} is not finite", self.x0_scale));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return bad(format!("MO-LQR gamma {} is not in (0, 1]", self.gamma));
        }
        if !(self.reset_noise_std >= 0.0 && self.reset_noise_std.is_finite()) {
            return bad(format!(
                "MO-LQR reset_noise_std {} must be finite and ≥ 0",
                self.reset_noise_std
            ));
        }
        if let Some(b) = self.action_bound {
            if !(b > 0.0 && b.is_finite()) {
                return bad(format!("MO-LQR action_bound {b} must be finite and > 0"));
            }
        }
        Ok(())
    }

    /// The action bound in use: [`MoLqrConfig::action_bound`] or the default
    /// `2 · max(1, |x0_scale| + 4 · reset_noise_std)`.
    pub fn effective_action_bound(&self) -> f64 {
        self.action_bound
            .unwrap_or_else(|| 2.0 * (self.x0_scale.abs() + 4.0 * self.reset_noise_std).max(1.0))
    }

    /// The mean initial state `x0_scale · 1`.
    pub fn x0_mean(&self) -> Vec<f64> {
        vec![self.x0_scale; self.n_objectives]
    }

    /// The environment id: the registry id when the config equals a registered default,
    /// otherwise `MO-LQR-{n}obj-custom` (so a custom task is never mistaken for a
    /// registered one by [`crate::make_env`]).
    pub fn id(&self) -> String {
        if *self == Self::with_objectives(self.n_objectives)
            && (self.n_objectives == 2 || self.n_objectives == 3)
        {
            format!("MO-LQR-{}obj", self.n_objectives)
        } else {
            format!("MO-LQR-{}obj-custom", self.n_objectives)
        }
    }

    /// The hypervolume reference point (see the module docs): 1.3 × the worst coordinate
    /// of the expected optimal returns at the corner preferences, to two significant
    /// digits.
    pub fn hv_reference(&self) -> Result<Vec<f64>, EnvError> {
        self.validate()?;
        let n = self.n_objectives;
        // E[x0_j²] = mean² + std²: the expected return is linear in these moments.
        let moments = vec![self.x0_scale.powi(2) + self.reset_noise_std.powi(2); n];
        let mut worst = 0.0f64;
        for corner in 0..n {
            let mut pref = vec![0.0; n];
            pref[corner] = 1.0;
            let ret = diagonal_vector_return(self, &pref, &moments);
            worst = ret.iter().copied().fold(worst, f64::min);
        }
        let v = 1.3 * worst;
        let reference = if v < 0.0 {
            round_2_significant(v)
        } else {
            // A start at the origin without noise costs nothing; any negative point works.
            -1.0
        };
        Ok(vec![reference; n])
    }
}

fn round_2_significant(v: f64) -> f64 {
    let mag = 10f64.powf(v.abs().log10().floor() - 1.0);
    (v / mag).round() * mag
}

/// `Q_i` of objective `i` (row-major `n × n`).
pub fn q_matrix(n: usize, i: usize) -> Vec<f64> {
    linalg::diag(&q_diag(n, i))
}

/// `R_i` of objective `i` (row-major `n × n`).
pub fn r_matrix(n: usize, i: usize) -> Vec<f64> {
    linalg::diag(&r_diag(n, i))
}

fn q_diag(n: usize, i: usize) -> Vec<f64> {
    (0..n).map(|j| if j == i { HIGH } else { LOW }).collect()
}

fn r_diag(n: usize, i: usize) -> Vec<f64> {
    (0..n).map(|j| if j == i { LOW } else { HIGH }).collect()
}

/// Diagonals of `Q(ω) = Σ ωᵢ Qᵢ` and `R(ω) = Σ ωᵢ Rᵢ`. Both are diagonal, which the
/// behaviour policy exploits for a per-coordinate fast path.
fn scalarised_diagonals(pref: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = pref.len();
    let sum: f64 = pref.iter().sum();
    let q = (0..n).map(|j| LOW * sum + (HIGH - LOW) * pref[j]).collect();
    let r = (0..n)
        .map(|j| HIGH * sum - (HIGH - LOW) * pref[j])
        .collect();
    (q, r)
}

/// `Q(ω) = Σ ωᵢ Qᵢ` (row-major).
pub fn q_of_preference(pref: &[f64]) -> Vec<f64> {
    linalg::diag(&scalarised_diagonals(pref).0)
}

/// `R(ω) = Σ ωᵢ Rᵢ` (row-major).
pub fn r_of_preference(pref: &[f64]) -> Vec<f64> {
    linalg::diag(&scalarised_diagonals(pref).1)
}

/// Reward of objective `i` for state `x` and action `u`: `−xᵀQ_i x − uᵀR_i u`.
pub fn objective_reward(n: usize, i: usize, x: &[f64], u: &[f64]) -> f64 {
    debug_assert!(x.len() == n && u.len() == n);
    let xx: f64 = x.iter().map(|v| v * v).sum();
    let uu: f64 = u.iter().map(|v| v * v).sum();
    -(LOW * xx + (HIGH - LOW) * x[i] * x[i]) - (HIGH * uu - (HIGH - LOW) * u[i] * u[i])
}

/// The MO-LQR environment (see the module docs).
#[derive(Debug, Clone)]
pub struct MoLqr {
    config: MoLqrConfig,
    spec: EnvSpec,
    x: Vec<f64>,
    u: Vec<f64>,
    t: usize,
}

impl MoLqr {
    /// Builds the task; the state starts as after `reset(0)`.
    ///
    /// # Errors
    /// An invalid config.
    pub fn new(config: MoLqrConfig) -> Result<Self, EnvError> {
        config.validate()?;
        let n = config.n_objectives;
        let bound = config.effective_action_bound();
        let spec = EnvSpec {
            id: config.id(),
            obs_dim: n + usize::from(config.time_feature),
            act_dim: n,
            action_low: vec![-bound; n],
            action_high: vec![bound; n],
            n_objectives: n,
            objective_names: (0..n).map(|i| format!("regulate_x{i}")).collect(),
            max_episode_steps: config.horizon,
            hv_reference: config.hv_reference()?,
        };
        let mut env = Self {
            config,
            spec,
            x: vec![0.0; n],
            u: vec![0.0; n],
            t: 0,
        };
        env.reset(0);
        Ok(env)
    }

    /// The configuration.
    pub fn config(&self) -> &MoLqrConfig {
        &self.config
    }

    /// The current state `x`.
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// Steps taken in the current episode.
    pub fn elapsed(&self) -> usize {
        self.t
    }

    fn write_obs(&self, obs: &mut [f64]) {
        let n = self.config.n_objectives;
        obs[..n].copy_from_slice(&self.x);
        if self.config.time_feature {
            obs[n] = self.t as f64 / self.config.horizon as f64;
        }
    }
}

impl MoEnv for MoLqr {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        crate::reset_with_buffers(self, seed)
    }

    fn reset_into(&mut self, seed: u64, obs: &mut [f64]) {
        self.t = 0;
        self.x.fill(self.config.x0_scale);
        let std = self.config.reset_noise_std;
        if std > 0.0 {
            let mut rng = Rng::seed_from_u64(seed);
            for v in self.x.iter_mut() {
                let z: f64 = rand::Rng::sample(&mut rng, StandardNormal);
                *v += std * z;
            }
        }
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f64]) -> Step {
        crate::step_with_buffers(self, action)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut [f64], reward: &mut [f64]) -> StepStatus {
        let mut u = std::mem::take(&mut self.u);
        self.spec.clip_action_into(action, &mut u);
        let n = self.config.n_objectives;
        for (i, r) in reward.iter_mut().enumerate() {
            *r = objective_reward(n, i, &self.x, &u);
        }
        for (xj, uj) in self.x.iter_mut().zip(&u) {
            *xj += uj;
        }
        self.u = u;
        self.t += 1;
        self.write_obs(obs);
        StepStatus {
            terminated: false,
            truncated: self.t >= self.config.horizon,
        }
    }
}

fn make_default(n: usize) -> Result<Box<dyn MoEnv>, EnvError> {
    Ok(Box::new(MoLqr::new(MoLqrConfig::with_objectives(n))?))
}

pub(crate) fn entry_2obj() -> EnvEntry {
    EnvEntry {
        id: ID_2OBJ,
        make: || make_default(2),
        behaviour: Some(|noise| {
            Ok(Box::new(LqrPolicy::new(
                MoLqrConfig::with_objectives(2),
                noise,
            )?))
        }),
    }
}

pub(crate) fn entry_3obj() -> EnvEntry {
    EnvEntry {
        id: ID_3OBJ,
        make: || make_default(3),
        behaviour: Some(|noise| {
            Ok(Box::new(LqrPolicy::new(
                MoLqrConfig::with_objectives(3),
                noise,
            )?))
        }),
    }
}
