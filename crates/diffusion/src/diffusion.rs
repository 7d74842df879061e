//! The Gaussian diffusion process: forward noising q(x_t | x_0), the training loss of
//! eq. 7 (ε-prediction, or x_0-prediction as Diffuser trains its locomotion planners) and
//! classifier-free condition dropout. The network is any
//! [`Denoiser`]; sampling lives in [`crate::sampler`].

use crate::error::{DiffusionError, Result};
use crate::inpaint::InpaintMask;
use crate::rng::NoiseRng;
use crate::schedule::{NoiseSchedule, COSINE_S};
use diffmorl_nets::{Condition, Denoiser};
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

fn default_n_steps() -> usize {
    20
}
fn default_cosine_s() -> f64 {
    COSINE_S
}
fn default_action_weight() -> f64 {
    1.0
}
fn default_cond_drop_prob() -> f64 {
    0.25
}

/// What the network's output is trained to be.
///
/// Both parameterisations describe the same reverse process: for a fixed x_t,
/// x̂_0 = (x_t − √(1−ᾱ_t) ε̂)/√ᾱ_t is affine in ε̂, so guidance (a linear combination of
/// two outputs) and the samplers work on either. They differ in the training loss: the
/// x_0 target weights the noisiest steps, where x̂_0 is close to a regression of the
/// fragment on the state and the condition, far more than the ε target does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Prediction {
    /// The network predicts the noise ε (paper eq. 7, Decision Diffuser).
    #[default]
    Epsilon,
    /// The network predicts the clean fragment x_0 (Diffuser's `predict_epsilon=False`,
    /// its choice for the D4RL locomotion tasks).
    Sample,
}

/// Configuration of the diffusion process (not of the network or the sampler).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffusionConfig {
    /// Number of training diffusion steps K (paper default 20).
    #[serde(default = "default_n_steps")]
    pub n_steps: usize,
    /// Offset s of the cosine schedule.
    #[serde(default = "default_cosine_s")]
    pub cosine_s: f64,
    /// State channels at the start of each row (the inpainted part of row 0).
    pub obs_dim: i64,
    /// Action channels after the state in each row.
    pub act_dim: i64,
    /// Loss weight of the first action a_t (1 = plain MSE; Diffuser uses 10).
    #[serde(default = "default_action_weight")]
    pub action_weight: f64,
    /// Probability p that the return condition is replaced by the null condition in
    /// training (classifier-free guidance; the preference is never dropped).
    #[serde(default = "default_cond_drop_prob")]
    pub cond_drop_prob: f64,
    /// What the network predicts (ε by default).
    #[serde(default)]
    pub prediction: Prediction,
}

impl DiffusionConfig {
    /// Defaults of the paper (K = 20, s = 0.008, no extra action weight, p = 0.25) for
    /// fragments with `obs_dim` state and `act_dim` action channels.
    pub fn new(obs_dim: i64, act_dim: i64) -> Self {
        Self {
            n_steps: default_n_steps(),
            cosine_s: default_cosine_s(),
            obs_dim,
            act_dim,
            action_weight: default_action_weight(),
            cond_drop_prob: default_cond_drop_prob(),
            prediction: Prediction::Epsilon,
        }
    }

    /// Channels per row, obs_dim + act_dim.
    pub fn transition_dim(&self) -> i64 {
        self.obs_dim + self.act_dim
    }

    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(DiffusionError::InvalidConfig(m));
        if self.obs_dim < 0 || self.act_dim < 0 || self.transition_dim() == 0 {
            return bad(format!(
                "obs_dim ({}) and act_dim ({}) must be >= 0 with a positive sum",
                self.obs_dim, self.act_dim
            ));
        }
        if !(self.action_weight.is_finite() && self.action_weight >= 0.0) {
            return bad(format!(
                "action_weight must be >= 0, got {}",
                self.action_weight
            ));
        }
        if !(0.0..=1.0).contains(&self.cond_drop_prob) {
            return bad(format!(
                "cond_drop_prob must lie in [0, 1], got {}",
                self.cond_drop_prob
            ));
        }
        Ok(())
    }
}

