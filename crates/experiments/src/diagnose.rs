//! Diagnostics for a trained agent.
//!
//! [`first_actions`] (MO-LQR, whose optimal policy is known per ω) asks the agent for its
//! first action at the task's initial state for every preference of a grid and sets it
//! against the Riccati-optimal first action u*(ω) = −K_0(ω) x_0. A planner that ignores ω
//! plans nearly the same action for every ω: its actions' spread over the grid is then far
//! below the optimum's, which [`FirstActionSummary::spread_ratio`] measures (1 = the
//! optimum's spread).
//!
//! [`action_errors`] (any task) asks the agent for its action at states drawn from a
//! dataset, each with its trajectory's preference, and sets it against the recorded
//! (behaviour) action: on the D4MORL expert data a planner that imitates well reproduces the
//! behaviour policies, which do not fall.
//!
//! [`rollout_errors`] (any task with a known expert, the D4MORL tasks' PGMORL policies) lets
//! the agent run its own episodes and sets its action at every state it visits against the
//! expert's action there, and notes when its states leave the data's range: whether an agent
//! that imitates the data well drifts off it before it fails. All three are used by
//! docs/results/diffmorl-diagnosis.md (`diffmorl diagnose first-action`, `action-error`,
//! `rollout-error`).

use diffmorl_core::seed::SeedStream;
use diffmorl_data::Dataset;
use diffmorl_envs::lqr::{LqrSolution, MoLqrConfig};
use diffmorl_envs::Policy;
use diffmorl_eval::Agent;
use serde::Serialize;

use crate::ExperimentError;

/// One preference's planned and optimal first action.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstAction {
    /// The preference.
    pub preference: Vec<f64>,
    /// The agent's first action (environment units).
    pub planned: Vec<f64>,
    /// The Riccati-optimal first action at the same state.
    pub optimal: Vec<f64>,
    /// ‖planned − optimal‖₂ / ‖optimal‖₂.
    pub relative_error: f64,
}

/// Over a preference grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstActionSummary {
    /// Every preference.
    pub rows: Vec<FirstAction>,
    /// Mean relative error.
    pub mean_relative_error: f64,
    /// √(Σ_j var_ω planned_j) / √(Σ_j var_ω optimal_j): how much the planned action moves
    /// with ω, relative to how much the optimal one does (0 = ignores ω).
    pub spread_ratio: f64,
}

fn total_variance(rows: &[&[f64]]) -> f64 {
    let n = rows.len() as f64;
    let d = rows.first().map_or(0, |r| r.len());
    (0..d)
        .map(|j| {
            let m = rows.iter().map(|r| r[j]).sum::<f64>() / n;
            rows.iter().map(|r| (r[j] - m).powi(2)).sum::<f64>() / n
        })
        .sum()
}

