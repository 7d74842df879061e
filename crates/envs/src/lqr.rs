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

use diffmorl_core::seed::Rng;
use diffmorl_core::validate_preference;
use rand::SeedableRng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::linalg;
use crate::policy::{check_noise, Policy};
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

/// One backward Riccati step for `x' = x + u`, cost `xᵀQx + uᵀRu`, discount γ:
/// returns `(K, P)` with `K = γ (R + γ P')⁻¹ P'` and
/// `P = Q + Kᵀ R K + γ (I − K)ᵀ P' (I − K)` (the Joseph form, which is algebraically the
/// textbook `Q + γP' − γ² P'(R + γP')⁻¹P'` but stays symmetric positive definite under
/// round-off). `None` if `R + γP'` is not positive definite.
pub fn riccati_step(
    p_next: &[f64],
    q: &[f64],
    r: &[f64],
    gamma: f64,
    n: usize,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let s = linalg::add_scaled(r, gamma, p_next);
    let gp: Vec<f64> = p_next.iter().map(|v| gamma * v).collect();
    let k = linalg::spd_solve(&s, &gp, n)?;
    let mut p = policy_evaluation_step(p_next, q, r, &k, gamma, n);
    linalg::symmetrize(&mut p, n);
    Some((k, p))
}

/// `M = Q + Kᵀ R K + γ (I − K)ᵀ M' (I − K)`: the cost-to-go matrix of the linear policy
/// `u = −K x` for cost `(Q, R)`, one step back from `M'`.
fn policy_evaluation_step(
    m_next: &[f64],
    q: &[f64],
    r: &[f64],
    k: &[f64],
    gamma: f64,
    n: usize,
) -> Vec<f64> {
    let kt = linalg::transpose(k, n);
    let ktrk = linalg::matmul(&kt, &linalg::matmul(r, k, n), n);
    let a = linalg::add_scaled(&linalg::identity(n), -1.0, k);
    let at = linalg::transpose(&a, n);
    let ama = linalg::matmul(&at, &linalg::matmul(m_next, &a, n), n);
    let mut m = linalg::add_scaled(q, 1.0, &ktrk);
    for (v, w) in m.iter_mut().zip(&ama) {
        *v += gamma * w;
    }
    m
}

/// The exact solution of the scalarised MO-LQR problem for one preference.
///
/// Value convention: rewards are negative costs, so the optimal scalarised return from
/// time `t` in state `x` is `−xᵀ P_t x` and the optimal action is `u_t = −K_t x_t`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrSolution {
    n: usize,
    horizon: usize,
    gamma: f64,
    pref: Vec<f64>,
    /// `K_0 … K_{T−1}`, each row-major `n × n`.
    gains: Vec<Vec<f64>>,
    /// `P_0 … P_T` (`P_T = 0`), each row-major `n × n`.
    values: Vec<Vec<f64>>,
}

impl LqrSolution {
    /// Solves the finite-horizon problem of `config` (its `n_objectives`, `horizon` and
    /// `gamma`) for preference `pref` by the backward Riccati recursion from `P_T = 0`.
    ///
    /// # Errors
    /// An invalid config or a preference that is not on the simplex.
    pub fn solve(config: &MoLqrConfig, pref: &[f64]) -> Result<Self, EnvError> {
        config.validate()?;
        let n = config.n_objectives;
        validate_preference(pref, n)?;
        let q = q_of_preference(pref);
        let r = r_of_preference(pref);
        let t_max = config.horizon;
        let mut values = vec![vec![0.0; n * n]; t_max + 1];
        let mut gains = vec![vec![0.0; n * n]; t_max];
        for t in (0..t_max).rev() {
            let (k, p) =
                riccati_step(&values[t + 1], &q, &r, config.gamma, n).ok_or_else(|| {
                    EnvError::InvalidConfig(format!(
                        "R(ω) + γP not positive definite for ω = {pref:?}"
                    ))
                })?;
            gains[t] = k;
            values[t] = p;
        }
        Ok(Self {
            n,
            horizon: t_max,
            gamma: config.gamma,
            pref: pref.to_vec(),
            gains,
            values,
        })
    }

    /// The preference this solution is for.
    pub fn preference(&self) -> &[f64] {
        &self.pref
    }

    /// The horizon `T`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The gain `K_t` (row-major `n × n`); `t ≥ T` gives `K_{T−1}`, the last one.
    pub fn gain(&self, t: usize) -> &[f64] {
        &self.gains[t.min(self.horizon - 1)]
    }

