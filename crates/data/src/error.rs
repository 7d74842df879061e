//! Errors of the data layer. Every message names the file (when there is one), the
//! trajectory and field, and what was expected.

use std::path::PathBuf;

use crate::pickle::PickleError;

/// Anything that can go wrong reading, writing or validating a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file system failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not in the expected format.
    #[error("{}: {message}", path.display())]
    Format {
        /// File concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The pickle reader refused the file.
    #[error("{}: not a readable D4MORL pickle: {source}", path.display())]
    Pickle {
        /// File concerned.
        path: PathBuf,
        /// Reader error.
        source: PickleError,
    },
    /// A trajectory has a bad field.
    #[error("{}trajectory {trajectory}, field '{field}': {message}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Invalid {
        /// File concerned, if the data came from one.
        path: Option<PathBuf>,
        /// Trajectory index (0-based).
        trajectory: usize,
        /// Field name as in the D4MORL layout.
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The dataset has no trajectories.
    #[error("{}dataset has no trajectories", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Empty {
        /// File concerned, if any.
        path: Option<PathBuf>,
    },
    /// An argument is inconsistent with the dataset (e.g. a centre of the wrong dimension).
    #[error("{0}")]
    Argument(String),
}

impl DataError {
    /// Attaches `path` to errors that were raised without knowing the file.
    pub fn in_file(self, file: &std::path::Path) -> Self {
        match self {
            DataError::Invalid {
                path: None,
                trajectory,
                field,
                message,
            } => DataError::Invalid {
                path: Some(file.to_path_buf()),
                trajectory,
                field,
                message,
            },
            DataError::Empty { path: None } => DataError::Empty {
                path: Some(file.to_path_buf()),
            },
            other => other,
        }
    }
}

impl From<(PathBuf, std::io::Error)> for DataError {
    fn from((path, source): (PathBuf, std::io::Error)) -> Self {
        DataError::Io { path, source }
    }
}
