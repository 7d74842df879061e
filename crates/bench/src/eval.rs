//! The cost of a full evaluation: a trained planner plans for every preference at once and
//! the environments step, for a fixed number of decisions. An episode that ends is restarted
//! so that the batch stays full (the cost an agent whose episodes all last `steps` would
//! have).

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use diffmorl_diffusion::{SampleOptions, Sampler};
use diffmorl_eval::Agent;
use diffmorl_planner::PlanProfile;
use rayon::prelude::*;
use serde::Serialize;

use crate::BenchError;

/// What `bench eval` runs.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Run directory of a trained DiffMORL planner (its task is the one stepped).
    pub run: PathBuf,
    /// Preferences planned together (one environment each).
    pub prefs: usize,
    /// Decisions per environment (D4MORL episodes: 500).
    pub steps: usize,
    /// `cpu`, `cuda` or `cuda:N`.
    pub device: String,
    /// libtorch intra-op threads (`None`: libtorch's choice).
    pub threads: Option<i32>,
    /// Another sampler than the run's (`None`: the run's).
    pub sampler: Option<Sampler>,
    /// Another guidance scale than the run's (`None`: the run's).
    pub guidance: Option<f64>,
}

/// Where the time went.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Task.
    pub env: String,
    /// Preferences (environments).
    pub prefs: usize,
    /// Decisions per environment.
    pub steps: usize,
    /// Wall seconds in all.
    pub seconds: f64,
    /// Seconds in the planner.
    pub planning_s: f64,
    /// Seconds stepping the environments (and restarting them).
    pub environments_s: f64,
    /// Episodes that ended before the last decision and were restarted.
    pub restarted: u64,
    /// The sampler and guidance the plans used.
    pub sampling: SampleOptions,
    /// Where the planner's time went.
    pub profile: PlanProfile,
    /// The device name as given.
    pub device: String,
}

/// Progress of [`full_eval`], reported every 50 decisions.
#[derive(Debug, Clone, Copy)]
pub struct EvalProgress {
    /// Decisions done per environment.
    pub done: usize,
    /// Decisions per environment in all.
    pub of: usize,
    /// Seconds so far.
    pub seconds: f64,
    /// Decisions (all environments together) per second so far.
    pub decisions_per_s: f64,
}

/// Runs the evaluation loop; `progress` is called every 50 decisions.
pub fn full_eval(
    opts: &EvalOptions,
    progress: &dyn Fn(EvalProgress),
) -> Result<EvalReport, BenchError> {
    if let Some(t) = opts.threads {
        tch::set_num_threads(t);
    }
    let device = diffmorl_planner::parse_device(&opts.device)?;
    let mut planner =
        diffmorl_planner::DiffmorlPlanner::load(&opts.run, device).map_err(|source| {
            BenchError::Run {
                run: opts.run.clone(),
                source: Box::new(source),
            }
        })?;
    planner
        .set_sampling(opts.sampler, opts.guidance, None)
        .map_err(|e| BenchError::Invalid(format!("sampler settings: {e}")))?;
    let env = planner.meta().data.env_id.clone();
    let n_obj = planner.meta().data.n_objectives;
    let prefs = diffmorl_core::PreferenceGrid::with_count(n_obj, opts.prefs)
        .map_err(|e| BenchError::Invalid(format!("--prefs {}: {e}", opts.prefs)))?
        .points()
        .to_vec();
    let n = prefs.len();
    let mut envs = (0..n)
        .map(|_| diffmorl_envs::make_env(&env))
        .collect::<Result<Vec<_>, _>>()?;
    let (o, u) = (envs[0].spec().obs_dim, envs[0].spec().act_dim);
    let stream = diffmorl_core::SeedStream::new(0, "bench-eval");
    let mut restarted = 0u64;
    let mut obs = vec![0.0; n * o];
    let mut rewards = vec![0.0; n * n_obj];
    for (i, (e, ob)) in envs.iter_mut().zip(obs.chunks_exact_mut(o)).enumerate() {
        e.reset_into(stream.seed(i as u64), ob);
    }
    let agent_error = |e: diffmorl_eval::AgentError| BenchError::Invalid(format!("planner: {e}"));
    planner.reset(&prefs, 0).map_err(agent_error)?;
    let active: Vec<usize> = (0..n).collect();
    let (mut planning_s, mut environments_s) = (0.0, 0.0);
    let start = Instant::now();
    for step in 0..opts.steps {
        let t0 = Instant::now();
        let actions = planner.act(&active, &obs).map_err(agent_error)?;
        planning_s += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let ended: Vec<bool> = envs
            .par_iter_mut()
            .zip(obs.par_chunks_exact_mut(o))
            .zip(actions.par_chunks_exact(u))
            .zip(rewards.par_chunks_exact_mut(n_obj))
            .map(|(((e, ob), act), r)| e.step_into(act, ob, r).done())
            .collect();
        // After the last decision nothing follows: an episode that ends there (at its time
        // limit, typically) is complete, not restarted.
        let last = step + 1 == opts.steps;
        for (i, _) in ended.iter().enumerate().filter(|(_, d)| **d && !last) {
            restarted += 1;
            envs[i].reset_into(
                stream.seed(n as u64 + restarted),
                &mut obs[i * o..(i + 1) * o],
            );
        }
        environments_s += t1.elapsed().as_secs_f64();
        if (step + 1) % 50 == 0 {
            let seconds = start.elapsed().as_secs_f64();
            progress(EvalProgress {
                done: step + 1,
                of: opts.steps,
                seconds,
                decisions_per_s: ((step + 1) * n) as f64 / seconds,
            });
        }
    }
    Ok(EvalReport {
        env,
        prefs: n,
        steps: opts.steps,
        seconds: start.elapsed().as_secs_f64(),
        planning_s,
        environments_s,
        restarted,
        device: opts.device.clone(),
        sampling: planner.sampling().clone(),
        profile: planner.profile(),
    })
}

impl fmt::Display for EvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "full evaluation | {} | {} preferences × {} decisions | {:.1} s ({:.1} min): planning {:.1} s, environments {:.1} s | {:.0} decisions/s | {} episodes restarted | device {}",
            self.env,
            self.prefs,
            self.steps,
            self.seconds,
            self.seconds / 60.0,
            self.planning_s,
            self.environments_s,
            (self.prefs * self.steps) as f64 / self.seconds,
            self.restarted,
            self.device
        )?;
        let p = &self.profile;
        let share = |x: f64| 100.0 * x / self.seconds;
        write!(
            f,
            "\nsampler {} | {} network calls per plan | share of the wall time: network {:.1} %, \
             rest of sampling {:.1} %, normalising {:.1} %, condition tensors {:.1} %, \
             actions {:.1} %, environments {:.1} %, other {:.1} %",
            serde_json::to_string(&self.sampling).unwrap_or_default(),
            p.network_calls / p.plans.max(1),
            share(p.network_s),
            share(p.sampler_s),
            share(p.normalise_s),
            share(p.condition_s),
            share(p.actions_s),
            share(self.environments_s),
            share(
                self.seconds
                    - self.environments_s
                    - p.network_s
                    - p.sampler_s
                    - p.normalise_s
                    - p.condition_s
                    - p.actions_s
            )
        )
    }
}
