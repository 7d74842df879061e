//! Training-batch augmentation: the paper's mixup (eq. 5–6) and, for the App. D.1
//! comparison, truncated-Gaussian noise. One implementation serves DiffMORL and every
//! baseline: all of them train on [`Batch`]es.
//!
//! Mixup: from a batch of b samples draw two sub-batches of b′ (indices uniform with
//! replacement), a coefficient λ ~ U(−λ0, 1 + λ0) per pair (or one per batch), and
//! append the b′ samples (λω¹ + (1−λ)ω², λx¹ + (1−λ)x², λR¹ + (1−λ)R²). λ outside [0, 1]
//! extrapolates, so mixed preferences can leave the simplex's interior; they are kept as
//! the paper keeps them. A mixed row is valid only where both parents' rows are. Mixing
//! stops after step N′.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::fragments::Batch;
use diffmorl_core::seed::Rng;

/// Mixup settings (the paper's §4.2; defaults λ0 = 0.2, b′ = b/2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MixupConfig {
    /// λ ~ U(−λ0, 1 + λ0).
    pub lambda0: f64,
    /// b′: mixed samples appended per batch; `None` means half the batch.
    pub extra: Option<usize>,
    /// N′: no mixing from this training step on; `None` means never stop.
    pub stop_step: Option<usize>,
    /// One λ for the whole batch instead of one per pair.
    pub per_batch_lambda: bool,
}

impl Default for MixupConfig {
    fn default() -> Self {
        Self {
            lambda0: 0.2,
            extra: None,
            stop_step: None,
            per_batch_lambda: false,
        }
    }
}

/// Additive or multiplicative noise on fragments (paper App. D.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    /// x + ε, ε ~ N(0, 0.01) truncated to [−0.1, 0.1].
    Additive,
    /// x · ε, ε ~ N(1, 0.01) truncated to [0.9, 1.1].
    Multiplicative,
}

/// How training batches are augmented.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Augmentation {
    /// Conventional training (CT): the batch as drawn.
    #[default]
    None,
    /// Mixup-based training (MT).
    Mixup(MixupConfig),
    /// b′ noisy copies of random samples appended (ω and R unchanged).
    Noise {
        /// Which noise.
        noise: NoiseKind,
        /// b′; `None` means half the batch.
        extra: Option<usize>,
        /// No augmentation from this step on.
        stop_step: Option<usize>,
    },
}

/// N(0, 0.1²) truncated to [−0.1, 0.1] (rejection; accepts ~68 % of draws).
fn truncated_noise(rng: &mut Rng) -> f32 {
    use rand_distr::{Distribution, StandardNormal};
    loop {
        let z: f64 = StandardNormal.sample(rng);
        let e = 0.1 * z;
        if e.abs() <= 0.1 {
            return e as f32;
        }
    }
}

/// The largest mixup λ0 accepted. λ0 = 4 (mixed samples up to 4 times their parents'
/// difference beyond either) still reached preferences outside a narrow data range
/// (docs/results/diffmorl-per-preference.md, "Mixup's λ range"); far beyond that the mixed
/// returns and states leave every scale the normaliser knows, and λ0 = 1e9 trained to a
/// loss of 8e14.
pub const MAX_LAMBDA0: f64 = 10.0;

