//! DiffMORL's network at work: the training step `train` runs and one guided plan for a batch
//! of preferences, on a HalfCheetah-shaped problem (17 state, 6 action, 2 objectives).

use std::fmt;
use std::time::Instant;

use diffmorl_core::config::RunConfig;
use diffmorl_data::TrainingData;
use diffmorl_diffusion::{NoiseRng, SampleOptions};
use diffmorl_nets::Condition;
use diffmorl_planner::train::build_model;
use diffmorl_planner::{parse_device, PlannerConfig, TrainProfile};
use diffmorl_train::TrainStep;
use serde::Serialize;
use tch::{nn::VarStore, Kind, Tensor};

use crate::{median, BenchError};

const OBS: usize = 17;
const ACT: usize = 6;
const OBJ: usize = 2;

/// What `bench train` and `bench planner` time.
#[derive(Debug, Clone)]
pub struct NetworkOptions {
    /// Network size, a planner preset: `cpu` (dim 32, mults 1,2,4) or `paper` (dim 128, mults 1,4,8).
    pub size: String,
    /// Training batch before mixup (default: the preset's) or preferences planned (default 501).
    pub batch: Option<usize>,
    /// Planning horizon (default: the preset's).
    pub horizon: Option<usize>,
    /// Timed repetitions after one warm-up; the figure is the median.
    pub reps: usize,
    /// `cpu`, `cuda` or `cuda:N`.
    pub device: String,
    /// libtorch intra-op threads (`None`: libtorch's choice).
    pub threads: Option<i32>,
}

impl Default for NetworkOptions {
    fn default() -> Self {
        Self {
            size: "cpu".into(),
            batch: None,
            horizon: None,
            reps: 5,
            device: "cpu".into(),
            threads: None,
        }
    }
}

/// The median time of one call.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkReport {
    /// `train step` or `planner`.
    pub what: &'static str,
    /// The preset.
    pub size: String,
    /// Parameters of the network.
    pub parameters: i64,
    /// Training batch (before mixup) or preferences planned.
    pub batch: usize,
    /// Planning horizon.
    pub horizon: usize,
    /// The sampler (planner only).
    pub sampler: Option<String>,
    /// Median seconds per step or per plan.
    pub seconds: f64,
    /// The device name as given.
    pub device: String,
    /// Where the timed training steps spent their time (train step only).
    pub profile: Option<TrainProfile>,
}

fn setup(opts: &NetworkOptions) -> Result<(tch::Device, PlannerConfig, usize), BenchError> {
    if let Some(t) = opts.threads {
        tch::set_num_threads(t);
    }
    let device = parse_device(&opts.device)?;
    let mut cfg = PlannerConfig::preset(&opts.size)?;
    if let Some(h) = opts.horizon {
        cfg.horizon = h;
    }
    Ok((device, cfg, opts.reps.max(1)))
}

/// Times the step `train` runs (batch, mixup, condition dropout, loss, Adam, EMA) through the
/// learner's own [`TrainStep`], from a step at which the paper preset's EMA already averages.
pub fn train_step(opts: &NetworkOptions) -> Result<NetworkReport, BenchError> {
    let (device, mut cfg, reps) = setup(opts)?;
    let batch = opts.batch.unwrap_or(cfg.train.batch_size);
    cfg.train.batch_size = batch;
    let mut data = synthetic_dataset(64, 200)?;
    // A label for the run's provenance record; no environment is built from it.
    data.meta_mut().env_id = Some("synthetic (HalfCheetah-shaped)".into());
    let described = TrainingData::describe(&data, "synthetic", cfg.data.state_scaling)?;
    let mut learner = diffmorl_planner::train::learner(&cfg, &data, &described, device)?;
    let parameters = diffmorl_nets::num_parameters(learner.weights().model);
    let mut times = Vec::new();
    for step in 0..=reps {
        let t0 = Instant::now();
        learner.step(10_000 + step)?;
        if step > 0 {
            times.push(t0.elapsed().as_secs_f64());
        } else {
            learner.reset_profile();
        }
    }
    Ok(NetworkReport {
        what: "train step",
        size: opts.size.clone(),
        parameters,
        batch,
        horizon: cfg.horizon,
        sampler: None,
        seconds: median(times),
        device: opts.device.clone(),
        profile: Some(learner.profile()),
    })
}

