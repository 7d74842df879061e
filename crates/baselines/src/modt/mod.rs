//! MODT(P): PEDA's multi-objective Decision Transformer with the preference concatenated to
//! every token (`--algo modt`): the return, state and action tokens `[ω ⊙ g_t, ω]`,
//! `[s_t, ω]` and `[a_t, ω]` with a timestep embedding go through causal GPT-2 blocks, and
//! the action is read from the state token (Linear + Tanh), trained by MSE.
//!
//! Source: PEDA's `modt/` code. The method in full, PEDA's settings and step counts, the
//! presets and every deviation from PEDA (return scale, the weighted return token in
//! training, the true return-to-go, padding, the evaluation context, normalisation) are in
//! `docs/guide/methods/modt.md`. A run resumes bit for bit: step s draws its batch, its
//! dropout and its learning rate from `(seed, s)`. Tensor names are stable
//! (`embed_return.weight`, `blocks.<i>.attn.qkv.weight`, …, `predict_action.weight`).

use std::path::Path;

use diffmorl_core::memory::{product, Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler, ReturnLabel};
use diffmorl_data::normaliser::Normaliser;
use diffmorl_data::Dataset;
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::estimate;
use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_nets::transformer::Gpt2Block;
use diffmorl_nets::Activation;
use diffmorl_train::checkpoint::{Checkpoint, TrainOutcome, TrainProgress};
use diffmorl_train::{DataSettings, TrainSettings};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::MethodError;
use diffmorl_core::config::RunConfig;
use diffmorl_train::{start_run, TrainRequest, TrainStep, Weights};

/// The `--algo` name and checkpoint `algo` of this baseline.
pub const ALGO: &str = "modt";

/// Hyper-parameters. Defaults are the `cpu` preset (PEDA's architecture and optimiser at
/// d = 64 with a warm-up of 200 and 2 000 steps); `paper` is PEDA's (see the module docs
/// for sources).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModtConfig {
    /// Context K: steps per training fragment (3K tokens).
    pub context_len: usize,
    /// Steps of history the agent conditions on at evaluation (1 ≤ · ≤ K).
    pub eval_context: usize,
    /// Embedding width d.
    pub embed_dim: usize,
    /// Transformer blocks.
    pub n_layer: usize,
    /// Attention heads (must divide `embed_dim`).
    pub n_head: usize,
    /// Activation of the blocks' MLPs.
    pub activation: Activation,
    /// Dropout of the embeddings, attention weights and residual branches (training only).
    pub dropout: f64,
    /// Peak learning rate.
    pub learning_rate: f64,
    /// AdamW's decoupled weight decay.
    pub weight_decay: f64,
    /// Linear warm-up: step s uses `learning_rate · min((s + 1)/warmup_steps, 1)`.
    pub warmup_steps: usize,
    /// Global gradient-norm clip (0 turns clipping off).
    pub grad_clip: f64,
    /// The schedule: steps, batch size (fragments) before augmentation, log and checkpoint
    /// intervals, seed.
    pub train: TrainSettings,
    /// Augmentation of batches (mixup mixes ω, s, a, the returns-to-go and timesteps) and
    /// state normalisation.
    pub data: DataSettings,
}

impl Default for ModtConfig {
    fn default() -> Self {
        Self {
            context_len: 20,
            eval_context: 20,
            embed_dim: 64,
            n_layer: 3,
            n_head: 1,
            activation: Activation::Relu,
            dropout: 0.1,
            learning_rate: 1e-4,
            weight_decay: 1e-3,
            warmup_steps: 200,
            grad_clip: 0.25,
            train: TrainSettings {
                steps: 2_000,
                batch_size: 64,
                log_every: 100,
                checkpoint_every: 1_000,
                seed: 0,
            },
            data: DataSettings::default(),
        }
    }
}

impl ModtConfig {
    /// The learning rate of training step `step` (0-based) after warm-up.
    pub fn learning_rate_at(&self, step: usize) -> f64 {
        self.learning_rate * ((step + 1) as f64 / self.warmup_steps as f64).min(1.0)
    }
}

impl RunConfig for ModtConfig {
    type Error = MethodError;

