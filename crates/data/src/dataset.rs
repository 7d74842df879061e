//! The in-memory trajectory dataset.
//!
//! Storage is struct-of-arrays: all steps of all trajectories in flat row-major
//! buffers, plus trajectory offsets. That is what training wants (fragments are slices)
//! and what the native format stores, so loading is a copy, not a rebuild.
//!
//! Observations and actions are kept as `f32` (networks work in f32 and a 50 000
//! trajectory D4MORL file would need ~8 GB in f64); rewards and preferences are kept as
//! `f64` because returns and metrics must be exact. Converting a float64 D4MORL pickle
//! therefore rounds observations and actions to the nearest f32 (relative error ≤ 6e-8).

use diffmorl_core::{validate_preference, LackingRegion};
use serde::{Deserialize, Serialize};

use crate::DataError;

/// What a dataset is about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetMeta {
    /// Environment id (e.g. `MO-HalfCheetah-v2`), when known.
    pub env_id: Option<String>,
    /// State dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Number of objectives.
    pub n_objectives: usize,
    /// Objective names, when known (empty otherwise).
    #[serde(default)]
    pub objective_names: Vec<String>,
    /// Preference regions removed from this dataset (empty for a complete dataset).
    #[serde(default)]
    pub lacking: LackingRegion,
}

impl DatasetMeta {
    /// Metadata with only the dimensions set.
    pub fn new(obs_dim: usize, act_dim: usize, n_objectives: usize) -> Self {
        Self {
            env_id: None,
            obs_dim,
            act_dim,
            n_objectives,
            objective_names: Vec::new(),
            lacking: LackingRegion::default(),
        }
    }

    /// Checks the dimensions (and the objective names, when the dataset records them)
    /// against the task `spec`; the message names the field, the dataset's value and the
    /// task's. The environment id is the caller's to compare.
    pub fn check_fits(&self, spec: &diffmorl_envs::EnvSpec) -> Result<(), String> {
        for (field, have, want) in [
            ("obs_dim", self.obs_dim, spec.obs_dim),
            ("act_dim", self.act_dim, spec.act_dim),
            ("n_objectives", self.n_objectives, spec.n_objectives),
        ] {
            if have != want {
                return Err(format!("{field} is {have}, but {} has {want}", spec.id));
            }
        }
        if !self.objective_names.is_empty() && self.objective_names != spec.objective_names {
            return Err(format!(
                "objective_names are [{}], but {} has [{}]",
                self.objective_names.join(", "),
                spec.id,
                spec.objective_names.join(", ")
            ));
        }
        Ok(())
    }
}

/// The training data a run records ([`Dataset::fingerprint`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DatasetFingerprint {
    /// Trajectories, steps and the SHA-256 (hex) of the data's arrays.
    Sha256 {
        /// Trajectories.
        trajectories: usize,
        /// Steps.
        steps: usize,
        /// Hex digest.
        sha256: String,
    },
    /// What runs recorded before: (trajectories, steps, Σ of every raw reward). The sum
    /// is `null` where it overflowed (such runs could not be read back before).
    Sum(usize, usize, Option<f64>),
}

impl DatasetFingerprint {
    /// True if `dataset` is the data this fingerprint was taken of (a recorded sum is
    /// compared as it was computed, so that runs written before the hash still resume).
    pub fn matches(&self, dataset: &Dataset) -> bool {
        match self {
            Self::Sha256 { .. } => *self == dataset.fingerprint(),
            Self::Sum(n, steps, sum) => {
                let now: f64 = dataset.raw_rewards().iter().sum();
                *n == dataset.len() && *steps == dataset.n_steps() && sum.is_some_and(|s| s == now)
            }
        }
    }
}

/// A set of trajectories with one preference each.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    meta: DatasetMeta,
    /// `offsets[i]..offsets[i+1]` are the steps of trajectory i.
    offsets: Vec<usize>,
    preferences: Vec<f64>,
    observations: Vec<f32>,
    next_observations: Vec<f32>,
    actions: Vec<f32>,
    raw_rewards: Vec<f64>,
    terminals: Vec<bool>,
}

