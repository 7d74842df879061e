//! From trajectories to training samples (the fragments x(τ) and conditions y(τ) of the
//! paper's §4.1, eq. 2–3): horizon-H fragments of the normalised data ([`Normaliser`])
//! with their conditions.
//!
//! A sample is `(ω, x, R)`: the trajectory's preference, a fragment
//! `x = [s_t; a_t] … [s_{t+H−1}; a_{t+H−1}]` (rows of obs_dim + act_dim channels, all in
//! [−1, 1]) and the normalised return label. Fragments that run past the end of a
//! trajectory repeat its last state with a zero action; those rows are masked out of
//! the loss. Starts are uniform over all steps of the dataset, so trajectories are drawn
//! in proportion to their length (as PEDA does).

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::normaliser::Normaliser;
use crate::{DataError, Dataset};
use diffmorl_core::seed::Rng;

/// Which return labels a fragment.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ReturnLabel {
    /// The trajectory's undiscounted vector return Σ_t r_t (the D4MORL objective; default).
    #[default]
    Trajectory,
    /// The discounted return-to-go Σ_{k≥t} γ^{k−t} r_k from the fragment's start.
    ToGo {
        /// Discount γ.
        gamma: f64,
    },
    /// The average future reward (1/(T_τ − t)) Σ_{k≥t} r_k of the trajectory τ from the
    /// fragment's start (RvS's condition), scaled by `horizon` before normalising, so the
    /// label is on the scale of a whole return (1 = the best return in the data).
    AverageToGo {
        /// The task's episode length T.
        horizon: usize,
    },
}

/// How fragments are cut.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FragmentConfig {
    /// Horizon H (rows per fragment).
    pub horizon: usize,
    /// Return label.
    pub return_label: ReturnLabel,
    /// Also fill the per-row labels of [`Batch`] (`row_ret`, `reward`, `timestep`,
    /// `done`), which sequence and value-based baselines need (MODT(P)'s return-to-go per
    /// token, CQL(P)'s transitions). Off: those buffers stay empty.
    #[serde(default)]
    pub row_labels: bool,
}

impl FragmentConfig {
    /// Fragments of `horizon` rows labelled by `return_label`, without per-row labels.
    pub fn new(horizon: usize, return_label: ReturnLabel) -> Self {
        Self {
            horizon,
            return_label,
            row_labels: false,
        }
    }

    /// The same with per-row labels on.
    pub fn with_row_labels(self) -> Self {
        Self {
            row_labels: true,
            ..self
        }
    }
}

impl Batch {
    /// Bytes a training step holds for a batch of `rows` samples of `horizon` rows on a
    /// task of `task`'s dimensions: the buffers (fragment, mask, per-row labels) and about
    /// three copies as tensors (normalised, noised, the prediction), for memory estimates
    /// before anything is drawn.
    pub fn bytes(rows: usize, horizon: usize, task: &diffmorl_core::memory::TaskShape) -> u128 {
        let channels = task.obs_dim + task.act_dim + 3 * task.n_objectives + 1;
        diffmorl_core::memory::product(&[rows, horizon, channels, 4])
            .saturating_mul(diffmorl_core::memory::F32)
    }
}

/// A batch of samples, row-major f32 buffers ready to become tensors.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Number of samples.
    pub size: usize,
    /// Rows per sample (H).
    pub horizon: usize,
    /// State channels (the first `obs_dim` of each row).
    pub obs_dim: usize,
    /// Action channels (the last `act_dim` of each row).
    pub act_dim: usize,
    /// Objectives.
    pub n_objectives: usize,
    /// Fragments `[size, horizon, obs_dim + act_dim]`.
    pub x: Vec<f32>,
    /// 1 for real rows, 0 for padding: `[size, horizon]`.
    pub mask: Vec<f32>,
    /// Preferences ω `[size, n_objectives]`.
    pub preference: Vec<f32>,
    /// Normalised return labels R `[size, n_objectives]` (the condition is ω ⊙ R).
    pub ret: Vec<f32>,
    /// Per-row labels, filled only when the sampler's [`FragmentConfig::row_labels`] is on
    /// (empty otherwise); padded rows repeat the last real row's values with reward 0.
    ///
    /// `row_ret` `[size, horizon, n_objectives]`: the return label of each row's own step
    /// (for [`ReturnLabel::Trajectory`] the trajectory's return on every row).
    pub row_ret: Vec<f32>,
    /// `[size, horizon, n_objectives]`: the step's raw reward vector scaled by
    /// T / (R_max − R_low) per objective (T the longest trajectory), so that a trajectory's
    /// *average* scaled reward lies on the return labels' scale (1 = the best return).
    pub reward: Vec<f32>,
    /// `[size, horizon]`: the row's step index within its trajectory (0-based).
    pub timestep: Vec<f32>,
    /// `[size, horizon]`: 1 where the trajectory truly terminates after this row's step
    /// (its terminal flag is set and it is shorter than the longest trajectory, so a
    /// time-out is not a termination), else 0.
    pub done: Vec<f32>,
}

