//! **MODULI** (Yuan et al., ICML 2025; `pickxiguapi/MODULI`, `dev/mo_pipelines/mo_dd.py`
//! and `mo_dd_invdyn.py`, on a vendored CleanDiffuser): a diffusion planner over
//! **states only**, conditioned on the preference and a normalised value, with a
//! separate inverse-dynamics model for the actions, and optionally MODULI's sliding
//! guidance for preferences the data lack (`--algo moduli`).
//!
//! # Method
//! 1. **Labels** ([`value`]): every fragment of H states carries MODULI's normalised
//!    value v ∈ [0, 1]ⁿ: average future reward per step, min-max normalised against the
//!    trajectories of nearby preferences at the same step, discounted (0.997) over the
//!    fragment. So v = 1 means "as good as the best neighbours", whatever the preference.
//! 2. **Planner** ([`dit`]): CleanDiffuser's DiT1d over normalised state fragments
//!    `[B, H, obs_dim]` (our [`GaussianDiffusion`] with `act_dim` = 0), conditioned by
//!    adding MLP([ω, v]) to the diffusion-step embedding. As in MODULI it predicts the
//!    clean fragment x₀ (`predict_noise=False`) with the loss ‖x̂₀ − x₀‖², and the shared
//!    DDIM sampler reads it so ([`Prediction::Sample`]).
//!    Row 0 is inpainted with the current state (excluded from the loss); row 1, the
//!    next state, has loss weight 10.
//!    Classifier-free training replaces the whole condition embedding by zeros with
//!    probability 0.25 (`return_mask` = 0; unlike DiffMORL, whose null condition keeps
//!    ω, MODULI's drops ω too). The value travels in `Condition::weighted_return`.
//! 3. **Inverse dynamics** (`MlpInvDynamic`): a_t = tanh(MLP([s_t, s_{t+1}])), trained by
//!    the same `train` call on the same batches (rows 0 and 1 of each fragment, pairs
//!    whose row 1 is padding left out), with its own Adam.
//! 4. **Acting**: at every environment step all active environments are planned in one
//!    batched DDIM call (10 steps, guidance 1.5, temperature 0.5) conditioned on
//!    [ω, v = 1 per objective] (`cond_val` = 1); the action is invdyn(s_0, ŝ_1).
//! 5. **Slider** ([`slider`], optional, `slider.steps` > 0): after the base, a second
//!    DiT is trained with the base frozen (its EMA weights) to predict the finite
//!    difference of the base's prediction along a preference direction; at planning, a
//!    preference farther than 0.01·√2 from every training preference is planned from the
//!    nearest one plus Δ times that derivative. `slider.steps = 0` is plain MODULI.
//!
//! Training runs `train_steps` steps of planner + inverse dynamics, then `slider.steps`
//! slider steps. The logged loss is planner + inverse-dynamics loss, then the slider's.
//!
//! # Defaults and their sources
//! `paper` preset = MODULI's `mo_dd.py` argparse: DiT emb_dim 128, d_model 384, 6 heads,
//! depth 4, positional time embedding; condition MLP 2·n_obj → 128 → 128 (SiLU), label
//! dropout 0.25; horizon 32 for Hopper/Walker2d and 4 otherwise (`horizon = None`);
//! batch 64; 200 000 steps; AdamW lr 2·10⁻⁴, weight decay 10⁻⁵ and EMA 0.995 every step
//! (vendored `cleandiffuser/diffusion/basic.py`); next-state loss weight 10; DDIM with 10
//! steps, `w_cfg` 1.5, temperature 0.5, `cond_val` 1; value discount 0.997, terminal
//! penalty 100, neighbourhood ε 10⁻³ (3·10⁻³ for 3 objectives; `mo_dd_3obj.py`); inverse
//! dynamics hidden 1024, Adam lr 5·10⁻⁴ (`MlpInvDynamic(obs, act, 1024, lr=5e-4)`);
//! slider: a DiT of the base's size as MODULI's `controlnet` (its README describes it as
//! LoRA), b_s ≤ 0.1, condition dropped with probability 0.5, threshold 0.01·√2,
//! controlnet guidance 1.5 (`mo_dd_controlnet_shattered.py`). States are Gaussian
//! normalised as MODULI's `GaussianNormalizer` (so x̂₀ is not clipped), actions min-max.
//!
//! The `cpu` preset (the default) keeps every method choice but shrinks the networks
//! (DiT emb 64, d_model 64, 4 heads, depth 2; condition hidden 64; inverse dynamics 256;
//! slider d_model 64, depth 1), fixes H = 4 and trains 3 000 steps.
//!
//! # Deviations
//! * Our discrete cosine schedule (K = 20 training steps, DDIM over 10 of them, η = 0)
//!   instead of MODULI's continuous linear VP-SDE (the network still predicts x₀; an
//!   ε-prediction without clipping, which Gaussian-normalised states rule out, blew up
//!   at the noisiest DDIM step on MO-LQR).
//! * The inverse dynamics trains jointly with the planner for `train_steps` steps on the
//!   planner's batch (MODULI: a separate script, 500 000 steps on its own batches).
//! * Fragments run past trajectory ends (padded, masked out of every loss) where MODULI
//!   cuts only complete windows; states are normalised over real steps only (MODULI's
//!   normaliser also counts its zero padding); starts are uniform over all steps.
//! * The neighbourhood ε widens for datasets smaller than D4MORL's 50 000 trajectories
//!   (see [`value`]), so that tiny datasets do not get all-zero labels.
//! * Slider: see [`slider`] (per-sample condition dropout, a direction input for more
//!   than two objectives).
//!
//! A run directory holds `config.json`, `train_log.csv` and `checkpoint.safetensors`:
//! one store with `planner.condition.mlp.{0,2}.*`, `planner.diffusion.*` (the DiT1d names
//! of [`dit`]), `invdyn.mlp.{0,2,4}.*` and, with a slider, `slider.diffusion.*` and
//! `slider.dir_proj.weight`; EMA weights under `ema.` (used for the planner and the
//! slider), live weights under `model.` (used for the inverse dynamics), Adam moments
//! under `adam_m.`/`adam_v.`. `--resume` continues bit-for-bit: step s draws its batch
//! and mixup from `(seed, s)` and its diffusion noise from a [`NoiseRng`] seeded with
//! `(seed, s)`; nothing else is random.

