//! Baselines trained on the same [`diffmorl_data::Dataset`], written to the same run
//! directories and checkpoint format ([`diffmorl_train::checkpoint`]) and evaluated
//! through the same [`diffmorl_eval::Agent`] interface as the DiffMORL planner.
//!
//! - [`mlp_policy`]: PEDA's MLP policies BC(P) (`--algo bc`) and MORvS(P) (`--algo morvs`),
//!   one mechanism with a parameter;
//! - [`modt`]: MODT(P), the Decision Transformer with ω on every token (`--algo modt`);
//! - [`cql`]: CQL(P), conservative Q-learning on the scalarised reward (`--algo cql`);
//! - [`moduli`]: MODULI, the state-only DiT diffusion planner with inverse dynamics and its
//!   sliding guidance (`--algo moduli`).
//!
//! Every module has the same surface: a config with `cpu` / `paper` presets, file and
//! `key=value` overrides; `train` into a resumable run directory; an agent type with
//! `load`. Every baseline applies the same [`diffmorl_data::mixup::Augmentation`] to its
//! batches (paper Fig. 5).
#![warn(missing_docs)]

pub mod cql;
pub mod mlp_policy;
pub mod modt;
pub mod moduli;

pub use cql::{CqlConfig, CqlPolicy};
pub use mlp_policy::{MlpPolicy, MlpPolicyConfig, PolicyKind};
pub use modt::{Modt, ModtConfig};
pub use moduli::{Moduli, ModuliConfig};

/// Errors of the baselines.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// Bad configuration, override or run directory use.
    #[error("config: {0}")]
    Config(String),
    /// A preset, file, override or value of the configuration refused, by case (a bad
    /// value names its key: [`diffmorl_core::config::ConfigError::BadValue`]).
    #[error("config: {0}")]
    Settings(#[from] diffmorl_core::config::ConfigError),
    /// Data layer error.
    #[error(transparent)]
    Data(diffmorl_data::DataError),
    /// Network error.
    #[error(transparent)]
    Net(#[from] diffmorl_nets::NetError),
    /// Checkpoint or run-directory error (names the file).
    #[error(transparent)]
    Checkpoint(#[from] diffmorl_train::checkpoint::CheckpointError),
    /// libtorch error.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// Training diverged.
    #[error("{0}")]
    Diverged(String),
}

impl From<diffmorl_train::Diverged> for BaselineError {
    fn from(e: diffmorl_train::Diverged) -> Self {
        Self::Diverged(e.0)
    }
}
