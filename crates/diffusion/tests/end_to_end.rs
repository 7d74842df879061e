//! End-to-end checks of the diffusion process with networks whose answer is known:
//! the exact ε-predictor of Gaussian data, and a small MLP trained with the crate's
//! own loss on one trajectory.

use diffmorl_diffusion::{DiffusionConfig, GaussianDiffusion, NoiseRng, SampleOptions, Sampler};
use diffmorl_nets::{Condition, Denoiser};
use tch::{nn, nn::Module, nn::OptimizerConfig, Device, Kind, Tensor};

/// Per-channel means and standard deviations of the Gaussian data.
const MU: [f64; 2] = [0.3, -0.2];
const SIGMA: [f64; 2] = [0.5, 0.25];

/// The exact noise predictor for x0 ~ N(μ, diag σ²):
/// ε*(x_t) = E[ε | x_t] = √(1−ᾱ)(x_t − √ᾱ μ)/(ᾱσ² + 1 − ᾱ).
struct GaussianOracle {
    alphas_cumprod: Tensor,
    mu: Tensor,
    var: Tensor,
}

impl GaussianOracle {
    fn new(d: &GaussianDiffusion) -> Self {
        Self {
            alphas_cumprod: Tensor::from_slice(d.schedule().alphas_cumprod()),
            mu: Tensor::from_slice(&MU).view([1, 1, 2]),
            var: Tensor::from_slice(&SIGMA).view([1, 1, 2]).square(),
        }
    }
}

impl Denoiser for GaussianOracle {
    fn denoise(&self, x_t: &Tensor, t: &Tensor, _c: &Condition, _train: bool) -> Tensor {
        let ac = self.alphas_cumprod.index_select(0, t).view([-1, 1, 1]);
        let one_m = ac.ones_like() - &ac;
        let num = (x_t.to_kind(Kind::Double) - ac.sqrt() * &self.mu) * one_m.sqrt();
        (num / (&ac * &self.var + one_m)).to_kind(Kind::Float)
    }
}

/// These tensors are small: one libtorch thread avoids OpenMP oversubscription when
/// the tests run side by side on a small machine (set per test, the setting is global).
fn single_thread() {
    tch::set_num_threads(1);
}

fn null_condition(b: i64) -> Condition {
    Condition {
        extra: Vec::new(),
        preference: Tensor::zeros([b, 2], (Kind::Float, Device::Cpu)),
        value: Tensor::zeros([b, 2], (Kind::Float, Device::Cpu)),
        value_mask: Tensor::zeros([b], (Kind::Float, Device::Cpu)),
    }
}

/// Exact output moments of a sampler run with the oracle on one channel: every step
/// is affine-Gaussian in x (x̂0 = A x + B0 and x_next = a x̂0 + b x + c z), so mean and
/// variance propagate in closed form from x_K ~ N(0, 1). Written from the formulas,
/// independently of the crate's step coefficients.
fn predicted_moments(
    d: &GaussianDiffusion,
    taus: &[usize],
    ddpm: bool,
    mu: f64,
    sigma: f64,
) -> (f64, f64) {
    let s = d.schedule();
    let ac = s.alphas_cumprod();
    let (mut m, mut v) = (0.0, 1.0);
    for i in (0..taus.len()).rev() {
        let t = taus[i];
        let at = ac[t];
        let vt = at * sigma * sigma + 1.0 - at;
        // ε* = g x + h
        let g = (1.0 - at).sqrt() / vt;
        let h = -(1.0 - at).sqrt() * at.sqrt() * mu / vt;
        // x̂0 = (x − √(1−ᾱ) ε)/√ᾱ = A x + B0
        let a_ = (1.0 - (1.0 - at).sqrt() * g) / at.sqrt();
        let b0 = -(1.0 - at).sqrt() * h / at.sqrt();
        let (p, q, noise) = if i == 0 {
            (a_, b0, 0.0)
        } else if ddpm {
            let beta = s.betas()[t];
            let ap = ac[t - 1];
            let c1 = beta * ap.sqrt() / (1.0 - at);
            let c2 = (1.0 - ap) * (1.0 - beta).sqrt() / (1.0 - at);
            (c1 * a_ + c2, c1 * b0, beta * (1.0 - ap) / (1.0 - at))
        } else {
            // η = 0: x_s = √ᾱ_s x̂0 + √(1−ᾱ_s) ε*
            let as_ = ac[taus[i - 1]];
            (
                as_.sqrt() * a_ + (1.0 - as_).sqrt() * g,
                as_.sqrt() * b0 + (1.0 - as_).sqrt() * h,
                0.0,
            )
        };
        m = p * m + q;
        v = p * p * v + noise;
    }
    (m, v.sqrt())
}