pub mod dit;
pub mod slider;
pub mod value;

use std::path::Path;

use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{
    Batch, FragmentConfig, FragmentSampler, Normaliser, ReturnLabel, StateScaling,
};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_diffusion::{
    DiffusionConfig, Ema, EmaConfig, GaussianDiffusion, NoiseRng, Prediction, SampleOptions,
    Sampler,
};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::optim::Adam;
use diffmorl_nets::{Condition, Denoiser};
use diffmorl_train::checkpoint::{self, Checkpoint, CheckpointError, TrainOutcome, TrainProgress};
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::BaselineError;
use diffmorl_core::config::RunConfig;
use diffmorl_train::{AdamRef, Schedule, TrainStep, Weights};
use dit::{planner_net, DitConfig, InvDynamics, PlannerNet};
use slider::{SlideTarget, SliderNet, SlidingDenoiser};

/// The `--algo` name and the checkpoint's `algo`.
pub const ALGO: &str = "moduli";

/// Sliding guidance ("slider") settings; `steps = 0` (the default) trains none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SliderConfig {
    /// Slider training steps after the base (0: plain MODULI).
    pub steps: usize,
    /// Width of the slider's DiT (its embedding width is the base's `emb_dim`).
    pub d_model: usize,
    /// Attention heads of the slider.
    pub n_heads: usize,
    /// Transformer blocks of the slider.
    pub depth: usize,
    /// AdamW learning rate (weight decay as the base's).
    pub learning_rate: f64,
    /// Upper bound of the finite-difference step b_s (MODULI: 0.1).
    pub max_bias: f64,
    /// Probability that a training sample's condition is dropped (MODULI: 0.5).
    pub cond_drop_prob: f64,
    /// Distance to the nearest training preference above which planning slides
    /// (MODULI: 0.01·√2).
    pub threshold: f64,
}

impl Default for SliderConfig {
    fn default() -> Self {
        Self {
            steps: 0,
            d_model: 64,
            n_heads: 4,
            depth: 1,
            learning_rate: 2e-4,
            max_bias: 0.1,
            cond_drop_prob: 0.5,
            threshold: 0.01 * std::f64::consts::SQRT_2,
        }
    }
}

/// Hyper-parameters of MODULI (see the module docs for the defaults' sources). Default =
/// the `cpu` preset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModuliConfig {
    /// Fragment length H (≥ 2); `None`: MODULI's rule, 32 for Hopper/Walker2d, else 4.
    pub horizon: Option<usize>,
    /// DiT embedding width of the diffusion step and the condition (even).
    pub emb_dim: usize,
    /// DiT width (even, a multiple of `n_heads`).
    pub d_model: usize,
    /// Attention heads.
    pub n_heads: usize,
    /// Transformer blocks.
    pub depth: usize,
    /// Hidden width of the condition MLP.
    pub cond_hidden: usize,
    /// Diffusion training steps K of the discrete cosine schedule.
    pub diffusion_steps: usize,
    /// Loss weight of row 1 (the next state).
    pub next_state_weight: f64,
    /// Classifier-free dropout probability of the whole condition.
    pub cond_drop_prob: f64,
    /// Batch size before augmentation.
    pub batch_size: usize,
    /// Steps of planner + inverse-dynamics training.
    pub train_steps: usize,
    /// AdamW learning rate of the planner.
    pub learning_rate: f64,
    /// AdamW weight decay of the planner (and slider).
    pub weight_decay: f64,
    /// EMA decay of the planner (and slider) weights, updated every step.
    pub ema_decay: f64,
    /// Hidden width of the inverse dynamics (two layers).
    pub invdyn_hidden: usize,
    /// Adam learning rate of the inverse dynamics.
    pub invdyn_learning_rate: f64,
    /// Discount of the segment value.
    pub value_discount: f64,
    /// Subtracted from the last reward of truly terminating trajectories.
    pub terminal_penalty: f64,
    /// Neighbourhood radius of the value normalisation; `None`: MODULI's, widened for
    /// small datasets ([`value::default_eps`]).
    pub neighbourhood_eps: Option<f64>,
    /// DDIM steps when planning.
    pub sample_steps: usize,
    /// Classifier-free guidance scale w.
    pub guidance: f64,
    /// Scale of the initial noise when planning.
    pub temperature: f64,
    /// Value condition per objective when planning (MODULI's `cond_val`).
    pub target_value: f64,
    /// Sliding guidance.
    pub slider: SliderConfig,
    /// Augmentation of training batches (mixup mixes ω, states, actions and values).
    pub augmentation: Augmentation,
    /// State normalisation (x̂₀ is clipped to [−1, 1] only with `min_max`).
    pub state_scaling: StateScaling,
    /// Checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Report the mean loss every this many steps.
    pub log_every: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for ModuliConfig {
    fn default() -> Self {
        Self {
            horizon: Some(4),
            emb_dim: 64,
            d_model: 64,
            n_heads: 4,
            depth: 2,
            cond_hidden: 64,
            diffusion_steps: 20,
            next_state_weight: 10.0,
            cond_drop_prob: 0.25,
            batch_size: 64,
            train_steps: 3_000,
            learning_rate: 2e-4,
            weight_decay: 1e-5,
            ema_decay: 0.995,
            invdyn_hidden: 256,
            invdyn_learning_rate: 5e-4,
            value_discount: 0.997,
            terminal_penalty: 100.0,
            neighbourhood_eps: None,
            sample_steps: 10,
            guidance: 1.5,
            temperature: 0.5,
            target_value: 1.0,
            slider: SliderConfig::default(),
            augmentation: Augmentation::None,
            state_scaling: StateScaling::Gaussian,
            checkpoint_every: 1_000,
            log_every: 100,
            seed: 0,
        }
    }
}

