//! MO-PointMass: a 2-D point mass torn between two goals, with a concave Pareto front.
//!
//! # Task
//! State `[px, py, vx, vy]` (also the observation), action: a force `u ∈ [−1, 1]²`.
//! Damped double integrator, semi-implicit Euler with `dt` (default 0.1):
//! `v ← v + dt · (a_max · u − c · v)`, `p ← p + dt · v`, with `a_max = 5`, `c = 2`
//! (terminal speed 2.5). The arena is the box `[−2, 2]²`: a position leaving it is clamped
//! and the velocity component into the wall is zeroed, which keeps every state bounded
//! for the planner's normalisation. Start `p = (0, −1)`, `v = 0` (optional uniform reset
//! noise), horizon 50, no terminal states.
//!
//! Goals `g_1 = (−1, 0)` and `g_2 = (1, 0)`, `D = ‖g_2 − g_1‖ = 2`. Reward of objective
//! `i` after a step, at the new position `p`: `r_i = max(0, 1 − ‖p − g_i‖² / D²)`, so every
//! return lies in `[0, horizon]²` and the **hypervolume reference is `[0, 0]`**.
//!
//! # Front
//! For ω on the simplex, `ωᵀ r(p)` is maximised over the whole plane by the *hold point*
//! `p*(ω) = ω_1 g_1 + ω_2 g_2` on the segment between the goals, where
//! `r(p*) = (1 − ω_2², 1 − ω_1²)` and `ωᵀ r(p*) = 1 − ω_1 ω_2`. (Without the clamp the
//! scalarised reward is a concave quadratic with that maximiser; with it, a point where
//! one clamp is active scores at most `ω_j ≤ 1 − ω_1 ω_2`, since `d_1 + d_2 ≥ D`.) Hence
//! `horizon · (1 − ω_1 ω_2)` bounds the scalarised return of *every* policy
//! ([`scalarised_upper_bound`]), and the per-step hold front `(1 − s², 1 − (1 − s)²)`,
//! `s ∈ [0, 1]`, is strictly concave: every point is the unique optimum of one
//! preference, so linear scalarisation recovers the whole front. An agent must first
//! travel from the start to `p*`; the PD controller [`PointMassController`] does that in
//! about 8 steps and then holds, reaching ≥ 97 % of the bound for every preference
//! ([`controller_front`]; its front runs from about (3.4, 48.5) to (48.5, 3.4), through
//! (36.8, 36.8) at ω = (½, ½)).

use diffmorl_core::seed::Rng;
use rand::SeedableRng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::policy::{check_noise, Policy};
use crate::{EnvEntry, EnvError, EnvSpec, MoEnv, Step, StepStatus};

/// Registry id.
pub const ID: &str = "MO-PointMass";

/// Configuration of [`MoPointMass`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointMassConfig {
    /// Episode length (truncation), default 50.
    pub horizon: usize,
    /// Integration step, default 0.1.
    pub dt: f64,
    /// Linear velocity damping `c`, default 2.
    pub damping: f64,
    /// Acceleration at full force `a_max`, default 5.
    pub max_accel: f64,
    /// The two goals, default `(−1, 0)` and `(1, 0)`; their distance is the reward scale `D`.
    pub goals: [[f64; 2]; 2],
    /// Start position, default `(0, −1)` (off the goal segment, so both axes matter).
    pub start: [f64; 2],
    /// Half-width of the square arena, default 2.
    pub arena: f64,
    /// Half-width of the uniform noise added at reset to every position and velocity
    /// coordinate, default 0 (a deterministic start).
    pub reset_noise: f64,
}

impl Default for PointMassConfig {
    fn default() -> Self {
        Self {
            horizon: 50,
            dt: 0.1,
            damping: 2.0,
            max_accel: 5.0,
            goals: [[-1.0, 0.0], [1.0, 0.0]],
            start: [0.0, -1.0],
            arena: 2.0,
            reset_noise: 0.0,
        }
    }
}

impl PointMassConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |m: &str| Err(EnvError::InvalidConfig(format!("MO-PointMass: {m}")));
        let finite = |v: f64| v.is_finite();
        if self.horizon == 0 {
            return bad("horizon must be positive");
        }
        if !(finite(self.dt) && self.dt > 0.0) {
            return bad("dt must be finite and > 0");
        }
        if !(finite(self.damping) && self.damping >= 0.0) {
            return bad("damping must be finite and ≥ 0");
        }
        if !(finite(self.max_accel) && self.max_accel > 0.0) {
            return bad("max_accel must be finite and > 0");
        }
        if !(finite(self.arena) && self.arena > 0.0) {
            return bad("arena must be finite and > 0");
        }
        if !(finite(self.reset_noise) && self.reset_noise >= 0.0) {
            return bad("reset_noise must be finite and ≥ 0");
        }
        let inside = |p: &[f64; 2]| p.iter().all(|v| finite(*v) && v.abs() <= self.arena);
        if !self.goals.iter().all(inside) || !inside(&self.start) {
            return bad("goals and start must lie inside the arena");
        }
        if self.goal_distance() <= 0.0 {
            return bad("the two goals must differ");
        }
        Ok(())
    }

    /// `D = ‖g_2 − g_1‖`, the reward's length scale.
    pub fn goal_distance(&self) -> f64 {
        let [a, b] = self.goals;
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }
}

