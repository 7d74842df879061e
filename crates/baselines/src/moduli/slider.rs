//! MODULI's sliding guidance ("slider", `dev/utils/diffusion_utils.py::
//! ContinuousVPSDEControlNet`, `dev/mo_pipelines/mo_dd_controlnet_shattered.py`).
//!
//! **Training** (after the base, with the base frozen at its EMA weights). For a training
//! fragment with condition c = [ω, v], noisy x_t (row 0 inpainted) and step t, a
//! direction d in the simplex's tangent plane and a signed step b ~ U(−b_s, b_s):
//!
//! loss = ‖ slider(x_t, t, c, d) · 2b − (x̂₀(x_t, t, [ω + b·d, v]) − x̂₀(x_t, t, [ω − b·d, v])) ‖²
//!
//! weighted per row like the base loss (0 on the inpainted row 0, `next_state_weight` on
//! row 1, padding masked), where x̂₀ is the base's prediction of the clean fragment. So
//! the slider learns the derivative of x̂₀ along d. b_s = min(`max_bias`, the largest
//! step keeping ω ± b_s·d inside the data's per-objective preference bounds) — for two
//! objectives exactly MODULI's `min(0.1, upper − ω₀, ω₀ − lower)`. With probability
//! `cond_drop_prob` (0.5) a sample's condition is dropped, so the slider also knows the
//! unconditional derivative that classifier-free guidance mixes in.
//!
//! The slider is a second DiT1d that, like MODULI's `controlnet`, reads the *base's*
//! (frozen) condition embedding of c; it has no condition MLP of its own. For two
//! objectives d = (1, −1) always (MODULI's Δω₀); for more, d is drawn uniformly among
//! tangent directions with ‖d‖ = √2 (the norm of (1, −1)) and the slider also sees d,
//! through `dir_proj` = Linear(n_obj, emb_dim, no bias) added to the condition embedding
//! (for two objectives a constant).
//!
//! **Planning** ([`slide_target`]). If the requested ω is farther than `threshold`
//! (0.01·√2) from the nearest training preference p*, the base is conditioned on [p*, v]
//! and Δ·slider(x_t, t, [p*, v], d) is added to its x̂₀, where ω − p* = Δ·d (two
//! objectives: d = (1, −1), Δ = ω₀ − p*₀, MODULI's `w_controlnet`); otherwise ω is used
//! as is and nothing is added. [`SlidingDenoiser`] wraps base + slider as one
//! [`Denoiser`] (its output x̂₀ + Δ·slider is an x₀-prediction), so the shared sampler
//! runs it unchanged: under classifier-free guidance it sees the stacked
//! batch [conditional; null] and the guided combination becomes
//! `f_∅ + w(f_c − f_∅) + Δ·(s_∅ + w(s_c − s_∅))`, MODULI's CFG-mixed controlnet output
//! with `w_controlnet_cond` equal to the base's guidance (both 1.5 in MODULI).
//!
//! Deviation: MODULI draws the unconditional/conditional choice once per batch, we per
//! sample.

use diffmorl_diffusion::{GaussianDiffusion, NoiseRng};
use diffmorl_nets::{Condition, ConditionEncoder, Denoiser};
use tch::nn;
use tch::{Kind, Tensor};

use super::dit::{Dit1d, DitConfig, PlannerNet};

/// The slider network: a DiT1d on the base's condition embedding plus a direction
/// embedding (`diffusion.*`, `dir_proj.weight`).
#[derive(Debug)]
pub struct SliderNet {
    /// The DiT (`diffusion.*`); its `emb_dim` equals the base's.
    pub diffusion: Dit1d,
    dir_proj: nn::Linear,
}

