//! Training (paper Alg. 1): fragments → augmentation → classifier-free ε-loss → Adam → EMA
//! (plus, with `action.kind = inverse_dynamics`, the inverse-dynamics loss on the drawn
//! fragments, in the same Adam step).
//!
//! Every random choice of step s derives from `(seed, s)`: the batch and its mixup from
//! stream s of `SeedStream(seed, "batch")`, the diffusion noise, steps and condition
//! dropout from a [`NoiseRng`] seeded with `(seed, s)`. A run resumed from a checkpoint
//! at step s therefore continues exactly as if it had not stopped.

use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler};
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_diffusion::{DiffusionConfig, Ema, GaussianDiffusion, NoiseRng};
use diffmorl_nets::dit::{ConditionedDit, DitConfig, PreferenceReturnEncoder};
use diffmorl_nets::inverse_dynamics::InvDynamics;
use diffmorl_nets::{Condition, Denoiser, TemporalUnet};
use tch::{nn::VarStore, Device, Kind, Tensor};

use crate::checkpoint::ALGO;
use crate::config::{ActionSource, Network};
use crate::{MethodError, PlannerConfig};
use diffmorl_nets::optim::Adam;
use diffmorl_train::{start_run, AdamRef, NoExtra, TrainRequest, TrainStep, Weights};
use serde::Serialize;
use std::time::Instant;

pub use diffmorl_train::checkpoint::{LossLog, TrainOutcome, TrainProgress};

/// The denoising network of a planner (the configuration's [`Network`]).
pub type PlannerNetwork = Box<dyn Denoiser + Send>;

/// The network and diffusion process of `cfg` for a task with these dimensions.
pub fn build_model(
    cfg: &PlannerConfig,
    obs_dim: usize,
    act_dim: usize,
    n_objectives: usize,
    vs: &VarStore,
) -> Result<(PlannerNetwork, GaussianDiffusion), MethodError> {
    let net: PlannerNetwork = match cfg.network {
        Network::Unet => {
            let unet_cfg = cfg.unet(obs_dim, act_dim, n_objectives);
            Box::new(TemporalUnet::new(&vs.root(), &unet_cfg)?)
        }
        Network::Dit {
            emb_dim,
            d_model,
            n_heads,
            depth,
        } => {
            let dit = DitConfig {
                x_dim: (obs_dim + act_dim) as i64,
                emb_dim: emb_dim as i64,
                d_model: d_model as i64,
                n_heads: n_heads as i64,
                depth: depth as i64,
            };
            let root = vs.root();
            let condition = PreferenceReturnEncoder::new(
                &(&root / "condition"),
                n_objectives as i64,
                dit.emb_dim,
            );
            Box::new(ConditionedDit::new(&root, dit, condition))
        }
    };
    let mut dcfg = DiffusionConfig::new(obs_dim as i64, act_dim as i64);
    dcfg.n_steps = cfg.diffusion_steps;
    dcfg.action_weight = cfg.action_weight;
    dcfg.cond_drop_prob = cfg.cond_drop_prob;
    dcfg.prediction = cfg.prediction;
    let diffusion = GaussianDiffusion::new(dcfg, vs.device())?;
    Ok((net, diffusion))
}

/// The inverse-dynamics model of `cfg` under `invdyn` (`None` when the plan's own action
/// is executed). Built after the denoising network, so the network's initialisation does
/// not depend on it.
pub fn build_inverse_dynamics(
    cfg: &PlannerConfig,
    obs_dim: usize,
    act_dim: usize,
    vs: &VarStore,
) -> Option<InvDynamics> {
    match cfg.action {
        ActionSource::Plan => None,
        ActionSource::InverseDynamics { hidden } => Some(InvDynamics::new(
            &(vs.root() / "invdyn"),
            obs_dim as i64,
            act_dim as i64,
            hidden as i64,
        )),
    }
}

/// The inverse-dynamics loss on the first `rows` fragments of `x` (`[B, H, obs + act]`,
/// normalised): mean squared error of the predicted a_0 from (s_0, s_1) over the fragments
/// whose row 1 is real (`mask`).
fn inverse_dynamics_loss(
    invdyn: &InvDynamics,
    x: &Tensor,
    mask: &Tensor,
    rows: i64,
    obs_dim: i64,
) -> Tensor {
    let x = x.narrow(0, 0, rows);
    let act_dim = x.size()[2] - obs_dim;
    let s0 = x.select(1, 0).narrow(1, 0, obs_dim);
    let s1 = x.select(1, 1).narrow(1, 0, obs_dim);
    let a0 = x.select(1, 0).narrow(1, obs_dim, act_dim);
    let real = mask.narrow(0, 0, rows).select(1, 1).to_kind(Kind::Float);
    let per_row = (invdyn.forward(&s0, &s1) - a0)
        .square()
        .mean_dim(1, false, Kind::Float);
    (per_row * &real).sum(Kind::Float) / real.sum(Kind::Float).clamp_min(1.0)
}