/// A borrowed view of one trajectory (all slices row-major over its T steps).
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryRef<'a> {
    /// Preference ω (n_objectives).
    pub preference: &'a [f64],
    /// States before each step (T × obs_dim).
    pub observations: &'a [f32],
    /// States after each step (T × obs_dim).
    pub next_observations: &'a [f32],
    /// Actions sent to the environment (T × act_dim).
    pub actions: &'a [f32],
    /// Unweighted reward vectors (T × n_objectives).
    pub raw_rewards: &'a [f64],
    /// Episode-end flags (T); D4MORL sets the last one even on a time-out.
    pub terminals: &'a [bool],
}

impl TrajectoryRef<'_> {
    /// Number of steps T.
    pub fn len(&self) -> usize {
        self.terminals.len()
    }

    /// True if the trajectory has no steps (never for validated datasets).
    pub fn is_empty(&self) -> bool {
        self.terminals.is_empty()
    }

    /// Undiscounted vector return Σ_t r_t.
    pub fn vector_return(&self) -> Vec<f64> {
        let n = self.preference.len();
        let mut g = vec![0.0; n];
        for r in self.raw_rewards.chunks_exact(n) {
            for (gi, ri) in g.iter_mut().zip(r) {
                *gi += ri;
            }
        }
        g
    }
}

impl Dataset {
    /// Metadata.
    pub fn meta(&self) -> &DatasetMeta {
        &self.meta
    }

    /// Mutable metadata (env id, objective names, lacking region); dimensions are fixed
    /// by the data and checked again when the dataset is written.
    pub fn meta_mut(&mut self) -> &mut DatasetMeta {
        &mut self.meta
    }

    /// Number of trajectories.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// True if there are no trajectories.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// What a run records of its training data to refuse resuming or distilling on other
    /// data: the counts and a SHA-256 of every array (little-endian bytes, in a fixed
    /// order), so that it is exact and always a readable number, whatever the rewards.
    pub fn fingerprint(&self) -> DatasetFingerprint {
        use sha2::Digest;
        fn feed<T, const N: usize>(h: &mut sha2::Sha256, xs: &[T], le: impl Fn(&T) -> [u8; N]) {
            let mut buf = Vec::with_capacity(4096 * N);
            for chunk in xs.chunks(4096) {
                buf.clear();
                for x in chunk {
                    buf.extend_from_slice(&le(x));
                }
                h.update(&buf);
            }
        }
        let mut h = sha2::Sha256::new();
        let dims = [self.meta.obs_dim, self.meta.act_dim, self.meta.n_objectives];
        feed(&mut h, &dims, |&d| (d as u64).to_le_bytes());
        feed(&mut h, &self.offsets, |&o| (o as u64).to_le_bytes());
        feed(&mut h, &self.preferences, |v| v.to_le_bytes());
        for a in [&self.observations, &self.next_observations, &self.actions] {
            feed(&mut h, a, |v| v.to_le_bytes());
        }
        feed(&mut h, &self.raw_rewards, |v| v.to_le_bytes());
        feed(&mut h, &self.terminals, |&t| [t as u8]);
        let digest = h.finalize();
        DatasetFingerprint::Sha256 {
            trajectories: self.len(),
            steps: self.n_steps(),
            sha256: digest.iter().map(|b| format!("{b:02x}")).collect(),
        }
    }

    /// Total number of steps.
    pub fn n_steps(&self) -> usize {
        self.terminals.len()
    }

