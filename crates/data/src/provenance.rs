//! What a trained run records about its training data: task, dimensions, normaliser,
//! preference support and front, how well the data does at each of its preferences, and a
//! fingerprint that refuses resuming on other data.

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
    /// How well the data does around each of its preferences
    /// ([`TrainingData::with_preference_quality`]); empty where the method did not ask for
    /// it, and in runs recorded before it existed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub preference_quality: Vec<PreferenceQuality>,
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
        let dataset_front = dataset.behaviour_front();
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
            preference_quality: Vec::new(),
            dataset_fingerprint: dataset.fingerprint(),
            dataset_name: name.to_string(),
        })
    }

    /// This description with [`TrainingData::preference_quality`] filled from `dataset` (the
    /// one it describes): [`preference_quality`] against the data's front.
    pub fn with_preference_quality(mut self, dataset: &Dataset) -> Self {
        self.preference_quality = preference_quality(dataset, &self.dataset_front);
        self
    }

    /// The part of the data's preference range where it does well: the per-objective
    /// range of the recorded preferences whose [`PreferenceQuality::utility`] is at least
    /// `min_utility`, with the data's lacking regions. `None` where no quality is recorded
    /// or no preference reaches `min_utility`.
    pub fn reliable_region(&self, min_utility: f64) -> Option<PreferenceRegion> {
        let full = (self.region.pref_min.clone(), self.region.pref_max.clone());
        let (pref_min, pref_max) = reliable_range(&self.preference_quality, min_utility, full)?;
        Some(PreferenceRegion {
            pref_min,
            pref_max,
            lacking: self.region.lacking.clone(),
        })
    }
}

/// DiffMORL's cpu `support.min_utility`: plan where the data's median own utility around a
/// preference is at least one half (docs/results/diffmorl-per-preference.md).
pub const RELIABLE_MIN_UTILITY: f64 = 0.5;

/// The per-objective range (min, max) of the preferences in `quality` whose utility is at
/// least `min_utility`; `None` where none is, and the data's `full` range where all are
/// (the scored trajectories of a thinned dataset need not reach its edges).
pub fn reliable_range(
    quality: &[PreferenceQuality],
    min_utility: f64,
    full: (Vec<f64>, Vec<f64>),
) -> Option<(Vec<f64>, Vec<f64>)> {
    if !quality.is_empty() && quality.iter().all(|q| q.utility >= min_utility) {
        return Some(full);
    }
    let mut good = quality.iter().filter(|q| q.utility >= min_utility);
    let first = good.next()?;
    let (mut lo, mut hi) = (first.preference.clone(), first.preference.clone());
    for q in good {
        for (i, &w) in q.preference.iter().enumerate() {
            lo[i] = lo[i].min(w);
            hi[i] = hi[i].max(w);
        }
    }
    Some((lo, hi))
}

/// How well the training data does around one of its preferences (see
/// [`preference_quality`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreferenceQuality {
    /// A trajectory's preference ω_τ.
    pub preference: Vec<f64>,
    /// The median, over the trajectories with the nearest preferences, of their own
    /// utility (1 = as good for its preference as the best of the data).
    pub utility: f64,
}

/// At most this many trajectories are scored, so that the neighbour search stays cheap on
/// the full-size D4MORL datasets (tens of thousands of trajectories); larger datasets are
/// thinned evenly.
pub const QUALITY_MAX_TRAJECTORIES: usize = 2000;

