//! All hyper-parameters of a DiffMORL run.

use diffmorl_core::memory::{product, Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_data::fragments::{Batch, ReturnLabel};
use diffmorl_data::mixup::{Augmentation, MixupConfig};
use diffmorl_data::normaliser::StateScaling;
use diffmorl_diffusion::{EmaConfig, Prediction, Sampler};
use diffmorl_nets::{estimate, ConditionMode, UnetConfig};
use serde::{Deserialize, Serialize};

use crate::MethodError;
use diffmorl_core::config::{
    check_magnitude, check_range, RunConfig, MAX_LEARNING_RATE, MAX_RETURN_TARGET,
};
use diffmorl_train::{DataSettings, TrainSettings};

/// The denoising network: the temporal U-Net of the paper (Fig. 7; its sizes are the
/// flat keys `dim`, `dim_mults`, `kernel_size`, `condition_mode`) or CleanDiffuser's
/// DiT1d under DiffMORL's independent preference and return encoders.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Network {
    /// The temporal U-Net (`diffmorl_nets::TemporalUnet`).
    Unet,
    /// DiT1d over fragments (`diffmorl_nets::dit`), conditioned through
    /// `diffmorl_nets::dit::PreferenceReturnEncoder`.
    Dit {
        /// Width of the step and condition embeddings (even).
        #[serde(default = "dit_default_width")]
        emb_dim: usize,
        /// Transformer width (even, a multiple of `n_heads`).
        #[serde(default = "dit_default_width")]
        d_model: usize,
        /// Attention heads.
        #[serde(default = "dit_default_heads")]
        n_heads: usize,
        /// Transformer blocks.
        #[serde(default = "dit_default_depth")]
        depth: usize,
    },
}

impl Network {
    /// Whether this is the U-Net (the default).
    pub fn is_unet(&self) -> bool {
        *self == Network::Unet
    }
}

fn dit_default_width() -> usize {
    64
}
fn dit_default_heads() -> usize {
    4
}
fn dit_default_depth() -> usize {
    2
}

/// Where a planner's executed action comes from (see [`PlannerConfig::action`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum ActionSource {
    /// The first action of the plan.
    #[default]
    Plan,
    /// `tanh(MLP([s_t, ŝ_{t+1}]))` with two ReLU layers of `hidden` units (CleanDiffuser's
    /// `MlpInvDynamic`), ŝ_{t+1} the plan's second state.
    InverseDynamics {
        /// Hidden width (MODULI: 256).
        #[serde(default = "default_inverse_dynamics_hidden")]
        hidden: usize,
    },
}

fn default_inverse_dynamics_hidden() -> usize {
    256
}

impl ActionSource {
    /// Whether this is the default, the plan's own action.
    pub fn is_plan(&self) -> bool {
        *self == Self::Plan
    }
}

/// Which preference planning conditions on when the one asked for lies outside the
/// training data's preference range (see [`PlannerConfig::support`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PreferenceSupport {
    /// The preference as asked for, wherever it lies (the paper's eq. 8; how runs
    /// recorded before this key existed were evaluated).
    #[default]
    Extrapolate,
    /// The nearest preference inside the data's per-objective range, moved up to
    /// `margin` (preference units) further inside
    /// ([`diffmorl_core::PreferenceRegion::nearest_in_shrunk_range`]); preferences inside
    /// the range, lacking regions included, are planned as asked. With `min_utility > 0`
    /// the range is the part where the data does well
    /// ([`diffmorl_data::TrainingData::reliable_region`]).
    Nearest {
        /// How far inside the range's edges to plan (0 = at its edges).
        #[serde(default)]
        margin: f64,
        /// The range planned in is that of the data's preferences whose neighbours'
        /// median own utility ([`diffmorl_data::provenance::preference_quality`]) is at
        /// least this; 0 = the whole range (as runs recorded before this key were
        /// evaluated). Amateur MO-Hopper's trajectories fall in 81–94 % of cases at
        /// ω0 ≥ 0.48, and a planner conditioned there falls as they do.
        #[serde(default, skip_serializing_if = "is_zero")]
        min_utility: f64,
    },
}

