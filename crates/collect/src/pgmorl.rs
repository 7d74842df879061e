//! PGMORL's Pareto-set policies, the behaviour policies of D4MORL (the paper's §5.1).
//!
//! A policy file `<env>.safetensors` stacks P small MLP policies (D4MORL used PGMORL's
//! precomputed Pareto sets, published in the PEDA repository's history under
//! `data_generation/Precomputed_Results/<Env>/final`; diffmorl reads them converted from
//! those `.pt` / `.pkl` files without changing a value, from the folder
//! `$DIFFMORL_PGMORL` or a path given):
//!
//! | tensor | shape | dtype |
//! |---|---|---|
//! | `l0.weight`, `l0.bias` | `[P, 64, obs]`, `[P, 64]` | f32 or f64 |
//! | `l1.weight`, `l1.bias` | `[P, 64, 64]`, `[P, 64]` | f32 or f64 |
//! | `mean.weight`, `mean.bias` | `[P, act, 64]`, `[P, act]` | f32 or f64 |
//! | `obs_mean`, `obs_var` | `[P, obs]` | f32 or f64 |
//! | `objs` | `[P, n_obj]` | f64 |
//!
//! The deterministic action is `mean(tanh(l1(tanh(l0(z)))))` with
//! `z = clip((obs − obs_mean) / sqrt(obs_var + 1e-8), ±10)`, computed in f64 (PGMORL runs
//! its policies in double precision). `objs` holds the objective vector PGMORL recorded
//! for each policy; its rows normalised to sum 1 are the policies' "preferences", which
//! choose the policy for a sampled ω and bound the D4MORL preference samplers.
//!
//! [`D4morlBehaviour`] wraps the set into the [`Policy`] that D4MORL's collector runs:
//! the nearest policy to the trajectory's preference, expert (deterministic) or amateur
//! (perturbed) actions.

/// Where the policy files come from (for error messages of commands that need them).
pub const POLICY_SOURCE: &str = "PGMORL's Pareto-set policies (the ones D4MORL used) are published in the PEDA repository's history (data_generation/Precomputed_Results/<Env>/final); diffmorl reads them converted to <env>.safetensors (format: README, 'Behaviour policies')";

use std::path::{Path, PathBuf};

use diffmorl_core::seed::Rng;
use diffmorl_core::PreferenceBounds;
use diffmorl_envs::Policy;
use rand::Rng as _;
use safetensors::{Dtype, SafeTensors};

use diffmorl_data::DataError;

/// Hidden width of every PGMORL policy.
pub const HIDDEN: usize = 64;

/// Observation clipping after normalisation.
const OBS_CLIP: f64 = 10.0;

/// A stacked set of PGMORL policies (see the module docs).
#[derive(Debug, Clone)]
pub struct PgmorlPolicies {
    /// Environment id from the file's metadata (`env`), if present.
    pub env_id: Option<String>,
    n: usize,
    obs_dim: usize,
    act_dim: usize,
    n_obj: usize,
    // Weights are stored transposed ([P, in, out]) so that a layer is a sum of scaled
    // contiguous rows, which the compiler vectorises (a row-times-vector dot product is
    // one serial chain of additions).
    l0w: Vec<f64>,
    l0b: Vec<f64>,
    l1w: Vec<f64>,
    l1b: Vec<f64>,
    mw: Vec<f64>,
    mb: Vec<f64>,
    obs_mean: Vec<f64>,
    /// `sqrt(obs_var + 1e-8)`, computed once.
    obs_std: Vec<f64>,
    objs: Vec<f64>,
    normalised: Vec<f64>,
}

