//! Collecting datasets by running a behaviour policy on an environment.
//!
//! Trajectory i draws its preference and its policy noise from stream i of the master
//! seed and resets its environment with seed i of a second stream, so the dataset is the
//! same for the same seed whatever the number of threads. Attempts run in parallel in
//! batches; accepted trajectories are appended in attempt order.

use diffmorl_core::{PreferenceSampler, SeedStream};
use diffmorl_envs::{make_env, Policy};
use rayon::prelude::*;

use std::path::Path;

use diffmorl_core::OverwritePolicy;

use diffmorl_data::dataset::{Dataset, DatasetBuilder, DatasetMeta, TrajectoryRef};
use diffmorl_data::stream::{write_streamed, TrajectorySink, Written};
use diffmorl_data::DataError;

/// Which trajectories to collect.
#[derive(Debug, Clone)]
pub struct CollectConfig {
    /// Environment id (see `diffmorl_envs::env_ids`).
    pub env_id: String,
    /// Number of trajectories to keep.
    pub n_trajectories: usize,
    /// Master seed.
    pub seed: u64,
    /// Preference distribution given to the policy.
    pub sampler: PreferenceSampler,
    /// Label every trajectory with its normalised return R/ΣR instead of the sampled
    /// preference: what D4MORL does for its policies, and what the grid case study needs
    /// for a random policy that ignores the preference.
    pub label_from_return: bool,
    /// Give up after this many attempts per kept trajectory (when `accept` rejects).
    pub max_attempts_per_trajectory: usize,
}

impl CollectConfig {
    /// A configuration with the defaults: sampled preferences as labels, up to 1000
    /// attempts per kept trajectory.
    pub fn new(env_id: &str, n_trajectories: usize, seed: u64, sampler: PreferenceSampler) -> Self {
        Self {
            env_id: env_id.to_string(),
            n_trajectories,
            seed,
            sampler,
            label_from_return: false,
            max_attempts_per_trajectory: 1000,
        }
    }
}

struct Rollout {
    pref: Vec<f64>,
    obs: Vec<f32>,
    next: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f64>,
    term: Vec<bool>,
    ret: Vec<f64>,
}

fn rollout(cfg: &CollectConfig, policy: &dyn Policy, i: u64) -> Result<Rollout, DataError> {
    let mut env = make_env(&cfg.env_id).map_err(|e| DataError::Argument(e.to_string()))?;
    let spec = env.spec().clone();
    let mut rng = SeedStream::new(cfg.seed, "collect").rng(i);
    let env_seed = SeedStream::new(cfg.seed, "collect-env").seed(i);
    let pref = cfg
        .sampler
        .sample(&mut rng)
        .map_err(|e| DataError::Argument(e.to_string()))?;
    let mut r = Rollout {
        pref,
        obs: Vec::new(),
        next: Vec::new(),
        act: Vec::new(),
        rew: Vec::new(),
        term: Vec::new(),
        ret: vec![0.0; spec.n_objectives],
    };
    let mut obs = env.reset(env_seed);
    for t in 0..spec.max_episode_steps {
        let mut a = policy.act(&obs, &r.pref, t, &mut rng);
        // Store what the environment actually executes (D4MORL stores clipped actions).
        for (k, ak) in a.iter_mut().enumerate() {
            *ak = ak.clamp(spec.action_low[k], spec.action_high[k]);
        }
        let step = env.step(&a);
        r.obs.extend(obs.iter().map(|&x| x as f32));
        r.next.extend(step.obs.iter().map(|&x| x as f32));
        r.act.extend(a.iter().map(|&x| x as f32));
        r.rew.extend_from_slice(&step.reward);
        for (g, x) in r.ret.iter_mut().zip(&step.reward) {
            *g += x;
        }
        let done = step.terminated || step.truncated || t + 1 == spec.max_episode_steps;
        r.term.push(done);
        obs = step.obs;
        if done {
            break;
        }
    }
    if cfg.label_from_return {
        let s: f64 = r.ret.iter().sum();
        if s.is_nan() || s <= 0.0 || r.ret.iter().any(|&g| g < 0.0) {
            return Err(DataError::Argument(format!(
                "cannot label trajectory {i} by its normalised return {:?}: needs non-negative returns with a positive sum",
                r.ret
            )));
        }
        r.pref = r.ret.iter().map(|g| g / s).collect();
    }
    Ok(r)
}