/// Per-step reward at position `p`: `r_i = max(0, 1 − ‖p − g_i‖² / D²)`.
pub fn step_reward(config: &PointMassConfig, p: [f64; 2]) -> [f64; 2] {
    let d2 = config.goal_distance().powi(2);
    let r = |g: [f64; 2]| {
        let dist2 = (p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2);
        (1.0 - dist2 / d2).max(0.0)
    };
    [r(config.goals[0]), r(config.goals[1])]
}

/// The hold point `p*(ω) = ω_1 g_1 + ω_2 g_2`, the maximiser of `ωᵀ r(p)`.
pub fn hold_point(config: &PointMassConfig, pref: &[f64]) -> [f64; 2] {
    let [a, b] = config.goals;
    [
        pref[0] * a[0] + pref[1] * b[0],
        pref[0] * a[1] + pref[1] * b[1],
    ]
}

/// `horizon · max_p ωᵀ r(p) = horizon · (1 − ω_1 ω_2)`: no policy's scalarised return
/// exceeds it (see the module docs for the proof).
pub fn scalarised_upper_bound(config: &PointMassConfig, pref: &[f64]) -> f64 {
    let r = step_reward(config, hold_point(config, pref));
    config.horizon as f64 * (pref[0] * r[0] + pref[1] * r[1])
}

/// `horizon · r(p*(ω))` for every preference: the front of an agent that could sit at the
/// hold point from the first step (an outer bound that no policy reaches, because of the
/// travel from the start).
pub fn hold_front(config: &PointMassConfig, prefs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let h = config.horizon as f64;
    prefs
        .iter()
        .map(|p| {
            step_reward(config, hold_point(config, p))
                .iter()
                .map(|r| h * r)
                .collect()
        })
        .collect()
}

/// The vector return of the noise-free [`PointMassController`] for every preference,
/// from the reset state of seed 0 (the deterministic start when `reset_noise` is 0):
/// the task's approximately optimal front.
///
/// # Errors
/// An invalid config.
pub fn controller_front(
    config: &PointMassConfig,
    prefs: &[Vec<f64>],
) -> Result<Vec<Vec<f64>>, EnvError> {
    let controller = PointMassController::new(config.clone(), 0.0)?;
    let mut env = MoPointMass::new(config.clone())?;
    let mut rng = Rng::seed_from_u64(0);
    Ok(prefs
        .iter()
        .map(|p| {
            crate::policy::rollout_episode(&mut env, &controller, p, 0, &mut rng).vector_return()
        })
        .collect())
}

/// The point-mass task (see the module docs).
#[derive(Debug, Clone)]
pub struct MoPointMass {
    config: PointMassConfig,
    spec: EnvSpec,
    state: [f64; 4],
    t: usize,
}

impl MoPointMass {
    /// Builds the task; the state starts as after `reset(0)`.
    ///
    /// # Errors
    /// An invalid config.
    pub fn new(config: PointMassConfig) -> Result<Self, EnvError> {
        config.validate()?;
        let id = if config == PointMassConfig::default() {
            ID.to_string()
        } else {
            format!("{ID}-custom")
        };
        let spec = EnvSpec {
            id,
            obs_dim: 4,
            act_dim: 2,
            action_low: vec![-1.0, -1.0],
            action_high: vec![1.0, 1.0],
            n_objectives: 2,
            objective_names: vec!["near_goal_1".into(), "near_goal_2".into()],
            max_episode_steps: config.horizon,
            hv_reference: vec![0.0, 0.0],
        };
        let mut env = Self {
            config,
            spec,
            state: [0.0; 4],
            t: 0,
        };
        env.reset(0);
        Ok(env)
    }

    /// The configuration.
    pub fn config(&self) -> &PointMassConfig {
        &self.config
    }

    /// The current state `[px, py, vx, vy]`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }
}