fn format_err(path: &Path, message: impl Into<String>) -> DataError {
    DataError::Format {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

impl PgmorlPolicies {
    /// Reads a policy file, checking every tensor's presence, dtype and shape and that
    /// every value is finite (and every variance non-negative).
    ///
    /// # Errors
    /// The file is missing or unreadable, is not safetensors, or a tensor is missing, has
    /// the wrong dtype or shape, or holds a non-finite value; the message names the file
    /// and the tensor.
    pub fn load(path: &Path) -> Result<Self, DataError> {
        let bytes = std::fs::read(path).map_err(|e| DataError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses the bytes of a policy file (`path` is only used in messages).
    ///
    /// # Errors
    /// As [`PgmorlPolicies::load`].
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, DataError> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| format_err(path, format!("not a safetensors policy file: {e}")))?;
        let env_id = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get("env").cloned());
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| format_err(path, format!("not a safetensors policy file: {e}")))?;
        let get = |name: &str| -> Result<(Vec<usize>, Vec<f64>), DataError> {
            let t = st.tensor(name).map_err(|_| {
                format_err(
                    path,
                    format!("tensor '{name}' is missing (a PGMORL policy file has l0.weight, l0.bias, l1.weight, l1.bias, mean.weight, mean.bias, obs_mean, obs_var, objs)"),
                )
            })?;
            let data = t.data();
            let values: Vec<f64> = match t.dtype() {
                Dtype::F32 => data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
                    .collect(),
                Dtype::F64 => data
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
                other => {
                    return Err(format_err(
                        path,
                        format!("tensor '{name}' has dtype {other:?}; expected F32 or F64"),
                    ))
                }
            };
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(format_err(
                    path,
                    format!("tensor '{name}' holds a non-finite value at flat index {i}"),
                ));
            }
            Ok((t.shape().to_vec(), values))
        };
        let (objs_shape, objs) = get("objs")?;
        let (l0w_shape, l0w) = get("l0.weight")?;
        let [n, n_obj] = objs_shape[..] else {
            return Err(format_err(
                path,
                format!("tensor 'objs' has shape {objs_shape:?}; expected [P, n_objectives]"),
            ));
        };
        let [_, _, obs_dim] = l0w_shape[..] else {
            return Err(format_err(
                path,
                format!("tensor 'l0.weight' has shape {l0w_shape:?}; expected [P, 64, obs_dim]"),
            ));
        };
        let (mw_shape, mw) = get("mean.weight")?;
        let act_dim = if mw_shape.len() == 3 { mw_shape[1] } else { 0 };
        if n == 0 || n_obj < 2 || obs_dim == 0 || act_dim == 0 {
            return Err(format_err(
                path,
                format!("empty or degenerate policy set: {n} policies, {n_obj} objectives, obs_dim {obs_dim}, act_dim {act_dim}"),
            ));
        }
        let expect = |name: &str, shape: &[usize], want: &[usize]| -> Result<(), DataError> {
            if shape == want {
                Ok(())
            } else {
                Err(format_err(
                    path,
                    format!("tensor '{name}' has shape {shape:?}; expected {want:?}"),
                ))
            }
        };
        expect("l0.weight", &l0w_shape, &[n, HIDDEN, obs_dim])?;
        expect("mean.weight", &mw_shape, &[n, act_dim, HIDDEN])?;
        let take = |name: &str, want: &[usize]| -> Result<Vec<f64>, DataError> {
            let (shape, v) = get(name)?;
            expect(name, &shape, want)?;
            Ok(v)
        };
        let l0b = take("l0.bias", &[n, HIDDEN])?;
        let l1w = take("l1.weight", &[n, HIDDEN, HIDDEN])?;
        let l1b = take("l1.bias", &[n, HIDDEN])?;
        let mb = take("mean.bias", &[n, act_dim])?;
        let obs_mean = take("obs_mean", &[n, obs_dim])?;
        let obs_var = take("obs_var", &[n, obs_dim])?;
        if let Some(i) = obs_var.iter().position(|&v| v < 0.0) {
            return Err(format_err(
                path,
                format!("tensor 'obs_var' holds a negative variance at flat index {i}"),
            ));
        }
        let obs_std = obs_var.iter().map(|v| (v + 1e-8).sqrt()).collect();
        let l0w = transpose_stack(&l0w, n, HIDDEN, obs_dim);
        let l1w = transpose_stack(&l1w, n, HIDDEN, HIDDEN);
        let mw = transpose_stack(&mw, n, act_dim, HIDDEN);
        let mut normalised = Vec::with_capacity(objs.len());
        for (p, row) in objs.chunks_exact(n_obj).enumerate() {
            let s: f64 = row.iter().sum();
            if s.is_nan() || s <= 0.0 {
                return Err(format_err(
                    path,
                    format!("tensor 'objs', policy {p}: objectives {row:?} do not have a positive sum, so they give no preference"),
                ));
            }
            normalised.extend(row.iter().map(|o| o / s));
        }
        Ok(Self {
            env_id,
            n,
            obs_dim,
            act_dim,
            n_obj,
            l0w,
            l0b,
            l1w,
            l1b,
            mw,
            mb,
            obs_mean,
            obs_std,
            objs,
            normalised,
        })
    }

    /// Number of policies P.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for an empty set (never: loading rejects it).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Observation length the policies expect.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length the policies produce.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Number of objectives of `objs`.
    pub fn n_objectives(&self) -> usize {
        self.n_obj
    }

    /// The objective vector PGMORL recorded for policy `p`.
    pub fn objectives(&self, p: usize) -> &[f64] {
        &self.objs[p * self.n_obj..(p + 1) * self.n_obj]
    }

    /// Policy `p`'s objective vector normalised to sum 1 (its "preference").
    pub fn normalised_objectives(&self, p: usize) -> &[f64] {
        &self.normalised[p * self.n_obj..(p + 1) * self.n_obj]
    }

    /// Per-objective min/max of the normalised objectives: the bounds of D4MORL's
    /// preference samplers.
    ///
    /// # Errors
    /// If the bounds cannot contain a preference (not for a valid policy set).
    pub fn preference_bounds(&self) -> Result<PreferenceBounds, DataError> {
        let rows: Vec<&[f64]> = self.normalised.chunks_exact(self.n_obj).collect();
        PreferenceBounds::from_normalised_objectives(&rows)
            .map_err(|e| DataError::Argument(format!("PGMORL policy bounds: {e}")))
    }

    /// The policy whose normalised objectives are nearest to `pref` in squared error
    /// (the first one on ties), as D4MORL's `GetPolicyId`.
    pub fn nearest(&self, pref: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (p, row) in self.normalised.chunks_exact(self.n_obj).enumerate() {
            let d: f64 = row.iter().zip(pref).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, p);
            }
        }
        best.1
    }

    /// Checks that the policies act on `spec`'s task: the file's metadata names no other
    /// environment, and observation, action and objective counts match.
    ///
    /// # Errors
    /// A mismatch, naming both sides.
    pub fn check_fits(&self, spec: &diffmorl_envs::EnvSpec) -> Result<(), DataError> {
        if let Some(id) = &self.env_id {
            if id != &spec.id {
                return Err(DataError::Argument(format!(
                    "the policy file is for {id}, not {}",
                    spec.id
                )));
            }
        }
        if (self.obs_dim, self.act_dim, self.n_obj)
            != (spec.obs_dim, spec.act_dim, spec.n_objectives)
        {
            return Err(DataError::Argument(format!(
                "policies have obs {} act {} objectives {}, but {} has {} {} {}",
                self.obs_dim,
                self.act_dim,
                self.n_obj,
                spec.id,
                spec.obs_dim,
                spec.act_dim,
                spec.n_objectives
            )));
        }
        Ok(())
    }

    /// Policy `p`'s deterministic action for observation `obs`, written into `out`.
    ///
    /// # Panics
    /// If `p` is out of range or the slices have the wrong lengths.
    pub fn action_into(&self, p: usize, obs: &[f64], out: &mut [f64]) {
        assert!(p < self.n, "policy {p} of {}", self.n);
        assert_eq!(obs.len(), self.obs_dim, "observation length");
        assert_eq!(out.len(), self.act_dim, "action length");
        let (o, h) = (self.obs_dim, HIDDEN);
        let mean = &self.obs_mean[p * o..(p + 1) * o];
        let std = &self.obs_std[p * o..(p + 1) * o];
        let mut z = vec![0.0; o];
        for k in 0..o {
            z[k] = ((obs[k] - mean[k]) / std[k]).clamp(-OBS_CLIP, OBS_CLIP);
        }
        let mut h0 = [0.0f64; HIDDEN];
        dense(
            &self.l0w[p * o * h..(p + 1) * o * h],
            &self.l0b[p * h..(p + 1) * h],
            &z,
            &mut h0,
        );
        h0.iter_mut().for_each(|v| *v = v.tanh());
        let mut h1 = [0.0f64; HIDDEN];
        dense(
            &self.l1w[p * h * h..(p + 1) * h * h],
            &self.l1b[p * h..(p + 1) * h],
            &h0,
            &mut h1,
        );
        h1.iter_mut().for_each(|v| *v = v.tanh());
        let a = self.act_dim;
        dense(
            &self.mw[p * h * a..(p + 1) * h * a],
            &self.mb[p * a..(p + 1) * a],
            &h1,
            out,
        );
    }

    /// Policy `p`'s deterministic action for `obs`.
    pub fn action(&self, p: usize, obs: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.act_dim];
        self.action_into(p, obs, &mut out);
        out
    }
}

