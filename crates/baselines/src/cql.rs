//! CQL(P) (`--algo cql`): conservative Q-learning (Kumar et al. 2020, CQL(H)) with the
//! preference ω as an extra input of actor and critics and the scalarised reward ω · r, as
//! PEDA's CQL(P) baseline is described (PEDA publishes no code for it, so every choice
//! below follows the official CQL code, `aviralkumar2907/CQL`, `d4rl/rlkit/torch/sac/cql.py`
//! with the launcher `d4rl/examples/cql_mujoco_new.py`, unless named a deviation).
//!
//! **Networks.** A SAC actor, the tanh-squashed Gaussian π(a | s, ω): an MLP on [s, ω]
//! whose 2·act_dim outputs are the mean and the log-std, the log-std clamped to [−5, 2]
//! (`LOG_SIG_MIN`/`LOG_SIG_MAX` of the CQL repository's `policies.py`); twin critics
//! Q1, Q2, MLPs on [s, ω, a] → 1, and their Polyak-averaged targets (τ = 0.005, initialised
//! as copies). ReLU everywhere. Evaluation is deterministic: a = tanh(mean), de-normalised.
//!
//! **Data.** Transitions come from [`FragmentSampler`] with horizon 2 and row labels: row
//! 0 gives (s, a, r, done), row 1's state is s'. States go through the run's
//! [`Normaliser`], actions are the data's min-max-normalised actions in [−1, 1], and the
//! reward is ω · r with r = [`Batch::reward`] (raw rewards scaled by T/(R_max − R_low), so a
//! step earns O(1) on every task). A transition whose row 1 is padding and whose `done` is
//! 0 ended by time-out: it has no next state and gets weight 0 in the critic losses (the
//! actor's and the temperature's losses need only s and use every transition). A true
//! termination (padding with `done` = 1) keeps weight 1: its target is r alone. With mixup
//! the sampler's per-row labels mix too, so `done` becomes soft and the target uses
//! (1 − done), as intended; a mixed transition keeps weight 1 when either a real next state
//! or a non-zero `done` backs it.
//!
//! **Losses** (one gradient step of each per training step, in rlkit's order):
//! 1. temperature: `−log α · (log π(ã|s) + H̄)` with ã ~ π(·|s), H̄ = −act_dim (automatic
//!    entropy tuning, SAC v2), log α starting at 0, Adam at the policy learning rate (as
//!    rlkit); the policy loss then uses the updated α;
//! 2. actor: `α log π(ã|s) − min(Q1, Q2)(s, ã)` (reparameterised), or during the first
//!    `bc_warmup_steps` steps the behaviour-cloning loss `α log π(ã|s) − log π(a|s)`
//!    (rlkit's `policy_eval_start`);
//! 3. critics, each: the Bellman error `(Q(s, a) − y)²` with
//!    `y = ω · r + γ (1 − done) min(Q1', Q2')(s', a')`, a' ~ π(·|s'), γ = 0.99 (no entropy
//!    term: `deterministic_backup`, the launcher's default, CQL paper eq. 3), plus the
//!    CQL(H) penalty (paper eq. 4, the importance-sampled `min_q_version = 3`)
//!    `α_cql · (T log Σ_j exp(Q(s, a_j)/T − log μ(a_j)/T) − Q(s, a))` over N = 10 uniform
//!    actions (μ = 2^−act_dim), N actions from π(·|s) and N from π(·|s') (all evaluated at
//!    s, as the official code does), their log-densities subtracted, T = 1;
//!    α_cql = 5 (the README's "5.0 or 10.0" for Gym-MuJoCo without the Lagrangian;
//!    also SimpleSAC's `cql_min_q_weight`). The sampled actions carry no gradient (the
//!    official code detaches them).
//!
//! After the updates the targets move by τ. The logged training loss is the Bellman error
//! averaged over the two critics (the penalty and the actor's loss have no fixed sign or
//! floor, so they do not show convergence).
//!
//! **Defaults and sources.** `paper` preset: hidden 3 × 256 (`layer_size = 256`,
//! `hidden_sizes = [M, M, M]`), policy lr 1e-4 (launcher argparse; the README's kitchen
//! example uses 3e-5), critic lr 3e-4, batch 256, Adam (β = 0.9, 0.999), γ = 0.99,
//! τ = 5e-3, N = 10, T = 1, α_cql = 5, BC warm-up 40 000 steps (argparse
//! `policy_eval_start`), 1 000 000 gradient steps (the usual D4RL budget; the official
//! launcher's 3000 epochs × 1000 would be 3 M). `cpu` preset (the default): 2 × 64 hidden,
//! batch 128, policy lr 3e-4, critic lr 1e-3, BC warm-up 500, 5 000 steps — about 75 steps/s
//! with one libtorch thread on a busy 2-core machine (MO-LQR), so about a minute; not tuned
//! for the paper's numbers. (With two libtorch threads on the same loaded machine the small
//! networks ran 10× slower: 7 steps/s. The `paper` preset ran 4.7 steps/s on one CPU
//! thread, i.e. days for 1 M steps without a GPU.)
//!
//! **Deviations.** (1) Weights use PyTorch's default initialisation ([`Mlp`]) rather than
//! rlkit's `fanin_init` with 0.1 biases and ±1e-3 (actor) / ±3e-3 (critic) last layers; the
//! targets start as copies (SimpleSAC) where rlkit initialises them independently. (2) The
//! tanh log-Jacobian is the exact `2 (log 2 − u − softplus(−2u))` (SimpleSAC/SpinningUp)
//! instead of rlkit's `log(1 − tanh² u + 1e-6)`; the BC warm-up's log π of data actions
//! clamps them to ±(1 − 1e-6) before atanh and the mean to ±9, as rlkit does. (3) Time-out
//! transitions without a next state get weight 0 (D4MORL stores no s' beyond the last
//! step). (4) The temperature and the actor share one learning rate, `policy_lr`, as in
//! rlkit; no Lagrangian α_cql. (5) One linear output layer gives mean and log-std (rlkit
//! has two heads on the same last hidden layer: the same function class).
//!
//! A run directory holds `config.json`, `train_log.csv` and `checkpoint.safetensors` with
//! every network (`model.actor.*`, `model.q1.*`, `model.q2.*`, `model.q1_target.*`,
//! `model.q2_target.*`, `model.log_alpha`) and the Adam moments of all three optimisers
//! (actor, both critics, temperature; they share one update count). `--resume` continues
//! bit-for-bit: step s draws its batch from `(seed, s)` and every policy sample and uniform
//! action from a [`NoiseRng`] seeded by `(seed, s)`.