impl ModuliConfig {
    fn resolved_horizon(&self, env_id: &str) -> usize {
        self.horizon.unwrap_or(
            if env_id.contains("Hopper") || env_id.contains("Walker2d") {
                32
            } else {
                4
            },
        )
    }
}

impl RunConfig for ModuliConfig {
    type Error = BaselineError;

    /// `cpu` (the defaults) or `paper` (MODULI's sizes and 200 000 steps).
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self {
                horizon: None,
                emb_dim: 128,
                d_model: 384,
                n_heads: 6,
                depth: 4,
                cond_hidden: 128,
                invdyn_hidden: 1024,
                train_steps: 200_000,
                checkpoint_every: 10_000,
                slider: SliderConfig {
                    d_model: 384,
                    n_heads: 6,
                    depth: 4,
                    ..SliderConfig::default()
                },
                ..Self::default()
            }),
            _ => None,
        }
    }

    /// Checks ranges that serde cannot.
    // `usize::is_multiple_of` needs Rust 1.87; the workspace declares 1.85.
    #[allow(clippy::manual_is_multiple_of)]
    fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::Config(m));
        if self.horizon.is_some_and(|h| h < 2) {
            return bad(format!(
                "horizon = {:?}: the inverse dynamics needs at least 2 rows (s_t, s_t+1)",
                self.horizon
            ));
        }
        if self.emb_dim < 2 || self.emb_dim % 2 != 0 {
            return bad(format!("emb_dim = {} must be even and ≥ 2", self.emb_dim));
        }
        for (name, d, h) in [
            ("", self.d_model, self.n_heads),
            ("slider.", self.slider.d_model, self.slider.n_heads),
        ] {
            if d < 2 || d % 2 != 0 || h == 0 || d % h != 0 {
                return bad(format!(
                    "{name}d_model = {d} must be even and a multiple of {name}n_heads = {h}"
                ));
            }
        }
        if self.depth == 0 || self.cond_hidden == 0 || self.invdyn_hidden == 0 {
            return bad("depth, cond_hidden and invdyn_hidden must be at least 1".into());
        }
        if self.slider.steps > 0 && self.slider.depth == 0 {
            return bad("slider.depth must be at least 1".into());
        }
        if self.sample_steps == 0 || self.sample_steps > self.diffusion_steps {
            return bad(format!(
                "sample_steps = {} must lie in 1..=diffusion_steps ({})",
                self.sample_steps, self.diffusion_steps
            ));
        }
        let positive = [
            ("learning_rate", self.learning_rate),
            ("invdyn_learning_rate", self.invdyn_learning_rate),
            ("slider.learning_rate", self.slider.learning_rate),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return bad(format!("{name} = {v} must be > 0"));
            }
        }
        let non_negative = [
            ("weight_decay", self.weight_decay),
            ("next_state_weight", self.next_state_weight),
            ("terminal_penalty", self.terminal_penalty),
            ("temperature", self.temperature),
            ("slider.max_bias", self.slider.max_bias),
            ("slider.threshold", self.slider.threshold),
        ];
        for (name, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(format!("{name} = {v} must be ≥ 0"));
            }
        }
        let unit = [
            ("cond_drop_prob", self.cond_drop_prob),
            ("ema_decay", self.ema_decay),
            ("value_discount", self.value_discount),
            ("slider.cond_drop_prob", self.slider.cond_drop_prob),
        ];
        for (name, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{name} = {v} must lie in [0, 1]"));
            }
        }
        if let Some(e) = self.neighbourhood_eps {
            if !(e >= 0.0 && e.is_finite()) {
                return bad(format!("neighbourhood_eps = {e} must be ≥ 0"));
            }
        }
        if !self.guidance.is_finite() || !self.target_value.is_finite() {
            return bad("guidance and target_value must be finite".into());
        }
        if self.batch_size == 0 || self.checkpoint_every == 0 || self.log_every == 0 {
            return bad("batch_size, checkpoint_every and log_every must be at least 1".into());
        }
        if self.diffusion_steps >= 1 << 31 {
            return bad(format!(
                "diffusion_steps = {} is too large",
                self.diffusion_steps
            ));
        }
        Ok(())
    }
}

