//! Multi-objective environments for diffmorl.
//!
//! - [`MoEnv`]: the environment trait (reset with a seed, step with a continuous action,
//!   vector reward). Object safe, so the registry can hand out `Box<dyn MoEnv>` for the
//!   built-in tasks and the MuJoCo tasks alike.
//! - [`make_env`] / [`env_ids`]: the registry of environment ids.
//! - [`VecEnv`]: many copies stepped in parallel (one per evaluated preference), with
//!   per-environment undiscounted return vectors.
//! - Built-in tasks that need no physics library:
//!   - [`lqr`]: `MO-LQR-2obj` and `MO-LQR-3obj`, with the exact Riccati solution, so the true
//!     Pareto front and the optimal action for every preference are known;
//!   - [`grid`]: `MO-Grid`, the grid-navigation case study of the paper (§5.2);
//!   - [`point_mass`]: `MO-PointMass`, a small continuous-control task with a concave front.
//! - [`policy`]: behaviour policies for dataset collection ([`Policy`], [`behaviour_policy`])
//!   and a single-episode rollout helper.
//! - `mujoco` (cargo feature `mujoco`): the six D4MORL MuJoCo tasks on MuJoCo 3.17 through
//!   `mujoco-rs`, with the project's own MJCF models.
//!
//! Everything is deterministic given the seeds passed to [`MoEnv::reset`] and to the
//! policies' generators; nothing reads global randomness.

#![warn(missing_docs)]

pub mod grid;
mod linalg;
pub mod lqr;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod point_mass;
pub mod policy;
pub mod vec_env;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use grid::{GridConfig, GridGoalPolicy, GridRandomPolicy, MoGrid};
pub use lqr::{LqrPolicy, LqrSolution, MoLqr, MoLqrConfig};
pub use point_mass::{MoPointMass, PointMassConfig, PointMassController};
pub use policy::{behaviour_policy, rollout_episode, Episode, Policy};
pub use vec_env::VecEnv;

/// Static description of a task: dimensions, bounds, objectives and evaluation constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Registry id, e.g. `"MO-LQR-2obj"`.
    pub id: String,
    /// Length of an observation vector.
    pub obs_dim: usize,
    /// Length of an action vector.
    pub act_dim: usize,
    /// Per-dimension lower action bound; [`MoEnv::step`] clips to it.
    pub action_low: Vec<f64>,
    /// Per-dimension upper action bound; [`MoEnv::step`] clips to it.
    pub action_high: Vec<f64>,
    /// Number of objectives (length of every reward vector).
    pub n_objectives: usize,
    /// One short name per objective, in reward order.
    pub objective_names: Vec<String>,
    /// Episodes are truncated after this many steps.
    pub max_episode_steps: usize,
    /// The task's documented hypervolume reference point (one value per objective).
    /// Return vectors are compared against it by the metrics; see each task's docs for why
    /// its value was chosen.
    pub hv_reference: Vec<f64>,
}

impl EnvSpec {
    /// Clips `action` to the bounds into `out` (both of length `act_dim`).
    ///
    /// NaN stays NaN on purpose: a planner that emits NaN should show up as NaN returns,
    /// not be silently turned into a valid action.
    pub fn clip_action_into(&self, action: &[f64], out: &mut [f64]) {
        assert_eq!(
            action.len(),
            self.act_dim,
            "{}: action has {} components, expected {}",
            self.id,
            action.len(),
            self.act_dim
        );
        for (((o, &a), &lo), &hi) in out
            .iter_mut()
            .zip(action)
            .zip(&self.action_low)
            .zip(&self.action_high)
        {
            *o = a.clamp(lo, hi);
        }
    }

    /// Clips `action` to the bounds, returning a new vector.
    pub fn clip_action(&self, action: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.act_dim];
        self.clip_action_into(action, &mut out);
        out
    }
}

/// The outcome of one environment step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Vector reward of the step (length `n_objectives`).
    pub reward: Vec<f64>,
    /// The episode reached a terminal state of the task (no bootstrapping past it).
    pub terminated: bool,
    /// The episode hit `max_episode_steps`. Set whenever the limit is reached, even when
    /// `terminated` is also set (Gymnasium's `TimeLimit` convention).
    pub truncated: bool,
}

/// End-of-step flags, returned by the allocation-free [`MoEnv::step_into`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepStatus {
    /// See [`Step::terminated`].
    pub terminated: bool,
    /// See [`Step::truncated`].
    pub truncated: bool,
}