    /// The cost-to-go matrix `P_t` for `t` in `0..=T` (`P_T = 0`).
    ///
    /// # Panics
    /// If `t > T`.
    pub fn value_matrix(&self, t: usize) -> &[f64] {
        &self.values[t]
    }

    /// The optimal scalarised return-to-go `−xᵀ P_t x` from state `x` at time `t`.
    pub fn value(&self, t: usize, x: &[f64]) -> f64 {
        -linalg::quad_form(&self.values[t.min(self.horizon)], x)
    }

    /// The optimal action `u_t = −K_t x` at time `t` in state `x`.
    pub fn action(&self, t: usize, x: &[f64]) -> Vec<f64> {
        let mut u = vec![0.0; self.n];
        self.action_into(t, x, &mut u);
        u
    }

    /// [`LqrSolution::action`] into a caller buffer.
    pub fn action_into(&self, t: usize, x: &[f64], u: &mut [f64]) {
        linalg::mat_vec_into(self.gain(t), x, u);
        for v in u.iter_mut() {
            *v = -*v;
        }
    }

    /// Per-objective cost-to-go matrices `M_i` at `t = 0` of the optimal policy, for an
    /// evaluation discount `discount`: `G_i(x0) = −x0ᵀ M_i x0`.
    fn objective_matrices(&self, discount: f64) -> Vec<Vec<f64>> {
        let n = self.n;
        (0..n)
            .map(|i| {
                let q = q_matrix(n, i);
                let r = r_matrix(n, i);
                let mut m = vec![0.0; n * n];
                for t in (0..self.horizon).rev() {
                    m = policy_evaluation_step(&m, &q, &r, &self.gains[t], discount, n);
                }
                m
            })
            .collect()
    }

    /// The optimal vector return from `x0`, discounted with the config's γ (so the
    /// undiscounted sum at the default γ = 1), in closed form by per-objective policy
    /// evaluation of the optimal gains.
    pub fn vector_return(&self, x0: &[f64]) -> Vec<f64> {
        self.vector_return_discounted(x0, self.gamma)
    }

    /// The vector return of the optimal policy from `x0` summed with discount `discount`
    /// (e.g. 1 for the undiscounted evaluation return of a γ < 1 solution).
    pub fn vector_return_discounted(&self, x0: &[f64], discount: f64) -> Vec<f64> {
        self.objective_matrices(discount)
            .iter()
            .map(|m| -linalg::quad_form(m, x0))
            .collect()
    }

    /// The expected optimal vector return when `x0 = mean + std · N(0, I)`:
    /// `−(meanᵀ M_i mean + std² tr M_i)`.
    pub fn expected_vector_return(&self, mean: &[f64], std: f64) -> Vec<f64> {
        let n = self.n;
        self.objective_matrices(self.gamma)
            .iter()
            .map(|m| {
                let trace: f64 = (0..n).map(|j| m[j * n + j]).sum();
                -(linalg::quad_form(m, mean) + std * std * trace)
            })
            .collect()
    }

    /// The optimal vector return from `x0` by simulating the optimal policy for `T` steps
    /// (discounted with γ); equals [`LqrSolution::vector_return`] up to round-off.
    pub fn rollout_return(&self, x0: &[f64]) -> Vec<f64> {
        let n = self.n;
        let mut x = x0.to_vec();
        let mut u = vec![0.0; n];
        let mut ret = vec![0.0; n];
        let mut disc = 1.0;
        for t in 0..self.horizon {
            self.action_into(t, &x, &mut u);
            for (i, g) in ret.iter_mut().enumerate() {
                *g += disc * objective_reward(n, i, &x, &u);
            }
            for (xj, uj) in x.iter_mut().zip(&u) {
                *xj += uj;
            }
            disc *= self.gamma;
        }
        ret
    }
}

/// Reward of objective `i` for state `x` and action `u`: `−xᵀQ_i x − uᵀR_i u`.
pub fn objective_reward(n: usize, i: usize, x: &[f64], u: &[f64]) -> f64 {
    debug_assert!(x.len() == n && u.len() == n);
    let xx: f64 = x.iter().map(|v| v * v).sum();
    let uu: f64 = u.iter().map(|v| v * v).sum();
    -(LOW * xx + (HIGH - LOW) * x[i] * x[i]) - (HIGH * uu - (HIGH - LOW) * u[i] * u[i])
}

