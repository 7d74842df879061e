//! Batched rollouts: every preference of the grid in one [`VecEnv`].

use diffmorl_core::SeedStream;
use diffmorl_envs::VecEnv;

use crate::{Agent, EvalError};

/// Progress of a rollout: episode index, environment step, environments still running.
#[derive(Debug, Clone, Copy)]
pub struct RolloutProgress {
    /// Episode (0-based) of `episodes`.
    pub episode: usize,
    /// Environment step within the episode.
    pub step: usize,
    /// Environments not yet done.
    pub running: usize,
    /// Batch size.
    pub total: usize,
}

/// The seeds of episode `episode` of an evaluation with base seed `seed` over `n`
/// preferences: one environment seed per preference and the agent's seed. Outside
/// callers (the Python package) use it to reproduce `diffmorl eval` exactly.
pub fn episode_seeds(seed: u64, n: usize, episode: usize) -> (Vec<u64>, u64) {
    let env = SeedStream::new(seed, "eval-env");
    let seeds = (0..n).map(|i| env.seed((episode * n + i) as u64)).collect();
    (
        seeds,
        SeedStream::new(seed, "eval-agent").seed(episode as u64),
    )
}

/// Runs `episodes` episodes per preference of `prefs` on `env_id` and returns, per
/// preference, the mean undiscounted return vector over its episodes. Environment `i` of
/// episode `e` resets with seed `SeedStream(seed, "eval-env").seed(e·n + i)`.
pub fn run_episodes(
    agent: &mut dyn Agent,
    env_id: &str,
    prefs: &[Vec<f64>],
    seed: u64,
    episodes: usize,
    progress: &mut dyn FnMut(RolloutProgress),
) -> Result<Vec<Vec<f64>>, EvalError> {
    let n = prefs.len();
    if n == 0 || episodes == 0 {
        return Err(EvalError::Invalid(
            "need at least one preference and one episode".into(),
        ));
    }
    let mut envs = VecEnv::new(env_id, n)?;
    let spec = envs.spec().clone();
    for (i, p) in prefs.iter().enumerate() {
        diffmorl_core::validate_preference(p, spec.n_objectives)
            .map_err(|e| EvalError::Invalid(format!("preference {i}: {e}")))?;
    }
    let (obs_dim, act_dim, n_obj) = (spec.obs_dim, spec.act_dim, spec.n_objectives);
    let mut sum = vec![vec![0.0; n_obj]; n];
    let mut actions = vec![0.0; n * act_dim];
    for e in 0..episodes {
        let (seeds, agent_seed) = episode_seeds(seed, n, e);
        envs.reset(&seeds);
        agent.reset(prefs, agent_seed).map_err(EvalError::Agent)?;
        let mut step = 0;
        while !envs.all_done() {
            let active: Vec<usize> = (0..n).filter(|&i| !envs.done()[i]).collect();
            let mut obs = Vec::with_capacity(active.len() * obs_dim);
            for &i in &active {
                obs.extend_from_slice(envs.observation(i));
            }
            let a = agent.act(&active, &obs).map_err(EvalError::Agent)?;
            if a.len() != active.len() * act_dim {
                return Err(EvalError::Invalid(format!(
                    "agent returned {} action values for {} environments × {act_dim}",
                    a.len(),
                    active.len()
                )));
            }
            if let Some(k) = a.iter().position(|v| !v.is_finite()) {
                return Err(EvalError::Invalid(format!(
                    "agent returned a non-finite action ({}) for environment {}",
                    a[k],
                    active[k / act_dim]
                )));
            }
            for (k, &i) in active.iter().enumerate() {
                actions[i * act_dim..(i + 1) * act_dim]
                    .copy_from_slice(&a[k * act_dim..(k + 1) * act_dim]);
            }
            envs.step(&actions);
            let rewards: Vec<f64> = active
                .iter()
                .flat_map(|&i| {
                    envs.last_rewards()[i * n_obj..(i + 1) * n_obj]
                        .iter()
                        .copied()
                })
                .collect();
            agent.observe(&active, &rewards);
            step += 1;
            progress(RolloutProgress {
                episode: e,
                step,
                running: (0..n).filter(|&i| !envs.done()[i]).count(),
                total: n,
            });
        }
        for (i, s) in sum.iter_mut().enumerate() {
            for (sk, rk) in s.iter_mut().zip(envs.return_of(i)) {
                *sk += rk;
            }
        }
    }
    Ok(sum
        .into_iter()
        .map(|s| s.into_iter().map(|v| v / episodes as f64).collect())
        .collect())
}