impl Batch {
    /// Channels per row.
    pub fn channels(&self) -> usize {
        self.obs_dim + self.act_dim
    }

    /// An empty batch with the same shape parameters.
    pub fn empty_like(&self) -> Batch {
        Batch {
            size: 0,
            x: Vec::new(),
            mask: Vec::new(),
            preference: Vec::new(),
            ret: Vec::new(),
            row_ret: Vec::new(),
            reward: Vec::new(),
            timestep: Vec::new(),
            done: Vec::new(),
            ..*self
        }
    }

    /// Appends sample `i` of `other`.
    pub fn push_from(&mut self, other: &Batch, i: usize) {
        let (xs, hs, n) = (
            other.horizon * other.channels(),
            other.horizon,
            other.n_objectives,
        );
        self.x.extend_from_slice(&other.x[i * xs..(i + 1) * xs]);
        self.mask
            .extend_from_slice(&other.mask[i * hs..(i + 1) * hs]);
        self.preference
            .extend_from_slice(&other.preference[i * n..(i + 1) * n]);
        self.ret.extend_from_slice(&other.ret[i * n..(i + 1) * n]);
        if !other.timestep.is_empty() {
            let rn = hs * n;
            self.row_ret
                .extend_from_slice(&other.row_ret[i * rn..(i + 1) * rn]);
            self.reward
                .extend_from_slice(&other.reward[i * rn..(i + 1) * rn]);
            self.timestep
                .extend_from_slice(&other.timestep[i * hs..(i + 1) * hs]);
            self.done
                .extend_from_slice(&other.done[i * hs..(i + 1) * hs]);
        }
        self.size += 1;
    }

    /// ω ⊙ R per sample (the return condition).
    pub fn weighted_return(&self) -> Vec<f32> {
        self.preference
            .iter()
            .zip(&self.ret)
            .map(|(w, r)| w * r)
            .collect()
    }
}

/// Draws fragments from a dataset. Normalised states and actions are precomputed once,
/// so a batch costs one copy per row.
#[derive(Debug, Clone)]
pub struct FragmentSampler {
    cfg: FragmentConfig,
    obs_dim: usize,
    act_dim: usize,
    n_obj: usize,
    offsets: Vec<usize>,
    /// Trajectory of every step (for uniform-over-steps starts).
    step_traj: Vec<u32>,
    /// Normalised [s; a] rows of all steps.
    rows: Vec<f32>,
    preferences: Vec<f32>,
    /// Per trajectory (Trajectory label) or per step (ToGo label), normalised.
    labels: Vec<f32>,
    /// Per step, when row labels are on: scaled rewards (see [`Batch::reward`]).
    rewards: Vec<f32>,
    /// Per step, when row labels are on: 1 at a true termination.
    done: Vec<f32>,
}