use std::path::Path;

use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{
    Batch, FragmentConfig, FragmentSampler, Normaliser, ReturnLabel, StateScaling,
};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_diffusion::NoiseRng;
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_nets::{Activation, Mlp, MlpConfig};
use diffmorl_train::checkpoint::{Checkpoint, TrainOutcome, TrainProgress};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

use crate::BaselineError;
use diffmorl_core::config::RunConfig;
use diffmorl_train::{start_run, AdamRef, Schedule, TrainRequest, TrainStep, Weights};

/// The `--algo` name and checkpoint `algo` of CQL(P).
pub const ALGO: &str = "cql";

/// Bounds of the actor's log-std (CQL repository, `d4rl/rlkit/torch/sac/policies.py`).
const LOG_STD_MIN: f64 = -5.0;
const LOG_STD_MAX: f64 = 2.0;
/// rlkit clamps the mean to this range when it scores data actions (BC warm-up).
const MEAN_BOUND: f64 = 9.0;
/// Data actions reach ±1 exactly (min-max normalisation); atanh needs them inside.
const ATANH_BOUND: f64 = 1.0 - 1e-6;

/// Hyper-parameters. Defaults are the `cpu` preset (see the module docs for the `paper`
/// preset and the sources).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CqlConfig {
    /// Hidden widths of the actor and of each critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor and of the entropy temperature.
    pub policy_lr: f64,
    /// Adam learning rate of the critics.
    pub critic_lr: f64,
    /// Transitions per batch before augmentation.
    pub batch_size: usize,
    /// Discount γ of the scalarised reward.
    pub discount: f64,
    /// Polyak rate τ of the target critics.
    pub tau: f64,
    /// Weight α_cql of the CQL(H) penalty.
    pub cql_alpha: f64,
    /// N: uniform actions, and actions from π(·|s) and from π(·|s'), per state in the
    /// penalty's log-sum-exp.
    pub cql_samples: usize,
    /// Temperature T of the penalty's log-sum-exp.
    pub cql_temperature: f64,
    /// Steps at the start whose actor loss is behaviour cloning (rlkit's
    /// `policy_eval_start`).
    pub bc_warmup_steps: usize,
    /// Leave the entropy term −α log π(a'|s') out of the Bellman target (CQL's launcher
    /// default).
    pub deterministic_backup: bool,
    /// Training steps.
    pub train_steps: usize,
    /// Augmentation of batches (mixup mixes ω, s, a, s', rewards and `done`).
    pub augmentation: Augmentation,
    /// State normalisation.
    pub state_scaling: StateScaling,
    /// Checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Report the mean loss every this many steps.
    pub log_every: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for CqlConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            policy_lr: 3e-4,
            critic_lr: 1e-3,
            batch_size: 128,
            discount: 0.99,
            tau: 0.005,
            cql_alpha: 5.0,
            cql_samples: 10,
            cql_temperature: 1.0,
            bc_warmup_steps: 500,
            deterministic_backup: true,
            train_steps: 5_000,
            augmentation: Augmentation::None,
            state_scaling: StateScaling::MinMax,
            checkpoint_every: 1_000,
            log_every: 100,
            seed: 0,
        }
    }
}

