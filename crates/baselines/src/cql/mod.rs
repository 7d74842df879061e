//! CQL(P) (`--algo cql`): conservative Q-learning (Kumar et al. 2020, CQL(H)) with the
//! preference ω as an extra input of actor and critics and the scalarised reward ω · r, as
//! PEDA describes its CQL(P) baseline. PEDA publishes no code for it, so every choice
//! follows the official CQL code (`aviralkumar2907/CQL`, `d4rl/rlkit/torch/sac/cql.py`)
//! unless named a deviation: a tanh-Gaussian SAC actor on [s, ω], twin critics on
//! [s, ω, a] with Polyak targets, the CQL(H) penalty from importance-sampled log-sum-exp.
//! The networks, losses, defaults with their sources and every deviation:
//! `docs/guide/methods/cql.md`.

mod agent;
mod network;
#[cfg(test)]
mod tests;
mod train;

use diffmorl_core::config::RunConfig;
use diffmorl_core::memory::{product, Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_data::fragments::Batch;
use diffmorl_nets::estimate;
use diffmorl_train::{DataSettings, TrainSettings};
use serde::{Deserialize, Serialize};

use crate::MethodError;

pub use agent::CqlPolicy;
pub use train::{train, training_batch, transition_sampler};

/// The largest CQL penalty weight α accepted.
pub const MAX_CQL_ALPHA: f64 = 1e4;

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
    /// The schedule: steps, transitions per batch before augmentation, log and checkpoint
    /// intervals, seed.
    pub train: TrainSettings,
    /// Augmentation of batches (mixup mixes ω, s, a, s', rewards and `done`) and state
    /// normalisation.
    pub data: DataSettings,
}

impl Default for CqlConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            policy_lr: 3e-4,
            critic_lr: 1e-3,
            discount: 0.99,
            tau: 0.005,
            cql_alpha: 5.0,
            cql_samples: 10,
            cql_temperature: 1.0,
            bc_warmup_steps: 500,
            deterministic_backup: true,
            train: TrainSettings {
                steps: 5_000,
                batch_size: 128,
                log_every: 100,
                checkpoint_every: 1_000,
                seed: 0,
            },
            data: DataSettings::default(),
        }
    }
}

impl RunConfig for CqlConfig {
    type Error = MethodError;

    /// `cpu` (the defaults) or `paper` (the official CQL settings, 1 M steps).
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self {
                hidden: vec![256, 256, 256],
                policy_lr: 1e-4,
                critic_lr: 3e-4,
                bc_warmup_steps: 40_000,
                train: TrainSettings {
                    steps: 1_000_000,
                    batch_size: 256,
                    log_every: 1_000,
                    checkpoint_every: 10_000,
                    seed: 0,
                },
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
        let (rows, batch) = self.data.augmentation.footprint_rows(self.train.batch_size);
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
    fn validate(&self) -> Result<(), MethodError> {
        let bad = |m: String| Err(MethodError::Config(m));
        self.train.validate()?;
        self.data.validate()?;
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
            check_range(name, v, true, max).map_err(MethodError::from)?;
        }
        if !(0.0..=1.0).contains(&self.discount) {
            return bad(format!("discount = {} must be in [0, 1]", self.discount));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad(format!("tau = {} must be in (0, 1]", self.tau));
        }
        // Far above the Q-values' scale the weighted penalty overflows the critic loss
        // (1e300 made it inf at step 0); CQL's own runs use 1 to 10.
        check_range("cql_alpha", self.cql_alpha, false, MAX_CQL_ALPHA)
            .map_err(MethodError::from)?;
        if self.cql_samples == 0 {
            return bad("cql_samples = 0: expected at least 1".into());
        }
        Ok(())
    }
}

/// What a CQL(P) checkpoint records besides its weights: its configuration and data.
pub type CqlMeta = diffmorl_train::RunMeta<CqlConfig>;

diffmorl_train::shared_settings!(CqlConfig);
impl diffmorl_train::MethodConfig for CqlConfig {}

/// The policy's input width: the state and the preference.
fn policy_input(meta: &CqlMeta) -> usize {
    meta.data.obs_dim + meta.data.n_objectives
}
