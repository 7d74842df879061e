//! MO-Grid: the grid-navigation case study of the paper (§5.2, Fig. 2).
//!
//! The agent starts in the bottom-left cell `(0, 0)` and takes exactly `side` moves
//! (default 4), each Up or Right, so every episode ends on the anti-diagonal
//! `x + y = side`, where the `side + 1` goals sit: goal index `k` (0-based; the paper's
//! `g_{k+1}`) is the cell with `k` rights and `side − k` ups. With the default side, the
//! five goals g1…g5 are indices 0…4.
//!
//! - **Objectives** `[rights, ups]`: a Right move earns `(1, 0)`, an Up move `(0, 1)`, so
//!   the return of an episode ending at goal `k` is `(k, side − k)` (paper: `g_k` ↦
//!   `(k − 1, 5 − k)`), and its natural preference label is `return / side`
//!   ([`goal_preference`]).
//! - **Observation** `[x, y]`: rights and ups taken so far (cell coordinates as `f64`);
//!   the time step is `x + y`, so it needs no separate feature.
//! - **Action** a 2-vector of scores `[up, right]` in `[−1, 1]²`; the move is the argmax
//!   (index 0 = Up, index 1 = Right), ties and NaN go Up. A continuous planner can thus
//!   drive the task directly; [`action_for`] gives the canonical one-hot-style vectors
//!   `[1, −1]` (Up) and `[−1, 1]` (Right), which sit at the corners of the bounds so that
//!   scaling to [−1, 1] leaves them unchanged.
//! - **Episode end**: after `side` moves the agent is on the goal diagonal; that step
//!   sets `terminated` (a goal was reached) and `truncated` (the step limit equals `side`).
//! - **Hypervolume reference** `[0, 0]`: returns are non-negative counts.

use diffmorl_core::seed::Rng;
use serde::{Deserialize, Serialize};

use crate::policy::{check_noise, Policy};
use crate::{EnvEntry, EnvError, EnvSpec, MoEnv, Step, StepStatus};

/// Registry id.
pub const ID: &str = "MO-Grid";
/// Action index (and argmax result) of an Up move.
pub const UP: usize = 0;
/// Action index (and argmax result) of a Right move.
pub const RIGHT: usize = 1;

/// Configuration of [`MoGrid`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GridConfig {
    /// Number of moves per episode; there are `side + 1` goals. Default 4 (five goals).
    pub side: usize,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self { side: 4 }
    }
}

/// The grid task (see the module docs).
#[derive(Debug, Clone)]
pub struct MoGrid {
    side: usize,
    spec: EnvSpec,
    x: usize,
    y: usize,
}

impl MoGrid {
    /// Builds the task, positioned at the start.
    ///
    /// # Errors
    /// `side == 0`.
    pub fn new(config: GridConfig) -> Result<Self, EnvError> {
        if config.side == 0 {
            return Err(EnvError::InvalidConfig("MO-Grid side must be ≥ 1".into()));
        }
        let id = if config == GridConfig::default() {
            ID.to_string()
        } else {
            format!("{ID}-{}", config.side)
        };
        Ok(Self {
            side: config.side,
            spec: EnvSpec {
                id,
                obs_dim: 2,
                act_dim: 2,
                action_low: vec![-1.0, -1.0],
                action_high: vec![1.0, 1.0],
                n_objectives: 2,
                objective_names: vec!["rights".into(), "ups".into()],
                max_episode_steps: config.side,
                hv_reference: vec![0.0, 0.0],
            },
            x: 0,
            y: 0,
        })
    }

    /// Number of moves per episode.
    pub fn side(&self) -> usize {
        self.side
    }

    /// Current cell `(rights, ups)`.
    pub fn position(&self) -> (usize, usize) {
        (self.x, self.y)
    }
}

/// The move an action vector selects: [`RIGHT`] iff `action[1] > action[0]`, else [`UP`]
/// (so ties and NaN go Up).
pub fn decode_action(action: &[f64]) -> usize {
    if action[1] > action[0] {
        RIGHT
    } else {
        UP
    }
}

/// The canonical action vector for a move: `[1, −1]` for [`UP`], `[−1, 1]` for [`RIGHT`].
///
/// # Panics
/// If `mv` is neither.
pub fn action_for(mv: usize) -> Vec<f64> {
    match mv {
        UP => vec![1.0, -1.0],
        RIGHT => vec![-1.0, 1.0],
        _ => panic!("grid move {mv} is neither UP (0) nor RIGHT (1)"),
    }
}