impl RunConfig for CqlConfig {
    type Error = BaselineError;

    /// `cpu` (the defaults) or `paper` (the official CQL settings, 1 M steps).
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self {
                hidden: vec![256, 256, 256],
                policy_lr: 1e-4,
                critic_lr: 3e-4,
                batch_size: 256,
                bc_warmup_steps: 40_000,
                train_steps: 1_000_000,
                checkpoint_every: 10_000,
                log_every: 1_000,
                ..Self::default()
            }),
            _ => None,
        }
    }

    /// Checks ranges that serde cannot.
    fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::Config(m));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(format!(
                "hidden = {:?}: needs at least one non-zero width",
                self.hidden
            ));
        }
        for (name, v) in [
            ("policy_lr", self.policy_lr),
            ("critic_lr", self.critic_lr),
            ("cql_temperature", self.cql_temperature),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(format!("{name} = {v} must be > 0"));
            }
        }
        if !(0.0..=1.0).contains(&self.discount) {
            return bad(format!("discount = {} must be in [0, 1]", self.discount));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad(format!("tau = {} must be in (0, 1]", self.tau));
        }
        if !(self.cql_alpha >= 0.0 && self.cql_alpha.is_finite()) {
            return bad(format!("cql_alpha = {} must be ≥ 0", self.cql_alpha));
        }
        if self.batch_size == 0
            || self.cql_samples == 0
            || self.checkpoint_every == 0
            || self.log_every == 0
        {
            return bad(
                "batch_size, cql_samples, checkpoint_every and log_every must be at least 1".into(),
            );
        }
        Ok(())
    }
}

/// What a CQL(P) checkpoint records besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CqlMeta {
    /// Always [`ALGO`] (`cql`).
    pub algo: String,
    /// The exact configuration of the run.
    pub config: CqlConfig,
    /// The training data.
    pub data: TrainingData,
}

diffmorl_train::run_meta!(CqlMeta, CqlConfig);

impl CqlMeta {
    fn policy_input(&self) -> usize {
        self.data.obs_dim + self.data.n_objectives
    }
}

fn actor_net(meta: &CqlMeta, p: nn::Path) -> Result<Mlp, BaselineError> {
    let cfg = MlpConfig::new(
        meta.policy_input(),
        meta.config.hidden.clone(),
        2 * meta.data.act_dim,
    )
    .with_activation(Activation::Relu);
    Ok(Mlp::new(&p, &cfg)?)
}

fn critic_net(meta: &CqlMeta, p: nn::Path) -> Result<Mlp, BaselineError> {
    let cfg = MlpConfig::new(
        meta.policy_input() + meta.data.act_dim,
        meta.config.hidden.clone(),
        1,
    )
    .with_activation(Activation::Relu);
    Ok(Mlp::new(&p, &cfg)?)
}

