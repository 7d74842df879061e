//! Diagnostics for a trained agent on MO-LQR, whose optimal policy is known per ω.
//!
//! [`first_actions`] asks the agent for its first action at the task's initial state for
//! every preference of a grid and sets it against the Riccati-optimal first action
//! u*(ω) = −K_0(ω) x_0. A planner that ignores ω plans nearly the same action for every
//! ω: its actions' spread over the grid is then far below the optimum's, which
//! [`FirstActionSummary::spread_ratio`] measures (1 = the optimum's spread). Used by
//! docs/results/diffmorl-diagnosis.md (`diffmorl diagnose first-action`).

use diffmorl_envs::lqr::{LqrSolution, MoLqrConfig};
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
            return Err(ExperimentError::Invalid(format!(
                "the first-action diagnostic needs a task with a known optimal policy (MO-LQR-2obj, MO-LQR-3obj); the run is on {other}"
            )))
        }
    };
    if prefs.is_empty() {
        return Err(ExperimentError::Invalid(
            "no preferences to diagnose".into(),
        ));
    }
    let config = MoLqrConfig::with_objectives(n);
    let x0 = diffmorl_envs::make_env(env_id)?.reset(seed);
    agent
        .reset(prefs, seed)
        .map_err(|e| ExperimentError::Invalid(e.to_string()))?;
    let active: Vec<usize> = (0..prefs.len()).collect();
    let obs: Vec<f64> = prefs.iter().flat_map(|_| x0.iter().copied()).collect();
    let actions = agent
        .act(&active, &obs)
        .map_err(|e| ExperimentError::Invalid(e.to_string()))?;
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
}