/// The agent's first actions on `env_id` (`MO-LQR-2obj` or `MO-LQR-3obj`) at the task's
/// initial state (reset with `seed`) for every preference of `prefs`, against the optimum.
pub fn first_actions(
    agent: &mut dyn Agent,
    env_id: &str,
    prefs: &[Vec<f64>],
    seed: u64,
) -> Result<FirstActionSummary, ExperimentError> {
    let n = match env_id {
        "MO-LQR-2obj" => 2,
        "MO-LQR-3obj" => 3,
        other => {
            return Err(ExperimentError::bad_value(
                "run",
                format!(
                    "the first-action diagnostic needs a task with a known optimal policy (MO-LQR-2obj, MO-LQR-3obj); the run is on {other}"
                ),
            ))
        }
    };
    if prefs.is_empty() {
        return Err(ExperimentError::bad_value(
            "prefs",
            "no preferences to diagnose",
        ));
    }
    let config = MoLqrConfig::with_objectives(n);
    let x0 = diffmorl_envs::make_env(env_id)?.reset(seed);
    agent.reset(prefs, seed).map_err(ExperimentError::Agent)?;
    let active: Vec<usize> = (0..prefs.len()).collect();
    let obs: Vec<f64> = prefs.iter().flat_map(|_| x0.iter().copied()).collect();
    let actions = agent.act(&active, &obs).map_err(ExperimentError::Agent)?;
    let act_dim = actions.len() / prefs.len();
    let mut rows = Vec::with_capacity(prefs.len());
    for (p, planned) in prefs.iter().zip(actions.chunks_exact(act_dim)) {
        let optimal = LqrSolution::solve(&config, p)?.action(0, &x0);
        let err: f64 = planned
            .iter()
            .zip(&optimal)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let norm = optimal.iter().map(|v| v * v).sum::<f64>().sqrt();
        rows.push(FirstAction {
            preference: p.clone(),
            planned: planned.to_vec(),
            relative_error: err / norm.max(f64::MIN_POSITIVE),
            optimal,
        });
    }
    let planned: Vec<&[f64]> = rows.iter().map(|r| r.planned.as_slice()).collect();
    let optimal: Vec<&[f64]> = rows.iter().map(|r| r.optimal.as_slice()).collect();
    let opt_var = total_variance(&optimal);
    Ok(FirstActionSummary {
        mean_relative_error: rows.iter().map(|r| r.relative_error).sum::<f64>() / rows.len() as f64,
        spread_ratio: if opt_var > 0.0 {
            (total_variance(&planned) / opt_var).sqrt()
        } else {
            f64::NAN
        },
        rows,
    })
}

impl FirstActionSummary {
    /// A Markdown table, one row per preference, and the two summary numbers.
    pub fn to_markdown(&self) -> String {
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut table = diffmorl_core::markdown::Table::new([
            "ω",
            "planned a_0",
            "optimal a_0",
            "‖a − a*‖ / ‖a*‖",
        ]);
        for r in &self.rows {
            table.row([
                fmt(&r.preference),
                fmt(&r.planned),
                fmt(&r.optimal),
                format!("{:.3}", r.relative_error),
            ]);
        }
        let mut s = table.render();
        s += &format!(
            "\nMean relative error {:.3}; spread of the planned first action over ω relative to the optimum's: {:.3} (0 = the same action for every ω).\n",
            self.mean_relative_error, self.spread_ratio
        );
        s
    }
}

/// One bin of ω0 over the data's preference range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActionErrorBin {
    /// Lower edge of ω0.
    pub omega0_lo: f64,
    /// Upper edge of ω0 (the last bin includes it).
    pub omega0_hi: f64,
    /// States drawn from trajectories in the bin.
    pub samples: usize,
    /// Their normalised mean squared error (see [`ActionErrorSummary::nmse`]).
    pub nmse: f64,
}

/// The agent's actions at dataset states against the recorded actions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActionErrorSummary {
    /// States drawn.
    pub samples: usize,
    /// Mean over action dimensions of E[(a − a_data)²] / Var_data(a): 0 = the recorded
    /// actions, 1 = as far off as always playing the data's mean action.
    pub nmse: f64,
    /// The same per action dimension.
    pub per_dimension: Vec<f64>,
    /// By ω0 of the state's trajectory (bins without samples are left out).
    pub bins: Vec<ActionErrorBin>,
}

/// The recorded actions' variance per dimension, over every step of `data` (at least the
/// smallest positive number, so that a constant dimension divides).
fn action_variance(data: &Dataset) -> Vec<f64> {
    column_variance(data.actions(), data.meta().act_dim)
}

/// Per column of the row-major `values` (`width` columns): the variance (at least the
/// smallest positive double, so that it can divide).
fn column_variance(values: &[f32], width: usize) -> Vec<f64> {
    let n = (values.len() / width.max(1)).max(1) as f64;
    (0..width)
        .map(|j| {
            let col = values.iter().skip(j).step_by(width).map(|&v| f64::from(v));
            let m = col.clone().sum::<f64>() / n;
            (col.map(|v| (v - m).powi(2)).sum::<f64>() / n).max(f64::MIN_POSITIVE)
        })
        .collect()
}

