//! Reverse-process samplers (DDPM ancestral sampling and DDIM) with classifier-free
//! guidance (paper eq. 8) and state inpainting (Alg. 2).
//!
//! Both samplers are written as one loop over precomputed host-side coefficients:
//! every step predicts ε and recovers x̂_0 = (x_t − √(1−ᾱ_t) ε)/√ᾱ_t (or, for an
//! x_0-predicting network, takes its output as x̂_0), optionally clips it
//! to [−1, 1], and moves to the next noise level with
//!
//! x_next = a·x̂_0 + b·x_t + c·z,  z ~ N(0, I),
//!
//! where (a, b, c) depend only on the step. For DDPM (a, b) are the posterior-mean
//! coefficients and c the posterior standard deviation; for DDIM they follow from
//! x_s = √ᾱ_s x̂_0 + √(1 − ᾱ_s − σ²) ε′ + σ z with ε′ = (x_t − √ᾱ_t x̂_0)/√(1 − ᾱ_t),
//! i.e. the noise direction re-derived from the (clipped) x̂_0. With that choice DDIM
//! with η = 1 over all K steps *is* the DDPM posterior-mean step, clipping included
//! (tested), whereas η = 0 is the deterministic DDIM/probability-flow-like update.
//!
//! This is the evaluation hot path (preferences × env steps × sampler steps), so the
//! loop does no host synchronisation: no tensor values are read back, coefficients are
//! plain f64 scalars, the guided condition is built once per call, and the network runs
//! once per step on the stacked batch [conditional; null] of size 2B.

use crate::diffusion::{GaussianDiffusion, Prediction};
use crate::error::{DiffusionError, Result};
use crate::rng::NoiseRng;
use diffmorl_nets::{Condition, Denoiser};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// Which reverse process to run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Sampler {
    /// Ancestral DDPM over all K training steps with the posterior variance β̃_t.
    Ddpm,
    /// DDIM over `steps ≤ K` uniformly spaced steps that always include the noisiest
    /// step K−1; `eta` = 0 is deterministic, `eta` = 1 has DDPM's variance.
    Ddim {
        /// Number of denoising steps (network evaluations).
        steps: usize,
        /// Stochasticity η ∈ [0, 1].
        #[serde(default)]
        eta: f64,
    },
}

impl Sampler {
    /// Deterministic DDIM (η = 0) with `steps` steps (the paper plans with 8).
    pub fn ddim(steps: usize) -> Self {
        Sampler::Ddim { steps, eta: 0.0 }
    }

    /// The 0-based step indices visited, ascending, for a schedule of `k` steps. DDIM
    /// uses "trailing" spacing τ_j = round((j+1)·K/S) − 1, j = 0..S−1: uniform, ending
    /// at K−1 (the step whose marginal x_K ~ N(0, I) approximates), and equal to
    /// 0..K−1 when S = K.
    pub fn timesteps(&self, k: usize) -> Result<Vec<usize>> {
        match *self {
            Sampler::Ddpm => Ok((0..k).collect()),
            Sampler::Ddim { steps, eta } => {
                if steps == 0 || steps > k {
                    return Err(DiffusionError::InvalidConfig(format!(
                        "DDIM steps must lie in 1..={k}, got {steps}"
                    )));
                }
                if !(0.0..=1.0).contains(&eta) {
                    return Err(DiffusionError::InvalidConfig(format!(
                        "DDIM eta must lie in [0, 1], got {eta}"
                    )));
                }
                let ratio = k as f64 / steps as f64;
                Ok((0..steps)
                    .map(|j| ((j + 1) as f64 * ratio).round() as usize - 1)
                    .collect())
            }
        }
    }
}

fn default_sampler() -> Sampler {
    Sampler::ddim(8)
}
fn default_guidance() -> Option<f64> {
    Some(1.2)
}
fn default_true() -> bool {
    true
}
fn default_temperature() -> f64 {
    1.0
}