impl FragmentSampler {
    /// Prepares `dataset` with `norm`.
    pub fn new(
        dataset: &Dataset,
        norm: &Normaliser,
        cfg: FragmentConfig,
    ) -> Result<Self, DataError> {
        if cfg.horizon == 0 {
            return Err(DataError::Argument("horizon must be at least 1".into()));
        }
        if dataset.is_empty() {
            return Err(DataError::Empty { path: None });
        }
        let m = dataset.meta();
        let (o, u, n) = (m.obs_dim, m.act_dim, m.n_objectives);
        let c = o + u;
        let mut rows = vec![0f32; dataset.n_steps() * c];
        for (s, row) in rows.chunks_exact_mut(c).enumerate() {
            norm.normalise_obs_into(&dataset.observations()[s * o..(s + 1) * o], &mut row[..o]);
            norm.normalise_action_into(&dataset.actions()[s * u..(s + 1) * u], &mut row[o..]);
        }
        let mut step_traj = Vec::with_capacity(dataset.n_steps());
        for (i, w) in dataset.offsets().windows(2).enumerate() {
            step_traj.extend(std::iter::repeat_n(i as u32, w[1] - w[0]));
        }
        let labels: Vec<f32> = match cfg.return_label {
            ReturnLabel::Trajectory => dataset
                .returns()
                .iter()
                .flat_map(|g| norm.normalise_return(g))
                .map(|v| v as f32)
                .collect(),
            ReturnLabel::ToGo { .. } | ReturnLabel::AverageToGo { .. } => {
                // One backward pass per trajectory: the (discounted) sum to go, then, for
                // the average, divided by the steps left and projected over the horizon.
                let (gamma, average_over) = match cfg.return_label {
                    ReturnLabel::ToGo { gamma } => (gamma, None),
                    ReturnLabel::AverageToGo { horizon } => (1.0, Some(horizon as f64)),
                    ReturnLabel::Trajectory => unreachable!("handled above"),
                };
                let mut out = vec![0f32; dataset.n_steps() * n];
                let rew = dataset.raw_rewards();
                for w in dataset.offsets().windows(2) {
                    let mut acc = vec![0.0f64; n];
                    for s in (w[0]..w[1]).rev() {
                        for k in 0..n {
                            acc[k] = rew[s * n + k] + gamma * acc[k];
                        }
                        let label = match average_over {
                            None => norm.normalise_return(&acc),
                            Some(h) => {
                                let remaining = (w[1] - s) as f64;
                                let projected: Vec<f64> =
                                    acc.iter().map(|g| g / remaining * h).collect();
                                norm.normalise_return(&projected)
                            }
                        };
                        for (k, v) in label.into_iter().enumerate() {
                            out[s * n + k] = v as f32;
                        }
                    }
                }
                out
            }
        };
        let (rewards, done) = if cfg.row_labels {
            let longest = dataset
                .offsets()
                .windows(2)
                .map(|w| w[1] - w[0])
                .max()
                .unwrap_or(1);
            let scale: Vec<f64> = (0..n)
                .map(|k| {
                    let span = norm.r_max[k] - norm.ret_low[k];
                    if span.abs() > 1e-12 {
                        longest as f64 / span
                    } else {
                        1.0
                    }
                })
                .collect();
            let rewards = dataset
                .raw_rewards()
                .chunks_exact(n)
                .flat_map(|r| r.iter().zip(&scale).map(|(v, s)| (v * s) as f32))
                .collect();
            let mut done = vec![0f32; dataset.n_steps()];
            for w in dataset.offsets().windows(2) {
                if w[1] - w[0] < longest && dataset.terminals()[w[1] - 1] {
                    done[w[1] - 1] = 1.0;
                }
            }
            (rewards, done)
        } else {
            (Vec::new(), Vec::new())
        };
        Ok(Self {
            cfg,
            obs_dim: o,
            act_dim: u,
            n_obj: n,
            offsets: dataset.offsets().to_vec(),
            step_traj,
            rows,
            preferences: dataset.preferences().iter().map(|&p| p as f32).collect(),
            labels,
            rewards,
            done,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FragmentConfig {
        &self.cfg
    }

    /// Per-objective minimum and maximum of the (normalised) return labels.
    pub fn label_range(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.n_obj;
        let mut lo = vec![f64::INFINITY; n];
        let mut hi = vec![f64::NEG_INFINITY; n];
        for row in self.labels.chunks_exact(n) {
            for k in 0..n {
                lo[k] = lo[k].min(row[k] as f64);
                hi[k] = hi[k].max(row[k] as f64);
            }
        }
        (lo, hi)
    }

    /// The fragment starting at global step `start`, appended to `batch`.
    pub fn push_fragment(&self, start: usize, batch: &mut Batch) {
        let c = self.obs_dim + self.act_dim;
        let h = self.cfg.horizon;
        let traj = self.step_traj[start] as usize;
        let end = self.offsets[traj + 1];
        let real = (end - start).min(h);
        batch
            .x
            .extend_from_slice(&self.rows[start * c..(start + real) * c]);
        let last = &self.rows[(end - 1) * c..(end - 1) * c + self.obs_dim];
        for _ in real..h {
            batch.x.extend_from_slice(last);
            batch.x.extend(std::iter::repeat_n(0f32, self.act_dim));
        }
        batch
            .mask
            .extend((0..h).map(|r| if r < real { 1.0 } else { 0.0 }));
        let n = self.n_obj;
        batch
            .preference
            .extend_from_slice(&self.preferences[traj * n..(traj + 1) * n]);
        let label_row = match self.cfg.return_label {
            ReturnLabel::Trajectory => traj,
            ReturnLabel::ToGo { .. } | ReturnLabel::AverageToGo { .. } => start,
        };
        batch
            .ret
            .extend_from_slice(&self.labels[label_row * n..(label_row + 1) * n]);
        if self.cfg.row_labels {
            let first = self.offsets[traj];
            for r in 0..h {
                // Padding repeats the last real step's labels, earning nothing.
                let s = start + r.min(real - 1);
                let row = match self.cfg.return_label {
                    ReturnLabel::Trajectory => traj,
                    _ => s,
                };
                batch
                    .row_ret
                    .extend_from_slice(&self.labels[row * n..(row + 1) * n]);
                if r < real {
                    batch
                        .reward
                        .extend_from_slice(&self.rewards[s * n..(s + 1) * n]);
                    batch.done.push(self.done[s]);
                } else {
                    batch.reward.extend(std::iter::repeat_n(0f32, n));
                    batch.done.push(0.0);
                }
                batch.timestep.push((s - first) as f32);
            }
        }
        batch.size += 1;
    }

    /// An empty batch of this sampler's shape.
    pub fn empty_batch(&self) -> Batch {
        Batch {
            size: 0,
            horizon: self.cfg.horizon,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            n_objectives: self.n_obj,
            x: Vec::new(),
            mask: Vec::new(),
            preference: Vec::new(),
            ret: Vec::new(),
            row_ret: Vec::new(),
            reward: Vec::new(),
            timestep: Vec::new(),
            done: Vec::new(),
        }
    }

    /// `size` fragments with starts uniform over all steps.
    pub fn sample(&self, size: usize, rng: &mut Rng) -> Batch {
        let mut b = self.empty_batch();
        let h = self.cfg.horizon;
        let c = self.obs_dim + self.act_dim;
        b.x.reserve(size * h * c);
        for _ in 0..size {
            let start = rng.random_range(0..self.step_traj.len());
            self.push_fragment(start, &mut b);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::tests::toy;
    use crate::normaliser::StateScaling;
    use diffmorl_core::SeedStream;

    #[test]
    fn fragments_pad_and_mask_at_the_end() {
        let d = toy(4); // lengths 1, 2, 3, 4
        let norm = Normaliser::fit(&d, StateScaling::MinMax);
        let s = FragmentSampler::new(&d, &norm, FragmentConfig::new(3, ReturnLabel::Trajectory))
            .unwrap();
        let mut b = s.empty_batch();
        // Global step 4 is trajectory 2, local step 1 (trajectory 2 = steps 3..6).
        s.push_fragment(4, &mut b);
        assert_eq!(b.mask, vec![1.0, 1.0, 0.0]);
        let c = 3;
        // Padded row repeats the last state with a zero action.
        assert_eq!(&b.x[2 * c..2 * c + 2], &b.x[c..c + 2]);
        assert_eq!(b.x[2 * c + 2], 0.0);
        assert_eq!(b.preference, vec![2.0 / 3.0, 1.0 / 3.0]);
        let want: Vec<f32> = norm
            .normalise_return(&d.trajectory(2).vector_return())
            .iter()
            .map(|&v| v as f32)
            .collect();
        assert_eq!(b.ret, want);
    }

    #[test]
    fn return_to_go_labels() {
        let d = toy(3);
        let norm = Normaliser::fit(&d, StateScaling::MinMax);
        let s = FragmentSampler::new(
            &d,
            &norm,
            FragmentConfig::new(2, ReturnLabel::ToGo { gamma: 1.0 }),
        )
        .unwrap();
        let mut b = s.empty_batch();
        // Trajectory 2 (steps 3..6, ω0 = 1) has rewards (1, 0) per step; from local step 1: (2, 0).
        s.push_fragment(4, &mut b);
        let want: Vec<f32> = norm
            .normalise_return(&[2.0, 0.0])
            .iter()
            .map(|&v| v as f32)
            .collect();
        assert_eq!(b.ret, want);
    }

    #[test]
    fn average_to_go_labels() {
        let d = toy(3);
        let norm = Normaliser::fit(&d, StateScaling::MinMax);
        let s = FragmentSampler::new(
            &d,
            &norm,
            FragmentConfig::new(1, ReturnLabel::AverageToGo { horizon: 10 }),
        )
        .unwrap();
        let mut b = s.empty_batch();
        // Trajectory 2 (steps 3..6) earns (1, 0) per step: from local step 1 the average
        // future reward is (1, 0), projected over 10 steps (10, 0).
        s.push_fragment(4, &mut b);
        let want: Vec<f32> = norm
            .normalise_return(&[10.0, 0.0])
            .iter()
            .map(|&v| v as f32)
            .collect();
        assert_eq!(b.ret, want);
    }

    #[test]
    fn row_labels_give_each_row_its_return_to_go_reward_timestep_and_termination() {
        let d = toy(4); // lengths 1..4; trajectory i earns (i/3, 1 − i/3) per step
        let norm = Normaliser::fit(&d, StateScaling::MinMax);
        assert!((norm.r_max[0] - 4.0).abs() < 1e-12 && (norm.r_max[1] - 4.0 / 3.0).abs() < 1e-12);
        let s = FragmentSampler::new(
            &d,
            &norm,
            FragmentConfig::new(3, ReturnLabel::ToGo { gamma: 1.0 }).with_row_labels(),
        )
        .unwrap();
        let mut b = s.empty_batch();
        // Trajectory 2 (steps 3..6) from local step 1: two real rows, one padded.
        s.push_fragment(4, &mut b);
        assert_eq!(b.timestep, vec![1.0, 2.0, 2.0]);
        // Trajectories of length 1..3 < 4 end in a termination; padding earns nothing.
        assert_eq!(b.done, vec![0.0, 1.0, 0.0]);
        // Rewards × T / R_max: (2/3 · 4/4, 1/3 · 4/(4/3)).
        let want = [2.0 / 3.0, 1.0, 2.0 / 3.0, 1.0, 0.0, 0.0];
        for (got, want) in b.reward.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{:?}", b.reward);
        }
        // To-go from local steps 1, 2, 2: (4/3, 2/3) and (2/3, 1/3) over R_max.
        let want = [1.0 / 3.0, 0.5, 1.0 / 6.0, 0.25, 1.0 / 6.0, 0.25];
        for (got, want) in b.row_ret.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{:?}", b.row_ret);
        }
        assert_eq!(&b.ret[..], &b.row_ret[..2], "the fragment label is row 0's");
        // The longest trajectory times out: no termination anywhere in it.
        let mut b = s.empty_batch();
        s.push_fragment(6, &mut b);
        assert_eq!(b.done, vec![0.0, 0.0, 0.0]);
        // Off by default: the buffers stay empty, and cloning a sample keeps them.
        let plain =
            FragmentSampler::new(&d, &norm, FragmentConfig::new(3, ReturnLabel::Trajectory))
                .unwrap()
                .sample(4, &mut SeedStream::new(1, "b").rng(0));
        assert!(plain.row_ret.is_empty() && plain.timestep.is_empty());
        let big = s.sample(8, &mut SeedStream::new(1, "b").rng(0));
        assert_eq!(big.clone_sample(3).timestep, big.timestep[9..12].to_vec());
    }

    #[test]
    fn same_seed_same_batch_and_length_weighting() {
        let d = toy(4);
        let norm = Normaliser::fit(&d, StateScaling::MinMax);
        let s = FragmentSampler::new(&d, &norm, FragmentConfig::new(2, ReturnLabel::Trajectory))
            .unwrap();
        let a = s.sample(64, &mut SeedStream::new(1, "b").rng(0));
        let b = s.sample(64, &mut SeedStream::new(1, "b").rng(0));
        assert_eq!(a, b);
        let big = s.sample(20_000, &mut SeedStream::new(2, "b").rng(0));
        // Trajectory 3 holds 4 of 10 steps: ~40 % of samples have ω0 = 1.
        let frac = big.preference.chunks(2).filter(|p| p[0] == 1.0).count() as f64 / 20_000.0;
        assert!((frac - 0.4).abs() < 0.02, "{frac}");
    }
}