/// `n` trajectories of `env_id`'s built-in behaviour policy with action noise `noise`, at
/// preferences drawn uniformly from the simplex with `seed`: the small datasets of tests
/// and examples (on MO-LQR, whose exact front is known).
pub fn behaviour_dataset(
    env_id: &str,
    n: usize,
    noise: f64,
    seed: u64,
) -> Result<Dataset, DataError> {
    let n_objectives = make_env(env_id)
        .map_err(|e| DataError::Argument(e.to_string()))?
        .spec()
        .n_objectives;
    let sampler = diffmorl_core::PreferenceSampler::new(
        diffmorl_core::SamplerKind::Uniform,
        diffmorl_core::PreferenceBounds::simplex(n_objectives),
    )
    .map_err(|e| DataError::Argument(e.to_string()))?;
    let policy = diffmorl_envs::behaviour_policy(env_id, noise)
        .map_err(|e| DataError::Argument(e.to_string()))?;
    collect(
        &CollectConfig::new(env_id, n, seed, sampler),
        policy.as_ref(),
        None,
        &|_| {},
    )
}

/// A filter on a trajectory's vector return (`true` keeps it).
pub type ReturnFilter<'a> = &'a (dyn Fn(&[f64]) -> bool + Sync);

/// Collects `cfg.n_trajectories` trajectories of `policy`, keeping those whose vector
/// return satisfies `accept` (all if `None`). `progress` is called with the number of
/// trajectories kept so far.
pub fn collect(
    cfg: &CollectConfig,
    policy: &dyn Policy,
    accept: Option<ReturnFilter<'_>>,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Dataset, DataError> {
    let mut builder = DatasetBuilder::new(collection_meta(cfg)?);
    collect_into(cfg, policy, accept, progress, &mut builder)?;
    builder.finish()
}

/// [`collect`] straight into the file `path` (format by extension), written as the
/// trajectories come: memory stays bounded by one batch of rollouts whatever
/// `cfg.n_trajectories` is, and the file equals the one [`diffmorl_data::save`] writes for
/// [`collect`]'s dataset.
pub fn collect_to_file(
    cfg: &CollectConfig,
    policy: &dyn Policy,
    accept: Option<ReturnFilter<'_>>,
    progress: &(dyn Fn(usize) + Sync),
    path: &Path,
    overwrite: OverwritePolicy,
) -> Result<Written, DataError> {
    let meta = collection_meta(cfg)?;
    write_streamed(path, &meta, overwrite, |sink| {
        collect_into(cfg, policy, accept, progress, sink)
    })
}

/// The description of the dataset `cfg` collects (task, dimensions, objective names).
pub fn collection_meta(cfg: &CollectConfig) -> Result<DatasetMeta, DataError> {
    if cfg.n_trajectories == 0 {
        return Err(DataError::Argument("asked for 0 trajectories".into()));
    }
    let env = make_env(&cfg.env_id).map_err(|e| DataError::Argument(e.to_string()))?;
    let spec = env.spec().clone();
    if cfg.sampler.n_objectives() != spec.n_objectives {
        return Err(DataError::Argument(format!(
            "preference sampler has {} objectives but {} has {}",
            cfg.sampler.n_objectives(),
            spec.id,
            spec.n_objectives
        )));
    }
    let mut meta = DatasetMeta::new(spec.obs_dim, spec.act_dim, spec.n_objectives);
    meta.env_id = Some(spec.id.clone());
    meta.objective_names = spec.objective_names.clone();
    Ok(meta)
}

/// [`collect`] into any sink (in order of attempts), for the in-memory and the streamed
/// datasets alike.
pub fn collect_into(
    cfg: &CollectConfig,
    policy: &dyn Policy,
    accept: Option<ReturnFilter<'_>>,
    progress: &(dyn Fn(usize) + Sync),
    builder: &mut dyn TrajectorySink,
) -> Result<(), DataError> {
    collection_meta(cfg)?;
    let max_attempts = cfg
        .n_trajectories
        .saturating_mul(cfg.max_attempts_per_trajectory.max(1));
    let batch = (rayon::current_num_threads() * 64).max(64);
    let mut next_attempt = 0usize;
    while builder.len() < cfg.n_trajectories {
        if next_attempt >= max_attempts {
            return Err(DataError::Argument(format!(
                "kept only {} of {} trajectories after {max_attempts} attempts: the acceptance filter is too strict",
                builder.len(),
                cfg.n_trajectories
            )));
        }
        let need = cfg.n_trajectories - builder.len();
        let size = if accept.is_some() {
            batch
        } else {
            need.min(batch)
        };
        let end = (next_attempt + size).min(max_attempts);
        let rollouts: Vec<Result<Rollout, DataError>> = (next_attempt..end)
            .into_par_iter()
            .map(|i| rollout(cfg, policy, i as u64))
            .collect();
        next_attempt = end;
        for r in rollouts {
            let r = r?;
            if accept.is_some_and(|f| !f(&r.ret)) {
                continue;
            }
            builder.push(TrajectoryRef {
                preference: &r.pref,
                observations: &r.obs,
                next_observations: &r.next,
                actions: &r.act,
                raw_rewards: &r.rew,
                terminals: &r.term,
            })?;
            if builder.len() == cfg.n_trajectories {
                break;
            }
        }
        progress(builder.len());
    }
    Ok(())
}
