//! The discrete DDPM noise schedule (cosine β schedule of Nichol & Dhariwal) and every
//! coefficient derived from it.
//!
//! Indices are 0-based: step `t ∈ {0, …, K−1}` here is the paper's diffusion step
//! `k = t + 1`, exactly as in Decision Diffuser / Diffuser, whose networks also receive
//! the 0-based index.

use crate::error::{DiffusionError, Result};
use tch::{Device, Kind, Tensor};

/// Offset `s` of the cosine schedule used by Diffuser, Decision Diffuser and
/// improved-DDPM; it keeps β_0 from being vanishingly small.
pub const COSINE_S: f64 = 0.008;

/// Upper clip of β: the cosine schedule gives β_{K−1} = 1 (ᾱ_K = 0), which would make
/// √(1/ᾱ) infinite; 0.999 is the clip of all three reference code bases.
pub const MAX_BETA: f64 = 0.999;

/// Lower clamp of the posterior variance before taking its logarithm: the variance is
/// exactly 0 at t = 0 (DDPM / Diffuser use the same 1e-20).
pub const POSTERIOR_VARIANCE_FLOOR: f64 = 1e-20;

/// A discrete noise schedule of `K` steps with all the DDPM coefficients, stored in f64
/// so that the host-side step arithmetic of the samplers is exact to double precision
/// (the reference code computes them in float32; the difference is below 1e-7).
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseSchedule {
    betas: Vec<f64>,
    alphas: Vec<f64>,
    alphas_cumprod: Vec<f64>,
    alphas_cumprod_prev: Vec<f64>,
    sqrt_alphas_cumprod: Vec<f64>,
    sqrt_one_minus_alphas_cumprod: Vec<f64>,
    sqrt_recip_alphas_cumprod: Vec<f64>,
    sqrt_recipm1_alphas_cumprod: Vec<f64>,
    posterior_variance: Vec<f64>,
    posterior_log_variance_clipped: Vec<f64>,
    posterior_mean_coef1: Vec<f64>,
    posterior_mean_coef2: Vec<f64>,
}

impl NoiseSchedule {
    /// Bytes a schedule of `k` steps takes: its 12 f64 tables and a few more while they
    /// are computed and copied to tensors (for memory estimates before it is built).
    pub fn bytes(k: usize) -> u128 {
        (k as u128).saturating_mul(16 * 8)
    }

    /// The cosine schedule with the standard offset [`COSINE_S`] over `k` steps.
    pub fn cosine(k: usize) -> Result<Self> {
        Self::cosine_with_offset(k, COSINE_S)
    }

