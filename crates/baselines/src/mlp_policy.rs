//! The MLP-policy baselines of PEDA, one mechanism with a parameter ([`PolicyKind`]): BC
//! (`--algo bc-plain`, no preference: the sanity baseline), BC(P) (`--algo bc`,
//! `a = tanh(MLP([s, ω]))`) and MORvS(P) (`--algo morvs`, also conditioned on the average
//! future reward ḡ, PEDA's `use_max_rtg` target at evaluation, clamped to the training
//! labels' range). Both regress the data's normalised actions with MSE and AdamW, optionally
//! on mixup-augmented batches; runs resume bit for bit. Each input, target and deviation:
//! `docs/guide/methods/bc-morvs.md`.

use std::path::Path;

use diffmorl_core::memory::{Footprint, TaskShape, F32, TRAINED_PARAMETER_BYTES};
use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler, ReturnLabel};
use diffmorl_data::normaliser::Normaliser;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_nets::{estimate, Activation, Mlp, MlpConfig};
use diffmorl_train::checkpoint::{Checkpoint, TrainOutcome, TrainProgress};
use diffmorl_train::{DataSettings, TrainSettings};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

use crate::MethodError;
use diffmorl_core::config::RunConfig;
use diffmorl_train::{start_run, TrainRequest, TrainStep, Weights};

/// Which MLP-policy baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum PolicyKind {
    /// BC without the preference: input \[s\].
    Plain = 0,
    /// BC(P): input [s, ω].
    Bc = 1,
    /// MORvS(P): input [s, ω, ḡ].
    Rvs = 2,
}

impl PolicyKind {
    /// The `--algo` name: `bc-plain`, `bc` or `morvs`.
    pub const fn algo(self) -> &'static str {
        match self {
            PolicyKind::Plain => "bc-plain",
            PolicyKind::Bc => "bc",
            PolicyKind::Rvs => "morvs",
        }
    }

    /// The kind whose discriminant (`kind as u8`) is `k`, for code that names a kind in
    /// a const generic (a method's `fn` pointers).
    ///
    /// # Panics
    /// On a `k` that no kind has (a compile-time error in a const context).
    pub const fn from_discriminant(k: u8) -> Self {
        match k {
            0 => PolicyKind::Plain,
            1 => PolicyKind::Bc,
            2 => PolicyKind::Rvs,
            _ => panic!("no PolicyKind has this discriminant"),
        }
    }

    /// Every kind.
    pub const ALL: [PolicyKind; 3] = [PolicyKind::Plain, PolicyKind::Bc, PolicyKind::Rvs];

    /// The kind whose `--algo` name is `algo`.
    pub fn from_algo(algo: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.algo() == algo)
    }

    fn conditions_on_preference(self) -> bool {
        self != PolicyKind::Plain
    }

    fn conditions_on_return(self) -> bool {
        self == PolicyKind::Rvs
    }
}

/// Hyper-parameters. Defaults (the `cpu` preset) use PEDA's network and optimiser (3 hidden
/// layers of 512, ReLU, dropout 0.1, AdamW lr 1e-4, weight decay 1e-3, batch 64;
/// `experiment.py` argparse defaults) with 5 000 steps; the `paper` preset trains PEDA's
/// 2 × 100 000 steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MlpPolicyConfig {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Dropout after every hidden layer (training only).
    pub dropout: f64,
    /// Learning rate.
    pub learning_rate: f64,
    /// AdamW's decoupled weight decay.
    pub weight_decay: f64,
    /// The schedule: steps, batch size before augmentation, log and checkpoint intervals,
    /// seed.
    pub train: TrainSettings,
    /// Augmentation of batches (mixup applies to ω, s, a with one λ per pair) and state
    /// normalisation.
    pub data: DataSettings,
}

