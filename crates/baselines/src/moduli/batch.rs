//! MODULI's training batches: fragments labelled by its segment value, their tensors,
//! and the preference support the slider looks up.

use super::*;

/// Fragments labelled by MODULI's segment value.
pub(super) struct LabelledSampler {
    sampler: FragmentSampler,
    values: Vec<f32>,
    n_steps: usize,
    n: usize,
}

impl LabelledSampler {
    /// Fragments of `horizon` rows of `dataset` normalised by `norm`, labelled with
    /// neighbourhood radius `eps`.
    pub(super) fn new(
        dataset: &Dataset,
        norm: &Normaliser,
        horizon: usize,
        cfg: &ModuliConfig,
        eps: f64,
    ) -> Result<Self, MethodError> {
        let scores = value::normalised_scores(dataset, cfg.terminal_penalty, eps);
        Ok(Self {
            sampler: FragmentSampler::new(
                dataset,
                norm,
                FragmentConfig::new(horizon, ReturnLabel::Trajectory),
            )?,
            values: value::segment_values(dataset, &scores, horizon, cfg.value_discount),
            n_steps: dataset.n_steps(),
            n: dataset.meta().n_objectives,
        })
    }

    /// The augmented batch of training step `step`: fragments from
    /// `SeedStream(seed, "moduli-batch").seed(step)`, mixup from `.rng(step)`.
    pub(super) fn draw(&self, cfg: &ModuliConfig, step: usize) -> Batch {
        let stream = SeedStream::new(cfg.train.seed, "moduli-batch");
        let mut rng = stream.rng(step as u64);
        let batch = self.sample(cfg.train.batch_size, stream.seed(step as u64));
        cfg.data.augmentation.apply(batch, step, &mut rng)
    }

    /// `size` fragments with starts uniform over all steps, drawn from `key` (SplitMix
    /// of (key, i); the crate has no `rand` of its own and needs none).
    fn sample(&self, size: usize, key: u64) -> Batch {
        let mut b = self.sampler.empty_batch();
        for i in 0..size {
            let start = (splitmix64(key ^ splitmix64(i as u64)) % self.n_steps as u64) as usize;
            self.sampler.push_fragment(start, &mut b);
            let n = self.n;
            let r = b.ret.len() - n;
            b.ret[r..].copy_from_slice(&self.values[start * n..(start + 1) * n]);
        }
        b
    }
}

/// Tensors of a batch: (states `[B, H, o]`, actions `[B, H, u]`, mask `[B, H]`, condition
/// with the value in `value` and mask 1).
pub(super) fn batch_tensors(b: &Batch, device: Device) -> (Tensor, Tensor, Tensor, Condition) {
    let (rows, h, o, u, n) = (
        b.size as i64,
        b.horizon as i64,
        b.obs_dim as i64,
        b.act_dim as i64,
        b.n_objectives as i64,
    );
    let x = Tensor::from_slice(&b.x)
        .view([rows, h, o + u])
        .to_device(device);
    let mask = Tensor::from_slice(&b.mask)
        .view([rows, h])
        .to_device(device);
    let cond = Condition::new(
        Tensor::from_slice(&b.preference)
            .view([rows, n])
            .to_device(device),
        Tensor::from_slice(&b.ret).view([rows, n]).to_device(device),
    );
    (
        x.narrow(2, 0, o).contiguous(),
        x.narrow(2, o, u).contiguous(),
        mask,
        cond,
    )
}

/// Distinct preferences of the dataset, as f32.
pub(super) fn preference_support(dataset: &Dataset) -> Vec<Vec<f32>> {
    let n = dataset.meta().n_objectives;
    let mut rows: Vec<Vec<f32>> = dataset
        .preferences()
        .chunks_exact(n)
        .map(|p| p.iter().map(|&v| v as f32).collect())
        .collect();
    rows.sort_by(|a, b| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    rows.dedup();
    rows
}

/// The training batch (after augmentation) that [`train`] draws at step `step` for
/// `cfg` on `dataset`, with MODULI's value labels in `ret`: for tests and diagnostics.
pub fn training_batch(
    cfg: &ModuliConfig,
    dataset: &Dataset,
    step: usize,
) -> Result<Batch, MethodError> {
    cfg.validate()?;
    let data = TrainingData::describe(dataset, "batch", cfg.data.state_scaling)?;
    let eps = cfg
        .neighbourhood_eps
        .unwrap_or_else(|| value::default_eps(data.n_objectives, dataset.len()));
    let horizon = cfg.resolved_horizon(&data.env_id);
    Ok(LabelledSampler::new(dataset, &data.normaliser, horizon, cfg, eps)?.draw(cfg, step))
}
