//! Baselines trained on the same [`diffmorl_data::Dataset`], written to the same run
//! directories and checkpoint format ([`diffmorl_nets::checkpoint`]) and evaluated
//! through the same [`diffmorl_eval::Agent`] interface as the DiffMORL planner.
//!
//! So far: [`mlp_policy`], PEDA's MLP policies BC(P) (`train --algo bc`) and MORvS(P)
//! (`train --algo morvs`), one mechanism with a parameter. The other baselines of SPEC §5
//! (MODT(P), CQL(P), MODULI) are a later milestone.
#![warn(missing_docs)]

pub mod cql;
pub mod mlp_policy;
pub mod modt;
pub mod moduli;

pub use mlp_policy::{MlpPolicy, MlpPolicyConfig, PolicyKind};

/// Errors of the baselines.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// Bad configuration, override or run directory use.
    #[error("config: {0}")]
    Config(String),
    /// Data layer error.
    #[error(transparent)]
    Data(diffmorl_data::DataError),
    /// Network error.
    #[error(transparent)]
    Net(#[from] diffmorl_nets::NetError),
    /// Checkpoint or run-directory error (names the file).
    #[error(transparent)]
    Checkpoint(#[from] diffmorl_nets::checkpoint::CheckpointError),
    /// libtorch error.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// Training diverged.
    #[error("{0}")]
    Diverged(String),
}