impl Default for MlpPolicyConfig {
    fn default() -> Self {
        Self {
            hidden: vec![512, 512, 512],
            dropout: 0.1,
            learning_rate: 1e-4,
            weight_decay: 1e-3,
            train: TrainSettings {
                steps: 5_000,
                batch_size: 64,
                log_every: 100,
                checkpoint_every: 1_000,
                seed: 0,
            },
            data: DataSettings::default(),
        }
    }
}

impl RunConfig for MlpPolicyConfig {
    type Error = MethodError;

    /// `cpu` (the defaults) or `paper` (PEDA's 200 000 steps).
    fn named_preset(name: &str) -> Option<Self> {
        match name {
            "cpu" => Some(Self::default()),
            "paper" => Some(Self {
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

    /// The MLP's parameters (with ω and the return condition as inputs) and activations
    /// over a batch with its augmentation, and the batch.
    fn footprint(&self, task: &TaskShape) -> Footprint {
        let (rows, batch) = self.data.augmentation.footprint_rows(self.train.batch_size);
        let hidden = format!("hidden = {:?}", self.hidden);
        let input = task.obs_dim + 2 * task.n_objectives;
        let mut f = Footprint::new();
        f.add(
            hidden.clone(),
            estimate::mlp_parameters(input, &self.hidden, task.act_dim)
                .saturating_mul(TRAINED_PARAMETER_BYTES),
        )
        .add(
            format!("{batch}, {hidden}"),
            estimate::mlp_activations(rows, &self.hidden).saturating_mul(F32),
        )
        .add(batch, Batch::bytes(rows, 1, task));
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
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("dropout = {} must be in [0, 1)", self.dropout));
        }
        use diffmorl_core::config::{check_range, MAX_LEARNING_RATE, MAX_WEIGHT_DECAY};
        check_range("learning_rate", self.learning_rate, true, MAX_LEARNING_RATE)
            .map_err(MethodError::from)?;
        check_range("weight_decay", self.weight_decay, false, MAX_WEIGHT_DECAY)
            .map_err(MethodError::from)?;
        Ok(())
    }
}

/// What an MLP-policy checkpoint records besides its weights: the configuration, the data
/// and [`MlpPolicyExtra`] (its `algo` is [`PolicyKind::algo`]).
pub type MlpPolicyMeta = diffmorl_train::RunMeta<MlpPolicyConfig, MlpPolicyExtra>;

/// What an MLP-policy run records besides its configuration and data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpPolicyExtra {
    /// Episode length T of the return condition (the longest trajectory of the data).
    pub horizon: usize,
    /// MORvS: per-objective range of the normalised ḡ labels seen in training; the
    /// evaluation condition is clamped to it (a target beyond the data asks the network to
    /// extrapolate its condition, which PEDA's decremented target does on tasks whose
    /// rewards are not stationary).
    #[serde(default)]
    pub condition_range: (Vec<f64>, Vec<f64>),
}

diffmorl_train::shared_settings!(MlpPolicyConfig);
impl diffmorl_train::MethodConfig for MlpPolicyConfig {}

impl PolicyKind {
    /// The baseline a run trained, by the `algo` its metadata records.
    pub fn of_run(meta: &MlpPolicyMeta) -> Result<PolicyKind, MethodError> {
        PolicyKind::from_algo(&meta.algo).ok_or_else(|| {
            MethodError::Config(format!(
                "a '{}' checkpoint, not an MLP-policy (bc-plain, bc, morvs) one",
                meta.algo
            ))
        })
    }