impl SliderNet {
    /// Creates the variables under `p`.
    pub fn new(p: &nn::Path, dit: DitConfig, n_objectives: i64) -> Self {
        let b = 1.0 / (n_objectives as f64).sqrt();
        Self {
            diffusion: Dit1d::new(&(p / "diffusion"), dit),
            dir_proj: nn::linear(
                p / "dir_proj",
                n_objectives,
                dit.emb_dim,
                nn::LinearConfig {
                    ws_init: nn::Init::Uniform { lo: -b, up: b },
                    bs_init: None,
                    bias: false,
                },
            ),
        }
    }

    /// The derivative estimate `[B, H, C]` for `x` at steps `t`, given the base's
    /// condition embedding `cond_emb` (`[B, emb_dim]`, zeros = unconditional) and the
    /// direction `direction` (`[B, n_obj]`).
    pub fn forward(&self, x: &Tensor, t: &Tensor, cond_emb: &Tensor, direction: &Tensor) -> Tensor {
        let emb = cond_emb + direction.apply(&self.dir_proj);
        self.diffusion.forward(x, t, Some(&emb))
    }
}

/// The canonical direction for `n` objectives: (1, −1, 0, …).
pub fn canonical_direction(n: usize) -> Vec<f64> {
    let mut d = vec![0.0; n];
    d[0] = 1.0;
    if n > 1 {
        d[1] = -1.0;
    }
    d
}

/// How the planner conditions one preference (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SlideTarget {
    /// The preference the base is conditioned on (ω itself, or the nearest training
    /// preference p*).
    pub condition: Vec<f64>,
    /// Δ: the signed step along `direction` from `condition` to the requested ω (0 = no
    /// sliding guidance).
    pub delta: f64,
    /// d, in the tangent plane with ‖d‖ = √2 ((1, −1) for two objectives).
    pub direction: Vec<f64>,
}

impl SlideTarget {
    /// Plain conditioning on `pref`.
    pub fn plain(pref: &[f64]) -> Self {
        Self {
            condition: pref.to_vec(),
            delta: 0.0,
            direction: canonical_direction(pref.len()),
        }
    }
}

