//! The trained MODULI planner as an evaluation agent.

use super::*;

/// A trained MODULI planner acting for a batch of preferences.
pub struct Moduli {
    _vs: VarStore,
    nets: Nets,
    diffusion: GaussianDiffusion,
    opts: SampleOptions,
    meta: ModuliMeta,
    device: Device,
    use_slider: bool,
    targets: Vec<SlideTarget>,
    rng: NoiseRng,
}

impl Moduli {
    /// Loads the planner of a run directory (or checkpoint file): EMA weights of the
    /// planner and slider, live weights of the inverse dynamics.
    pub fn load(run: &Path, device: Device) -> Result<Self, MethodError> {
        let ckpt: Checkpoint<ModuliMeta> =
            diffmorl_train::load_run(run, &[ALGO], "MODULI ('moduli')")?;
        ckpt.meta.config.validate()?;
        let mut vs = VarStore::new(device);
        let nets = build(&ckpt.meta, &vs);
        load_store(&ckpt, &mut vs, "ema", "model")?;
        vs.freeze();
        let cfg = &ckpt.meta.config;
        let opts = SampleOptions {
            sampler: Sampler::Ddim {
                steps: cfg.sample_steps,
                eta: 0.0,
            },
            guidance: Some(cfg.guidance),
            clip_denoised: cfg.data.state_scaling == StateScaling::MinMax,
            temperature: cfg.temperature,
        };
        let diffusion = diffusion_of(&ckpt.meta, device)?;
        Ok(Self {
            diffusion,
            use_slider: nets.slider.is_some(),
            _vs: vs,
            nets,
            opts,
            meta: ckpt.meta,
            device,
            targets: Vec::new(),
            rng: NoiseRng::new(0, device),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &ModuliMeta {
        &self.meta
    }

    /// Switches sliding guidance on or off for the next [`Agent::reset`] (an error if
    /// the run trained no slider). Off plans every preference as plain MODULI does.
    pub fn set_slider(&mut self, on: bool) -> Result<(), MethodError> {
        if on && self.nets.slider.is_none() {
            return Err(MethodError::Config(
                "this MODULI run trained no slider (slider.steps = 0)".into(),
            ));
        }
        self.use_slider = on;
        Ok(())
    }

    /// How environment `i` of the current batch is conditioned (after `reset`).
    pub fn slide_target(&self, i: usize) -> Option<&SlideTarget> {
        self.targets.get(i)
    }

    /// Plans for the environments `active` (indices into the batch of the last
    /// `reset`) at raw observations `obs` (`active.len() × obs_dim`): the actions
    /// (`active.len() × act_dim`, environment units) and the planned next states ŝ_1
    /// (`active.len() × obs_dim`, raw units).
    pub fn plan(
        &mut self,
        active: &[usize],
        obs: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>), MethodError> {
        let (o, u, n) = (
            self.meta.data.obs_dim,
            self.meta.data.act_dim,
            self.meta.data.n_objectives,
        );
        let b = active.len();
        if obs.len() != b * o {
            return Err(MethodError::Config(format!(
                "{} observation values for {b} environments × obs_dim {o}",
                obs.len()
            )));
        }
        if let Some(&i) = active.iter().find(|&&i| i >= self.targets.len()) {
            return Err(MethodError::Config(format!(
                "environment {i} is not in the batch of {} preferences (call reset first)",
                self.targets.len()
            )));
        }
        if b == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let norm: &Normaliser = &self.meta.data.normaliser;
        let mut state = vec![0f32; b * o];
        for k in 0..b {
            norm.normalise_obs_into(&obs[k * o..(k + 1) * o], &mut state[k * o..(k + 1) * o]);
        }
        let targets: Vec<&SlideTarget> = active.iter().map(|&i| &self.targets[i]).collect();
        let flat = |f: &dyn Fn(&SlideTarget) -> Vec<f64>| -> Vec<f32> {
            targets
                .iter()
                .flat_map(|t| f(t))
                .map(|v| v as f32)
                .collect()
        };
        let (bi, ni) = (b as i64, n as i64);
        let dev = self.device;
        let cond = Condition::new(
            Tensor::from_slice(&flat(&|t: &SlideTarget| t.condition.clone()))
                .view([bi, ni])
                .to_device(dev),
            Tensor::full([bi, ni], self.meta.config.target_value, (Kind::Float, dev)),
        );
        let s0 = Tensor::from_slice(&state)
            .view([bi, o as i64])
            .to_device(dev);
        let horizon = self.meta.extra.horizon as i64;
        let sliding = targets.iter().any(|t| t.delta != 0.0);
        let x0 = match (&self.nets.slider, sliding) {
            (Some(slider), true) => {
                let model = SlidingDenoiser {
                    base: &self.nets.planner,
                    slider,
                    delta: Tensor::from_slice(&flat(&|t: &SlideTarget| vec![t.delta]))
                        .to_device(dev),
                    direction: Tensor::from_slice(&flat(&|t: &SlideTarget| t.direction.clone()))
                        .view([bi, ni])
                        .to_device(dev),
                };
                self.diffusion
                    .sample(&model, &cond, &s0, horizon, &self.opts, &mut self.rng)
            }
            _ => self.diffusion.sample(
                &self.nets.planner,
                &cond,
                &s0,
                horizon,
                &self.opts,
                &mut self.rng,
            ),
        }
        .map_err(|e| MethodError::Config(format!("sampling: {e}")))?;
        let s1 = x0.select(1, 1);
        let a = tch::no_grad(|| self.nets.invdyn.forward(&s0, &s1));
        let to_vec = |t: Tensor| -> Result<Vec<f32>, MethodError> {
            Ok(Vec::<f32>::try_from(
                t.to_device(Device::Cpu).contiguous().view(-1),
            )?)
        };
        let a = to_vec(a)?;
        let s1 = to_vec(s1)?;
        let actions = a
            .chunks_exact(u)
            .flat_map(|r| norm.denormalise_action(r))
            .collect();
        let next = s1
            .chunks_exact(o)
            .flat_map(|r| {
                r.iter()
                    .enumerate()
                    .map(|(k, &v)| v as f64 * norm.obs_scale[k] + norm.obs_shift[k])
            })
            .collect();
        Ok((actions, next))
    }
}

impl Agent for Moduli {
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), AgentError> {
        let n = self.meta.data.n_objectives;
        if let Some((i, p)) = prefs.iter().enumerate().find(|(_, p)| p.len() != n) {
            return Err(format!("preference {i} has {} components, expected {n}", p.len()).into());
        }
        let support = &self.meta.extra.preference_support;
        let threshold = self.meta.config.slider.threshold;
        self.targets = prefs
            .iter()
            .map(|p| {
                if self.use_slider {
                    slider::slide_target(p, support, threshold)
                } else {
                    SlideTarget::plain(p)
                }
            })
            .collect();
        self.rng = NoiseRng::new(seed, self.device);
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        Ok(self.plan(active, obs)?.0)
    }
}