impl Augmentation {
    /// Checks the ranges serde cannot: λ0 in [0, [`MAX_LAMBDA0`]] (a negative λ0 leaves
    /// U(−λ0, 1 + λ0) empty). The message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if let Augmentation::Mixup(m) = self {
            if !(m.lambda0.is_finite() && (0.0..=MAX_LAMBDA0).contains(&m.lambda0)) {
                return Err(format!(
                    "data.augmentation.lambda0 = {:?}: expected a number in [0, {MAX_LAMBDA0}] \
                     (λ ~ U(−λ0, 1 + λ0))",
                    m.lambda0
                ));
            }
        }
        Ok(())
    }

    /// The rows appended to a batch of `batch_size` while augmenting (b′; 0 without
    /// augmentation), for memory estimates.
    pub fn extra_rows(&self, batch_size: usize) -> usize {
        match *self {
            Augmentation::None => 0,
            Augmentation::Mixup(MixupConfig { extra, .. }) | Augmentation::Noise { extra, .. } => {
                extra.unwrap_or(batch_size / 2)
            }
        }
    }

    /// The rows of a batch of `batch_size` once augmented (saturating), and the keys a
    /// memory estimate names them by (`train.batch_size = 64, data.augmentation.extra = 32`).
    pub fn footprint_rows(&self, batch_size: usize) -> (usize, String) {
        let extra = self.extra_rows(batch_size);
        let keys = match *self {
            Augmentation::None => format!("train.batch_size = {batch_size}"),
            _ => format!("train.batch_size = {batch_size}, data.augmentation.extra = {extra}"),
        };
        (batch_size.saturating_add(extra), keys)
    }

    /// The augmented batch for training step `step` (the input batch followed by the
    /// synthetic samples), or the batch unchanged when augmentation is off or stopped.
    pub fn apply(&self, batch: Batch, step: usize, rng: &mut Rng) -> Batch {
        let stopped = |s: Option<usize>| s.is_some_and(|n| step >= n);
        let half = batch.size / 2;
        let extra_of = |e: Option<usize>| e.unwrap_or(half);
        match *self {
            Augmentation::None => batch,
            Augmentation::Mixup(cfg) if !stopped(cfg.stop_step) => {
                mixup(batch, &cfg, extra_of(cfg.extra), rng)
            }
            Augmentation::Noise {
                noise,
                extra,
                stop_step,
            } if !stopped(stop_step) => {
                let extra = extra_of(extra);
                add_noise(batch, noise, extra, rng)
            }
            _ => batch,
        }
    }
}

fn mixup(mut batch: Batch, cfg: &MixupConfig, extra: usize, rng: &mut Rng) -> Batch {
    if batch.size == 0 || extra == 0 {
        return batch;
    }
    let xs = batch.horizon * batch.channels();
    let (h, n) = (batch.horizon, batch.n_objectives);
    let lo = -cfg.lambda0;
    let hi = 1.0 + cfg.lambda0;
    let batch_lambda = rng.random_range(lo..=hi) as f32;
    let size = batch.size;
    batch.x.reserve(extra * xs);
    for _ in 0..extra {
        let i = rng.random_range(0..size);
        let j = rng.random_range(0..size);
        let l = if cfg.per_batch_lambda {
            batch_lambda
        } else {
            rng.random_range(lo..=hi) as f32
        };
        let mix = |v: &mut Vec<f32>, w: usize| {
            for k in 0..w {
                let m = l * v[i * w + k] + (1.0 - l) * v[j * w + k];
                v.push(m);
            }
        };
        mix(&mut batch.x, xs);
        mix(&mut batch.preference, n);
        mix(&mut batch.ret, n);
        if !batch.timestep.is_empty() {
            // Per-row labels mix with the same λ: one mechanism for every baseline's
            // batches (MODT(P)'s returns-to-go and timesteps, CQL(P)'s rewards and
            // termination flags, which become soft).
            mix(&mut batch.row_ret, h * n);
            mix(&mut batch.reward, h * n);
            mix(&mut batch.timestep, h);
            mix(&mut batch.done, h);
        }
        for r in 0..h {
            let m = batch.mask[i * h + r] * batch.mask[j * h + r];
            batch.mask.push(m);
        }
        batch.size += 1;
    }
    batch
}