/// Per action dimension j: (a_j − b_j)² / variance_j.
fn scaled_squared_errors<'a>(
    a: &'a [f64],
    b: impl IntoIterator<Item = f64> + 'a,
    variance: &'a [f64],
) -> impl Iterator<Item = f64> + 'a {
    a.iter()
        .zip(b)
        .zip(variance)
        .map(|((x, y), v)| (x - y).powi(2) / v)
}

/// The agent's actions at `samples` states drawn uniformly (with replacement, from `seed`)
/// over the steps of `data`, each conditioned on its trajectory's preference, against the
/// recorded actions; errors are split into `bins` equal bins of ω0 over the data's range.
/// Every state is shown to the agent as the first of an episode (agents that condition on a
/// history, MODT and MORvS, see none).
pub fn action_errors(
    agent: &mut dyn Agent,
    data: &Dataset,
    samples: usize,
    bins: usize,
    seed: u64,
) -> Result<ActionErrorSummary, ExperimentError> {
    if samples == 0 || bins == 0 {
        return Err(ExperimentError::bad_value(
            if samples == 0 { "samples" } else { "bins" },
            "the action-error diagnostic needs at least one sample and one bin",
        ));
    }
    if data.n_steps() == 0 {
        return Err(ExperimentError::bad_value(
            "dataset",
            "the dataset has no steps to draw states from",
        ));
    }
    let meta = data.meta();
    let (o, u, n) = (meta.obs_dim, meta.act_dim, meta.n_objectives);
    let stream = SeedStream::new(seed, "action-error");
    let offsets = data.offsets();
    let steps: Vec<(usize, usize)> = (0..samples as u64)
        .map(|i| {
            let step = (stream.seed(i) % data.n_steps() as u64) as usize;
            // The trajectory whose steps hold `step`: offsets[k] <= step < offsets[k + 1].
            let traj = offsets.partition_point(|&a| a <= step) - 1;
            (traj, step)
        })
        .collect();
    let prefs: Vec<Vec<f64>> = steps
        .iter()
        .map(|&(t, _)| data.preferences()[t * n..(t + 1) * n].to_vec())
        .collect();
    let obs: Vec<f64> = steps
        .iter()
        .flat_map(|&(_, s)| {
            data.observations()[s * o..(s + 1) * o]
                .iter()
                .map(|&v| f64::from(v))
        })
        .collect();
    agent.reset(&prefs, seed).map_err(ExperimentError::Agent)?;
    let active: Vec<usize> = (0..samples).collect();
    let actions = agent.act(&active, &obs).map_err(ExperimentError::Agent)?;
    if actions.len() != samples * u {
        return Err(ExperimentError::Agent(
            format!(
                "the agent returned {} action values for {samples} states of action dimension {u}",
                actions.len()
            )
            .into(),
        ));
    }
    let all = data.actions();
    let variance = action_variance(data);
    // Per sample: the mean over dimensions of the squared error in units of the variance.
    let mut per_dimension = vec![0.0; u];
    let per_sample: Vec<f64> = steps
        .iter()
        .zip(actions.chunks_exact(u))
        .map(|(&(_, s), a)| {
            let recorded = all[s * u..(s + 1) * u].iter().map(|&v| f64::from(v));
            let mut e = 0.0;
            for (j, d) in scaled_squared_errors(a, recorded, &variance).enumerate() {
                per_dimension[j] += d / samples as f64;
                e += d / u as f64;
            }
            e
        })
        .collect();
    let (lo, hi) = data.preference_range();
    let (lo0, hi0) = (lo[0], hi[0]);
    let width = (hi0 - lo0) / bins as f64;
    let mut sums = vec![(0usize, 0.0f64); bins];
    for (&(t, _), e) in steps.iter().zip(&per_sample) {
        let w0 = data.preferences()[t * n];
        let b = if width > 0.0 {
            (((w0 - lo0) / width) as usize).min(bins - 1)
        } else {
            0
        };
        sums[b].0 += 1;
        sums[b].1 += e;
    }
    let bins = sums
        .iter()
        .enumerate()
        .filter(|(_, (c, _))| *c > 0)
        .map(|(b, &(c, e))| ActionErrorBin {
            omega0_lo: lo0 + b as f64 * width,
            omega0_hi: lo0 + (b + 1) as f64 * width,
            samples: c,
            nmse: e / c as f64,
        })
        .collect();
    Ok(ActionErrorSummary {
        samples,
        nmse: per_sample.iter().sum::<f64>() / samples as f64,
        per_dimension,
        bins,
    })
}