impl StepStatus {
    /// The episode is over (terminated or truncated).
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A multi-objective environment with continuous (box) actions.
///
/// Contract shared by every implementation:
/// - `reset(seed)` fully determines the episode together with the actions: the same seed
///   and the same actions give bit-identical observations and rewards;
/// - `step` clips the action to `spec().action_low..=action_high` before using it;
/// - `truncated` is set on the step that reaches `spec().max_episode_steps`;
/// - stepping after the episode ended is allowed but meaningless (the dynamics simply go
///   on); [`VecEnv`] never does it.
///
/// The trait is object safe (`Box<dyn MoEnv>`), and `Send` so copies can be stepped on
/// rayon's worker threads.
pub trait MoEnv: Send {
    /// The task's static description.
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode and returns its first observation.
    fn reset(&mut self, seed: u64) -> Vec<f64>;

    /// Applies `action` (clipped to the bounds) and returns the result.
    ///
    /// # Panics
    /// If `action.len() != spec().act_dim`.
    fn step(&mut self, action: &[f64]) -> Step;

    /// Like [`MoEnv::reset`] but writes the observation into `obs` (length `obs_dim`).
    /// The built-in tasks override it so batched evaluation does not allocate.
    fn reset_into(&mut self, seed: u64, obs: &mut [f64]) {
        let first = self.reset(seed);
        obs.copy_from_slice(&first);
    }

    /// Like [`MoEnv::step`] but writes the observation and reward into caller buffers
    /// (lengths `obs_dim` and `n_objectives`). The built-in tasks override it so batched
    /// evaluation does not allocate.
    fn step_into(&mut self, action: &[f64], obs: &mut [f64], reward: &mut [f64]) -> StepStatus {
        let step = self.step(action);
        obs.copy_from_slice(&step.obs);
        reward.copy_from_slice(&step.reward);
        StepStatus {
            terminated: step.terminated,
            truncated: step.truncated,
        }
    }
}

/// [`MoEnv::reset`] for tasks that implement the allocation-free [`MoEnv::reset_into`]:
/// allocates the first observation and fills it through it.
pub fn reset_with_buffers<E: MoEnv + ?Sized>(env: &mut E, seed: u64) -> Vec<f64> {
    let mut obs = vec![0.0; env.spec().obs_dim];
    env.reset_into(seed, &mut obs);
    obs
}

/// [`MoEnv::step`] for tasks that implement the allocation-free [`MoEnv::step_into`]:
/// allocates the observation and reward of one step and fills them through it.
pub fn step_with_buffers<E: MoEnv + ?Sized>(env: &mut E, action: &[f64]) -> Step {
    let mut obs = vec![0.0; env.spec().obs_dim];
    let mut reward = vec![0.0; env.spec().n_objectives];
    let s = env.step_into(action, &mut obs, &mut reward);
    Step {
        obs,
        reward,
        terminated: s.terminated,
        truncated: s.truncated,
    }
}

/// Errors of this crate.
#[derive(Debug, Error)]
pub enum EnvError {
    /// The id is not in the registry.
    #[error("unknown environment '{id}'; known ids: {}", known.join(", "))]
    UnknownEnv {
        /// The id asked for.
        id: String,
        /// Every id the registry knows.
        known: Vec<String>,
    },
    /// The environment exists but this crate has no behaviour policy for it (the MuJoCo
    /// tasks use PGMORL's policies, loaded by the data crate).
    #[error("no built-in behaviour policy for environment '{id}'")]
    NoBehaviourPolicy {
        /// The id asked for.
        id: String,
    },
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// A preference vector is not on the simplex.
    #[error(transparent)]
    Preference(#[from] diffmorl_core::PreferenceError),
    /// Copies given to a [`VecEnv`] do not share dimensions.
    #[error("environments do not match: {0}")]
    Mismatch(String),
}

/// Builds an environment with its default configuration.
pub type MakeEnvFn = fn() -> Result<Box<dyn MoEnv>, EnvError>;

/// Builds a behaviour policy for a given action-noise level.
pub type MakePolicyFn = fn(f64) -> Result<Box<dyn Policy>, EnvError>;

/// A registry entry: how to build an environment and, where one exists, its behaviour
/// policy.
#[derive(Clone, Copy)]
pub struct EnvEntry {
    /// The id accepted by [`make_env`].
    pub id: &'static str,
    /// Builds the environment with its default configuration.
    pub make: MakeEnvFn,
    /// Builds the built-in behaviour policy with the given action-noise level
    /// (see [`behaviour_policy`]); `None` where the data crate supplies the policies.
    pub behaviour: Option<MakePolicyFn>,
}

impl std::fmt::Debug for EnvEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnvEntry")
            .field("id", &self.id)
            .field("has_behaviour", &self.behaviour.is_some())
            .finish()
    }
}