/// The return planning asks for (see [`PlannerConfig::return_target`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReturnTarget {
    /// ω ⊙ (target_return · 1): the best return of the data on every objective at once
    /// (the paper's eq. 8; how runs recorded before this key existed were evaluated).
    #[default]
    Unit,
    /// ω ⊙ (target_return · R̂(ω)), R̂(ω) the normalised return of the point of the
    /// training data's front that is best for ω (`argmax_p ω·p`): a return some
    /// trajectory of the data reached, instead of one none did.
    Front,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl ReturnTarget {
    /// Whether this is the paper's `unit` (left out of `config.json`, so that runs
    /// recorded before the key existed compare equal).
    pub fn is_unit(&self) -> bool {
        *self == Self::Unit
    }
}

impl PreferenceSupport {
    /// Whether this is the paper's `extrapolate` (left out of `config.json`, as
    /// [`ReturnTarget::is_unit`]).
    pub fn is_extrapolate(&self) -> bool {
        *self == Self::Extrapolate
    }
}

/// Hyper-parameters of training and planning. Defaults are CPU-sized; [`Self::paper`]
/// gives the paper's network. Unknown keys are rejected (typos fail loudly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Fragment length H.
    pub horizon: usize,
    /// The denoising network (default: the U-Net). Written `network = { kind = "dit",
    /// d_model = 64, … }` in a config file, `--set network.kind=dit` on the command line.
    /// The U-Net is not written into `config.json`, so that runs recorded before this key
    /// existed keep comparing equal to the same configuration today.
    #[serde(skip_serializing_if = "Network::is_unet")]
    pub network: Network,
    /// U-Net base width.
    pub dim: usize,
    /// U-Net width multipliers per level.
    pub dim_mults: Vec<usize>,
    /// Convolution kernel size.
    pub kernel_size: usize,
    /// `ipe` (independent preference encoder) or `pc` (ablation: ω as extra channels).
    pub condition_mode: ConditionMode,
    /// Diffusion steps K.
    pub diffusion_steps: usize,
    /// Loss weight of the first action a_t (1 = plain eq. 7; Diffuser uses 10).
    pub action_weight: f64,
    /// Probability p of replacing the return condition by the null condition.
    pub cond_drop_prob: f64,
    /// What the network predicts: `sample` (x_0, as Diffuser trains its locomotion
    /// planners and MODULI all of its; the default) or `epsilon` (the paper's eq. 7, the
    /// `paper` preset). At a few thousand steps ε-prediction plans nearly the same
    /// fragment for every ω (docs/results/diffmorl-diagnosis.md).
    pub prediction: Prediction,
    /// Adam learning rate. Default 1e-3: at a few thousand steps it comes closer to the
    /// optimum than Decision Diffuser's 2e-4 (the `paper` preset) on MO-LQR, with the same
    /// HV on two objectives and 0.987 instead of 0.90 of the optimum on three
    /// (docs/results/diffmorl-diagnosis.md).
    pub learning_rate: f64,
    /// EMA of the weights used for planning. Default: decay 0.995 after every step from
    /// step 0 (MODULI's schedule, an average over the last ~200 steps); the `paper` preset
    /// keeps Decision Diffuser's (every 10 steps from step 2000), whose lag is negligible at
    /// 4·10⁵ steps but holds weights from thousands of steps back in a short run.
    pub ema: EmaConfig,
    /// Where the executed action comes from: the plan's first action (the paper's §4.3,
    /// as in Diffuser; the default) or an inverse-dynamics MLP on the current and the
    /// planned next state (Decision Diffuser's, which the paper builds on, and MODULI's),
    /// trained beside the planner on the un-augmented part of each batch. Written
    /// `action = { kind = "inverse_dynamics", hidden = 256 }`, `--set
    /// action.kind=inverse_dynamics`. Not written into `config.json` when it is the plan's,
    /// so runs recorded before this key existed compare equal.
    #[serde(skip_serializing_if = "ActionSource::is_plan")]
    pub action: ActionSource,
    /// Return label of fragments.
    pub return_label: ReturnLabel,
    /// Sampler used for planning.
    pub sampler: Sampler,
    /// Guidance scale w (eq. 8); 0 plans without the return condition, 1 without guidance.
    pub guidance: f64,
    /// Target normalised return: planning conditions on ω ⊙ (target · 1), or with
    /// `return_target = "front"` on ω ⊙ (target · R̂(ω)).
    pub target_return: f64,
    /// The return target's shape: `unit` (the paper's ω ⊙ 1) or `front` (the data's best
    /// return for ω); see [`ReturnTarget`]. A planning-time key: a run evaluates under
    /// either. Written `return_target = { kind = "front" }`, `--set
    /// return_target.kind=front`; missing from a file: `unit`, as runs recorded before it
    /// were evaluated, and not written when it is `unit`.
    #[serde(default, skip_serializing_if = "ReturnTarget::is_unit")]
    pub return_target: ReturnTarget,
    /// Preferences outside the training data's range: `extrapolate` (condition on them
    /// as asked, the paper's) or `nearest` (plan for the nearest preference inside the
    /// range); see [`PreferenceSupport`]. A planning-time key, written `support = { kind
    /// = "nearest" }`, `--set support.kind=nearest`; missing from a file: `extrapolate`,
    /// as runs recorded before it were evaluated, and not written when it is that.
    #[serde(default, skip_serializing_if = "PreferenceSupport::is_extrapolate")]
    pub support: PreferenceSupport,
    /// Scale of the sampler's initial and injected noise (1 = the learned distribution;
    /// Decision Diffuser plans at 0.5, closer to the mode; 0, the cpu default, makes DDIM
    /// deterministic from x_K = 0).
    pub temperature: f64,
    /// The schedule: training steps N, batch size b (before augmentation), log and
    /// checkpoint intervals, the master seed.
    pub train: TrainSettings,
    /// Batch augmentation (mixup, MT, the default; none, CT; or noise) and state
    /// normalisation.
    pub data: DataSettings,
    /// Set on a planner made by `diffmorl distill` (see [`crate::distill`]): which teacher
    /// it reproduces and how. Not written into `config.json` when unset, so runs recorded
    /// before this key existed compare equal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distilled: Option<Distillation>,
}