/// How well `dataset` does around each of its preferences. Each trajectory τ's own
/// utility is u_τ = ω_τ·(R_τ − z) / max_{p ∈ front} ω_τ·(p − z), z per objective the
/// smaller of 0 and the data's lowest return (the planner's normalisation low), so 1 means
/// as good for its own preference as the best trajectory of the data. A trajectory's entry
/// is the median of u over the max(10, n/20) trajectories with the nearest preferences
/// (Euclidean): where most behaviour of the data fails (amateur MO-Hopper falls in 81–94 %
/// of its trajectories at ω0 ≥ 0.48), that median is low even if a few trajectories
/// succeed. Deterministic: at most [`QUALITY_MAX_TRAJECTORIES`] trajectories, taken evenly.
pub fn preference_quality(dataset: &Dataset, front: &[Vec<f64>]) -> Vec<PreferenceQuality> {
    let returns = dataset.returns();
    let prefs = dataset.preference_rows();
    let n = returns.len();
    if n == 0 || front.is_empty() {
        return Vec::new();
    }
    let stride = n.div_ceil(QUALITY_MAX_TRAJECTORIES);
    let picked: Vec<usize> = (0..n).step_by(stride).collect();
    let k_obj = prefs[0].len();
    let low: Vec<f64> = (0..k_obj)
        .map(|i| returns.iter().map(|r| r[i]).fold(0.0, f64::min))
        .collect();
    let dot_shifted = |w: &[f64], r: &[f64]| -> f64 {
        w.iter()
            .zip(r)
            .zip(&low)
            .map(|((w, r), z)| w * (r - z))
            .sum()
    };
    let own: Vec<f64> = picked
        .iter()
        .map(|&i| {
            let best = front
                .iter()
                .map(|p| dot_shifted(&prefs[i], p))
                .fold(f64::NEG_INFINITY, f64::max);
            if best > 0.0 {
                dot_shifted(&prefs[i], &returns[i]) / best
            } else {
                1.0
            }
        })
        .collect();
    let m = picked.len();
    let k = (m / 20).max(10).min(m);
    picked
        .iter()
        .map(|&i| {
            let mut by_distance: Vec<(f64, f64)> = picked
                .iter()
                .zip(&own)
                .map(|(&j, &u)| {
                    let d: f64 = prefs[i]
                        .iter()
                        .zip(&prefs[j])
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    (d, u)
                })
                .collect();
            // Ties broken by the trajectories' order (a stable sort), so the result does
            // not depend on the platform's sort.
            by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut near: Vec<f64> = by_distance[..k].iter().map(|&(_, u)| u).collect();
            near.sort_by(f64::total_cmp);
            let utility = if k % 2 == 1 {
                near[k / 2]
            } else {
                0.5 * (near[k / 2 - 1] + near[k / 2])
            };
            PreferenceQuality {
                preference: prefs[i].clone(),
                utility,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DatasetBuilder, DatasetMeta, TrajectoryRef};

    /// `n` one-step trajectories at ω0 = i / (n − 1), each with return
    /// `(1 + ω0, 2 − ω0)` scaled by `scale(ω0)`.
    fn data(n: usize, scale: impl Fn(f64) -> f64) -> Dataset {
        let mut meta = DatasetMeta::new(1, 1, 2);
        meta.env_id = Some("toy".into());
        let mut b = DatasetBuilder::new(meta);
        for i in 0..n {
            let w0 = i as f64 / (n - 1) as f64;
            let s = scale(w0);
            b.push(TrajectoryRef {
                preference: &[w0, 1.0 - w0],
                observations: &[0.0],
                next_observations: &[0.0],
                actions: &[0.0],
                raw_rewards: &[s * (1.0 + w0), s * (2.0 - w0)],
                terminals: &[true],
            })
            .unwrap();
        }
        b.finish().unwrap()
    }

    fn described(d: &Dataset) -> TrainingData {
        TrainingData::describe(d, "toy", StateScaling::MinMax)
            .unwrap()
            .with_preference_quality(d)
    }

    /// Where every trajectory is as good as the data's best for its preference, the
    /// reliable region is the whole range; where the data fails above ω0 = 0.6 (a tenth of
    /// the return), it ends near there, by the median over the neighbours, not at the last
    /// preference a trajectory had.
    #[test]
    fn the_reliable_region_ends_where_the_data_stops_doing_well() {
        let good = described(&data(200, |_| 1.0));
        assert_eq!(good.preference_quality.len(), 200);
        let full = good.reliable_region(0.5).unwrap();
        assert_eq!(full.pref_min, good.region.pref_min);
        assert_eq!(full.pref_max, good.region.pref_max);

        // Above ω0 = 0.6 every other trajectory fails: the median of the neighbours is
        // still half good, half bad, and stays low only where most fail (above 0.8).
        let failing = described(&data(200, |w0| {
            if w0 > 0.8 || (w0 > 0.6 && ((w0 * 199.0).round() as usize).is_multiple_of(3)) {
                0.1
            } else {
                1.0
            }
        }));
        let r = failing.reliable_region(0.5).unwrap();
        assert!(
            (0.78..=0.83).contains(&r.pref_max[0]),
            "the region ends at {}",
            r.pref_max[0]
        );
        assert_eq!(r.pref_min[0], 0.0);
        assert!((r.pref_min[1] - (1.0 - r.pref_max[0])).abs() < 1e-12);
        // A threshold no trajectory reaches: no region; none recorded: none either.
        assert!(failing.reliable_region(1.5).is_none());
        let plain = TrainingData::describe(&data(5, |_| 1.0), "toy", StateScaling::MinMax).unwrap();
        assert!(plain.preference_quality.is_empty());
        assert!(plain.reliable_region(0.0).is_none());
    }

    /// Runs recorded before the field existed read back with none, and a description
    /// without quality writes no key (baselines' checkpoints stay as they were).
    #[test]
    fn preference_quality_is_optional_in_the_recorded_description() {
        let d = data(20, |_| 1.0);
        let plain = TrainingData::describe(&d, "toy", StateScaling::MinMax).unwrap();
        let json = serde_json::to_value(&plain).unwrap();
        assert!(json.get("preference_quality").is_none());
        let back: TrainingData = serde_json::from_value(json).unwrap();
        assert_eq!(back, plain);
        let with = described(&d);
        let back: TrainingData =
            serde_json::from_value(serde_json::to_value(&with).unwrap()).unwrap();
        assert_eq!(back, with);
        // Large datasets are thinned to QUALITY_MAX_TRAJECTORIES, evenly; where the data does
        // well everywhere the reliable region is still the whole range, to its edges.
        let big = described(&data(2 * QUALITY_MAX_TRAJECTORIES + 2, |_| 1.0));
        assert!(big.preference_quality.len() <= QUALITY_MAX_TRAJECTORIES);
        let scored_max = big
            .preference_quality
            .iter()
            .map(|q| q.preference[0])
            .fold(0.0, f64::max);
        assert!(scored_max < 1.0);
        assert_eq!(big.reliable_region(0.5).unwrap().pref_max[0], 1.0);
    }
}
