//! Batched rollouts: every preference of the grid in one [`VecEnv`].

use diffmorl_core::SeedStream;
use diffmorl_envs::VecEnv;

use crate::{Agent, EvalError};

/// Most environments one rollout batch holds unless asked otherwise: more preferences
/// than this are run in batches of this size, one after another, so that an evaluation's
/// memory is bounded by the batch and not by the grid. Above the default grids (501 and
/// 325 preferences), which therefore run in one batch.
pub const DEFAULT_BATCH: usize = 1024;

/// Progress of a rollout: episode index, batch, environment step, environments still
/// running.
#[derive(Debug, Clone, Copy)]
pub struct RolloutProgress {
    /// Episode (0-based) of `episodes`.
    pub episode: usize,
    /// Batch (0-based) of `batches` within the episode.
    pub batch: usize,
    /// Batches per episode (1 unless there are more preferences than the batch size).
    pub batches: usize,
    /// Environment step within the episode; 0 once the batch's environments are reset,
    /// before the first action.
    pub step: usize,
    /// Environments of this batch not yet done (0: the batch is finished).
    pub running: usize,
    /// Environments in this batch.
    pub total: usize,
}

/// The seeds of episode `episode` of an evaluation with base seed `seed` over `n`
/// preferences: one environment seed per preference and the agent's seed. Outside
/// callers (the Python package) use it to reproduce `diffmorl eval` exactly.
pub fn episode_seeds(seed: u64, n: usize, episode: usize) -> (Vec<u64>, u64) {
    batch_seeds(seed, n, episode, 0, 0..n)
}

/// The seeds of batch `batch` (preferences `range` of `n`) of episode `episode`: the
/// environment seeds are those of [`episode_seeds`] whatever the batch size (environment
/// `i` keeps seed `e·n + i`); the agent's seed is [`episode_seeds`]' for batch 0 and its
/// own for each later batch, so that no two batches draw the same planning noise.
pub fn batch_seeds(
    seed: u64,
    n: usize,
    episode: usize,
    batch: usize,
    range: std::ops::Range<usize>,
) -> (Vec<u64>, u64) {
    let env = SeedStream::new(seed, "eval-env");
    let seeds = range.map(|i| env.seed((episode * n + i) as u64)).collect();
    let agent = if batch == 0 {
        SeedStream::new(seed, "eval-agent")
    } else {
        SeedStream::new(seed, &format!("eval-agent/batch-{batch}"))
    };
    (seeds, agent.seed(episode as u64))
}

/// [`run_episodes_in_batches`] with batches of [`DEFAULT_BATCH`].
pub fn run_episodes(
    agent: &mut dyn Agent,
    env_id: &str,
    prefs: &[Vec<f64>],
    seed: u64,
    episodes: usize,
    progress: &mut dyn FnMut(RolloutProgress),
) -> Result<Vec<Vec<f64>>, EvalError> {
    run_episodes_in_batches(
        agent,
        env_id,
        prefs,
        seed,
        episodes,
        DEFAULT_BATCH,
        progress,
    )
}

/// Runs `episodes` episodes per preference of `prefs` on `env_id`, at most `batch`
/// environments at a time, and returns, per preference, the mean undiscounted return
/// vector over its episodes. Environment `i` of episode `e` resets with seed
/// `SeedStream(seed, "eval-env").seed(e·n + i)` whatever the batch size; the agent is
/// reset once per batch with [`batch_seeds`]' agent seed.
pub fn run_episodes_in_batches(
    agent: &mut dyn Agent,
    env_id: &str,
    prefs: &[Vec<f64>],
    seed: u64,
    episodes: usize,
    batch: usize,
    progress: &mut dyn FnMut(RolloutProgress),
) -> Result<Vec<Vec<f64>>, EvalError> {
    let n = prefs.len();
    if n == 0 || episodes == 0 || batch == 0 {
        return Err(EvalError::Invalid(
            "need at least one preference, one episode and a batch of at least one".into(),
        ));
    }
    let spec = diffmorl_envs::make_env(env_id)?.spec().clone();
    for (i, p) in prefs.iter().enumerate() {
        diffmorl_core::validate_preference(p, spec.n_objectives)
            .map_err(|e| EvalError::Invalid(format!("preference {i}: {e}")))?;
    }
    let batches = n.div_ceil(batch);
    let mut sum = vec![vec![0.0; spec.n_objectives]; n];
    for e in 0..episodes {
        for b in 0..batches {
            let range = b * batch..n.min((b + 1) * batch);
            let (seeds, agent_seed) = batch_seeds(seed, n, e, b, range.clone());
            let returns = run_batch(
                agent,
                env_id,
                &prefs[range.clone()],
                &seeds,
                agent_seed,
                &mut |step, running, total| {
                    progress(RolloutProgress {
                        episode: e,
                        batch: b,
                        batches,
                        step,
                        running,
                        total,
                    })
                },
            )?;
            for (s, r) in sum[range].iter_mut().zip(returns) {
                for (sk, rk) in s.iter_mut().zip(r) {
                    *sk += rk;
                }
            }
        }
    }
    Ok(sum
        .into_iter()
        .map(|s| s.into_iter().map(|v| v / episodes as f64).collect())
        .collect())
}

/// One episode of one batch: environment `i` conditioned on `prefs[i]` and reset with
/// `seeds[i]`; returns each environment's undiscounted return vector.
/// `progress(step, running, total)` sees the reset (step 0) and every step.
fn run_batch(
    agent: &mut dyn Agent,
    env_id: &str,
    prefs: &[Vec<f64>],
    seeds: &[u64],
    agent_seed: u64,
    progress: &mut dyn FnMut(usize, usize, usize),
) -> Result<Vec<Vec<f64>>, EvalError> {
    let n = prefs.len();
    let mut envs = VecEnv::new(env_id, n)?;
    let spec = envs.spec().clone();
    let (obs_dim, act_dim, n_obj) = (spec.obs_dim, spec.act_dim, spec.n_objectives);
    let mut actions = vec![0.0; n * act_dim];
    envs.reset(seeds);
    progress(0, n, n);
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
        progress(step, (0..n).filter(|&i| !envs.done()[i]).count(), n);
    }
    Ok((0..n).map(|i| envs.return_of(i).to_vec()).collect())
}