/// Number of goals, `side + 1`.
pub fn n_goals(side: usize) -> usize {
    side + 1
}

/// The return `(k, side − k)` of an episode ending at goal `k` (0-based).
pub fn goal_return(side: usize, k: usize) -> Vec<f64> {
    assert!(k <= side, "goal {k} out of range for side {side}");
    vec![k as f64, (side - k) as f64]
}

/// The natural preference label of goal `k`: its return divided by its sum,
/// `(k / side, (side − k) / side)`.
pub fn goal_preference(side: usize, k: usize) -> Vec<f64> {
    let r = goal_return(side, k);
    let s = side as f64;
    vec![r[0] / s, r[1] / s]
}

/// The goal (0-based) of a final observation `[x, y]`, or `None` off the goal diagonal.
pub fn goal_of_state(side: usize, obs: &[f64]) -> Option<usize> {
    goal_of_pair(side, obs[0], obs[1])
}

/// The goal (0-based) whose return is `ret`, or `None` if `ret` is no goal's return
/// (e.g. an episode cut short).
pub fn goal_of_return(side: usize, ret: &[f64]) -> Option<usize> {
    goal_of_pair(side, ret[0], ret[1])
}

fn goal_of_pair(side: usize, a: f64, b: f64) -> Option<usize> {
    // Counts are exact small integers in f64; the tolerance only absorbs callers that
    // averaged or rescaled them.
    let ka = a.round();
    let kb = b.round();
    let exact = (a - ka).abs() < 1e-6 && (b - kb).abs() < 1e-6;
    if exact && ka >= 0.0 && kb >= 0.0 && ka + kb == side as f64 {
        Some(ka as usize)
    } else {
        None
    }
}

/// The goal whose preference label is L1-nearest to `pref`: `round(pref[0] · side)`
/// (halves round away from zero), clamped to the valid range.
pub fn nearest_goal(side: usize, pref: &[f64]) -> usize {
    let k = (pref[0] * side as f64).round();
    if k.is_nan() {
        0
    } else {
        (k.max(0.0) as usize).min(side)
    }
}

/// `G[a][r]` = fraction of episodes that achieved goal `a` among those that requested
/// goal `r` (columns sum to 1; a column with no episodes is all zeros). Episodes with no
/// achieved goal (`None`) count in the column's denominator only. This is the
/// achieved-vs-requested matrix of the paper's Fig. 2.
pub fn achieved_matrix(side: usize, pairs: &[(usize, Option<usize>)]) -> Vec<Vec<f64>> {
    let g = n_goals(side);
    let mut counts = vec![vec![0.0; g]; g];
    let mut totals = vec![0.0; g];
    for &(req, ach) in pairs {
        totals[req] += 1.0;
        if let Some(a) = ach {
            counts[a][req] += 1.0;
        }
    }
    for row in counts.iter_mut() {
        for (v, &t) in row.iter_mut().zip(&totals) {
            if t > 0.0 {
                *v /= t;
            }
        }
    }
    counts
}

/// Total-variation distance between column `r` of an achieved matrix and the one-hot
/// distribution on goal `r`: `½ Σ_a |G[a][r] − δ_ar| = 1 − G[r][r]` for a column summing
/// to 1.
pub fn tv_to_identity(matrix: &[Vec<f64>], r: usize) -> f64 {
    0.5 * matrix
        .iter()
        .enumerate()
        .map(|(a, row)| (row[r] - if a == r { 1.0 } else { 0.0 }).abs())
        .sum::<f64>()
}

/// The paper's three case-study distances (side 4, data at g2 and g4):
/// `(in-distribution = mean TV over g2, g4; interpolation = TV at g3;
/// extrapolation = mean TV over g1, g5)`.
///
/// # Panics
/// If the matrix is not 5 × 5.
pub fn case_study_distances(matrix: &[Vec<f64>]) -> (f64, f64, f64) {
    assert_eq!(matrix.len(), 5, "the case study uses five goals");
    let tv = |k| tv_to_identity(matrix, k);
    (0.5 * (tv(1) + tv(3)), tv(2), 0.5 * (tv(0) + tv(4)))
}