    /// The network's input width on `data`: the state, then the preference and the return
    /// condition where this baseline takes them.
    fn input_dim(self, data: &TrainingData) -> usize {
        let n = data.n_objectives;
        let n_pref = if self.conditions_on_preference() {
            n
        } else {
            0
        };
        data.obs_dim + n_pref + if self.conditions_on_return() { n } else { 0 }
    }
}

fn build(meta: &MlpPolicyMeta, kind: PolicyKind, vs: &nn::VarStore) -> Result<Mlp, MethodError> {
    let cfg = &meta.config;
    let mlp_cfg = MlpConfig::new(
        kind.input_dim(&meta.data),
        cfg.hidden.clone(),
        meta.data.act_dim,
    )
    .with_activation(Activation::Relu)
    .with_dropout(cfg.dropout)
    .with_output_activation(Activation::Tanh);
    Ok(diffmorl_nets::with_seeded_init(
        splitmix64(cfg.train.seed),
        || Mlp::new(&vs.root(), &mlp_cfg),
    )?)
}

/// Trains the `kind` baseline as `request` asks (see the module docs for the run
/// directory and resuming).
pub fn train(
    kind: PolicyKind,
    request: &TrainRequest<'_, MlpPolicyConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let (previous, meta) = start_run(request, kind.algo(), |_, _| {
        Ok::<_, MethodError>(MlpPolicyExtra {
            horizon: dataset.longest_trajectory(),
            condition_range: (Vec::new(), Vec::new()),
        })
    })?;
    let (o, u, n) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    // Horizon-1 fragments are single (s, a) rows with the trajectory's ω and (MORvS) ḡ.
    let sampler = FragmentSampler::new(
        dataset,
        &meta.data.normaliser,
        FragmentConfig::new(
            1,
            if kind.conditions_on_return() {
                ReturnLabel::AverageToGo {
                    horizon: meta.extra.horizon,
                }
            } else {
                ReturnLabel::Trajectory
            },
        ),
    )?;
    let mut meta = meta;
    if kind.conditions_on_return() {
        meta.extra.condition_range = sampler.label_range();
    }
    let mut vs = nn::VarStore::new(device);
    let mlp = build(&meta, kind, &vs)?;
    let mut adam = Adam::new(trainable_by_name(&vs, &[]), cfg.learning_rate);
    adam.weight_decay = cfg.weight_decay;
    let schedule = diffmorl_train::restore(previous.as_ref(), request, &mut vs, &mut [&mut adam])?;
    let mut learner = MlpPolicyStep {
        kind,
        cfg,
        sampler,
        mlp,
        vs,
        adam,
        stream: SeedStream::new(cfg.train.seed, "bc-batch"),
        dims: (o, u, n),
        device,
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// The optimisation step of BC(P) and MORvS(P): regress the data's action on the state,
/// the preference and (MORvS) the weighted return-to-go.
struct MlpPolicyStep<'a> {
    kind: PolicyKind,
    cfg: &'a MlpPolicyConfig,
    sampler: FragmentSampler,
    mlp: Mlp,
    vs: nn::VarStore,
    adam: Adam,
    stream: SeedStream,
    dims: (usize, usize, usize),
    device: Device,
}

impl TrainStep for MlpPolicyStep<'_> {
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let (cfg, device, (o, u, n)) = (self.cfg, self.device, self.dims);
        let mut rng = self.stream.rng(step as u64);
        let b = cfg.data.augmentation.apply(
            self.sampler.sample(cfg.train.batch_size, &mut rng),
            step,
            &mut rng,
        );
        let rows = b.size as i64;
        let x = Tensor::from_slice(&b.x)
            .view([rows, (o + u) as i64])
            .to_device(device);
        let w = Tensor::from_slice(&b.preference)
            .view([rows, n as i64])
            .to_device(device);
        let s = x.narrow(1, 0, o as i64);
        let a = x.narrow(1, o as i64, u as i64);
        let mut parts = vec![s];
        if self.kind.conditions_on_preference() {
            parts.push(w);
        }
        if self.kind.conditions_on_return() {
            parts.push(
                Tensor::from_slice(&b.ret)
                    .view([rows, n as i64])
                    .to_device(device),
            );
        }
        let input = Tensor::cat(&parts, 1);
        // Dropout draws from libtorch's global generator: seed it per step (under the
        // process-wide lock) so that a resumed run draws the same masks.
        let seed = splitmix64(cfg.train.seed ^ splitmix64(step as u64));
        let loss = diffmorl_nets::with_seeded_init(seed, || {
            let pred = self.mlp.forward(&input, true);
            (pred - a).square().mean(Kind::Float)
        });
        self.adam.zero_grad();
        loss.backward();
        self.adam.step();
        Ok(loss.double_value(&[]))
    }

    fn weights(&self) -> Weights<'_> {
        Weights::plain(&self.vs, &self.adam)
    }
}

