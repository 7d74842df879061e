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

/// Creates the output directory `out` of a whole pipeline (the demo, a case study),
/// refusing one that exists so that no earlier results are mixed with new ones.
pub(crate) fn create_fresh_dir(out: &std::path::Path) -> Result<(), ExperimentError> {
    let io_err = |e: std::io::Error| ExperimentError::Other(format!("{}: {e}", out.display()));
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io_err)?;
    }
    // One call that fails if the directory is there: no window between check and create.
    std::fs::create_dir(out).map_err(|e| match e.kind() {
        std::io::ErrorKind::AlreadyExists => ExperimentError::Other(format!(
            "{} already exists; choose another --out",
            out.display()
        )),
        _ => io_err(e),
    })
}
