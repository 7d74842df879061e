//! A test method, registered only under `cfg(test)`: one learned action for every state and
//! preference (the data's mean normalised action, fitted by Adam on MSE). It shows that a
//! method is one file and one `REGISTRY` line: this file is all of it, and through the
//! registry it trains in the one training loop, resumes bit for bit, is evaluated and
//! appears in an experiment's report with nothing else changed.

use std::path::Path;

use diffmorl_core::config::{check_range, RunConfig};
use diffmorl_core::memory::{Footprint, TaskShape};
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler, ReturnLabel};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_train::checkpoint::{Checkpoint, TrainOutcome, TrainProgress};
use diffmorl_train::MethodError;
use diffmorl_train::{
    start_run, DataSettings, MethodConfig, NoExtra, TrainRequest, TrainSettings, TrainStep, Weights,
};
use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use super::fns::{opened, MethodFns};

/// `--algo constant`.
pub static CONSTANT: MethodFns<ConstantConfig> = MethodFns {
    name: "constant",
    label: "Constant (test)",
    has_sampler: false,
    sampling_keys: &[],
    train,
    load: |run, device, _| {
        let p = ConstantPolicy::load(run, device)?;
        let data = p.meta.data.clone();
        Ok(opened(p, data))
    },
};

/// The configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantConfig {
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// The schedule (steps, rows per step, intervals, the seed of the batches).
    pub train: TrainSettings,
    /// The data settings (the state scaling is unused by the action and recorded with the
    /// data; batches are not augmented).
    pub data: DataSettings,
}

impl Default for ConstantConfig {
    fn default() -> Self {
        Self {
            learning_rate: 0.05,
            train: TrainSettings {
                steps: 40,
                batch_size: 32,
                log_every: 10,
                checkpoint_every: 20,
                seed: 0,
            },
            data: DataSettings::default(),
        }
    }
}

impl RunConfig for ConstantConfig {
    type Error = MethodError;

    fn named_preset(name: &str) -> Option<Self> {
        matches!(name, "cpu" | "paper").then(Self::default)
    }

    fn validate(&self) -> Result<(), MethodError> {
        self.train.validate()?;
        if self.data.augmentation != diffmorl_data::mixup::Augmentation::None {
            return Err(MethodError::Config(
                "data.augmentation: the constant policy trains on plain batches; expected none"
                    .into(),
            ));
        }
        check_range("learning_rate", self.learning_rate, true, 1.0).map_err(MethodError::from)
    }

    fn footprint(&self, task: &TaskShape) -> Footprint {
        let mut f = Footprint::new();
        f.add(
            format!("train.batch_size = {}", self.train.batch_size),
            Batch::bytes(self.train.batch_size, 1, task),
        );
        f
    }
}

/// The checkpoint's metadata: the configuration and the data, nothing besides.
pub type ConstantMeta = diffmorl_train::RunMeta<ConstantConfig>;

diffmorl_train::shared_settings!(ConstantConfig);
impl MethodConfig for ConstantConfig {}

fn train(
    request: &TrainRequest<'_, ConstantConfig>,
    progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let (previous, meta) = start_run(request, CONSTANT.name, |_, _| {
        Ok::<_, MethodError>(NoExtra {})
    })?;
    let sampler = FragmentSampler::new(
        dataset,
        &meta.data.normaliser,
        FragmentConfig::new(1, ReturnLabel::Trajectory),
    )?;
    let mut vs = nn::VarStore::new(device);
    let action = vs.root().zeros("action", &[meta.data.act_dim as i64]);
    let mut adam = Adam::new(trainable_by_name(&vs, &[]), cfg.learning_rate);
    let schedule = diffmorl_train::restore(previous.as_ref(), request, &mut vs, &mut [&mut adam])?;
    let mut step = ConstantStep {
        cfg,
        sampler,
        action,
        vs,
        adam,
        stream: SeedStream::new(cfg.train.seed, "constant-batch"),
        dims: (meta.data.obs_dim, meta.data.act_dim),
        device,
    };
    diffmorl_train::fit(&mut step, &meta, run_dir, schedule, progress)
}

struct ConstantStep<'a> {
    cfg: &'a ConstantConfig,
    sampler: FragmentSampler,
    action: Tensor,
    vs: nn::VarStore,
    adam: Adam,
    stream: SeedStream,
    dims: (usize, usize),
    device: Device,
}