impl ActionErrorSummary {
    /// A Markdown table, one row per ω0 bin, and the overall numbers.
    pub fn to_markdown(&self) -> String {
        let mut table = diffmorl_core::markdown::Table::new(["ω0", "states", "normalised MSE"]);
        for b in &self.bins {
            table.row([
                format!("{:.3}–{:.3}", b.omega0_lo, b.omega0_hi),
                b.samples.to_string(),
                format!("{:.4}", b.nmse),
            ]);
        }
        let dims = self
            .per_dimension
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(", ");
        let mut s = table.render();
        s += &format!(
            "\nNormalised MSE of the agent's action against the recorded one over {} dataset states: {:.4} (per action dimension {dims}; 0 = the recorded actions, 1 = the data's mean action).\n",
            self.samples, self.nmse
        );
        s
    }
}

/// Records every state an agent is shown and the action it returns.
struct Recording<'a> {
    inner: &'a mut dyn Agent,
    obs_dim: usize,
    /// Per environment: (state, action) at every step it acted.
    steps: Vec<Vec<(Vec<f64>, Vec<f64>)>>,
    /// Per environment: the next state each step's plan expected (planners only).
    planned: Vec<Vec<Option<Vec<f64>>>>,
}

impl Agent for Recording<'_> {
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), diffmorl_eval::AgentError> {
        self.steps = vec![Vec::new(); prefs.len()];
        self.planned = vec![Vec::new(); prefs.len()];
        self.inner.reset(prefs, seed)
    }
    fn act(
        &mut self,
        active: &[usize],
        obs: &[f64],
    ) -> Result<Vec<f64>, diffmorl_eval::AgentError> {
        let a = self.inner.act(active, obs)?;
        let u = a.len() / active.len().max(1);
        let o = self.obs_dim;
        let planned = self.inner.planned_next_observations();
        for (k, &i) in active.iter().enumerate() {
            self.steps[i].push((
                obs[k * o..(k + 1) * o].to_vec(),
                a[k * u..(k + 1) * u].to_vec(),
            ));
            self.planned[i].push(planned.as_ref().map(|p| p[k * o..(k + 1) * o].to_vec()));
        }
        Ok(a)
    }
    fn observe(&mut self, active: &[usize], rewards: &[f64]) {
        self.inner.observe(active, rewards);
    }
}

/// One preference's episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RolloutError {
    /// The preference.
    pub preference: Vec<f64>,
    /// The episode's vector return.
    pub returns: Vec<f64>,
    /// Steps the agent acted (the episode's length).
    pub steps: usize,
    /// Normalised MSE of the agent's action against the expert's at the agent's own states,
    /// over the whole episode (units of [`ActionErrorSummary::nmse`]).
    pub nmse: f64,
    /// The same over the episode's first [`ROLLOUT_WINDOW`] steps.
    pub nmse_first: f64,
    /// The same over its last [`ROLLOUT_WINDOW`] steps.
    pub nmse_last: f64,
    /// The first step whose state lies outside the data's per-dimension [min, max] (none if
    /// every state stayed inside).
    pub first_step_outside: Option<usize>,
    /// Planners only: the normalised squared error of the next state each step's plan
    /// expected against the state its action reached (per dimension over the data's
    /// state variance, averaged), over the episode; small where the actions carry the
    /// plans out, so that a poor return then comes from the plans themselves.
    pub planned_next_nmse: Option<f64>,
    /// The same over the episode's last [`ROLLOUT_WINDOW`] steps that have a next state.
    pub planned_next_nmse_last: Option<f64>,
}

