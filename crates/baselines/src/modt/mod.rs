//! MODT(P): PEDA's multi-objective Decision Transformer with the preference concatenated to
//! every token (`--algo modt`).
//!
//! # Method
//!
//! A trajectory is read as the token sequence `(R̂_1, s_1, a_1, R̂_2, s_2, a_2, …)`:
//!
//! - **Tokens.** Step t contributes three tokens, each from its own linear embedding of
//!   the modality concatenated with the preference ω (PEDA's `concat_rtg_pref`,
//!   `concat_state_pref`, `concat_act_pref` = 1): the return token `[ω ⊙ g_t, ω]`, the
//!   state token `[s_t, ω]` and the action token `[a_t, ω]`, where g_t is the normalised
//!   return-to-go vector and s_t, a_t are the run's normalised state and action. A learned
//!   timestep embedding `Embedding(max_ep_len, d)` (max_ep_len = the longest trajectory of
//!   the data, stored in the checkpoint) is added to all three tokens of a step; there is
//!   no other positional embedding. The stacked embeddings go through a LayerNorm and
//!   dropout (GPT-2's `embd_pdrop`).
//! - **Transformer.** GPT-2 blocks, pre-LayerNorm: `x += proj(attn(ln_1(x)))`,
//!   `x += mlp(ln_2(x))`, with causal multi-head self-attention (scaled dot product,
//!   dropout on the attention weights and after each projection) and an MLP `d → 4d → d`
//!   (ReLU, PEDA's `activation_function` default); a final LayerNorm `ln_f`. Attention is
//!   [`Tensor::scaled_dot_product_attention`] with `is_causal` (checked against a plain
//!   softmax implementation in this module's tests). The transformer's linear layers start
//!   from GPT-2's N(0, 0.02) weights and zero biases (the `trajectory_gpt2.py` copy has no
//!   extra scaling of the output projections); the embeddings and the action head keep
//!   PyTorch's default initialisation, as in PEDA, where only the GPT-2 module is
//!   re-initialised.
//! - **Action head.** The action a_t is predicted from the hidden state of the *state*
//!   token s_t (Linear + Tanh), so it sees `R̂_{≤t}, s_{≤t}, a_{<t}`.
//! - **Loss.** MSE between predicted and data actions over the valid rows of each fragment
//!   (the mask), averaged over rows and action dimensions.
//! - **Optimiser.** AdamW with decoupled weight decay, linear warm-up of the learning rate
//!   (`lr · min((step + 1)/warmup, 1)`, PEDA's `LambdaLR`), gradients clipped to a global
//!   norm of 0.25 before each update.
//!
//! Training batches are [`FragmentSampler`] fragments of K rows with
//! [`ReturnLabel::ToGo`] (γ = 1) and per-row labels: `row_ret` is each row's normalised
//! return-to-go, `timestep` its step index and `mask` the valid rows. Starts are uniform
//! over the steps of the data (trajectories weighted by length, as PEDA's `p_sample`).
//! The optional mixup (paper Fig. 5, [`Augmentation`]) mixes states, actions, ω, the
//! returns-to-go and the timesteps with one λ per pair; a mixed timestep is rounded and
//! clamped to `[0, max_ep_len − 1]` before its embedding lookup.
//!
//! # Evaluation
//!
//! [`Modt`] keeps, per environment, the history of normalised states, chosen actions,
//! return tokens and timesteps, and conditions on the last `eval_context` steps. All
//! active environments share one history length (they start together; finished ones
//! leave `active`), so one forward pass serves all of them per environment step (should
//! lengths ever differ, each length gets its own pass). The return label starts at 1 per
//! objective (the token ω ⊙ 1, i.e. ω ⊙ R_max: PEDA's `use_max_rtg` target) and after each
//! step is decremented by the step's reward on the same scale, `r / (R_max − ret_low)` per
//! objective, so the token is `ω ⊙ (1 − Σ_{k<t} r_k/(R_max − ret_low))`
//! (PEDA: `ω ⊙ R_max/1000 − Σ ω ⊙ r_k/1000`). The action slot of the current step is a
//! zero vector (with ω concatenated) until its action is chosen, as PEDA's evaluator pads
//! it; the causal mask keeps it out of the state token's view anyway.
//!
//! # Defaults and their sources
//!
//! PEDA `experiment.py` argparse defaults and `all_env_uniform.sh` (MODT(P) runs):
//! context K = 20, embedding d = 512, 3 layers, 1 head, ReLU, dropout 0.1 (attention,
//! residual and embedding), AdamW lr 1e-4, weight decay 1e-3, warm-up 10 000 steps,
//! grad-norm clip 0.25 (`modt/training/seq_trainer.py`), batch 64. PEDA's step counts
//! (`--num_steps_per_iter` × `--max_iters 2`): Hopper / Hopper-3obj 2 × 200 000, Swimmer
//! 2 × 130 000, Ant 2 × 10 000, HalfCheetah 2 × 40 000, Walker2d 2 × 180 000, i.e.
//! 400 000, 260 000, 20 000, 80 000 and 360 000 updates in all. Presets:
//!
//! - `paper`: PEDA's sizes (d = 512, warm-up 10 000) with 200 000 steps; pass
//!   `train_steps=<total above>` to match the script per environment;
//! - `cpu` (the default): PEDA's network and optimiser at d = 64 (3 layers, 1 head,
//!   K = 20, batch 64, lr 1e-4), warm-up 200 and 2 000 steps. Measured on this project's
//!   2-core machine while other jobs shared it: 170 ms per step with one libtorch thread,
//!   so about 6 minutes (d = 128 took 280 ms per step, about 9 minutes for 2 000 steps).
//!   On expert MO-LQR-2obj data this preset reaches 0.83 of the optimal hypervolume.
//!
//! # Deviations from PEDA
//!
//! - **Return scale.** Returns-to-go are on the run's normaliser scale,
//!   `(g − ret_low)/(R_max − ret_low)` per objective (1 = the best return in the data),
//!   instead of PEDA's fixed `g/1000`: the same role, but free of the task's reward scale
//!   (MO-LQR's returns are negative).
//! - **Weighted return token in training.** The token is ω ⊙ g in training *and*
//!   evaluation (the paper's §5.1 baselines). PEDA trains on the unweighted return-to-go but conditions and
//!   decrements the weighted one at evaluation (`evaluator_dt.py`), an inconsistency of
//!   its public code.
//! - **True return-to-go.** PEDA's `loader.py` sums the rewards of the K-step window only
//!   (`discount_cumsum(raw_rewards[start:start+K])`), so its training label is a 20-step
//!   partial return while its evaluation target is a whole return; we label each row with
//!   the return to the end of its trajectory, as the Decision Transformer defines it.
//! - **Padding at the end.** Fragments that run past a trajectory's end are padded after
//!   the real rows ([`FragmentSampler`]'s layout), not before them as PEDA does. With
//!   causal attention a real token never attends to a later padded one, and the padded
//!   rows are masked out of the loss, so the real rows' predictions and the loss are the
//!   same. For the same reason evaluation needs no padding before the first K steps.
//! - **Evaluation context.** PEDA's model truncates the evaluation history to
//!   `eval_context_length`, whose argparse default 5 the script does not override; here
//!   `eval_context` defaults to K = 20 (the last ≤ K steps). Set `eval_context = 5` (or
//!   [`Modt::set_eval_context`]) to reproduce PEDA's evaluation; training fragments start
//!   anywhere in a trajectory, so any context ≤ K is within the training distribution.
//! - **States and actions.** States are min-max (or Gaussian) normalised by the run's
//!   normaliser and actions mapped to [−1, 1] by the data's range, where PEDA uses fixed
//!   behaviour-policy state statistics clipped to ±10 and divides actions by the action
//!   bound.
//! - PEDA's unused return and preference heads are not built (their losses are off by
//!   default).
//!
//! A run directory holds `config.json`, `train_log.csv` and `checkpoint.safetensors`
//! (weights, Adam moments and as metadata the configuration, max_ep_len and the training
//! data), written every `checkpoint_every` steps; `--resume` continues bit-for-bit, since
//! step s draws its batch from `(seed, s)`, seeds libtorch's dropout generator with
//! `(seed, s)` and derives its learning rate from s. Tensor names are readable and stable:
//! `embed_timestep.weight`, `embed_return.weight`, `embed_state.weight`,
//! `embed_action.weight`, `embed_ln.weight`, `blocks.<i>.ln_1.weight`,
//! `blocks.<i>.attn.qkv.weight`, `blocks.<i>.attn.proj.weight`, `blocks.<i>.ln_2.weight`,
//! `blocks.<i>.mlp.fc.weight`, `blocks.<i>.mlp.proj.weight`, `ln_f.weight`,
//! `predict_action.weight` (and the matching `.bias`).

