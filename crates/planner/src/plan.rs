//! Planning (paper Alg. 2, eq. 8): for every environment of the batch, sample a fragment
//! from noise with the current state inpainted at each step and guidance towards
//! ω ⊙ (target · 1), execute its first action, observe, replan.

use std::cell::Cell;
use std::path::Path;
use std::time::{Duration, Instant};

use diffmorl_diffusion::{GaussianDiffusion, NoiseRng, SampleOptions, Sampler};
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::inverse_dynamics::InvDynamics;
use diffmorl_nets::{Condition, Denoiser};
use serde::Serialize;
use tch::{nn::VarStore, Device, Tensor};

use crate::checkpoint::{self, PlannerMeta};
use crate::config::{PreferenceSupport, ReturnTarget};
use crate::train::{build_inverse_dynamics, build_model, PlannerNetwork};
use crate::MethodError;

/// A trained DiffMORL planner (EMA weights), usable as an evaluation [`Agent`].
pub struct DiffmorlPlanner {
    pub(crate) meta: PlannerMeta,
    _vs: VarStore,
    pub(crate) unet: PlannerNetwork,
    pub(crate) diffusion: GaussianDiffusion,
    /// The inverse-dynamics model when the configuration's `action` asks for it.
    invdyn: Option<InvDynamics>,
    opts: SampleOptions,
    target_return: f64,
    return_target: ReturnTarget,
    support: PreferenceSupport,
    /// The range `support` plans in (the data's, or its reliable part under
    /// `min_utility`), found once when the support is set rather than at every plan.
    planning_region: diffmorl_core::PreferenceRegion,
    pub(crate) device: Device,
    prefs: Vec<Vec<f64>>,
    /// Optional normalised return target per environment of the batch.
    targets: Option<Vec<Vec<f64>>>,
    rng: NoiseRng,
    profile: PlanProfile,
    /// The second state of each plan of the last batch (raw units, `B × obs_dim`), when
    /// the horizon has one.
    planned_next: Option<Vec<f64>>,
}

/// Where a planner's time went, summed over its plans since it was loaded or
/// [`DiffmorlPlanner::reset_profile`] (`diffmorl bench eval` prints the shares). On the CPU
/// every libtorch operation has finished when it returns, so wall-clock spans are the
/// phases' costs; on CUDA, work queued in one phase may be waited for in a later one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PlanProfile {
    /// Plans made (one per decision of the batch).
    pub plans: usize,
    /// Network evaluations.
    pub network_calls: usize,
    /// Normalising the observations and building the preference and return rows (host).
    pub normalise_s: f64,
    /// Building the condition and state tensors (and moving them to the device).
    pub condition_s: f64,
    /// The denoising network's forward passes.
    pub network_s: f64,
    /// The rest of sampling: initial noise, guidance's stacking and combination, x̂_0,
    /// clipping, the solver's update and inpainting.
    pub sampler_s: f64,
    /// Taking the first action (or the inverse-dynamics model's), moving it to the host
    /// and de-normalising it.
    pub actions_s: f64,
}

/// A network whose forward passes are timed.
struct Timed<'a> {
    inner: &'a dyn Denoiser,
    spent: Cell<Duration>,
    calls: Cell<usize>,
}

impl Denoiser for Timed<'_> {
    fn denoise(&self, x_t: &Tensor, t: &Tensor, cond: &Condition, train: bool) -> Tensor {
        let start = Instant::now();
        let out = self.inner.denoise(x_t, t, cond, train);
        self.spent.set(self.spent.get() + start.elapsed());
        self.calls.set(self.calls.get() + 1);
        out
    }
}

/// The range planning under `support` projects into: the data's preference range, or
/// under `min_utility > 0` its reliable part. A run recorded before the data's quality
/// existed has none and plans in the whole range ([`DiffmorlPlanner::support_note`] says
/// so).
fn planning_region(
    data: &diffmorl_data::TrainingData,
    support: PreferenceSupport,
) -> diffmorl_core::PreferenceRegion {
    match support {
        PreferenceSupport::Nearest { min_utility, .. } if min_utility > 0.0 => data
            .reliable_region(min_utility)
            .unwrap_or_else(|| data.region.clone()),
        _ => data.region.clone(),
    }
}

