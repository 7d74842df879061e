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

use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{
    Batch, FragmentConfig, FragmentSampler, Normaliser, ReturnLabel, StateScaling,
};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::optim::Adam;
use diffmorl_nets::transformer::Gpt2Block;
use diffmorl_nets::Activation;
use diffmorl_train::checkpoint::{Checkpoint, TrainOutcome, TrainProgress};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::BaselineError;
use diffmorl_core::config::RunConfig;
use diffmorl_train::{Schedule, TrainStep, Weights};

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

    /// Checks ranges that serde cannot.
    fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::Config(m));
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
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad(format!(
                "learning_rate = {} must be > 0",
                self.learning_rate
            ));
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            return bad(format!("weight_decay = {} must be ≥ 0", self.weight_decay));
        }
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

/// The Decision Transformer network: `(returns, states, actions, ω, timesteps) → actions`.
#[derive(Debug)]
struct DecisionTransformer {
    embed_timestep: nn::Embedding,
    embed_return: nn::Linear,
    embed_state: nn::Linear,
    embed_action: nn::Linear,
    embed_ln: nn::LayerNorm,
    blocks: Vec<Gpt2Block>,
    ln_f: nn::LayerNorm,
    predict_action: nn::Linear,
    d: i64,
    heads: i64,
    max_ep_len: i64,
    act: Activation,
    dropout: f64,
}

impl DecisionTransformer {
    fn new(root: &nn::Path, meta: &ModtMeta) -> Self {
        let cfg = &meta.config;
        let (o, u, n) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
        let d = cfg.embed_dim;
        let lin = |name: &str, inp: usize, out: usize| {
            nn::linear(root / name, inp as i64, out as i64, Default::default())
        };
        Self {
            embed_timestep: nn::embedding(
                root / "embed_timestep",
                meta.max_ep_len as i64,
                d as i64,
                Default::default(),
            ),
            embed_return: lin("embed_return", 2 * n, d),
            embed_state: lin("embed_state", o + n, d),
            embed_action: lin("embed_action", u + n, d),
            embed_ln: nn::layer_norm(root / "embed_ln", vec![d as i64], Default::default()),
            blocks: (0..cfg.n_layer)
                .map(|i| Gpt2Block::new(root / "blocks" / i, d))
                .collect(),
            ln_f: nn::layer_norm(root / "ln_f", vec![d as i64], Default::default()),
            predict_action: lin("predict_action", d, u),
            d: d as i64,
            heads: cfg.n_head as i64,
            max_ep_len: meta.max_ep_len as i64,
            act: cfg.activation,
            dropout: cfg.dropout,
        }
    }

    /// Normalised actions `[B, L, act_dim]` predicted at every step's state token, from
    /// `states [B, L, o]`, `actions [B, L, u]`, return-to-go labels `ret [B, L, n]`
    /// (weighted by ω here), `pref [B, n]` and `timesteps [B, L]` (any float; rounded and
    /// clamped to the embedding's rows).
    fn forward(
        &self,
        states: &Tensor,
        actions: &Tensor,
        ret: &Tensor,
        pref: &Tensor,
        timesteps: &Tensor,
        train: bool,
    ) -> Tensor {
        let (b, l, _) = states.size3().expect("[batch, steps, obs]");
        let n = pref.size()[1];
        let w = pref.unsqueeze(1).expand([b, l, n], false);
        let t = timesteps
            .round()
            .clamp(0.0, (self.max_ep_len - 1) as f64)
            .to_kind(Kind::Int64);
        let time = self.embed_timestep.forward(&t);
        let r = self
            .embed_return
            .forward(&Tensor::cat(&[&(ret * &w), &w], 2))
            + &time;
        let s = self.embed_state.forward(&Tensor::cat(&[states, &w], 2)) + &time;
        let a = self.embed_action.forward(&Tensor::cat(&[actions, &w], 2)) + &time;
        // (R_1, s_1, a_1, R_2, …): stacking on dim 2 interleaves the three tokens of a step.
        let x = Tensor::stack(&[r, s, a], 2).view([b, 3 * l, self.d]);
        let mut x = self.embed_ln.forward(&x).dropout(self.dropout, train);
        for block in &self.blocks {
            x = block.forward(&x, self.heads, self.act, self.dropout, train);
        }
        let x = self.ln_f.forward(&x).view([b, l, 3, self.d]).select(2, 1);
        self.predict_action.forward(&x).tanh()
    }
}

