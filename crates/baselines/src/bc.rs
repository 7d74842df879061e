//! BC(P): behaviour cloning conditioned on the preference (PEDA's `mlp_bc` with the
//! preference concatenated to the state, context 1): a = tanh(MLP([s, ω])), MSE on the
//! data's normalised actions, AdamW. Batches are single steps drawn uniformly over the
//! dataset and, optionally, augmented by the same mixup as DiffMORL (paper Fig. 5).

use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{
    FragmentConfig, FragmentSampler, Normaliser, ReturnLabel, StateScaling,
};
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::{DataError, Dataset};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::{Activation, Mlp, MlpConfig};
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

/// Hyper-parameters (PEDA defaults: 3 hidden layers of 512, ReLU, dropout 0.1, lr 1e-4,
/// weight decay 1e-3, batch 64).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BcConfig {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Dropout.
    pub dropout: f64,
    /// Learning rate.
    pub learning_rate: f64,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// Batch size before augmentation.
    pub batch_size: usize,
    /// Training steps.
    pub train_steps: usize,
    /// Augmentation of batches (mixup applies to ω, s, a with one λ per pair).
    pub augmentation: Augmentation,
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
            train_steps: 100_000,
            augmentation: Augmentation::None,
            seed: 0,
        }
    }
}

/// A trained BC(P) policy.
pub struct BehaviourCloning {
    _vs: nn::VarStore,
    mlp: Mlp,
    norm: Normaliser,
    obs_dim: usize,
    act_dim: usize,
    device: Device,
    prefs: Vec<Vec<f64>>,
}

impl BehaviourCloning {
    /// Trains on `dataset`; `progress` receives (step, loss) every 100 steps.
    pub fn train(
        cfg: &BcConfig,
        dataset: &Dataset,
        device: Device,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Result<Self, DataError> {
        let m = dataset.meta();
        let (o, u, n) = (m.obs_dim, m.act_dim, m.n_objectives);
        let norm = Normaliser::fit(dataset, StateScaling::MinMax);
        // Horizon-1 fragments are single (s, a) rows with the trajectory's ω.
        let sampler = FragmentSampler::new(
            dataset,
            &norm,
            FragmentConfig {
                horizon: 1,
                return_label: ReturnLabel::Trajectory,
            },
        )?;
        let vs = nn::VarStore::new(device);
        let mlp_cfg = MlpConfig::new(o + n, cfg.hidden.clone(), u)
            .with_activation(Activation::Relu)
            .with_dropout(cfg.dropout)
            .with_output_activation(Activation::Tanh);
        let mlp = diffmorl_nets::with_seeded_init(cfg.seed, || Mlp::new(&vs.root(), &mlp_cfg))
            .map_err(|e| DataError::Argument(e.to_string()))?;
        let mut opt = nn::AdamW {
            wd: cfg.weight_decay,
            ..Default::default()
        }
        .build(&vs, cfg.learning_rate)
        .map_err(|e| DataError::Argument(e.to_string()))?;
        let stream = SeedStream::new(cfg.seed, "bc-batch");
        for step in 0..cfg.train_steps {
            let mut rng = stream.rng(step as u64);
            let b =
                cfg.augmentation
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
            let pred = mlp.forward(&Tensor::cat(&[s, w], 1), true);
            let loss = (pred - a).square().mean(Kind::Float);
            opt.backward_step(&loss);
            if (step + 1) % 100 == 0 {
                progress(step + 1, loss.double_value(&[]));
            }
        }
        Ok(Self {
            _vs: vs,
            mlp,
            norm,
            obs_dim: o,
            act_dim: u,
            device,
            prefs: Vec::new(),
        })
    }
}

impl Agent for BehaviourCloning {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
        self.prefs = prefs.to_vec();
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let (o, b) = (self.obs_dim, active.len());
        let n = self.prefs.first().map(|p| p.len()).unwrap_or(0);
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
        Ok(a.chunks_exact(self.act_dim)
            .flat_map(|r| self.norm.denormalise_action(r))
            .collect())
    }
}