/// What a MODULI checkpoint records besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModuliMeta {
    /// `moduli`.
    pub algo: String,
    /// The exact configuration of the run.
    pub config: ModuliConfig,
    /// The fragment length H used (the configuration's, or MODULI's rule for the task).
    pub horizon: usize,
    /// The neighbourhood radius of the value labels.
    pub neighbourhood_eps: f64,
    /// Distinct training preferences (f32), for the slider's nearest-preference lookup;
    /// empty without a slider.
    #[serde(default)]
    pub preference_support: Vec<Vec<f32>>,
    /// The training data.
    pub data: TrainingData,
}

impl diffmorl_train::RunMeta for ModuliMeta {
    type Config = ModuliConfig;
    fn algo(&self) -> &str {
        &self.algo
    }
    fn config(&self) -> &ModuliConfig {
        &self.config
    }
    fn set_config(&mut self, config: ModuliConfig) {
        self.config = config;
    }
    fn data(&self) -> &TrainingData {
        &self.data
    }
    /// `train_steps`, and a run with a slider may lengthen or shorten its slider phase.
    fn resumable(saved: &ModuliConfig, requested: &ModuliConfig) -> ModuliConfig {
        let mut same = saved.clone();
        same.train_steps = requested.train_steps;
        if same.slider.steps > 0 && requested.slider.steps > 0 {
            same.slider.steps = requested.slider.steps;
        }
        same
    }
    /// The slider trains after the base phase, so once it has started (or the base phase
    /// has passed the new `train_steps`) the base phase can no longer change length.
    fn check_resume(
        previous: &Checkpoint<Self>,
        requested: &ModuliConfig,
    ) -> Result<(), CheckpointError> {
        let saved = &previous.meta.config;
        let base_done = previous.step.min(saved.train_steps);
        if requested.slider.steps > 0
            && requested.train_steps != saved.train_steps
            && (previous.step > saved.train_steps || requested.train_steps < base_done)
        {
            return Err(CheckpointError(format!(
                "--resume: {} has trained {base_done} base steps and its slider \
                 follows them; train_steps can no longer change to {}",
                previous.path.display(),
                requested.train_steps
            )));
        }
        Ok(())
    }
}

/// The networks of a run, all in one `VarStore` under `planner`, `invdyn`, `slider`.
struct Nets {
    planner: PlannerNet,
    invdyn: InvDynamics,
    slider: Option<SliderNet>,
}

fn build(meta: &ModuliMeta, vs: &VarStore) -> Nets {
    let cfg = &meta.config;
    let (o, u, n) = (
        meta.data.obs_dim as i64,
        meta.data.act_dim as i64,
        meta.data.n_objectives as i64,
    );
    let base = DitConfig {
        x_dim: o,
        emb_dim: cfg.emb_dim as i64,
        d_model: cfg.d_model as i64,
        n_heads: cfg.n_heads as i64,
        depth: cfg.depth as i64,
    };
    diffmorl_nets::with_seeded_init(splitmix64(cfg.seed), || {
        let root = vs.root();
        Nets {
            planner: planner_net(&(&root / "planner"), base, n, cfg.cond_hidden as i64),
            invdyn: InvDynamics::new(&(&root / "invdyn"), o, u, cfg.invdyn_hidden as i64),
            slider: (cfg.slider.steps > 0).then(|| {
                let dit = DitConfig {
                    d_model: cfg.slider.d_model as i64,
                    n_heads: cfg.slider.n_heads as i64,
                    depth: cfg.slider.depth as i64,
                    ..base
                };
                SliderNet::new(&(&root / "slider"), dit, n)
            }),
        }
    })
}

fn diffusion_of(meta: &ModuliMeta, device: Device) -> Result<GaussianDiffusion, BaselineError> {
    let mut dcfg = DiffusionConfig::new(meta.data.obs_dim as i64, 0);
    dcfg.n_steps = meta.config.diffusion_steps;
    dcfg.cond_drop_prob = meta.config.cond_drop_prob;
    dcfg.prediction = Prediction::Sample;
    GaussianDiffusion::new(dcfg, device)
        .map_err(|e| BaselineError::Config(format!("diffusion: {e}")))
}

/// Per-row loss weights `[B, H]`: 0 on the inpainted row 0, `next` on row 1, 1 after,
/// times the padding mask.
fn row_weights(mask: &Tensor, next: f64) -> Tensor {
    let h = mask.size()[1];
    let w = Tensor::ones([h], (Kind::Float, mask.device()));
    let _ = w.get(0).fill_(0.0);
    if h > 1 {
        let _ = w.get(1).fill_(next);
    }
    mask * w.unsqueeze(0)
}

/// Σ w·(pred − target)² / (C · real rows): the diffusion crate's normaliser, so the
/// next-state weight scales row 1's share linearly and padding does not dilute the loss.
fn weighted_mse(pred: &Tensor, target: &Tensor, weights: &Tensor, mask: &Tensor) -> Tensor {
    let c = pred.size()[2] as f64;
    ((pred - target).square() * weights.unsqueeze(-1)).sum(Kind::Float)
        / (mask.sum(Kind::Float) * c).clamp_min(1.0)
}