/// How a distilled planner was made: the teacher whose guided many-step plans it learned
/// to produce in its own `sampler`'s fewer steps without guidance ([`crate::distill`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distillation {
    /// The teacher's run directory, as given.
    pub teacher: String,
    /// The teacher's checkpoint step.
    pub teacher_step: usize,
    /// The teacher's sampler (its steps are the student's targets).
    pub teacher_sampler: Sampler,
    /// The teacher's guidance scale w.
    pub teacher_guidance: f64,
    /// Share of each batch whose preference is drawn uniformly from the simplex instead
    /// of being its fragment's own: the evaluation asks for every preference, also those
    /// the data lack.
    pub uniform_preferences: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            horizon: 32,
            network: Network::Unet,
            action: ActionSource::Plan,
            dim: 32,
            dim_mults: vec![1, 2, 4],
            kernel_size: 5,
            condition_mode: ConditionMode::Ipe,
            diffusion_steps: 20,
            action_weight: 1.0,
            cond_drop_prob: 0.25,
            prediction: Prediction::Sample,
            learning_rate: 1e-3,
            ema: EmaConfig {
                decay: 0.995,
                start_step: 0,
                update_every: 1,
            },
            return_label: ReturnLabel::Trajectory,
            sampler: Sampler::ddim(8),
            guidance: 1.2,
            target_return: 1.0,
            return_target: ReturnTarget::Front,
            support: PreferenceSupport::Nearest {
                margin: 0.02,
                min_utility: diffmorl_data::provenance::RELIABLE_MIN_UTILITY,
            },
            temperature: 0.0,
            train: TrainSettings {
                steps: 20_000,
                batch_size: 256,
                log_every: 100,
                checkpoint_every: 1000,
                seed: 0,
            },
            data: DataSettings {
                augmentation: Augmentation::Mixup(MixupConfig::default()),
                state_scaling: StateScaling::MinMax,
            },
            distilled: None,
        }
    }
}