/// Options of one sampling call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleOptions {
    /// The reverse process (default DDIM with 8 steps, as the paper plans).
    #[serde(default = "default_sampler")]
    pub sampler: Sampler,
    /// Classifier-free guidance scale w of eq. 8 (default 1.2): ε̂ = ε_∅ + w(ε_c − ε_∅),
    /// with the return mask forced to 1 for ε_c and 0 for ε_∅. `None` runs the network
    /// once on the condition exactly as given (no guidance, B rows per step).
    #[serde(default = "default_guidance")]
    pub guidance: Option<f64>,
    /// Clip x̂_0 to [−1, 1] at every step (data are normalised to that range).
    #[serde(default = "default_true")]
    pub clip_denoised: bool,
    /// Scales the initial noise x_K and every injected noise term (1 = the model's
    /// distribution; Decision Diffuser samples at 0.5).
    #[serde(default = "default_temperature")]
    pub temperature: f64,
}

impl Default for SampleOptions {
    fn default() -> Self {
        Self {
            sampler: default_sampler(),
            guidance: default_guidance(),
            clip_denoised: true,
            temperature: default_temperature(),
        }
    }
}

/// Host-side coefficients of one denoising step (see the module docs for the update).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepCoefficients {
    /// The 0-based step index t the network is evaluated at.
    pub t: usize,
    /// √(1/ᾱ_t): x̂_0 = `x0_from_xt`·x_t − `x0_from_eps`·ε.
    pub x0_from_xt: f64,
    /// √(1/ᾱ_t − 1).
    pub x0_from_eps: f64,
    /// a: weight of x̂_0 in x_next.
    pub next_from_x0: f64,
    /// b: weight of x_t in x_next.
    pub next_from_xt: f64,
    /// c: standard deviation of the injected noise (temperature included).
    pub noise_std: f64,
    /// The final step: x_next = x̂_0 (a = 1, b = c = 0 exactly).
    pub last: bool,
}

impl GaussianDiffusion {
    /// The per-step coefficients `opts` implies, in the order they are applied (from
    /// the noisiest step down to the final one).
    pub fn step_coefficients(&self, opts: &SampleOptions) -> Result<Vec<StepCoefficients>> {
        if !(opts.temperature.is_finite() && opts.temperature >= 0.0) {
            return Err(DiffusionError::InvalidConfig(format!(
                "temperature must be >= 0, got {}",
                opts.temperature
            )));
        }
        if let Some(w) = opts.guidance {
            if !w.is_finite() {
                return Err(DiffusionError::InvalidConfig(format!(
                    "guidance scale must be finite, got {w}"
                )));
            }
        }
        let s = self.schedule();
        let ac = s.alphas_cumprod();
        let taus = opts.sampler.timesteps(s.len())?;
        let mut out = Vec::with_capacity(taus.len());
        for i in (0..taus.len()).rev() {
            let t = taus[i];
            let last = i == 0;
            let (a, b, c) = if last {
                (1.0, 0.0, 0.0)
            } else {
                match opts.sampler {
                    Sampler::Ddpm => (
                        s.posterior_mean_coef1()[t],
                        s.posterior_mean_coef2()[t],
                        (0.5 * s.posterior_log_variance_clipped()[t]).exp(),
                    ),
                    Sampler::Ddim { eta, .. } => {
                        let (at, as_) = (ac[t], ac[taus[i - 1]]);
                        let sigma = eta
                            * ((1.0 - as_) / (1.0 - at) * (1.0 - at / as_))
                                .max(0.0)
                                .sqrt();
                        let dir = (1.0 - as_ - sigma * sigma).max(0.0).sqrt();
                        let b = dir / (1.0 - at).sqrt();
                        (as_.sqrt() - b * at.sqrt(), b, sigma)
                    }
                }
            };
            out.push(StepCoefficients {
                t,
                x0_from_xt: s.sqrt_recip_alphas_cumprod()[t],
                x0_from_eps: s.sqrt_recipm1_alphas_cumprod()[t],
                next_from_x0: a,
                next_from_xt: b,
                noise_std: c * opts.temperature,
                last,
            });
        }
        Ok(out)
    }

    /// Plans one batch: x_K = temperature·N(0, I) of shape `[B, horizon, C]` from `rng`,
    /// then [`Self::sample_from`]. Returns the denoised x̂_0 `[B, horizon, C]` with its
    /// first state equal to `state`; the planner executes `x[:, 0, obs_dim..]`.
    pub fn sample(
        &self,
        model: &dyn Denoiser,
        cond: &Condition,
        state: &Tensor,
        horizon: i64,
        opts: &SampleOptions,
        rng: &mut NoiseRng,
    ) -> Result<Tensor> {
        let b = state.size().first().copied().unwrap_or(0);
        let x_init = rng.normal(&[b, horizon, self.transition_dim()]) * opts.temperature;
        self.sample_from(model, cond, state, x_init, opts, rng, None)
    }