/// Samples `n × h` independent fragments with the oracle and returns per-channel
/// (mean, std) of the result.
fn sample_moments(
    d: &GaussianDiffusion,
    sampler: Sampler,
    n: i64,
    h: i64,
    seed: u64,
) -> Vec<(f64, f64)> {
    let model = GaussianOracle::new(d);
    let opts = SampleOptions {
        sampler,
        guidance: None,
        clip_denoised: false,
        temperature: 1.0,
    };
    let mut rng = NoiseRng::new(seed, Device::Cpu);
    let state = Tensor::zeros([n, 0], (Kind::Float, Device::Cpu));
    let x = d
        .sample(&model, &null_condition(n), &state, h, &opts, &mut rng)
        .unwrap();
    (0..2)
        .map(|c| {
            let xc = x.select(2, c).to_kind(Kind::Double);
            (
                xc.mean(Kind::Double).double_value(&[]),
                xc.std(true).double_value(&[]),
            )
        })
        .collect()
}

#[test]
fn oracle_sampling_matches_the_exact_sampler_moments_at_k20() {
    single_thread();
    let d = GaussianDiffusion::new(DiffusionConfig::new(0, 2), Device::Cpu).unwrap();
    let (n, h) = (4000, 4);
    let count = (n * h) as f64;
    let ddim8: Vec<usize> = vec![2, 4, 7, 9, 12, 14, 17, 19];
    let all: Vec<usize> = (0..20).collect();
    for (sampler, taus, ddpm) in [
        (Sampler::Ddpm, &all, true),
        (Sampler::ddim(8), &ddim8, false),
    ] {
        let got = sample_moments(&d, sampler, n, h, 17);
        for c in 0..2 {
            let (pm, ps) = predicted_moments(&d, taus, ddpm, MU[c], SIGMA[c]);
            let (m, s) = got[c];
            // Four standard errors of the sample mean and of the sample std.
            assert!(
                (m - pm).abs() < 4.0 * ps / count.sqrt(),
                "{sampler:?} ch {c}: mean {m} vs {pm}"
            );
            assert!(
                (s - ps).abs() < 4.0 * ps / (2.0 * count).sqrt(),
                "{sampler:?} ch {c}: std {s} vs {ps}"
            );
            eprintln!("{sampler:?} ch {c}: mean {m:.4} (exact {pm:.4}, μ {}), std {s:.4} (exact {ps:.4}, σ {})", MU[c], SIGMA[c]);
            assert!((m - MU[c]).abs() < 0.02, "mean {m} vs μ {}", MU[c]);
        }
    }
}

#[test]
fn oracle_sampling_reproduces_the_data_distribution_with_many_steps() {
    single_thread();
    let mut cfg = DiffusionConfig::new(0, 2);
    cfg.n_steps = 500;
    let d = GaussianDiffusion::new(cfg, Device::Cpu).unwrap();
    let (n, h) = (4000, 4);
    let count = (n * h) as f64;
    for sampler in [Sampler::Ddpm, Sampler::ddim(250)] {
        let got = sample_moments(&d, sampler, n, h, 23);
        for c in 0..2 {
            let (m, s) = got[c];
            let se_m = SIGMA[c] / count.sqrt();
            let se_s = SIGMA[c] / (2.0 * count).sqrt();
            // Sampling error plus the ≤ 1 % discretisation bias of 250–500 steps.
            assert!(
                (m - MU[c]).abs() < 4.0 * se_m + 0.002,
                "{sampler:?} ch {c}: mean {m}"
            );
            assert!(
                (s - SIGMA[c]).abs() < 4.0 * se_s + 0.01 * SIGMA[c],
                "{sampler:?} ch {c}: std {s}"
            );
        }
    }
}