/// Mean and clamped log-std of π(·|s, ω) for inputs `[rows, obs + n_obj]`.
fn mean_log_std(actor: &Mlp, input: &Tensor, act_dim: i64) -> (Tensor, Tensor) {
    let out = actor.forward(input, false);
    let mean = out.narrow(1, 0, act_dim);
    let log_std = out
        .narrow(1, act_dim, act_dim)
        .clamp(LOG_STD_MIN, LOG_STD_MAX);
    (mean, log_std)
}

/// log π of the squashed action tanh(u) given the pre-tanh value u = mean + std · ε:
/// the Gaussian log-density of u minus log |d tanh(u)/du| = 2 (log 2 − u − softplus(−2u)),
/// summed over action dimensions (`[rows]`).
fn squashed_log_prob(eps: &Tensor, log_std: &Tensor, pre: &Tensor) -> Tensor {
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let gauss =
        (eps.square() * -0.5 - log_std - half_log_2pi).sum_dim_intlist(1, false, Kind::Float);
    let jacobian = ((-pre + std::f64::consts::LN_2) - (pre * -2.0).softplus()) * 2.0;
    gauss - jacobian.sum_dim_intlist(1, false, Kind::Float)
}

/// A reparameterised sample of π(·|input) with noise `eps` (`[rows, act_dim]`): the action
/// and its log-density.
fn sample_policy(actor: &Mlp, input: &Tensor, eps: &Tensor, act_dim: i64) -> (Tensor, Tensor) {
    let (mean, log_std) = mean_log_std(actor, input, act_dim);
    let pre = &mean + log_std.exp() * eps;
    let logp = squashed_log_prob(eps, &log_std, &pre);
    (pre.tanh(), logp)
}

/// log π(a|input) of given actions in [−1, 1] (the BC warm-up's term).
fn data_log_prob(actor: &Mlp, input: &Tensor, action: &Tensor, act_dim: i64) -> Tensor {
    let (mean, log_std) = mean_log_std(actor, input, act_dim);
    let mean = mean.clamp(-MEAN_BOUND, MEAN_BOUND);
    let pre = action.clamp(-ATANH_BOUND, ATANH_BOUND).atanh();
    let eps = (&pre - mean) / log_std.exp();
    squashed_log_prob(&eps, &log_std, &pre)
}

/// Q(input, action) as `[rows]`.
fn q_value(q: &Mlp, input: &Tensor, action: &Tensor) -> Tensor {
    q.forward(&Tensor::cat(&[input, action], 1), false)
        .squeeze_dim(1)
}

/// Every network of a training run, in one var store under `actor`, `q1`, `q2`,
/// `q1_target`, `q2_target` and `log_alpha`.
struct Nets {
    actor: Mlp,
    q1: Mlp,
    q2: Mlp,
    q1_target: Mlp,
    q2_target: Mlp,
    log_alpha: Tensor,
    /// (target variable, live variable) pairs for the Polyak update, by name.
    target_pairs: Vec<(Tensor, Tensor)>,
}

fn build_nets(meta: &CqlMeta, vs: &nn::VarStore) -> Result<Nets, BaselineError> {
    let root = vs.root();
    let (actor, q1, q2, q1_target, q2_target) =
        diffmorl_nets::with_seeded_init(splitmix64(meta.config.seed), || {
            Ok::<_, BaselineError>((
                actor_net(meta, &root / "actor")?,
                critic_net(meta, &root / "q1")?,
                critic_net(meta, &root / "q2")?,
                critic_net(meta, &root / "q1_target")?,
                critic_net(meta, &root / "q2_target")?,
            ))
        })?;
    let log_alpha = root.var("log_alpha", &[1], nn::Init::Const(0.0));
    let vars = vs.variables();
    let mut target_pairs = Vec::new();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    for name in names {
        for (target, live) in [("q1_target.", "q1."), ("q2_target.", "q2.")] {
            if let Some(rest) = name.strip_prefix(target) {
                let source = vars.get(&format!("{live}{rest}")).ok_or_else(|| {
                    BaselineError::Config(format!("target variable '{name}' has no source"))
                })?;
                target_pairs.push((vars[name].shallow_clone(), source.shallow_clone()));
            }
        }
    }
    let nets = Nets {
        actor,
        q1,
        q2,
        q1_target,
        q2_target,
        log_alpha,
        target_pairs,
    };
    // Targets start as copies of their critics (SimpleSAC's deepcopy).
    nets.polyak(1.0);
    Ok(nets)
}