/// The x₀-loss of the planner on state fragments `x0` (`[B, H, obs_dim]`).
fn planner_loss(
    net: &PlannerNet,
    diffusion: &GaussianDiffusion,
    x0: &Tensor,
    cond: &Condition,
    weights: &Tensor,
    mask: &Tensor,
    noise: &mut NoiseRng,
) -> Tensor {
    let size = x0.size();
    let t = noise.randint(diffusion.n_steps() as i64, &[size[0]]);
    let eps = noise.normal(&size);
    let mut xt = diffusion.q_sample(x0, &t, &eps);
    diffusion.inpaint().apply(&mut xt, &x0.select(1, 0));
    // MODULI's loss: x̂₀ against the clean fragment.
    let pred = net.denoise(&xt, &t, cond, false);
    weighted_mse(&pred, x0, weights, mask)
}

/// Fragments labelled by MODULI's segment value.
struct LabelledSampler {
    sampler: FragmentSampler,
    values: Vec<f32>,
    n_steps: usize,
    n: usize,
}

impl LabelledSampler {
    /// Fragments of `horizon` rows of `dataset` normalised by `norm`, labelled with
    /// neighbourhood radius `eps`.
    fn new(
        dataset: &Dataset,
        norm: &Normaliser,
        horizon: usize,
        cfg: &ModuliConfig,
        eps: f64,
    ) -> Result<Self, BaselineError> {
        let scores = value::normalised_scores(dataset, cfg.terminal_penalty, eps);
        Ok(Self {
            sampler: FragmentSampler::new(
                dataset,
                norm,
                FragmentConfig::new(horizon, ReturnLabel::Trajectory),
            )?,
            values: value::segment_values(dataset, &scores, horizon, cfg.value_discount),
            n_steps: dataset.n_steps(),
            n: dataset.meta().n_objectives,
        })
    }

    /// The augmented batch of training step `step`: fragments from
    /// `SeedStream(seed, "moduli-batch").seed(step)`, mixup from `.rng(step)`.
    fn draw(&self, cfg: &ModuliConfig, step: usize) -> Batch {
        let stream = SeedStream::new(cfg.seed, "moduli-batch");
        let mut rng = stream.rng(step as u64);
        let batch = self.sample(cfg.batch_size, stream.seed(step as u64));
        cfg.augmentation.apply(batch, step, &mut rng)
    }

    /// `size` fragments with starts uniform over all steps, drawn from `key` (SplitMix
    /// of (key, i); the crate has no `rand` of its own and needs none).
    fn sample(&self, size: usize, key: u64) -> Batch {
        let mut b = self.sampler.empty_batch();
        for i in 0..size {
            let start = (splitmix64(key ^ splitmix64(i as u64)) % self.n_steps as u64) as usize;
            self.sampler.push_fragment(start, &mut b);
            let n = self.n;
            let r = b.ret.len() - n;
            b.ret[r..].copy_from_slice(&self.values[start * n..(start + 1) * n]);
        }
        b
    }
}

/// Tensors of a batch: (states `[B, H, o]`, actions `[B, H, u]`, mask `[B, H]`, condition
/// with the value in `weighted_return` and mask 1).
fn batch_tensors(b: &Batch, device: Device) -> (Tensor, Tensor, Tensor, Condition) {
    let (rows, h, o, u, n) = (
        b.size as i64,
        b.horizon as i64,
        b.obs_dim as i64,
        b.act_dim as i64,
        b.n_objectives as i64,
    );
    let x = Tensor::from_slice(&b.x)
        .view([rows, h, o + u])
        .to_device(device);
    let mask = Tensor::from_slice(&b.mask)
        .view([rows, h])
        .to_device(device);
    let cond = Condition {
        preference: Tensor::from_slice(&b.preference)
            .view([rows, n])
            .to_device(device),
        weighted_return: Tensor::from_slice(&b.ret).view([rows, n]).to_device(device),
        return_mask: Tensor::ones([rows], (Kind::Float, device)),
    };
    (
        x.narrow(2, 0, o).contiguous(),
        x.narrow(2, o, u).contiguous(),
        mask,
        cond,
    )
}

fn params_of(vs: &VarStore, prefix: &str) -> Vec<(String, Tensor)> {
    let mut p: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .filter(|(n, t)| n.starts_with(prefix) && t.requires_grad())
        .collect();
    p.sort_by(|a, b| a.0.cmp(&b.0));
    p
}

/// One Adam holding every network's moments (shallow copies), for the checkpoint.
fn combined_adam(vs: &VarStore, parts: &[&Adam], t: i64) -> Adam {
    let vars = vs.variables();
    let names: Vec<String> = parts.iter().flat_map(|a| a.names().to_vec()).collect();
    let params = names
        .iter()
        .map(|n| (n.clone(), vars[n].shallow_clone()))
        .collect();
    let mut all = Adam::new(params, 1.0);
    all.m = parts
        .iter()
        .flat_map(|a| a.m.iter().map(Tensor::shallow_clone))
        .collect();
    all.v = parts
        .iter()
        .flat_map(|a| a.v.iter().map(Tensor::shallow_clone))
        .collect();
    all.t = t;
    all
}