    /// The cosine schedule with offset `s`: f(u) = cos²((u + s)/(1 + s) · π/2),
    /// β_t = min(1 − f((t+1)/K)/f(t/K), 0.999) for t = 0..K−1 (Diffuser's
    /// `cosine_beta_schedule`, identical to improved-DDPM's `betas_for_alpha_bar`).
    pub fn cosine_with_offset(k: usize, s: f64) -> Result<Self> {
        if k == 0 {
            return Err(DiffusionError::InvalidConfig(
                "the schedule needs at least one step".into(),
            ));
        }
        if !(s.is_finite() && s >= 0.0) {
            return Err(DiffusionError::InvalidConfig(format!(
                "cosine offset s must be finite and >= 0, got {s}"
            )));
        }
        let f = |u: f64| {
            (((u + s) / (1.0 + s)) * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        let kf = k as f64;
        let betas = (0..k)
            .map(|t| (1.0 - f((t + 1) as f64 / kf) / f(t as f64 / kf)).clamp(0.0, MAX_BETA))
            .collect();
        Self::from_betas(betas)
    }

    /// Builds every coefficient from a β sequence (each β in (0, 1)); exposed so that
    /// other schedules (e.g. linear) can be used with the same samplers.
    pub fn from_betas(betas: Vec<f64>) -> Result<Self> {
        if betas.is_empty() {
            return Err(DiffusionError::InvalidConfig("empty β schedule".into()));
        }
        if let Some(b) = betas.iter().find(|b| !(**b > 0.0 && **b < 1.0)) {
            return Err(DiffusionError::InvalidConfig(format!(
                "every β must lie in (0, 1), got {b}"
            )));
        }
        let alphas: Vec<f64> = betas.iter().map(|b| 1.0 - b).collect();
        // ᾱ is recomputed as the product of the (clipped) α, as the reference code does,
        // so the clip of the last β is reflected in ᾱ_{K−1}.
        let alphas_cumprod: Vec<f64> = alphas
            .iter()
            .scan(1.0, |acc, a| {
                *acc *= a;
                Some(*acc)
            })
            .collect();
        let alphas_cumprod_prev: Vec<f64> = std::iter::once(1.0)
            .chain(alphas_cumprod[..alphas_cumprod.len() - 1].iter().copied())
            .collect();
        let map = |v: &[f64], f: &dyn Fn(f64) -> f64| v.iter().map(|x| f(*x)).collect::<Vec<_>>();
        let sqrt_alphas_cumprod = map(&alphas_cumprod, &|a| a.sqrt());
        let sqrt_one_minus_alphas_cumprod = map(&alphas_cumprod, &|a| (1.0 - a).sqrt());
        let sqrt_recip_alphas_cumprod = map(&alphas_cumprod, &|a| (1.0 / a).sqrt());
        let sqrt_recipm1_alphas_cumprod = map(&alphas_cumprod, &|a| (1.0 / a - 1.0).sqrt());
        let n = betas.len();
        let mut posterior_variance = Vec::with_capacity(n);
        let mut posterior_mean_coef1 = Vec::with_capacity(n);
        let mut posterior_mean_coef2 = Vec::with_capacity(n);
        for t in 0..n {
            let (b, a, ac, acp) = (
                betas[t],
                alphas[t],
                alphas_cumprod[t],
                alphas_cumprod_prev[t],
            );
            // q(x_{t−1} | x_t, x_0) = N(c1·x_0 + c2·x_t, β̃_t) (Ho et al. 2020, eq. 7).
            posterior_variance.push(b * (1.0 - acp) / (1.0 - ac));
            posterior_mean_coef1.push(b * acp.sqrt() / (1.0 - ac));
            posterior_mean_coef2.push((1.0 - acp) * a.sqrt() / (1.0 - ac));
        }
        let posterior_log_variance_clipped = map(&posterior_variance, &|v| {
            v.max(POSTERIOR_VARIANCE_FLOOR).ln()
        });
        Ok(Self {
            betas,
            alphas,
            alphas_cumprod,
            alphas_cumprod_prev,
            sqrt_alphas_cumprod,
            sqrt_one_minus_alphas_cumprod,
            sqrt_recip_alphas_cumprod,
            sqrt_recipm1_alphas_cumprod,
            posterior_variance,
            posterior_log_variance_clipped,
            posterior_mean_coef1,
            posterior_mean_coef2,
        })
    }

    /// Number of diffusion steps K.
    pub fn len(&self) -> usize {
        self.betas.len()
    }

    /// Always false (a schedule has at least one step); provided for API symmetry.
    pub fn is_empty(&self) -> bool {
        self.betas.is_empty()
    }

    /// β_t.
    pub fn betas(&self) -> &[f64] {
        &self.betas
    }
    /// α_t = 1 − β_t.
    pub fn alphas(&self) -> &[f64] {
        &self.alphas
    }
    /// ᾱ_t = Π_{i ≤ t} α_i.
    pub fn alphas_cumprod(&self) -> &[f64] {
        &self.alphas_cumprod
    }
    /// ᾱ_{t−1}, with ᾱ_{−1} = 1.
    pub fn alphas_cumprod_prev(&self) -> &[f64] {
        &self.alphas_cumprod_prev
    }
    /// √ᾱ_t.
    pub fn sqrt_alphas_cumprod(&self) -> &[f64] {
        &self.sqrt_alphas_cumprod
    }
    /// √(1 − ᾱ_t).
    pub fn sqrt_one_minus_alphas_cumprod(&self) -> &[f64] {
        &self.sqrt_one_minus_alphas_cumprod
    }
    /// √(1/ᾱ_t), the x_t coefficient of x̂_0 = √(1/ᾱ)·x_t − √(1/ᾱ − 1)·ε.
    pub fn sqrt_recip_alphas_cumprod(&self) -> &[f64] {
        &self.sqrt_recip_alphas_cumprod
    }
    /// √(1/ᾱ_t − 1), the ε coefficient of x̂_0.
    pub fn sqrt_recipm1_alphas_cumprod(&self) -> &[f64] {
        &self.sqrt_recipm1_alphas_cumprod
    }
    /// Posterior variance β̃_t = β_t (1 − ᾱ_{t−1})/(1 − ᾱ_t) (0 at t = 0).
    pub fn posterior_variance(&self) -> &[f64] {
        &self.posterior_variance
    }
    /// ln max(β̃_t, 1e-20).
    pub fn posterior_log_variance_clipped(&self) -> &[f64] {
        &self.posterior_log_variance_clipped
    }
    /// x_0 coefficient of the posterior mean: β_t √ᾱ_{t−1}/(1 − ᾱ_t).
    pub fn posterior_mean_coef1(&self) -> &[f64] {
        &self.posterior_mean_coef1
    }
    /// x_t coefficient of the posterior mean: (1 − ᾱ_{t−1}) √α_t/(1 − ᾱ_t).
    pub fn posterior_mean_coef2(&self) -> &[f64] {
        &self.posterior_mean_coef2
    }

    /// A float32 tensor `[K]` on `device` from one of the coefficient slices (for
    /// per-sample gathers in the training loss, where every row has its own t).
    pub fn to_tensor(values: &[f64], device: Device) -> Tensor {
        let v: Vec<f32> = values.iter().map(|x| *x as f32).collect();
        Tensor::from_slice(&v)
            .to_kind(Kind::Float)
            .to_device(device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form written out independently of the implementation.
    fn f(u: f64) -> f64 {
        let s = 0.008;
        (((u + s) / 1.008) * std::f64::consts::PI / 2.0)
            .cos()
            .powi(2)
    }

    #[test]
    fn cosine_matches_closed_form() {
        let k = 20;
        let sch = NoiseSchedule::cosine(k).unwrap();
        assert_eq!(sch.len(), k);
        for t in [0usize, 1, 5, 12, 18] {
            let beta = 1.0 - f((t + 1) as f64 / 20.0) / f(t as f64 / 20.0);
            assert!((sch.betas()[t] - beta).abs() < 1e-12, "beta_{t}");
            // Unclipped steps: ᾱ_t telescopes to f((t+1)/K)/f(0).
            let ac = f((t + 1) as f64 / 20.0) / f(0.0);
            assert!(
                (sch.alphas_cumprod()[t] - ac).abs() < 1e-12,
                "alpha_bar_{t}"
            );
        }
        // Hand values (numpy, float64) for K = 20.
        assert!((sch.betas()[0] - 0.007_992_72).abs() < 1e-7);
        assert!((sch.alphas_cumprod()[9] - 0.493_843_59).abs() < 1e-7);
        // The last β is clipped: f(1) ≈ 0.
        assert_eq!(sch.betas()[k - 1], 0.999);
        let ac_last = f(19.0 / 20.0) / f(0.0) * 0.001;
        assert!((sch.alphas_cumprod()[k - 1] - ac_last).abs() < 1e-15);
    }

    #[test]
    fn alpha_bar_decreases_and_beta_is_bounded() {
        for k in [1usize, 2, 8, 20, 200] {
            let sch = NoiseSchedule::cosine(k).unwrap();
            let ac = sch.alphas_cumprod();
            assert!(ac[0] < 1.0 && ac[0] > 0.0);
            for w in ac.windows(2) {
                assert!(w[1] < w[0], "alpha_bar must strictly decrease (K = {k})");
            }
            assert!(sch.betas().iter().all(|b| *b > 0.0 && *b <= 0.999));
        }
    }

    #[test]
    fn posterior_coefficients_follow_ddpm() {
        let sch = NoiseSchedule::cosine(20).unwrap();
        for t in [1usize, 7, 19] {
            let b = sch.betas()[t];
            let ac = sch.alphas_cumprod()[t];
            let acp = sch.alphas_cumprod()[t - 1];
            assert_eq!(sch.alphas_cumprod_prev()[t], acp);
            let var = b * (1.0 - acp) / (1.0 - ac);
            assert!((sch.posterior_variance()[t] - var).abs() < 1e-14);
            assert!((sch.posterior_log_variance_clipped()[t] - var.ln()).abs() < 1e-12);
            let c1 = b * acp.sqrt() / (1.0 - ac);
            let c2 = (1.0 - acp) * (1.0 - b).sqrt() / (1.0 - ac);
            assert!((sch.posterior_mean_coef1()[t] - c1).abs() < 1e-14);
            assert!((sch.posterior_mean_coef2()[t] - c2).abs() < 1e-14);
            // x̂0 coefficients invert q(x_t | x_0).
            let r1 = sch.sqrt_recip_alphas_cumprod()[t];
            let r2 = sch.sqrt_recipm1_alphas_cumprod()[t];
            assert!((r1 * sch.sqrt_alphas_cumprod()[t] - 1.0).abs() < 1e-12);
            assert!((r1 * sch.sqrt_one_minus_alphas_cumprod()[t] - r2).abs() < 1e-12);
        }
        // At t = 0 the posterior is a point mass at x_0.
        assert_eq!(sch.posterior_variance()[0], 0.0);
        assert!((sch.posterior_log_variance_clipped()[0] - 1e-20f64.ln()).abs() < 1e-9);
        assert!((sch.posterior_mean_coef1()[0] - 1.0).abs() < 1e-12);
        assert_eq!(sch.posterior_mean_coef2()[0], 0.0);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(NoiseSchedule::cosine(0).is_err());
        assert!(NoiseSchedule::from_betas(vec![0.1, 1.0]).is_err());
        assert!(NoiseSchedule::cosine_with_offset(4, -1.0).is_err());
    }
}