impl Nets {
    /// target ← (1 − τ) target + τ live.
    fn polyak(&self, tau: f64) {
        let _g = tch::no_grad_guard();
        for (target, live) in &self.target_pairs {
            let mixed = target * (1.0 - tau) + live * tau;
            target.shallow_clone().copy_(&mixed);
        }
    }
}

/// An Adam over the variables of `vs` whose names start with one of `prefixes`, in name
/// order.
fn adam_over(vs: &nn::VarStore, prefixes: &[&str], lr: f64) -> Adam {
    Adam::new(trainable_by_name(vs, prefixes), lr)
}

/// Weight of each transition in the critic losses: 0 for a time-out without a next state
/// (row 1 padding and `done` 0), else 1.
fn transition_weights(b: &Batch) -> Vec<f32> {
    (0..b.size)
        .map(|i| {
            let next_real = b.mask[i * 2 + 1] > 0.0;
            let terminal = b.done[i * 2] != 0.0;
            if next_real || terminal {
                1.0
            } else {
                0.0
            }
        })
        .collect()
}

/// The terms of one training step, for logging.
struct StepLosses {
    bellman: f64,
    critic: f64,
    actor: f64,
}

/// The optimisers of a run.
struct Optimisers {
    actor: Adam,
    critic: Adam,
    alpha: Adam,
}

