//! Reverse-process samplers (DDPM ancestral sampling, DDIM and DPM-Solver++(2M)) with
//! classifier-free guidance (paper eq. 8) and state inpainting (Alg. 2).
//!
//! One loop ([`GaussianDiffusion::sample_from`]) serves every sampler: each step
//! evaluates the network (guided), recovers x̂_0 = (x_t − √(1−ᾱ_t) ε)/√ᾱ_t (or, for an
//! x_0-predicting network, takes its output as x̂_0), optionally clips it to [−1, 1],
//! and hands x_t and x̂_0 to a [`Solver`], which moves to the next noise level. A solver
//! may keep state between the steps of one call, so one-step samplers and multistep
//! ones are peers: [`Sampler`] names the solver and its settings, and
//! [`GaussianDiffusion::solver`] builds a fresh one per call.
//!
//! The one-step samplers (DDPM, DDIM) move with
//!
//! x_next = a·x̂_0 + b·x_t + c·z,  z ~ N(0, I),
//!
//! where (a, b, c) depend only on the step ([`StepCoefficients`]). For DDPM (a, b) are the posterior-mean
//! coefficients and c the posterior standard deviation; for DDIM they follow from
//! x_s = √ᾱ_s x̂_0 + √(1 − ᾱ_s − σ²) ε′ + σ z with ε′ = (x_t − √ᾱ_t x̂_0)/√(1 − ᾱ_t),
//! i.e. the noise direction re-derived from the (clipped) x̂_0. With that choice DDIM
//! with η = 1 over all K steps *is* the DDPM posterior-mean step, clipping included
//! (tested), whereas η = 0 is the deterministic DDIM/probability-flow-like update.
//!
//! DPM-Solver++(2M) (Lu et al. 2022, the multistep data-prediction solver, Alg. 2 there)
//! visits the same steps as DDIM and extrapolates x̂_0 linearly in λ = ln(α/σ) from the
//! previous step's: with h = λ_next − λ_t and r = h_prev / h,
//! D = (1 + 1/(2r)) x̂_0 − 1/(2r) x̂_0,prev and x_next = (σ_next/σ_t) x_t − α_next (e^{−h} − 1) D.
//! Its first step (no previous x̂_0) is the DDIM step with η = 0. It is deterministic:
//! the temperature scales x_K only.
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
    /// DPM-Solver++(2M) over the same `steps ≤ K` steps as DDIM: second order from the
    /// second step on, deterministic.
    #[serde(rename = "dpm_solver_2m")]
    DpmSolver2m {
        /// Number of denoising steps (network evaluations).
        steps: usize,
    },
}

impl Sampler {
    /// Deterministic DDIM (η = 0) with `steps` steps (the paper plans with 8).
    pub fn ddim(steps: usize) -> Self {
        Sampler::Ddim { steps, eta: 0.0 }
    }

    /// Checks DDIM's η ∈ [0, 1] (NaN included); the message names the key.
    pub fn validate(&self) -> Result<()> {
        if let Sampler::Ddim { eta, .. } = *self {
            if !(0.0..=1.0).contains(&eta) {
                return Err(DiffusionError::InvalidConfig(format!(
                    "sampler.eta = {eta}: DDIM's eta must lie in [0, 1]"
                )));
            }
        }
        Ok(())
    }

    /// The number of network evaluations it was given (`None` for DDPM, which visits
    /// all K steps).
    pub fn steps(&self) -> Option<usize> {
        match *self {
            Sampler::Ddpm => None,
            Sampler::Ddim { steps, .. } | Sampler::DpmSolver2m { steps } => Some(steps),
        }
    }