impl MoEnv for MoGrid {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The start is deterministic; the seed is accepted for the common contract.
    fn reset(&mut self, seed: u64) -> Vec<f64> {
        crate::reset_with_buffers(self, seed)
    }

    fn reset_into(&mut self, _seed: u64, obs: &mut [f64]) {
        self.x = 0;
        self.y = 0;
        obs[0] = 0.0;
        obs[1] = 0.0;
    }

    fn step(&mut self, action: &[f64]) -> Step {
        crate::step_with_buffers(self, action)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut [f64], reward: &mut [f64]) -> StepStatus {
        let mut a = [0.0; 2];
        self.spec.clip_action_into(action, &mut a);
        if decode_action(&a) == RIGHT {
            self.x += 1;
            reward[0] = 1.0;
            reward[1] = 0.0;
        } else {
            self.y += 1;
            reward[0] = 0.0;
            reward[1] = 1.0;
        }
        obs[0] = self.x as f64;
        obs[1] = self.y as f64;
        let t = self.x + self.y;
        StepStatus {
            terminated: t == self.side,
            truncated: t >= self.side,
        }
    }
}

/// The paper's behaviour policy: Up or Right with probability ½ each, ignoring the
/// preference.
#[derive(Debug, Clone, Copy, Default)]
pub struct GridRandomPolicy;

impl Policy for GridRandomPolicy {
    fn act(&self, _obs: &[f64], _pref: &[f64], _t: usize, rng: &mut Rng) -> Vec<f64> {
        let right: bool = rand::Rng::random(rng);
        action_for(if right { RIGHT } else { UP })
    }
}

/// A preference-following policy: heads for [`nearest_goal`] of the preference (Rights
/// first, then Ups), taking a uniform random move with probability `epsilon`. Useful as
/// an expert reference and in tests; not the paper's data source.
#[derive(Debug, Clone, Copy)]
pub struct GridGoalPolicy {
    side: usize,
    epsilon: f64,
}

impl GridGoalPolicy {
    /// A goal-seeking policy for grids of `side` moves.
    ///
    /// # Errors
    /// `epsilon` outside [0, 1].
    pub fn new(side: usize, epsilon: f64) -> Result<Self, EnvError> {
        if !(0.0..=1.0).contains(&epsilon) {
            return Err(EnvError::InvalidConfig(format!(
                "epsilon {epsilon} is not in [0, 1]"
            )));
        }
        Ok(Self { side, epsilon })
    }
}

impl Policy for GridGoalPolicy {
    fn act(&self, obs: &[f64], pref: &[f64], _t: usize, rng: &mut Rng) -> Vec<f64> {
        if self.epsilon > 0.0 && rand::Rng::random::<f64>(rng) < self.epsilon {
            return GridRandomPolicy.act(obs, pref, 0, rng);
        }
        let goal = nearest_goal(self.side, pref);
        action_for(if (obs[0] as usize) < goal { RIGHT } else { UP })
    }
}

