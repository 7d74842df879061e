//! The paper's experiments as functions a user (or the CLI) calls.
//!
//! - [`experiment`]: the experiment runner (a TOML file of datasets × algorithms × seeds);
//! - [`report`]: the paper-layout tables (mean ± s.e., best marked, Best Count) and
//!   figures from finished cells;
//! - [`runs`]: one training run and one evaluation for every algorithm behind one
//!   interface (what `diffmorl train` / `diffmorl eval` call);
//! - [`grid`]: the grid case study (paper §5.2, Fig. 2);
//! - [`demo`]: the README's demo (`diffmorl demo`);
//! - [`method`] and [`methods`]: the interface every method implements and its registry.
#![warn(missing_docs)]

pub mod demo;
pub mod diagnose;
pub mod experiment;
pub mod grid;
pub mod method;
pub mod methods;
pub mod report;
pub mod runs;

pub use method::{Algorithm, Method};

/// Errors of an experiment (each wraps the layer that failed).
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Data layer.
    #[error(transparent)]
    Data(#[from] diffmorl_data::DataError),
    /// Planner.
    #[error(transparent)]
    Planner(#[from] diffmorl_planner::PlannerError),
    /// Baselines.
    #[error(transparent)]
    Baseline(#[from] diffmorl_baselines::BaselineError),
    /// Evaluation.
    #[error(transparent)]
    Eval(#[from] diffmorl_eval::EvalError),
    /// Environments.
    #[error(transparent)]
    Env(#[from] diffmorl_envs::EnvError),
    /// Checkpoint or run directory (names the file).
    #[error(transparent)]
    Checkpoint(#[from] diffmorl_train::checkpoint::CheckpointError),
    /// Plots.
    #[error(transparent)]
    Plot(#[from] diffmorl_plot::PlotError),
    /// Metrics.
    #[error(transparent)]
    Metrics(#[from] diffmorl_metrics::MetricsError),
    /// Anything else (names the file or setting).
    #[error("{0}")]
    Other(String),
}