fn add_noise(mut batch: Batch, noise: NoiseKind, extra: usize, rng: &mut Rng) -> Batch {
    if batch.size == 0 {
        return batch;
    }
    let size = batch.size;
    let xs = batch.horizon * batch.channels();
    for _ in 0..extra {
        let i = rng.random_range(0..size);
        let start = batch.x.len();
        batch.push_from(&batch.clone_sample(i), 0);
        for v in &mut batch.x[start..start + xs] {
            let e = truncated_noise(rng);
            *v = match noise {
                NoiseKind::Additive => *v + e,
                NoiseKind::Multiplicative => *v * (1.0 + e),
            };
        }
    }
    batch
}

impl Batch {
    /// Sample `i` alone, as a batch of one.
    pub fn clone_sample(&self, i: usize) -> Batch {
        let mut b = self.empty_like();
        b.push_from(self, i);
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_core::SeedStream;

    fn batch(size: usize) -> Batch {
        let (h, c, n) = (3, 2, 2);
        Batch {
            size,
            horizon: h,
            obs_dim: 1,
            act_dim: 1,
            n_objectives: n,
            x: (0..size * h * c).map(|k| (k / (h * c)) as f32).collect(),
            mask: vec![1.0; size * h],
            preference: (0..size)
                .flat_map(|i| [i as f32 / size as f32, 1.0 - i as f32 / size as f32])
                .collect(),
            ret: (0..size).flat_map(|i| [i as f32, 2.0 * i as f32]).collect(),
            row_ret: Vec::new(),
            reward: Vec::new(),
            timestep: Vec::new(),
            done: Vec::new(),
        }
    }

    #[test]
    fn mixup_appends_b_prime_samples_on_the_lines_between_parents() {
        let cfg = MixupConfig::default();
        let out = Augmentation::Mixup(cfg).apply(batch(64), 0, &mut SeedStream::new(1, "m").rng(0));
        assert_eq!(out.size, 96, "b + b/2");
        assert_eq!(out.x.len(), 96 * 6);
        assert_eq!(out.mask.len(), 96 * 3);
        let mut lambdas = Vec::new();
        for s in 64..96 {
            // x of sample k is the constant k, ret = (k, 2k), ω0 = k/64: the same λ mixes all.
            let x = out.x[s * 6];
            assert!(out.x[s * 6..s * 6 + 6]
                .iter()
                .all(|&v| (v - x).abs() < 1e-5));
            assert!(
                (out.ret[2 * s] - x).abs() < 1e-4 && (out.ret[2 * s + 1] - 2.0 * x).abs() < 1e-4
            );
            assert!((out.preference[2 * s] - x / 64.0).abs() < 1e-5);
            let p = &out.preference[2 * s..2 * s + 2];
            assert!(
                (p[0] + p[1] - 1.0).abs() < 1e-5,
                "mixed preferences still sum to 1"
            );
            lambdas.push(x);
        }
        // Parents are 0..63, so mixed values can leave [0, 63] only through λ ∉ [0, 1].
        assert!(lambdas
            .iter()
            .all(|&v| (-0.2 * 63.0 - 1e-3..=1.2 * 63.0 + 1e-3).contains(&v)));
    }

    #[test]
    fn lambda_range_and_per_batch_option() {
        // Two parents 0 and 1: the mixed value is λ (if i=1, j=0) or 1 − λ.
        let b = batch(2);
        let mut seen_min = f32::MAX;
        let mut seen_max = f32::MIN;
        let mut rng = SeedStream::new(3, "m").rng(0);
        for _ in 0..400 {
            let out = mixup(b.clone(), &MixupConfig::default(), 1, &mut rng);
            let v = out.x[2 * 6];
            seen_min = seen_min.min(v);
            seen_max = seen_max.max(v);
        }
        assert!(seen_min >= -0.2 - 1e-6 && seen_max <= 1.2 + 1e-6);
        assert!(
            seen_min < -0.1 && seen_max > 1.1,
            "λ really extrapolates: {seen_min} {seen_max}"
        );
        let cfg = MixupConfig {
            per_batch_lambda: true,
            extra: Some(50),
            ..Default::default()
        };
        let out = mixup(batch(2), &cfg, 50, &mut SeedStream::new(4, "m").rng(0));
        let vals: Vec<f32> = (2..52).map(|s| out.x[s * 6]).collect();
        // With one λ, each mixed value is λ, 1 − λ, 0 or 1 (i = j): at most 4 distinct values.
        let mut distinct: Vec<f32> = vals.clone();
        distinct.sort_by(f32::total_cmp);
        distinct.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
        assert!(distinct.len() <= 4, "{distinct:?}");
    }

    #[test]
    fn per_row_labels_mix_with_the_same_lambda() {
        let mut b = batch(16);
        let h = b.horizon;
        // Per-row values of sample k are the constant k, like its x.
        b.row_ret = (0..16 * h * 2).map(|k| (k / (h * 2)) as f32).collect();
        b.reward = b.row_ret.iter().map(|v| 3.0 * v).collect();
        b.timestep = (0..16 * h).map(|k| (k / h) as f32).collect();
        b.done = b.timestep.iter().map(|v| v / 10.0).collect();
        let out = mixup(
            b,
            &MixupConfig::default(),
            8,
            &mut SeedStream::new(8, "m").rng(0),
        );
        assert_eq!(out.size, 24);
        assert_eq!(out.row_ret.len(), 24 * h * 2);
        assert_eq!(out.done.len(), 24 * h);
        for s in 16..24 {
            let x = out.x[s * 6];
            for r in 0..h {
                assert!((out.timestep[s * h + r] - x).abs() < 1e-4);
                assert!((out.done[s * h + r] - x / 10.0).abs() < 1e-4);
                for k in 0..2 {
                    assert!((out.row_ret[(s * h + r) * 2 + k] - x).abs() < 1e-4);
                    assert!((out.reward[(s * h + r) * 2 + k] - 3.0 * x).abs() < 1e-3);
                }
            }
        }
    }

    #[test]
    fn stops_at_n_prime_and_is_reproducible() {
        let aug = Augmentation::Mixup(MixupConfig {
            stop_step: Some(100),
            ..Default::default()
        });
        let a = aug.apply(batch(8), 99, &mut SeedStream::new(5, "m").rng(0));
        let b = aug.apply(batch(8), 99, &mut SeedStream::new(5, "m").rng(0));
        assert_eq!(a, b);
        assert_eq!(a.size, 12);
        assert_eq!(
            aug.apply(batch(8), 100, &mut SeedStream::new(5, "m").rng(0))
                .size,
            8
        );
    }

    #[test]
    fn masks_combine_and_noise_is_truncated() {
        let mut b = batch(2);
        b.mask = vec![1.0, 1.0, 0.0, 1.0, 0.0, 0.0];
        let out = mixup(
            b,
            &MixupConfig::default(),
            4,
            &mut SeedStream::new(6, "m").rng(0),
        );
        for s in 2..6 {
            let m = &out.mask[s * 3..s * 3 + 3];
            assert_eq!(m[2], 0.0);
        }
        for noise in [NoiseKind::Additive, NoiseKind::Multiplicative] {
            let mut base = batch(4);
            base.x.iter_mut().for_each(|v| *v = 0.5);
            let out = Augmentation::Noise {
                noise,
                extra: Some(8),
                stop_step: None,
            }
            .apply(base, 0, &mut SeedStream::new(7, "m").rng(0));
            assert_eq!(out.size, 12);
            for &v in &out.x[4 * 6..] {
                let e = match noise {
                    NoiseKind::Additive => v - 0.5,
                    NoiseKind::Multiplicative => v / 0.5 - 1.0,
                };
                assert!(e.abs() <= 0.1 + 1e-6, "{e}");
            }
            // Preferences and returns are copied unchanged.
            assert!(out.preference[8..]
                .iter()
                .all(|p| out.preference[..8].contains(p)));
        }
    }
}
