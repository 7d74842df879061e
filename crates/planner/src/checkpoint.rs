//! The planner's checkpoint: the shared format of [`diffmorl_train::checkpoint`] (model,
//! EMA and Adam tensors plus JSON metadata) with [`PlannerMeta`] as its metadata.

use crate::PlannerConfig;

pub use diffmorl_train::checkpoint::{
    ensure_resumable, open_run, read_log, restore_adam, save, write_config, write_log,
    CheckpointParts, CHECKPOINT_FILE, FORMAT_NAME, FORMAT_VERSION,
};

/// The name DiffMORL's runs record (`--algo diffmorl`).
pub const ALGO: &str = "diffmorl";

/// A planner checkpoint.
pub type Checkpoint = diffmorl_train::checkpoint::Checkpoint<PlannerMeta>;

/// What a trained planner needs besides its weights: its configuration and the
/// description of its training data (task, dimensions, normaliser, preference support and
/// quality, front). Planners trained before this layout recorded the data's fields beside
/// `algo` and `config`; [`RunMeta`](diffmorl_train::RunMeta) reads those too.
pub type PlannerMeta = diffmorl_train::RunMeta<PlannerConfig>;

/// Reads DiffMORL's checkpoint of `run` (a run directory or a checkpoint file), refusing
/// another method's by name.
pub fn load(
    run: &std::path::Path,
) -> Result<Checkpoint, diffmorl_train::checkpoint::CheckpointError> {
    diffmorl_train::load_run(run, &[ALGO], "DiffMORL ('diffmorl')")
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_data::normaliser::StateScaling;
    use diffmorl_data::TrainingData;

    fn toy_meta() -> PlannerMeta {
        let data = diffmorl_collect::behaviour_dataset("MO-LQR-2obj", 3, 0.1, 0).unwrap();
        PlannerMeta {
            algo: ALGO.into(),
            config: PlannerConfig::default(),
            extra: diffmorl_train::NoExtra {},
            data: TrainingData::describe(&data, "toy", StateScaling::MinMax).unwrap(),
        }
    }

    #[test]
    fn a_checkpoint_config_without_prediction_reads_as_epsilon() {
        let meta = toy_meta();
        let mut v = serde_json::to_value(&meta).unwrap();
        assert_eq!(v["config"]["prediction"], "sample");
        let full: PlannerMeta = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(
            full.config.prediction,
            diffmorl_diffusion::Prediction::Sample
        );
        v["config"].as_object_mut().unwrap().remove("prediction");
        let old: PlannerMeta = serde_json::from_value(v).unwrap();
        assert_eq!(
            old.config.prediction,
            diffmorl_diffusion::Prediction::Epsilon
        );
    }

    #[test]
    fn the_layout_of_before_with_the_data_beside_the_config_reads_the_same() {
        let meta = toy_meta();
        let nested = serde_json::to_value(&meta).unwrap();
        assert!(nested["data"].is_object(), "the data nests under `data`");
        // The layout planners recorded before: the data's fields beside algo and config.
        let mut flat = serde_json::Map::new();
        flat.insert("algo".into(), nested["algo"].clone());
        flat.insert("config".into(), nested["config"].clone());
        for (k, v) in nested["data"].as_object().unwrap() {
            flat.insert(k.clone(), v.clone());
        }
        let read: PlannerMeta = serde_json::from_value(flat.into()).unwrap();
        assert_eq!(read, meta);
    }
}