/// Copies every variable of `vs` from the checkpoint: the inverse dynamics from
/// `invdyn_prefix`, the rest from `prefix` (`ema` or `model`).
fn load_store(
    ckpt: &Checkpoint<ModuliMeta>,
    vs: &mut VarStore,
    prefix: &str,
    invdyn_prefix: &str,
) -> Result<(), BaselineError> {
    let _g = tch::no_grad_guard();
    let device = vs.device();
    for (name, mut var) in vs.variables() {
        let from = if name.starts_with("invdyn.") {
            invdyn_prefix
        } else {
            prefix
        };
        let t = ckpt.tensor(from, &name, device)?;
        if t.size() != var.size() {
            return Err(BaselineError::Config(format!(
                "{}: '{from}.{name}' has shape {:?}, the network expects {:?}",
                ckpt.path.display(),
                t.size(),
                var.size()
            )));
        }
        var.copy_(&t);
    }
    Ok(())
}

/// Distinct preferences of the dataset, as f32.
fn preference_support(dataset: &Dataset) -> Vec<Vec<f32>> {
    let n = dataset.meta().n_objectives;
    let mut rows: Vec<Vec<f32>> = dataset
        .preferences()
        .chunks_exact(n)
        .map(|p| p.iter().map(|&v| v as f32).collect())
        .collect();
    rows.sort_by(|a, b| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    rows.dedup();
    rows
}

/// The training batch (after augmentation) that [`train`] draws at step `step` for
/// `cfg` on `dataset`, with MODULI's value labels in `ret`: for tests and diagnostics.
pub fn training_batch(
    cfg: &ModuliConfig,
    dataset: &Dataset,
    step: usize,
) -> Result<Batch, BaselineError> {
    cfg.validate()?;
    let data = TrainingData::describe(dataset, "batch", cfg.state_scaling)?;
    let eps = cfg
        .neighbourhood_eps
        .unwrap_or_else(|| value::default_eps(data.n_objectives, dataset.len()));
    let horizon = cfg.resolved_horizon(&data.env_id);
    Ok(LabelledSampler::new(dataset, &data.normaliser, horizon, cfg, eps)?.draw(cfg, step))
}

/// Trains MODULI on `dataset` into `run_dir` (see the module docs for the directory and
/// resuming; `dataset_name` is recorded for provenance).
pub fn train(
    cfg: &ModuliConfig,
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
        || -> Result<ModuliMeta, BaselineError> {
            let data = TrainingData::describe(dataset, dataset_name, cfg.state_scaling)?;
            if data.obs_dim == 0 || data.act_dim == 0 {
                return Err(BaselineError::Config(format!(
                    "{dataset_name}: MODULI needs states and actions (obs_dim {}, act_dim {})",
                    data.obs_dim, data.act_dim
                )));
            }
            Ok(ModuliMeta {
                algo: ALGO.into(),
                config: cfg.clone(),
                horizon: cfg.resolved_horizon(&data.env_id),
                neighbourhood_eps: cfg
                    .neighbourhood_eps
                    .unwrap_or_else(|| value::default_eps(data.n_objectives, dataset.len())),
                preference_support: if cfg.slider.steps > 0 {
                    preference_support(dataset)
                } else {
                    Vec::new()
                },
                data,
            })
        },
    )?;
    let labelled = LabelledSampler::new(
        dataset,
        &meta.data.normaliser,
        meta.horizon,
        cfg,
        meta.neighbourhood_eps,
    )?;
    let diffusion = diffusion_of(&meta, device)?;
    let mut vs = VarStore::new(device);
    let nets = build(&meta, &vs);
    let mut adam_p = Adam::new(params_of(&vs, "planner."), cfg.learning_rate);
    adam_p.weight_decay = cfg.weight_decay;
    let mut adam_i = Adam::new(params_of(&vs, "invdyn."), cfg.invdyn_learning_rate);
    let mut adam_s = Adam::new(params_of(&vs, "slider."), cfg.slider.learning_rate);
    adam_s.weight_decay = cfg.weight_decay;
    let ema_cfg = EmaConfig {
        decay: cfg.ema_decay,
        start_step: 0,
        update_every: 1,
    };
    let (ema, start, history) = match &previous {
        Some(p) => {
            // The average first (it seeds the EMA), then the live weights.
            load_store(p, &mut vs, "ema", "ema")?;
            let ema = Ema::new(&vs, ema_cfg).map_err(ema_error)?;
            load_store(p, &mut vs, "model", "model")?;
            for adam in [&mut adam_p, &mut adam_i, &mut adam_s] {
                checkpoint::restore_adam(p, adam, device)?;
            }
            // The update counts follow from the phase: planner and inverse dynamics
            // step in the base phase, the slider after it.
            let base_done = p.step.min(p.meta.config.train_steps) as i64;
            adam_p.t = base_done;
            adam_i.t = base_done;
            adam_s.t = p.step as i64 - base_done;
            (ema, p.step, checkpoint::read_log(run_dir, p.step))
        }
        None => (Ema::new(&vs, ema_cfg).map_err(ema_error)?, 0, Vec::new()),
    };
    let u = meta.data.act_dim;
    let region = &meta.data.region;
    let bounds = (
        Tensor::from_slice(&region.pref_min)
            .to_kind(Kind::Float)
            .to_device(device),
        Tensor::from_slice(&region.pref_max)
            .to_kind(Kind::Float)
            .to_device(device),
    );
    let total = cfg.train_steps + meta.config.slider.steps;
    let mut learner = ModuliStep {
        cfg,
        labelled,
        diffusion,
        nets,
        vs,
        adam_p,
        adam_i,
        adam_s,
        ema,
        bounds,
        u,
        device,
    };
    let schedule = Schedule {
        start,
        history,
        ..Schedule::new(total, cfg.log_every, cfg.checkpoint_every)
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// An EMA failure as MODULI's error.
fn ema_error(e: diffmorl_diffusion::DiffusionError) -> BaselineError {
    BaselineError::Config(format!("EMA: {e}"))
}

/// MODULI's optimisation step: planner and inverse dynamics for `train_steps`, then the
/// slider against the frozen (EMA) planner; the EMA follows every step.
struct ModuliStep<'a> {
    cfg: &'a ModuliConfig,
    labelled: LabelledSampler,
    diffusion: GaussianDiffusion,
    nets: Nets,
    vs: VarStore,
    adam_p: Adam,
    adam_i: Adam,
    adam_s: Adam,
    ema: Ema,
    bounds: (Tensor, Tensor),
    u: usize,
    device: Device,
}

impl TrainStep for ModuliStep<'_> {
    type Error = BaselineError;

    fn step(&mut self, step: usize) -> Result<f64, BaselineError> {
        let (cfg, u) = (self.cfg, self.u);
        let batch = self.labelled.draw(cfg, step);
        let (states, actions, mask, cond) = batch_tensors(&batch, self.device);
        let mut noise = NoiseRng::new(splitmix64(cfg.seed ^ splitmix64(step as u64)), self.device);
        let weights = row_weights(&mask, cfg.next_state_weight);
        let loss = if step < cfg.train_steps {
            let cond = self.diffusion.drop_return_condition(&cond, &mut noise);
            let lp = planner_loss(
                &self.nets.planner,
                &self.diffusion,
                &states,
                &cond,
                &weights,
                &mask,
                &mut noise,
            );
            // Pairs (s_0, s_1) → a_0 whose row 1 is real.
            let m1 = mask.select(1, 1);
            let pred = self
                .nets
                .invdyn
                .forward(&states.select(1, 0), &states.select(1, 1));
            let li =
                ((pred - actions.select(1, 0))
                    .square()
                    .sum_dim_intlist(1, false, Kind::Float)
                    * &m1)
                    .sum(Kind::Float)
                    / (m1.sum(Kind::Float) * u as f64).clamp_min(1.0);
            let loss = lp + li;
            self.adam_p.zero_grad();
            self.adam_i.zero_grad();
            loss.backward();
            self.adam_p.step();
            self.adam_i.step();
            loss
        } else {
            let slider = self
                .nets
                .slider
                .as_ref()
                .expect("slider steps imply a slider");
            if step == cfg.train_steps {
                // From here on the base is frozen at its EMA weights: copy them into the
                // live planner, so the slider trains against the planner that plans
                // and the EMA's blends of the planner become no-ops.
                let _g = tch::no_grad_guard();
                for (name, mut v) in self.vs.variables() {
                    if name.starts_with("planner.") {
                        v.copy_(&self.ema.shadow()[&name]);
                    }
                }
            }
            let loss = slider::slider_loss(
                &self.nets.planner,
                slider,
                &self.diffusion,
                &states,
                &cond,
                &weights,
                &mask,
                (&self.bounds.0, &self.bounds.1),
                cfg.slider.max_bias,
                cfg.slider.cond_drop_prob,
                &mut noise,
            );
            self.adam_s.zero_grad();
            loss.backward();
            self.adam_s.step();
            loss
        };
        self.ema.step(step, &self.vs).map_err(ema_error)?;
        Ok(loss.double_value(&[]))
    }

    fn weights(&self) -> Weights<'_> {
        let adams = [&self.adam_p, &self.adam_i, &self.adam_s];
        let adam = combined_adam(&self.vs, &adams, self.adam_p.t);
        Weights::with_ema(&self.vs, self.ema.shadow(), AdamRef::Owned(adam))
    }
}

