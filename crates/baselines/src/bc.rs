//! BC(P): behaviour cloning conditioned on the preference (PEDA's `mlp_bc` with the
//! preference concatenated to the state, context 1): `a = tanh(MLP([s, ω]))`, MSE on the
//! data's normalised actions, AdamW. Batches are single steps drawn over the dataset
//! (trajectories weighted by length, as every fragment sampler here) and, optionally,
//! augmented by the same mixup as DiffMORL (paper Fig. 5).
//!
//! A run directory holds what the planner's does: `config.json`, `train_log.csv` and
//! `checkpoint.safetensors` (weights, Adam moments, and as metadata the configuration and
//! a description of the training data), written every `checkpoint_every` steps; `--resume`
//! continues bit-for-bit, since step s draws its batch from `(seed, s)` and seeds
//! libtorch's dropout generator with `(seed, s)`.

use std::path::Path;
use std::time::Instant;

use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{
    FragmentConfig, FragmentSampler, Normaliser, ReturnLabel, StateScaling,
};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::{DataError, Dataset, TrainingData};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::checkpoint::{self, Checkpoint, CheckpointParts, TrainOutcome, TrainProgress};
use diffmorl_nets::optim::Adam;
use diffmorl_nets::{Activation, Mlp, MlpConfig};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

use crate::BaselineError;

/// The `algo` name of BC(P) runs.
pub const ALGO: &str = "bc";

/// Hyper-parameters. Defaults (the `cpu` preset) use PEDA's network and optimiser (3 hidden
/// layers of 512, ReLU, dropout 0.1, AdamW lr 1e-4, weight decay 1e-3, batch 64;
/// `experiment.py` argparse defaults) with 5 000 steps; the `paper` preset trains PEDA's
/// 2 × 100 000 steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BcConfig {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Dropout after every hidden layer (training only).
    pub dropout: f64,
    /// Learning rate.
    pub learning_rate: f64,
    /// AdamW's decoupled weight decay.
    pub weight_decay: f64,
    /// Batch size before augmentation.
    pub batch_size: usize,
    /// Training steps.
    pub train_steps: usize,
    /// Augmentation of batches (mixup applies to ω, s, a with one λ per pair).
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

impl Default for BcConfig {
    fn default() -> Self {
        Self {
            hidden: vec![512, 512, 512],
            dropout: 0.1,
            learning_rate: 1e-4,
            weight_decay: 1e-3,
            batch_size: 64,
            train_steps: 5_000,
            augmentation: Augmentation::None,
            state_scaling: StateScaling::MinMax,
            checkpoint_every: 1_000,
            log_every: 100,
            seed: 0,
        }
    }
}

impl BcConfig {
    /// `cpu` (the defaults) or `paper` (PEDA's 200 000 steps).
    pub fn preset(name: &str) -> Result<Self, BaselineError> {
        match name {
            "cpu" => Ok(Self::default()),
            "paper" => Ok(Self {
                train_steps: 200_000,
                checkpoint_every: 10_000,
                ..Self::default()
            }),
            _ => Err(BaselineError::Config(format!(
                "unknown preset '{name}' (expected cpu or paper)"
            ))),
        }
    }