/// Vector return of an arbitrary time-varying linear policy `u_t = −gains[t] x_t` from
/// `x0` over `gains.len()` steps, with discount `gamma`, in closed form. Used to check
/// that no linear policy beats the Riccati solution.
pub fn linear_policy_return(gains: &[Vec<f64>], x0: &[f64], gamma: f64) -> Vec<f64> {
    let n = x0.len();
    (0..n)
        .map(|i| {
            let q = q_matrix(n, i);
            let r = r_matrix(n, i);
            let mut m = vec![0.0; n * n];
            for k in gains.iter().rev() {
                m = policy_evaluation_step(&m, &q, &r, k, gamma, n);
            }
            -linalg::quad_form(&m, x0)
        })
        .collect()
}

/// The infinite-horizon (stationary) solution: `P = Q + γP − γ²P(R + γP)⁻¹P`, `K`.
#[derive(Debug, Clone, PartialEq)]
pub struct StationarySolution {
    /// Stationary gain `K` (row-major), action `u = −K x`.
    pub gain: Vec<f64>,
    /// Stationary cost-to-go matrix `P` (row-major).
    pub value: Vec<f64>,
    /// Riccati iterations until convergence.
    pub iterations: usize,
}

/// Solves the discounted algebraic Riccati equation for preference `pref` over `n`
/// objectives by iterating the Riccati step from `P = 0` to a fixed point.
///
/// # Errors
/// Invalid preference, γ outside (0, 1], or no convergence in 100 000 iterations.
pub fn stationary_solution(
    n: usize,
    pref: &[f64],
    gamma: f64,
) -> Result<StationarySolution, EnvError> {
    validate_preference(pref, n)?;
    if !(gamma > 0.0 && gamma <= 1.0) {
        return Err(EnvError::InvalidConfig(format!(
            "gamma {gamma} is not in (0, 1]"
        )));
    }
    let q = q_of_preference(pref);
    let r = r_of_preference(pref);
    let mut p = vec![0.0; n * n];
    for iterations in 1..=100_000 {
        let (k, p_new) = riccati_step(&p, &q, &r, gamma, n).ok_or_else(|| {
            EnvError::InvalidConfig("Riccati iteration lost positive definiteness".into())
        })?;
        let scale = p_new.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let delta = p_new
            .iter()
            .zip(&p)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        p = p_new;
        if delta <= 1e-14 * scale {
            return Ok(StationarySolution {
                gain: k,
                value: p,
                iterations,
            });
        }
    }
    Err(EnvError::InvalidConfig(
        "stationary Riccati iteration did not converge".into(),
    ))
}

