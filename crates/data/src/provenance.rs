//! What a trained run records about its training data: task, dimensions, normaliser,
//! preference support and front, and a fingerprint that refuses resuming on other data.

use diffmorl_core::PreferenceRegion;
use serde::{Deserialize, Serialize};

use crate::normaliser::{Normaliser, StateScaling};
use crate::{DataError, Dataset};

/// The training data as a run's checkpoint describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingData {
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
    /// The training data's fingerprint, see [`Dataset::fingerprint`].
    pub dataset_fingerprint: crate::DatasetFingerprint,
    /// Where the training data came from.
    pub dataset_name: String,
}

impl TrainingData {
    /// Describes `dataset` (named `name`), fitting the normaliser with `scaling`.
    ///
    /// # Errors
    /// If the dataset records no environment id.
    pub fn describe(
        dataset: &Dataset,
        name: &str,
        scaling: StateScaling,
    ) -> Result<Self, DataError> {
        let m = dataset.meta();
        let env_id = m.env_id.clone().ok_or_else(|| {
            DataError::Argument(format!(
                "{name}: the dataset records no environment id; cannot train on it"
            ))
        })?;
        let (pref_min, pref_max) = dataset.preference_range();
        let returns = dataset.returns();
        let dataset_front = diffmorl_metrics::non_dominated(&returns)
            .into_iter()
            .map(|i| returns[i].clone())
            .collect();
        Ok(Self {
            env_id,
            objective_names: m.objective_names.clone(),
            obs_dim: m.obs_dim,
            act_dim: m.act_dim,
            n_objectives: m.n_objectives,
            normaliser: Normaliser::fit(dataset, scaling),
            region: PreferenceRegion {
                pref_min,
                pref_max,
                lacking: m.lacking.clone(),
            },
            dataset_front,
            dataset_fingerprint: dataset.fingerprint(),
            dataset_name: name.to_string(),
        })
    }
}
