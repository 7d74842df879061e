//! Throughput measurements of diffmorl: the bodies of `diffmorl bench …`.
//!
//! Each benchmark is one function that takes a plain options struct, times the real code path
//! (the training step `train` runs, the planner `eval` uses, the environments and the D4MORL
//! generator as they are) and returns a report. A report is data (`Serialize`) and prints
//! itself (`Display`) as the lines and Markdown tables that `BENCHMARKS.md` quotes. The command
//! line only parses arguments into these options and prints the reports.
//!
//! * [`dataset::dataset`]: loading a D4MORL pickle and the native file (next to Python's
//!   `pickle.load`).
//! * [`network::train_step`] and [`network::planner`]: DiffMORL's training step and one guided
//!   plan for a batch of preferences.
//! * [`env::env`]: environment steps/s, one copy and many, with and without a PGMORL policy,
//!   next to the Python loop of `benchmarks/mujoco_python_loop.py`.
//! * [`generate::generate`]: D4MORL generation speed next to the Python loop.
//! * [`eval::full_eval`]: the cost of a whole evaluation of a trained planner.
//! * [`metrics::metrics`]: the non-dominated filter, hypervolume and sparsity on large
//!   seeded fronts.
//!
//! These are measurements, not tests: the numbers depend on the machine and its load.

#![warn(missing_docs)]

pub mod dataset;
pub mod env;
pub mod eval;
pub mod generate;
pub mod metrics;
pub mod network;
mod python;

use std::path::PathBuf;

/// Errors of a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Building or running the planner failed.
    #[error(transparent)]
    Planner(#[from] diffmorl_planner::MethodError),
    /// The trained planner of a run directory could not be loaded.
    #[error("loading the planner of {}", run.display())]
    Run {
        /// The run directory.
        run: PathBuf,
        /// Why.
        source: Box<diffmorl_planner::MethodError>,
    },
    /// Reading or writing a dataset failed.
    #[error(transparent)]
    Data(#[from] diffmorl_data::DataError),
    /// An environment could not be made or stepped.
    #[error(transparent)]
    Env(#[from] diffmorl_envs::EnvError),
    /// Sampling failed.
    #[error(transparent)]
    Diffusion(#[from] diffmorl_diffusion::DiffusionError),
    /// A metric could not be computed.
    #[error(transparent)]
    Metrics(#[from] diffmorl_metrics::MetricsError),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Tch(#[from] tch::TchError),
    /// A file or folder could not be used.
    #[error("{0}")]
    Io(String),
    /// The Python reference loop could not be run or failed.
    #[error("the Python reference loop failed: {0}")]
    Python(String),
    /// Options that cannot be measured.
    #[error("{0}")]
    Invalid(String),
}

impl BenchError {
    fn io(what: impl std::fmt::Display, e: impl std::fmt::Display) -> Self {
        Self::Io(format!("{what}: {e}"))
    }
}

/// The median of `v` (the upper one of the two middle values for an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Where the PGMORL policy files are: the given folder, else `$DIFFMORL_PGMORL`.
pub fn policy_dir(given: Option<PathBuf>) -> Option<PathBuf> {
    given.or_else(|| std::env::var_os("DIFFMORL_PGMORL").map(PathBuf::from))
}

/// The Python interpreter of the reference loops: the given one ("none" for no Python), else
/// `$DIFFMORL_PYTHON`.
pub fn python_interpreter(given: Option<PathBuf>) -> Option<PathBuf> {
    match given {
        Some(p) if p.as_os_str() == "none" => None,
        Some(p) => Some(p),
        None => std::env::var_os("DIFFMORL_PYTHON").map(PathBuf::from),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_is_the_middle_value() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 3.0);
    }

    #[test]
    fn python_none_means_no_python() {
        assert_eq!(python_interpreter(Some("none".into())), None);
        assert_eq!(
            python_interpreter(Some("/usr/bin/python3".into())),
            Some(PathBuf::from("/usr/bin/python3"))
        );
    }
}
