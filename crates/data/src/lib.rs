//! Offline multi-objective datasets.
//!
//! A [`Dataset`] is a set of trajectories, each with one preference ω, states,
//! actions, vector rewards and terminal flags (the D4MORL layout of the paper's §5.1). It can be
//! - read and written in the project's native format ([`native`], safetensors with a
//!   JSON header, memory-mapped on load),
//! - read from and written to D4MORL pickles ([`d4morl`], through the data-only
//!   [`pickle`] reader that never runs code),
//! - made incomplete by removing preference regions ([`incomplete`]),
//! - summarised ([`stats`]: sizes, R_max, preference coverage, behaviour HV/SP),
//! - written while it is produced, in bounded memory ([`stream`]; collection and
//!   D4MORL regeneration, which run environments, are the `diffmorl-collect` crate).
//!
//! [`load`] and [`save`] pick the format from the file extension.
#![warn(missing_docs)]

pub mod d4morl;
pub mod dataset;
pub mod error;
pub mod fragments;
pub mod incomplete;
pub mod mixup;
pub mod native;
pub mod normaliser;
/// The data-only pickle reader and writer (the `diffmorl-pickle` crate).
pub use diffmorl_pickle as pickle;
pub mod points;
pub mod provenance;
pub mod stats;
pub mod stream;

pub use dataset::{Dataset, DatasetBuilder, DatasetFingerprint, DatasetMeta, TrajectoryRef};
pub use error::DataError;
pub use incomplete::make_incomplete;
pub use provenance::TrainingData;
pub use stats::DatasetStats;
pub use stream::{write_streamed, TrajectorySink, Written};

use diffmorl_core::OverwritePolicy;
use std::path::Path;

/// On-disk dataset formats, chosen by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `.safetensors`: the native format ([`native`]).
    Native,
    /// `.pkl` / `.pickle`: a D4MORL-layout pickle ([`d4morl`]).
    D4morlPickle,
}

impl Format {
    /// The format of `path`, from its extension.
    pub fn from_path(path: &Path) -> Result<Self, DataError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("safetensors") => Ok(Self::Native),
            Some("pkl") | Some("pickle") => Ok(Self::D4morlPickle),
            _ => Err(DataError::Format {
                path: path.to_path_buf(),
                message: "unknown dataset extension; expected .safetensors (native) or .pkl (D4MORL pickle)".into(),
            }),
        }
    }
}

/// Loads a dataset in the format given by the extension of `path`.
pub fn load(path: &Path) -> Result<Dataset, DataError> {
    // A folder or a FIFO would otherwise fail deep inside the reader with an OS message
    // ("No such device").
    if let Ok(m) = std::fs::metadata(path) {
        let what = if m.is_dir() {
            Some("a directory")
        } else if !m.is_file() {
            Some("not a regular file (a FIFO, socket or device)")
        } else {
            None
        };
        if let Some(what) = what {
            return Err(DataError::Format {
                path: path.to_path_buf(),
                message: format!("is {what}; expected a dataset file (.safetensors or .pkl)"),
            });
        }
    }
    let dataset = match Format::from_path(path)? {
        Format::Native => native::read(path),
        Format::D4morlPickle => d4morl::read(path),
    }?;
    // A dataset labelled with a registered task must have that task's shapes: a
    // mislabelled file would otherwise train and fail (or mislead) only at evaluation.
    if let Some(id) = &dataset.meta().env_id {
        if let Ok(env) = diffmorl_envs::make_env(id) {
            dataset
                .meta()
                .check_fits(env.spec())
                .map_err(|message| DataError::Format {
                    path: path.to_path_buf(),
                    message: format!("labelled {id}, but {message}"),
                })?;
        }
    }
    Ok(dataset)
}

/// Saves a dataset atomically in the format given by the extension of `path`.
pub fn save(dataset: &Dataset, path: &Path, policy: OverwritePolicy) -> Result<(), DataError> {
    match Format::from_path(path)? {
        Format::Native => native::write(dataset, path, policy),
        Format::D4morlPickle => d4morl::write(dataset, path, policy),
    }
}
