//! A plain multilayer perceptron (Linear → activation → dropout, repeated) for the baselines
//! (BC(P), MORvS(P): 3 × 512 ReLU with dropout 0.1 as in PEDA) and the inverse-dynamics model.

use serde::{Deserialize, Serialize};
use tch::{nn, Tensor};

use crate::error::NetError;
use crate::layers;

/// Element-wise non-linearity between (or after) the linear layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(x, 0).
    #[default]
    Relu,
    /// x · tanh(softplus(x)) (the U-Net's activation).
    Mish,
    /// x · sigmoid(x).
    Silu,
    /// Gaussian error linear unit (exact erf form).
    Gelu,
    /// tanh(x); e.g. the BC policy's output, squashing actions to [−1, 1].
    Tanh,
    /// 1 / (1 + e^−x).
    Sigmoid,
    /// No-op (a linear output).
    Identity,
}

impl Activation {
    /// Applies the activation.
    pub fn apply(self, x: &Tensor) -> Tensor {
        match self {
            Self::Relu => x.relu(),
            Self::Mish => x.mish(),
            Self::Silu => x.silu(),
            Self::Gelu => x.gelu("none"),
            Self::Tanh => x.tanh(),
            Self::Sigmoid => x.sigmoid(),
            Self::Identity => x.shallow_clone(),
        }
    }
}

/// Sizes of an [`Mlp`]; [`MlpConfig::build`] (or [`Mlp::new`]) makes the module.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MlpConfig {
    /// Width of the input.
    pub input_dim: usize,
    /// Widths of the hidden layers, in order (may be empty: a single linear layer).
    pub hidden_dims: Vec<usize>,
    /// Width of the output.
    pub output_dim: usize,
    /// Activation after every hidden layer.
    pub activation: Activation,
    /// Dropout probability after every hidden activation (only when called with `train = true`).
    pub dropout: f64,
    /// Activation after the last layer ([`Activation::Identity`] for a linear output).
    pub output_activation: Activation,
}

impl Default for MlpConfig {
    fn default() -> Self {
        Self {
            input_dim: 1,
            hidden_dims: vec![256, 256],
            output_dim: 1,
            activation: Activation::Relu,
            dropout: 0.0,
            output_activation: Activation::Identity,
        }
    }
}

impl MlpConfig {
    /// ReLU MLP without dropout and with a linear output.
    pub fn new(input_dim: usize, hidden_dims: Vec<usize>, output_dim: usize) -> Self {
        Self {
            input_dim,
            hidden_dims,
            output_dim,
            ..Self::default()
        }
    }

    /// PEDA's BC/MORvS network body: 3 hidden layers of 512, ReLU, dropout 0.1, linear output
    /// (BC adds `with_output_activation(Activation::Tanh)`).
    pub fn peda(input_dim: usize, output_dim: usize) -> Self {
        Self::new(input_dim, vec![512; 3], output_dim).with_dropout(0.1)
    }

    /// Same config with another hidden activation.
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }

    /// Same config with another dropout probability.
    pub fn with_dropout(mut self, dropout: f64) -> Self {
        self.dropout = dropout;
        self
    }

    /// Same config with another output activation.
    pub fn with_output_activation(mut self, activation: Activation) -> Self {
        self.output_activation = activation;
        self
    }

    /// Checks that an MLP can be built from this config.
    pub fn validate(&self) -> Result<(), NetError> {
        let bad = |field, reason: String| Err(NetError::InvalidConfig { field, reason });
        if self.input_dim == 0 {
            return bad("input_dim", "must be at least 1".into());
        }
        if self.output_dim == 0 {
            return bad("output_dim", "must be at least 1".into());
        }
        if let Some(i) = self.hidden_dims.iter().position(|&d| d == 0) {
            return bad("hidden_dims", format!("layer {i} has width 0"));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", format!("{} is not in [0, 1)", self.dropout));
        }
        Ok(())
    }

    /// Builds the MLP under `vs` (shorthand for [`Mlp::new`]).
    pub fn build(&self, vs: &nn::Path) -> Result<Mlp, NetError> {
        Mlp::new(vs, self)
    }
}

/// Linear layers `lin0, lin1, …` (names `lin{i}.weight`, `lin{i}.bias` under the given path) with
/// activation and dropout after every hidden layer.
#[derive(Debug)]
pub struct Mlp {
    cfg: MlpConfig,
    layers: Vec<nn::Linear>,
}

impl Mlp {
    /// Validates `cfg` and creates the layers under `vs` with PyTorch's default initialisation.
    pub fn new(vs: &nn::Path, cfg: &MlpConfig) -> Result<Self, NetError> {
        cfg.validate()?;
        let mut widths = vec![cfg.input_dim as i64];
        widths.extend(cfg.hidden_dims.iter().map(|&d| d as i64));
        widths.push(cfg.output_dim as i64);
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| layers::linear(vs / format!("lin{i}"), w[0], w[1]))
            .collect();
        Ok(Self {
            cfg: cfg.clone(),
            layers,
        })
    }

    /// The config this MLP was built from.
    pub fn config(&self) -> &MlpConfig {
        &self.cfg
    }

    /// Applies the MLP to `x` (`[…, input_dim]`); dropout is active only when `train`.
    pub fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let last = self.layers.len() - 1;
        let mut h = x.shallow_clone();
        for (i, layer) in self.layers.iter().enumerate() {
            h = h.apply(layer);
            if i < last {
                h = self.cfg.activation.apply(&h);
                if self.cfg.dropout > 0.0 {
                    h = h.dropout(self.cfg.dropout, train);
                }
            }
        }
        self.cfg.output_activation.apply(&h)
    }
}

impl nn::ModuleT for Mlp {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.forward(xs, train)
    }
}