impl PlannerConfig {
    /// The paper's setting: its network (dim 128, mults 1,4,8), 4·10⁵ steps, ε-prediction
    /// (eq. 7), Decision Diffuser's learning rate 2e-4, EMA schedule and sampler
    /// temperature 0.5, and conditioning on every preference as asked on ω ⊙ 1 (`support
    /// = extrapolate`, `return_target = unit`); meant for a GPU.
    pub fn paper() -> Self {
        Self {
            dim: 128,
            dim_mults: vec![1, 4, 8],
            train: TrainSettings {
                steps: 400_000,
                checkpoint_every: 10_000,
                ..Self::default().train
            },
            prediction: Prediction::Epsilon,
            ema: EmaConfig::default(),
            learning_rate: 2e-4,
            temperature: 0.5,
            support: PreferenceSupport::Extrapolate,
            return_target: ReturnTarget::Unit,
            ..Self::default()
        }
    }
}

diffmorl_train::shared_settings!(PlannerConfig);
impl diffmorl_train::MethodConfig for PlannerConfig {}

impl RunConfig for PlannerConfig {
    type Error = MethodError;

    /// Checkpoints written before `prediction` existed trained ε-networks; a missing key
    /// must not take today's default (x₀), so it reads as `epsilon`. `prediction` is the
    /// only key whose default changed that decides how a saved planner samples; the EMA
    /// schedule (whose default changed too) matters for training only, and resuming with
    /// another schedule is refused by the resume check.
    fn upgrade_recorded(recorded: &mut serde_json::Value) {
        if let Some(o) = recorded.as_object_mut() {
            o.entry("prediction").or_insert_with(|| "epsilon".into());
        }
    }