    /// Trajectory `i`. Panics if `i >= len()`.
    pub fn trajectory(&self, i: usize) -> TrajectoryRef<'_> {
        let (a, b) = (self.offsets[i], self.offsets[i + 1]);
        let (o, u, n) = (self.meta.obs_dim, self.meta.act_dim, self.meta.n_objectives);
        TrajectoryRef {
            preference: &self.preferences[i * n..(i + 1) * n],
            observations: &self.observations[a * o..b * o],
            next_observations: &self.next_observations[a * o..b * o],
            actions: &self.actions[a * u..b * u],
            raw_rewards: &self.raw_rewards[a * n..b * n],
            terminals: &self.terminals[a..b],
        }
    }

    /// All trajectories in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = TrajectoryRef<'_>> + '_ {
        (0..self.len()).map(|i| self.trajectory(i))
    }

    /// The dimensions a method's memory grows with ([`diffmorl_core::memory::TaskShape`]).
    pub fn task_shape(&self) -> diffmorl_core::memory::TaskShape {
        diffmorl_core::memory::TaskShape {
            obs_dim: self.meta.obs_dim,
            act_dim: self.meta.act_dim,
            n_objectives: self.meta.n_objectives,
            longest_trajectory: self.longest_trajectory(),
        }
    }

    /// Steps of the longest trajectory (at least 1): the episode length a sequence model
    /// sizes its timestep embedding or return horizon by.
    pub fn longest_trajectory(&self) -> usize {
        self.offsets
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(1)
            .max(1)
    }

    /// Trajectory offsets into the step arrays (len() + 1 entries).
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// All preferences, row-major (len() × n_objectives).
    pub fn preferences(&self) -> &[f64] {
        &self.preferences
    }

    /// All observations, row-major (n_steps() × obs_dim).
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }

    /// All next observations, row-major (n_steps() × obs_dim).
    pub fn next_observations(&self) -> &[f32] {
        &self.next_observations
    }

    /// All actions, row-major (n_steps() × act_dim).
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }

    /// All reward vectors, row-major (n_steps() × n_objectives).
    pub fn raw_rewards(&self) -> &[f64] {
        &self.raw_rewards
    }

    /// All terminal flags (n_steps()).
    pub fn terminals(&self) -> &[bool] {
        &self.terminals
    }

    /// Undiscounted vector return of every trajectory.
    pub fn returns(&self) -> Vec<Vec<f64>> {
        self.iter().map(|t| t.vector_return()).collect()
    }

    /// The non-dominated returns of the trajectories (the behaviour front), in trajectory
    /// order.
    pub fn behaviour_front(&self) -> Vec<Vec<f64>> {
        let returns = self.returns();
        diffmorl_metrics::non_dominated(&returns)
            .into_iter()
            .map(|i| returns[i].clone())
            .collect()
    }

    /// Preference of every trajectory.
    pub fn preference_rows(&self) -> Vec<Vec<f64>> {
        self.preferences
            .chunks_exact(self.meta.n_objectives)
            .map(<[f64]>::to_vec)
            .collect()
    }

    /// R_max: per objective, the largest trajectory return (PEDA `max_each_obj_traj`).
    pub fn r_max(&self) -> Vec<f64> {
        let mut m = vec![f64::NEG_INFINITY; self.meta.n_objectives];
        for g in self.returns() {
            for (mi, gi) in m.iter_mut().zip(g) {
                *mi = mi.max(gi);
            }
        }
        m
    }

    /// Smallest and largest preference component per objective.
    pub fn preference_range(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.meta.n_objectives;
        let mut lo = vec![f64::INFINITY; n];
        let mut hi = vec![f64::NEG_INFINITY; n];
        for p in self.preferences.chunks_exact(n) {
            for i in 0..n {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        (lo, hi)
    }

    /// The trajectories for which `keep` is true, in order, with the same metadata.
    pub fn filter(&self, mut keep: impl FnMut(TrajectoryRef<'_>) -> bool) -> Dataset {
        let mut b = DatasetBuilder::new(self.meta.clone());
        for t in self.iter() {
            if keep(t) {
                b.push_unchecked(t);
            }
        }
        b.data
    }

    /// Concatenates datasets with equal dimensions (PEDA accepts several dataset names).
    pub fn concat(parts: &[Dataset]) -> Result<Dataset, DataError> {
        let first = parts.first().ok_or(DataError::Empty { path: None })?;
        let mut b = DatasetBuilder::new(first.meta.clone());
        for (k, d) in parts.iter().enumerate() {
            let (m, f) = (&d.meta, &first.meta);
            if (m.obs_dim, m.act_dim, m.n_objectives) != (f.obs_dim, f.act_dim, f.n_objectives) {
                return Err(DataError::Argument(format!(
                    "cannot concatenate: part {k} has dims (obs {}, act {}, objectives {}), part 0 has ({}, {}, {})",
                    m.obs_dim, m.act_dim, m.n_objectives, f.obs_dim, f.act_dim, f.n_objectives
                )));
            }
            for t in d.iter() {
                b.push_unchecked(t);
            }
        }
        Ok(b.data)
    }
}

/// Builds a [`Dataset`] trajectory by trajectory, validating each one.
#[derive(Debug, Clone)]
pub struct DatasetBuilder {
    data: Dataset,
}

fn invalid(trajectory: usize, field: &str, message: String) -> DataError {
    DataError::Invalid {
        path: None,
        trajectory,
        field: field.to_string(),
        message,
    }
}

fn check_finite<T: Copy + Into<f64>>(
    values: &[T],
    width: usize,
    trajectory: usize,
    field: &str,
) -> Result<(), DataError> {
    if let Some(pos) = values.iter().position(|v| !(*v).into().is_finite()) {
        return Err(invalid(
            trajectory,
            field,
            format!(
                "value at step {}, column {} is {} (expected a finite number)",
                pos / width.max(1),
                pos % width.max(1),
                (values[pos]).into()
            ),
        ));
    }
    Ok(())
}

/// The checks of [`DatasetBuilder::push`] for trajectory `i` of a dataset described by `m`
/// (shapes, finiteness, a preference on the simplex), shared with the streaming writers.
pub(crate) fn check_trajectory(
    m: &DatasetMeta,
    i: usize,
    t: &TrajectoryRef<'_>,
) -> Result<(), DataError> {
    let steps = t.terminals.len();
    if steps == 0 {
        return Err(invalid(
            i,
            "terminals",
            "trajectory has 0 steps (expected at least 1)".into(),
        ));
    }
    for (field, len, width) in [
        ("observations", t.observations.len(), m.obs_dim),
        ("next_observations", t.next_observations.len(), m.obs_dim),
        ("actions", t.actions.len(), m.act_dim),
        ("raw_rewards", t.raw_rewards.len(), m.n_objectives),
    ] {
        if len != steps * width {
            return Err(invalid(
                i,
                field,
                format!(
                    "has {len} values, expected {steps} steps × {width} = {}",
                    steps * width
                ),
            ));
        }
    }
    validate_preference(t.preference, m.n_objectives)
        .map_err(|e| invalid(i, "preference", e.to_string()))?;
    check_finite(t.observations, m.obs_dim, i, "observations")?;
    check_finite(t.next_observations, m.obs_dim, i, "next_observations")?;
    check_finite(t.actions, m.act_dim, i, "actions")?;
    check_finite(t.raw_rewards, m.n_objectives, i, "raw_rewards")?;
    // Finite rewards can still sum to an infinite return (1.7e307 a step over 500 steps),
    // which every later step (the normaliser, the behaviour front, the loss) would meet
    // without a name.
    for (k, g) in t.vector_return().iter().enumerate() {
        if !g.is_finite() {
            return Err(invalid(
                i,
                "raw_rewards",
                format!(
                    "objective {k}'s rewards sum to a return of {g} over {steps} steps \
                     (expected a finite return; rescale the rewards)"
                ),
            ));
        }
    }
    Ok(())
}

impl DatasetBuilder {
    /// An empty dataset with these dimensions.
    pub fn new(meta: DatasetMeta) -> Self {
        Self {
            data: Dataset {
                meta,
                offsets: vec![0],
                preferences: Vec::new(),
                observations: Vec::new(),
                next_observations: Vec::new(),
                actions: Vec::new(),
                raw_rewards: Vec::new(),
                terminals: Vec::new(),
            },
        }
    }

    /// Reserves room for `trajectories` trajectories of `steps` steps in total.
    pub fn reserve(&mut self, trajectories: usize, steps: usize) {
        let d = &mut self.data;
        let m = &d.meta;
        d.offsets.reserve(trajectories);
        d.preferences.reserve(trajectories * m.n_objectives);
        d.observations.reserve(steps * m.obs_dim);
        d.next_observations.reserve(steps * m.obs_dim);
        d.actions.reserve(steps * m.act_dim);
        d.raw_rewards.reserve(steps * m.n_objectives);
        d.terminals.reserve(steps);
    }

    /// The metadata the dataset is being built with.
    pub fn meta(&self) -> &DatasetMeta {
        &self.data.meta
    }

    /// Number of trajectories pushed so far.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True if nothing was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Appends one trajectory after checking shapes (T ≥ 1 steps, every array T rows of
    /// the right width), finiteness and that the preference is on the simplex.
    pub fn push(&mut self, t: TrajectoryRef<'_>) -> Result<(), DataError> {
        check_trajectory(&self.data.meta, self.data.len(), &t)?;
        self.push_unchecked(t);
        Ok(())
    }

    fn push_unchecked(&mut self, t: TrajectoryRef<'_>) {
        let d = &mut self.data;
        d.preferences.extend_from_slice(t.preference);
        d.observations.extend_from_slice(t.observations);
        d.next_observations.extend_from_slice(t.next_observations);
        d.actions.extend_from_slice(t.actions);
        d.raw_rewards.extend_from_slice(t.raw_rewards);
        d.terminals.extend_from_slice(t.terminals);
        d.offsets.push(d.terminals.len());
    }

    /// The dataset; an error if it has no trajectories.
    pub fn finish(self) -> Result<Dataset, DataError> {
        if self.data.is_empty() {
            return Err(DataError::Empty { path: None });
        }
        Ok(self.data)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small 2-objective dataset: trajectory i has T = i + 1 steps, ω0 = i / (n − 1).
    pub(crate) fn toy(n: usize) -> Dataset {
        let mut b = DatasetBuilder::new(DatasetMeta::new(2, 1, 2));
        for i in 0..n {
            let t = i + 1;
            let w0 = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.5
            };
            let obs: Vec<f32> = (0..2 * t).map(|k| (i * 100 + k) as f32).collect();
            let next: Vec<f32> = obs.iter().map(|x| x + 0.5).collect();
            let act: Vec<f32> = (0..t).map(|k| k as f32 * 0.1).collect();
            let rew: Vec<f64> = (0..t).flat_map(|_| [w0, 1.0 - w0]).collect();
            let mut term = vec![false; t];
            term[t - 1] = true;
            b.push(TrajectoryRef {
                preference: &[w0, 1.0 - w0],
                observations: &obs,
                next_observations: &next,
                actions: &act,
                raw_rewards: &rew,
                terminals: &term,
            })
            .unwrap();
        }
        b.finish().unwrap()
    }

    /// A run records its data by a hash that is always readable back: rewards of 1e306
    /// summed to inf, which JSON stored as `null` and no run could read again. Fingerprints
    /// written before (a sum) still read and still match their data.
    #[test]
    fn fingerprints_read_back_whatever_the_rewards_and_old_ones_still_match() {
        let mut huge = toy(4);
        huge.raw_rewards.iter_mut().for_each(|r| *r = 1e307);
        assert!(huge.raw_rewards().iter().sum::<f64>().is_infinite());
        let f = huge.fingerprint();
        let json = serde_json::to_string(&f).unwrap();
        let back: DatasetFingerprint = serde_json::from_str(&json).unwrap();
        assert_eq!(back, f);
        assert!(back.matches(&huge));
        // Any change of the data changes it.
        let mut other = huge.clone();
        other.raw_rewards[3] = 1e306;
        assert!(!f.matches(&other));
        let mut moved = huge.clone();
        moved.observations[0] += 1.0;
        assert!(!f.matches(&moved));
        // The format of earlier runs: [trajectories, steps, sum].
        let d = toy(4);
        let sum: f64 = d.raw_rewards().iter().sum();
        let old: DatasetFingerprint = serde_json::from_str(&format!("[4, 10, {sum}]")).unwrap();
        assert!(old.matches(&d));
        let wrong: DatasetFingerprint = serde_json::from_str("[4, 10, 1.5]").unwrap();
        assert!(!wrong.matches(&d));
        let null: DatasetFingerprint = serde_json::from_str("[4, 10, null]").unwrap();
        assert!(!null.matches(&d));
    }

    /// Rewards that are finite but sum to an infinite return are refused when the
    /// trajectory is read, naming the trajectory and the field, instead of surfacing as
    /// a NaN loss or a non-finite front point with no name.
    #[test]
    fn rewards_that_overflow_the_return_are_refused_by_trajectory_and_field() {
        let mut b = DatasetBuilder::new(DatasetMeta::new(1, 1, 2));
        let ok_rew = [1.0, 2.0, 3.0, 4.0];
        let t = |rew: &'static [f64]| TrajectoryRef {
            preference: &[0.5, 0.5],
            observations: &[0.0, 1.0],
            next_observations: &[1.0, 2.0],
            actions: &[0.0, 0.0],
            raw_rewards: rew,
            terminals: &[false, true],
        };
        b.push(TrajectoryRef {
            raw_rewards: &ok_rew,
            ..t(&[0.0; 4])
        })
        .unwrap();
        let e = b
            .push(t(&[1.0, 1.7e308, 1.0, 1.7e308]))
            .unwrap_err()
            .to_string();
        for needle in ["trajectory 1", "raw_rewards", "objective 1", "inf"] {
            assert!(e.contains(needle), "'{needle}' not in: {e}");
        }
    }

    #[test]
    fn views_and_summaries() {
        let d = toy(5);
        assert_eq!(d.len(), 5);
        assert_eq!(d.n_steps(), 15);
        let t = d.trajectory(2);
        assert_eq!(t.len(), 3);
        assert_eq!(t.observations[0], 200.0);
        assert_eq!(t.preference, &[0.5, 0.5]);
        assert_eq!(t.vector_return(), vec![1.5, 1.5]);
        // Trajectory 4: 5 steps of (1, 0); trajectory 0: 1 step of (0, 1).
        assert_eq!(d.r_max(), vec![5.0, 1.5]);
        let (lo, hi) = d.preference_range();
        assert_eq!((lo, hi), (vec![0.0, 0.0], vec![1.0, 1.0]));
        let f = d.filter(|t| t.preference[0] >= 0.5);
        assert_eq!(f.len(), 3);
        assert_eq!(f.trajectory(0).observations[0], 200.0);
        let c = Dataset::concat(&[f.clone(), f]).unwrap();
        assert_eq!(c.len(), 6);
    }

    #[test]
    fn validation_names_trajectory_and_field() {
        let mut b = DatasetBuilder::new(DatasetMeta::new(2, 1, 2));
        let ok_obs = [0.0f32; 4];
        let bad = |b: &mut DatasetBuilder, pref: &[f64], obs: &[f32], rew: &[f64]| {
            b.push(TrajectoryRef {
                preference: pref,
                observations: obs,
                next_observations: &ok_obs,
                actions: &[0.0, 0.0],
                raw_rewards: rew,
                terminals: &[false, true],
            })
            .unwrap_err()
            .to_string()
        };
        let e = bad(&mut b, &[0.5, 0.5], &[0.0; 3], &[0.0; 4]);
        assert!(
            e.contains("trajectory 0, field 'observations'") && e.contains("expected 2 steps × 2"),
            "{e}"
        );
        let e = bad(&mut b, &[0.5, 0.6], &ok_obs, &[0.0; 4]);
        assert!(
            e.contains("field 'preference'") && e.contains("sums to"),
            "{e}"
        );
        let e = bad(&mut b, &[0.5, 0.5], &ok_obs, &[0.0, f64::NAN, 0.0, 0.0]);
        assert!(
            e.contains("field 'raw_rewards'") && e.contains("step 0, column 1"),
            "{e}"
        );
        let e = bad(
            &mut b,
            &[0.5, 0.5],
            &[0.0, f32::INFINITY, 0.0, 0.0],
            &[0.0; 4],
        );
        assert!(e.contains("field 'observations'"), "{e}");
        assert!(matches!(b.finish(), Err(DataError::Empty { .. })));
    }
}