#[allow(clippy::too_many_arguments)]
fn train_step(
    nets: &Nets,
    opt: &mut Optimisers,
    cfg: &CqlConfig,
    b: &Batch,
    step: usize,
    dims: (usize, usize, usize),
    device: Device,
) -> StepLosses {
    let (o, u, n) = dims;
    let (o, u, n) = (o as i64, u as i64, n as i64);
    let rows = b.size as i64;
    let x = Tensor::from_slice(&b.x)
        .view([rows, 2, o + u])
        .to_device(device);
    let w = Tensor::from_slice(&b.preference)
        .view([rows, n])
        .to_device(device);
    let reward = Tensor::from_slice(&b.reward)
        .view([rows, 2, n])
        .to_device(device)
        .select(1, 0);
    let done = Tensor::from_slice(&b.done)
        .view([rows, 2])
        .to_device(device)
        .select(1, 0);
    let weight = Tensor::from_slice(&transition_weights(b)).to_device(device);
    let weight_sum = weight.sum(Kind::Float).clamp_min(1.0);
    let row0 = x.select(1, 0);
    let s = row0.narrow(1, 0, o);
    let a = row0.narrow(1, o, u);
    let s_next = x.select(1, 1).narrow(1, 0, o);
    let sw = Tensor::cat(&[&s, &w], 1);
    let sw_next = Tensor::cat(&[&s_next, &w], 1);
    let r = (&reward * &w).sum_dim_intlist(1, false, Kind::Float);

    // Every random draw of the step from (seed, step): resume is bit-for-bit.
    let mut rng = NoiseRng::new(
        splitmix64(cfg.seed ^ splitmix64(step as u64 ^ 0xC0C1_C0C1)),
        device,
    );
    let big_n = cfg.cql_samples as i64;

    // 1. Temperature (rlkit updates it first; the actor loss then uses the new α).
    let (a_pi, logp_pi) = sample_policy(&nets.actor, &sw, &rng.normal(&[rows, u]), u);
    let target_entropy = -(u as f64);
    let alpha_loss = -(&nets.log_alpha * (logp_pi.detach() + target_entropy)).mean(Kind::Float);
    opt.alpha.zero_grad();
    alpha_loss.backward();
    opt.alpha.step();
    let alpha = nets.log_alpha.detach().exp();

    // 2. Actor.
    let actor_loss = if step < cfg.bc_warmup_steps {
        (&alpha * &logp_pi - data_log_prob(&nets.actor, &sw, &a, u)).mean(Kind::Float)
    } else {
        let q_pi = q_value(&nets.q1, &sw, &a_pi).minimum(&q_value(&nets.q2, &sw, &a_pi));
        (&alpha * &logp_pi - q_pi).mean(Kind::Float)
    };

    // 3. Critics: Bellman target and the penalty's sampled actions carry no gradient.
    let (target, cql_actions, cql_log_density) = tch::no_grad(|| {
        let (a_next, logp_next) = sample_policy(&nets.actor, &sw_next, &rng.normal(&[rows, u]), u);
        let mut q_next = q_value(&nets.q1_target, &sw_next, &a_next).minimum(&q_value(
            &nets.q2_target,
            &sw_next,
            &a_next,
        ));
        if !cfg.deterministic_backup {
            q_next -= &alpha * logp_next;
        }
        let target = &r + (1.0 - &done) * q_next * cfg.discount;
        // N copies of each state, sample-major within a state (as rlkit's repeat + view).
        let repeat = |t: &Tensor| {
            let d = t.size()[1];
            t.unsqueeze(1)
                .expand([rows, big_n, d], false)
                .reshape([rows * big_n, d])
        };
        let (sw_rep, sw_next_rep) = (repeat(&sw), repeat(&sw_next));
        let uniform = rng.uniform(&[rows * big_n, u]) * 2.0 - 1.0;
        let (a_cur, logp_cur) =
            sample_policy(&nets.actor, &sw_rep, &rng.normal(&[rows * big_n, u]), u);
        let (a_nxt, logp_nxt) = sample_policy(
            &nets.actor,
            &sw_next_rep,
            &rng.normal(&[rows * big_n, u]),
            u,
        );
        // Uniform density on [−1, 1]^u is 2^−u.
        let log_uniform = Tensor::full(
            [rows * big_n],
            -(u as f64) * std::f64::consts::LN_2,
            (Kind::Float, device),
        );
        let actions = Tensor::cat(&[uniform, a_cur, a_nxt], 0);
        let log_density = Tensor::cat(&[log_uniform, logp_cur, logp_nxt], 0);
        (target, actions, log_density)
    });
    let sw_rep3 = sw
        .unsqueeze(0)
        .unsqueeze(2)
        .expand([3, rows, big_n, o + n], false)
        .reshape([3 * rows * big_n, o + n]);
    let temp = cfg.cql_temperature;
    let critic_terms = |q: &Mlp| {
        let q_data = q_value(q, &sw, &a);
        let bellman = ((&q_data - &target).square() * &weight).sum(Kind::Float) / &weight_sum;
        // [3, B, N] → [B, 3N]: one log-sum-exp per state over all 3N importance samples.
        let q_samples = (q_value(q, &sw_rep3, &cql_actions) - &cql_log_density)
            .view([3, rows, big_n])
            .permute([1, 0, 2])
            .reshape([rows, 3 * big_n]);
        let lse = (q_samples / temp).logsumexp([1], false) * temp;
        let penalty = ((lse - &q_data) * &weight).sum(Kind::Float) / &weight_sum;
        (bellman, penalty)
    };
    let (bellman1, penalty1) = critic_terms(&nets.q1);
    let (bellman2, penalty2) = critic_terms(&nets.q2);
    let critic_loss = &bellman1 + &bellman2 + (penalty1 + penalty2) * cfg.cql_alpha;

    // The actor's loss also reaches the critics' gradients: cleared before theirs.
    opt.actor.zero_grad();
    actor_loss.backward();
    opt.critic.zero_grad();
    critic_loss.backward();
    opt.actor.step();
    opt.critic.step();
    nets.polyak(cfg.tau);
    StepLosses {
        bellman: ((bellman1 + bellman2) / 2.0).double_value(&[]),
        critic: critic_loss.double_value(&[]),
        actor: actor_loss.double_value(&[]),
    }
}