    /// A named preset: `cpu` (the default) or `paper`.
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self::paper()),
            _ => None,
        }
    }

    /// The denoising network's parameters and activations over a batch with its
    /// augmentation, the batch itself, the diffusion schedule and the inverse dynamics.
    fn footprint(&self, task: &TaskShape) -> Footprint {
        let (o, u, n) = (task.obs_dim, task.act_dim, task.n_objectives);
        let (rows, batch) = self.data.augmentation.footprint_rows(self.train.batch_size);
        let h = self.horizon;
        let mut f = Footprint::new();
        match self.network {
            Network::Unet => {
                let sizes = format!("dim = {}, dim_mults = {:?}", self.dim, self.dim_mults);
                let params = self.unet(o, u, n).parameter_count() as u128;
                f.add(
                    format!("{sizes}, kernel_size = {}", self.kernel_size),
                    params.saturating_mul(TRAINED_PARAMETER_BYTES),
                );
                f.add(
                    format!("{batch}, horizon = {h}, {sizes}"),
                    estimate::unet_activations(rows, h, self.dim, &self.dim_mults)
                        .saturating_mul(F32),
                );
            }
            Network::Dit {
                emb_dim,
                d_model,
                n_heads,
                depth,
            } => {
                let sizes = format!("network.d_model = {d_model}, network.depth = {depth}");
                let params = estimate::transformer_parameters(d_model, depth)
                    .saturating_add(product(&[emb_dim, d_model, 4]));
                f.add(
                    sizes.clone(),
                    params.saturating_mul(TRAINED_PARAMETER_BYTES),
                );
                f.add(
                    format!("{batch}, horizon = {h}, {sizes}, network.n_heads = {n_heads}"),
                    estimate::transformer_activations(rows, h, d_model, n_heads, depth)
                        .saturating_mul(F32),
                );
            }
        }
        // The drawn fragments, their augmentation and the noised copies of a step.
        f.add(
            format!("{batch}, horizon = {h}"),
            Batch::bytes(rows, h, task),
        );
        f.add(
            format!("diffusion_steps = {}", self.diffusion_steps),
            diffmorl_diffusion::NoiseSchedule::bytes(self.diffusion_steps),
        );
        if let ActionSource::InverseDynamics { hidden } = self.action {
            let params = estimate::mlp_parameters(2 * o, &[hidden, hidden], u);
            f.add(
                format!("action.hidden = {hidden}"),
                params.saturating_mul(TRAINED_PARAMETER_BYTES),
            );
            f.add(
                format!("{batch}, action.hidden = {hidden}"),
                estimate::mlp_activations(rows, &[hidden, hidden]).saturating_mul(F32),
            );
        }
        f
    }

    /// The fragment must fit in the data's longest trajectory.
    fn check_task(&self, task: &TaskShape) -> Result<(), MethodError> {
        match diffmorl_core::memory::longer_than_the_data("horizon", self.horizon, task) {
            Some(m) => Err(MethodError::Config(m)),
            None => Ok(()),
        }
    }

    /// Checks ranges that serde cannot.
    fn validate(&self) -> Result<(), MethodError> {
        let bad = |m: String| Err(MethodError::Config(m));
        self.train.validate()?;
        self.data.validate()?;
        if self.horizon == 0 || self.diffusion_steps == 0 {
            return bad("horizon and diffusion_steps must be at least 1".into());
        }
        if !(0.0..=1.0).contains(&self.cond_drop_prob) {
            return bad(format!(
                "cond_drop_prob = {} must be in [0, 1]",
                self.cond_drop_prob
            ));
        }
        check_range("learning_rate", self.learning_rate, true, MAX_LEARNING_RATE)
            .map_err(MethodError::from)?;
        check_magnitude("target_return", self.target_return, MAX_RETURN_TARGET)
            .map_err(MethodError::from)?;
        self.sampler
            .validate()
            .map_err(|e| MethodError::Config(e.to_string()))?;
        if let ActionSource::InverseDynamics { hidden } = self.action {
            if self.horizon < 2 || hidden == 0 {
                return bad(format!(
                    "action.kind = inverse_dynamics needs horizon >= 2 (a planned next state) \
                     and action.hidden >= 1 (got horizon {}, hidden {hidden})",
                    self.horizon
                ));
            }
        }
        if let Network::Dit {
            emb_dim,
            d_model,
            n_heads,
            depth,
        } = self.network
        {
            if emb_dim == 0 || emb_dim % 2 == 1 || d_model == 0 || d_model % 2 == 1 {
                return bad(format!(
                    "network.emb_dim = {emb_dim} and network.d_model = {d_model} must be even and positive"
                ));
            }
            if n_heads == 0 || d_model % n_heads != 0 || depth == 0 {
                return bad(format!(
                    "network.d_model = {d_model} must be a multiple of network.n_heads = {n_heads}, and network.depth = {depth} at least 1"
                ));
            }
            if self.condition_mode != ConditionMode::Ipe {
                return bad(
                    "condition_mode = pc is a U-Net ablation; the DiT takes the condition through its encoders (ipe)"
                        .into(),
                );
            }
        }
        if let PreferenceSupport::Nearest {
            margin,
            min_utility,
        } = self.support
        {
            if !(margin.is_finite() && (0.0..=1.0).contains(&margin)) {
                return bad(format!("support.margin = {margin} must be in [0, 1]"));
            }
            if !(min_utility.is_finite() && (0.0..=1.0).contains(&min_utility)) {
                return bad(format!(
                    "support.min_utility = {min_utility} must be in [0, 1]"
                ));
            }
        }
        let sampling =
            |r: diffmorl_diffusion::Result<()>| r.map_err(|e| MethodError::Config(e.to_string()));
        sampling(diffmorl_diffusion::check_guidance(self.guidance))?;
        sampling(diffmorl_diffusion::check_temperature(self.temperature))?;
        if let Some(steps) = self.sampler.steps() {
            if steps == 0 || steps > self.diffusion_steps {
                return bad(format!(
                    "sampler.steps = {steps} must be in 1..={}",
                    self.diffusion_steps
                ));
            }
        }
        Ok(())
    }
}