/// `[P, rows, cols]` row-major → `[P, cols, rows]`.
fn transpose_stack(w: &[f64], n: usize, rows: usize, cols: usize) -> Vec<f64> {
    let mut t = vec![0.0; w.len()];
    for p in 0..n {
        let (src, dst) = (&w[p * rows * cols..], &mut t[p * rows * cols..]);
        for r in 0..rows {
            for c in 0..cols {
                dst[c * rows + r] = src[r * cols + c];
            }
        }
    }
    t
}

/// `out = W x + b`, with `W` given transposed (`wt` row-major `[x.len(), out.len()]`).
fn dense(wt: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
    out.copy_from_slice(b);
    for (row, &xk) in wt.chunks_exact(out.len()).zip(x) {
        for (o, &w) in out.iter_mut().zip(row) {
            *o += w * xk;
        }
    }
}

/// Expert or amateur behaviour (D4MORL's two data qualities).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quality {
    /// The deterministic policy action.
    Expert,
    /// With probability 0.35 the expert action, else the expert action times one scalar
    /// `s ~ U(0.35, 1.65)`; on MO-Swimmer-v2 the probability-0.35 branch is a uniform
    /// random action instead.
    Amateur,
}

impl std::str::FromStr for Quality {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "expert" => Ok(Quality::Expert),
            "amateur" => Ok(Quality::Amateur),
            _ => Err(format!(
                "unknown quality '{s}' (expected expert or amateur)"
            )),
        }
    }
}

