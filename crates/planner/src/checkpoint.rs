//! The planner's checkpoint: the shared format of [`diffmorl_nets::checkpoint`] (model,
//! EMA and Adam tensors plus JSON metadata) with [`PlannerMeta`] as its metadata.

use diffmorl_core::PreferenceRegion;
use diffmorl_data::fragments::Normaliser;
use serde::{Deserialize, Serialize};

use crate::PlannerConfig;

pub use diffmorl_nets::checkpoint::{
    open_run, read_log, restore_adam, save, write_config, write_log, CheckpointParts,
    CHECKPOINT_FILE, FORMAT_NAME, FORMAT_VERSION,
};

/// A planner checkpoint.
pub type Checkpoint = diffmorl_nets::checkpoint::Checkpoint<PlannerMeta>;

/// What a trained planner needs besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerMeta {
    /// Algorithm label (`diffmorl`).
    pub algo: String,
    /// The exact configuration of the run.
    pub config: PlannerConfig,
    /// Environment id of the training data.
    pub env_id: String,
    /// Objective names.
    pub objective_names: Vec<String>,
    /// State dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Objectives.
    pub n_objectives: usize,
    /// Normalisation of states, actions and returns.
    pub normaliser: Normaliser,
    /// Preference range and lacking regions of the training data.
    pub region: PreferenceRegion,
    /// Non-dominated returns of the training data (for plots).
    pub dataset_front: Vec<Vec<f64>>,
    /// Training data: (trajectories, steps, Σ of all returns) — resuming on other data is refused.
    pub dataset_fingerprint: (usize, usize, f64),
    /// Where the training data came from.
    pub dataset_name: String,
}