/// Steps at the start and at the end of an episode whose errors [`RolloutError`] reports
/// on their own.
pub const ROLLOUT_WINDOW: usize = 20;

/// Every preference's episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RolloutErrorSummary {
    /// One row per preference.
    pub rows: Vec<RolloutError>,
}

/// Runs one episode of `agent` on `env_id` per preference of `prefs` (environment and agent
/// seeds as `diffmorl eval --seed seed`) and compares its action at every state it visits
/// with `expert`'s there (any noise it draws comes from `seed` too), in units of the recorded actions' variance in `data`; the
/// data's state range marks when the agent's states leave it. Both actions are clipped to
/// the task's bounds first, as the environment clips them.
pub fn rollout_errors(
    agent: &mut dyn Agent,
    env_id: &str,
    prefs: &[Vec<f64>],
    seed: u64,
    data: &Dataset,
    expert: &dyn Policy,
) -> Result<RolloutErrorSummary, ExperimentError> {
    let spec = diffmorl_envs::make_env(env_id)?.spec().clone();
    let meta = data.meta();
    if meta.obs_dim != spec.obs_dim || meta.act_dim != spec.act_dim {
        return Err(ExperimentError::bad_value(
            "dataset",
            format!(
                "the dataset has states of {} and actions of {} values; {env_id} has {} and {}",
                meta.obs_dim, meta.act_dim, spec.obs_dim, spec.act_dim
            ),
        ));
    }
    let (o, u) = (spec.obs_dim, spec.act_dim);
    let variance = action_variance(data);
    let (lo, hi) = diffmorl_data::normaliser::min_max(data.observations(), o);
    let mut rec = Recording {
        inner: agent,
        obs_dim: o,
        steps: Vec::new(),
        planned: Vec::new(),
    };
    let state_variance = column_variance(data.observations(), o);
    let returns = diffmorl_eval::run_episodes(&mut rec, env_id, prefs, seed, 1, &mut |_| {})?;
    let clip = |a: &[f64]| -> Vec<f64> {
        a.iter()
            .zip(spec.action_low.iter().zip(&spec.action_high))
            .map(|(&x, (&l, &h))| x.clamp(l, h))
            .collect()
    };
    let mut rng = SeedStream::new(seed, "rollout-expert").rng(0);
    let rows = prefs
        .iter()
        .zip(rec.steps.iter().zip(&rec.planned))
        .zip(returns)
        .map(|((p, (steps, planned)), returns)| {
            let errors: Vec<f64> = steps
                .iter()
                .enumerate()
                .map(|(t, (s, a))| {
                    let e = clip(&expert.act(s, p, t, &mut rng));
                    scaled_squared_errors(&clip(a), e, &variance).sum::<f64>() / u as f64
                })
                .collect();
            let mean = |e: &[f64]| {
                if e.is_empty() {
                    f64::NAN
                } else {
                    e.iter().sum::<f64>() / e.len() as f64
                }
            };
            let w = ROLLOUT_WINDOW.min(errors.len());
            // Step t's plan against the state step t + 1 started from.
            let next_errors: Vec<f64> = planned
                .iter()
                .zip(steps.iter().skip(1))
                .filter_map(|(plan, (reached, _))| {
                    let plan = plan.as_ref()?;
                    Some(
                        scaled_squared_errors(plan, reached.iter().copied(), &state_variance)
                            .sum::<f64>()
                            / o as f64,
                    )
                })
                .collect();
            let wn = ROLLOUT_WINDOW.min(next_errors.len());
            let has_plans = !next_errors.is_empty();
            RolloutError {
                planned_next_nmse: has_plans.then(|| mean(&next_errors)),
                planned_next_nmse_last: has_plans
                    .then(|| mean(&next_errors[next_errors.len() - wn..])),
                preference: p.clone(),
                returns,
                steps: steps.len(),
                nmse: mean(&errors),
                nmse_first: mean(&errors[..w]),
                nmse_last: mean(&errors[errors.len() - w..]),
                first_step_outside: steps.iter().position(|(s, _)| {
                    s.iter()
                        .zip(lo.iter().zip(&hi))
                        .any(|(&v, (&l, &h))| v < l || v > h)
                }),
            }
        })
        .collect();
    Ok(RolloutErrorSummary { rows })
}