/// The sampler of CQL(P)'s transitions: horizon-2 fragments with row labels, so row 0
/// holds (s, a, r, done) and row 1's state is s'.
pub fn transition_sampler(
    dataset: &Dataset,
    norm: &Normaliser,
) -> Result<FragmentSampler, BaselineError> {
    Ok(FragmentSampler::new(
        dataset,
        norm,
        FragmentConfig::new(2, ReturnLabel::Trajectory).with_row_labels(),
    )?)
}

/// The (augmented) batch of training step `step`: `batch_size` transitions drawn from
/// `(seed, step)`, followed by the augmentation's synthetic ones.
pub fn training_batch(cfg: &CqlConfig, sampler: &FragmentSampler, step: usize) -> Batch {
    let mut rng = SeedStream::new(cfg.seed, "cql-batch").rng(step as u64);
    cfg.augmentation
        .apply(sampler.sample(cfg.batch_size, &mut rng), step, &mut rng)
}

/// Trains CQL(P) as `request` asks (see the module docs for the run directory and
/// resuming).
pub fn train(
    request: &TrainRequest<'_, CqlConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, BaselineError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let (previous, meta) = start_run(request, ALGO, |algo, config, data| {
        Ok::<_, BaselineError>(CqlMeta { algo, config, data })
    })?;
    let dims = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    let sampler = transition_sampler(dataset, &meta.data.normaliser)?;
    let mut vs = nn::VarStore::new(device);
    let nets = build_nets(&meta, &vs)?;
    let mut opt = Optimisers {
        actor: adam_over(&vs, &["actor."], cfg.policy_lr),
        critic: adam_over(&vs, &["q1.", "q2."], cfg.critic_lr),
        alpha: adam_over(&vs, &["log_alpha"], cfg.policy_lr),
    };
    let schedule = diffmorl_train::restore(
        previous.as_ref(),
        run_dir,
        &mut vs,
        &mut [&mut opt.actor, &mut opt.critic, &mut opt.alpha],
        device,
        Schedule::new(cfg.train_steps, cfg.log_every, cfg.checkpoint_every),
    )?;
    let mut learner = CqlStep {
        cfg,
        sampler,
        nets,
        vs,
        opt,
        dims,
        device,
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// CQL(P)'s optimisation step ([`train_step`]); it logs the Bellman error and checks the
/// critic and actor losses itself.
struct CqlStep<'a> {
    cfg: &'a CqlConfig,
    sampler: FragmentSampler,
    nets: Nets,
    vs: nn::VarStore,
    opt: Optimisers,
    dims: (usize, usize, usize),
    device: Device,
}

impl TrainStep for CqlStep<'_> {
    type Error = BaselineError;

    fn step(&mut self, step: usize) -> Result<f64, BaselineError> {
        let b = training_batch(self.cfg, &self.sampler, step);
        let l = train_step(
            &self.nets,
            &mut self.opt,
            self.cfg,
            &b,
            step,
            self.dims,
            self.device,
        );
        if !(l.critic.is_finite() && l.actor.is_finite()) {
            return Err(BaselineError::Diverged(format!(
                "CQL losses are critic {} and actor {} at step {step}; lower critic_lr or policy_lr",
                l.critic, l.actor
            )));
        }
        Ok(l.bellman)
    }

    fn weights(&self) -> Weights<'_> {
        let groups = [&self.opt.actor, &self.opt.critic, &self.opt.alpha];
        let adam = Adam::merged(&groups, self.opt.actor.t);
        Weights {
            model: &self.vs,
            ema: None,
            adam: AdamRef::Owned(adam),
        }
    }
}

/// A trained CQL(P) actor acting deterministically (a = tanh(mean)) for a batch of
/// preferences.
pub struct CqlPolicy {
    _vs: nn::VarStore,
    actor: Mlp,
    meta: CqlMeta,
    norm: Normaliser,
    device: Device,
    prefs: Vec<Vec<f64>>,
}

