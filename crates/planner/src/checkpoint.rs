//! The planner's checkpoint: the shared format of [`diffmorl_train::checkpoint`] (model,
//! EMA and Adam tensors plus JSON metadata) with [`PlannerMeta`] as its metadata.

use diffmorl_data::TrainingData;
use serde::{Deserialize, Serialize};

use crate::PlannerConfig;

pub use diffmorl_train::checkpoint::{
    ensure_resumable, open_run, read_log, restore_adam, save, write_config, write_log,
    CheckpointParts, CHECKPOINT_FILE, FORMAT_NAME, FORMAT_VERSION,
};

/// The name DiffMORL's runs record (`--algo diffmorl`).
pub const ALGO: &str = "diffmorl";

/// A planner checkpoint.
pub type Checkpoint = diffmorl_train::checkpoint::Checkpoint<PlannerMeta>;

/// What a trained planner needs besides its weights. The training data's description is
/// flattened into the same JSON object, so the metadata reads as one flat record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerMeta {
    /// Algorithm label (`diffmorl`).
    pub algo: String,
    /// The exact configuration of the run.
    #[serde(deserialize_with = "config_of_checkpoint")]
    pub config: PlannerConfig,
    /// Task, dimensions, normaliser, preference support and front of the training data.
    #[serde(flatten)]
    pub data: TrainingData,
}

diffmorl_train::run_meta!(PlannerMeta, PlannerConfig);

/// Reads DiffMORL's checkpoint of `run` (a run directory or a checkpoint file), refusing
/// another method's by name.
pub fn load(
    run: &std::path::Path,
) -> Result<Checkpoint, diffmorl_train::checkpoint::CheckpointError> {
    diffmorl_train::load_run(run, &[ALGO], "DiffMORL ('diffmorl')")
}

/// Reads a checkpoint's configuration. Checkpoints written before `prediction` existed
/// trained ε-networks; a missing key must not take today's default (x₀), so it reads as
/// `epsilon`. `prediction` is the only key whose default changed that decides how a saved
/// planner samples; the EMA schedule (whose default changed too) matters for training
/// only, and resuming with another schedule is refused by the resume check.
fn config_of_checkpoint<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PlannerConfig, D::Error> {
    let mut v = serde_json::Value::deserialize(d)?;
    if let Some(o) = v.as_object_mut() {
        o.entry("prediction").or_insert_with(|| "epsilon".into());
    }
    serde_json::from_value(v).map_err(serde::de::Error::custom)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_config_without_prediction_reads_as_epsilon() {
        let mut v = serde_json::to_value(PlannerConfig::default()).unwrap();
        assert_eq!(v["prediction"], "sample");
        v.as_object_mut().unwrap().remove("prediction");
        let meta = serde_json::json!({ "config": v });
        let cfg = config_of_checkpoint(meta["config"].clone()).unwrap();
        assert_eq!(cfg.prediction, diffmorl_diffusion::Prediction::Epsilon);
        let full = serde_json::to_value(PlannerConfig::default()).unwrap();
        assert_eq!(
            config_of_checkpoint(full).unwrap().prediction,
            diffmorl_diffusion::Prediction::Sample
        );
    }
}