fn build(meta: &ModtMeta, vs: &nn::VarStore) -> DecisionTransformer {
    diffmorl_nets::with_seeded_init(splitmix64(meta.config.seed), || {
        DecisionTransformer::new(&vs.root(), meta)
    })
}

/// The fragment sampler MODT(P) trains on: K-row fragments labelled with the normalised
/// return-to-go (γ = 1), with per-row labels.
pub fn sampler(
    cfg: &ModtConfig,
    dataset: &Dataset,
    norm: &Normaliser,
) -> Result<FragmentSampler, BaselineError> {
    Ok(FragmentSampler::new(
        dataset,
        norm,
        FragmentConfig::new(cfg.context_len, ReturnLabel::ToGo { gamma: 1.0 }).with_row_labels(),
    )?)
}

/// The (augmented) batch of training step `step`: drawn from `SeedStream(seed, "modt-batch")`
/// at `step`, so that a resumed run sees the same batches.
pub fn training_batch(cfg: &ModtConfig, sampler: &FragmentSampler, step: usize) -> Batch {
    let mut rng = SeedStream::new(cfg.seed, "modt-batch").rng(step as u64);
    let b = sampler.sample(cfg.batch_size, &mut rng);
    cfg.augmentation.apply(b, step, &mut rng)
}

/// Scales all gradients so that their global L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`, with its 1e-6 guard); returns the norm before clipping.
fn clip_grad_norm(params: &[Tensor], max_norm: f64) -> f64 {
    let _guard = tch::no_grad_guard();
    let grads: Vec<Tensor> = params
        .iter()
        .map(|p| p.grad())
        .filter(|g| g.defined())
        .collect();
    if grads.is_empty() {
        return 0.0;
    }
    let norms: Vec<Tensor> = grads.iter().map(|g| g.norm()).collect();
    let total = Tensor::stack(&norms, 0).norm().double_value(&[]);
    let coef = max_norm / (total + 1e-6);
    if coef < 1.0 {
        for mut g in grads {
            let _ = g.g_mul_scalar_(coef);
        }
    }
    total
}