impl DiffmorlPlanner {
    /// Loads the planner of a run directory (or checkpoint file) onto `device`.
    pub fn load(run: &Path, device: Device) -> Result<Self, MethodError> {
        Self::from_checkpoint(&checkpoint::load(run)?, device)
    }

    /// The planner of a checkpoint already read (its EMA weights) on `device`.
    pub fn from_checkpoint(
        ckpt: &checkpoint::Checkpoint,
        device: Device,
    ) -> Result<Self, MethodError> {
        let meta = ckpt.meta.clone();
        let mut vs = VarStore::new(device);
        let (unet, diffusion) = build_model(
            &meta.config,
            meta.data.obs_dim,
            meta.data.act_dim,
            meta.data.n_objectives,
            &vs,
        )?;
        let invdyn =
            build_inverse_dynamics(&meta.config, meta.data.obs_dim, meta.data.act_dim, &vs);
        ckpt.load_into("ema", &mut vs)?;
        vs.freeze();
        let opts = SampleOptions {
            sampler: meta.config.sampler,
            guidance: Some(meta.config.guidance),
            temperature: meta.config.temperature,
            ..SampleOptions::default()
        };
        Ok(Self {
            target_return: meta.config.target_return,
            return_target: meta.config.return_target,
            support: meta.config.support,
            planning_region: planning_region(&meta.data, meta.config.support),
            meta,
            _vs: vs,
            unet,
            diffusion,
            invdyn,
            opts,
            device,
            prefs: Vec::new(),
            targets: None,
            rng: NoiseRng::new(0, device),
            profile: PlanProfile::default(),
            planned_next: None,
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &PlannerMeta {
        &self.meta
    }

    /// Overrides the sampler and guidance scale recorded at training.
    pub fn set_sampling(
        &mut self,
        sampler: Option<Sampler>,
        guidance: Option<f64>,
        temperature: Option<f64>,
    ) -> Result<(), MethodError> {
        if let Some(t) = temperature {
            if !(t.is_finite() && t >= 0.0) {
                return Err(MethodError::Config(format!("temperature {t} must be >= 0")));
            }
            self.opts.temperature = t;
        }
        if let Some(s) = sampler {
            s.timesteps(self.meta.config.diffusion_steps)?;
            self.opts.sampler = s;
        }
        if let Some(w) = guidance {
            self.opts.guidance = Some(w);
        }
        Ok(())
    }

    /// The inverse-dynamics model's action (raw units) between the raw states `obs` and
    /// `next_obs` (`obs_dim` values each), or `None` when this planner executes its plans'
    /// own actions. For diagnostics: how well the model recovers recorded actions.
    pub fn inverse_dynamics_action(
        &self,
        obs: &[f64],
        next_obs: &[f64],
    ) -> Result<Option<Vec<f64>>, MethodError> {
        let Some(invdyn) = &self.invdyn else {
            return Ok(None);
        };
        let o = self.meta.data.obs_dim;
        if obs.len() != o || next_obs.len() != o {
            return Err(MethodError::Config(format!(
                "inverse_dynamics_action needs two states of obs_dim {o} values (got {} and {})",
                obs.len(),
                next_obs.len()
            )));
        }
        let norm = |x: &[f64]| {
            let mut out = vec![0f32; o];
            self.meta.data.normaliser.normalise_obs_into(x, &mut out);
            Tensor::from_slice(&out)
                .view([1, o as i64])
                .to_device(self.device)
        };
        let a = invdyn
            .forward(&norm(obs), &norm(next_obs))
            .to_device(Device::Cpu)
            .view(-1);
        let a: Vec<f32> = Vec::<f32>::try_from(&a)?;
        Ok(Some(self.meta.data.normaliser.denormalise_action(&a)))
    }

    /// The target normalised return: planning conditions on ω ⊙ (target · 1).
    pub fn target_return(&self) -> f64 {
        self.target_return
    }

    /// The return target's shape and the treatment of preferences outside the data's
    /// range in use (the run's own unless [`Self::set_conditioning`] replaced them).
    pub fn conditioning(&self) -> (ReturnTarget, PreferenceSupport) {
        (self.return_target, self.support)
    }

    /// Where the support in use cannot be applied as asked, why (one line): `min_utility`
    /// on a run whose checkpoint records no quality of its data (trained before it
    /// existed), which then plans in the data's whole range; `None` otherwise.
    pub fn support_note(&self) -> Option<String> {
        match self.support {
            PreferenceSupport::Nearest { min_utility, .. }
                if min_utility > 0.0 && self.meta.data.preference_quality.is_empty() =>
            {
                Some(format!(
                    "support.min_utility = {min_utility}: this run records no quality of its \
                     training data (trained before the key existed), so it plans in the \
                     data's whole preference range; train it again to use the key"
                ))
            }
            PreferenceSupport::Nearest { min_utility, .. }
                if min_utility > 0.0 && self.meta.data.reliable_region(min_utility).is_none() =>
            {
                Some(format!(
                    "support.min_utility = {min_utility}: no preference of the training data \
                     reaches it, so the planner plans in the data's whole preference range"
                ))
            }
            _ => None,
        }
    }

    /// Replaces the run's `return_target` and `support` (planning-time keys of
    /// [`crate::PlannerConfig`]); `None` keeps the current one.
    pub fn set_conditioning(
        &mut self,
        return_target: Option<ReturnTarget>,
        support: Option<PreferenceSupport>,
    ) {
        if let Some(t) = return_target {
            self.return_target = t;
        }
        if let Some(s) = support {
            self.support = s;
            self.planning_region = planning_region(&self.meta.data, s);
        }
    }

    /// The condition planning uses for the preference `pref` asked for: the preference
    /// the network sees (the nearest one inside the data's range under `support =
    /// nearest`) and the normalised weighted return ω ⊙ (target · R̂), R̂ = 1 or, under
    /// `return_target = front`, the normalised return of the data front's best point for
    /// that preference. An explicit normalised return `target` replaces R̂ · target.
    pub fn condition_for(&self, pref: &[f64], target: Option<&[f64]>) -> (Vec<f64>, Vec<f64>) {
        let data = &self.meta.data;
        let w = match self.support {
            PreferenceSupport::Extrapolate => pref.to_vec(),
            PreferenceSupport::Nearest { margin, .. } => {
                self.planning_region.nearest_in_shrunk_range(pref, margin)
            }
        };
        let goal: Vec<f64> = match (target, self.return_target) {
            (Some(t), _) => t.to_vec(),
            (None, ReturnTarget::Unit) => vec![self.target_return; w.len()],
            (None, ReturnTarget::Front) => {
                let best = data.dataset_front.iter().max_by(|a, b| {
                    let (ua, ub) = (dot(&w, a), dot(&w, b));
                    ua.total_cmp(&ub)
                });
                match best {
                    Some(p) => data
                        .normaliser
                        .normalise_return(p)
                        .into_iter()
                        .map(|r| r * self.target_return)
                        .collect(),
                    // No recorded front (not written by `train`): the paper's target.
                    None => vec![self.target_return; w.len()],
                }
            }
        };
        let wret = w.iter().zip(&goal).map(|(a, g)| a * g).collect();
        (w, wret)
    }

    /// Where the time of the plans so far went.
    pub fn profile(&self) -> PlanProfile {
        self.profile
    }

    /// Starts the profile afresh.
    pub fn reset_profile(&mut self) {
        self.profile = PlanProfile::default();
    }

    /// The current sampling options.
    pub fn sampling(&self) -> &SampleOptions {
        &self.opts
    }

    /// Conditions environment i of the next batches on the raw vector return
    /// `targets[i]` (normalised like the training labels) instead of ω ⊙ (target · 1);
    /// `None` restores the default. Used to request specific goals (grid case study).
    pub fn set_return_targets(&mut self, targets: Option<&[Vec<f64>]>) {
        self.targets = targets.map(|t| {
            t.iter()
                .map(|g| self.meta.data.normaliser.normalise_return(g))
                .collect()
        });
    }

    /// Plans for a batch: `obs` (`B × obs_dim`, raw) and `prefs` (B preferences), with
    /// optional normalised return targets per row → first actions (`B × act_dim`, in the
    /// environment's units).
    pub fn plan(
        &mut self,
        obs: &[f64],
        prefs: &[&[f64]],
        targets: Option<&[&[f64]]>,
    ) -> Result<Vec<f64>, MethodError> {
        let (o, u, k) = (
            self.meta.data.obs_dim,
            self.meta.data.act_dim,
            self.meta.data.n_objectives,
        );
        let b = prefs.len();
        let started = Instant::now();
        let mut state = vec![0f32; b * o];
        for i in 0..b {
            self.meta
                .data
                .normaliser
                .normalise_obs_into(&obs[i * o..(i + 1) * o], &mut state[i * o..(i + 1) * o]);
        }
        let mut pref: Vec<f32> = Vec::with_capacity(b * k);
        let mut wret: Vec<f32> = Vec::with_capacity(b * k);
        for (i, p) in prefs.iter().enumerate() {
            let (w, r) = self.condition_for(p, targets.map(|t| t[i]));
            pref.extend(w.iter().map(|&v| v as f32));
            wret.extend(r.iter().map(|&v| v as f32));
        }
        let normalised = Instant::now();
        let (bi, ki) = (b as i64, k as i64);
        let cond = Condition::new(
            Tensor::from_slice(&pref)
                .view([bi, ki])
                .to_device(self.device),
            Tensor::from_slice(&wret)
                .view([bi, ki])
                .to_device(self.device),
        );
        let state_t = Tensor::from_slice(&state)
            .view([bi, o as i64])
            .to_device(self.device);
        let conditioned = Instant::now();
        let network = Timed {
            inner: self.unet.as_ref(),
            spent: Cell::new(Duration::ZERO),
            calls: Cell::new(0),
        };
        let x0 = self.diffusion.sample(
            &network,
            &cond,
            &state_t,
            self.meta.config.horizon as i64,
            &self.opts,
            &mut self.rng,
        )?;
        let sampled = Instant::now();
        let first = match &self.invdyn {
            // The action between the current state and the plan's next one.
            Some(invdyn) => invdyn.forward(&state_t, &x0.select(1, 1).narrow(1, 0, o as i64)),
            None => x0.select(1, 0).narrow(1, o as i64, u as i64),
        };
        self.planned_next = if self.meta.config.horizon >= 2 {
            let next = x0.select(1, 1).narrow(1, 0, o as i64);
            let next = next.to_device(Device::Cpu).contiguous().view(-1);
            let next: Vec<f32> = Vec::<f32>::try_from(&next)?;
            Some(
                next.chunks_exact(o)
                    .flat_map(|row| self.meta.data.normaliser.denormalise_obs(row))
                    .collect(),
            )
        } else {
            None
        };
        let first = first.to_device(Device::Cpu).contiguous().view(-1);
        let a: Vec<f32> = Vec::<f32>::try_from(&first)?;
        let mut out = Vec::with_capacity(b * u);
        for row in a.chunks_exact(u) {
            out.extend(self.meta.data.normaliser.denormalise_action(row));
        }
        let p = &mut self.profile;
        let network_s = network.spent.get().as_secs_f64();
        p.plans += 1;
        p.network_calls += network.calls.get();
        p.normalise_s += (normalised - started).as_secs_f64();
        p.condition_s += (conditioned - normalised).as_secs_f64();
        p.network_s += network_s;
        p.sampler_s += (sampled - conditioned).as_secs_f64() - network_s;
        p.actions_s += sampled.elapsed().as_secs_f64();
        Ok(out)
    }
}

impl Agent for DiffmorlPlanner {
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), AgentError> {
        self.prefs = prefs.to_vec();
        self.rng = NoiseRng::new(seed, self.device);
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let all = std::mem::take(&mut self.prefs);
        let targets = self.targets.take();
        let prefs: Vec<&[f64]> = active.iter().map(|&i| all[i].as_slice()).collect();
        let rows: Option<Vec<&[f64]>> = targets
            .as_ref()
            .map(|t| active.iter().map(|&i| t[i].as_slice()).collect());
        let out = self.plan(obs, &prefs, rows.as_deref());
        self.prefs = all;
        self.targets = targets;
        Ok(out?)
    }

    fn planned_next_observations(&self) -> Option<Vec<f64>> {
        self.planned_next.clone()
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