/// A DDPM-style Gaussian diffusion over trajectory fragments `[B, H, obs_dim + act_dim]`
/// with ε- or x_0-prediction ([`Prediction`]) and inpainting of the current state.
#[derive(Debug)]
pub struct GaussianDiffusion {
    config: DiffusionConfig,
    schedule: NoiseSchedule,
    inpaint: InpaintMask,
    device: Device,
    /// √ᾱ_t and √(1 − ᾱ_t) as `[K]` device tensors: the loss gathers one t per sample.
    sqrt_ac: Tensor,
    sqrt_one_minus_ac: Tensor,
}

impl GaussianDiffusion {
    /// The process for `config`, with its schedule tensors on `device`.
    pub fn new(config: DiffusionConfig, device: Device) -> Result<Self> {
        config.validate()?;
        let schedule = NoiseSchedule::cosine_with_offset(config.n_steps, config.cosine_s)?;
        Self::with_schedule(config, schedule, device)
    }

    /// The process with an explicit schedule (its length overrides `config.n_steps`).
    pub fn with_schedule(
        mut config: DiffusionConfig,
        schedule: NoiseSchedule,
        device: Device,
    ) -> Result<Self> {
        config.validate()?;
        config.n_steps = schedule.len();
        let sqrt_ac = NoiseSchedule::to_tensor(schedule.sqrt_alphas_cumprod(), device);
        let sqrt_one_minus_ac =
            NoiseSchedule::to_tensor(schedule.sqrt_one_minus_alphas_cumprod(), device);
        Ok(Self {
            inpaint: InpaintMask::new(config.obs_dim),
            config,
            schedule,
            device,
            sqrt_ac,
            sqrt_one_minus_ac,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DiffusionConfig {
        &self.config
    }
    /// The noise schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }
    /// The inpainting mask (first state of row 0).
    pub fn inpaint(&self) -> InpaintMask {
        self.inpaint
    }
    /// The device of the schedule tensors.
    pub fn device(&self) -> Device {
        self.device
    }
    /// Number of diffusion steps K.
    pub fn n_steps(&self) -> usize {
        self.schedule.len()
    }
    /// Channels per row, obs_dim + act_dim.
    pub fn transition_dim(&self) -> i64 {
        self.config.transition_dim()
    }

    /// Forward process x_t = √ᾱ_t x_0 + √(1 − ᾱ_t) ε with one step index per sample
    /// (`t`: `[B]` int64).
    pub fn q_sample(&self, x0: &Tensor, t: &Tensor, eps: &Tensor) -> Tensor {
        let a = self.sqrt_ac.index_select(0, t).view([-1, 1, 1]);
        let b = self.sqrt_one_minus_ac.index_select(0, t).view([-1, 1, 1]);
        x0 * a + eps * b
    }

    /// The network's estimate x̂_0 of the clean fragment from x_t (`t`: `[B]` int64), in
    /// evaluation mode: its output itself under x_0-prediction, and
    /// (x_t − √(1 − ᾱ_t) ε̂) / √ᾱ_t under ε-prediction. Used by diagnostics that compare
    /// what the two parameterisations have learned at each noise level.
    pub fn predict_x0(
        &self,
        model: &dyn Denoiser,
        x_t: &Tensor,
        t: &Tensor,
        cond: &Condition,
    ) -> Tensor {
        let out = model.denoise(x_t, t, cond, false);
        match self.config.prediction {
            Prediction::Sample => out,
            Prediction::Epsilon => {
                let a = self.sqrt_ac.index_select(0, t).view([-1, 1, 1]);
                let b = self.sqrt_one_minus_ac.index_select(0, t).view([-1, 1, 1]);
                (x_t - out * b) / a
            }
        }
    }

    /// Loss of eq. 7 with t ~ U{0, …, K−1} and ε ~ N(0, I) drawn from `rng`; see
    /// [`Self::loss_with_noise`]. The condition is used as given: apply
    /// [`Self::drop_return_condition`] first for classifier-free training.
    pub fn loss(
        &self,
        model: &dyn Denoiser,
        x0: &Tensor,
        cond: &Condition,
        row_mask: &Tensor,
        rng: &mut NoiseRng,
    ) -> Result<Tensor> {
        let size = x0.size();
        if size.len() != 3 {
            return Err(DiffusionError::Shape(format!(
                "x0 must be [B, H, C], got {size:?}"
            )));
        }
        let t = rng.randint(self.n_steps() as i64, &[size[0]]);
        let eps = rng.normal(&size);
        self.loss_with_noise(model, x0, cond, row_mask, &t, &eps)
    }

    /// Loss of eq. 7 for given step indices `t` (`[B]` int64) and noise `eps`
    /// (`[B, H, C]`): x_t = q_sample(x0, t, ε) with its first state replaced by x0's
    /// (inpainting, as at planning time), y = model(x_t, t, cond, train = true) and
    ///
    /// loss = Σ_{b,h,c} m_{bh} w_{hc} (y − y*)² / (C · Σ_{b,h} m_{bh}),
    ///
    /// where the target y* is ε or x_0 as `config.prediction` says,
    /// `row_mask` m (`[B, H]`, 1 = real row, 0 = padding past the end of a
    /// trajectory) removes padded rows and w is [`InpaintMask::loss_weights`] (0 on the
    /// inpainted state, `action_weight` on a_t). The denominator counts every entry of
    /// the valid rows, the inpainted ones included, as Diffuser's and CleanDiffuser's
    /// `mean` over all entries does, so `action_weight` scales a_t's share linearly and
    /// padding does not dilute the loss.
    pub fn loss_with_noise(
        &self,
        model: &dyn Denoiser,
        x0: &Tensor,
        cond: &Condition,
        row_mask: &Tensor,
        t: &Tensor,
        eps: &Tensor,
    ) -> Result<Tensor> {
        let size = x0.size();
        if size.len() != 3 || size[2] != self.transition_dim() {
            return Err(DiffusionError::Shape(format!(
                "x0 must be [B, H, {}], got {size:?}",
                self.transition_dim()
            )));
        }
        let (b, h, c) = (size[0], size[1], size[2]);
        if row_mask.size() != [b, h] {
            return Err(DiffusionError::Shape(format!(
                "row_mask must be [{b}, {h}], got {:?}",
                row_mask.size()
            )));
        }
        if eps.size() != size || t.size() != [b] {
            return Err(DiffusionError::Shape(format!(
                "eps must be {size:?} and t [{b}], got {:?} and {:?}",
                eps.size(),
                t.size()
            )));
        }
        let mut x_t = self.q_sample(x0, t, eps);
        if self.config.obs_dim > 0 {
            let state = x0
                .narrow(1, 0, 1)
                .narrow(2, 0, self.config.obs_dim)
                .squeeze_dim(1);
            self.inpaint.apply(&mut x_t, &state);
        }
        let out = model.denoise(&x_t, t, cond, true);
        let target = match self.config.prediction {
            Prediction::Epsilon => eps,
            Prediction::Sample => x0,
        };
        let row_mask = row_mask.to_kind(Kind::Float);
        let weights = self
            .inpaint
            .loss_weights(h, c, self.config.action_weight, x0.device())
            .unsqueeze(0)
            * row_mask.unsqueeze(-1);
        let sq = (out - target).square();
        let denom = (row_mask.sum(Kind::Float) * c as f64).clamp_min(1.0);
        Ok((sq * weights).sum(Kind::Float) / denom)
    }

    /// Classifier-free training mask: float32 `[batch]`, 1 with probability 1 − p
    /// (`config.cond_drop_prob`), drawn from `rng` so that training is reproducible.
    pub fn cfg_value_mask(&self, batch: i64, rng: &mut NoiseRng) -> Tensor {
        rng.bernoulli(1.0 - self.config.cond_drop_prob, &[batch])
    }

    /// `cond` with its return condition dropped (mask set to 0) for a random subset of
    /// samples, each with probability p; samples already masked stay masked. The
    /// preference is never dropped (paper eq. 7).
    pub fn drop_return_condition(&self, cond: &Condition, rng: &mut NoiseRng) -> Condition {
        let keep = self.cfg_value_mask(cond.batch_size(), rng);
        cond.with_value_mask(cond.value_mask.to_kind(Kind::Float) * keep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    /// Returns `eps_true + delta` (a fixed tensor) and remembers the x_t it saw.
    struct Offset {
        out: Tensor,
        seen: RefCell<Option<Tensor>>,
    }
    impl Denoiser for Offset {
        fn denoise(&self, x_t: &Tensor, _t: &Tensor, _c: &Condition, train: bool) -> Tensor {
            assert!(train, "the loss must call the model in training mode");
            *self.seen.borrow_mut() = Some(x_t.copy());
            self.out.shallow_clone()
        }
    }

    const B: i64 = 3;
    const H: i64 = 5;
    const OBS: i64 = 2;
    const ACT: i64 = 2;

    fn setup(action_weight: f64) -> (GaussianDiffusion, Tensor, Condition, Tensor, Tensor) {
        let mut cfg = DiffusionConfig::new(OBS, ACT);
        cfg.action_weight = action_weight;
        let d = GaussianDiffusion::new(cfg, Device::Cpu).unwrap();
        let mut rng = NoiseRng::new(11, Device::Cpu);
        let x0 = rng.normal(&[B, H, OBS + ACT]);
        let eps = rng.normal(&[B, H, OBS + ACT]);
        let t = Tensor::from_slice(&[0i64, 7, 19]);
        let cond = Condition {
            extra: Vec::new(),
            preference: Tensor::ones([B, 2], (Kind::Float, Device::Cpu)) * 0.5,
            value: Tensor::ones([B, 2], (Kind::Float, Device::Cpu)) * 0.3,
            value_mask: Tensor::ones([B], (Kind::Float, Device::Cpu)),
        };
        (d, x0, cond, eps, t)
    }

    fn loss_of(
        d: &GaussianDiffusion,
        out: Tensor,
        x0: &Tensor,
        c: &Condition,
        m: &Tensor,
        t: &Tensor,
        e: &Tensor,
    ) -> f64 {
        let model = Offset {
            out,
            seen: RefCell::new(None),
        };
        d.loss_with_noise(&model, x0, c, m, t, e)
            .unwrap()
            .double_value(&[])
    }

    /// A network that outputs a fixed tensor in evaluation mode.
    struct Fixed(Tensor);
    impl Denoiser for Fixed {
        fn denoise(&self, _x: &Tensor, _t: &Tensor, _c: &Condition, train: bool) -> Tensor {
            assert!(!train, "predict_x0 evaluates the network");
            self.0.shallow_clone()
        }
    }

    #[test]
    fn predict_x0_recovers_the_clean_fragment_from_a_perfect_network_either_way() {
        let (d_eps, x0, cond, eps, t) = setup(1.0);
        let x_t = d_eps.q_sample(&x0, &t, &eps);
        // ε-prediction: a network that outputs the true noise gives x0 back (up to
        // float rounding, amplified by 1/√ᾱ at the noisiest of the three steps).
        let got = d_eps.predict_x0(&Fixed(eps.shallow_clone()), &x_t, &t, &cond);
        let err = (&got - &x0).abs().max().double_value(&[]);
        assert!(err < 1e-3, "ε: max error {err}");
        let mut cfg = DiffusionConfig::new(OBS, ACT);
        cfg.prediction = Prediction::Sample;
        let d_x0 = GaussianDiffusion::new(cfg, Device::Cpu).unwrap();
        let got = d_x0.predict_x0(&Fixed(x0.shallow_clone()), &x_t, &t, &cond);
        assert!(got.equal(&x0));
        // A wrong ε is amplified by √(1 − ᾱ)/√ᾱ, most at the noisiest step.
        let off = d_eps.predict_x0(&Fixed(&eps + 0.01), &x_t, &t, &cond);
        let per_step = (&off - &x0)
            .abs()
            .mean_dim(&[1i64, 2][..], false, Kind::Float);
        let v: Vec<f64> = Vec::<f64>::try_from(per_step.to_kind(Kind::Double)).unwrap();
        assert!(v[0] < v[1] && v[1] < v[2], "{v:?}");
    }

    fn region(x: &Tensor, rows: (i64, i64), chans: (i64, i64)) -> Tensor {
        x.narrow(1, rows.0, rows.1).narrow(2, chans.0, chans.1)
    }

    #[test]
    fn loss_value_and_inpainted_input() {
        let (d, x0, cond, eps, t) = setup(1.0);
        let mask = Tensor::ones([B, H], (Kind::Float, Device::Cpu));
        let model = Offset {
            out: Tensor::zeros([B, H, 4], (Kind::Float, Device::Cpu)),
            seen: RefCell::new(None),
        };
        let l = d
            .loss_with_noise(&model, &x0, &cond, &mask, &t, &eps)
            .unwrap()
            .double_value(&[]);
        // Zero prediction: loss = Σ over non-inpainted entries of ε² / (B·H·C).
        let expect = (eps.square().sum(Kind::Double).double_value(&[])
            - region(&eps, (0, 1), (0, OBS))
                .square()
                .sum(Kind::Double)
                .double_value(&[]))
            / (B * H * 4) as f64;
        assert!((l - expect).abs() < 1e-5, "{l} vs {expect}");
        // The model saw x_t = q_sample(x0, t, ε) with x0's first state written in.
        let seen = model.seen.borrow().as_ref().unwrap().shallow_clone();
        assert!(region(&seen, (0, 1), (0, OBS)).equal(&region(&x0, (0, 1), (0, OBS))));
        let xt = d.q_sample(&x0, &t, &eps);
        assert!(region(&seen, (1, H - 1), (0, 4)).allclose(
            &region(&xt, (1, H - 1), (0, 4)),
            1e-6,
            1e-6,
            false
        ));
        assert!(region(&seen, (0, 1), (OBS, ACT)).allclose(
            &region(&xt, (0, 1), (OBS, ACT)),
            1e-6,
            1e-6,
            false
        ));
    }

    #[test]
    fn loss_ignores_inpainted_state_but_not_the_first_action() {
        let (d, x0, cond, eps, t) = setup(1.0);
        let mask = Tensor::ones([B, H], (Kind::Float, Device::Cpu));
        let base = loss_of(&d, eps.copy(), &x0, &cond, &mask, &t, &eps);
        assert!(base.abs() < 1e-12);
        let out = eps.copy();
        let _ = region(&out, (0, 1), (0, OBS)).fill_(100.0);
        assert!(loss_of(&d, out.copy(), &x0, &cond, &mask, &t, &eps).abs() < 1e-12);
        // Control: the same change on the first action does count.
        let _ = region(&out, (0, 1), (OBS, ACT)).g_add_scalar_(1.0);
        assert!(loss_of(&d, out, &x0, &cond, &mask, &t, &eps) > 0.1);
    }

    #[test]
    fn sample_prediction_is_trained_towards_x0() {
        let (d, x0, cond, eps, t) = setup(10.0);
        let mut cfg = d.config().clone();
        cfg.prediction = Prediction::Sample;
        let dx = GaussianDiffusion::new(cfg, Device::Cpu).unwrap();
        let mask = Tensor::ones([B, H], (Kind::Float, Device::Cpu));
        // Predicting x0 exactly costs nothing under the x0 target, and predicting ε
        // does not (and the other way round under the ε target).
        assert!(loss_of(&dx, x0.copy(), &x0, &cond, &mask, &t, &eps).abs() < 1e-12);
        assert!(loss_of(&dx, eps.copy(), &x0, &cond, &mask, &t, &eps) > 0.1);
        assert!(loss_of(&d, x0.copy(), &x0, &cond, &mask, &t, &eps) > 0.1);
        // The same weighting as the ε loss: an error δ on x0 costs what δ on ε costs there.
        let mut rng = NoiseRng::new(8, Device::Cpu);
        let delta = rng.normal(&[B, H, OBS + ACT]);
        let lx = loss_of(&dx, &x0 + &delta, &x0, &cond, &mask, &t, &eps);
        let le = loss_of(&d, &eps + &delta, &x0, &cond, &mask, &t, &eps);
        assert!((lx - le).abs() < 1e-5 * le, "{lx} vs {le}");
        // The prediction defaults to ε in configs written before it existed.
        let old: DiffusionConfig = serde_json::from_str(r#"{"obs_dim": 2, "act_dim": 2}"#).unwrap();
        assert_eq!(old.prediction, Prediction::Epsilon);
    }

    #[test]
    fn loss_ignores_padded_rows() {
        let (d, x0, cond, eps, t) = setup(1.0);
        // Sample 1 has only 3 real rows.
        let mask = Tensor::ones([B, H], (Kind::Float, Device::Cpu));
        let _ = mask.get(1).narrow(0, 3, 2).fill_(0.0);
        let mut rng = NoiseRng::new(5, Device::Cpu);
        let out = rng.normal(&[B, H, 4]);
        let l1 = loss_of(&d, out.copy(), &x0, &cond, &mask, &t, &eps);
        let out2 = out.copy();
        let _ = out2.get(1).narrow(0, 3, 2).fill_(1e3);
        let l2 = loss_of(&d, out2.copy(), &x0, &cond, &mask, &t, &eps);
        assert!((l1 - l2).abs() < 1e-9, "{l1} vs {l2}");
        // Without the mask the same change dominates the loss.
        let full = Tensor::ones([B, H], (Kind::Float, Device::Cpu));
        assert!(loss_of(&d, out2, &x0, &cond, &full, &t, &eps) > 1e4);
        // Normaliser: the mean over real entries (13 rows × 4 channels).
        let zero = Tensor::zeros([B, H, 4], (Kind::Float, Device::Cpu));
        let l0 = loss_of(&d, zero, &x0, &cond, &mask, &t, &eps);
        let w = d
            .inpaint()
            .loss_weights(H, 4, 1.0, Device::Cpu)
            .unsqueeze(0)
            * mask.unsqueeze(-1);
        let expect = (eps.square() * w).sum(Kind::Double).double_value(&[]) / (13.0 * 4.0);
        assert!((l0 - expect).abs() < 1e-6);
    }

    #[test]
    fn first_action_weight_scales_linearly() {
        let (d1, x0, cond, eps, t) = setup(1.0);
        let (d10, ..) = setup(10.0);
        let mask = Tensor::ones([B, H], (Kind::Float, Device::Cpu));
        // Error only on a_t.
        let out = eps.copy();
        let _ = region(&out, (0, 1), (OBS, ACT)).g_add_scalar_(0.5);
        let l1 = loss_of(&d1, out.copy(), &x0, &cond, &mask, &t, &eps);
        let l10 = loss_of(&d10, out, &x0, &cond, &mask, &t, &eps);
        assert!(l1 > 0.0);
        assert!((l10 / l1 - 10.0).abs() < 1e-4, "ratio {}", l10 / l1);
        // Error elsewhere is not reweighted.
        let out = eps.copy();
        let _ = region(&out, (2, 1), (0, 4)).g_add_scalar_(0.5);
        let a = loss_of(&d1, out.copy(), &x0, &cond, &mask, &t, &eps);
        let b = loss_of(&d10, out, &x0, &cond, &mask, &t, &eps);
        assert!((a - b).abs() < 1e-9);
    }

    #[test]
    fn cfg_dropout_rate_and_reproducibility() {
        let d = GaussianDiffusion::new(DiffusionConfig::new(2, 1), Device::Cpu).unwrap();
        let mut r1 = NoiseRng::new(99, Device::Cpu);
        let mut r2 = NoiseRng::new(99, Device::Cpu);
        let m1 = d.cfg_value_mask(40_000, &mut r1);
        assert!(m1.equal(&d.cfg_value_mask(40_000, &mut r2)));
        let keep = m1.mean(Kind::Float).double_value(&[]);
        assert!((keep - 0.75).abs() < 0.01, "keep fraction {keep}");
        let cond = Condition {
            extra: Vec::new(),
            preference: Tensor::ones([1000, 2], (Kind::Float, Device::Cpu)),
            value: Tensor::ones([1000, 2], (Kind::Float, Device::Cpu)),
            value_mask: Tensor::cat(
                &[
                    Tensor::zeros([500], (Kind::Float, Device::Cpu)),
                    Tensor::ones([500], (Kind::Float, Device::Cpu)),
                ],
                0,
            ),
        };
        let dropped = d.drop_return_condition(&cond, &mut r1);
        assert!(dropped.preference.equal(&cond.preference));
        assert_eq!(
            dropped
                .value_mask
                .narrow(0, 0, 500)
                .sum(Kind::Float)
                .double_value(&[]),
            0.0
        );
        let kept = dropped
            .value_mask
            .narrow(0, 500, 500)
            .mean(Kind::Float)
            .double_value(&[]);
        assert!((kept - 0.75).abs() < 0.06);
    }

    #[test]
    fn rejects_bad_shapes_and_config() {
        let (d, x0, cond, eps, t) = setup(1.0);
        let model = Offset {
            out: eps.copy(),
            seen: RefCell::new(None),
        };
        let bad_mask = Tensor::ones([B, H + 1], (Kind::Float, Device::Cpu));
        assert!(d
            .loss_with_noise(&model, &x0, &cond, &bad_mask, &t, &eps)
            .is_err());
        let mut cfg = DiffusionConfig::new(2, 2);
        cfg.cond_drop_prob = 1.5;
        assert!(GaussianDiffusion::new(cfg, Device::Cpu).is_err());
        assert!(GaussianDiffusion::new(DiffusionConfig::new(0, 0), Device::Cpu).is_err());
    }
}