    /// Reads a config file (`.toml` or `.json`); missing keys take the defaults.
    pub fn from_file(path: &Path) -> Result<Self, BaselineError> {
        let cfg: Self =
            diffmorl_core::config::read_config_file(path).map_err(BaselineError::Config)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Applies `key=value` overrides (see `diffmorl_core::config::apply_overrides`).
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Self, BaselineError> {
        let cfg = diffmorl_core::config::apply_overrides(self, overrides)
            .map_err(BaselineError::Config)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks ranges that serde cannot.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::Config(m));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(format!(
                "hidden = {:?}: needs at least one non-zero width",
                self.hidden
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
        if self.batch_size == 0 || self.checkpoint_every == 0 || self.log_every == 0 {
            return bad("batch_size, checkpoint_every and log_every must be at least 1".into());
        }
        Ok(())
    }
}

/// What a BC(P) checkpoint records besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcMeta {
    /// Always [`ALGO`].
    pub algo: String,
    /// The exact configuration of the run.
    pub config: BcConfig,
    /// The training data.
    pub data: TrainingData,
}

fn build(cfg: &BcConfig, data: &TrainingData, vs: &nn::VarStore) -> Result<Mlp, BaselineError> {
    let mlp_cfg = MlpConfig::new(
        data.obs_dim + data.n_objectives,
        cfg.hidden.clone(),
        data.act_dim,
    )
    .with_activation(Activation::Relu)
    .with_dropout(cfg.dropout)
    .with_output_activation(Activation::Tanh);
    Ok(diffmorl_nets::with_seeded_init(
        splitmix64(cfg.seed),
        || Mlp::new(&vs.root(), &mlp_cfg),
    )?)
}

/// Trains BC(P) on `dataset` into `run_dir` (see the module docs for the directory and
/// resuming; `dataset_name` is recorded for provenance).
pub fn train(
    cfg: &BcConfig,
    dataset: &Dataset,
    dataset_name: &str,
    run_dir: &Path,
    resume: bool,
    device: Device,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, BaselineError> {
    cfg.validate()?;
    let previous: Option<Checkpoint<BcMeta>> = checkpoint::open_run(run_dir, resume)?;
    let meta = match &previous {
        Some(p) => {
            let mut same = p.meta.config.clone();
            same.train_steps = cfg.train_steps;
            if &same != cfg {
                return Err(BaselineError::Config(format!(
                    "--resume: the configuration differs from the one {} was trained with (only train_steps may change)",
                    p.path.display()
                )));
            }
            if p.meta.data.dataset_fingerprint != dataset.fingerprint() {
                return Err(BaselineError::Config(format!(
                    "--resume: the dataset differs from the one {} was trained on ({})",
                    p.path.display(),
                    p.meta.data.dataset_name
                )));
            }
            BcMeta {
                config: cfg.clone(),
                ..p.meta.clone()
            }
        }
        None => BcMeta {
            algo: ALGO.into(),
            config: cfg.clone(),
            data: TrainingData::describe(dataset, dataset_name, cfg.state_scaling)?,
        },
    };
    checkpoint::write_config(run_dir, &meta.config)?;
    let (o, u, n) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    // Horizon-1 fragments are single (s, a) rows with the trajectory's ω.
    let sampler = FragmentSampler::new(
        dataset,
        &meta.data.normaliser,
        FragmentConfig {
            horizon: 1,
            return_label: ReturnLabel::Trajectory,
        },
    )?;
    let mut vs = nn::VarStore::new(device);
    let mlp = build(cfg, &meta.data, &vs)?;
    let mut params: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    params.sort_by(|a, b| a.0.cmp(&b.0));
    let mut adam = Adam::new(params, cfg.learning_rate);
    adam.weight_decay = cfg.weight_decay;
    let (start, mut history) = match &previous {
        Some(p) => {
            p.load_into("model", &mut vs)?;
            checkpoint::restore_adam(p, &mut adam, device)?;
            (p.step, checkpoint::read_log(run_dir, p.step))
        }
        None => (0, Vec::new()),
    };
    let stream = SeedStream::new(cfg.seed, "bc-batch");
    let run_start = Instant::now();
    let mut window_start = Instant::now();
    let (mut window_loss, mut window_n) = (0.0, 0usize);
    let mut last_loss = f64::NAN;
    for step in start..cfg.train_steps {
        let mut rng = stream.rng(step as u64);
        let b = cfg
            .augmentation
            .apply(sampler.sample(cfg.batch_size, &mut rng), step, &mut rng);
        let rows = b.size as i64;
        let x = Tensor::from_slice(&b.x)
            .view([rows, (o + u) as i64])
            .to_device(device);
        let w = Tensor::from_slice(&b.preference)
            .view([rows, n as i64])
            .to_device(device);
        let s = x.narrow(1, 0, o as i64);
        let a = x.narrow(1, o as i64, u as i64);
        // Dropout draws from libtorch's global generator: seed it per step (under the
        // process-wide lock) so that a resumed run draws the same masks.
        let loss =
            diffmorl_nets::with_seeded_init(splitmix64(cfg.seed ^ splitmix64(step as u64)), || {
                let pred = mlp.forward(&Tensor::cat(&[s, w], 1), true);
                (pred - a).square().mean(Kind::Float)
            });
        adam.zero_grad();
        loss.backward();
        adam.step();
        let l = loss.double_value(&[]);
        if !l.is_finite() {
            return Err(BaselineError::Diverged(format!(
                "loss is {l} at step {step}; lower learning_rate"
            )));
        }
        window_loss += l;
        window_n += 1;
        let done = step + 1;
        if done % cfg.log_every == 0 || done == cfg.train_steps {
            last_loss = window_loss / window_n as f64;
            history.push((done, last_loss));
            on_progress(&TrainProgress {
                step: done,
                total: cfg.train_steps,
                loss: last_loss,
                steps_per_sec: window_n as f64 / window_start.elapsed().as_secs_f64().max(1e-9),
            });
            window_loss = 0.0;
            window_n = 0;
            window_start = Instant::now();
        }
        if done % cfg.checkpoint_every == 0 || done == cfg.train_steps {
            checkpoint::save(
                run_dir,
                &CheckpointParts {
                    step: done,
                    meta: &meta,
                    model: &vs,
                    ema: None,
                    adam: &adam,
                },
            )?;
            checkpoint::write_log(run_dir, &history)?;
        }
    }
    if start >= cfg.train_steps && previous.is_some() {
        last_loss = history.last().map(|h| h.1).unwrap_or(f64::NAN);
    }
    let ran = cfg.train_steps.saturating_sub(start);
    Ok(TrainOutcome {
        step: cfg.train_steps.max(start),
        final_loss: last_loss,
        steps_per_sec: ran as f64 / run_start.elapsed().as_secs_f64().max(1e-9),
        history,
    })
}

/// A trained BC(P) policy.
pub struct BehaviourCloning {
    _vs: nn::VarStore,
    mlp: Mlp,
    meta: BcMeta,
    norm: Normaliser,
    device: Device,
    prefs: Vec<Vec<f64>>,
}

impl BehaviourCloning {
    /// Loads the policy of a run directory (or checkpoint file).
    pub fn load(run: &Path, device: Device) -> Result<Self, BaselineError> {
        let ckpt: Checkpoint<BcMeta> = Checkpoint::load(run)?;
        if ckpt.meta.algo != ALGO {
            return Err(BaselineError::Config(format!(
                "{}: a '{}' checkpoint, not a BC(P) one",
                ckpt.path.display(),
                ckpt.meta.algo
            )));
        }
        let mut vs = nn::VarStore::new(device);
        let mlp = build(&ckpt.meta.config, &ckpt.meta.data, &vs)?;
        ckpt.load_into("model", &mut vs)?;
        Ok(Self {
            _vs: vs,
            mlp,
            norm: ckpt.meta.data.normaliser.clone(),
            meta: ckpt.meta,
            device,
            prefs: Vec::new(),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &BcMeta {
        &self.meta
    }
}

impl Agent for BehaviourCloning {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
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
        let mut input = vec![0f32; b * (o + n)];
        for (k, &i) in active.iter().enumerate() {
            let row = &mut input[k * (o + n)..(k + 1) * (o + n)];
            self.norm
                .normalise_obs_into(&obs[k * o..(k + 1) * o], &mut row[..o]);
            for (dst, &w) in row[o..].iter_mut().zip(&self.prefs[i]) {
                *dst = w as f32;
            }
        }
        let x = Tensor::from_slice(&input)
            .view([b as i64, (o + n) as i64])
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
}

/// Trains BC(P) in memory (no run directory) and returns the policy: for experiments
/// that need a policy but no files, such as the grid case study.
pub fn train_in_memory(
    cfg: &BcConfig,
    dataset: &Dataset,
    device: Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<BehaviourCloning, BaselineError> {
    let dir = tempfile::tempdir().map_err(|e| BaselineError::Config(e.to_string()))?;
    let run = dir.path().join("bc");
    train(cfg, dataset, "in-memory", &run, false, device, &mut |p| {
        progress(p.step, p.loss)
    })?;
    BehaviourCloning::load(&run, device)
}

impl From<DataError> for BaselineError {
    fn from(e: DataError) -> Self {
        BaselineError::Data(e)
    }
}