/// The optimal vector return (discounted with the config's γ, from the mean start
/// `x0_scale · 1`) for every preference in `prefs`: the true Pareto front sampled on a
/// preference grid, in the order of `prefs`.
///
/// # Errors
/// An invalid config or any invalid preference.
pub fn optimal_front(config: &MoLqrConfig, prefs: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, EnvError> {
    config.validate()?;
    let moments: Vec<f64> = config.x0_mean().iter().map(|v| v * v).collect();
    prefs
        .par_iter()
        .map(|p| {
            validate_preference(p, config.n_objectives)?;
            Ok(diagonal_vector_return(config, p, &moments))
        })
        .collect()
}

/// The optimal vector return (discounted with the config's γ) through the diagonal
/// structure, given the second moments `E[x0_j²]` of the start state.
///
/// Coordinate `j` evolves on its own under the optimal policy, `x_{t+1,j} = (1 − k_{t,j})
/// x_{t,j}`, so `x_{t,j}² = a_{t,j} x_{0,j}²` with `a_{t+1} = (1 − k_t)² a_t`, and objective
/// `i` collects `−Σ_j E[x0_j²] Σ_t γᵗ a_{t,j} (Q_i[j] + R_i[j] k_{t,j}²)`. This is
/// `O(n² T)` flops against the dense solver's `O(n⁴ T)` plus allocations, which matters
/// because every `MoLqr::new` computes its reference point this way; tests check it
/// against [`LqrSolution::expected_vector_return`]. `pref` must be valid.
fn diagonal_vector_return(config: &MoLqrConfig, pref: &[f64], moments: &[f64]) -> Vec<f64> {
    let n = config.n_objectives;
    let horizon = config.horizon;
    let gamma = config.gamma;
    let (q, r) = scalarised_diagonals(pref);
    // Per coordinate: Σ_t γᵗ a_t and Σ_t γᵗ a_t k_t².
    let mut state_sum = vec![0.0; n];
    let mut action_sum = vec![0.0; n];
    let mut gains = vec![0.0; horizon];
    for j in 0..n {
        let mut p = 0.0;
        for k in gains.iter_mut().rev() {
            *k = gamma * p / (r[j] + gamma * p);
            p = q[j] + gamma * p * r[j] / (r[j] + gamma * p);
        }
        let (mut a, mut disc) = (1.0, 1.0);
        for &k in &gains {
            state_sum[j] += disc * a;
            action_sum[j] += disc * a * k * k;
            a *= (1.0 - k) * (1.0 - k);
            disc *= gamma;
        }
    }
    (0..n)
        .map(|i| {
            let (qi, ri) = (q_diag(n, i), r_diag(n, i));
            -(0..n)
                .map(|j| moments[j] * (qi[j] * state_sum[j] + ri[j] * action_sum[j]))
                .sum::<f64>()
        })
        .collect()
}

/// Per-coordinate gain of the diagonal problem at time `t`: the scalar Riccati recursion
/// `p ← q + γ p r / (r + γ p)` from `p_T = 0`, `k_t = γ p_{t+1} / (r + γ p_{t+1})`.
/// Exact for MO-LQR because `Q(ω)`, `R(ω)` are diagonal and `A = B = I`; it costs
/// `O(n (T − t))` flops and needs no cache, which keeps the behaviour policy cheap.
fn diagonal_gain_into(q: &[f64], r: &[f64], gamma: f64, horizon: usize, t: usize, k: &mut [f64]) {
    let t = t.min(horizon.saturating_sub(1));
    let steps_after = horizon - t - 1;
    for ((kj, &qj), &rj) in k.iter_mut().zip(q).zip(r) {
        let mut p = 0.0;
        for _ in 0..steps_after {
            p = qj + gamma * p * rj / (rj + gamma * p);
        }
        *kj = gamma * p / (rj + gamma * p);
    }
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

/// Behaviour policy for MO-LQR: the exact time-varying optimal action for the given
/// preference plus Gaussian noise of std `noise_std` on every action dimension, clipped
/// to the task's bounds (so recorded actions equal applied ones).
#[derive(Debug, Clone)]
pub struct LqrPolicy {
    config: MoLqrConfig,
    noise_std: f64,
    bound: f64,
}

impl LqrPolicy {
    /// The optimal policy of `config` with action noise `noise_std` (0 = exactly optimal).
    ///
    /// # Errors
    /// Invalid config or a negative / non-finite noise.
    pub fn new(config: MoLqrConfig, noise_std: f64) -> Result<Self, EnvError> {
        config.validate()?;
        check_noise(noise_std)?;
        let bound = config.effective_action_bound();
        Ok(Self {
            config,
            noise_std,
            bound,
        })
    }
}

impl Policy for LqrPolicy {
    /// # Panics
    /// If `pref` is not a valid preference over `n_objectives` objectives.
    fn act(&self, obs: &[f64], pref: &[f64], t: usize, rng: &mut Rng) -> Vec<f64> {
        let n = self.config.n_objectives;
        if let Err(e) = validate_preference(pref, n) {
            panic!("LqrPolicy: {e}");
        }
        let (q, r) = scalarised_diagonals(pref);
        let mut k = vec![0.0; n];
        diagonal_gain_into(&q, &r, self.config.gamma, self.config.horizon, t, &mut k);
        (0..n)
            .map(|j| {
                let mut u = -k[j] * obs[j];
                if self.noise_std > 0.0 {
                    let z: f64 = rand::Rng::sample(rng, StandardNormal);
                    u += self.noise_std * z;
                }
                u.clamp(-self.bound, self.bound)
            })
            .collect()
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    fn grid2(k: usize) -> Vec<Vec<f64>> {
        (0..k)
            .map(|i| {
                let w = i as f64 / (k - 1) as f64;
                vec![w, 1.0 - w]
            })
            .collect()
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    #[test]
    fn front_matches_spec_range() {
        let cfg = MoLqrConfig::default();
        let front = optimal_front(&cfg, &grid2(501)).unwrap();
        let lo = front
            .iter()
            .flatten()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let hi = front
            .iter()
            .flatten()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        // The front spans about −272 … −134 per objective.
        assert!((lo - -272.1744).abs() < 1e-3, "lo {lo}");
        assert!((hi - -134.4971).abs() < 1e-3, "hi {hi}");
        // Corners: ω = (1, 0) optimises objective 0 fully.
        assert!((front[500][0] - -134.4971).abs() < 1e-3);
        assert!((front[500][1] - -272.1744).abs() < 1e-3);
        // Symmetric midpoint: −100 · golden ratio.
        assert!((front[250][0] - front[250][1]).abs() < 1e-9);
        assert!((front[250][0] - -161.803_398_87).abs() < 1e-6);
    }

    #[test]
    fn diagonal_returns_match_dense_solution() {
        let mut rng = Rng::seed_from_u64(21);
        for &(n, gamma, std) in &[(2usize, 1.0, 0.0), (3, 1.0, 0.7), (3, 0.93, 2.0)] {
            let cfg = MoLqrConfig {
                n_objectives: n,
                gamma,
                reset_noise_std: std,
                ..MoLqrConfig::default()
            };
            for _ in 0..5 {
                let mut pref: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
                let s: f64 = pref.iter().sum();
                pref.iter_mut().for_each(|v| *v /= s);
                let dense = LqrSolution::solve(&cfg, &pref)
                    .unwrap()
                    .expected_vector_return(&cfg.x0_mean(), std);
                let moments = vec![cfg.x0_scale.powi(2) + std * std; n];
                let fast = diagonal_vector_return(&cfg, &pref, &moments);
                for (a, b) in fast.iter().zip(&dense) {
                    assert!((a - b).abs() < 1e-9 * b.abs(), "{a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn hv_references_are_documented_values() {
        let r2 = MoLqrConfig::with_objectives(2).hv_reference().unwrap();
        let r3 = MoLqrConfig::with_objectives(3).hv_reference().unwrap();
        assert_eq!(r2, vec![-350.0, -350.0]);
        assert_eq!(r3, vec![-400.0, -400.0, -400.0]);
        // The whole optimal front strictly dominates the reference.
        let f2 = optimal_front(&MoLqrConfig::default(), &grid2(101)).unwrap();
        assert!(f2.iter().flatten().all(|&v| v > -350.0 * 0.8));
    }

    #[test]
    fn riccati_identity_and_bellman_optimality() {
        let mut rng = Rng::seed_from_u64(1);
        for &(n, gamma) in &[(2usize, 1.0), (3, 1.0), (3, 0.9)] {
            let cfg = MoLqrConfig {
                n_objectives: n,
                gamma,
                ..MoLqrConfig::default()
            };
            let mut pref: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
            let s: f64 = pref.iter().sum();
            pref.iter_mut().for_each(|v| *v /= s);
            let sol = LqrSolution::solve(&cfg, &pref).unwrap();
            let q = q_of_preference(&pref);
            let r = r_of_preference(&pref);
            for t in 0..cfg.horizon {
                // Textbook form P = Q + γP' − γ² P'(R + γP')⁻¹ P'.
                let p1 = sol.value_matrix(t + 1);
                let s_mat = linalg::add_scaled(&r, gamma, p1);
                let inv_p = linalg::spd_solve(&s_mat, p1, n).unwrap();
                let corr = linalg::matmul(p1, &inv_p, n);
                let textbook: Vec<f64> = (0..n * n)
                    .map(|j| q[j] + gamma * p1[j] - gamma * gamma * corr[j])
                    .collect();
                for (a, b) in textbook.iter().zip(sol.value_matrix(t)) {
                    assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "t {t}: {a} vs {b}");
                }
                // Bellman: V_t(x) = max_u r(x,u) + γ V_{t+1}(x + u), attained at −K_t x.
                let x: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
                let q_value = |u: &[f64]| {
                    let xn: Vec<f64> = x.iter().zip(u).map(|(a, b)| a + b).collect();
                    -linalg::quad_form(&q, &x) - linalg::quad_form(&r, u)
                        + gamma * sol.value(t + 1, &xn)
                };
                let u_star = sol.action(t, &x);
                let best = q_value(&u_star);
                assert!((best - sol.value(t, &x)).abs() < 1e-9 * (1.0 + best.abs()));
                for _ in 0..20 {
                    let du: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
                    let u: Vec<f64> = u_star.iter().zip(&du).map(|(a, b)| a + b).collect();
                    assert!(q_value(&u) < best);
                }
            }
            assert!(sol.value_matrix(cfg.horizon).iter().all(|&v| v == 0.0));
        }
    }

    #[test]
    fn optimal_return_equals_rollout_and_env() {
        for n in [2usize, 3] {
            let cfg = MoLqrConfig::with_objectives(n);
            let mut env = MoLqr::new(cfg.clone()).unwrap();
            let mut pref = vec![0.15; n];
            pref[0] = 1.0 - 0.15 * (n as f64 - 1.0);
            let sol = LqrSolution::solve(&cfg, &pref).unwrap();
            let x0 = cfg.x0_mean();
            let closed = sol.vector_return(&x0);
            let rolled = sol.rollout_return(&x0);
            let mut obs = env.reset(3);
            let mut ret = vec![0.0; n];
            for t in 0..cfg.horizon {
                let u = sol.action(t, &obs);
                let st = env.step(&u);
                for (g, r) in ret.iter_mut().zip(&st.reward) {
                    *g += r;
                }
                obs = st.obs;
                assert_eq!(st.truncated, t + 1 == cfg.horizon);
            }
            for i in 0..n {
                assert!((closed[i] - rolled[i]).abs() < 1e-9 * closed[i].abs());
                assert!((closed[i] - ret[i]).abs() < 1e-9 * closed[i].abs());
            }
            // Scalarised optimum equals the value function at t = 0.
            assert!((dot(&pref, &closed) - sol.value(0, &x0)).abs() < 1e-9 * closed[0].abs());
        }
    }

    #[test]
    fn no_perturbed_linear_policy_beats_riccati() {
        let mut rng = Rng::seed_from_u64(9);
        for n in [2usize, 3] {
            let cfg = MoLqrConfig::with_objectives(n);
            let x0 = cfg.x0_mean();
            for trial in 0..10 {
                let mut pref: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
                let s: f64 = pref.iter().sum();
                pref.iter_mut().for_each(|v| *v /= s);
                let sol = LqrSolution::solve(&cfg, &pref).unwrap();
                let best = dot(&pref, &sol.vector_return(&x0));
                let scale = [1e-3, 1e-2, 0.1, 0.5][trial % 4];
                for _ in 0..20 {
                    let gains: Vec<Vec<f64>> = (0..cfg.horizon)
                        .map(|t| {
                            sol.gain(t)
                                .iter()
                                .map(|k| k + scale * rng.random_range(-1.0..1.0))
                                .collect()
                        })
                        .collect();
                    let other = dot(&pref, &linear_policy_return(&gains, &x0, 1.0));
                    assert!(other < best, "perturbed {other} beats optimum {best}");
                }
                // Random stationary diagonal gains, a different family.
                for _ in 0..20 {
                    let k: Vec<f64> = (0..n * n)
                        .map(|j| {
                            if j % (n + 1) == 0 {
                                rng.random_range(0.0..1.5)
                            } else {
                                0.0
                            }
                        })
                        .collect();
                    let other = dot(
                        &pref,
                        &linear_policy_return(&vec![k; cfg.horizon], &x0, 1.0),
                    );
                    assert!(other < best);
                }
            }
        }
    }

    #[test]
    fn front_is_monotone_in_w0() {
        let front = optimal_front(&MoLqrConfig::default(), &grid2(101)).unwrap();
        for w in front.windows(2) {
            assert!(w[1][0] > w[0][0], "{:?}", w);
            assert!(w[1][1] < w[0][1], "{:?}", w);
        }
    }

    #[test]
    fn stationary_gain_is_limit_of_finite_horizon() {
        for &gamma in &[1.0, 0.95] {
            let pref = [0.3, 0.7];
            let st = stationary_solution(2, &pref, gamma).unwrap();
            // Fixed point of the Riccati step.
            let (k, p) = riccati_step(
                &st.value,
                &q_of_preference(&pref),
                &r_of_preference(&pref),
                gamma,
                2,
            )
            .unwrap();
            for (a, b) in p.iter().zip(&st.value) {
                assert!((a - b).abs() < 1e-10);
            }
            for (a, b) in k.iter().zip(&st.gain) {
                assert!((a - b).abs() < 1e-10);
            }
            let cfg = MoLqrConfig {
                gamma,
                ..MoLqrConfig::default()
            };
            let sol = LqrSolution::solve(&cfg, &pref).unwrap();
            for (a, b) in sol.gain(0).iter().zip(&st.gain) {
                assert!((a - b).abs() < 1e-8, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn diagonal_fast_path_matches_dense_gains() {
        let cfg = MoLqrConfig {
            gamma: 0.97,
            ..MoLqrConfig::with_objectives(3)
        };
        let pref = [0.2, 0.5, 0.3];
        let sol = LqrSolution::solve(&cfg, &pref).unwrap();
        let (q, r) = scalarised_diagonals(&pref);
        let mut k = [0.0; 3];
        for t in 0..cfg.horizon + 3 {
            diagonal_gain_into(&q, &r, cfg.gamma, cfg.horizon, t, &mut k);
            let dense = sol.gain(t);
            for j in 0..3 {
                assert!((k[j] - dense[j * 3 + j]).abs() < 1e-12);
                for i in 0..3 {
                    if i != j {
                        assert_eq!(dense[i * 3 + j], 0.0);
                    }
                }
            }
        }
        // The last step of a finite horizon spends nothing on the future.
        assert!(sol.gain(cfg.horizon - 1).iter().all(|&v| v == 0.0));
    }

    #[test]
    fn optimal_policy_never_hits_action_bounds() {
        let cfg = MoLqrConfig::default();
        let b = cfg.effective_action_bound();
        assert_eq!(b, 20.0);
        for pref in grid2(21) {
            let sol = LqrSolution::solve(&cfg, &pref).unwrap();
            let mut x = cfg.x0_mean();
            for t in 0..cfg.horizon {
                let u = sol.action(t, &x);
                assert!(u.iter().all(|v| v.abs() <= b / 2.0 + 1e-12));
                x.iter_mut().zip(&u).for_each(|(a, b)| *a += b);
            }
        }
    }

    #[test]
    fn env_clips_and_resets_deterministically() {
        let cfg = MoLqrConfig {
            reset_noise_std: 1.0,
            ..MoLqrConfig::default()
        };
        assert_eq!(cfg.id(), "MO-LQR-2obj-custom");
        let mut a = MoLqr::new(cfg.clone()).unwrap();
        let mut b = MoLqr::new(cfg).unwrap();
        assert_eq!(a.reset(5), b.reset(5));
        let o6 = a.reset(6);
        assert_ne!(o6, b.reset(5));
        // Clipping: a huge action acts as the bound.
        let bound = a.spec().action_high[0];
        let mut c = a.clone();
        let s1 = a.step(&[1e9, -1e9]);
        let s2 = c.step(&[bound, -bound]);
        assert_eq!(s1, s2);
        assert!((s1.obs[0] - (o6[0] + bound)).abs() < 1e-12);
    }

    #[test]
    fn time_feature_appends_progress() {
        let cfg = MoLqrConfig {
            time_feature: true,
            ..MoLqrConfig::default()
        };
        let mut env = MoLqr::new(cfg).unwrap();
        assert_eq!(env.spec().obs_dim, 3);
        let o = env.reset(0);
        assert_eq!(o, vec![10.0, 10.0, 0.0]);
        let s = env.step(&[0.0, 0.0]);
        assert_eq!(s.obs[2], 1.0 / 50.0);
    }

    #[test]
    fn policy_is_optimal_without_noise() {
        let cfg = MoLqrConfig::default();
        let pol = LqrPolicy::new(cfg.clone(), 0.0).unwrap();
        let pref = [0.4, 0.6];
        let sol = LqrSolution::solve(&cfg, &pref).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let x = [3.0, -2.0];
        for t in 0..cfg.horizon {
            let a = pol.act(&x, &pref, t, &mut rng);
            let b = sol.action(t, &x);
            assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        }
        let noisy = LqrPolicy::new(cfg, 1.0).unwrap();
        let a = noisy.act(&x, &pref, 0, &mut rng);
        assert!((a[0] - sol.action(0, &x)[0]).abs() > 1e-9);
    }

    #[test]
    fn invalid_inputs_are_rejected() {
        assert!(MoLqr::new(MoLqrConfig::with_objectives(1)).is_err());
        assert!(LqrSolution::solve(&MoLqrConfig::default(), &[0.5, 0.6]).is_err());
        assert!(LqrPolicy::new(MoLqrConfig::default(), -1.0).is_err());
        assert!(MoLqr::new(MoLqrConfig {
            gamma: 0.0,
            ..MoLqrConfig::default()
        })
        .is_err());
    }
}