/// Tensors of a batch: (x [B,H,C], row mask [B,H], condition with the return kept).
pub fn batch_tensors(b: &Batch, device: Device) -> (Tensor, Tensor, Condition) {
    let (n, h, c, k) = (
        b.size as i64,
        b.horizon as i64,
        b.channels() as i64,
        b.n_objectives as i64,
    );
    let x = Tensor::from_slice(&b.x).view([n, h, c]).to_device(device);
    let mask = Tensor::from_slice(&b.mask).view([n, h]).to_device(device);
    let cond = Condition::new(
        Tensor::from_slice(&b.preference)
            .view([n, k])
            .to_device(device),
        Tensor::from_slice(&b.weighted_return())
            .view([n, k])
            .to_device(device),
    );
    (x, mask, cond)
}

/// Trains a DiffMORL planner as `request` asks.
///
/// A new run refuses an existing run directory that holds a checkpoint; `request.resume`
/// continues from it (the configuration must be the same except `train.steps`, and the
/// dataset must be the same).
pub fn train(
    request: &TrainRequest<'_, PlannerConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    // The data's quality per preference is recorded for `support.min_utility`, which
    // evaluation may set whatever the training configuration says.
    let (previous, meta) = start_run(request, ALGO, |_, data| {
        *data = data.clone().with_preference_quality(dataset);
        Ok::<_, MethodError>(NoExtra {})
    })?;

    let mut learner = build_learner(cfg, dataset, &meta.data, device)?;
    let l = &mut learner;
    let schedule = restore_with_average(
        previous.as_ref(),
        previous.as_ref(),
        request,
        (&mut l.vs, &mut l.ema, &mut l.adam),
    )?;
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// Where a learner's steps spent their wall time, summed over the steps since it was built.
/// The phases are timed on the host: on the CPU they are the work itself, on CUDA the
/// kernels run asynchronously and only the sum is meaningful.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TrainProfile {
    /// Steps timed.
    pub steps: usize,
    /// The batch: drawing the fragments, mixup and the batch tensors.
    pub batch_s: f64,
    /// The loss: condition dropout, noising and the network's forward pass.
    pub forward_s: f64,
    /// Zeroing the gradients and back-propagation.
    pub backward_s: f64,
    /// Adam's update.
    pub adam_s: f64,
    /// The EMA's update.
    pub ema_s: f64,
}

impl TrainProfile {
    /// The phases by name, in the order a step runs them, with their seconds.
    pub fn phases(&self) -> [(&'static str, f64); 5] {
        [
            ("batch", self.batch_s),
            ("forward", self.forward_s),
            ("backward", self.backward_s),
            ("Adam", self.adam_s),
            ("EMA", self.ema_s),
        ]
    }
}

/// Seconds since `clock`, which restarts.
fn lap(clock: &mut Instant) -> f64 {
    let now = Instant::now();
    let s = now.duration_since(*clock).as_secs_f64();
    *clock = now;
    s
}

/// One optimisation step of a planner's run on `loss`: Adam, then the EMA after step
/// `step`. Returns the loss to log. Given a profile and a clock started when the loss was
/// complete, the phases' times go into the profile, which counts the step.
pub(crate) fn descend(
    loss: &Tensor,
    (adam, ema, vs): (&mut Adam, &mut Ema, &VarStore),
    step: usize,
    mut profile: Option<(&mut TrainProfile, &mut Instant)>,
) -> Result<f64, MethodError> {
    let mut record = |phase: fn(&mut TrainProfile) -> &mut f64| {
        if let Some((p, clock)) = profile.as_mut() {
            *phase(p) += lap(clock);
        }
    };
    adam.zero_grad();
    loss.backward();
    record(|p| &mut p.backward_s);
    adam.step();
    record(|p| &mut p.adam_s);
    ema.step(step, vs)?;
    record(|p| &mut p.ema_s);
    if let Some((p, _)) = profile {
        p.steps += 1;
    }
    Ok(loss.double_value(&[]))
}

/// The resume head of a planner's run: the EMA restarts from `average`'s saved average
/// (when given; it is built from the store's weights), then a resumed run's live weights
/// and Adam moments are restored from `previous`. Returns the run's schedule.
pub(crate) fn restore_with_average(
    previous: Option<&crate::Checkpoint>,
    average: Option<&crate::Checkpoint>,
    request: &TrainRequest<'_, PlannerConfig>,
    (vs, ema, adam): (&mut VarStore, &mut Ema, &mut Adam),
) -> Result<diffmorl_train::Schedule, MethodError> {
    if let Some(a) = average {
        a.load_into("ema", vs)?;
        *ema = Ema::new(vs, request.config.ema.clone())?;
    }
    Ok(diffmorl_train::restore(previous, request, vs, &mut [adam])?)
}

/// A new DiffMORL learner for `cfg` on `dataset` (described by `data`): freshly
/// initialised weights, Adam and EMA. [`train`] runs it in a run directory; `diffmorl
/// bench train` times its [`TrainStep::step`], so the benchmark measures the step that
/// training runs.
pub fn learner<'a>(
    cfg: &'a PlannerConfig,
    dataset: &Dataset,
    data: &TrainingData,
    device: Device,
) -> Result<DiffmorlStep<'a>, MethodError> {
    build_learner(cfg, dataset, data, device)
}

