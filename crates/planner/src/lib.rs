//! The DiffMORL planner (the paper's §4 and App. A), readable top to bottom:
//!
//! - [`config`]: every hyper-parameter in one serialisable struct ([`PlannerConfig`]),
//!   with `key=value` overrides;
//! - [`train`]: the training loop of Alg. 1 — fragments → mixup → classifier-free
//!   ε-loss (eq. 7) → Adam → EMA — with progress, atomic resumable checkpoints;
//! - [`checkpoint`]: the on-disk checkpoint (safetensors: model, EMA, Adam moments; JSON
//!   metadata: config, normaliser, task, preference support);
//! - [`distill`]: few-step planning — a student that makes the guided many-step plan in
//!   1–2 unguided network evaluations;
//! - [`plan`]: Alg. 2 — the inpainting planner with guidance (eq. 8) that plans every
//!   preference of a batch at once and executes the first action ([`DiffmorlPlanner`]).
#![warn(missing_docs)]

pub mod checkpoint;
pub mod config;
pub mod diagnose;
pub mod distill;
pub mod plan;
pub mod train;

pub use checkpoint::{Checkpoint, PlannerMeta};
pub use config::{
    ActionSource, Distillation, Network, PlannerConfig, PreferenceSupport, ReturnTarget,
};
pub use plan::{DiffmorlPlanner, PlanProfile};
pub use train::{train, TrainOutcome, TrainProfile, TrainProgress};

/// Errors of training and planning.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    /// Bad configuration or override.
    #[error("config: {0}")]
    Config(String),
    /// A preset, file, override or value of the configuration refused, by case (a bad
    /// value names its key: [`diffmorl_core::config::ConfigError::BadValue`]).
    #[error("config: {0}")]
    Settings(#[from] diffmorl_core::config::ConfigError),
    /// Data layer error.
    #[error(transparent)]
    Data(#[from] diffmorl_data::DataError),
    /// Network error.
    #[error(transparent)]
    Net(#[from] diffmorl_nets::NetError),
    /// Diffusion error.
    #[error(transparent)]
    Diffusion(#[from] diffmorl_diffusion::DiffusionError),
    /// libtorch error.
    #[error("libtorch: {0}")]
    Tch(#[from] tch::TchError),
    /// Checkpoint or run-directory problem (names the file).
    #[error(transparent)]
    Checkpoint(#[from] diffmorl_train::checkpoint::CheckpointError),
    /// Training diverged.
    #[error("{0}")]
    Diverged(String),
}

/// Parses a device name: `cpu`, `cuda` or `cuda:N`.
pub fn parse_device(name: &str) -> Result<tch::Device, PlannerError> {
    match name {
        "cpu" => Ok(tch::Device::Cpu),
        "cuda" => cuda(0),
        s if s.starts_with("cuda:") => s[5..]
            .parse::<usize>()
            .map_err(|_| PlannerError::Config(format!("device '{s}': expected cuda:N")))
            .and_then(cuda),
        s => Err(PlannerError::Config(format!(
            "unknown device '{s}' (expected cpu, cuda or cuda:N)"
        ))),
    }
}

fn cuda(i: usize) -> Result<tch::Device, PlannerError> {
    if tch::Cuda::is_available() {
        Ok(tch::Device::Cuda(i))
    } else {
        Err(PlannerError::Config(
            "--device cuda: libtorch sees no CUDA device in this build/machine".into(),
        ))
    }
}

impl From<diffmorl_train::Diverged> for PlannerError {
    fn from(e: diffmorl_train::Diverged) -> Self {
        Self::Diverged(e.0)
    }
}
