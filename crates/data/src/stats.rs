//! Dataset summary (`diffmorl dataset stats`).

use serde::{Deserialize, Serialize};

use crate::{DataError, Dataset};

/// What `dataset stats` reports. Field names are the `--json` keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// Environment id, when the dataset records one.
    pub env_id: Option<String>,
    /// Number of trajectories.
    pub n_trajectories: usize,
    /// Number of steps over all trajectories.
    pub n_steps: usize,
    /// State dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Number of objectives.
    pub n_objectives: usize,
    /// Shortest and longest trajectory.
    pub min_length: usize,
    /// Longest trajectory.
    pub max_length: usize,
    /// Per objective, the largest trajectory return (sum of raw rewards).
    pub r_max: Vec<f64>,
    /// Smallest preference component per objective.
    pub pref_min: Vec<f64>,
    /// Largest preference component per objective.
    pub pref_max: Vec<f64>,
    /// Reference point used for `hv`.
    pub hv_reference: Vec<f64>,
    /// Hypervolume of the trajectory returns (the behaviour front).
    pub hv: f64,
    /// Sparsity of the behaviour front.
    pub sp: f64,
    /// Non-dominated trajectory returns.
    pub n_nondominated: usize,
    /// Number of lacking-region balls recorded in the dataset.
    pub n_lacking_balls: usize,
    /// Trajectories shorter than the longest (on the MuJoCo tasks: the robot fell).
    pub n_ended_early: usize,
    /// The preference range where the data does well around a preference (median own
    /// utility of the nearest trajectories at least
    /// [`crate::provenance::RELIABLE_MIN_UTILITY`]): where DiffMORL's cpu setting plans
    /// (`support.min_utility`); `None` where no preference reaches it.
    pub reliable_pref_min: Option<Vec<f64>>,
    /// Its largest preference component per objective.
    pub reliable_pref_max: Option<Vec<f64>>,
}

/// The HV reference point a dataset is summarised against by default: its task's
/// documented one, or the origin for a dataset that names no registered task.
pub fn default_reference(dataset: &Dataset) -> Vec<f64> {
    dataset
        .meta()
        .env_id
        .as_deref()
        .and_then(|id| diffmorl_envs::make_env(id).ok())
        .map(|e| e.spec().hv_reference.clone())
        .unwrap_or_else(|| vec![0.0; dataset.meta().n_objectives])
}

/// Summarises `dataset`, computing the behaviour front's HV against `reference`.
pub fn dataset_stats(dataset: &Dataset, reference: &[f64]) -> Result<DatasetStats, DataError> {
    let m = dataset.meta();
    let returns = dataset.returns();
    let front = diffmorl_metrics::summarize(&returns, reference)
        .map_err(|e| DataError::Argument(format!("behaviour front: {e}")))?;
    let (pref_min, pref_max) = dataset.preference_range();
    let lengths = dataset.offsets().windows(2).map(|w| w[1] - w[0]);
    let max_length = lengths.clone().max().unwrap_or(0);
    let quality = crate::provenance::preference_quality(dataset, &dataset.behaviour_front());
    let reliable = crate::provenance::reliable_range(
        &quality,
        crate::provenance::RELIABLE_MIN_UTILITY,
        (pref_min.clone(), pref_max.clone()),
    );
    Ok(DatasetStats {
        env_id: m.env_id.clone(),
        n_trajectories: dataset.len(),
        n_steps: dataset.n_steps(),
        obs_dim: m.obs_dim,
        act_dim: m.act_dim,
        n_objectives: m.n_objectives,
        min_length: lengths.clone().min().unwrap_or(0),
        max_length,
        n_ended_early: lengths.filter(|&l| l < max_length).count(),
        r_max: dataset.r_max(),
        pref_min,
        pref_max,
        hv_reference: reference.to_vec(),
        hv: front.hv,
        sp: front.sp,
        n_nondominated: front.n_nondominated,
        n_lacking_balls: m.lacking.balls.len(),
        reliable_pref_min: reliable.as_ref().map(|r| r.0.clone()),
        reliable_pref_max: reliable.map(|r| r.1),
    })
}

impl DatasetStats {
    /// Human-readable report.
    pub fn to_text(&self) -> String {
        let v = |x: &[f64]| {
            x.iter()
                .map(|v| format!("{v:.6}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let reliable = match (&self.reliable_pref_min, &self.reliable_pref_max) {
            (Some(lo), Some(hi)) => format!("[{}] .. [{}]", v(lo), v(hi)),
            _ => "none".to_string(),
        };
        format!(
            "env:                {}\ntrajectories:       {}\nsteps:              {} (length {}..{}; {} shorter than the longest)\nobs_dim / act_dim:  {} / {}\nobjectives:         {}\nR_max:              [{}]\npreference min:     [{}]\npreference max:     [{}]\nreliable range:     {} (median own utility of the nearest trajectories >= {})\nbehaviour HV:       {:.6e} (reference [{}])\nbehaviour SP:       {:.6e} ({} non-dominated returns)\nlacking-region balls: {}\n",
            self.env_id.as_deref().unwrap_or("(unknown)"),
            self.n_trajectories,
            self.n_steps,
            self.min_length,
            self.max_length,
            self.n_ended_early,
            self.obs_dim,
            self.act_dim,
            self.n_objectives,
            v(&self.r_max),
            v(&self.pref_min),
            v(&self.pref_max),
            reliable,
            crate::provenance::RELIABLE_MIN_UTILITY,
            self.hv,
            v(&self.hv_reference),
            self.sp,
            self.n_nondominated,
            self.n_lacking_balls,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::tests::toy;

    #[test]
    fn stats_of_toy() {
        let d = toy(5);
        let s = dataset_stats(&d, &[0.0, 0.0]).unwrap();
        assert_eq!(
            (s.n_trajectories, s.n_steps, s.min_length, s.max_length),
            (5, 15, 1, 5)
        );
        assert_eq!(s.r_max, vec![5.0, 1.5]);
        // Returns: (0,1) (0.5,1.5) (1.5,1.5) (3,1) (5,0); front (1.5,1.5) (3,1) (5,0) + ...
        // HV = 1.5·1.5 + (3−1.5)·1 + 0 = 3.75.
        assert!((s.hv - 3.75).abs() < 1e-12, "{}", s.hv);
        assert!(s.to_text().contains("trajectories:       5"));
        // Lengths 1..5: four end before the longest. Own utilities (against the front
        // (1.5,1.5), (3,1), (5,0)): 2/3, 5/6, 3/5, 2/3, 1; with five trajectories every
        // neighbourhood is all of them, median 2/3 >= 0.5: the whole range.
        assert_eq!(s.n_ended_early, 4);
        assert_eq!(s.reliable_pref_min, Some(vec![0.0, 0.0]));
        assert_eq!(s.reliable_pref_max, Some(vec![1.0, 1.0]));
        let q = crate::provenance::preference_quality(&d, &d.behaviour_front());
        let own: Vec<f64> = q.iter().map(|q| q.utility).collect();
        assert!(own.iter().all(|u| (u - 2.0 / 3.0).abs() < 1e-12), "{own:?}");
        assert!(crate::provenance::reliable_range(&q, 0.7, (vec![], vec![])).is_none());
    }
}