fn build_learner<'a>(
    cfg: &'a PlannerConfig,
    dataset: &Dataset,
    data: &TrainingData,
    device: Device,
) -> Result<DiffmorlStep<'a>, MethodError> {
    let sampler = FragmentSampler::new(
        dataset,
        &data.normaliser,
        FragmentConfig::new(cfg.horizon, cfg.return_label),
    )?;
    let vs = VarStore::new(device);
    let (unet, diffusion, invdyn) =
        diffmorl_nets::with_seeded_init(splitmix64(cfg.train.seed), || {
            let (unet, diffusion) =
                build_model(cfg, data.obs_dim, data.act_dim, data.n_objectives, &vs)?;
            let invdyn = build_inverse_dynamics(cfg, data.obs_dim, data.act_dim, &vs);
            Ok::<_, MethodError>((unet, diffusion, invdyn))
        })?;
    let adam = Adam::new(
        diffmorl_nets::optim::trainable_by_name(&vs, &[]),
        cfg.learning_rate,
    );
    let ema = Ema::new(&vs, cfg.ema.clone())?;
    Ok(DiffmorlStep {
        cfg,
        sampler,
        unet,
        diffusion,
        invdyn,
        obs_dim: data.obs_dim as i64,
        vs,
        adam,
        ema,
        batch_stream: SeedStream::new(cfg.train.seed, "batch"),
        device,
        profile: TrainProfile::default(),
    })
}

/// DiffMORL's optimisation step (Alg. 1): a batch and its mixup, classifier-free return
/// dropout, the denoising loss, Adam, then the EMA. Built by [`learner`]; run by
/// [`TrainStep::step`].
pub struct DiffmorlStep<'a> {
    cfg: &'a PlannerConfig,
    sampler: FragmentSampler,
    unet: PlannerNetwork,
    diffusion: GaussianDiffusion,
    invdyn: Option<InvDynamics>,
    obs_dim: i64,
    vs: VarStore,
    adam: Adam,
    ema: Ema,
    batch_stream: SeedStream,
    device: Device,
    profile: TrainProfile,
}

impl DiffmorlStep<'_> {
    /// Where the steps since the learner was built (or since [`Self::reset_profile`])
    /// spent their time.
    pub fn profile(&self) -> TrainProfile {
        self.profile
    }

    /// Starts the profile again, e.g. after warm-up steps.
    pub fn reset_profile(&mut self) {
        self.profile = TrainProfile::default();
    }
}

impl TrainStep for DiffmorlStep<'_> {
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let cfg = self.cfg;
        let mut clock = Instant::now();
        let mut rng = self.batch_stream.rng(step as u64);
        let batch = cfg.data.augmentation.apply(
            self.sampler.sample(cfg.train.batch_size, &mut rng),
            step,
            &mut rng,
        );
        let (x, mask, cond) = batch_tensors(&batch, self.device);
        self.profile.batch_s += lap(&mut clock);
        let mut noise = NoiseRng::new(
            splitmix64(cfg.train.seed ^ splitmix64(step as u64)),
            self.device,
        );
        let cond = self.diffusion.drop_return_condition(&cond, &mut noise);
        let mut loss = self
            .diffusion
            .loss(self.unet.as_ref(), &x, &cond, &mask, &mut noise)?;
        if let Some(invdyn) = &self.invdyn {
            // Only the drawn fragments: mixed ones are not transitions of the task.
            let drawn = cfg.train.batch_size.min(batch.size) as i64;
            loss += inverse_dynamics_loss(invdyn, &x, &mask, drawn, self.obs_dim);
        }
        self.profile.forward_s += lap(&mut clock);
        descend(
            &loss,
            (&mut self.adam, &mut self.ema, &self.vs),
            step,
            Some((&mut self.profile, &mut clock)),
        )
    }

    fn weights(&self) -> Weights<'_> {
        Weights::with_ema(&self.vs, self.ema.shadow(), AdamRef::Borrowed(&self.adam))
    }
}
