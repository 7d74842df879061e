//! The exact solution of MO-LQR: the scalarised problem's finite-horizon Riccati
//! recursion ([`LqrSolution`]), the stationary gain, the optimal front, and the exact
//! optimal policy with noise that generates the behaviour data ([`LqrPolicy`]).

use diffmorl_core::seed::Rng;
use diffmorl_core::validate_preference;
use rand_distr::StandardNormal;
use rayon::prelude::*;

use super::*;
use crate::linalg;
use crate::policy::{check_noise, Policy};
use crate::EnvError;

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
pub(super) fn policy_evaluation_step(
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
pub(super) fn diagonal_vector_return(
    config: &MoLqrConfig,
    pref: &[f64],
    moments: &[f64],
) -> Vec<f64> {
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
pub(super) fn diagonal_gain_into(
    q: &[f64],
    r: &[f64],
    gamma: f64,
    horizon: usize,
    t: usize,
    k: &mut [f64],
) {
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