impl PlannerConfig {
    /// The U-Net of this configuration for a task with these dimensions (what
    /// `network = unet` builds).
    pub fn unet(&self, obs_dim: usize, act_dim: usize, n_objectives: usize) -> UnetConfig {
        UnetConfig {
            horizon: self.horizon,
            transition_dim: obs_dim + act_dim,
            n_objectives,
            dim: self.dim,
            dim_mults: self.dim_mults.clone(),
            kernel_size: self.kernel_size,
            condition_mode: self.condition_mode,
            ..UnetConfig::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values serde reads but the sampler or mixup cannot use are refused by key:
    /// λ0 < 0 (an empty λ range, once a panic in mixup), a λ0 that trains to a loss of
    /// 8e14, and guidance or temperature that overflow float32 in the sampler.
    #[test]
    fn out_of_range_mixup_guidance_and_temperature_are_refused_by_key() {
        for (set, key) in [
            ("augmentation.lambda0=-3", "augmentation.lambda0"),
            ("augmentation.lambda0=1e9", "augmentation.lambda0"),
            ("guidance=1e300", "guidance"),
            ("guidance=-1e300", "guidance"),
            ("temperature=1e30", "temperature"),
            ("temperature=-0.5", "temperature"),
        ] {
            let e = PlannerConfig::default()
                .with_overrides(&[set.to_string()])
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{set}: {e}");
        }
        for set in ["augmentation.lambda0=4", "guidance=2", "temperature=1"] {
            PlannerConfig::default()
                .with_overrides(&[set.to_string()])
                .unwrap();
        }
    }

    #[test]
    fn overrides_reach_nested_keys_and_reject_typos() {
        let c = PlannerConfig::default()
            .with_overrides(&[
                "train_steps=123".into(),
                "augmentation.lambda0=0.5".into(),
                "ema.decay=0.9".into(),
                "dim_mults=[1,2]".into(),
                "condition_mode=pc".into(),
            ])
            .unwrap();
        assert_eq!(c.train.steps, 123);
        assert_eq!(c.dim_mults, vec![1, 2]);
        assert_eq!(c.condition_mode, ConditionMode::Pc);
        match c.data.augmentation {
            Augmentation::Mixup(m) => assert_eq!(m.lambda0, 0.5),
            other => panic!("{other:?}"),
        }
        let none = c
            .with_overrides(&["augmentation.kind=none".into()])
            .unwrap();
        assert_eq!(none.data.augmentation, Augmentation::None);
        // A variant chosen by `kind` starts from its defaults; its fields can follow.
        let back = none
            .with_overrides(&[
                "augmentation.kind=mixup".into(),
                "augmentation.extra=32".into(),
            ])
            .unwrap();
        match back.data.augmentation {
            Augmentation::Mixup(m) => assert_eq!((m.extra, m.lambda0), (Some(32), 0.2)),
            other => panic!("{other:?}"),
        }
        let noise = none
            .with_overrides(&[
                "augmentation.kind=noise".into(),
                "augmentation.noise=additive".into(),
            ])
            .unwrap();
        assert!(matches!(
            noise.data.augmentation,
            Augmentation::Noise { .. }
        ));
        // Typos inside a variant are still refused.
        let typo = none
            .with_overrides(&[
                "augmentation.kind=mixup".into(),
                "augmentation.lamda0=0.3".into(),
            ])
            .unwrap_err()
            .to_string();
        assert!(typo.contains("lamda0"), "{typo}");
        let typo = none
            .with_overrides(&[
                "augmentation.kind=noise".into(),
                "augmentation.noise=additive".into(),
                "augmentation.extr=3".into(),
            ])
            .unwrap_err()
            .to_string();
        assert!(typo.contains("extr"), "{typo}");
        assert!(PlannerConfig::default()
            .with_overrides(&["trian_steps=1".into()])
            .unwrap_err()
            .to_string()
            .contains("unknown key"));
        assert!(PlannerConfig::default()
            .with_overrides(&["cond_drop_prob=2".into()])
            .is_err());
        assert!(PlannerConfig::default()
            .with_overrides(&["sampler.steps=50".into()])
            .is_err());
    }

    #[test]
    fn toml_round_trip() {
        let c = PlannerConfig::paper();
        let text = toml::to_string(&c).unwrap();
        let back: PlannerConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        // A file that sets part of the shared tables keeps the planner's other values.
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("partial.toml");
        std::fs::write(
            &file,
            "[train]\nsteps = 7\n[data.augmentation]\nkind = \"none\"\n",
        )
        .unwrap();
        let partial = PlannerConfig::from_file(&file).unwrap();
        assert_eq!((partial.train.steps, partial.train.batch_size), (7, 256));
        assert_eq!(partial.data.augmentation, Augmentation::None);
        assert_eq!(partial.data.state_scaling, StateScaling::MinMax);
    }
}

#[cfg(test)]
mod network_key_tests {
    use super::*;

    #[test]
    fn the_unet_is_not_written_so_older_records_compare_equal() {
        let unet = serde_json::to_value(PlannerConfig::default()).unwrap();
        assert!(unet.get("network").is_none(), "{unet}");
        let back: PlannerConfig = serde_json::from_value(unet).unwrap();
        assert_eq!(back.network, Network::Unet);
        let dit = PlannerConfig {
            network: Network::Dit {
                emb_dim: 32,
                d_model: 32,
                n_heads: 4,
                depth: 2,
            },
            ..PlannerConfig::default()
        };
        let v = serde_json::to_value(&dit).unwrap();
        assert_eq!(v["network"]["kind"], "dit");
        assert_eq!(serde_json::from_value::<PlannerConfig>(v).unwrap(), dit);
    }

    /// The planning-time keys: a record without them (a run trained before they existed)
    /// reads as the paper's conditioning, under which it was evaluated; the cpu default
    /// writes both, the paper preset neither; both are set by `--set`.
    #[test]
    fn conditioning_keys_read_old_records_as_the_papers_and_are_set_by_kind() {
        let cpu = serde_json::to_value(PlannerConfig::default()).unwrap();
        assert_eq!(cpu["support"]["kind"], "nearest");
        assert_eq!(cpu["support"]["margin"], 0.02);
        assert_eq!(cpu["return_target"]["kind"], "front");
        let paper = serde_json::to_value(PlannerConfig::paper()).unwrap();
        assert!(paper.get("support").is_none() && paper.get("return_target").is_none());
        let mut old = cpu.clone();
        old.as_object_mut().unwrap().remove("support");
        old.as_object_mut().unwrap().remove("return_target");
        let old: PlannerConfig = serde_json::from_value(old).unwrap();
        assert_eq!(old.support, PreferenceSupport::Extrapolate);
        assert_eq!(old.return_target, ReturnTarget::Unit);
        let set = |base: &PlannerConfig, o: &[&str]| {
            let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
            diffmorl_core::config::apply_overrides(base, &o)
        };
        let paper_cfg = PlannerConfig::paper();
        let c = set(
            &paper_cfg,
            &[
                "support.kind=nearest",
                "support.margin=0.05",
                "return_target.kind=front",
            ],
        )
        .unwrap();
        assert_eq!(
            c.support,
            PreferenceSupport::Nearest {
                margin: 0.05,
                min_utility: 0.0
            }
        );
        let c = set(&c, &["support.min_utility=0.7"]).unwrap();
        assert_eq!(
            c.support,
            PreferenceSupport::Nearest {
                margin: 0.05,
                min_utility: 0.7
            }
        );
        let mut bad = c.clone();
        bad.support = PreferenceSupport::Nearest {
            margin: 0.05,
            min_utility: 1.5,
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("support.min_utility"));
        assert_eq!(c.return_target, ReturnTarget::Front);
        let back = set(&c, &["support.kind=extrapolate"]).unwrap();
        assert_eq!(back.support, PreferenceSupport::Extrapolate);
        assert!(set(&c, &["support.kind=nearst"]).is_err());
    }

    /// Keys left out of the serialised defaults (`network`, `action`) can still be chosen
    /// with `--set KEY.kind=…`, as their docs say; a key that is no field is refused.
    #[test]
    fn omitted_tagged_keys_are_set_by_their_kind() {
        let base = PlannerConfig::default();
        let set = |o: &[&str]| {
            let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
            diffmorl_core::config::apply_overrides(&base, &o)
        };
        let dit = set(&["network.kind=dit"]).unwrap();
        assert!(matches!(dit.network, Network::Dit { .. }), "{dit:?}");
        let inv = set(&["action.kind=inverse_dynamics", "action.hidden=64"]).unwrap();
        assert_eq!(inv.action, ActionSource::InverseDynamics { hidden: 64 });
        let default_hidden = set(&["action.kind=inverse_dynamics"]).unwrap();
        assert_eq!(
            default_hidden.action,
            ActionSource::InverseDynamics { hidden: 256 }
        );
        let typo = set(&["netwrk.kind=dit"]).unwrap_err();
        assert!(typo.contains("netwrk"), "{typo}");
        // horizon 1 has no planned next state.
        let mut h1 = inv.clone();
        h1.horizon = 1;
        assert!(h1
            .validate()
            .unwrap_err()
            .to_string()
            .contains("horizon >= 2"));
        assert_eq!(base.action, ActionSource::Plan);
        assert!(serde_json::to_value(&base).unwrap().get("action").is_none());
    }
}