impl RolloutErrorSummary {
    /// A Markdown table, one row per preference.
    pub fn to_markdown(&self) -> String {
        let fmt = |v: &[f64], d: usize| {
            v.iter()
                .map(|x| format!("{x:.d$}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let w = ROLLOUT_WINDOW;
        let mut table = diffmorl_core::markdown::Table::new([
            "ω".to_string(),
            "return".to_string(),
            "steps".to_string(),
            "NMSE".to_string(),
            format!("NMSE, first {w}"),
            format!("NMSE, last {w}"),
            "first step outside the data's range".to_string(),
            "planned next state NMSE".to_string(),
        ]);
        for r in &self.rows {
            table.row([
                fmt(&r.preference, 3),
                fmt(&r.returns, 0),
                r.steps.to_string(),
                format!("{:.4}", r.nmse),
                format!("{:.4}", r.nmse_first),
                format!("{:.4}", r.nmse_last),
                r.first_step_outside
                    .map_or("–".to_string(), |s| s.to_string()),
                r.planned_next_nmse
                    .map_or("–".to_string(), |e| format!("{e:.4}")),
            ]);
        }
        let mut s = table.render();
        s += "\nNMSE: the agent's action against the expert's at the agent's own states, in units of the recorded actions' variance (0 = the expert's action). Planned next state NMSE (planners): the state each plan expected next against the state its action reached, in units of the data's state variance.\n";
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_eval::AgentError;

    /// An agent that plays the optimal first action, or a fixed one.
    struct Fixed {
        prefs: Vec<Vec<f64>>,
        optimal: bool,
    }

    impl Agent for Fixed {
        fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
            self.prefs = prefs.to_vec();
            Ok(())
        }
        fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
            let cfg = MoLqrConfig::with_objectives(2);
            Ok(active
                .iter()
                .enumerate()
                .flat_map(|(k, &i)| {
                    if self.optimal {
                        LqrSolution::solve(&cfg, &self.prefs[i])
                            .unwrap()
                            .action(0, &obs[2 * k..2 * k + 2])
                    } else {
                        vec![-5.0, -5.0]
                    }
                })
                .collect())
        }
    }

    #[test]
    fn the_optimal_agent_has_no_error_and_full_spread_a_fixed_one_none() {
        let prefs: Vec<Vec<f64>> = (0..=4)
            .map(|i| vec![i as f64 / 4.0, 1.0 - i as f64 / 4.0])
            .collect();
        let mut opt = Fixed {
            prefs: vec![],
            optimal: true,
        };
        let s = first_actions(&mut opt, "MO-LQR-2obj", &prefs, 0).unwrap();
        assert!(s.mean_relative_error < 1e-12, "{}", s.mean_relative_error);
        assert!((s.spread_ratio - 1.0).abs() < 1e-12);
        let mut fixed = Fixed {
            prefs: vec![],
            optimal: false,
        };
        let s = first_actions(&mut fixed, "MO-LQR-2obj", &prefs, 0).unwrap();
        assert_eq!(s.spread_ratio, 0.0);
        assert!(s.mean_relative_error > 0.0);
        assert!(s.to_markdown().contains("| ω | planned a_0"));
        assert!(first_actions(&mut fixed, "MO-Grid", &prefs, 0).is_err());
    }

    /// A dataset whose recorded action is a known function of the state: a = 3·s0 − ω0.
    fn action_data() -> diffmorl_data::Dataset {
        use diffmorl_data::{DatasetBuilder, DatasetMeta, TrajectoryRef};
        let mut b = DatasetBuilder::new(DatasetMeta::new(2, 1, 2));
        for t in 0..8 {
            let w0 = 0.2 + 0.6 * t as f64 / 7.0;
            let obs: Vec<f32> = (0..10)
                .flat_map(|k| [k as f32 / 10.0 + t as f32, 0.5])
                .collect();
            let act: Vec<f32> = obs.chunks(2).map(|s| 3.0 * s[0] - w0 as f32).collect();
            let mut terminals = vec![false; 10];
            terminals[9] = true;
            b.push(TrajectoryRef {
                preference: &[w0, 1.0 - w0],
                observations: &obs,
                next_observations: &obs,
                actions: &act,
                raw_rewards: &[0.0; 20],
                terminals: &terminals,
            })
            .unwrap();
        }
        b.finish().unwrap()
    }

    /// Plays the data's rule exactly (`shift = 0`) or shifted by a constant.
    struct Rule {
        prefs: Vec<Vec<f64>>,
        shift: f64,
    }

    impl Agent for Rule {
        fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
            self.prefs = prefs.to_vec();
            Ok(())
        }
        fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
            Ok(active
                .iter()
                .enumerate()
                .map(|(k, &i)| {
                    f64::from((3.0 * obs[2 * k] as f32) - self.prefs[i][0] as f32) + self.shift
                })
                .collect())
        }
    }

