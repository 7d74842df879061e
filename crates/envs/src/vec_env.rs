//! Many copies of one task stepped in parallel.
//!
//! Evaluation runs one episode per preference, ~500 at once, and the planner produces
//! their actions as one batch; [`VecEnv`] keeps observations, rewards and returns in flat
//! row-major matrices that match that batch layout, steps only the copies whose episode
//! is still running, and never resets automatically (a finished copy keeps its final
//! observation and return). Each copy owns its state and randomness and no value is
//! combined across copies, so results are bit-identical for any thread count.

use diffmorl_core::seed::Rng;
use diffmorl_core::SeedStream;
use rayon::prelude::*;

use crate::policy::Policy;
use crate::{make_env, EnvError, EnvSpec, MoEnv};

/// A batch of environments of the same shape (see the module docs).
pub struct VecEnv {
    envs: Vec<Box<dyn MoEnv>>,
    spec: EnvSpec,
    obs: Vec<f64>,
    rewards: Vec<f64>,
    returns: Vec<f64>,
    lengths: Vec<usize>,
    done: Vec<bool>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    stepped: Vec<bool>,
    min_chunk: usize,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("id", &self.spec.id)
            .field("n_envs", &self.envs.len())
            .field("running", &self.n_running())
            .finish()
    }
}

impl VecEnv {
    /// `n` copies of the registered task `id`.
    ///
    /// # Errors
    /// Unknown id, or `n == 0`.
    pub fn new(id: &str, n: usize) -> Result<Self, EnvError> {
        let envs = (0..n)
            .map(|_| make_env(id))
            .collect::<Result<Vec<_>, _>>()?;
        Self::from_envs(envs)
    }

    /// A batch of existing environments (e.g. custom configurations). They must agree on
    /// observation, action and objective dimensions; the first one's spec is the batch's.
    ///
    /// # Errors
    /// An empty list or mismatching dimensions.
    pub fn from_envs(envs: Vec<Box<dyn MoEnv>>) -> Result<Self, EnvError> {
        let first = envs
            .first()
            .ok_or_else(|| EnvError::Mismatch("a VecEnv needs at least one environment".into()))?;
        let spec = first.spec().clone();
        if spec.obs_dim == 0 || spec.act_dim == 0 || spec.n_objectives == 0 {
            return Err(EnvError::Mismatch(format!(
                "{}: zero-sized observation, action or reward",
                spec.id
            )));
        }
        for (i, e) in envs.iter().enumerate() {
            let s = e.spec();
            if (s.obs_dim, s.act_dim, s.n_objectives)
                != (spec.obs_dim, spec.act_dim, spec.n_objectives)
            {
                return Err(EnvError::Mismatch(format!(
                    "environment {i} ({}) has dims obs {} act {} obj {}, environment 0 ({}) has {} {} {}",
                    s.id, s.obs_dim, s.act_dim, s.n_objectives, spec.id, spec.obs_dim, spec.act_dim,
                    spec.n_objectives
                )));
            }
        }
        let n = envs.len();
        // Cheap tasks (µs per step) lose to scheduling overhead when every copy is its own
        // task; a few chunks per thread keep all cores busy for the MuJoCo tasks too.
        let min_chunk = n.div_ceil(4 * rayon::current_num_threads()).max(1);
        Ok(Self {
            obs: vec![0.0; n * spec.obs_dim],
            rewards: vec![0.0; n * spec.n_objectives],
            returns: vec![0.0; n * spec.n_objectives],
            lengths: vec![0; n],
            // Not yet reset: nothing may be stepped before `reset`.
            done: vec![true; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            stepped: vec![false; n],
            envs,
            spec,
            min_chunk,
        })
    }

    /// Sets the smallest number of copies one rayon task steps (1 = finest split).
    pub fn set_min_chunk(&mut self, min_chunk: usize) {
        self.min_chunk = min_chunk.max(1);
    }

    /// The spec of the first copy (all copies share its dimensions).
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a `VecEnv` has at least one copy.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Resets copy `i` with `seeds[i]` and clears returns, lengths and flags; returns the
    /// first observations (`n × obs_dim`, row-major).
    ///
    /// # Panics
    /// If `seeds.len() != self.len()`.
    pub fn reset(&mut self, seeds: &[u64]) -> &[f64] {
        let all = vec![true; self.envs.len()];
        self.reset_masked(seeds, &all)
    }

    /// [`VecEnv::reset`] of only the copies `i` with `mask[i]` (Gymnasium's `reset_mask`,
    /// and the automatic reset of finished copies); the others keep their state, return
    /// and flags. `seeds[i]` is read only where `mask[i]` is set.
    ///
    /// # Panics
    /// If `seeds` or `mask` do not have one entry per copy.
    pub fn reset_masked(&mut self, seeds: &[u64], mask: &[bool]) -> &[f64] {
        let n = self.envs.len();
        assert_eq!(
            seeds.len(),
            n,
            "VecEnv::reset needs one seed per environment"
        );
        assert_eq!(
            mask.len(),
            n,
            "VecEnv::reset_masked needs one flag per environment"
        );
        let (od, no) = (self.spec.obs_dim, self.spec.n_objectives);
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(od))
            .zip(seeds.par_iter().zip(mask.par_iter()))
            .with_min_len(self.min_chunk)
            .for_each(|((env, obs), (&seed, &reset))| {
                if reset {
                    env.reset_into(seed, obs)
                }
            });
        for i in (0..n).filter(|&i| mask[i]) {
            self.rewards[i * no..(i + 1) * no].fill(0.0);
            self.returns[i * no..(i + 1) * no].fill(0.0);
            self.lengths[i] = 0;
            self.done[i] = false;
            self.terminated[i] = false;
            self.truncated[i] = false;
            self.stepped[i] = false;
        }
        &self.obs
    }

