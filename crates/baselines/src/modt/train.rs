//! MODT(P)'s training: its fragments, batches, gradient clipping and optimisation step.

use super::*;

/// The fragment sampler MODT(P) trains on: K-row fragments labelled with the normalised
/// return-to-go (γ = 1), with per-row labels.
pub fn sampler(
    cfg: &ModtConfig,
    dataset: &Dataset,
    norm: &Normaliser,
) -> Result<FragmentSampler, MethodError> {
    Ok(FragmentSampler::new(
        dataset,
        norm,
        FragmentConfig::new(cfg.context_len, ReturnLabel::ToGo { gamma: 1.0 }).with_row_labels(),
    )?)
}

/// The (augmented) batch of training step `step`: drawn from `SeedStream(seed, "modt-batch")`
/// at `step`, so that a resumed run sees the same batches.
pub fn training_batch(cfg: &ModtConfig, sampler: &FragmentSampler, step: usize) -> Batch {
    let mut rng = SeedStream::new(cfg.train.seed, "modt-batch").rng(step as u64);
    let b = sampler.sample(cfg.train.batch_size, &mut rng);
    cfg.data.augmentation.apply(b, step, &mut rng)
}

/// Scales all gradients so that their global L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`, with its 1e-6 guard); returns the norm before clipping.
pub(super) fn clip_grad_norm(params: &[Tensor], max_norm: f64) -> f64 {
    let _guard = tch::no_grad_guard();
    let grads: Vec<Tensor> = params
        .iter()
        .map(|p| p.grad())
        .filter(|g| g.defined())
        .collect();
    if grads.is_empty() {
        return 0.0;
    }
    let norms: Vec<Tensor> = grads.iter().map(|g| g.norm()).collect();
    let total = Tensor::stack(&norms, 0).norm().double_value(&[]);
    let coef = max_norm / (total + 1e-6);
    if coef < 1.0 {
        for mut g in grads {
            let _ = g.g_mul_scalar_(coef);
        }
    }
    total
}

/// Trains MODT(P) as `request` asks (see the module docs for the run directory and
/// resuming).
pub fn train(
    request: &TrainRequest<'_, ModtConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let (previous, meta) = start_run(request, ALGO, |_, _| {
        Ok::<_, MethodError>(ModtExtra {
            max_ep_len: dataset.longest_trajectory(),
        })
    })?;
    let sampler = sampler(cfg, dataset, &meta.data.normaliser)?;
    let (o, u, n) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    let k = cfg.context_len as i64;
    let mut vs = nn::VarStore::new(device);
    let net = build(&meta, &vs);
    let named = trainable_by_name(&vs, &[]);
    let params: Vec<Tensor> = named.iter().map(|(_, t)| t.shallow_clone()).collect();
    let mut adam = Adam::new(named, cfg.learning_rate);
    adam.weight_decay = cfg.weight_decay;
    let schedule = diffmorl_train::restore(previous.as_ref(), request, &mut vs, &mut [&mut adam])?;
    let mut learner = ModtStep {
        cfg,
        sampler,
        net,
        params,
        vs,
        adam,
        dims: (o, u, n, k),
        device,
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// MODT(P)'s optimisation step: the masked action loss of a context window, gradient
/// clipping and the warm-up learning rate.
struct ModtStep<'a> {
    cfg: &'a ModtConfig,
    sampler: FragmentSampler,
    net: DecisionTransformer,
    params: Vec<Tensor>,
    vs: nn::VarStore,
    adam: Adam,
    dims: (usize, usize, usize, i64),
    device: Device,
}

impl TrainStep for ModtStep<'_> {
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let (cfg, device, (o, u, n, k)) = (self.cfg, self.device, self.dims);
        let b = training_batch(cfg, &self.sampler, step);
        let rows = b.size as i64;
        let tensor = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).view(shape).to_device(device);
        let x = tensor(&b.x, &[rows, k, (o + u) as i64]);
        let states = x.narrow(2, 0, o as i64);
        let actions = x.narrow(2, o as i64, u as i64);
        let ret = tensor(&b.row_ret, &[rows, k, n as i64]);
        let pref = tensor(&b.preference, &[rows, n as i64]);
        let timesteps = tensor(&b.timestep, &[rows, k]);
        let mask = tensor(&b.mask, &[rows, k, 1]);
        // Dropout draws from libtorch's global generator: seed it per step (under the
        // process-wide lock) so that a resumed run draws the same masks.
        let seed = splitmix64(cfg.train.seed ^ splitmix64(step as u64));
        let loss = diffmorl_nets::with_seeded_init(seed, || {
            let pred = self
                .net
                .forward(&states, &actions, &ret, &pref, &timesteps, true);
            let se = ((pred - &actions).square() * &mask).sum(Kind::Float);
            se / (mask.sum(Kind::Float) * u as f64).clamp_min(1.0)
        });
        self.adam.zero_grad();
        loss.backward();
        if cfg.grad_clip > 0.0 {
            clip_grad_norm(&self.params, cfg.grad_clip);
        }
        self.adam.lr = cfg.learning_rate_at(step);
        self.adam.step();
        Ok(loss.double_value(&[]))
    }

    fn weights(&self) -> Weights<'_> {
        Weights::plain(&self.vs, &self.adam)
    }
}