    #[test]
    fn the_recorded_rule_has_no_action_error_and_a_shift_costs_its_square_over_the_variance() {
        let data = action_data();
        let mut exact = Rule {
            prefs: vec![],
            shift: 0.0,
        };
        let s = action_errors(&mut exact, &data, 500, 4, 3).unwrap();
        assert_eq!(s.samples, 500);
        assert!(s.nmse < 1e-10, "{}", s.nmse);
        assert_eq!(s.bins.iter().map(|b| b.samples).sum::<usize>(), 500);
        assert_eq!(
            s.bins.len(),
            4,
            "8 trajectories over [0.2, 0.8] fill 4 bins"
        );
        assert!((s.bins[0].omega0_lo - 0.2).abs() < 1e-12);
        assert!((s.bins[3].omega0_hi - 0.8).abs() < 1e-12);
        // A constant offset c costs c² / Var(a) at every state.
        let a: Vec<f64> = data.actions().iter().map(|&v| f64::from(v)).collect();
        let m = a.iter().sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|v| (v - m).powi(2)).sum::<f64>() / a.len() as f64;
        let mut shifted = Rule {
            prefs: vec![],
            shift: 2.0,
        };
        let s = action_errors(&mut shifted, &data, 500, 4, 3).unwrap();
        assert!(
            (s.nmse - 4.0 / var).abs() < 1e-5 * (4.0 / var),
            "{} vs {}",
            s.nmse,
            4.0 / var
        );
        for b in &s.bins {
            assert!((b.nmse - 4.0 / var).abs() < 1e-5 * (4.0 / var));
        }
        assert!(s.to_markdown().contains("| ω0 | states | normalised MSE |"));
        // Same seed, same draw; another seed, another draw.
        let mut e = Rule {
            prefs: vec![],
            shift: 0.0,
        };
        let a1 = action_errors(&mut e, &data, 50, 4, 3).unwrap();
        let a2 = action_errors(&mut e, &data, 50, 4, 3).unwrap();
        let a3 = action_errors(&mut e, &data, 50, 4, 5).unwrap();
        assert_eq!(a1.bins, a2.bins);
        assert_ne!(
            a1.bins.iter().map(|b| b.samples).collect::<Vec<_>>(),
            a3.bins.iter().map(|b| b.samples).collect::<Vec<_>>()
        );
        assert!(action_errors(&mut e, &data, 0, 4, 3).is_err());
    }

    /// Plays −0.5·s (+ `shift` on every action value) on a 2-state, 2-action task.
    struct Gain {
        shift: f64,
    }

    impl Agent for Gain {
        fn reset(&mut self, _prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
            Ok(())
        }
        fn act(&mut self, _active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
            Ok(obs.iter().map(|s| -0.5 * s + self.shift).collect())
        }
    }

    #[test]
    fn rollout_errors_score_the_agent_against_the_expert_on_its_own_states() {
        use diffmorl_data::{DatasetBuilder, DatasetMeta, TrajectoryRef};
        // Recorded actions ±1 (variance 1 per dimension); states within ±1000, or ±0.
        let data = |box_half: f32| {
            let mut b = DatasetBuilder::new(DatasetMeta::new(2, 2, 2));
            let obs = [-box_half, -box_half, box_half, box_half];
            b.push(TrajectoryRef {
                preference: &[0.5, 0.5],
                observations: &obs,
                next_observations: &obs,
                actions: &[-1.0, -1.0, 1.0, 1.0],
                raw_rewards: &[0.0; 4],
                terminals: &[false, true],
            })
            .unwrap();
            b.finish().unwrap()
        };
        let prefs = vec![vec![0.2, 0.8], vec![0.7, 0.3]];
        struct Expert;
        impl Policy for Expert {
            fn act(
                &self,
                s: &[f64],
                _: &[f64],
                _: usize,
                _: &mut diffmorl_core::seed::Rng,
            ) -> Vec<f64> {
                s.iter().map(|v| -0.5 * v).collect()
            }
        }
        let expert = Expert;
        let wide = data(1000.0);
        let s = rollout_errors(
            &mut Gain { shift: 0.0 },
            "MO-LQR-2obj",
            &prefs,
            0,
            &wide,
            &expert,
        )
        .unwrap();
        assert_eq!(s.rows.len(), 2);
        for r in &s.rows {
            assert!(r.steps > ROLLOUT_WINDOW, "{}", r.steps);
            assert!(r.nmse < 1e-20 && r.nmse_first < 1e-20 && r.nmse_last < 1e-20);
            assert_eq!(r.first_step_outside, None);
        }
        // An offset of 0.3 on every action costs 0.3² / 1 at every state (no clipping here).
        let s = rollout_errors(
            &mut Gain { shift: 0.3 },
            "MO-LQR-2obj",
            &prefs,
            0,
            &wide,
            &expert,
        )
        .unwrap();
        for r in &s.rows {
            assert!((r.nmse - 0.09).abs() < 1e-9, "{}", r.nmse);
            assert!((r.nmse_last - 0.09).abs() < 1e-9);
        }
        // The task's initial state (10, 10) lies outside a data range of ±0.
        let s = rollout_errors(
            &mut Gain { shift: 0.0 },
            "MO-LQR-2obj",
            &prefs,
            0,
            &data(0.0),
            &expert,
        )
        .unwrap();
        assert!(s.rows.iter().all(|r| r.first_step_outside == Some(0)));
        assert!(s
            .to_markdown()
            .contains("first step outside the data's range"));
        assert!(rollout_errors(
            &mut Gain { shift: 0.0 },
            "MO-Hopper-v2",
            &prefs,
            0,
            &wide,
            &expert
        )
        .is_err());
    }
}
