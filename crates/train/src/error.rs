//! The one error type of every method's configuration, training and loading, so that a
//! method brings no error type of its own and every caller converts one.

use crate::checkpoint::CheckpointError;

/// What a method's configuration, training or loading can fail with. Each case keeps its
/// source; the command line prints the one-line message.
#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    /// A configuration value, override or argument refused for a reason no
    /// [`diffmorl_core::config::ConfigError`] case names (the message says which key).
    #[error("config: {0}")]
    Config(String),
    /// A preset, file, override or value of the configuration refused, by case (a bad
    /// value names its key: [`diffmorl_core::config::ConfigError::BadValue`]).
    #[error("config: {0}")]
    Settings(#[from] diffmorl_core::config::ConfigError),
    /// The data layer's error (the dataset, its fragments or normaliser).
    #[error(transparent)]
    Data(#[from] diffmorl_data::DataError),
    /// A network's error.
    #[error(transparent)]
    Net(#[from] diffmorl_nets::NetError),
    /// The diffusion process's or sampler's error.
    #[error(transparent)]
    Diffusion(#[from] diffmorl_diffusion::DiffusionError),
    /// libtorch's error.
    #[error("libtorch: {0}")]
    Tch(#[from] tch::TchError),
    /// A checkpoint or run-directory problem (names the file).
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// Training diverged.
    #[error("{0}")]
    Diverged(String),
}

impl From<crate::Diverged> for MethodError {
    fn from(e: crate::Diverged) -> Self {
        Self::Diverged(e.0)
    }
}