/// Trains MODT(P) on `dataset` into `run_dir` (see the module docs for the directory and
/// resuming; `dataset_name` is recorded for provenance).
pub fn train(
    cfg: &ModtConfig,
    dataset: &Dataset,
    dataset_name: &str,
    run_dir: &Path,
    resume: bool,
    device: Device,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, BaselineError> {
    cfg.validate()?;
    let (previous, meta) = diffmorl_train::start_run(
        run_dir,
        resume,
        ALGO,
        cfg,
        dataset.fingerprint(),
        || -> Result<ModtMeta, BaselineError> {
            Ok(ModtMeta {
                algo: ALGO.into(),
                config: cfg.clone(),
                max_ep_len: dataset.longest_trajectory(),
                data: TrainingData::describe(dataset, dataset_name, cfg.state_scaling)?,
            })
        },
    )?;
    let sampler = sampler(cfg, dataset, &meta.data.normaliser)?;
    let (o, u, n) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    let k = cfg.context_len as i64;
    let mut vs = nn::VarStore::new(device);
    let net = build(&meta, &vs);
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let params: Vec<Tensor> = named.iter().map(|(_, t)| t.shallow_clone()).collect();
    let mut adam = Adam::new(named, cfg.learning_rate);
    adam.weight_decay = cfg.weight_decay;
    let schedule = diffmorl_train::restore(
        previous.as_ref(),
        run_dir,
        &mut vs,
        &mut [&mut adam],
        device,
        Schedule::new(cfg.train_steps, cfg.log_every, cfg.checkpoint_every),
    )?;
    let mut learner = ModtStep {
        cfg,
        sampler,
        net,
        params,
        vs,
        adam,
        dims: (o, u, n, k),
        device,
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// MODT(P)'s optimisation step: the masked action loss of a context window, gradient
/// clipping and the warm-up learning rate.
struct ModtStep<'a> {
    cfg: &'a ModtConfig,
    sampler: FragmentSampler,
    net: DecisionTransformer,
    params: Vec<Tensor>,
    vs: nn::VarStore,
    adam: Adam,
    dims: (usize, usize, usize, i64),
    device: Device,
}

impl TrainStep for ModtStep<'_> {
    type Error = BaselineError;

    fn step(&mut self, step: usize) -> Result<f64, BaselineError> {
        let (cfg, device, (o, u, n, k)) = (self.cfg, self.device, self.dims);
        let b = training_batch(cfg, &self.sampler, step);
        let rows = b.size as i64;
        let tensor = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).view(shape).to_device(device);
        let x = tensor(&b.x, &[rows, k, (o + u) as i64]);
        let states = x.narrow(2, 0, o as i64);
        let actions = x.narrow(2, o as i64, u as i64);
        let ret = tensor(&b.row_ret, &[rows, k, n as i64]);
        let pref = tensor(&b.preference, &[rows, n as i64]);
        let timesteps = tensor(&b.timestep, &[rows, k]);
        let mask = tensor(&b.mask, &[rows, k, 1]);
        // Dropout draws from libtorch's global generator: seed it per step (under the
        // process-wide lock) so that a resumed run draws the same masks.
        let seed = splitmix64(cfg.seed ^ splitmix64(step as u64));
        let loss = diffmorl_nets::with_seeded_init(seed, || {
            let pred = self
                .net
                .forward(&states, &actions, &ret, &pref, &timesteps, true);
            let se = ((pred - &actions).square() * &mask).sum(Kind::Float);
            se / (mask.sum(Kind::Float) * u as f64).clamp_min(1.0)
        });
        self.adam.zero_grad();
        loss.backward();
        if cfg.grad_clip > 0.0 {
            clip_grad_norm(&self.params, cfg.grad_clip);
        }
        self.adam.lr = cfg.learning_rate_at(step);
        self.adam.step();
        Ok(loss.double_value(&[]))
    }

    fn weights(&self) -> Weights<'_> {
        Weights::plain(&self.vs, &self.adam)
    }
}

/// A trained MODT(P) acting for a batch of preferences (see the module docs).
pub struct Modt {
    _vs: nn::VarStore,
    net: DecisionTransformer,
    meta: ModtMeta,
    norm: Normaliser,
    device: Device,
    eval_context: usize,
    /// Per objective 1/(R_max − ret_low): a raw reward on the return labels' scale.
    reward_scale: Vec<f64>,
    prefs: Vec<Vec<f64>>,
    /// Per environment: the unweighted return label of its next step,
    /// `1 − Σ_{k<t} r_k/(R_max − ret_low)`.
    label: Vec<Vec<f64>>,
    /// Per environment, one row per step seen: normalised state.
    states: Vec<Vec<f32>>,
    /// Per environment, one row per step seen: return label (unweighted; the network
    /// weights it by ω).
    returns: Vec<Vec<f32>>,
    /// Per environment, one row per step acted: normalised action.
    actions: Vec<Vec<f32>>,
}

