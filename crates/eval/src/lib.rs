//! Evaluation of multi-objective agents (the paper's §5.1).
//!
//! An [`Agent`] (the DiffMORL planner, a baseline, or an analytic policy) is run for one
//! episode per preference of a [`diffmorl_core::PreferenceGrid`], all preferences as one
//! batch of environments stepped in parallel ([`rollout`]). The return vectors are then
//! scored ([`report`]): hypervolume and sparsity per seed, Return Mismatch inside the
//! lacking region and over all, the in-distribution / interpolation / extrapolation label
//! of every preference, morl-baselines' indicators, the utility of every preference
//! against the data's best trajectories, and for tasks with a known front the distance
//! to it. [`write`](mod@write)
//! saves JSON, CSV, a Markdown summary and the Pareto-front plot.
#![warn(missing_docs)]

pub mod agent;
pub mod report;
pub mod rollout;
pub mod write;

pub use agent::{Agent, AgentError};
pub use report::{EvalReport, EvalSetup, MeanSe, SeedResult, UtilityOverSeeds, UtilityReference};
pub use rollout::{
    batch_seeds, episode_seeds, run_episodes, run_episodes_in_batches, DEFAULT_BATCH,
};
pub use write::write_results;

/// Errors of evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The environment could not be made or does not match the agent.
    #[error("{0}")]
    Env(#[from] diffmorl_envs::EnvError),
    /// The agent failed.
    #[error("agent: {0}")]
    Agent(AgentError),
    /// A metric could not be computed.
    #[error("metrics: {0}")]
    Metrics(#[from] diffmorl_metrics::MetricsError),
    /// Writing results failed.
    #[error("{0}")]
    Io(String),
    /// Inconsistent inputs.
    #[error("{0}")]
    Invalid(String),
}

/// The exact optimal return per preference for tasks whose front is known in closed
/// form (MO-LQR through its Riccati solution); `None` for other tasks.
pub fn known_front(env_id: &str, prefs: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    use diffmorl_envs::lqr::{optimal_front, MoLqrConfig};
    let n = match env_id {
        "MO-LQR-2obj" => 2,
        "MO-LQR-3obj" => 3,
        _ => return None,
    };
    optimal_front(&MoLqrConfig::with_objectives(n), prefs).ok()
}