/// The conditioning of preference `pref` given the training preferences `support`:
/// the nearest-preference path with sliding guidance when `pref` is farther than
/// `threshold` (L2) from every training preference, plain conditioning otherwise.
pub fn slide_target(pref: &[f64], support: &[Vec<f32>], threshold: f64) -> SlideTarget {
    let dist = |p: &[f32]| -> f64 {
        p.iter()
            .zip(pref)
            .map(|(&a, &b)| (a as f64 - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let Some((nearest, d)) = support
        .iter()
        .map(|p| (p, dist(p)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return SlideTarget::plain(pref);
    };
    if d <= threshold {
        return SlideTarget::plain(pref);
    }
    let p: Vec<f64> = nearest.iter().map(|&v| v as f64).collect();
    let n = pref.len();
    if n == 2 {
        return SlideTarget {
            delta: pref[0] - p[0],
            condition: p,
            direction: canonical_direction(2),
        };
    }
    let diff: Vec<f64> = pref.iter().zip(&p).map(|(a, b)| a - b).collect();
    let norm = diff.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sqrt2 = std::f64::consts::SQRT_2;
    SlideTarget {
        condition: p,
        delta: norm / sqrt2,
        direction: diff.iter().map(|v| v / norm * sqrt2).collect(),
    }
}

/// Training directions `[b, n]`: (1, −1) for two objectives, otherwise uniform over the
/// tangent plane (components summing to 0) with norm √2.
pub fn sample_directions(noise: &mut NoiseRng, b: i64, n: i64) -> Tensor {
    let device = noise.device();
    if n == 2 {
        return Tensor::from_slice(&[1.0f32, -1.0])
            .to_device(device)
            .unsqueeze(0)
            .repeat([b, 1]);
    }
    let g = noise.normal(&[b, n]);
    let g = &g - g.mean_dim(1, true, Kind::Float);
    let norm = g.norm_scalaropt_dim(2.0, [1i64], true).clamp_min(1e-6);
    g / norm * std::f64::consts::SQRT_2
}

/// b_s per sample `[B]`: min(`max_bias`, the largest s with ω ± s·d inside
/// [`lo`, `hi`] in every coordinate), at least 0 (ω outside the bounds, e.g. after
/// mixup, gets no training signal).
pub fn bias_bound(pref: &Tensor, dir: &Tensor, lo: &Tensor, hi: &Tensor, max_bias: f64) -> Tensor {
    let ad = dir.abs().clamp_min(1e-9);
    let up = (hi.unsqueeze(0) - pref) / &ad;
    let down = (pref - lo.unsqueeze(0)) / &ad;
    // Coordinates with d_k = 0 do not limit the step.
    let unlimited = dir.abs().le(1e-9);
    let room = up
        .minimum(&down)
        .masked_fill(&unlimited, f64::INFINITY)
        .amin([1], false);
    room.clamp(0.0, max_bias)
}

/// The slider's training loss on one batch (see the module docs): `x0` the normalised
/// state fragments `[B, H, C]`, `cond` their conditions (mask 1), `weights` the per-row
/// loss weights `[B, H]` (already masked) and `rows` the number of real rows.
#[allow(clippy::too_many_arguments)]
pub fn slider_loss(
    base: &PlannerNet,
    slider: &SliderNet,
    diffusion: &GaussianDiffusion,
    x0: &Tensor,
    cond: &Condition,
    weights: &Tensor,
    rows: &Tensor,
    bounds: (&Tensor, &Tensor),
    max_bias: f64,
    cond_drop_prob: f64,
    noise: &mut NoiseRng,
) -> Tensor {
    let size = x0.size();
    let (b, c) = (size[0], size[2]);
    let n = cond.preference.size()[1];
    let t = noise.randint(diffusion.n_steps() as i64, &[b]);
    let eps = noise.normal(&size);
    let mut xt = diffusion.q_sample(x0, &t, &eps);
    diffusion.inpaint().apply(&mut xt, &x0.select(1, 0));
    let dir = sample_directions(noise, b, n);
    let bs = bias_bound(&cond.preference, &dir, bounds.0, bounds.1, max_bias);
    let bias = (noise.uniform(&[b]) * 2.0 - 1.0) * bs;
    let keep = noise.bernoulli(1.0 - cond_drop_prob, &[b]);
    let (target, emb) = tch::no_grad(|| {
        let shift = &dir * bias.unsqueeze(1);
        let both = cond.stacked(
            Tensor::ones([2 * b], (Kind::Float, x0.device())),
            Some(Tensor::cat(
                &[&cond.preference + &shift, &cond.preference - &shift],
                0,
            )),
        );
        let f = base.denoise(
            &Tensor::cat(&[&xt, &xt], 0),
            &Tensor::cat(&[&t, &t], 0),
            &both,
            false,
        );
        let emb = base.condition.embed(&cond.with_value_mask(keep));
        (f.narrow(0, 0, b) - f.narrow(0, b, b), emb)
    });
    let s = slider.forward(&xt, &t, &emb, &dir);
    let err = (s * (bias * 2.0).view([-1, 1, 1]) - target).square();
    (err * weights.unsqueeze(-1)).sum(Kind::Float)
        / (rows.sum(Kind::Float) * c as f64).clamp_min(1.0)
}

/// Base + Δ·slider as one [`Denoiser`] (see the module docs): `delta` `[B]` and
/// `direction` `[B, n_obj]` per row of the planning batch (the sampler's stacked
/// [conditional; null] batch of 2B rows reuses them for both halves).
pub struct SlidingDenoiser<'a> {
    /// The frozen base.
    pub base: &'a PlannerNet,
    /// The slider.
    pub slider: &'a SliderNet,
    /// Δ per row.
    pub delta: Tensor,
    /// d per row.
    pub direction: Tensor,
}

impl Denoiser for SlidingDenoiser<'_> {
    fn denoise(&self, x_t: &Tensor, t: &Tensor, cond: &Condition, _train: bool) -> Tensor {
        let rows = x_t.size()[0];
        let b = self.delta.size()[0].max(1);
        let reps = (rows / b).max(1);
        let delta = self.delta.repeat([reps]);
        let dir = self.direction.repeat([reps, 1]);
        let emb = self.base.condition.embed(cond);
        self.base.diffusion.forward(x_t, t, Some(&emb))
            + self.slider.forward(x_t, t, &emb, &dir) * delta.view([-1, 1, 1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn far_preferences_take_the_nearest_path_and_near_ones_do_not() {
        let support = vec![vec![0.3f32, 0.7], vec![0.5, 0.5]];
        // Within 0.01·√2 of (0.5, 0.5): plain.
        let near = slide_target(&[0.505, 0.495], &support, 0.01 * std::f64::consts::SQRT_2);
        assert_eq!(near, SlideTarget::plain(&[0.505, 0.495]));
        // Far: base on (0.5, 0.5), Δ = ω₀ − p*₀ along (1, −1).
        let far = slide_target(&[0.62, 0.38], &support, 0.01 * std::f64::consts::SQRT_2);
        assert!((far.condition[0] - 0.5).abs() < 1e-7);
        assert!((far.delta - 0.12).abs() < 1e-7);
        assert_eq!(far.direction, vec![1.0, -1.0]);
        let below = slide_target(&[0.1, 0.9], &support, 0.01 * std::f64::consts::SQRT_2);
        assert!((below.condition[0] - 0.3).abs() < 1e-7 && (below.delta + 0.2).abs() < 1e-7);
        // Three objectives: condition + Δ·d = ω, d in the tangent plane with norm √2.
        let s3 = vec![vec![0.2f32, 0.3, 0.5]];
        let w = [0.4, 0.3, 0.3];
        let t = slide_target(&w, &s3, 0.01);
        let sum: f64 = t.direction.iter().sum();
        let norm: f64 = t.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(sum.abs() < 1e-6 && (norm - std::f64::consts::SQRT_2).abs() < 1e-9);
        for ((c, d), w) in t.condition.iter().zip(&t.direction).zip(w) {
            assert!((c + t.delta * d - w).abs() < 1e-6);
        }
    }

    #[test]
    fn bias_bound_is_moduli_s_for_two_objectives() {
        let pref = Tensor::from_slice2(&[[0.25f32, 0.75], [0.5, 0.5], [0.95, 0.05]]);
        let dir = Tensor::from_slice2(&[[1.0f32, -1.0]; 3]);
        let lo = Tensor::from_slice(&[0.2f32, 0.1]);
        let hi = Tensor::from_slice(&[0.9f32, 0.8]);
        let b: Vec<f32> = Vec::try_from(bias_bound(&pref, &dir, &lo, &hi, 0.1)).unwrap();
        // min(0.1, 0.9 − ω₀, ω₀ − 0.2): 0.05, 0.1, 0 (outside the bounds).
        assert!((b[0] - 0.05).abs() < 1e-6 && (b[1] - 0.1).abs() < 1e-6 && b[2] == 0.0);
    }

    #[test]
    fn sampled_directions_lie_in_the_tangent_plane() {
        let mut rng = NoiseRng::new(3, Device::Cpu);
        let d = sample_directions(&mut rng, 100, 3);
        let sums = d.sum_dim_intlist(1, false, Kind::Float).abs().max();
        assert!(sums.double_value(&[]) < 1e-5);
        let norms = d.norm_scalaropt_dim(2.0, [1i64], false);
        assert!(
            (norms - std::f64::consts::SQRT_2)
                .abs()
                .max()
                .double_value(&[])
                < 1e-5
        );
        let d2 = sample_directions(&mut rng, 4, 2);
        assert_eq!(Vec::<f32>::try_from(d2.get(3)).unwrap(), vec![1.0, -1.0]);
    }
}
