//! The diffusion process of diffmorl, kept separate from the network and the sampler
//! as in CleanDiffuser:
//!
//! - [`NoiseSchedule`]: cosine β schedule (s = 0.008) and the DDPM coefficients;
//! - [`GaussianDiffusion`]: forward noising, the loss of paper eq. 7 (ε- or
//!   x_0-prediction, [`Prediction`]) with
//!   the inpainted state excluded, an optional first-action weight and padded rows
//!   masked, and classifier-free condition dropout;
//! - [`Sampler`] / [`SampleOptions`]: DDPM and DDIM reverse processes with
//!   classifier-free guidance (eq. 8) in one batched forward pass per step and the
//!   current state inpainted at every step (Alg. 2);
//! - [`InpaintMask`]: the `x[:, 0, :obs_dim] = s_t` conditioning;
//! - [`NoiseRng`]: a seeded per-object random stream on the tensor device;
//! - [`Ema`]: Decision Diffuser-style EMA of a `VarStore`.
//!
//! Fragments are `[B, H, obs_dim + act_dim]` with rows `[s; a]`; networks implement
//! [`diffmorl_nets::Denoiser`].
#![warn(missing_docs)]

pub mod diffusion;
pub mod ema;
pub mod error;
pub mod inpaint;
pub mod rng;
pub mod sampler;
pub mod schedule;

pub use diffusion::{DiffusionConfig, GaussianDiffusion, Prediction};
pub use ema::{Ema, EmaAction, EmaConfig};
pub use error::{DiffusionError, Result};
pub use inpaint::InpaintMask;
pub use rng::NoiseRng;
pub use sampler::{
    check_guidance, check_temperature, SampleOptions, Sampler, Solver, StepCoefficients,
    MAX_GUIDANCE, MAX_TEMPERATURE,
};
pub use schedule::NoiseSchedule;