impl MoEnv for MoPointMass {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        crate::reset_with_buffers(self, seed)
    }

    fn reset_into(&mut self, seed: u64, obs: &mut [f64]) {
        let c = &self.config;
        self.t = 0;
        self.state = [c.start[0], c.start[1], 0.0, 0.0];
        if c.reset_noise > 0.0 {
            let mut rng = Rng::seed_from_u64(seed);
            for v in self.state.iter_mut() {
                *v += rand::Rng::random_range(&mut rng, -c.reset_noise..=c.reset_noise);
            }
            for v in self.state[..2].iter_mut() {
                *v = v.clamp(-c.arena, c.arena);
            }
        }
        obs.copy_from_slice(&self.state);
    }

    fn step(&mut self, action: &[f64]) -> Step {
        crate::step_with_buffers(self, action)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut [f64], reward: &mut [f64]) -> StepStatus {
        let mut u = [0.0; 2];
        self.spec.clip_action_into(action, &mut u);
        let c = &self.config;
        for (axis, &force) in u.iter().enumerate() {
            let v = &mut self.state[2 + axis];
            *v += c.dt * (c.max_accel * force - c.damping * *v);
            let mut p = self.state[axis] + c.dt * self.state[2 + axis];
            if p.abs() > c.arena {
                // Inelastic wall: stop at the boundary instead of bouncing, so the state
                // stays in the box without injecting energy.
                p = p.clamp(-c.arena, c.arena);
                self.state[2 + axis] = 0.0;
            }
            self.state[axis] = p;
        }
        let r = step_reward(c, [self.state[0], self.state[1]]);
        reward.copy_from_slice(&r);
        obs.copy_from_slice(&self.state);
        self.t += 1;
        StepStatus {
            terminated: false,
            truncated: self.t >= c.horizon,
        }
    }
}

/// The approximately optimal controller: a PD law towards the hold point `p*(ω)`,
/// `u = clip((k_p (p* − p) − k_d v) / a_max)` with `k_p = 25`, `k_d = 8` (with the
/// task's damping 2 the closed loop is critically damped at 5 rad/s), plus Gaussian noise
/// of std `noise_std` per action dimension, clipped to [−1, 1].
#[derive(Debug, Clone)]
pub struct PointMassController {
    config: PointMassConfig,
    noise_std: f64,
    kp: f64,
    kd: f64,
}

impl PointMassController {
    /// The controller for `config` with action noise `noise_std` (0 = deterministic).
    ///
    /// # Errors
    /// Invalid config or negative / non-finite noise.
    pub fn new(config: PointMassConfig, noise_std: f64) -> Result<Self, EnvError> {
        config.validate()?;
        check_noise(noise_std)?;
        Ok(Self {
            config,
            noise_std,
            kp: 25.0,
            kd: 8.0,
        })
    }

    /// The same controller aiming at `target` instead of the hold point (tests use it to
    /// show that other hold points score worse).
    pub fn act_towards(&self, obs: &[f64], target: [f64; 2], rng: &mut Rng) -> Vec<f64> {
        (0..2)
            .map(|axis| {
                let mut u = (self.kp * (target[axis] - obs[axis]) - self.kd * obs[2 + axis])
                    / self.config.max_accel;
                if self.noise_std > 0.0 {
                    let z: f64 = rand::Rng::sample(rng, StandardNormal);
                    u += self.noise_std * z;
                }
                u.clamp(-1.0, 1.0)
            })
            .collect()
    }
}

impl Policy for PointMassController {
    fn act(&self, obs: &[f64], pref: &[f64], _t: usize, rng: &mut Rng) -> Vec<f64> {
        self.act_towards(obs, hold_point(&self.config, pref), rng)
    }
}

