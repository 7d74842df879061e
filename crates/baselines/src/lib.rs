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

/// The baselines' errors: the method-neutral [`diffmorl_train::MethodError`].
pub use diffmorl_train::MethodError;