impl Modt {
    /// Loads the policy of a run directory (or checkpoint file).
    pub fn load(run: &Path, device: Device) -> Result<Self, BaselineError> {
        let ckpt: Checkpoint<ModtMeta> =
            diffmorl_train::load_run(run, &[ALGO], "MODT(P) ('modt')")?;
        let mut vs = nn::VarStore::new(device);
        let net = build(&ckpt.meta, &vs);
        ckpt.load_into("model", &mut vs)?;
        let norm = ckpt.meta.data.normaliser.clone();
        let reward_scale = norm
            .r_max
            .iter()
            .zip(&norm.ret_low)
            .map(|(h, l)| {
                // A constant objective normalises to 1 whatever it earns (as
                // `Normaliser::normalise_return` does), so its label never moves.
                if (h - l).abs() > 1e-12 {
                    1.0 / (h - l)
                } else {
                    0.0
                }
            })
            .collect();
        Ok(Self {
            _vs: vs,
            net,
            eval_context: ckpt.meta.config.eval_context,
            meta: ckpt.meta,
            norm,
            device,
            reward_scale,
            prefs: Vec::new(),
            label: Vec::new(),
            states: Vec::new(),
            returns: Vec::new(),
            actions: Vec::new(),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &ModtMeta {
        &self.meta
    }

    /// Steps of history the agent conditions on (default: the run's `eval_context`).
    pub fn eval_context(&self) -> usize {
        self.eval_context
    }

    /// Conditions on the last `steps` steps from now on (1 ≤ steps ≤ context_len; PEDA
    /// evaluates with 5).
    pub fn set_eval_context(&mut self, steps: usize) -> Result<(), BaselineError> {
        let k = self.meta.config.context_len;
        if steps == 0 || steps > k {
            return Err(BaselineError::Config(format!(
                "eval context {steps} must be in 1..={k} (the run's context_len)"
            )));
        }
        self.eval_context = steps;
        Ok(())
    }

    /// The return label of environment `i`'s next step (unweighted, normalised scale).
    pub fn return_label(&self, i: usize) -> &[f64] {
        &self.label[i]
    }

    /// Actions for `envs`, all with `len` steps of history (the current one included).
    fn act_group(&mut self, envs: &[usize], len: usize) -> Result<Vec<Vec<f32>>, AgentError> {
        let (o, u, n) = (
            self.meta.data.obs_dim,
            self.meta.data.act_dim,
            self.meta.data.n_objectives,
        );
        let l = len.min(self.eval_context);
        let first = len - l;
        let b = envs.len();
        let mut s = Vec::with_capacity(b * l * o);
        let mut a = Vec::with_capacity(b * l * u);
        let mut r = Vec::with_capacity(b * l * n);
        let mut w = Vec::with_capacity(b * n);
        let mut t = Vec::with_capacity(b * l);
        for &i in envs {
            s.extend_from_slice(&self.states[i][first * o..]);
            a.extend_from_slice(&self.actions[i][first * u..]);
            // The current step's action slot: zero until chosen.
            a.extend(std::iter::repeat_n(0f32, u));
            r.extend_from_slice(&self.returns[i][first * n..]);
            w.extend(self.prefs[i].iter().map(|&v| v as f32));
            t.extend((first..len).map(|k| k as f32));
        }
        let dev = self.device;
        let tensor = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).view(shape).to_device(dev);
        let (bl, ll) = (b as i64, l as i64);
        let pred = tch::no_grad(|| {
            self.net.forward(
                &tensor(&s, &[bl, ll, o as i64]),
                &tensor(&a, &[bl, ll, u as i64]),
                &tensor(&r, &[bl, ll, n as i64]),
                &tensor(&w, &[bl, n as i64]),
                &tensor(&t, &[bl, ll]),
                false,
            )
        });
        let last = pred
            .select(1, ll - 1)
            .to_device(Device::Cpu)
            .contiguous()
            .view(-1);
        let flat = Vec::<f32>::try_from(&last)?;
        Ok(flat.chunks_exact(u).map(|c| c.to_vec()).collect())
    }
}

impl Agent for Modt {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
        let n = self.meta.data.n_objectives;
        if let Some((i, p)) = prefs.iter().enumerate().find(|(_, p)| p.len() != n) {
            return Err(format!(
                "preference {i} has {} entries; the run has {n} objectives",
                p.len()
            )
            .into());
        }
        self.prefs = prefs.to_vec();
        self.label = vec![vec![1.0; n]; prefs.len()];
        self.states = vec![Vec::new(); prefs.len()];
        self.returns = vec![Vec::new(); prefs.len()];
        self.actions = vec![Vec::new(); prefs.len()];
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let (o, u) = (self.meta.data.obs_dim, self.meta.data.act_dim);
        if obs.len() != active.len() * o {
            return Err(format!(
                "{} observation values for {} environments × {o}",
                obs.len(),
                active.len()
            )
            .into());
        }
        if let Some(&i) = active.iter().find(|&&i| i >= self.prefs.len()) {
            return Err(format!(
                "environment {i} is not in the batch of {} (call reset first)",
                self.prefs.len()
            )
            .into());
        }
        let mut row = vec![0f32; o];
        for (k, &i) in active.iter().enumerate() {
            self.norm
                .normalise_obs_into(&obs[k * o..(k + 1) * o], &mut row);
            self.states[i].extend_from_slice(&row);
            let label: Vec<f32> = self.label[i].iter().map(|&v| v as f32).collect();
            self.returns[i].extend_from_slice(&label);
        }
        // Group by history length (one group when all environments started together).
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        for (k, &i) in active.iter().enumerate() {
            let len = self.states[i].len() / o;
            match groups.iter_mut().find(|g| g.0 == len) {
                Some(g) => g.1.push(k),
                None => groups.push((len, vec![k])),
            }
        }
        let mut out = vec![0f64; active.len() * u];
        for (len, members) in groups {
            let envs: Vec<usize> = members.iter().map(|&k| active[k]).collect();
            let chosen = self.act_group(&envs, len)?;
            for (&k, a) in members.iter().zip(chosen) {
                out[k * u..(k + 1) * u].copy_from_slice(&self.norm.denormalise_action(&a));
                self.actions[active[k]].extend_from_slice(&a);
            }
        }
        Ok(out)
    }

    fn observe(&mut self, active: &[usize], rewards: &[f64]) {
        let n = self.meta.data.n_objectives;
        for (k, &i) in active.iter().enumerate() {
            if i >= self.label.len() || rewards.len() < (k + 1) * n {
                continue;
            }
            for j in 0..n {
                self.label[i][j] -= rewards[k * n + j] * self.reward_scale[j];
            }
        }
    }
}

/// Trains MODT(P) in a temporary run directory and returns the policy: for experiments
/// that need a policy but no files.
pub fn train_in_memory(
    cfg: &ModtConfig,
    dataset: &Dataset,
    device: Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Modt, BaselineError> {
    diffmorl_train::in_temporary_run(
        ALGO,
        |run| {
            let mut report = |p: &TrainProgress| progress(p.step, p.loss);
            train(cfg, dataset, "in-memory", run, false, device, &mut report).map(drop)
        },
        |run| Modt::load(run, device),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_core::{PreferenceBounds, PreferenceSampler, SamplerKind};

    fn toy_meta(d: usize, heads: usize, layers: usize) -> ModtMeta {
        let sampler =
            PreferenceSampler::new(SamplerKind::Uniform, PreferenceBounds::simplex(2)).unwrap();
        let policy = diffmorl_envs::behaviour_policy("MO-LQR-2obj", 0.1).unwrap();
        let data = diffmorl_data::collect(
            &diffmorl_data::CollectConfig::new("MO-LQR-2obj", 3, 0, sampler),
            policy.as_ref(),
            None,
            &|_| {},
        )
        .unwrap();
        ModtMeta {
            algo: ALGO.into(),
            config: ModtConfig {
                embed_dim: d,
                n_head: heads,
                n_layer: layers,
                ..ModtConfig::default()
            },
            max_ep_len: 50,
            data: TrainingData::describe(&data, "toy", StateScaling::MinMax).unwrap(),
        }
    }

    /// Reference attention: softmax(q kᵀ/√d_h + causal mask) v, as GPT-2's `_attn`.
    fn manual_attention(q: &Tensor, k: &Tensor, v: &Tensor) -> Tensor {
        let t = q.size()[2];
        let dh = q.size()[3] as f64;
        let w = q.matmul(&k.transpose(-2, -1)) / dh.sqrt();
        let causal = Tensor::ones([t, t], (Kind::Bool, Device::Cpu)).tril(0);
        let w = w.masked_fill(&causal.logical_not(), f64::NEG_INFINITY);
        w.softmax(-1, Kind::Float).matmul(v)
    }

    #[test]
    fn sdpa_matches_plain_causal_attention() {
        tch::manual_seed(3);
        let q = Tensor::randn([2, 4, 9, 8], (Kind::Float, Device::Cpu));
        let k = Tensor::randn([2, 4, 9, 8], (Kind::Float, Device::Cpu));
        let v = Tensor::randn([2, 4, 9, 8], (Kind::Float, Device::Cpu));
        let got = Tensor::scaled_dot_product_attention(
            &q,
            &k,
            &v,
            None::<Tensor>,
            0.0,
            true,
            None::<f64>,
            false,
        );
        let want = manual_attention(&q, &k, &v);
        let err = (got - want).abs().max().double_value(&[]);
        assert!(err < 1e-5, "max |sdpa − manual| = {err}");
    }

    #[test]
    fn tokens_never_see_later_steps_so_end_padding_is_harmless() {
        let meta = toy_meta(16, 2, 2);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = build(&meta, &vs);
        let opts = (Kind::Float, Device::Cpu);
        tch::manual_seed(1);
        let (b, l) = (3, 6);
        let s = Tensor::randn([b, l, 2], opts);
        let a = Tensor::randn([b, l, 2], opts);
        let r = Tensor::randn([b, l, 2], opts);
        let w = Tensor::from_slice2(&[[0.2f32, 0.8], [0.5, 0.5], [1.0, 0.0]]);
        let t = Tensor::arange(l, opts).unsqueeze(0).expand([b, l], false) + 3.0;
        let full = net.forward(&s, &a, &r, &w, &t, false);
        assert_eq!(full.size(), [b, l, 2]);
        // Overwrite steps 4.. with junk: predictions at steps 0..4 must not move.
        let junk = |x: &Tensor| {
            Tensor::cat(
                &[x.narrow(1, 0, 4), Tensor::randn([b, 2, 2], opts) * 100.0],
                1,
            )
        };
        let t2 = Tensor::cat(&[t.narrow(1, 0, 4), t.narrow(1, 4, 2) * 0.0 + 40.0], 1);
        let padded = net.forward(&junk(&s), &junk(&a), &junk(&r), &w, &t2, false);
        let diff = (full.narrow(1, 0, 4) - padded.narrow(1, 0, 4))
            .abs()
            .max()
            .double_value(&[]);
        assert!(
            diff < 1e-5,
            "later tokens leaked into earlier steps: {diff}"
        );
        // A step's own action token is after its state token: it does not matter either.
        let a3 = a.copy();
        let _ = a3.narrow(1, l - 1, 1).fill_(5.0);
        let same = net.forward(&s, &a3, &r, &w, &t, false);
        assert!(
            (same.narrow(1, l - 1, 1) - full.narrow(1, l - 1, 1))
                .abs()
                .max()
                .double_value(&[])
                < 1e-5
        );
        // But earlier actions do, and so do the preference and the return token.
        let a4 = a.copy();
        let _ = a4.narrow(1, 0, 1).fill_(5.0);
        let moved = net.forward(&s, &a4, &r, &w, &t, false);
        assert!((moved - &full).abs().max().double_value(&[]) > 1e-4);
        let w2 = Tensor::from_slice2(&[[0.3f32, 0.7], [0.5, 0.5], [1.0, 0.0]]);
        let moved = net.forward(&s, &a, &r, &w2, &t, false);
        assert!(
            (moved.get(0) - full.get(0)).abs().max().double_value(&[]) > 1e-4
                && (moved.get(1) - full.get(1)).abs().max().double_value(&[]) < 1e-6
        );
        // Fractional timesteps (mixup) round to the nearest row and clamp into range.
        let frac = net.forward(&s, &a, &r, &w, &(&t - 0.3), false);
        assert!((frac - &full).abs().max().double_value(&[]) < 1e-6);
        let beyond = net.forward(&s, &a, &r, &w, &(&t * 0.0 + 1e4), false);
        let last = net.forward(&s, &a, &r, &w, &(&t * 0.0 + 49.0), false);
        assert!((beyond - last).abs().max().double_value(&[]) < 1e-6);
    }

    #[test]
    fn tensor_names_are_stable() {
        let meta = toy_meta(8, 1, 2);
        let vs = nn::VarStore::new(Device::Cpu);
        let _net = build(&meta, &vs);
        let vars = vs.variables();
        for name in [
            "embed_timestep.weight",
            "embed_return.weight",
            "embed_state.bias",
            "embed_action.weight",
            "embed_ln.weight",
            "blocks.0.ln_1.weight",
            "blocks.1.attn.qkv.weight",
            "blocks.1.attn.proj.bias",
            "blocks.0.ln_2.bias",
            "blocks.0.mlp.fc.weight",
            "blocks.1.mlp.proj.weight",
            "ln_f.weight",
            "predict_action.weight",
        ] {
            assert!(vars.contains_key(name), "missing {name}: {:?}", vars.keys());
        }
        assert_eq!(vars["embed_timestep.weight"].size(), [50, 8]);
        assert_eq!(vars["embed_return.weight"].size(), [8, 4], "[ω ⊙ g, ω]");
        assert_eq!(vars["blocks.1.attn.qkv.weight"].size(), [24, 8]);
        assert_eq!(vars["blocks.0.mlp.fc.weight"].size(), [32, 8]);
    }

    #[test]
    fn warm_up_and_gradient_clipping_follow_pedas_formulas() {
        let cfg = ModtConfig {
            learning_rate: 1e-4,
            warmup_steps: 10_000,
            ..ModtConfig::default()
        };
        assert!((cfg.learning_rate_at(0) - 1e-8).abs() < 1e-15);
        assert!((cfg.learning_rate_at(4_999) - 5e-5).abs() < 1e-12);
        assert_eq!(cfg.learning_rate_at(9_999), 1e-4);
        assert_eq!(cfg.learning_rate_at(50_000), 1e-4);
        // Gradients (3, 4) and (12): global norm 13 → scaled to 0.25.
        let x = Tensor::from_slice(&[0.0f32, 0.0]).set_requires_grad(true);
        let y = Tensor::from_slice(&[0.0f32]).set_requires_grad(true);
        let loss = (&x * Tensor::from_slice(&[3.0f32, 4.0])).sum(Kind::Float)
            + (&y * 12.0).sum(Kind::Float);
        loss.backward();
        let norm = clip_grad_norm(&[x.shallow_clone(), y.shallow_clone()], 0.25);
        assert!((norm - 13.0).abs() < 1e-5);
        let gx = Vec::<f32>::try_from(&x.grad()).unwrap();
        let gy = y.grad().double_value(&[0]);
        let k = 0.25 / (13.0 + 1e-6);
        assert!((gx[0] as f64 - 3.0 * k).abs() < 1e-6 && (gy - 12.0 * k).abs() < 1e-6);
        // Below the bound nothing changes.
        let z = Tensor::from_slice(&[0.0f32]).set_requires_grad(true);
        (&z * 0.1).sum(Kind::Float).backward();
        clip_grad_norm(&[z.shallow_clone()], 0.25);
        assert!((z.grad().double_value(&[0]) - 0.1).abs() < 1e-7);
    }

    #[test]
    fn config_validation_names_the_problem() {
        let ok = ModtConfig::default();
        assert!(ok.validate().is_ok());
        assert!(ModtConfig::preset("paper").unwrap().validate().is_ok());
        assert!(ModtConfig::preset("gpu").is_err());
        for (bad, word) in [
            (
                ModtConfig {
                    n_head: 3,
                    ..ok.clone()
                },
                "divisible",
            ),
            (
                ModtConfig {
                    eval_context: 21,
                    ..ok.clone()
                },
                "eval_context",
            ),
            (
                ModtConfig {
                    warmup_steps: 0,
                    ..ok.clone()
                },
                "warmup_steps",
            ),
            (
                ModtConfig {
                    grad_clip: -1.0,
                    ..ok.clone()
                },
                "grad_clip",
            ),
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
        let o = ok
            .with_overrides(&["embed_dim=32".into(), "eval_context=5".into()])
            .unwrap();
        assert_eq!((o.embed_dim, o.eval_context), (32, 5));
        assert!(ok.with_overrides(&["n_head=7".into()]).is_err());
    }
}
