//! What a denoising network is conditioned on, and the one method the diffusion
//! process needs from it.
//!
//! The diffusion crate only sees [`Denoiser`]; any network (temporal U-Net, the "PC"
//! ablation, a DiT for MODULI) plugs in by implementing it, as in CleanDiffuser where
//! the diffusion process, the denoising network and the condition encoder are separate
//! parts that combine freely.

use tch::Tensor;

/// Conditioning of one batch: a preference ω and a return-like *value*, which can be
/// masked out per row (classifier-free guidance's "null" condition).
///
/// The fields are method-neutral; each method decides what its value is and what its
/// encoder does with the mask:
/// * DiffMORL (paper Eq. 5): the weighted normalised return ω ⊙ R / R_max,
///   `[B, n_objectives]`; a masked row keeps ω and gets the null return embedding.
/// * MODULI: its normalised value label per objective, `[B, n_objectives]`; a masked
///   row drops ω too.
///
/// A method that needs more inputs than these puts them in `extra` (one row per sample
/// each) and reads them in its own [`ConditionEncoder`] or [`Denoiser`]; no method borrows
/// another's fields. The diffusion process passes a `Condition` to the denoiser as it is,
/// except that classifier-free guidance stacks the batch with its null copy, extras
/// included ([`Condition::stacked`]).
#[derive(Debug)]
pub struct Condition {
    /// Preferences ω, shape `[B, n_objectives]`, float32.
    pub preference: Tensor,
    /// The return-like value, shape `[B, n_objectives]`, float32.
    pub value: Tensor,
    /// Shape `[B]`, float32: 1 where the value is used, 0 where the network must use
    /// its null condition instead.
    pub value_mask: Tensor,
    /// Method-specific inputs, each `[B, …]` (none for DiffMORL and MODULI).
    pub extra: Vec<Tensor>,
}

impl Condition {
    /// Number of rows in the batch.
    pub fn batch_size(&self) -> i64 {
        self.preference.size()[0]
    }

    /// A condition of preferences and values with every value used and no extras.
    pub fn new(preference: Tensor, value: Tensor) -> Self {
        let b = preference.size()[0];
        let value_mask = Tensor::ones([b], (tch::Kind::Float, preference.device()));
        Self {
            preference,
            value,
            value_mask,
            extra: Vec::new(),
        }
    }

    /// A shallow copy (tensors share storage).
    pub fn shallow_clone(&self) -> Self {
        self.with_value_mask(self.value_mask.shallow_clone())
    }

    /// A shallow copy with another value mask (`[B]`).
    pub fn with_value_mask(&self, value_mask: Tensor) -> Self {
        Self {
            preference: self.preference.shallow_clone(),
            value: self.value.shallow_clone(),
            value_mask,
            extra: self.extra.iter().map(Tensor::shallow_clone).collect(),
        }
    }

    /// The batch twice, `[self; self]` row-wise, with `value_mask` for the `2B` rows (how
    /// classifier-free guidance stacks a batch with its null copy) and `preference` for
    /// them when given (default: the preferences twice).
    pub fn stacked(&self, value_mask: Tensor, preference: Option<Tensor>) -> Self {
        let twice = |t: &Tensor| Tensor::cat(&[t, t], 0);
        Self {
            preference: preference.unwrap_or_else(|| twice(&self.preference)),
            value: twice(&self.value),
            value_mask,
            extra: self.extra.iter().map(twice).collect(),
        }
    }
}

/// Turns a batch's [`Condition`] into one embedding row per sample, for backbones that
/// take the condition as a vector joined to the diffusion-step embedding (the DiT and the
/// temporal U-Net). Each method brings its own: DiffMORL's independent preference and
/// return encoders ([`crate::UnetCondition`] in the U-Net, paper Fig. 7;
/// [`crate::dit::PreferenceReturnEncoder`] in the DiT), MODULI's MLP on \[ω, value\]. Any
/// encoder plugs into either backbone ([`crate::TemporalUnet::with_condition`],
/// [`crate::dit::ConditionedDit`]).
pub trait ConditionEncoder {
    /// Width of the embedding.
    fn dim(&self) -> i64;
    /// The embedding `[B, dim]` of `cond`; the null condition (return mask 0) must embed
    /// the way the method's classifier-free guidance expects.
    fn embed(&self, cond: &Condition) -> Tensor;
    /// Appends the embedding to `parts` in pieces whose concatenation along dimension 1 is
    /// [`ConditionEncoder::embed`] (none for a zero-width encoder). A backbone that joins the
    /// condition to embeddings of its own concatenates everything once; an encoder made of
    /// several embeddings overrides this to push each.
    fn push_parts(&self, cond: &Condition, parts: &mut Vec<Tensor>) {
        if self.dim() > 0 {
            parts.push(self.embed(cond));
        }
    }
}

/// A network that denoises a noisy trajectory: it predicts the noise ε in it, or the
/// clean trajectory x_0 where the diffusion process is configured for x_0-prediction
/// (`diffmorl_diffusion::Prediction`); the network itself is the same either way.
pub trait Denoiser {
    /// The network's output for `x_t` (shape `[B, H, C]`: batch, horizon, channels) at
    /// diffusion step indices `t` (shape `[B]`, int64, 0-based) under `cond`: the
    /// predicted ε, or x_0 under x_0-prediction. `train` switches dropout and similar
    /// layers.
    fn denoise(&self, x_t: &Tensor, t: &Tensor, cond: &Condition, train: bool) -> Tensor;
}
