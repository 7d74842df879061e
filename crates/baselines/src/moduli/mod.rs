//! MODULI (Yuan et al., ICML 2025; `pickxiguapi/MODULI`) (`--algo moduli`): a diffusion
//! planner over states only ([`dit`], CleanDiffuser's DiT1d), conditioned on the preference
//! and a neighbourhood-normalised value ([`value`]), with an inverse-dynamics model for the
//! actions and optionally MODULI's sliding guidance for preferences the data lack. The
//! method step by step, the defaults with their sources and every deviation:
//! `docs/guide/methods/moduli.md`.

mod agent;
mod batch;
pub mod dit;
mod network;
pub mod slider;
mod train;
pub mod value;

pub use agent::Moduli;
pub use batch::training_batch;
use batch::{batch_tensors, preference_support, LabelledSampler};
use network::{build, diffusion_of, load_store, Nets};
pub use train::train;

use std::path::Path;

use diffmorl_core::memory::{product, Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler, ReturnLabel};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::normaliser::{Normaliser, StateScaling};
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_diffusion::{
    DiffusionConfig, Ema, EmaConfig, GaussianDiffusion, NoiseRng, Prediction, SampleOptions,
    Sampler,
};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::estimate;
use diffmorl_nets::optim::Adam;
use diffmorl_nets::{Condition, Denoiser};
use diffmorl_train::checkpoint::{self, Checkpoint, CheckpointError, TrainOutcome, TrainProgress};
use diffmorl_train::{DataSettings, TrainSettings};
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::MethodError;
use diffmorl_core::config::RunConfig;
use diffmorl_train::{start_run, AdamRef, Schedule, TrainRequest, TrainStep, Weights};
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
    /// The schedule: steps of planner + inverse-dynamics training (the slider's follow,
    /// `slider.steps`), batch size before augmentation, log and checkpoint intervals, seed.
    pub train: TrainSettings,
    /// Augmentation of training batches (mixup mixes ω, states, actions and values) and
    /// state normalisation (x̂₀ is clipped to [−1, 1] only with `min_max`; the default
    /// here is `gaussian`).
    pub data: DataSettings,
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
            train: TrainSettings {
                steps: 3_000,
                batch_size: 64,
                log_every: 100,
                checkpoint_every: 1_000,
                seed: 0,
            },
            data: DataSettings {
                augmentation: Augmentation::None,
                state_scaling: StateScaling::Gaussian,
            },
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
    type Error = MethodError;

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
                train: TrainSettings {
                    steps: 200_000,
                    checkpoint_every: 10_000,
                    ..Self::default().train
                },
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

    /// The planner DiT's (and the slider's) parameters and activations over a batch of
    /// state fragments with its augmentation, the condition MLP, the inverse dynamics, the
    /// diffusion schedule and the batch. Without `horizon` set, the larger of MODULI's two
    /// defaults (32) is counted.
    fn footprint(&self, task: &TaskShape) -> Footprint {
        let (o, u, n) = (task.obs_dim, task.act_dim, task.n_objectives);
        let (rows, batch) = self.data.augmentation.footprint_rows(self.train.batch_size);
        let h = self.horizon.unwrap_or(32);
        let mut f = Footprint::new();
        let mut dit = |prefix: &str, d: usize, heads: usize, depth: usize| {
            let sizes = format!("{prefix}d_model = {d}, {prefix}depth = {depth}");
            let params = estimate::transformer_parameters(d, depth);
            f.add(
                sizes.clone(),
                params.saturating_mul(TRAINED_PARAMETER_BYTES),
            );
            // The step and condition embeddings and their projections into the blocks.
            let condition = product(&[self.emb_dim, d, 4]).saturating_add(
                estimate::mlp_parameters(2 * n, &[self.cond_hidden], self.emb_dim),
            );
            f.add(
                format!(
                    "emb_dim = {}, cond_hidden = {}, {prefix}d_model = {d}",
                    self.emb_dim, self.cond_hidden
                ),
                condition.saturating_mul(TRAINED_PARAMETER_BYTES),
            );
            f.add(
                format!("{batch}, horizon = {h}, {sizes}, {prefix}n_heads = {heads}"),
                estimate::transformer_activations(rows, h, d, heads, depth).saturating_mul(F32),
            );
        };
        dit("", self.d_model, self.n_heads, self.depth);
        if self.slider.steps > 0 {
            let s = &self.slider;
            dit("slider.", s.d_model, s.n_heads, s.depth);
        }
        let inv = [self.invdyn_hidden, self.invdyn_hidden];
        f.add(
            format!("invdyn_hidden = {}", self.invdyn_hidden),
            estimate::mlp_parameters(2 * o, &inv, u).saturating_mul(TRAINED_PARAMETER_BYTES),
        )
        .add(
            format!("{batch}, invdyn_hidden = {}", self.invdyn_hidden),
            estimate::mlp_activations(rows, &inv).saturating_mul(F32),
        )
        .add(
            format!("diffusion_steps = {}", self.diffusion_steps),
            diffmorl_diffusion::NoiseSchedule::bytes(self.diffusion_steps),
        )
        .add(
            format!("{batch}, horizon = {h}"),
            Batch::bytes(rows, h, task),
        );
        f
    }

    /// A horizon that is set must fit in the data's longest trajectory.
    fn check_task(&self, task: &TaskShape) -> Result<(), MethodError> {
        let too_long = self
            .horizon
            .and_then(|h| diffmorl_core::memory::longer_than_the_data("horizon", h, task));
        match too_long {
            Some(m) => Err(MethodError::Config(m)),
            None => Ok(()),
        }
    }

    /// Checks ranges that serde cannot.
    // `usize::is_multiple_of` needs Rust 1.87; the workspace declares 1.85.
    #[allow(clippy::manual_is_multiple_of)]
    fn validate(&self) -> Result<(), MethodError> {
        let bad = |m: String| Err(MethodError::Config(m));
        self.train.validate()?;
        self.data.validate()?;
        for check in [
            diffmorl_diffusion::check_guidance(self.guidance),
            diffmorl_diffusion::check_temperature(self.temperature),
        ] {
            check.map_err(|e| MethodError::Config(e.to_string()))?;
        }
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
        use diffmorl_core::config::{
            check_magnitude, check_range, MAX_LEARNING_RATE, MAX_RETURN_TARGET, MAX_WEIGHT_DECAY,
        };
        for (name, v) in positive {
            check_range(name, v, true, MAX_LEARNING_RATE).map_err(MethodError::from)?;
        }
        check_range("weight_decay", self.weight_decay, false, MAX_WEIGHT_DECAY)
            .map_err(MethodError::from)?;
        check_magnitude("target_value", self.target_value, MAX_RETURN_TARGET)
            .map_err(MethodError::from)?;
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
        if self.diffusion_steps >= 1 << 31 {
            return bad(format!(
                "diffusion_steps = {} is too large",
                self.diffusion_steps
            ));
        }
        Ok(())
    }
}