impl Quality {
    /// The name used in D4MORL file names.
    pub fn name(self) -> &'static str {
        match self {
            Quality::Expert => "expert",
            Quality::Amateur => "amateur",
        }
    }
}

/// Probability of the unperturbed branch of amateur behaviour.
pub const AMATEUR_KEEP_PROB: f64 = 0.35;

/// Range of the amateur action scale.
pub const AMATEUR_SCALE: (f64, f64) = (0.35, 1.65);

/// D4MORL's behaviour policy for one task: the PGMORL policy nearest to the trajectory's
/// preference, with expert or amateur actions (unclipped: the collector clips to the
/// task's bounds and records the clipped action).
#[derive(Debug)]
pub struct D4morlBehaviour<'a> {
    policies: &'a PgmorlPolicies,
    quality: Quality,
    /// Uniform random actions replace the unperturbed amateur branch (MO-Swimmer-v2).
    random_branch: bool,
    action_low: Vec<f64>,
    action_high: Vec<f64>,
}

impl<'a> D4morlBehaviour<'a> {
    /// The behaviour of `policies` on `env_id` (whose bounds the random branch uses).
    ///
    /// # Errors
    /// If the policies' observation or action length or objective count does not match
    /// the environment, or the file's metadata names another environment.
    pub fn new(
        policies: &'a PgmorlPolicies,
        spec: &diffmorl_envs::EnvSpec,
        quality: Quality,
    ) -> Result<Self, DataError> {
        policies.check_fits(spec)?;
        Ok(Self {
            policies,
            quality,
            random_branch: spec.id == "MO-Swimmer-v2",
            action_low: spec.action_low.clone(),
            action_high: spec.action_high.clone(),
        })
    }
}