use std::path::Path;

use diffmorl_core::memory::{product, Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler, ReturnLabel};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::normaliser::{Normaliser, StateScaling};
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::estimate;
use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_nets::transformer::Gpt2Block;
use diffmorl_nets::Activation;
use diffmorl_train::checkpoint::{Checkpoint, TrainOutcome, TrainProgress};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::BaselineError;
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
    /// Batch size (fragments) before augmentation.
    pub batch_size: usize,
    /// Training steps.
    pub train_steps: usize,
    /// Augmentation of batches (mixup mixes ω, s, a, the returns-to-go and timesteps).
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
            batch_size: 64,
            train_steps: 2_000,
            augmentation: Augmentation::None,
            state_scaling: StateScaling::MinMax,
            checkpoint_every: 1_000,
            log_every: 100,
            seed: 0,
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
    type Error = BaselineError;

    /// `cpu` (the defaults) or `paper` (PEDA's d = 512, warm-up 10 000, 200 000 steps).
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self {
                embed_dim: 512,
                warmup_steps: 10_000,
                train_steps: 200_000,
                checkpoint_every: 10_000,
                ..Self::default()
            }),
            _ => None,
        }
    }

    /// The transformer's parameters with the timestep embedding (a row per step of the
    /// longest trajectory), its activations over a batch of `context_len` steps of three
    /// tokens each (return, state, action), and the batch.
    fn footprint(&self, task: &TaskShape) -> Footprint {
        let (rows, batch) = self.augmentation.footprint_rows(self.batch_size);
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
    fn check_task(&self, task: &TaskShape) -> Result<(), BaselineError> {
        match diffmorl_core::memory::longer_than_the_data("context_len", self.context_len, task) {
            Some(m) => Err(BaselineError::Config(m)),
            None => Ok(()),
        }
    }

    /// Checks ranges that serde cannot.
    fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::Config(m));
        self.augmentation
            .validate()
            .map_err(BaselineError::Config)?;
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
            .map_err(BaselineError::Config)?;
        check_range("weight_decay", self.weight_decay, false, MAX_WEIGHT_DECAY)
            .map_err(BaselineError::Config)?;
        if !(self.grad_clip >= 0.0 && self.grad_clip.is_finite()) {
            return bad(format!(
                "grad_clip = {} must be ≥ 0 (0: no clipping)",
                self.grad_clip
            ));
        }
        if self.warmup_steps == 0 {
            return bad("warmup_steps must be at least 1 (1: no warm-up)".into());
        }
        if self.batch_size == 0 || self.checkpoint_every == 0 || self.log_every == 0 {
            return bad("batch_size, checkpoint_every and log_every must be at least 1".into());
        }
        Ok(())
    }
}

/// What a MODT(P) checkpoint records besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModtMeta {
    /// `modt`.
    pub algo: String,
    /// The exact configuration of the run.
    pub config: ModtConfig,
    /// Rows of the timestep embedding: the longest trajectory of the training data.
    pub max_ep_len: usize,
    /// The training data.
    pub data: TrainingData,
}

diffmorl_train::run_meta!(ModtMeta, ModtConfig);

mod agent;
mod network;
#[cfg(test)]
mod tests;
mod train;

pub use agent::train_in_memory;
pub use agent::Modt;
use network::{build, DecisionTransformer};
pub use train::{sampler, train, training_batch};
