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
//! **Data.** Transitions come from [`FragmentSampler`](diffmorl_data::fragments::FragmentSampler) with horizon 2 and row labels: row
//! 0 gives (s, a, r, done), row 1's state is s'. States go through the run's
//! [`Normaliser`](diffmorl_data::normaliser::Normaliser), actions are the data's min-max-normalised actions in [−1, 1], and the
//! reward is ω · r with r = [`Batch::reward`](diffmorl_data::fragments::Batch::reward) (raw rewards scaled by T/(R_max − R_low), so a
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
//! **Deviations.** (1) Weights use PyTorch's default initialisation ([`Mlp`](diffmorl_nets::Mlp)) rather than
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
//! action from a [`NoiseRng`](diffmorl_diffusion::NoiseRng) seeded by `(seed, s)`.

mod agent;
mod network;
#[cfg(test)]
mod tests;
mod train;

use diffmorl_core::config::RunConfig;
use diffmorl_core::memory::{product, Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_data::fragments::Batch;
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::normaliser::StateScaling;
use diffmorl_data::TrainingData;
use diffmorl_nets::estimate;
use serde::{Deserialize, Serialize};

use crate::BaselineError;

pub use agent::CqlPolicy;
pub use train::{train, training_batch, transition_sampler};

/// The `--algo` name and checkpoint `algo` of CQL(P).
pub const ALGO: &str = "cql";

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

    /// The actor's and the four critics' parameters, their activations over a batch with
    /// its augmentation, the critics' over the `cql_samples` sampled actions of each row
    /// (random, at s and at s′), and the batch.
    fn footprint(&self, task: &TaskShape) -> Footprint {
        let (o, u, n) = (task.obs_dim, task.act_dim, task.n_objectives);
        let (rows, batch) = self.augmentation.footprint_rows(self.batch_size);
        let hidden = format!("hidden = {:?}", self.hidden);
        let params = estimate::mlp_parameters(o + n, &self.hidden, 2 * u)
            .saturating_add(estimate::mlp_parameters(o + n + u, &self.hidden, 1).saturating_mul(4));
        // Each row's critics see `cql_samples` actions three times (random, at s and at
        // s′), twice (two critics).
        let sampled = product(&[self.cql_samples, 3, 2]);
        let mut f = Footprint::new();
        f.add(
            hidden.clone(),
            params.saturating_mul(TRAINED_PARAMETER_BYTES),
        )
        .add(
            format!("{batch}, {hidden}"),
            estimate::mlp_activations(rows.saturating_mul(5), &self.hidden).saturating_mul(F32),
        )
        .add(
            format!("{batch}, cql_samples = {}, {hidden}", self.cql_samples),
            estimate::mlp_activations(rows, &self.hidden)
                .saturating_mul(sampled)
                .saturating_mul(F32),
        )
        .add(batch, Batch::bytes(rows, 2, task));
        f
    }

    /// Checks ranges that serde cannot.
    fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::Config(m));
        self.augmentation
            .validate()
            .map_err(BaselineError::Config)?;
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(format!(
                "hidden = {:?}: needs at least one non-zero width",
                self.hidden
            ));
        }
        use diffmorl_core::config::{check_range, MAX_LEARNING_RATE};
        // The logsumexp temperature: far above the Q-values' scale the penalty overflows
        // (1e300 made the critic loss inf at step 0).
        for (name, v, max) in [
            ("policy_lr", self.policy_lr, MAX_LEARNING_RATE),
            ("critic_lr", self.critic_lr, MAX_LEARNING_RATE),
            ("cql_temperature", self.cql_temperature, 100.0),
        ] {
            check_range(name, v, true, max).map_err(BaselineError::Config)?;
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