impl Policy for D4morlBehaviour<'_> {
    fn act(&self, obs: &[f64], pref: &[f64], _t: usize, rng: &mut Rng) -> Vec<f64> {
        let p = self.policies.nearest(pref);
        let mut a = self.policies.action(p, obs);
        if self.quality == Quality::Amateur {
            if rng.random::<f64>() < AMATEUR_KEEP_PROB {
                if self.random_branch {
                    for ((x, &lo), &hi) in a.iter_mut().zip(&self.action_low).zip(&self.action_high)
                    {
                        *x = rng.random_range(lo..=hi);
                    }
                }
            } else {
                let s = rng.random_range(AMATEUR_SCALE.0..AMATEUR_SCALE.1);
                for x in a.iter_mut() {
                    *x *= s;
                }
            }
        }
        a
    }
}

/// The policy file for `env_id` in the folder `$DIFFMORL_PGMORL`
/// (`<dir>/<env_id>.safetensors`), if that variable is set and the file exists.
pub fn policy_file_from_env(env_id: &str) -> Option<PathBuf> {
    std::env::var_os("DIFFMORL_PGMORL")
        .map(|d| PathBuf::from(d).join(format!("{env_id}.safetensors")))
        .filter(|p| p.is_file())
}

/// One PGMORL policy acting deterministically, whatever the preference.
#[derive(Debug, Clone, Copy)]
pub struct SinglePolicy<'a> {
    /// The set.
    pub policies: &'a PgmorlPolicies,
    /// Index of the policy in the set.
    pub index: usize,
}

impl Policy for SinglePolicy<'_> {
    fn act(&self, obs: &[f64], _pref: &[f64], _t: usize, _rng: &mut Rng) -> Vec<f64> {
        self.policies.action(self.index, obs)
    }
}

/// What to generate: D4MORL's recipe (PEDA `collect_env_new.py`) for one task, quality and preference
/// distribution.
#[derive(Debug, Clone)]
pub struct GenerateConfig {
    /// Environment id (one of the MuJoCo tasks, or any task the policies fit).
    pub env_id: String,
    /// Expert or amateur actions.
    pub quality: Quality,
    /// uniform / wide / narrow (the paper's High-H / Med-H / Low-H).
    pub preferences: diffmorl_core::SamplerKind,
    /// Number of trajectories (D4MORL: 50 000).
    pub n_trajectories: usize,
    /// Master seed: the same seed gives the same dataset on any number of threads.
    pub seed: u64,
}

/// Generates a D4MORL-style dataset: per trajectory, sample ω from the chosen
/// distribution within the policies' preference bounds, pick the nearest policy, reset
/// with noise and roll out expert or amateur actions (clipped, and recorded clipped) to
/// termination or 500 steps. Trajectories are labelled with the sampled ω. Runs on
/// rayon's threads; `progress` receives the number of trajectories done so far.
///
/// # Errors
/// Unknown environment, policies that do not fit it, or zero trajectories.
pub fn generate(
    cfg: &GenerateConfig,
    policies: &PgmorlPolicies,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<diffmorl_data::Dataset, DataError> {
    let (behaviour, cc) = recipe(cfg, policies)?;
    crate::collect(&cc, &behaviour, None, progress)
}

/// D4MORL's behaviour and the collection it drives, for `cfg`.
fn recipe<'a>(
    cfg: &GenerateConfig,
    policies: &'a PgmorlPolicies,
) -> Result<(D4morlBehaviour<'a>, crate::CollectConfig), DataError> {
    let env =
        diffmorl_envs::make_env(&cfg.env_id).map_err(|e| DataError::Argument(e.to_string()))?;
    let behaviour = D4morlBehaviour::new(policies, env.spec(), cfg.quality)?;
    let sampler =
        diffmorl_core::PreferenceSampler::new(cfg.preferences, policies.preference_bounds()?)
            .map_err(|e| DataError::Argument(format!("preference sampler: {e}")))?;
    let cc = crate::CollectConfig::new(&cfg.env_id, cfg.n_trajectories, cfg.seed, sampler);
    Ok((behaviour, cc))
}