    /// Steps every copy whose episode is still running with its row of `actions`
    /// (`n × act_dim`, row-major; rows of finished copies are ignored), adding the rewards
    /// to the returns. Returns the observations after the step.
    ///
    /// # Panics
    /// If `actions.len() != self.len() * act_dim`.
    pub fn step(&mut self, actions: &[f64]) -> &[f64] {
        let (od, ad, no) = (self.spec.obs_dim, self.spec.act_dim, self.spec.n_objectives);
        assert_eq!(
            actions.len(),
            self.envs.len() * ad,
            "VecEnv::step needs n_envs × act_dim actions"
        );
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(od))
            .zip(self.rewards.par_chunks_mut(no))
            .zip(self.returns.par_chunks_mut(no))
            .zip(actions.par_chunks(ad))
            .zip(self.lengths.par_iter_mut())
            .zip(self.done.par_iter_mut())
            .zip(self.terminated.par_iter_mut())
            .zip(self.truncated.par_iter_mut())
            .zip(self.stepped.par_iter_mut())
            .with_min_len(self.min_chunk)
            .for_each(
                |(((((((((env, obs), rew), ret), act), len), done), term), trunc), stepped)| {
                    if *done {
                        *stepped = false;
                        rew.fill(0.0);
                        return;
                    }
                    let status = env.step_into(act, obs, rew);
                    for (g, r) in ret.iter_mut().zip(rew.iter()) {
                        *g += r;
                    }
                    *len += 1;
                    *term = status.terminated;
                    *trunc = status.truncated;
                    *done = status.done();
                    *stepped = true;
                },
            );
        &self.obs
    }

    /// Current observations (`n × obs_dim`, row-major); finished copies keep their final one.
    pub fn observations(&self) -> &[f64] {
        &self.obs
    }

    /// The observation of copy `i`.
    pub fn observation(&self, i: usize) -> &[f64] {
        let od = self.spec.obs_dim;
        &self.obs[i * od..(i + 1) * od]
    }

    /// Rewards of the last [`VecEnv::step`] (`n × n_objectives`; zero for copies it did
    /// not step).
    pub fn last_rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// Undiscounted return vectors so far (`n × n_objectives`, row-major).
    pub fn returns(&self) -> &[f64] {
        &self.returns
    }

    /// The return vector of copy `i`.
    pub fn return_of(&self, i: usize) -> &[f64] {
        let no = self.spec.n_objectives;
        &self.returns[i * no..(i + 1) * no]
    }

    /// The return vectors, one `Vec` per copy.
    pub fn return_vectors(&self) -> Vec<Vec<f64>> {
        self.returns
            .chunks(self.spec.n_objectives)
            .map(<[f64]>::to_vec)
            .collect()
    }

    /// Steps taken by each copy in the current episode.
    pub fn lengths(&self) -> &[usize] {
        &self.lengths
    }

    /// Per copy: its episode is over (or it has not been reset yet).
    pub fn done(&self) -> &[bool] {
        &self.done
    }

    /// Per copy: the episode ended in a terminal state.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Per copy: the episode hit the step limit.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// Per copy: it was stepped by the last [`VecEnv::step`] (was running before it).
    pub fn stepped(&self) -> &[bool] {
        &self.stepped
    }

    /// Every episode is over.
    pub fn all_done(&self) -> bool {
        self.done.iter().all(|&d| d)
    }

    /// Number of copies still running.
    pub fn n_running(&self) -> usize {
        self.done.iter().filter(|&&d| !d).count()
    }

    /// Runs one full episode per copy: resets copy `i` with `seeds[i]` and acts with
    /// `policy` under `prefs[i]`, its noise drawn from
    /// `SeedStream::new(seeds[i], "policy").rng(0)`, until every copy is done. Returns the
    /// undiscounted return vectors. Actions are computed in parallel as well.
    ///
    /// # Panics
    /// If `prefs` or `seeds` do not have one entry per copy.
    pub fn run_policy(
        &mut self,
        policy: &dyn Policy,
        prefs: &[Vec<f64>],
        seeds: &[u64],
    ) -> Vec<Vec<f64>> {
        assert_eq!(
            prefs.len(),
            self.envs.len(),
            "one preference per environment"
        );
        let mut rngs: Vec<Rng> = seeds
            .iter()
            .map(|&s| SeedStream::new(s, "policy").rng(0))
            .collect();
        self.reset(seeds);
        let (od, ad) = (self.spec.obs_dim, self.spec.act_dim);
        let mut actions = vec![0.0; self.envs.len() * ad];
        while !self.all_done() {
            actions
                .par_chunks_mut(ad)
                .zip(self.obs.par_chunks(od))
                .zip(rngs.par_iter_mut())
                .zip(prefs.par_iter())
                .zip(self.lengths.par_iter())
                .zip(self.done.par_iter())
                .with_min_len(self.min_chunk)
                .for_each(|(((((act, obs), rng), pref), &t), &done)| {
                    if !done {
                        act.copy_from_slice(&policy.act(obs, pref, t, rng));
                    }
                });
            self.step(&actions);
        }
        self.return_vectors()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::rollout_episode;
    use crate::{behaviour_policy, GridConfig, MoGrid};
    use rand::{Rng as _, SeedableRng};

    fn prefs_for(n_obj: usize, count: usize) -> Vec<Vec<f64>> {
        (0..count)
            .map(|i| {
                let mut p = vec![0.0; n_obj];
                let w = i as f64 / (count - 1).max(1) as f64;
                p[0] = w;
                p[1] = 1.0 - w;
                p
            })
            .collect()
    }

    #[test]
    fn vec_env_equals_sequential_stepping() {
        for id in crate::builtin_ids() {
            let n = 13;
            let mut venv = VecEnv::new(id, n).unwrap();
            venv.set_min_chunk(1);
            let spec = venv.spec().clone();
            let mut seq: Vec<Box<dyn MoEnv>> = (0..n).map(|_| make_env(id).unwrap()).collect();
            let seeds: Vec<u64> = (0..n as u64).map(|i| 100 + i).collect();
            let obs0 = venv.reset(&seeds).to_vec();
            for (i, e) in seq.iter_mut().enumerate() {
                assert_eq!(
                    e.reset(seeds[i]),
                    obs0[i * spec.obs_dim..(i + 1) * spec.obs_dim]
                );
            }
            let mut rng = Rng::seed_from_u64(5);
            let mut seq_ret = vec![vec![0.0; spec.n_objectives]; n];
            let mut seq_done = vec![false; n];
            let mut steps = 0;
            while !venv.all_done() {
                let actions: Vec<f64> = (0..n * spec.act_dim)
                    .map(|j| {
                        let d = j % spec.act_dim;
                        rng.random_range(spec.action_low[d] * 1.2..spec.action_high[d] * 1.2)
                    })
                    .collect();
                venv.step(&actions);
                for i in 0..n {
                    if seq_done[i] {
                        assert!(!venv.stepped()[i]);
                        continue;
                    }
                    let s = seq[i].step(&actions[i * spec.act_dim..(i + 1) * spec.act_dim]);
                    for (g, r) in seq_ret[i].iter_mut().zip(&s.reward) {
                        *g += r;
                    }
                    seq_done[i] = s.terminated || s.truncated;
                    assert_eq!(venv.observation(i), &s.obs[..], "{id}");
                    assert_eq!(
                        &venv.last_rewards()[i * spec.n_objectives..(i + 1) * spec.n_objectives],
                        &s.reward[..]
                    );
                    assert_eq!(venv.terminated()[i], s.terminated);
                    assert_eq!(venv.truncated()[i], s.truncated);
                }
                steps += 1;
                assert!(steps <= spec.max_episode_steps, "{id} ran past its limit");
            }
            assert_eq!(venv.return_vectors(), seq_ret, "{id}");
            assert!(venv.lengths().iter().all(|&l| l == spec.max_episode_steps));
            assert_eq!(venv.done(), &seq_done[..]);
            assert_eq!(venv.n_running(), 0);
        }
    }

    #[test]
    fn finished_copies_are_not_stepped() {
        // A grid episode is `side` steps; mixing sides in one batch gives different lengths.
        let envs: Vec<Box<dyn MoEnv>> = vec![
            Box::new(MoGrid::new(GridConfig { side: 2 }).unwrap()),
            Box::new(MoGrid::new(GridConfig { side: 4 }).unwrap()),
        ];
        let mut venv = VecEnv::from_envs(envs).unwrap();
        venv.reset(&[0, 0]);
        let right = [-1.0, 1.0, -1.0, 1.0];
        venv.step(&right);
        venv.step(&right);
        assert_eq!(venv.done(), &[true, false]);
        let frozen = venv.observation(0).to_vec();
        venv.step(&right);
        assert_eq!(venv.observation(0), &frozen[..]);
        assert_eq!(venv.stepped(), &[false, true]);
        assert_eq!(&venv.last_rewards()[..2], &[0.0, 0.0]);
        venv.step(&right);
        assert!(venv.all_done());
        assert_eq!(venv.return_vectors(), vec![vec![2.0, 0.0], vec![4.0, 0.0]]);
        assert_eq!(venv.lengths(), &[2, 4]);
    }

    #[test]
    fn masked_reset_resets_only_the_masked_copies() {
        let mut venv = VecEnv::new("MO-PointMass", 3).unwrap();
        let spec = venv.spec().clone();
        venv.reset(&[1, 2, 3]);
        let actions = vec![0.3; 3 * spec.act_dim];
        venv.step(&actions);
        venv.step(&actions);
        let before = venv.observations().to_vec();
        let returns = venv.returns().to_vec();
        venv.reset_masked(&[0, 7, 0], &[false, true, false]);
        let od = spec.obs_dim;
        let fresh = make_env("MO-PointMass").unwrap().reset(7);
        assert_eq!(venv.observation(1), &fresh[..]);
        assert_ne!(venv.observation(1), &before[od..2 * od]);
        assert_eq!(venv.observation(0), &before[..od]);
        assert_eq!(venv.observation(2), &before[2 * od..]);
        assert_eq!(venv.lengths(), &[2, 0, 2]);
        let no = spec.n_objectives;
        assert_eq!(&venv.returns()[no..2 * no], &vec![0.0; no][..]);
        assert_eq!(&venv.returns()[..no], &returns[..no]);
        // The reset copy then steps exactly as a fresh environment does.
        venv.step(&actions);
        let mut single = make_env("MO-PointMass").unwrap();
        single.reset(7);
        assert_eq!(
            venv.observation(1),
            &single.step(&actions[..spec.act_dim]).obs[..]
        );
    }

    #[test]
    fn deterministic_across_thread_counts() {
        for id in crate::builtin_ids() {
            let pol = behaviour_policy(id, 0.4).unwrap();
            let n_obj = crate::make_env(id).unwrap().spec().n_objectives;
            let prefs = prefs_for(n_obj, 37);
            let seeds: Vec<u64> = (0..37).collect();
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let mut v = VecEnv::new(id, 37).unwrap();
                    v.set_min_chunk(1);
                    v.run_policy(&pol, &prefs, &seeds)
                })
            };
            let a = run(1);
            let b = run(4);
            assert_eq!(a, b, "{id}");
            // And equal to sequential single-episode rollouts with the same generators.
            let mut env = crate::make_env(id).unwrap();
            for i in 0..37 {
                let mut rng = SeedStream::new(seeds[i], "policy").rng(0);
                let ep = rollout_episode(env.as_mut(), &pol, &prefs[i], seeds[i], &mut rng);
                assert_eq!(ep.vector_return(), a[i], "{id} env {i}");
            }
        }
    }

    #[test]
    fn lqr_batch_reproduces_the_optimal_front() {
        let cfg = crate::MoLqrConfig::default();
        let prefs = prefs_for(2, 51);
        let front = crate::lqr::optimal_front(&cfg, &prefs).unwrap();
        let pol = behaviour_policy("MO-LQR-2obj", 0.0).unwrap();
        let mut v = VecEnv::new("MO-LQR-2obj", prefs.len()).unwrap();
        let got = v.run_policy(&pol, &prefs, &vec![0; prefs.len()]);
        for (a, b) in got.iter().zip(&front) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-9 * y.abs(), "{x} vs {y}");
            }
        }
    }

    #[test]
    fn construction_errors() {
        assert!(VecEnv::new("MO-Grid", 0).is_err());
        assert!(VecEnv::new("nope", 3).is_err());
        let mixed: Vec<Box<dyn MoEnv>> = vec![
            crate::make_env("MO-Grid").unwrap(),
            crate::make_env("MO-PointMass").unwrap(),
        ];
        assert!(matches!(
            VecEnv::from_envs(mixed),
            Err(EnvError::Mismatch(_))
        ));
    }

    #[test]
    #[should_panic(expected = "n_envs × act_dim")]
    fn wrong_action_length_panics() {
        let mut v = VecEnv::new("MO-Grid", 2).unwrap();
        v.reset(&[0, 0]);
        v.step(&[1.0, 0.0]);
    }
}