pub(crate) fn entry() -> EnvEntry {
    EnvEntry {
        id: ID,
        make: || Ok(Box::new(MoPointMass::new(PointMassConfig::default())?)),
        behaviour: Some(|noise| {
            Ok(Box::new(PointMassController::new(
                PointMassConfig::default(),
                noise,
            )?))
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::rollout_episode;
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

    /// Sorted by objective 0, every interior point lies on or above the chord of its
    /// neighbours (within `tol`) and the points are mutually non-dominated.
    fn assert_concave_front(front: &[Vec<f64>], tol: f64) {
        let mut pts = front.to_vec();
        pts.sort_by(|a, b| a[0].partial_cmp(&b[0]).unwrap());
        for w in pts.windows(2) {
            assert!(w[1][0] > w[0][0] && w[1][1] < w[0][1], "dominated: {w:?}");
        }
        for w in pts.windows(3) {
            let (a, b, c) = (&w[0], &w[1], &w[2]);
            // z-component of (b − a) × (c − a): negative = b above the chord a–c.
            let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            assert!(cross <= tol, "not concave at {b:?}: {cross}");
        }
    }

    #[test]
    fn hold_front_is_the_closed_form() {
        let cfg = PointMassConfig::default();
        for p in grid2(11) {
            let f = &hold_front(&cfg, std::slice::from_ref(&p))[0];
            assert!((f[0] - 50.0 * (1.0 - p[1] * p[1])).abs() < 1e-9);
            assert!((f[1] - 50.0 * (1.0 - p[0] * p[0])).abs() < 1e-9);
            assert!((scalarised_upper_bound(&cfg, &p) - 50.0 * (1.0 - p[0] * p[1])).abs() < 1e-9);
        }
        assert_concave_front(&hold_front(&cfg, &grid2(51)), -1e-9);
    }

    #[test]
    fn upper_bound_holds_pointwise() {
        let cfg = PointMassConfig::default();
        let mut rng = Rng::seed_from_u64(4);
        for _ in 0..10_000 {
            let w: f64 = rng.random();
            let pref = [w, 1.0 - w];
            let p = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let r = step_reward(&cfg, p);
            assert!(dot(&pref, &r) <= scalarised_upper_bound(&cfg, &pref) / 50.0 + 1e-12);
            assert!(r.iter().all(|&v| (0.0..=1.0).contains(&v)));
        }
    }

    #[test]
    fn controller_front_is_concave_and_near_optimal() {
        let cfg = PointMassConfig::default();
        let prefs = grid2(21);
        let front = controller_front(&cfg, &prefs).unwrap();
        assert_concave_front(&front, 1e-9);
        for (p, g) in prefs.iter().zip(&front) {
            let bound = scalarised_upper_bound(&cfg, p);
            let got = dot(p, g);
            assert!(got <= bound + 1e-9);
            assert!(got >= 0.96 * bound, "ω {p:?}: {got} vs bound {bound}");
        }
        // Documented end points and midpoint.
        assert!((front[0][0] - 3.42).abs() < 0.05 && (front[0][1] - 48.51).abs() < 0.05);
        assert!((front[10][0] - 36.75).abs() < 0.05);
    }

    #[test]
    fn other_hold_points_score_worse() {
        let cfg = PointMassConfig::default();
        let ctl = PointMassController::new(cfg.clone(), 0.0).unwrap();
        let mut env = MoPointMass::new(cfg.clone()).unwrap();
        let mut rng = Rng::seed_from_u64(2);
        for p in grid2(6) {
            let best = dot(
                &p,
                &rollout_episode(&mut env, &ctl, &p, 0, &mut rng).vector_return(),
            );
            let star = hold_point(&cfg, &p);
            for k in 0..8 {
                let ang = k as f64 * std::f64::consts::FRAC_PI_4;
                let target = [star[0] + 0.25 * ang.cos(), star[1] + 0.25 * ang.sin()];
                let mut obs = env.reset(0);
                let mut ret = [0.0; 2];
                for _ in 0..cfg.horizon {
                    let s = env.step(&ctl.act_towards(&obs, target, &mut rng));
                    ret[0] += s.reward[0];
                    ret[1] += s.reward[1];
                    obs = s.obs;
                }
                assert!(
                    dot(&p, &ret) < best,
                    "target {target:?} beats hold point for {p:?}"
                );
            }
        }
    }

    #[test]
    fn walls_keep_state_bounded_and_actions_clip() {
        let mut env = MoPointMass::new(PointMassConfig::default()).unwrap();
        env.reset(0);
        let mut clipped = env.clone();
        for _ in 0..50 {
            let a = env.step(&[10.0, -10.0]);
            let b = clipped.step(&[1.0, -1.0]);
            assert_eq!(a, b);
            assert!(a.obs[0].abs() <= 2.0 && a.obs[1].abs() <= 2.0);
            assert!(a.reward.iter().all(|&r| r >= 0.0));
        }
        assert_eq!(env.state()[0], 2.0);
        assert_eq!(env.state()[2], 0.0);
    }

    #[test]
    fn reset_noise_is_seeded() {
        let cfg = PointMassConfig {
            reset_noise: 0.05,
            ..PointMassConfig::default()
        };
        let mut a = MoPointMass::new(cfg.clone()).unwrap();
        let mut b = MoPointMass::new(cfg).unwrap();
        assert_eq!(a.spec().id, "MO-PointMass-custom");
        let oa = a.reset(11);
        assert_eq!(oa, b.reset(11));
        assert_ne!(oa, b.reset(12));
        assert!((oa[1] - -1.0).abs() <= 0.05 && oa[1] != -1.0);
    }

    #[test]
    fn invalid_configs_are_rejected() {
        let bad = [
            PointMassConfig {
                horizon: 0,
                ..PointMassConfig::default()
            },
            PointMassConfig {
                goals: [[0.0, 0.0], [0.0, 0.0]],
                ..PointMassConfig::default()
            },
            PointMassConfig {
                start: [5.0, 0.0],
                ..PointMassConfig::default()
            },
        ];
        for c in bad {
            assert!(MoPointMass::new(c).is_err());
        }
        assert!(PointMassController::new(PointMassConfig::default(), f64::NAN).is_err());
    }
}