/// Every registered environment. The built-in tasks come first; with the cargo feature
/// `mujoco`, the six D4MORL tasks follow ([`mujoco`]). This is the one place to extend.
pub fn registry() -> Vec<EnvEntry> {
    #[allow(unused_mut)]
    let mut entries = vec![
        lqr::entry_2obj(),
        lqr::entry_3obj(),
        grid::entry(),
        point_mass::entry(),
    ];
    #[cfg(feature = "mujoco")]
    entries.extend(mujoco::entries());
    entries
}

/// The ids accepted by [`make_env`], in registry order.
pub fn env_ids() -> Vec<&'static str> {
    registry().into_iter().map(|e| e.id).collect()
}

/// The tasks that need no physics library (the ones with a built-in behaviour policy),
/// for tests that run every such task.
#[cfg(test)]
pub(crate) fn builtin_ids() -> Vec<&'static str> {
    registry()
        .into_iter()
        .filter(|e| e.behaviour.is_some())
        .map(|e| e.id)
        .collect()
}

pub(crate) fn find_entry(id: &str) -> Result<EnvEntry, EnvError> {
    let entries = registry();
    entries
        .iter()
        .find(|e| e.id == id)
        .copied()
        .ok_or_else(|| EnvError::UnknownEnv {
            id: id.to_string(),
            known: entries.iter().map(|e| e.id.to_string()).collect(),
        })
}

/// Builds the environment registered as `id` with its default configuration.
///
/// # Errors
/// [`EnvError::UnknownEnv`] (listing the known ids) if `id` is not registered.
pub fn make_env(id: &str) -> Result<Box<dyn MoEnv>, EnvError> {
    (find_entry(id)?.make)()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_ids_are_unique_and_buildable() {
        let ids = env_ids();
        assert_eq!(
            ids[..4],
            ["MO-LQR-2obj", "MO-LQR-3obj", "MO-Grid", "MO-PointMass"]
        );
        assert_eq!(ids.len(), if cfg!(feature = "mujoco") { 10 } else { 4 });
        for id in &ids {
            let env = make_env(id).unwrap();
            assert_eq!(env.spec().id, *id);
        }
        let mut sorted = ids.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), ids.len());
    }

    #[test]
    fn unknown_id_lists_known_ids() {
        let err = make_env("MO-Nope").err().unwrap();
        let msg = err.to_string();
        assert!(msg.contains("MO-Nope"), "{msg}");
        for id in env_ids() {
            assert!(msg.contains(id), "{msg} lacks {id}");
        }
    }

    #[test]
    fn specs_are_consistent() {
        for id in env_ids() {
            let env = make_env(id).unwrap();
            let s = env.spec();
            assert_eq!(s.action_low.len(), s.act_dim, "{id}");
            assert_eq!(s.action_high.len(), s.act_dim, "{id}");
            assert!(s.action_low.iter().zip(&s.action_high).all(|(l, h)| l < h));
            assert!(s.action_low.iter().all(|v| v.is_finite()), "{id}");
            assert!(s.action_high.iter().all(|v| v.is_finite()), "{id}");
            assert_eq!(s.objective_names.len(), s.n_objectives, "{id}");
            assert_eq!(s.hv_reference.len(), s.n_objectives, "{id}");
            assert!(s.max_episode_steps > 0);
            let json = serde_json::to_string(s).unwrap();
            let back: EnvSpec = serde_json::from_str(&json).unwrap();
            assert_eq!(&back, s);
        }
    }

    #[test]
    fn truncation_at_max_steps_and_step_determinism() {
        for id in env_ids() {
            let mut a = make_env(id).unwrap();
            let mut b = make_env(id).unwrap();
            let spec = a.spec().clone();
            assert_eq!(a.reset(42), b.reset(42));
            for t in 0..spec.max_episode_steps {
                // A fixed, in-bounds but non-trivial action sequence.
                let act: Vec<f64> = (0..spec.act_dim)
                    .map(|d| {
                        let frac = ((t * 7 + d * 3) % 11) as f64 / 10.0;
                        spec.action_low[d] + frac * (spec.action_high[d] - spec.action_low[d])
                    })
                    .collect();
                let sa = a.step(&act);
                let sb = b.step(&act);
                assert_eq!(sa, sb, "{id} step {t}");
                assert_eq!(sa.obs.len(), spec.obs_dim);
                assert_eq!(sa.reward.len(), spec.n_objectives);
                assert_eq!(
                    sa.truncated,
                    t + 1 == spec.max_episode_steps,
                    "{id} step {t}"
                );
                assert!(sa.obs.iter().chain(&sa.reward).all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn clip_action_clips_and_keeps_nan() {
        let env = make_env("MO-PointMass").unwrap();
        let c = env.spec().clip_action(&[3.0, -0.5]);
        assert_eq!(c, vec![1.0, -0.5]);
        let c = env.spec().clip_action(&[f64::NAN, -7.0]);
        assert!(c[0].is_nan());
        assert_eq!(c[1], -1.0);
    }
}
