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

/// DiffMORL's errors: the method-neutral [`diffmorl_train::MethodError`].
pub use diffmorl_train::MethodError;

/// Parses a device name: `cpu`, `cuda` or `cuda:N`.
pub fn parse_device(name: &str) -> Result<tch::Device, MethodError> {
    match name {
        "cpu" => Ok(tch::Device::Cpu),
        "cuda" => cuda(0),
        s if s.starts_with("cuda:") => s[5..]
            .parse::<usize>()
            .map_err(|_| MethodError::Config(format!("device '{s}': expected cuda:N")))
            .and_then(cuda),
        s => Err(MethodError::Config(format!(
            "unknown device '{s}' (expected cpu, cuda or cuda:N)"
        ))),
    }
}

fn cuda(i: usize) -> Result<tch::Device, MethodError> {
    if tch::Cuda::is_available() {
        Ok(tch::Device::Cuda(i))
    } else {
        Err(MethodError::Config(
            "--device cuda: libtorch sees no CUDA device in this build/machine".into(),
        ))
    }
}
