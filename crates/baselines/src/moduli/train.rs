//! MODULI's training: its losses and the optimisation step of the base and slider phases
//! (the networks are in `network.rs`, the value-labelled batches in `batch.rs`).

use super::*;
use diffmorl_nets::optim::trainable_by_name;

/// Per-row loss weights `[B, H]`: 0 on the inpainted row 0, `next` on row 1, 1 after,
/// times the padding mask.
pub(super) fn row_weights(mask: &Tensor, next: f64) -> Tensor {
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
pub(super) fn weighted_mse(
    pred: &Tensor,
    target: &Tensor,
    weights: &Tensor,
    mask: &Tensor,
) -> Tensor {
    let c = pred.size()[2] as f64;
    ((pred - target).square() * weights.unsqueeze(-1)).sum(Kind::Float)
        / (mask.sum(Kind::Float) * c).clamp_min(1.0)
}

/// The x₀-loss of the planner on state fragments `x0` (`[B, H, obs_dim]`).
pub(super) fn planner_loss(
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

/// Trains MODULI as `request` asks (see the module docs for the run directory and
/// resuming).
pub fn train(
    request: &TrainRequest<'_, ModuliConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let (previous, meta) = start_run(
        request,
        ALGO,
        |_, data| -> Result<ModuliExtra, MethodError> {
            if data.obs_dim == 0 || data.act_dim == 0 {
                return Err(MethodError::Config(format!(
                    "{}: MODULI needs states and actions (obs_dim {}, act_dim {})",
                    request.dataset_name, data.obs_dim, data.act_dim
                )));
            }
            Ok(ModuliExtra {
                horizon: cfg.resolved_horizon(&data.env_id),
                neighbourhood_eps: cfg
                    .neighbourhood_eps
                    .unwrap_or_else(|| value::default_eps(data.n_objectives, dataset.len())),
                preference_support: if cfg.slider.steps > 0 {
                    preference_support(dataset)
                } else {
                    Vec::new()
                },
            })
        },
    )?;
    let labelled = LabelledSampler::new(
        dataset,
        &meta.data.normaliser,
        meta.extra.horizon,
        cfg,
        meta.extra.neighbourhood_eps,
    )?;
    let diffusion = diffusion_of(&meta, device)?;
    let mut vs = VarStore::new(device);
    let nets = build(&meta, &vs);
    let mut adam_p = Adam::new(trainable_by_name(&vs, &["planner."]), cfg.learning_rate);
    adam_p.weight_decay = cfg.weight_decay;
    let mut adam_i = Adam::new(
        trainable_by_name(&vs, &["invdyn."]),
        cfg.invdyn_learning_rate,
    );
    let mut adam_s = Adam::new(
        trainable_by_name(&vs, &["slider."]),
        cfg.slider.learning_rate,
    );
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
            let base_done = p.step.min(p.meta.config.train.steps) as i64;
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
        ..diffmorl_train::MethodConfig::schedule(&meta.config)
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// An EMA failure as MODULI's error.
pub(super) fn ema_error(e: diffmorl_diffusion::DiffusionError) -> MethodError {
    MethodError::Config(format!("EMA: {e}"))
}

/// MODULI's optimisation step: planner and inverse dynamics for `train.steps`, then the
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
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let (cfg, u) = (self.cfg, self.u);
        let batch = self.labelled.draw(cfg, step);
        let (states, actions, mask, cond) = batch_tensors(&batch, self.device);
        let mut noise = NoiseRng::new(
            splitmix64(cfg.train.seed ^ splitmix64(step as u64)),
            self.device,
        );
        let weights = row_weights(&mask, cfg.next_state_weight);
        let loss = if step < cfg.train.steps {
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
            if step == cfg.train.steps {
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
        let adam = Adam::merged(&adams, self.adam_p.t);
        Weights::with_ema(&self.vs, self.ema.shadow(), AdamRef::Owned(adam))
    }
}
