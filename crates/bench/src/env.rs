//! Environment steps/s: one copy and a batch of copies, with a constant action and (MuJoCo
//! tasks with a PGMORL policy file) with the behaviour policy in the loop, the physics alone,
//! and the Python loop of `benchmarks/mujoco_python_loop.py` on the same tasks.

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use diffmorl_collect::pgmorl::{PgmorlPolicies, SinglePolicy};
use serde::Serialize;

use crate::BenchError;

/// What `bench env` times.
#[derive(Debug, Clone)]
pub struct EnvOptions {
    /// Tasks (`None`: every registered task).
    pub envs: Option<Vec<String>>,
    /// Environment steps of the one-copy loops.
    pub steps: usize,
    /// Copies in the batched loops (full episodes, repeated until 10 × `steps` copy-steps).
    pub copies: usize,
    /// Folder of PGMORL policy files (`<env>.safetensors`); the last policy of each file
    /// (the fastest runner) acts. `None`: no policy loops.
    pub policy_dir: Option<PathBuf>,
    /// Python interpreter with numpy and mujoco for the reference loop (`None`: skipped).
    pub python: Option<PathBuf>,
}

/// Steps/s of one task (`None` where that loop was not run).
#[derive(Debug, Clone, Serialize)]
pub struct EnvRow {
    /// Task id.
    pub env: String,
    /// One copy, zero action.
    pub single_zero: f64,
    /// One copy, policy.
    pub single_policy: Option<f64>,
    /// The physics alone, replaying the policy loop's actions.
    pub physics: Option<f64>,
    /// `copies` copies, zero action.
    pub batched_zero: f64,
    /// `copies` copies, policy.
    pub batched_policy: Option<f64>,
    /// Python, one copy, zero action.
    pub python_zero: Option<f64>,
    /// Python, one copy, policy.
    pub python_policy: Option<f64>,
}

/// Every task's row.
#[derive(Debug, Clone, Serialize)]
pub struct EnvReport {
    /// rayon threads of the batched loops.
    pub threads: usize,
    /// Steps of the one-copy loops.
    pub steps: usize,
    /// Copies of the batched loops.
    pub copies: usize,
    /// One row per task.
    pub rows: Vec<EnvRow>,
    /// Policy loops ran but no Python loop was given.
    pub python_missing: bool,
}

/// Times every task of `opts`.
pub fn env(opts: &EnvOptions) -> Result<EnvReport, BenchError> {
    let ids: Vec<String> = match &opts.envs {
        Some(v) => v.clone(),
        None => diffmorl_envs::env_ids()
            .iter()
            .map(|s| s.to_string())
            .collect(),
    };
    let threads = rayon::current_num_threads();
    let dir = opts.policy_dir.as_ref();
    let policy_file = |id: &str| dir.map(|d| d.join(format!("{id}.safetensors")));
    let mujoco: Vec<String> = ids
        .iter()
        .filter(|id| policy_file(id).is_some_and(|f| f.is_file()))
        .cloned()
        .collect();
    let py = match (&opts.python, mujoco.is_empty()) {
        (Some(p), false) => {
            let mut args = vec!["--envs".to_string()];
            args.extend(mujoco.iter().cloned());
            // The policies the Rust side runs (the models come from $DIFFMORL_MUJOCO_MODELS).
            if let Some(d) = dir {
                args.extend(["--policies".to_string(), d.display().to_string()]);
            }
            for x in [
                "--steps",
                &opts.steps.to_string(),
                "--policy",
                "-1",
                "--trajectories",
                "1",
            ] {
                args.push(x.to_string());
            }
            Some(crate::python::mujoco_loop(p, &args)?)
        }
        _ => None,
    };
    let mut rows = Vec::new();
    for id in &ids {
        let spec = diffmorl_envs::make_env(id)?.spec().clone();
        let policies = match policy_file(id) {
            Some(f) if mujoco.contains(id) => Some(PgmorlPolicies::load(&f)?),
            _ => None,
        };
        let last = policies.as_ref().map(|p| SinglePolicy {
            policies: p,
            index: p.len() - 1,
        });
        let zero = vec![0.0; spec.act_dim];
        let single = |policy: Option<&SinglePolicy<'_>>| -> Result<f64, BenchError> {
            let mut e = diffmorl_envs::make_env(id)?;
            let mut obs = vec![0.0; spec.obs_dim];
            let mut rew = vec![0.0; spec.n_objectives];
            let mut rng = diffmorl_core::SeedStream::new(0, "bench").rng(0);
            let t0 = Instant::now();
            e.reset_into(0, &mut obs);
            for k in 0..opts.steps {
                let act = match policy {
                    Some(p) => diffmorl_envs::Policy::act(p, &obs, &[], k, &mut rng),
                    None => zero.clone(),
                };
                if e.step_into(&act, &mut obs, &mut rew).done() {
                    e.reset_into(k as u64 + 1, &mut obs);
                }
            }
            Ok(opts.steps as f64 / t0.elapsed().as_secs_f64())
        };
        // Many copies, one full episode each per round (finished copies are not stepped);
        // rounds repeat until 10 × `steps` copy-steps, so that short tasks are timed long
        // enough.
        let batched = |policy: Option<&SinglePolicy<'_>>| -> Result<f64, BenchError> {
            let mut v = diffmorl_envs::VecEnv::new(id, opts.copies)?;
            let prefs = vec![vec![]; opts.copies];
            let acts = vec![0.0; opts.copies * spec.act_dim];
            let (mut steps, mut round) = (0usize, 0u64);
            let t0 = Instant::now();
            while round == 0 || steps < 10 * opts.steps {
                let seeds: Vec<u64> = (0..opts.copies as u64)
                    .map(|i| round * opts.copies as u64 + i)
                    .collect();
                match policy {
                    Some(p) => {
                        v.run_policy(p, &prefs, &seeds);
                    }
                    None => {
                        v.reset(&seeds);
                        while !v.all_done() {
                            v.step(&acts);
                        }
                    }
                }
                steps += v.lengths().iter().sum::<usize>();
                round += 1;
            }
            Ok(steps as f64 / t0.elapsed().as_secs_f64())
        };
        let py_row = py.as_ref().map(|v| &v[id.as_str()]);
        rows.push(EnvRow {
            env: id.clone(),
            single_zero: single(None)?,
            single_policy: last.as_ref().map(|p| single(Some(p))).transpose()?,
            physics: last
                .as_ref()
                .map(|p| physics_only(id, p, opts.steps))
                .transpose()?
                .flatten(),
            batched_zero: batched(None)?,
            batched_policy: last.as_ref().map(|p| batched(Some(p))).transpose()?,
            python_zero: py_row.and_then(|r| r["raw_env_steps_per_s"].as_f64()),
            python_policy: py_row.and_then(|r| r["env_steps_per_s"].as_f64()),
        });
    }
    Ok(EnvReport {
        threads,
        steps: opts.steps,
        copies: opts.copies,
        rows,
        python_missing: !mujoco.is_empty() && opts.python.is_none(),
    })
}