/// Times one guided plan (both classifier-free-guidance branches, the preset's sampler) for
/// a batch of random preferences and states, up to the first actions on the CPU.
pub fn planner(opts: &NetworkOptions) -> Result<NetworkReport, BenchError> {
    let (device, cfg, reps) = setup(opts)?;
    let vs = VarStore::new(device);
    let (unet, diffusion) = build_model(&cfg, OBS, ACT, OBJ, &vs)?;
    let parameters = diffmorl_nets::num_parameters(&vs);
    let b = opts.batch.unwrap_or(501) as i64;
    let sample = SampleOptions {
        sampler: cfg.sampler,
        guidance: Some(cfg.guidance),
        temperature: cfg.temperature,
        ..SampleOptions::default()
    };
    let cond = Condition::new(
        Tensor::rand([b, OBJ as i64], (Kind::Float, device)),
        Tensor::rand([b, OBJ as i64], (Kind::Float, device)),
    );
    let state = Tensor::rand([b, OBS as i64], (Kind::Float, device)) * 2.0 - 1.0;
    let mut rng = NoiseRng::new(0, device);
    let mut times = Vec::new();
    for r in 0..=reps {
        let t0 = Instant::now();
        let x = diffusion.sample(
            unet.as_ref(),
            &cond,
            &state,
            cfg.horizon as i64,
            &sample,
            &mut rng,
        )?;
        let _ = Vec::<f32>::try_from(
            &x.select(1, 0)
                .narrow(1, OBS as i64, ACT as i64)
                .to_device(tch::Device::Cpu)
                .contiguous()
                .view(-1),
        )?;
        if r > 0 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    Ok(NetworkReport {
        what: "planner",
        size: opts.size.clone(),
        parameters,
        batch: b as usize,
        horizon: cfg.horizon,
        sampler: Some(format!("{:?}", cfg.sampler)),
        seconds: median(times),
        device: opts.device.clone(),
        profile: None,
    })
}

impl fmt::Display for NetworkReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = self.seconds;
        match &self.sampler {
            None => write!(
                f,
                "train step | size {} ({} params) | batch {} (+{} mixup) × horizon {} × {} channels | {:.1} ms/step | {:.2} steps/s | device {}",
                self.size,
                self.parameters,
                self.batch,
                self.batch / 2,
                self.horizon,
                OBS + ACT,
                t * 1e3,
                1.0 / t,
                self.device
            )
            .and_then(|()| match &self.profile {
                Some(p) if p.steps > 0 => {
                    let phases = p.phases();
                    let total: f64 = phases.iter().map(|(_, s)| s).sum();
                    write!(f, "\nphases (mean of {} steps):", p.steps)?;
                    for (i, (name, s)) in phases.iter().enumerate() {
                        write!(
                            f,
                            "{} {name} {:.1} ms ({:.1} %)",
                            if i == 0 { "" } else { "," },
                            1e3 * s / p.steps as f64,
                            100.0 * s / total
                        )?;
                    }
                    Ok(())
                }
                _ => Ok(()),
            }),
            Some(sampler) => write!(
                f,
                "planner | size {} ({} params) | {} preferences (batch {} with guidance) × horizon {} × {sampler} | {:.1} ms/plan | {:.0} decisions/s | device {}",
                self.size,
                self.parameters,
                self.batch,
                2 * self.batch,
                self.horizon,
                t * 1e3,
                self.batch as f64 / t,
                self.device
            ),
        }
    }
}

/// A synthetic HalfCheetah-shaped dataset (17 obs, 6 act, 2 objectives) for timing.
fn synthetic_dataset(n_traj: usize, steps: usize) -> Result<diffmorl_data::Dataset, BenchError> {
    use diffmorl_data::{DatasetBuilder, DatasetMeta, TrajectoryRef};
    let mut b = DatasetBuilder::new(DatasetMeta::new(OBS, ACT, OBJ));
    for i in 0..n_traj {
        let w = i as f64 / (n_traj - 1).max(1) as f64;
        let obs: Vec<f32> = (0..steps * OBS)
            .map(|k| ((k * 7 + i) % 13) as f32 * 0.1)
            .collect();
        let act: Vec<f32> = (0..steps * ACT)
            .map(|k| ((k + i) % 5) as f32 * 0.2 - 0.4)
            .collect();
        let rew: Vec<f64> = (0..steps).flat_map(|_| [w, 1.0 - w]).collect();
        let mut term = vec![false; steps];
        term[steps - 1] = true;
        b.push(TrajectoryRef {
            preference: &[w, 1.0 - w],
            observations: &obs,
            next_observations: &obs,
            actions: &act,
            raw_rewards: &rew,
            terminals: &term,
        })?;
    }
    Ok(b.finish()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(horizon: usize) -> NetworkOptions {
        NetworkOptions {
            batch: Some(2),
            horizon: Some(horizon),
            reps: 1,
            threads: Some(1),
            ..NetworkOptions::default()
        }
    }

    #[test]
    fn the_reports_carry_the_requested_batch_and_horizon() {
        let t = train_step(&small(4)).unwrap();
        assert_eq!((t.batch, t.horizon, t.sampler.as_deref()), (2, 4, None));
        assert!(t.seconds > 0.0 && t.parameters > 0);
        assert!(
            t.to_string().contains("batch 2 (+1 mixup) × horizon 4"),
            "{t}"
        );
        let p = planner(&small(4)).unwrap();
        assert_eq!((p.batch, p.horizon), (2, 4));
        assert!(
            p.to_string()
                .contains("2 preferences (batch 4 with guidance)"),
            "{p}"
        );
    }

    #[test]
    fn a_horizon_the_unet_cannot_halve_is_an_error_not_a_panic() {
        let e = planner(&small(6)).unwrap_err().to_string();
        assert!(e.contains("horizon 6"), "{e}");
    }
}
