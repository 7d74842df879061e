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
    /// A method's configuration, training or loading (every method's one error type).
    #[error(transparent)]
    Method(#[from] diffmorl_train::MethodError),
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
    /// Reading or writing a file or directory failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// A file that cannot be read as what it should be, or that fails a check; the
    /// message names the field and what was expected.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An output directory that must be new exists already.
    #[error("{} already exists; choose another --out", .0.display())]
    AlreadyExists(std::path::PathBuf),
    /// No registered method has this `--algo` name.
    #[error("unknown algorithm '{name}' (expected one of {known})")]
    UnknownAlgorithm {
        /// The name asked for.
        name: String,
        /// The registered names, comma-separated.
        known: String,
    },
    /// Sampler settings were given for a method that has no sampler.
    #[error("--sampler, --steps, --guidance and --temperature apply to diffmorl runs; {} is a {algo} run", run.display())]
    NoSampler {
        /// The run directory.
        run: std::path::PathBuf,
        /// Its method.
        algo: String,
    },
    /// An experiment cell finished with another configuration than the file now gives;
    /// its results are kept.
    #[error("cell {index} ({cell}) finished with another configuration ({what}); its results in {} are kept. Move that directory away to rerun the cell, or restore the settings it was run with", dir.display())]
    CellChanged {
        /// The cell's index.
        index: usize,
        /// Dataset / algorithm / seed.
        cell: String,
        /// Which settings differ.
        what: String,
        /// The cell's directory.
        dir: std::path::PathBuf,
    },
    /// A bad value of one argument or setting: the message names it and what was
    /// expected; [`ExperimentError::key`] gives the key without parsing the message.
    #[error("{message}")]
    BadValue {
        /// The argument or configuration key (`seeds`, `support`, `guidance`, …).
        key: String,
        /// What is wrong with its value.
        message: String,
    },
    /// A dataset recorded for another task than the one asked for.
    #[error("{} was collected on {recorded}, not on {asked}", path.display())]
    OtherTask {
        /// The dataset.
        path: std::path::PathBuf,
        /// The task it records.
        recorded: String,
        /// The task asked for.
        asked: String,
    },
    /// An error of one part of a larger input (an experiment file's algorithm, an
    /// evaluation's `--reference`), with that part named in front of it.
    #[error("{context}: {source}")]
    Within {
        /// The part, e.g. `algorithm BC(P)` or `--reference`.
        context: String,
        /// Its error (matched, and its key read, through it).
        #[source]
        source: Box<ExperimentError>,
    },
    /// A preference sampler refused (bounds that hold no preference).
    #[error(transparent)]
    Sampler(#[from] diffmorl_core::sampler::SamplerError),
    /// A preference grid refused (too few points for the objectives).
    #[error(transparent)]
    Grid(#[from] diffmorl_core::grid::GridError),
    /// A lacking region refused (centres, radii).
    #[error(transparent)]
    Region(#[from] diffmorl_core::region::RegionError),
    /// An agent's `reset` or `act` failed.
    #[error("{0}")]
    Agent(#[source] diffmorl_eval::AgentError),
    /// A dataset of an experiment whose recorded specification differs from the file's:
    /// its cells were trained on the recorded one.
    #[error("dataset '{dataset}' changed since its data was made: {} records a different specification of dataset '{dataset}' ({differences}), and its cells were trained on that data. Use a new output folder, or remove {} with its data and the cells on it", record.display(), record.display())]
    DatasetChanged {
        /// The dataset's name.
        dataset: String,
        /// The record of the specification it was made with (`data/<name>.json`).
        record: std::path::PathBuf,
        /// What differs.
        differences: String,
    },
    /// No PGMORL policy file for a task that generates D4MORL data.
    #[error("no policy file for {env}: set `policies = PATH` in the dataset or DIFFMORL_PGMORL to a folder holding {env}.safetensors. {}", diffmorl_collect::pgmorl::POLICY_SOURCE)]
    NoPolicyFile {
        /// The task.
        env: String,
    },
    /// A report asked of directories that hold no finished cell.
    #[error("no finished cells (no cell.json) under the given directories")]
    NoCells,
    /// A message from a caller outside this library (the command line's demo evaluation),
    /// kept as it was given.
    #[error("{0}")]
    Other(String),
}

impl ExperimentError {
    /// The argument or configuration key whose value was refused, where the error is one:
    /// [`ExperimentError::BadValue`], or a method's configuration error that names its key
    /// ([`diffmorl_core::config::ConfigError::BadValue`]).
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::BadValue { key, .. } => Some(key),
            Self::Within { source, .. } => source.key(),
            Self::Method(diffmorl_train::MethodError::Settings(e)) => e.key(),
            _ => None,
        }
    }

    /// `self`, as the error of the part `context` of a larger input.
    pub(crate) fn within(self, context: impl std::fmt::Display) -> Self {
        Self::Within {
            context: context.to_string(),
            source: Box::new(self),
        }
    }

    /// A bad value of `key`.
    pub(crate) fn bad_value(key: &str, message: impl std::fmt::Display) -> Self {
        Self::BadValue {
            key: key.to_string(),
            message: message.to_string(),
        }
    }

    /// An I/O error on `path`.
    pub(crate) fn io(path: &std::path::Path) -> impl Fn(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A problem with the file `path`.
    pub(crate) fn file(path: &std::path::Path, problem: impl std::fmt::Display) -> Self {
        Self::File {
            path: path.to_path_buf(),
            message: problem.to_string(),
        }
    }
}

/// Creates the output directory `out` of a whole pipeline (the demo, a case study),
/// refusing one that exists so that no earlier results are mixed with new ones.
pub(crate) fn create_fresh_dir(out: &std::path::Path) -> Result<(), ExperimentError> {
    let io_err = ExperimentError::io(out);
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(&io_err)?;
    }
    // One call that fails if the directory is there: no window between check and create.
    std::fs::create_dir(out).map_err(|e| match e.kind() {
        std::io::ErrorKind::AlreadyExists => ExperimentError::AlreadyExists(out.to_path_buf()),
        _ => io_err(e),
    })
}