/// What a MODULI checkpoint records besides its weights: the configuration, the data and
/// [`ModuliExtra`].
pub type ModuliMeta = diffmorl_train::RunMeta<ModuliConfig, ModuliExtra>;

/// What a MODULI run records besides its configuration and data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModuliExtra {
    /// The fragment length H used (the configuration's, or MODULI's rule for the task).
    pub horizon: usize,
    /// The neighbourhood radius of the value labels.
    pub neighbourhood_eps: f64,
    /// Distinct training preferences (f32), for the slider's nearest-preference lookup;
    /// empty without a slider.
    #[serde(default)]
    pub preference_support: Vec<Vec<f32>>,
}

diffmorl_train::shared_settings!(ModuliConfig);
impl diffmorl_train::MethodConfig for ModuliConfig {
    /// `train.steps`, and a run with a slider may lengthen or shorten its slider phase.
    fn resumable(saved: &ModuliConfig, requested: &ModuliConfig) -> ModuliConfig {
        let mut same = saved.clone();
        same.train.steps = requested.train.steps;
        if same.slider.steps > 0 && requested.slider.steps > 0 {
            same.slider.steps = requested.slider.steps;
        }
        same
    }
    /// The base phase (planner and inverse dynamics), then the slider phase.
    fn schedule(&self) -> diffmorl_train::Schedule {
        diffmorl_train::Schedule::new(
            self.train.steps + self.slider.steps,
            self.train.log_every,
            self.train.checkpoint_every,
        )
    }
    /// The slider trains after the base phase, so once it has started (or the base phase
    /// has passed the new `train.steps`) the base phase can no longer change length.
    fn check_resume(
        saved: &ModuliConfig,
        trained: usize,
        path: &Path,
        requested: &ModuliConfig,
    ) -> Result<(), CheckpointError> {
        let base_done = trained.min(saved.train.steps);
        if requested.slider.steps > 0
            && requested.train.steps != saved.train.steps
            && (trained > saved.train.steps || requested.train.steps < base_done)
        {
            return Err(CheckpointError::Refused(format!(
                "--resume: {} has trained {base_done} base steps and its slider \
                 follows them; train.steps can no longer change to {}",
                path.display(),
                requested.train.steps
            )));
        }
        Ok(())
    }
}