    /// Runs the reverse process from the given x_K (`[B, H, C]`, used as is and written
    /// in place by the inpainting, so pass a tensor that is not shared) under
    /// `cond` (`B` rows) with the current normalised states `state` (`[B, obs_dim]`)
    /// inpainted after the initialisation and after every step. `observer`, if given,
    /// sees x after the initial inpainting and after every step (for tests and
    /// diagnostics; it costs nothing when `None`). Runs without gradient tracking.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_from(
        &self,
        model: &dyn Denoiser,
        cond: &Condition,
        state: &Tensor,
        x_init: Tensor,
        opts: &SampleOptions,
        rng: &mut NoiseRng,
        mut observer: Option<&mut dyn FnMut(&Tensor)>,
    ) -> Result<Tensor> {
        let steps = self.step_coefficients(opts)?;
        let size = x_init.size();
        let obs_dim = self.config().obs_dim;
        if size.len() != 3 || size[2] != self.transition_dim() {
            return Err(DiffusionError::Shape(format!(
                "x_init must be [B, H, {}], got {size:?}",
                self.transition_dim()
            )));
        }
        let b = size[0];
        if state.size() != [b, obs_dim] {
            return Err(DiffusionError::Shape(format!(
                "state must be [{b}, {obs_dim}], got {:?}",
                state.size()
            )));
        }
        if cond.batch_size() != b {
            return Err(DiffusionError::Shape(format!(
                "condition has {} rows for a batch of {b}",
                cond.batch_size()
            )));
        }
        let device = x_init.device();
        if state.device() != device || rng.device() != device {
            return Err(DiffusionError::Shape(format!(
                "x_init is on {device:?} but state is on {:?} and the noise stream on {:?}",
                state.device(),
                rng.device()
            )));
        }
        let _no_grad = tch::no_grad_guard();
        let inpaint = self.inpaint();
        let prediction = self.config().prediction;
        let state = state.to_kind(x_init.kind());

        // The network sees [conditional; null] stacked: built once, reused every step.
        let guided_cond = opts.guidance.map(|_| Condition {
            preference: Tensor::cat(&[&cond.preference, &cond.preference], 0),
            weighted_return: Tensor::cat(&[&cond.weighted_return, &cond.weighted_return], 0),
            return_mask: Tensor::cat(
                &[
                    Tensor::ones([b], (Kind::Float, device)),
                    Tensor::zeros([b], (Kind::Float, device)),
                ],
                0,
            ),
        });
        let net_batch = if opts.guidance.is_some() { 2 * b } else { b };

        let mut x = x_init;
        inpaint.apply(&mut x, &state);
        if let Some(obs) = observer.as_mut() {
            obs(&x);
        }
        for step in &steps {
            let t = Tensor::full([net_batch], step.t as i64, (Kind::Int64, device));
            // ε̂ or x̂_0 (guided): both are affine in the output for a fixed x_t, so
            // guidance combines either the same way.
            let out = match (opts.guidance, &guided_cond) {
                (Some(w), Some(gc)) => {
                    let e = model.denoise(&Tensor::cat(&[&x, &x], 0), &t, gc, false);
                    // torch's lerp is exact at both ends (w = 0 gives ε_∅ and w = 1
                    // gives ε_c bit for bit), and fuses eq. 8 into one kernel.
                    e.narrow(0, b, b).lerp(&e.narrow(0, 0, b), w)
                }
                _ => model.denoise(&x, &t, cond, false),
            };
            let mut x0 = match prediction {
                Prediction::Epsilon => &x * step.x0_from_xt - out * step.x0_from_eps,
                Prediction::Sample => out,
            };
            if opts.clip_denoised {
                let _ = x0.clamp_(-1.0, 1.0);
            }
            x = if step.last {
                x0
            } else {
                let mut next = x0 * step.next_from_x0 + &x * step.next_from_xt;
                if step.noise_std > 0.0 {
                    next += rng.normal(&size) * step.noise_std;
                }
                next
            };
            inpaint.apply(&mut x, &state);
            if let Some(obs) = observer.as_mut() {
                obs(&x);
            }
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diffusion::DiffusionConfig;
    use std::cell::RefCell;
    use tch::Device;

    const OBS: i64 = 3;
    const ACT: i64 = 2;

    /// An elementwise, nonlinear test network whose output is affine in the return
    /// mask: ε = 0.8·tanh(x) + 0.05·(t+1)·x + m·r̄ + 0.1·p̄, where m is the return mask,
    /// r̄ the mean weighted return and p̄ the mean preference of the row. Records every
    /// call (batch size, t, return mask).
    struct Toy {
        calls: RefCell<Vec<Call>>,
    }
    /// (batch size, step indices, return mask) of one network call.
    type Call = (i64, Vec<i64>, Vec<f32>);
    impl Toy {
        fn new() -> Self {
            Self {
                calls: RefCell::new(Vec::new()),
            }
        }
    }
    impl Denoiser for Toy {
        fn denoise(&self, x: &Tensor, t: &Tensor, c: &Condition, train: bool) -> Tensor {
            assert!(!train);
            assert!(!x.requires_grad());
            self.calls.borrow_mut().push((
                x.size()[0],
                Vec::try_from(t).unwrap(),
                Vec::try_from(&c.return_mask).unwrap(),
            ));
            let tt = (t.to_kind(Kind::Float) + 1.0).view([-1, 1, 1]) * 0.05;
            let r = c
                .weighted_return
                .mean_dim(-1, true, Kind::Float)
                .unsqueeze(-1);
            let p = c.preference.mean_dim(-1, true, Kind::Float).unsqueeze(-1);
            let m = c.return_mask.view([-1, 1, 1]);
            x.tanh() * 0.8 + x * tt + m * r + p * 0.1
        }
    }

    fn setup(b: i64) -> (GaussianDiffusion, Condition, Tensor, Tensor) {
        let d = GaussianDiffusion::new(DiffusionConfig::new(OBS, ACT), Device::Cpu).unwrap();
        let mut rng = NoiseRng::new(2024, Device::Cpu);
        let cond = Condition {
            preference: rng.uniform(&[b, 2]),
            weighted_return: rng.uniform(&[b, 2]) * 2.0 - 1.0,
            return_mask: Tensor::ones([b], (Kind::Float, Device::Cpu)),
        };
        let state = rng.uniform(&[b, OBS]) * 2.0 - 1.0;
        let x_k = rng.normal(&[b, 16, OBS + ACT]);
        (d, cond, state, x_k)
    }

    fn with_mask(c: &Condition, m: f64) -> Condition {
        Condition {
            preference: c.preference.shallow_clone(),
            weighted_return: c.weighted_return.shallow_clone(),
            return_mask: c.return_mask.ones_like() * m,
        }
    }

    fn run(
        d: &GaussianDiffusion,
        model: &dyn Denoiser,
        c: &Condition,
        s: &Tensor,
        x_k: &Tensor,
        opts: &SampleOptions,
        seed: u64,
    ) -> Tensor {
        let mut rng = NoiseRng::new(seed, Device::Cpu);
        d.sample_from(model, c, s, x_k.copy(), opts, &mut rng, None)
            .unwrap()
    }

    #[test]
    fn ddim_timesteps() {
        assert_eq!(
            Sampler::ddim(20).timesteps(20).unwrap(),
            (0..20).collect::<Vec<_>>()
        );
        assert_eq!(
            Sampler::ddim(8).timesteps(20).unwrap(),
            vec![2, 4, 7, 9, 12, 14, 17, 19]
        );
        assert_eq!(Sampler::ddim(1).timesteps(20).unwrap(), vec![19]);
        assert_eq!(Sampler::ddim(5).timesteps(10).unwrap(), vec![1, 3, 5, 7, 9]);
        for s in 1..=20 {
            let ts = Sampler::ddim(s).timesteps(20).unwrap();
            assert_eq!(ts.len(), s);
            assert_eq!(*ts.last().unwrap(), 19);
            assert!(ts.windows(2).all(|w| w[0] < w[1]));
        }
        assert!(Sampler::ddim(0).timesteps(20).is_err());
        assert!(Sampler::ddim(21).timesteps(20).is_err());
        assert!(Sampler::Ddim { steps: 4, eta: 2.0 }.timesteps(20).is_err());
    }

    #[test]
    fn ddim_eta_one_full_steps_is_the_ddpm_mean_path() {
        let (d, cond, state, x_k) = setup(6);
        let model = Toy::new();
        for clip in [false, true] {
            let ddpm = SampleOptions {
                sampler: Sampler::Ddpm,
                guidance: Some(1.2),
                clip_denoised: clip,
                temperature: 0.0,
            };
            let ddim = SampleOptions {
                sampler: Sampler::Ddim {
                    steps: 20,
                    eta: 1.0,
                },
                ..ddpm.clone()
            };
            let a = run(&d, &model, &cond, &state, &x_k, &ddpm, 1);
            let b = run(&d, &model, &cond, &state, &x_k, &ddim, 2);
            let diff = (&a - &b).abs().max().double_value(&[]);
            assert!(diff < 1e-5, "clip {clip}: max diff {diff}");
            // Control: deterministic DDIM (η = 0) is a different path.
            let ddim0 = SampleOptions {
                sampler: Sampler::ddim(20),
                ..ddpm.clone()
            };
            let c = run(&d, &model, &cond, &state, &x_k, &ddim0, 3);
            assert!((&a - &c).abs().max().double_value(&[]) > 1e-3);
        }
        // Coefficient level: DDIM(η=1) reproduces the posterior-mean coefficients and
        // the posterior standard deviation.
        let p = d
            .step_coefficients(&SampleOptions {
                sampler: Sampler::Ddpm,
                ..Default::default()
            })
            .unwrap();
        let q = d
            .step_coefficients(&SampleOptions {
                sampler: Sampler::Ddim {
                    steps: 20,
                    eta: 1.0,
                },
                ..Default::default()
            })
            .unwrap();
        for (p, q) in p.iter().zip(&q) {
            assert_eq!(p.t, q.t);
            assert!((p.next_from_x0 - q.next_from_x0).abs() < 1e-12);
            assert!((p.next_from_xt - q.next_from_xt).abs() < 1e-12);
            assert!((p.noise_std - q.noise_std).abs() < 1e-9);
        }
    }

    #[test]
    fn ddim_is_deterministic_and_ddpm_is_seeded() {
        let (d, cond, state, x_k) = setup(4);
        let model = Toy::new();
        let ddim = SampleOptions::default();
        assert!(run(&d, &model, &cond, &state, &x_k, &ddim, 1)
            .equal(&run(&d, &model, &cond, &state, &x_k, &ddim, 2)));
        let ddpm = SampleOptions {
            sampler: Sampler::Ddpm,
            ..Default::default()
        };
        let a = run(&d, &model, &cond, &state, &x_k, &ddpm, 1);
        assert!(a.equal(&run(&d, &model, &cond, &state, &x_k, &ddpm, 1)));
        assert!(!a.equal(&run(&d, &model, &cond, &state, &x_k, &ddpm, 2)));
        // `sample` draws x_K from the stream too: same seed, same plan.
        let mut r1 = NoiseRng::new(5, Device::Cpu);
        let mut r2 = NoiseRng::new(5, Device::Cpu);
        let p1 = d.sample(&model, &cond, &state, 8, &ddpm, &mut r1).unwrap();
        let p2 = d.sample(&model, &cond, &state, 8, &ddpm, &mut r2).unwrap();
        assert_eq!(p1.size(), vec![4, 8, OBS + ACT]);
        assert!(p1.equal(&p2));
    }

    #[test]
    fn state_is_inpainted_at_every_step() {
        let (d, cond, state, x_k) = setup(5);
        let model = Toy::new();
        for sampler in [
            Sampler::Ddpm,
            Sampler::ddim(8),
            Sampler::Ddim { steps: 5, eta: 0.5 },
        ] {
            let opts = SampleOptions {
                sampler,
                ..Default::default()
            };
            let mut seen = 0usize;
            let mut check = |x: &Tensor| {
                let s = x.narrow(1, 0, 1).narrow(2, 0, OBS).squeeze_dim(1);
                assert!(s.equal(&state), "state drifted at callback {seen}");
                // The rest evolves (not frozen to the initial noise).
                seen += 1;
            };
            let mut rng = NoiseRng::new(0, Device::Cpu);
            let x = d
                .sample_from(
                    &model,
                    &cond,
                    &state,
                    x_k.copy(),
                    &opts,
                    &mut rng,
                    Some(&mut check),
                )
                .unwrap();
            let n_steps = sampler.timesteps(20).unwrap().len();
            assert_eq!(seen, n_steps + 1);
            assert!(x
                .narrow(1, 0, 1)
                .narrow(2, 0, OBS)
                .squeeze_dim(1)
                .equal(&state));
            assert!(!x.narrow(1, 1, 15).equal(&x_k.narrow(1, 1, 15)));
            // Clipped x̂0 is returned.
            assert!(x.abs().max().double_value(&[]) <= 1.0);
        }
    }

    /// The toy ε-network turned into an x0-network through x̂0 = (x_t − √(1−ᾱ_t) ε̂)/√ᾱ_t.
    struct ToyX0<'a> {
        eps: Toy,
        d: &'a GaussianDiffusion,
    }
    impl Denoiser for ToyX0<'_> {
        fn denoise(&self, x: &Tensor, t: &Tensor, c: &Condition, train: bool) -> Tensor {
            let s = self.d.schedule();
            let pick = |v: &[f64]| {
                let idx = Vec::<i64>::try_from(t).unwrap();
                let vals: Vec<f32> = idx.iter().map(|&i| v[i as usize] as f32).collect();
                Tensor::from_slice(&vals).view([-1, 1, 1])
            };
            let a = pick(s.sqrt_recip_alphas_cumprod());
            let b = pick(s.sqrt_recipm1_alphas_cumprod());
            x * a - self.eps.denoise(x, t, c, train) * b
        }
    }

    #[test]
    fn x0_prediction_samples_like_the_equivalent_eps_network() {
        let (d, cond, state, x_k) = setup(5);
        let mut cfg = d.config().clone();
        cfg.prediction = crate::diffusion::Prediction::Sample;
        let dx = GaussianDiffusion::new(cfg, Device::Cpu).unwrap();
        let model_x0 = ToyX0 {
            eps: Toy::new(),
            d: &d,
        };
        let model_eps = Toy::new();
        for sampler in [Sampler::ddim(8), Sampler::Ddpm] {
            for guidance in [None, Some(1.2)] {
                let opts = SampleOptions {
                    sampler,
                    guidance,
                    clip_denoised: true,
                    temperature: 1.0,
                };
                let a = run(&d, &model_eps, &cond, &state, &x_k, &opts, 4);
                let b = run(&dx, &model_x0, &cond, &state, &x_k, &opts, 4);
                let diff = (&a - &b).abs().max().double_value(&[]);
                assert!(diff < 1e-4, "{sampler:?} {guidance:?}: {diff}");
                // Control: reading the x0-network's output as ε gives another sample.
                let c = run(&d, &model_x0, &cond, &state, &x_k, &opts, 4);
                assert!((&a - &c).abs().max().double_value(&[]) > 1e-2);
            }
        }
    }

    #[test]
    fn guidance_endpoints_and_extrapolation() {
        let (d, cond, state, x_k) = setup(6);
        let model = Toy::new();
        for sampler in [Sampler::ddim(8), Sampler::Ddpm] {
            let guided = |w: f64| SampleOptions {
                sampler,
                guidance: Some(w),
                clip_denoised: false,
                temperature: 1.0,
            };
            let plain = SampleOptions {
                guidance: None,
                ..guided(0.0)
            };
            // w = 1: only the conditional prediction (bit for bit).
            let g1 = run(&d, &model, &cond, &state, &x_k, &guided(1.0), 9);
            let c1 = run(&d, &model, &with_mask(&cond, 1.0), &state, &x_k, &plain, 9);
            assert!(g1.equal(&c1), "w = 1 must equal the conditional sample");
            // w = 0: only the unconditional one.
            let g0 = run(&d, &model, &cond, &state, &x_k, &guided(0.0), 9);
            let c0 = run(&d, &model, &with_mask(&cond, 0.0), &state, &x_k, &plain, 9);
            assert!(g0.equal(&c0), "w = 0 must equal the unconditional sample");
            assert!(!g0.equal(&g1));
            // The toy is affine in the mask, so ε_∅ + w(ε_c − ε_∅) = ε(mask = w): this
            // fails if the stacked halves are swapped or the sign is wrong.
            for w in [1.2, 2.5] {
                let gw = run(&d, &model, &cond, &state, &x_k, &guided(w), 9);
                let cw = run(&d, &model, &with_mask(&cond, w), &state, &x_k, &plain, 9);
                // Float rounding of the two algebraically equal forms accumulates
                // over the steps, so compare relative to the sample's scale.
                let scale = cw.abs().max().double_value(&[]).max(1.0);
                let diff = (&gw - &cw).abs().max().double_value(&[]);
                assert!(
                    diff < 1e-5 * scale * 20.0,
                    "w = {w}: {diff} (scale {scale})"
                );
            }
        }
    }

    #[test]
    fn one_batched_forward_per_step() {
        let b = 7;
        let (d, cond, state, x_k) = setup(b);
        for (sampler, guidance) in [
            (Sampler::ddim(8), Some(1.2)),
            (Sampler::Ddpm, Some(1.2)),
            (Sampler::ddim(3), None),
        ] {
            let model = Toy::new();
            let opts = SampleOptions {
                sampler,
                guidance,
                ..Default::default()
            };
            let _ = run(&d, &model, &cond, &state, &x_k, &opts, 4);
            let calls = model.calls.borrow();
            let taus = sampler.timesteps(20).unwrap();
            assert_eq!(calls.len(), taus.len(), "one network call per step");
            for (call, t) in calls.iter().zip(taus.iter().rev()) {
                let (n, ts, mask) = call;
                if guidance.is_some() {
                    assert_eq!(*n, 2 * b);
                    let ones = vec![1.0f32; b as usize];
                    let zeros = vec![0.0f32; b as usize];
                    assert_eq!(mask[..b as usize], ones[..]);
                    assert_eq!(mask[b as usize..], zeros[..]);
                } else {
                    assert_eq!(*n, b);
                }
                assert!(ts.iter().all(|x| *x == *t as i64), "t = {t}, got {ts:?}");
            }
        }
    }

    #[test]
    fn options_round_trip_through_json() {
        let opts = SampleOptions::default();
        let json = serde_json::to_string(&opts).unwrap();
        assert_eq!(serde_json::from_str::<SampleOptions>(&json).unwrap(), opts);
        let parsed: SampleOptions =
            serde_json::from_str(r#"{"sampler": {"kind": "ddim", "steps": 4}}"#).unwrap();
        assert_eq!(parsed.sampler, Sampler::ddim(4));
        assert_eq!(parsed.guidance, Some(1.2));
        assert!(parsed.clip_denoised);
        let parsed: SampleOptions = serde_json::from_str(
            r#"{"sampler": {"kind": "ddpm"}, "guidance": null, "temperature": 0.5}"#,
        )
        .unwrap();
        assert_eq!(parsed.sampler, Sampler::Ddpm);
        assert_eq!(parsed.guidance, None);
        let cfg: DiffusionConfig =
            serde_json::from_str(r#"{"obs_dim": 11, "act_dim": 3}"#).unwrap();
        assert_eq!(cfg, DiffusionConfig::new(11, 3));
    }

    #[test]
    fn rejects_bad_shapes() {
        let (d, cond, state, x_k) = setup(3);
        let model = Toy::new();
        let opts = SampleOptions::default();
        let mut rng = NoiseRng::new(0, Device::Cpu);
        let bad_state = state.narrow(0, 0, 2);
        assert!(d
            .sample_from(&model, &cond, &bad_state, x_k.copy(), &opts, &mut rng, None)
            .is_err());
        let bad_x = x_k.narrow(2, 0, 4);
        assert!(d
            .sample_from(&model, &cond, &state, bad_x, &opts, &mut rng, None)
            .is_err());
        let bad = SampleOptions {
            sampler: Sampler::ddim(30),
            ..Default::default()
        };
        assert!(d
            .sample_from(&model, &cond, &state, x_k.copy(), &bad, &mut rng, None)
            .is_err());
        assert!(model.calls.borrow().is_empty());
    }
}