    /// The 0-based step indices visited, ascending, for a schedule of `k` steps. DDIM
    /// and DPM-Solver++ use "trailing" spacing τ_j = round((j+1)·K/S) − 1, j = 0..S−1:
    /// uniform, ending at K−1 (the step whose marginal x_K ~ N(0, I) approximates), and
    /// equal to 0..K−1 when S = K.
    pub fn timesteps(&self, k: usize) -> Result<Vec<usize>> {
        self.validate()?;
        let Some(steps) = self.steps() else {
            return Ok((0..k).collect());
        };
        if steps == 0 || steps > k {
            return Err(DiffusionError::InvalidConfig(format!(
                "sampler steps must lie in 1..={k}, got {steps}"
            )));
        }
        let ratio = k as f64 / steps as f64;
        Ok((0..steps)
            .map(|j| ((j + 1) as f64 * ratio).round() as usize - 1)
            .collect())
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
    /// once on the condition exactly as given (no guidance, B rows per step); w = 1 runs
    /// it once on the conditional rows alone (also B rows).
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

/// A reverse-process solver for one sampling call: the steps at which the network is
/// evaluated, and how x moves from one to the next given the network's x̂_0. It may keep
/// state between steps (a multistep solver remembers earlier x̂_0).
pub trait Solver {
    /// The 0-based diffusion steps the network is evaluated at, noisiest first.
    fn steps(&self) -> &[usize];
    /// x at the next visited step (after the last one: the sample) from x_t at the
    /// `i`-th visited step and the network's (guided, clipped) x̂_0 there.
    fn step(&mut self, i: usize, x_t: &Tensor, x0: Tensor, rng: &mut NoiseRng) -> Tensor;
}

/// DDPM and DDIM: each step a fixed affine map of (x̂_0, x_t) plus scaled noise.
struct OneStepSolver {
    steps: Vec<usize>,
    coefficients: Vec<StepCoefficients>,
}

impl Solver for OneStepSolver {
    fn steps(&self) -> &[usize] {
        &self.steps
    }

    fn step(&mut self, i: usize, x_t: &Tensor, x0: Tensor, rng: &mut NoiseRng) -> Tensor {
        let c = &self.coefficients[i];
        if c.last {
            return x0;
        }
        let mut next = x0 * c.next_from_x0 + x_t * c.next_from_xt;
        if c.noise_std > 0.0 {
            next += rng.normal(&x_t.size()) * c.noise_std;
        }
        next
    }
}

/// DPM-Solver++(2M) (see the module docs).
struct DpmSolver2m {
    steps: Vec<usize>,
    /// (α, σ, λ) at each visited step, noisiest first.
    levels: Vec<(f64, f64, f64)>,
    /// x̂_0 of the previous step.
    previous: Option<Tensor>,
}

impl Solver for DpmSolver2m {
    fn steps(&self) -> &[usize] {
        &self.steps
    }

    fn step(&mut self, i: usize, x_t: &Tensor, x0: Tensor, _rng: &mut NoiseRng) -> Tensor {
        if i + 1 == self.steps.len() {
            return x0;
        }
        let (_, sigma_t, lambda_t) = self.levels[i];
        let (alpha_n, sigma_n, lambda_n) = self.levels[i + 1];
        let h = lambda_n - lambda_t;
        let d = match self.previous.take() {
            Some(prev) => {
                let r = (lambda_t - self.levels[i - 1].2) / h;
                &x0 * (1.0 + 0.5 / r) - prev * (0.5 / r)
            }
            None => x0.shallow_clone(),
        };
        self.previous = Some(x0);
        x_t * (sigma_n / sigma_t) - d * (alpha_n * ((-h).exp() - 1.0))
    }
}

impl GaussianDiffusion {
    /// A fresh solver for one sampling call with `opts` (checks the options).
    pub fn solver(&self, opts: &SampleOptions) -> Result<Box<dyn Solver>> {
        if let Sampler::DpmSolver2m { .. } = opts.sampler {
            check_options(opts)?;
            let ac = self.schedule().alphas_cumprod();
            let steps: Vec<usize> = opts
                .sampler
                .timesteps(ac.len())?
                .into_iter()
                .rev()
                .collect();
            let levels = steps
                .iter()
                .map(|&t| {
                    let (alpha, sigma) = (ac[t].sqrt(), (1.0 - ac[t]).sqrt());
                    (alpha, sigma, (alpha / sigma).ln())
                })
                .collect();
            return Ok(Box::new(DpmSolver2m {
                steps,
                levels,
                previous: None,
            }));
        }
        let coefficients = self.step_coefficients(opts)?;
        Ok(Box::new(OneStepSolver {
            steps: coefficients.iter().map(|c| c.t).collect(),
            coefficients,
        }))
    }

    /// The per-step coefficients of a one-step sampler (DDPM, DDIM) under `opts`, in
    /// the order they are applied (from the noisiest step down to the final one).
    pub fn step_coefficients(&self, opts: &SampleOptions) -> Result<Vec<StepCoefficients>> {
        check_options(opts)?;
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
                    Sampler::DpmSolver2m { .. } => {
                        return Err(DiffusionError::InvalidConfig(
                            "DPM-Solver++(2M) is a multistep solver without fixed one-step \
                             coefficients"
                                .into(),
                        ))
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
}

/// The largest guidance scale |w| accepted. The network's outputs are float32, so a
/// finite double such as 1e300 would overflow in eq. 8; the scales used in the literature
/// are below 10 (Decision Diffuser 1.2, MODULI 1.5).
pub const MAX_GUIDANCE: f64 = 100.0;

/// The largest sampler temperature accepted: 1 is the full DDPM noise, and a temperature
/// far above it only draws x_K and the injected noise outside the range training saw.
pub const MAX_TEMPERATURE: f64 = 10.0;

/// Checks a guidance scale w: finite and |w| <= [`MAX_GUIDANCE`].
pub fn check_guidance(w: f64) -> Result<()> {
    if !(w.is_finite() && w.abs() <= MAX_GUIDANCE) {
        return Err(DiffusionError::InvalidConfig(format!(
            "guidance = {w:?}: expected a number in [-{MAX_GUIDANCE}, {MAX_GUIDANCE}]"
        )));
    }
    Ok(())
}

/// Checks a sampler temperature: in [0, [`MAX_TEMPERATURE`]].
pub fn check_temperature(t: f64) -> Result<()> {
    if !(t.is_finite() && (0.0..=MAX_TEMPERATURE).contains(&t)) {
        return Err(DiffusionError::InvalidConfig(format!(
            "temperature = {t:?}: expected a number in [0, {MAX_TEMPERATURE}]"
        )));
    }
    Ok(())
}

/// The checks of the options every solver shares.
fn check_options(opts: &SampleOptions) -> Result<()> {
    check_temperature(opts.temperature)?;
    if let Some(w) = opts.guidance {
        check_guidance(w)?;
    }
    Ok(())
}

impl GaussianDiffusion {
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
        let mut solver = self.solver(opts)?;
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

        // w = 1 is the conditional network alone (eq. 8 gives ε_c exactly): B rows with
        // the return mask forced to 1, not 2B stacked rows of which the null half would
        // be weighted 0.
        let conditional = (opts.guidance == Some(1.0)).then(|| Condition {
            preference: cond.preference.shallow_clone(),
            value: cond.value.shallow_clone(),
            value_mask: Tensor::ones([b], (Kind::Float, device)),
            extra: cond.extra.iter().map(Tensor::shallow_clone).collect(),
        });
        let guidance = opts.guidance.filter(|&w| w != 1.0);
        // The network sees [conditional; null] stacked: built once, reused every step.
        let guided_cond = guidance.map(|_| {
            cond.stacked(
                Tensor::cat(
                    &[
                        Tensor::ones([b], (Kind::Float, device)),
                        Tensor::zeros([b], (Kind::Float, device)),
                    ],
                    0,
                ),
                None,
            )
        });
        let net_batch = if guidance.is_some() { 2 * b } else { b };
        let cond = conditional.as_ref().unwrap_or(cond);

        let mut x = x_init;
        inpaint.apply(&mut x, &state);
        if let Some(obs) = observer.as_mut() {
            obs(&x);
        }
        let schedule = self.schedule();
        let steps = solver.steps().to_vec();
        for (i, &t_step) in steps.iter().enumerate() {
            let t = Tensor::full([net_batch], t_step as i64, (Kind::Int64, device));
            // ε̂ or x̂_0 (guided): both are affine in the output for a fixed x_t, so
            // guidance combines either the same way.
            let out = match (guidance, &guided_cond) {
                (Some(w), Some(gc)) => {
                    let e = model.denoise(&Tensor::cat(&[&x, &x], 0), &t, gc, false);
                    // torch's lerp is exact at both ends (w = 0 gives ε_∅ and w = 1
                    // gives ε_c bit for bit), and fuses eq. 8 into one kernel.
                    e.narrow(0, b, b).lerp(&e.narrow(0, 0, b), w)
                }
                _ => model.denoise(&x, &t, cond, false),
            };
            let mut x0 = match prediction {
                Prediction::Epsilon => {
                    &x * schedule.sqrt_recip_alphas_cumprod()[t_step]
                        - out * schedule.sqrt_recipm1_alphas_cumprod()[t_step]
                }
                Prediction::Sample => out,
            };
            if opts.clip_denoised {
                let _ = x0.clamp_(-1.0, 1.0);
            }
            x = solver.step(i, &x, x0, rng);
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
                Vec::try_from(&c.value_mask).unwrap(),
            ));
            let tt = (t.to_kind(Kind::Float) + 1.0).view([-1, 1, 1]) * 0.05;
            let r = c.value.mean_dim(-1, true, Kind::Float).unsqueeze(-1);
            let p = c.preference.mean_dim(-1, true, Kind::Float).unsqueeze(-1);
            let m = c.value_mask.view([-1, 1, 1]);
            x.tanh() * 0.8 + x * tt + m * r + p * 0.1
        }
    }

    fn setup(b: i64) -> (GaussianDiffusion, Condition, Tensor, Tensor) {
        let d = GaussianDiffusion::new(DiffusionConfig::new(OBS, ACT), Device::Cpu).unwrap();
        let mut rng = NoiseRng::new(2024, Device::Cpu);
        let cond = Condition {
            extra: Vec::new(),
            preference: rng.uniform(&[b, 2]),
            value: rng.uniform(&[b, 2]) * 2.0 - 1.0,
            value_mask: Tensor::ones([b], (Kind::Float, Device::Cpu)),
        };
        let state = rng.uniform(&[b, OBS]) * 2.0 - 1.0;
        let x_k = rng.normal(&[b, 16, OBS + ACT]);
        (d, cond, state, x_k)
    }

    fn with_mask(c: &Condition, m: f64) -> Condition {
        Condition {
            extra: Vec::new(),
            preference: c.preference.shallow_clone(),
            value: c.value.shallow_clone(),
            value_mask: c.value_mask.ones_like() * m,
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

    /// A denoiser whose output depends on a method-specific input in `Condition::extra`:
    /// it checks that the input comes with every row the network sees.
    struct ReadsExtra;
    impl Denoiser for ReadsExtra {
        fn denoise(&self, x: &Tensor, _t: &Tensor, c: &Condition, _train: bool) -> Tensor {
            assert_eq!(c.extra.len(), 1, "the extra input is passed on");
            assert_eq!(
                c.extra[0].size()[0],
                x.size()[0],
                "one extra row per sample"
            );
            x * 0.5 + c.extra[0].view([-1, 1, 1])
        }
    }

    #[test]
    fn extra_condition_inputs_reach_the_network_with_and_without_guidance() {
        let (d, mut cond, state, x_k) = setup(3);
        cond.extra = vec![Tensor::from_slice(&[0.1f32, -0.2, 0.3])];
        for guidance in [None, Some(1.2)] {
            let opts = SampleOptions {
                guidance,
                ..SampleOptions::default()
            };
            let x0 = run(&d, &ReadsExtra, &cond, &state, &x_k, &opts, 5);
            assert_eq!(x0.size()[0], 3);
        }
        // The null copy keeps the extras; only the mask differs.
        let both = cond.stacked(Tensor::from_slice(&[1f32, 1., 1., 0., 0., 0.]), None);
        assert_eq!(both.extra[0].size(), [6]);
        assert!(both.extra[0].narrow(0, 3, 3).equal(&cond.extra[0]));
        assert_eq!(
            cond.with_value_mask(cond.value_mask.zeros_like())
                .extra
                .len(),
            1
        );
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
    fn dpm_solver_2m_starts_as_ddim_and_then_differs() {
        let (d, cond, state, x_k) = setup(5);
        let model = Toy::new();
        let opts = |sampler| SampleOptions {
            sampler,
            guidance: Some(1.2),
            clip_denoised: false,
            temperature: 1.0,
        };
        // With two steps there is one update, the first-order one: DDIM's (η = 0).
        let a = run(&d, &model, &cond, &state, &x_k, &opts(Sampler::ddim(2)), 1);
        let b = run(
            &d,
            &model,
            &cond,
            &state,
            &x_k,
            &opts(Sampler::DpmSolver2m { steps: 2 }),
            1,
        );
        let diff = (&a - &b).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "first step differs from DDIM by {diff}");
        // From the second update on it uses the previous x̂_0.
        let c = run(&d, &model, &cond, &state, &x_k, &opts(Sampler::ddim(8)), 1);
        let e = run(
            &d,
            &model,
            &cond,
            &state,
            &x_k,
            &opts(Sampler::DpmSolver2m { steps: 8 }),
            1,
        );
        assert!((&c - &e).abs().max().double_value(&[]) > 1e-4);
        assert_eq!(
            Sampler::DpmSolver2m { steps: 8 }.timesteps(20).unwrap(),
            Sampler::ddim(8).timesteps(20).unwrap()
        );
        assert!(Sampler::DpmSolver2m { steps: 21 }.timesteps(20).is_err());
        assert!(d
            .step_coefficients(&opts(Sampler::DpmSolver2m { steps: 8 }))
            .is_err());
    }

    /// The exact x̂_0 network for data whose every element is N(μ, s²) independently:
    /// E[x_0 | x_t] = μ + α s² / (α² s² + σ²) · (x_t − α μ).
    struct GaussianX0 {
        alphas_cumprod: Vec<f64>,
        mean: f64,
        std: f64,
    }

    impl Denoiser for GaussianX0 {
        fn denoise(&self, x: &Tensor, t: &Tensor, _c: &Condition, _train: bool) -> Tensor {
            let ac = self.alphas_cumprod[t.int64_value(&[0]) as usize];
            let (alpha, var) = (ac.sqrt(), self.std * self.std);
            let gain = alpha * var / (ac * var + (1.0 - ac));
            (x - alpha * self.mean) * gain + self.mean
        }
    }

    #[test]
    fn dpm_solver_2m_samples_a_known_gaussian_closer_than_ddim_in_few_steps() {
        let mut cfg = DiffusionConfig::new(OBS, ACT);
        cfg.prediction = crate::diffusion::Prediction::Sample;
        let d = GaussianDiffusion::new(cfg, Device::Cpu).unwrap();
        let model = GaussianX0 {
            alphas_cumprod: d.schedule().alphas_cumprod().to_vec(),
            mean: 0.3,
            std: 0.2,
        };
        let b = 4096;
        let mut rng = NoiseRng::new(7, Device::Cpu);
        let x_k = rng.normal(&[b, 4, OBS + ACT]);
        let state = Tensor::zeros([b, OBS], (Kind::Float, Device::Cpu));
        let cond = Condition {
            extra: Vec::new(),
            preference: Tensor::zeros([b, 2], (Kind::Float, Device::Cpu)),
            value: Tensor::zeros([b, 2], (Kind::Float, Device::Cpu)),
            value_mask: Tensor::ones([b], (Kind::Float, Device::Cpu)),
        };
        // Both samplers end with x̂_0 at their least noisy step t_min (trailing spacing:
        // t_min = 4 for 4 of 20 steps), the posterior mean there. Had the solver moved
        // x exactly along the probability-flow ODE, x_{t_min} would be N(αμ, α²s² + σ²)
        // and that last x̂_0 would have mean μ and std α s² / √(α²s² + σ²): the target.
        let t_min = Sampler::ddim(4).timesteps(20).unwrap()[0];
        let ac = d.schedule().alphas_cumprod()[t_min];
        let target_std = ac.sqrt() * 0.04 / (ac * 0.04 + 1.0 - ac).sqrt();
        // Error of the sampled (mean, std) over the rows that are not inpainted.
        let error = |sampler| {
            let opts = SampleOptions {
                sampler,
                guidance: None,
                clip_denoised: false,
                temperature: 1.0,
            };
            let x = run(&d, &model, &cond, &state, &x_k, &opts, 1).narrow(1, 1, 3);
            let (m, sd) = (
                x.mean(Kind::Float).double_value(&[]),
                x.std(true).double_value(&[]),
            );
            ((m - 0.3).abs(), (sd - target_std).abs())
        };
        let (ddim_m, ddim_s) = error(Sampler::ddim(4));
        let (dpm_m, dpm_s) = error(Sampler::DpmSolver2m { steps: 4 });
        eprintln!(
            "4 steps, target std {target_std:.4}: DDIM mean/std error {ddim_m:.4}/{ddim_s:.4}, \
             DPM-Solver++(2M) {dpm_m:.4}/{dpm_s:.4}"
        );
        assert!(dpm_s < ddim_s, "std error: DPM {dpm_s} vs DDIM {ddim_s}");
        assert!(dpm_m < 0.01, "DPM-Solver++(2M) mean error {dpm_m}");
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
            (Sampler::ddim(2), Some(1.0)),
        ] {
            let model = Toy::new();
            let opts = SampleOptions {
                sampler,
                guidance,
                ..Default::default()
            };
            let _ = run(&d, &model, &with_mask(&cond, 0.0), &state, &x_k, &opts, 4);
            let calls = model.calls.borrow();
            let taus = sampler.timesteps(20).unwrap();
            assert_eq!(calls.len(), taus.len(), "one network call per step");
            for (call, t) in calls.iter().zip(taus.iter().rev()) {
                let (n, ts, mask) = call;
                if guidance == Some(1.0) {
                    // w = 1: the conditional rows alone, their return mask forced to 1
                    // (the condition passed in has a zero mask).
                    assert_eq!(*n, b);
                    assert_eq!(mask[..], vec![1.0f32; b as usize][..]);
                } else if guidance.is_some() {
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