pub(crate) fn entry() -> EnvEntry {
    EnvEntry {
        id: ID,
        make: || Ok(Box::new(MoGrid::new(GridConfig::default())?)),
        behaviour: Some(|noise| {
            // The paper collects the grid data with a uniform random policy, so the noise
            // level has nothing to modulate; it is still validated for a uniform contract.
            check_noise(noise)?;
            Ok(Box::new(GridRandomPolicy))
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn goal_arithmetic_matches_the_paper() {
        // g_k (1-based) ↦ return (k − 1, 5 − k).
        for k1 in 1..=5usize {
            let k = k1 - 1;
            assert_eq!(goal_return(4, k), vec![(k1 - 1) as f64, (5 - k1) as f64]);
            let p = goal_preference(4, k);
            assert!((p[0] + p[1] - 1.0).abs() < 1e-12);
            assert_eq!(nearest_goal(4, &p), k);
            assert_eq!(goal_of_return(4, &goal_return(4, k)), Some(k));
        }
        assert_eq!(goal_preference(4, 1), vec![0.25, 0.75]);
        assert_eq!(goal_of_return(4, &[1.0, 2.0]), None);
        assert_eq!(goal_of_return(4, &[1.5, 2.5]), None);
        assert_eq!(goal_of_state(4, &[3.0, 1.0]), Some(3));
        assert_eq!(nearest_goal(4, &[0.6, 0.4]), 2);
        assert_eq!(nearest_goal(4, &[0.9, 0.1]), 4);
    }

    #[test]
    fn every_move_sequence_ends_on_its_goal() {
        let mut env = MoGrid::new(GridConfig::default()).unwrap();
        for code in 0..16u32 {
            env.reset(0);
            let mut ret = [0.0; 2];
            let mut rights = 0;
            for t in 0..4 {
                let mv = if code >> t & 1 == 1 { RIGHT } else { UP };
                rights += usize::from(mv == RIGHT);
                let s = env.step(&action_for(mv));
                ret[0] += s.reward[0];
                ret[1] += s.reward[1];
                assert_eq!(s.terminated, t == 3);
                assert_eq!(s.truncated, t == 3);
                if t == 3 {
                    assert_eq!(goal_of_state(4, &s.obs), Some(rights));
                }
            }
            assert_eq!(goal_of_return(4, &ret), Some(rights));
        }
    }

    #[test]
    fn argmax_decoding_and_clipping() {
        assert_eq!(decode_action(&[0.3, 0.2]), UP);
        assert_eq!(decode_action(&[0.2, 0.3]), RIGHT);
        assert_eq!(decode_action(&[0.5, 0.5]), UP);
        assert_eq!(decode_action(&[f64::NAN, 0.5]), UP);
        let mut env = MoGrid::new(GridConfig::default()).unwrap();
        env.reset(0);
        // Both clip to 1: a tie after clipping, so Up.
        let s = env.step(&[5.0, 9.0]);
        assert_eq!(s.reward, vec![0.0, 1.0]);
    }

    #[test]
    fn random_policy_reaches_all_goals_binomially() {
        let mut env = MoGrid::new(GridConfig::default()).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let mut counts = [0usize; 5];
        let n = 16_000;
        for _ in 0..n {
            let mut obs = env.reset(0);
            for t in 0..4 {
                obs = env
                    .step(&GridRandomPolicy.act(&obs, &[0.5, 0.5], t, &mut rng))
                    .obs;
            }
            counts[goal_of_state(4, &obs).unwrap()] += 1;
        }
        // Binomial(4, ½): 1, 4, 6, 4, 1 sixteenths.
        for (c, e) in counts.iter().zip([1.0, 4.0, 6.0, 4.0, 1.0]) {
            let expected = e / 16.0 * n as f64;
            assert!(
                (*c as f64 - expected).abs() < 5.0 * expected.sqrt(),
                "{counts:?}"
            );
        }
    }

    #[test]
    fn goal_policy_reaches_requested_goal() {
        let pol = GridGoalPolicy::new(4, 0.0).unwrap();
        let mut env = MoGrid::new(GridConfig::default()).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let mut pairs = Vec::new();
        for k in 0..5 {
            let pref = goal_preference(4, k);
            let mut obs = env.reset(0);
            for t in 0..4 {
                obs = env.step(&pol.act(&obs, &pref, t, &mut rng)).obs;
            }
            pairs.push((k, goal_of_state(4, &obs)));
        }
        let m = achieved_matrix(4, &pairs);
        for (a, row) in m.iter().enumerate() {
            for (r, &v) in row.iter().enumerate() {
                assert_eq!(v, if a == r { 1.0 } else { 0.0 });
            }
        }
        assert_eq!(case_study_distances(&m), (0.0, 0.0, 0.0));
    }

    #[test]
    fn achieved_matrix_and_tv() {
        // Requested g3 (index 2): half reach g3, half g2.
        let pairs = [(2, Some(2)), (2, Some(1)), (0, Some(0))];
        let m = achieved_matrix(4, &pairs);
        assert_eq!(m[2][2], 0.5);
        assert_eq!(m[1][2], 0.5);
        assert!((tv_to_identity(&m, 2) - 0.5).abs() < 1e-12);
        assert_eq!(tv_to_identity(&m, 0), 0.0);
        let (_, interp, _) = case_study_distances(&m);
        assert!((interp - 0.5).abs() < 1e-12);
    }

    #[test]
    fn other_sides() {
        let env = MoGrid::new(GridConfig { side: 6 }).unwrap();
        assert_eq!(env.spec().id, "MO-Grid-6");
        assert_eq!(env.spec().max_episode_steps, 6);
        assert_eq!(n_goals(6), 7);
        assert!(MoGrid::new(GridConfig { side: 0 }).is_err());
    }
}