/// A trained MLP-policy baseline (BC(P) or MORvS(P)) acting for a batch of preferences.
pub struct MlpPolicy {
    _vs: nn::VarStore,
    mlp: Mlp,
    meta: MlpPolicyMeta,
    kind: PolicyKind,
    norm: Normaliser,
    device: Device,
    prefs: Vec<Vec<f64>>,
    /// MORvS: Σ_{k<t} ω ⊙ r_k per environment.
    earned: Vec<Vec<f64>>,
    /// MORvS: steps taken per environment.
    steps: Vec<usize>,
}

impl MlpPolicy {
    /// Loads the policy of a run directory (or checkpoint file).
    pub fn load(run: &Path, device: Device) -> Result<Self, MethodError> {
        let ckpt: Checkpoint<MlpPolicyMeta> = diffmorl_train::load_run(
            run,
            &PolicyKind::ALL.map(PolicyKind::algo),
            "MLP-policy (bc-plain, bc, morvs)",
        )?;
        let kind = PolicyKind::of_run(&ckpt.meta)
            .map_err(|e| MethodError::Config(format!("{}: {e}", ckpt.path.display())))?;
        let mut vs = nn::VarStore::new(device);
        let mlp = build(&ckpt.meta, kind, &vs)?;
        ckpt.load_into("model", &mut vs)?;
        Ok(Self {
            _vs: vs,
            mlp,
            kind,
            norm: ckpt.meta.data.normaliser.clone(),
            meta: ckpt.meta,
            device,
            prefs: Vec::new(),
            earned: Vec::new(),
            steps: Vec::new(),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &MlpPolicyMeta {
        &self.meta
    }

    /// The return condition ḡ of environment `i` (raw units, per step): PEDA's
    /// `use_max_rtg` target averaged over the remaining steps,
    /// `(ω ⊙ R_max − Σ_{k<t} ω ⊙ r_k) / (T − t)`.
    fn average_target(&self, i: usize) -> Vec<f64> {
        let remaining = self.meta.extra.horizon.saturating_sub(self.steps[i]).max(1) as f64;
        self.prefs[i]
            .iter()
            .zip(&self.norm.r_max)
            .zip(&self.earned[i])
            .map(|((w, r), e)| (w * r - e) / remaining)
            .collect()
    }
}

impl Agent for MlpPolicy {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
        self.prefs = prefs.to_vec();
        let n = self.meta.data.n_objectives;
        self.earned = vec![vec![0.0; n]; prefs.len()];
        self.steps = vec![0; prefs.len()];
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let (o, n, u) = (
            self.meta.data.obs_dim,
            self.meta.data.n_objectives,
            self.meta.data.act_dim,
        );
        let d = self.kind.input_dim(&self.meta.data);
        let b = active.len();
        let mut input = vec![0f32; b * d];
        for (k, &i) in active.iter().enumerate() {
            let row = &mut input[k * d..(k + 1) * d];
            self.norm
                .normalise_obs_into(&obs[k * o..(k + 1) * o], &mut row[..o]);
            let mut at = o;
            if self.kind.conditions_on_preference() {
                for (dst, &w) in row[o..o + n].iter_mut().zip(&self.prefs[i]) {
                    *dst = w as f32;
                }
                at += n;
            }
            if self.kind.conditions_on_return() {
                let horizon = self.meta.extra.horizon as f64;
                let projected: Vec<f64> =
                    self.average_target(i).iter().map(|g| g * horizon).collect();
                let (lo, hi) = &self.meta.extra.condition_range;
                for (k, (dst, v)) in row[at..]
                    .iter_mut()
                    .zip(self.norm.normalise_return(&projected))
                    .enumerate()
                {
                    *dst = v.clamp(lo[k], hi[k]) as f32;
                }
            }
        }
        let x = Tensor::from_slice(&input)
            .view([b as i64, d as i64])
            .to_device(self.device);
        let a = tch::no_grad(|| self.mlp.forward(&x, false))
            .to_device(Device::Cpu)
            .contiguous()
            .view(-1);
        let a: Vec<f32> = Vec::<f32>::try_from(&a)?;
        Ok(a.chunks_exact(u)
            .flat_map(|r| self.norm.denormalise_action(r))
            .collect())
    }

    fn observe(&mut self, active: &[usize], rewards: &[f64]) {
        let n = self.meta.data.n_objectives;
        for (k, &i) in active.iter().enumerate() {
            for j in 0..n {
                self.earned[i][j] += self.prefs[i][j] * rewards[k * n + j];
            }
            self.steps[i] += 1;
        }
    }
}

/// Trains the `kind` baseline in a temporary run directory and returns the policy: for
/// experiments that need a policy but no files, such as the grid case study.
pub fn train_in_memory(
    kind: PolicyKind,
    cfg: &MlpPolicyConfig,
    dataset: &Dataset,
    device: Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<MlpPolicy, MethodError> {
    diffmorl_train::in_temporary_run(
        kind.algo(),
        |run| {
            let mut report = |p: &TrainProgress| progress(p.step, p.loss);
            let request = TrainRequest::new(cfg, dataset, run)
                .named("in-memory")
                .device(device);
            train(kind, &request, &mut report).map(drop)
        },
        |run| MlpPolicy::load(run, device),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_core::{PreferenceBounds, PreferenceSampler, SamplerKind};

    #[test]
    fn morvs_condition_is_pedas_decremented_average_target_clamped_to_the_labels() {
        let sampler =
            PreferenceSampler::new(SamplerKind::Uniform, PreferenceBounds::simplex(2)).unwrap();
        let policy = diffmorl_envs::behaviour_policy("MO-PointMass", 0.1).unwrap();
        let data = diffmorl_collect::collect(
            &diffmorl_collect::CollectConfig::new("MO-PointMass", 10, 0, sampler),
            policy.as_ref(),
            None,
            &|_| {},
        )
        .unwrap();
        let cfg = MlpPolicyConfig {
            hidden: vec![8],
            train: TrainSettings {
                steps: 2,
                ..MlpPolicyConfig::default().train
            },
            ..MlpPolicyConfig::default()
        };
        let mut p =
            train_in_memory(PolicyKind::Rvs, &cfg, &data, Device::Cpu, &mut |_, _| {}).unwrap();
        assert_eq!(p.meta().extra.horizon, 50);
        let (lo, hi) = p.meta().extra.condition_range.clone();
        assert!(lo.iter().zip(&hi).all(|(l, h)| l <= h) && lo.len() == 2);
        p.reset(&[vec![0.25, 0.75]], 0).unwrap();
        let r_max = p.norm.r_max.clone();
        let g0 = p.average_target(0);
        for k in 0..2 {
            let w = [0.25, 0.75][k];
            assert!((g0[k] - w * r_max[k] / 50.0).abs() < 1e-12);
        }
        p.observe(&[0], &[0.4, 0.8]);
        let g1 = p.average_target(0);
        assert!((g1[0] - (0.25 * r_max[0] - 0.25 * 0.4) / 49.0).abs() < 1e-12);
        assert!((g1[1] - (0.75 * r_max[1] - 0.75 * 0.8) / 49.0).abs() < 1e-12);
        assert_eq!(p.steps[0], 1);
    }
}