    /// `cpu` (the defaults) or `paper` (PEDA's d = 512, warm-up 10 000, 200 000 steps).
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self {
                embed_dim: 512,
                warmup_steps: 10_000,
                train: TrainSettings {
                    steps: 200_000,
                    checkpoint_every: 10_000,
                    ..Self::default().train
                },
                ..Self::default()
            }),
            _ => None,
        }
    }

    /// The transformer's parameters with the timestep embedding (a row per step of the
    /// longest trajectory), its activations over a batch of `context_len` steps of three
    /// tokens each (return, state, action), and the batch.
    fn footprint(&self, task: &TaskShape) -> Footprint {
        let (rows, batch) = self.data.augmentation.footprint_rows(self.train.batch_size);
        let (d, layers, k) = (self.embed_dim, self.n_layer, self.context_len);
        let sizes = format!("embed_dim = {d}, n_layer = {layers}");
        let params = estimate::transformer_parameters(d, layers)
            .saturating_add(product(&[task.longest_trajectory, d]));
        let tokens = k.saturating_mul(3);
        let mut f = Footprint::new();
        f.add(
            sizes.clone(),
            params.saturating_mul(TRAINED_PARAMETER_BYTES),
        )
        .add(
            format!(
                "{batch}, context_len = {k}, {sizes}, n_head = {}",
                self.n_head
            ),
            estimate::transformer_activations(rows, tokens, d, self.n_head, layers)
                .saturating_mul(F32),
        )
        .add(
            format!("{batch}, context_len = {k}"),
            Batch::bytes(rows, k, task),
        );
        f
    }

    /// The context must fit in the data's longest trajectory.
    fn check_task(&self, task: &TaskShape) -> Result<(), MethodError> {
        match diffmorl_core::memory::longer_than_the_data("context_len", self.context_len, task) {
            Some(m) => Err(MethodError::Config(m)),
            None => Ok(()),
        }
    }

    /// Checks ranges that serde cannot.
    fn validate(&self) -> Result<(), MethodError> {
        let bad = |m: String| Err(MethodError::Config(m));
        self.train.validate()?;
        self.data.validate()?;
        if self.context_len == 0 {
            return bad("context_len must be at least 1".into());
        }
        if self.eval_context == 0 || self.eval_context > self.context_len {
            return bad(format!(
                "eval_context = {} must be in 1..={} (context_len): the network never saw a longer history",
                self.eval_context, self.context_len
            ));
        }
        if self.embed_dim == 0 || self.n_layer == 0 || self.n_head == 0 {
            return bad("embed_dim, n_layer and n_head must be at least 1".into());
        }
        if !self.embed_dim.is_multiple_of(self.n_head) {
            return bad(format!(
                "embed_dim = {} is not divisible by n_head = {}",
                self.embed_dim, self.n_head
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("dropout = {} must be in [0, 1)", self.dropout));
        }
        use diffmorl_core::config::{check_range, MAX_LEARNING_RATE, MAX_WEIGHT_DECAY};
        check_range("learning_rate", self.learning_rate, true, MAX_LEARNING_RATE)
            .map_err(MethodError::from)?;
        check_range("weight_decay", self.weight_decay, false, MAX_WEIGHT_DECAY)
            .map_err(MethodError::from)?;
        if !(self.grad_clip >= 0.0 && self.grad_clip.is_finite()) {
            return bad(format!(
                "grad_clip = {} must be ≥ 0 (0: no clipping)",
                self.grad_clip
            ));
        }
        if self.warmup_steps == 0 {
            return bad("warmup_steps must be at least 1 (1: no warm-up)".into());
        }
        Ok(())
    }
}

/// What a MODT(P) checkpoint records besides its weights: the configuration, the data and
/// [`ModtExtra`].
pub type ModtMeta = diffmorl_train::RunMeta<ModtConfig, ModtExtra>;

/// What a MODT(P) run records besides its configuration and data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModtExtra {
    /// Rows of the timestep embedding: the longest trajectory of the training data.
    pub max_ep_len: usize,
}

diffmorl_train::shared_settings!(ModtConfig);
impl diffmorl_train::MethodConfig for ModtConfig {}

mod agent;
mod network;
#[cfg(test)]
mod tests;
mod train;

pub use agent::train_in_memory;
pub use agent::Modt;
use network::{build, DecisionTransformer};
pub use train::{sampler, train, training_batch};