impl fmt::Display for EnvReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "threads: {}; one-copy loops: {} steps; batched: {} copies, full episodes\n",
            self.threads, self.steps, self.copies
        )?;
        writeln!(f, "| env | 1 copy, zero action | 1 copy, policy | physics alone (same actions) | {0} copies, zero action | {0} copies, policy | Python 1 copy, zero action | Python 1 copy, policy | per core vs Python (policy, 1 copy / {0} copies) | best possible (physics alone vs Python) |", self.copies)?;
        write!(f, "|---|---|---|---|---|---|---|---|---|---|")?;
        let num = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.0}"));
        for r in &self.rows {
            let ratio = match (r.single_policy, r.batched_policy, r.python_policy) {
                (Some(s), Some(b), Some(p)) => {
                    format!("{:.2}× / {:.2}×", s / p, b / self.threads as f64 / p)
                }
                _ => "–".into(),
            };
            let bound = match (r.physics, r.python_policy) {
                (Some(x), Some(p)) => format!("{:.2}×", x / p),
                _ => "–".into(),
            };
            write!(
                f,
                "\n| {} | {:.0} | {} | {} | {:.0} | {} | {} | {} | {ratio} | {bound} |",
                r.env,
                r.single_zero,
                num(r.single_policy),
                num(r.physics),
                r.batched_zero,
                num(r.batched_policy),
                num(r.python_zero),
                num(r.python_policy)
            )?;
        }
        Ok(())
    }
}

/// Steps/s of the physics alone: records the policy loop's actions and reset points,
/// then replays them through `MujocoEnv::simulate` (the identical trajectory, without
/// policy, observations or objectives). `None` for tasks that are not MuJoCo tasks.
#[cfg(feature = "mujoco")]
fn physics_only(
    id: &str,
    policy: &SinglePolicy<'_>,
    steps: usize,
) -> Result<Option<f64>, BenchError> {
    use diffmorl_envs::mujoco::{MujocoEnv, Task};
    use diffmorl_envs::MoEnv;
    let Some(task) = Task::from_id(id) else {
        return Ok(None);
    };
    let mut e = MujocoEnv::new(task)?;
    let spec = e.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut rew = vec![0.0; spec.n_objectives];
    let mut rng = diffmorl_core::SeedStream::new(0, "bench").rng(0);
    let mut actions = Vec::with_capacity(steps);
    let mut resets = Vec::new();
    e.reset_into(0, &mut obs);
    for k in 0..steps {
        let act = diffmorl_envs::Policy::act(policy, &obs, &[], k, &mut rng);
        let done = e.step_into(&act, &mut obs, &mut rew).done();
        actions.push(act);
        if done {
            e.reset_into(k as u64 + 1, &mut obs);
            resets.push(k);
        }
    }
    let t0 = Instant::now();
    e.reset_into(0, &mut obs);
    let mut next_reset = resets.iter().peekable();
    for (k, act) in actions.iter().enumerate() {
        e.simulate(act);
        if next_reset.peek() == Some(&&k) {
            next_reset.next();
            e.reset_into(k as u64 + 1, &mut obs);
        }
    }
    Ok(Some(steps as f64 / t0.elapsed().as_secs_f64()))
}

#[cfg(not(feature = "mujoco"))]
fn physics_only(
    _id: &str,
    _policy: &SinglePolicy<'_>,
    _steps: usize,
) -> Result<Option<f64>, BenchError> {
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_builtin_task_gets_a_row_without_policy_or_python() {
        let r = env(&EnvOptions {
            envs: Some(vec!["MO-PointMass".into()]),
            steps: 50,
            copies: 2,
            policy_dir: None,
            python: None,
        })
        .unwrap();
        assert_eq!(r.rows.len(), 1);
        let row = &r.rows[0];
        assert!(row.single_zero > 0.0 && row.batched_zero > 0.0);
        assert!(row.single_policy.is_none() && row.python_policy.is_none());
        assert!(!r.python_missing);
        assert!(r.to_string().contains("| MO-PointMass |"));
    }

    #[test]
    fn an_unknown_task_is_an_error() {
        let e = env(&EnvOptions {
            envs: Some(vec!["MO-Nothing".into()]),
            steps: 10,
            copies: 1,
            policy_dir: None,
            python: None,
        })
        .unwrap_err();
        assert!(e.to_string().contains("MO-Nothing"), "{e}");
    }
}