impl CqlPolicy {
    /// Loads the actor of a run directory (or checkpoint file).
    pub fn load(run: &Path, device: Device) -> Result<Self, BaselineError> {
        let ckpt: Checkpoint<CqlMeta> = diffmorl_train::load_run(run, &[ALGO], "CQL(P) ('cql')")?;
        let mut vs = nn::VarStore::new(device);
        let actor = actor_net(&ckpt.meta, &vs.root() / "actor")?;
        ckpt.load_into("model", &mut vs)?;
        Ok(Self {
            _vs: vs,
            actor,
            norm: ckpt.meta.data.normaliser.clone(),
            meta: ckpt.meta,
            device,
            prefs: Vec::new(),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &CqlMeta {
        &self.meta
    }
}

impl Agent for CqlPolicy {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
        let n = self.meta.data.n_objectives;
        if let Some(p) = prefs.iter().find(|p| p.len() != n) {
            return Err(format!(
                "a preference has {} entries; this CQL(P) run has {n} objectives",
                p.len()
            )
            .into());
        }
        self.prefs = prefs.to_vec();
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let (o, n, u) = (
            self.meta.data.obs_dim,
            self.meta.data.n_objectives,
            self.meta.data.act_dim,
        );
        let b = active.len();
        if obs.len() != b * o {
            return Err(format!(
                "{} observation values for {b} environments of {o} dimensions",
                obs.len()
            )
            .into());
        }
        let d = o + n;
        let mut input = vec![0f32; b * d];
        for (k, &i) in active.iter().enumerate() {
            let pref = self.prefs.get(i).ok_or_else(|| {
                format!(
                    "environment {i} has no preference (reset with {} preferences)",
                    self.prefs.len()
                )
            })?;
            let row = &mut input[k * d..(k + 1) * d];
            self.norm
                .normalise_obs_into(&obs[k * o..(k + 1) * o], &mut row[..o]);
            for (dst, &w) in row[o..].iter_mut().zip(pref) {
                *dst = w as f32;
            }
        }
        let x = Tensor::from_slice(&input)
            .view([b as i64, d as i64])
            .to_device(self.device);
        let a = tch::no_grad(|| mean_log_std(&self.actor, &x, u as i64).0.tanh())
            .to_device(Device::Cpu)
            .contiguous()
            .view(-1);
        let a: Vec<f32> = Vec::<f32>::try_from(&a)?;
        Ok(a.chunks_exact(u)
            .flat_map(|r| self.norm.denormalise_action(r))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squashed_log_prob_matches_the_change_of_variables() {
        // One dimension: u = 0.3 + e^{-0.5} · 0.7; log π(tanh u) = log N(u) − log(1 − tanh² u).
        let eps = Tensor::from_slice(&[0.7f32]).view([1, 1]);
        let log_std = Tensor::from_slice(&[-0.5f32]).view([1, 1]);
        let pre = Tensor::from_slice(&[0.3f32]).view([1, 1]) + log_std.exp() * &eps;
        let got = squashed_log_prob(&eps, &log_std, &pre).double_value(&[0]);
        let u = pre.double_value(&[0, 0]);
        let gauss = -0.5 * 0.49 + 0.5 - 0.5 * (2.0 * std::f64::consts::PI).ln();
        let want = gauss - (1.0 - u.tanh().powi(2)).ln();
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn time_outs_lose_their_weight_terminations_keep_it() {
        let b = Batch {
            size: 3,
            horizon: 2,
            obs_dim: 1,
            act_dim: 1,
            n_objectives: 1,
            x: vec![0.0; 12],
            mask: vec![1.0, 1.0, 1.0, 0.0, 1.0, 0.0],
            preference: vec![1.0; 3],
            ret: vec![0.0; 3],
            row_ret: vec![0.0; 6],
            reward: vec![0.0; 6],
            timestep: vec![0.0; 6],
            done: vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        };
        assert_eq!(transition_weights(&b), vec![1.0, 1.0, 0.0]);
    }

    #[test]
    fn presets_validate_and_bad_values_are_refused() {
        for p in ["cpu", "paper"] {
            CqlConfig::preset(p).unwrap().validate().unwrap();
        }
        assert!(CqlConfig::preset("gpu").is_err());
        let bad = CqlConfig::default().with_overrides(&["tau=0".into()]);
        assert!(bad.unwrap_err().to_string().contains("tau"));
        let bad = CqlConfig::default().with_overrides(&["cql_samples=0".into()]);
        assert!(bad.is_err());
    }
}