/// A small MLP ε-network on flattened fragments plus a sinusoidal step embedding.
struct Mlp {
    net: nn::Sequential,
    k: i64,
}

impl Mlp {
    fn new(p: &nn::Path, dim: i64, k: i64) -> Self {
        let hidden = 256;
        let net = nn::seq()
            .add(nn::linear(p / "l1", dim + 16, hidden, Default::default()))
            .add_fn(|x| x.silu())
            .add(nn::linear(p / "l2", hidden, hidden, Default::default()))
            .add_fn(|x| x.silu())
            .add(nn::linear(p / "l3", hidden, dim, Default::default()));
        Self { net, k }
    }
}

impl Denoiser for Mlp {
    fn denoise(&self, x_t: &Tensor, t: &Tensor, _c: &Condition, _train: bool) -> Tensor {
        let size = x_t.size();
        let freqs = Tensor::arange(8, (Kind::Float, Device::Cpu)).exp2();
        let phase = (t.to_kind(Kind::Float) / self.k as f64).unsqueeze(1) * freqs.unsqueeze(0);
        let emb = Tensor::cat(&[phase.sin(), phase.cos()], 1);
        let inp = Tensor::cat(&[x_t.view([size[0], -1]), emb], 1);
        self.net.forward(&inp).view(size.as_slice())
    }
}

#[test]
fn mlp_trained_with_the_loss_reproduces_its_trajectory() {
    single_thread();
    tch::manual_seed(0); // weight initialisation only; all noise comes from NoiseRng
    let (obs, act, h) = (3i64, 2i64, 8i64);
    let c = obs + act;
    let d = GaussianDiffusion::new(DiffusionConfig::new(obs, act), Device::Cpu).unwrap();
    // One fixed trajectory in [−0.8, 0.8].
    let grid = Tensor::arange(h * c, (Kind::Float, Device::Cpu)).view([1, h, c]);
    let x0 = (grid * 0.37).sin() * 0.8;
    let vs = nn::VarStore::new(Device::Cpu);
    let model = Mlp::new(&vs.root(), h * c, d.n_steps() as i64);
    let mut opt = nn::Adam::default().build(&vs, 1e-3).unwrap();
    let batch = 64;
    let xb = x0.repeat([batch, 1, 1]);
    let rows = Tensor::ones([batch, h], (Kind::Float, Device::Cpu));
    let cond = null_condition(batch);
    let mut rng = NoiseRng::new(1, Device::Cpu);
    let mut last = f64::INFINITY;
    for step in 0..2500 {
        let loss = d.loss(&model, &xb, &cond, &rows, &mut rng).unwrap();
        opt.backward_step(&loss);
        if step >= 2400 {
            last = last.min(loss.double_value(&[]));
        }
    }
    assert!(last < 0.05, "training loss stayed at {last}");
    let n = 16;
    let state = x0
        .narrow(1, 0, 1)
        .narrow(2, 0, obs)
        .squeeze_dim(1)
        .repeat([n, 1]);
    let target = x0.repeat([n, 1, 1]);
    for sampler in [Sampler::Ddpm, Sampler::ddim(8)] {
        let opts = SampleOptions {
            sampler,
            guidance: None,
            ..Default::default()
        };
        let x = d
            .sample(&model, &null_condition(n), &state, h, &opts, &mut rng)
            .unwrap();
        let err = (&x - &target).abs();
        // The inpainted entries are exact; everything else is learned.
        assert_eq!(
            err.narrow(1, 0, 1)
                .narrow(2, 0, obs)
                .max()
                .double_value(&[]),
            0.0
        );
        let mae = err.mean(Kind::Float).double_value(&[]) * (h * c) as f64 / (h * c - obs) as f64;
        eprintln!("{sampler:?}: mae {mae}");
        assert!(mae < 0.1, "{sampler:?}: mean abs error {mae}");
        // Control: pure noise is far from the trajectory.
        let noise_err = (rng.normal(&[n, h, c]).clamp(-1.0, 1.0) - &target)
            .abs()
            .mean(Kind::Float)
            .double_value(&[]);
        assert!(noise_err > 0.5);
    }
}