/// [`generate`] straight into the file `path` (format by extension), in memory bounded
/// independently of the number of trajectories (see [`diffmorl_data::stream`]); the file equals the
/// one [`diffmorl_data::save`] writes for [`generate`]'s dataset.
pub fn generate_to_file(
    cfg: &GenerateConfig,
    policies: &PgmorlPolicies,
    progress: &(dyn Fn(usize) + Sync),
    path: &Path,
    overwrite: diffmorl_core::OverwritePolicy,
) -> Result<diffmorl_data::Written, DataError> {
    let (behaviour, cc) = recipe(cfg, policies)?;
    crate::collect_to_file(&cc, &behaviour, None, progress, path, overwrite)
}

/// One row of the replay check: a policy's recorded objectives against a fresh rollout.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReplayRow {
    /// Policy index.
    pub policy: usize,
    /// The objective vector PGMORL recorded (`objs`).
    pub recorded: Vec<f64>,
    /// Mean return vector of the replayed episodes.
    pub replayed: Vec<f64>,
    /// `replayed / recorded` per objective.
    pub ratio: Vec<f64>,
    /// Mean episode length.
    pub mean_length: f64,
}

impl ReplayRow {
    /// Largest `|ratio − 1|` over the objectives.
    pub fn worst_deviation(&self) -> f64 {
        self.ratio
            .iter()
            .map(|r| (r - 1.0).abs())
            .fold(0.0, f64::max)
    }
}

/// Builds one environment copy (e.g. a MuJoCo task with a chosen reset noise).
pub type EnvFactory<'a> =
    &'a (dyn Fn() -> Result<Box<dyn diffmorl_envs::MoEnv>, diffmorl_envs::EnvError> + Sync);

/// Rolls out each listed policy deterministically for `episodes` episodes (reset seeds
/// from `seed`) on copies built by `make_env` and compares the mean return with the
/// recorded `objs`. Policies run in parallel; the rows come back in the order of
/// `indices`.
///
/// # Errors
/// An environment that cannot be built, policies that do not fit it, an index out of
/// range or zero episodes.
pub fn replay(
    policies: &PgmorlPolicies,
    make_env: EnvFactory<'_>,
    indices: &[usize],
    episodes: usize,
    seed: u64,
) -> Result<Vec<ReplayRow>, DataError> {
    use rayon::prelude::*;
    let env = make_env().map_err(|e| DataError::Argument(e.to_string()))?;
    policies.check_fits(env.spec())?;
    if episodes == 0 {
        return Err(DataError::Argument(
            "replay needs at least one episode per policy".into(),
        ));
    }
    if let Some(&bad) = indices.iter().find(|&&i| i >= policies.len()) {
        return Err(DataError::Argument(format!(
            "policy {bad} does not exist: the file has {} policies (0..{})",
            policies.len(),
            policies.len() - 1
        )));
    }
    let seeds = diffmorl_core::SeedStream::new(seed, "replay");
    indices
        .par_iter()
        .map(|&p| {
            let mut env = make_env().map_err(|e| DataError::Argument(e.to_string()))?;
            let policy = SinglePolicy { policies, index: p };
            let pref = policies.normalised_objectives(p).to_vec();
            let n = policies.n_objectives();
            let mut total = vec![0.0; n];
            let mut length = 0usize;
            for e in 0..episodes {
                let mut rng = seeds.rng((p * episodes + e) as u64);
                let ep = diffmorl_envs::rollout_episode(
                    env.as_mut(),
                    &policy,
                    &pref,
                    seeds.seed((p * episodes + e) as u64),
                    &mut rng,
                );
                length += ep.len();
                for (t, r) in total.iter_mut().zip(ep.vector_return()) {
                    *t += r;
                }
            }
            let replayed: Vec<f64> = total.iter().map(|t| t / episodes as f64).collect();
            let recorded = policies.objectives(p).to_vec();
            let ratio = replayed.iter().zip(&recorded).map(|(a, b)| a / b).collect();
            Ok(ReplayRow {
                policy: p,
                recorded,
                replayed,
                ratio,
                mean_length: length as f64 / episodes as f64,
            })
        })
        .collect()
}
