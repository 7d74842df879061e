//! Conditioning on the current state by inpainting (Diffuser's `apply_conditioning`,
//! CleanDiffuser's `fix_mask`).
//!
//! A trajectory fragment is `x = [B, H, obs_dim + act_dim]`, row h = [s_{t+h}; a_{t+h}].
//! The planner knows s_t, so `x[:, 0, :obs_dim]` is overwritten with it after the
//! initial noise and after every denoising step, and the same entries are excluded from
//! the training loss (the network is never asked to predict noise it will not use).

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

/// Which entries of a fragment are fixed to the observed state: the first `obs_dim`
/// channels of row 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InpaintMask {
    /// Number of state channels at the start of every row.
    pub obs_dim: i64,
}

impl InpaintMask {
    /// The mask fixing `x[:, 0, :obs_dim]`.
    pub fn new(obs_dim: i64) -> Self {
        Self { obs_dim }
    }

    /// Overwrites `x[:, 0, :obs_dim]` with `state` (`[B, obs_dim]`) in place; the rest
    /// of `x` is untouched. Writing through a view avoids copying the whole fragment,
    /// which matters because the sampler does this once per denoising step.
    pub fn apply(&self, x: &mut Tensor, state: &Tensor) {
        if self.obs_dim == 0 {
            return;
        }
        let mut view = x.narrow(1, 0, 1).narrow(2, 0, self.obs_dim);
        view.copy_(&state.unsqueeze(1));
    }

    /// Per-element loss weights `[H, C]` for fragments with `channels` channels: 0 on
    /// the inpainted state, `action_weight` on the first action a_t (Diffuser's
    /// `action_weight`, 10 in its locomotion configs; 1 disables it), 1 elsewhere.
    pub fn loss_weights(
        &self,
        horizon: i64,
        channels: i64,
        action_weight: f64,
        device: Device,
    ) -> Tensor {
        let w = Tensor::ones([horizon, channels], (Kind::Float, device));
        let row0 = w.narrow(0, 0, 1);
        if self.obs_dim > 0 {
            let _ = row0.narrow(1, 0, self.obs_dim).fill_(0.0);
        }
        if channels > self.obs_dim && action_weight != 1.0 {
            let _ = row0
                .narrow(1, self.obs_dim, channels - self.obs_dim)
                .fill_(action_weight);
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apply_overwrites_only_the_first_state() {
        let mask = InpaintMask::new(3);
        let orig = Tensor::randn([4, 6, 5], (Kind::Float, Device::Cpu));
        let mut x = orig.copy();
        let state = Tensor::randn([4, 3], (Kind::Float, Device::Cpu));
        mask.apply(&mut x, &state);
        assert!(x
            .narrow(1, 0, 1)
            .narrow(2, 0, 3)
            .squeeze_dim(1)
            .equal(&state));
        assert!(x
            .narrow(1, 0, 1)
            .narrow(2, 3, 2)
            .equal(&orig.narrow(1, 0, 1).narrow(2, 3, 2)));
        assert!(x.narrow(1, 1, 5).equal(&orig.narrow(1, 1, 5)));
    }

    #[test]
    fn loss_weight_layout() {
        let w = InpaintMask::new(2).loss_weights(3, 5, 10.0, Device::Cpu);
        let v: Vec<f32> = Vec::try_from(w.view([-1])).unwrap();
        assert_eq!(
            v,
            vec![0., 0., 10., 10., 10., 1., 1., 1., 1., 1., 1., 1., 1., 1., 1.]
        );
        let w = InpaintMask::new(0).loss_weights(2, 2, 1.0, Device::Cpu);
        assert!(w.equal(&Tensor::ones([2, 2], (Kind::Float, Device::Cpu))));
    }
}
