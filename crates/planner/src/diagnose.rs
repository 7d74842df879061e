//! What a trained planner has learned at each noise level (`diffmorl diagnose
//! noise-levels`, docs/results/diffmorl-diagnosis.md).
//!
//! For a fixed batch of training fragments and every diffusion step k, the fragment is
//! noised to x_k (current state inpainted, as at planning time) and the network's
//! estimate x̂_0 is compared with the truth on the first action a_t, the part of the plan
//! that is executed. A second pass gives every row another row's preference and weighted
//! return (the batch rolled by one): how far x̂_0's first action moves is how much the
//! network uses the condition at that level. A planner whose prediction barely moves
//! with ω at the noisy levels, where the sampler decides which part of the data a plan
//! comes from, plans the same for every preference.

use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{FragmentConfig, FragmentSampler};
use diffmorl_data::Dataset;
use diffmorl_diffusion::NoiseRng;
use diffmorl_nets::Condition;
use serde::Serialize;
use tch::{Kind, Tensor};

use crate::train::batch_tensors;
use crate::{DiffmorlPlanner, MethodError};

/// One diffusion step's numbers (normalised action units, mean over the batch).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoiseLevel {
    /// Diffusion step k (0 = least noise).
    pub step: usize,
    /// ᾱ_k.
    pub alpha_bar: f64,
    /// Mean squared error of x̂_0's first action against the data's.
    pub action_error: f64,
    /// Mean squared change of x̂_0's first action when the condition (ω and ω ⊙ R)
    /// is another row's.
    pub condition_effect: f64,
}

impl DiffmorlPlanner {
    /// The noise-level profile on `batch` fragments of `dataset` drawn with `seed` (see
    /// the module docs). The dataset must be the run's task.
    pub fn noise_level_profile(
        &self,
        dataset: &Dataset,
        batch: usize,
        seed: u64,
    ) -> Result<Vec<NoiseLevel>, MethodError> {
        let _g = tch::no_grad_guard();
        let m = &self.meta;
        let sampler = FragmentSampler::new(
            dataset,
            &m.data.normaliser,
            FragmentConfig::new(m.config.horizon, m.config.return_label),
        )?;
        let mut rng = SeedStream::new(seed, "noise-level-profile").rng(0);
        let b = sampler.sample(batch.max(2), &mut rng);
        let (x0, _mask, cond) = batch_tensors(&b, self.device);
        let rolled = Condition {
            preference: cond.preference.roll([1], [0]),
            value: cond.value.roll([1], [0]),
            value_mask: cond.value_mask.shallow_clone(),
            extra: cond.extra.iter().map(|e| e.roll([1], [0])).collect(),
        };
        let (o, u) = (m.data.obs_dim as i64, m.data.act_dim as i64);
        let n = x0.size()[0];
        let first_action = |x: &Tensor| x.select(1, 0).narrow(1, o, u);
        let state = x0.narrow(1, 0, 1).narrow(2, 0, o).squeeze_dim(1);
        let mut noise = NoiseRng::new(seed, self.device);
        let alpha_bar = self.diffusion.schedule().alphas_cumprod().to_vec();
        let mut out = Vec::with_capacity(alpha_bar.len());
        for (k, &ab) in alpha_bar.iter().enumerate() {
            let t = Tensor::full([n], k as i64, (Kind::Int64, self.device));
            let eps = noise.normal(&x0.size());
            let mut x_t = self.diffusion.q_sample(&x0, &t, &eps);
            self.diffusion.inpaint().apply(&mut x_t, &state);
            let x0_hat = self
                .diffusion
                .predict_x0(self.unet.as_ref(), &x_t, &t, &cond);
            let x0_other = self
                .diffusion
                .predict_x0(self.unet.as_ref(), &x_t, &t, &rolled);
            let a_hat = first_action(&x0_hat);
            let mse = |a: &Tensor, b: &Tensor| -> f64 {
                (a - b).square().mean(Kind::Float).double_value(&[])
            };
            out.push(NoiseLevel {
                step: k,
                alpha_bar: ab,
                action_error: mse(&a_hat, &first_action(&x0)),
                condition_effect: mse(&a_hat, &first_action(&x0_other)),
            });
        }
        Ok(out)
    }
}

/// The profile as a Markdown table.
pub fn noise_levels_markdown(levels: &[NoiseLevel]) -> String {
    let mut table = diffmorl_core::markdown::Table::new([
        "k",
        "ᾱ_k",
        "first-action error ‖â − a‖²",
        "condition effect ‖â(ω) − â(ω')‖²",
        "effect / error",
    ]);
    for l in levels {
        table.row([
            l.step.to_string(),
            format!("{:.4}", l.alpha_bar),
            format!("{:.4}", l.action_error),
            format!("{:.4}", l.condition_effect),
            format!(
                "{:.2}",
                l.condition_effect / l.action_error.max(f64::MIN_POSITIVE)
            ),
        ]);
    }
    table.render()
}
