//! Behaviour policies for dataset collection, and a single-episode rollout helper.
//!
//! Policies are preference conditioned and draw all their randomness from the generator
//! they are handed, so a collector can give each trajectory its own
//! [`diffmorl_core::SeedStream`] generator and stay deterministic under any thread count.

use diffmorl_core::seed::Rng;

use crate::{find_entry, EnvError, MoEnv, StepStatus};

/// A preference-conditioned (possibly stochastic) policy.
///
/// `Sync` so one policy can act for many environments on rayon's threads at once.
pub trait Policy: Sync {
    /// The action for observation `obs` under preference `pref` at step `t` of the
    /// episode (0-based), drawing any noise from `rng`.
    fn act(&self, obs: &[f64], pref: &[f64], t: usize, rng: &mut Rng) -> Vec<f64>;
}

impl<P: Policy + ?Sized> Policy for Box<P> {
    fn act(&self, obs: &[f64], pref: &[f64], t: usize, rng: &mut Rng) -> Vec<f64> {
        (**self).act(obs, pref, t, rng)
    }
}

impl<P: Policy + ?Sized> Policy for &P {
    fn act(&self, obs: &[f64], pref: &[f64], t: usize, rng: &mut Rng) -> Vec<f64> {
        (**self).act(obs, pref, t, rng)
    }
}

/// The built-in behaviour policy of a task:
///
/// - `MO-LQR-*`: the exact time-varying Riccati policy plus Gaussian action noise of std
///   `noise` (action units; the optimal actions are of order 1–10);
/// - `MO-Grid`: the paper's uniform random policy (`noise` is validated but has nothing
///   to modulate);
/// - `MO-PointMass`: the PD hold-point controller plus Gaussian noise of std `noise`
///   (the force range is [−1, 1]).
///
/// Every action is clipped to the task's bounds, so recorded actions are applied ones.
///
/// # Errors
/// Unknown id, a registered task without a built-in policy (the MuJoCo tasks, whose
/// PGMORL policies the data crate loads), or a negative / non-finite `noise`.
pub fn behaviour_policy(env_id: &str, noise: f64) -> Result<Box<dyn Policy>, EnvError> {
    let entry = find_entry(env_id)?;
    let make = entry.behaviour.ok_or_else(|| EnvError::NoBehaviourPolicy {
        id: env_id.to_string(),
    })?;
    make(noise)
}

pub(crate) fn check_noise(noise: f64) -> Result<(), EnvError> {
    if noise.is_finite() && noise >= 0.0 {
        Ok(())
    } else {
        Err(EnvError::InvalidConfig(format!(
            "action noise {noise} must be finite and ≥ 0"
        )))
    }
}

/// One recorded episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// `T + 1` observations: the reset observation, then one after every step (so
    /// `observations[t + 1]` is the next observation of step `t`).
    pub observations: Vec<Vec<f64>>,
    /// `T` actions as applied, i.e. after clipping to the bounds.
    pub actions: Vec<Vec<f64>>,
    /// `T` vector rewards.
    pub rewards: Vec<Vec<f64>>,
    /// The last step reached a terminal state.
    pub terminated: bool,
    /// The last step hit the step limit.
    pub truncated: bool,
}

impl Episode {
    /// Number of steps `T`.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True for an episode of zero steps.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Undiscounted vector return `Σ_t r_t`.
    pub fn vector_return(&self) -> Vec<f64> {
        let n = self.rewards.first().map_or(0, Vec::len);
        let mut ret = vec![0.0; n];
        for r in &self.rewards {
            for (g, v) in ret.iter_mut().zip(r) {
                *g += v;
            }
        }
        ret
    }
}

/// Runs one episode of `policy` under preference `pref` from `env.reset(reset_seed)`
/// until it terminates or is truncated, drawing policy noise from `rng`.
pub fn rollout_episode(
    env: &mut dyn MoEnv,
    policy: &dyn Policy,
    pref: &[f64],
    reset_seed: u64,
    rng: &mut Rng,
) -> Episode {
    let spec = env.spec().clone();
    let mut obs = env.reset(reset_seed);
    let mut ep = Episode {
        observations: Vec::with_capacity(spec.max_episode_steps + 1),
        actions: Vec::with_capacity(spec.max_episode_steps),
        rewards: Vec::with_capacity(spec.max_episode_steps),
        terminated: false,
        truncated: false,
    };
    let mut next = vec![0.0; spec.obs_dim];
    let mut status = StepStatus::default();
    let mut t = 0;
    while !status.done() {
        let action = spec.clip_action(&policy.act(&obs, pref, t, rng));
        let mut reward = vec![0.0; spec.n_objectives];
        status = env.step_into(&action, &mut next, &mut reward);
        ep.observations
            .push(std::mem::replace(&mut obs, next.clone()));
        ep.actions.push(action);
        ep.rewards.push(reward);
        t += 1;
    }
    ep.observations.push(obs);
    ep.terminated = status.terminated;
    ep.truncated = status.truncated;
    ep
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::make_env;
    use rand::SeedableRng;

    #[test]
    fn every_builtin_has_a_behaviour_policy() {
        for id in crate::builtin_ids() {
            let pol = behaviour_policy(id, 0.3).unwrap();
            let mut env = make_env(id).unwrap();
            let spec = env.spec().clone();
            let pref = vec![1.0 / spec.n_objectives as f64; spec.n_objectives];
            let mut rng = Rng::seed_from_u64(1);
            let ep = rollout_episode(env.as_mut(), &pol, &pref, 0, &mut rng);
            assert_eq!(ep.len(), spec.max_episode_steps, "{id}");
            assert_eq!(ep.observations.len(), ep.len() + 1);
            assert!(ep.truncated);
            for a in &ep.actions {
                assert_eq!(a.len(), spec.act_dim);
                for ((v, lo), hi) in a.iter().zip(&spec.action_low).zip(&spec.action_high) {
                    assert!(v >= lo && v <= hi);
                }
            }
        }
        assert!(matches!(
            behaviour_policy("nope", 0.0),
            Err(EnvError::UnknownEnv { .. })
        ));
        assert!(behaviour_policy("MO-LQR-2obj", -0.1).is_err());
        assert!(behaviour_policy("MO-Grid", f64::INFINITY).is_err());
    }

    #[test]
    fn rollouts_are_deterministic_per_seed() {
        for id in crate::builtin_ids() {
            let pol = behaviour_policy(id, 0.5).unwrap();
            let mut env = make_env(id).unwrap();
            let n = env.spec().n_objectives;
            let pref = vec![1.0 / n as f64; n];
            let a = rollout_episode(env.as_mut(), &pol, &pref, 7, &mut Rng::seed_from_u64(3));
            let b = rollout_episode(env.as_mut(), &pol, &pref, 7, &mut Rng::seed_from_u64(3));
            let c = rollout_episode(env.as_mut(), &pol, &pref, 7, &mut Rng::seed_from_u64(4));
            assert_eq!(a, b, "{id}");
            assert_ne!(
                a.actions, c.actions,
                "{id}: noise did not depend on the seed"
            );
        }
    }
}