/// A trained MODULI planner acting for a batch of preferences.
pub struct Moduli {
    _vs: VarStore,
    nets: Nets,
    diffusion: GaussianDiffusion,
    opts: SampleOptions,
    meta: ModuliMeta,
    device: Device,
    use_slider: bool,
    targets: Vec<SlideTarget>,
    rng: NoiseRng,
}

impl Moduli {
    /// Loads the planner of a run directory (or checkpoint file): EMA weights of the
    /// planner and slider, live weights of the inverse dynamics.
    pub fn load(run: &Path, device: Device) -> Result<Self, BaselineError> {
        let ckpt: Checkpoint<ModuliMeta> =
            diffmorl_train::load_run(run, &[ALGO], "MODULI ('moduli')")?;
        ckpt.meta.config.validate()?;
        let mut vs = VarStore::new(device);
        let nets = build(&ckpt.meta, &vs);
        load_store(&ckpt, &mut vs, "ema", "model")?;
        vs.freeze();
        let cfg = &ckpt.meta.config;
        let opts = SampleOptions {
            sampler: Sampler::Ddim {
                steps: cfg.sample_steps,
                eta: 0.0,
            },
            guidance: Some(cfg.guidance),
            clip_denoised: cfg.state_scaling == StateScaling::MinMax,
            temperature: cfg.temperature,
        };
        let diffusion = diffusion_of(&ckpt.meta, device)?;
        Ok(Self {
            diffusion,
            use_slider: nets.slider.is_some(),
            _vs: vs,
            nets,
            opts,
            meta: ckpt.meta,
            device,
            targets: Vec::new(),
            rng: NoiseRng::new(0, device),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &ModuliMeta {
        &self.meta
    }

    /// Switches sliding guidance on or off for the next [`Agent::reset`] (an error if
    /// the run trained no slider). Off plans every preference as plain MODULI does.
    pub fn set_slider(&mut self, on: bool) -> Result<(), BaselineError> {
        if on && self.nets.slider.is_none() {
            return Err(BaselineError::Config(
                "this MODULI run trained no slider (slider.steps = 0)".into(),
            ));
        }
        self.use_slider = on;
        Ok(())
    }

    /// How environment `i` of the current batch is conditioned (after `reset`).
    pub fn slide_target(&self, i: usize) -> Option<&SlideTarget> {
        self.targets.get(i)
    }

    /// Plans for the environments `active` (indices into the batch of the last
    /// `reset`) at raw observations `obs` (`active.len() × obs_dim`): the actions
    /// (`active.len() × act_dim`, environment units) and the planned next states ŝ_1
    /// (`active.len() × obs_dim`, raw units).
    pub fn plan(
        &mut self,
        active: &[usize],
        obs: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>), BaselineError> {
        let (o, u, n) = (
            self.meta.data.obs_dim,
            self.meta.data.act_dim,
            self.meta.data.n_objectives,
        );
        let b = active.len();
        if obs.len() != b * o {
            return Err(BaselineError::Config(format!(
                "{} observation values for {b} environments × obs_dim {o}",
                obs.len()
            )));
        }
        if let Some(&i) = active.iter().find(|&&i| i >= self.targets.len()) {
            return Err(BaselineError::Config(format!(
                "environment {i} is not in the batch of {} preferences (call reset first)",
                self.targets.len()
            )));
        }
        if b == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let norm: &Normaliser = &self.meta.data.normaliser;
        let mut state = vec![0f32; b * o];
        for k in 0..b {
            norm.normalise_obs_into(&obs[k * o..(k + 1) * o], &mut state[k * o..(k + 1) * o]);
        }
        let targets: Vec<&SlideTarget> = active.iter().map(|&i| &self.targets[i]).collect();
        let flat = |f: &dyn Fn(&SlideTarget) -> Vec<f64>| -> Vec<f32> {
            targets
                .iter()
                .flat_map(|t| f(t))
                .map(|v| v as f32)
                .collect()
        };
        let (bi, ni) = (b as i64, n as i64);
        let dev = self.device;
        let cond = Condition {
            preference: Tensor::from_slice(&flat(&|t: &SlideTarget| t.condition.clone()))
                .view([bi, ni])
                .to_device(dev),
            weighted_return: Tensor::full(
                [bi, ni],
                self.meta.config.target_value,
                (Kind::Float, dev),
            ),
            return_mask: Tensor::ones([bi], (Kind::Float, dev)),
        };
        let s0 = Tensor::from_slice(&state)
            .view([bi, o as i64])
            .to_device(dev);
        let horizon = self.meta.horizon as i64;
        let sliding = targets.iter().any(|t| t.delta != 0.0);
        let x0 = match (&self.nets.slider, sliding) {
            (Some(slider), true) => {
                let model = SlidingDenoiser {
                    base: &self.nets.planner,
                    slider,
                    delta: Tensor::from_slice(&flat(&|t: &SlideTarget| vec![t.delta]))
                        .to_device(dev),
                    direction: Tensor::from_slice(&flat(&|t: &SlideTarget| t.direction.clone()))
                        .view([bi, ni])
                        .to_device(dev),
                };
                self.diffusion
                    .sample(&model, &cond, &s0, horizon, &self.opts, &mut self.rng)
            }
            _ => self.diffusion.sample(
                &self.nets.planner,
                &cond,
                &s0,
                horizon,
                &self.opts,
                &mut self.rng,
            ),
        }
        .map_err(|e| BaselineError::Config(format!("sampling: {e}")))?;
        let s1 = x0.select(1, 1);
        let a = tch::no_grad(|| self.nets.invdyn.forward(&s0, &s1));
        let to_vec = |t: Tensor| -> Result<Vec<f32>, BaselineError> {
            Ok(Vec::<f32>::try_from(
                t.to_device(Device::Cpu).contiguous().view(-1),
            )?)
        };
        let a = to_vec(a)?;
        let s1 = to_vec(s1)?;
        let actions = a
            .chunks_exact(u)
            .flat_map(|r| norm.denormalise_action(r))
            .collect();
        let next = s1
            .chunks_exact(o)
            .flat_map(|r| {
                r.iter()
                    .enumerate()
                    .map(|(k, &v)| v as f64 * norm.obs_scale[k] + norm.obs_shift[k])
            })
            .collect();
        Ok((actions, next))
    }
}

impl Agent for Moduli {
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), AgentError> {
        let n = self.meta.data.n_objectives;
        if let Some((i, p)) = prefs.iter().enumerate().find(|(_, p)| p.len() != n) {
            return Err(format!("preference {i} has {} components, expected {n}", p.len()).into());
        }
        let support = &self.meta.preference_support;
        let threshold = self.meta.config.slider.threshold;
        self.targets = prefs
            .iter()
            .map(|p| {
                if self.use_slider {
                    slider::slide_target(p, support, threshold)
                } else {
                    SlideTarget::plain(p)
                }
            })
            .collect();
        self.rng = NoiseRng::new(seed, self.device);
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        Ok(self.plan(active, obs)?.0)
    }
}