impl TrainStep for ConstantStep<'_> {
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let (o, u) = self.dims;
        let mut rng = self.stream.rng(step as u64);
        let b = self.sampler.sample(self.cfg.train.batch_size, &mut rng);
        let x = Tensor::from_slice(&b.x)
            .view([b.size as i64, (o + u) as i64])
            .to_device(self.device);
        let a = x.narrow(1, o as i64, u as i64);
        let loss = (self.action.unsqueeze(0) - a).square().mean(Kind::Float);
        self.adam.zero_grad();
        loss.backward();
        self.adam.step();
        Ok(loss.double_value(&[]))
    }

    fn weights(&self) -> Weights<'_> {
        Weights::plain(&self.vs, &self.adam)
    }
}

/// The trained action, in the environment's units, for every environment.
struct ConstantPolicy {
    action: Vec<f64>,
    meta: ConstantMeta,
}

impl ConstantPolicy {
    fn load(run: &Path, _device: Device) -> Result<Self, MethodError> {
        let ckpt: Checkpoint<ConstantMeta> =
            diffmorl_train::load_run(run, &[CONSTANT.name], "constant-action")?;
        let normalised = Vec::<f32>::try_from(&ckpt.tensor("model", "action", Device::Cpu)?)?;
        Ok(Self {
            action: ckpt.meta.data.normaliser.denormalise_action(&normalised),
            meta: ckpt.meta,
        })
    }
}

impl Agent for ConstantPolicy {
    fn reset(&mut self, _: &[Vec<f64>], _: u64) -> Result<(), AgentError> {
        Ok(())
    }

    fn act(&mut self, active: &[usize], _: &[f64]) -> Result<Vec<f64>, AgentError> {
        Ok(active.iter().flat_map(|_| self.action.clone()).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::Algorithm;

    fn lqr_data() -> diffmorl_data::Dataset {
        diffmorl_collect::behaviour_dataset("MO-LQR-2obj", 20, 0.3, 0).unwrap()
    }

    #[test]
    fn the_test_method_trains_resumes_bit_for_bit_and_learns_the_mean_action() {
        let data = lqr_data();
        let dir = tempfile::tempdir().unwrap();
        let full = ConstantConfig::default();
        let half = ConstantConfig {
            train: TrainSettings {
                steps: 20,
                ..full.train.clone()
            },
            ..full.clone()
        };
        let (straight, resumed) =
            diffmorl_train::testing::straight_and_resumed(train, &full, &half, &data, dir.path());
        assert!(
            straight == resumed,
            "a resumed run differs from a straight one"
        );
        let p = ConstantPolicy::load(&dir.path().join("straight"), Device::Cpu).unwrap();
        // Per action dimension, the data's mean and range: the learned action is the mean
        // (MSE's minimiser) to within 5 % of the range after 40 Adam steps.
        let u = p.action.len();
        let actions = data.actions();
        for (k, learned) in p.action.iter().enumerate() {
            let column: Vec<f64> = actions
                .iter()
                .skip(k)
                .step_by(u)
                .map(|&a| f64::from(a))
                .collect();
            let mean = column.iter().sum::<f64>() / column.len() as f64;
            let (lo, hi) = column
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &a| {
                    (l.min(a), h.max(a))
                });
            eprintln!("dim {k}: learned {learned:.4}, mean {mean:.4}, range {lo:.3}..{hi:.3}");
            assert!(
                (learned - mean).abs() < 0.05 * (hi - lo),
                "dim {k}: learned {learned}, mean {mean}"
            );
        }
        assert_eq!(
            Algorithm::parse("constant").unwrap().label(),
            "Constant (test)"
        );
    }

    #[test]
    fn the_test_method_runs_as_an_experiment_cell_and_appears_in_the_report() {
        let dir = tempfile::tempdir().unwrap();
        let toml = dir.path().join("constant.toml");
        std::fs::write(
            &toml,
            r#"
name = "constant-test"
seeds = [1]

[eval]
prefs = 5
seeds = 1

[[dataset]]
name = "lqr"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 20, seed = 0, noise = 0.3 }

[[algorithm]]
algo = "constant"
"#,
        )
        .unwrap();
        let cfg = crate::experiment::ExperimentConfig::from_file(&toml).unwrap();
        let out = dir.path().join("out");
        let opts = crate::experiment::RunOptions {
            jobs: 1,
            only: Vec::new(),
            device: Device::Cpu,
            device_name: "cpu".into(),
        };
        crate::experiment::run(&cfg, &out, &opts, &|_| {}).unwrap();
        let cells = crate::report::collect_cells(std::slice::from_ref(&out)).unwrap();
        assert_eq!(cells.len(), 1);
        let written =
            crate::report::write_report(&cells, &dir.path().join("report"), false).unwrap();
        let tables = std::fs::read_to_string(written.markdown).unwrap();
        assert!(tables.contains("Constant (test)"), "{tables}");
    }
}
