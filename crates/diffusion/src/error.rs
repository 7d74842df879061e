//! Errors of the diffusion crate.

use thiserror::Error;

/// Everything that can go wrong when configuring the diffusion process, sampling or
/// copying EMA weights. Shape problems are caught before any tensor work starts so
/// that a misconfigured planner fails with a message instead of a libtorch panic.
#[derive(Debug, Error)]
pub enum DiffusionError {
    /// A configuration value is out of its valid range.
    #[error("invalid diffusion configuration: {0}")]
    InvalidConfig(String),
    /// A tensor handed in has the wrong shape for this diffusion process.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A variable expected in a `VarStore` (for EMA copies) is missing or differs in shape.
    #[error("variable mismatch: {0}")]
    Variable(String),
    /// An error reported by libtorch.
    #[error(transparent)]
    Tch(#[from] tch::TchError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, DiffusionError>;
