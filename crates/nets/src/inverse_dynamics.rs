//! CleanDiffuser's `MlpInvDynamic`: the inverse-dynamics model that turns a planned pair
//! of states into the action between them, for planners that plan states only (MODULI).
//! Orthogonal weights and zero biases (`MlpInvDynamic._init_weights`); variables
//! `mlp.{0,2,4}.*` (the indices of a flat `Sequential` of linear layers and activations).

use tch::{nn, Tensor};

use crate::init::linear;

/// CleanDiffuser's `MlpInvDynamic(obs_dim, act_dim, hidden)`: `a_t = tanh(MLP([s_t,
/// s_{t+1}]))` with two ReLU hidden layers.
#[derive(Debug)]
pub struct InvDynamics {
    lin0: nn::Linear,
    lin2: nn::Linear,
    lin4: nn::Linear,
}

impl InvDynamics {
    /// Creates `mlp.{0,2,4}` under `p`.
    pub fn new(p: &nn::Path, obs_dim: i64, act_dim: i64, hidden: i64) -> Self {
        let mlp = p / "mlp";
        let ortho = nn::Init::Orthogonal { gain: 1.0 };
        Self {
            lin0: linear(&mlp / 0, 2 * obs_dim, hidden, ortho),
            lin2: linear(&mlp / 2, hidden, hidden, ortho),
            lin4: linear(&mlp / 4, hidden, act_dim, ortho),
        }
    }

    /// Normalised action `[B, act_dim]` in [−1, 1] from normalised `s` and `s_next`
    /// (`[B, obs_dim]` each).
    pub fn forward(&self, s: &Tensor, s_next: &Tensor) -> Tensor {
        Tensor::cat(&[s, s_next], 1)
            .apply(&self.lin0)
            .relu()
            .apply(&self.lin2)
            .relu()
            .apply(&self.lin4)
            .tanh()
    }
}
