//! The planner's checkpoint: the shared format of [`diffmorl_nets::checkpoint`] (model,
//! EMA and Adam tensors plus JSON metadata) with [`PlannerMeta`] as its metadata.

use diffmorl_data::TrainingData;
use serde::{Deserialize, Serialize};

use crate::PlannerConfig;

pub use diffmorl_nets::checkpoint::{
    ensure_resumable, open_run, read_log, restore_adam, save, write_config, write_log,
    CheckpointParts, CHECKPOINT_FILE, FORMAT_NAME, FORMAT_VERSION,
};

/// A planner checkpoint.
pub type Checkpoint = diffmorl_nets::checkpoint::Checkpoint<PlannerMeta>;

/// What a trained planner needs besides its weights. The training data's description is
/// flattened into the same JSON object, so the metadata reads as one flat record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerMeta {
    /// Algorithm label (`diffmorl`).
    pub algo: String,
    /// The exact configuration of the run.
    pub config: PlannerConfig,
    /// Task, dimensions, normaliser, preference support and front of the training data.
    #[serde(flatten)]
    pub data: TrainingData,
}
