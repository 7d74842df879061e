//! Transformer blocks: GPT-2's pre-LayerNorm causal block, as the Decision Transformer of
//! PEDA (MODT(P)) stacks it. (The DiT's adaLN blocks live with the DiT, [`crate::dit`].)
//!
//! Variables under the block's path: `ln_1.*`, `attn.qkv.*`, `attn.proj.*`, `ln_2.*`,
//! `mlp.fc.*`, `mlp.proj.*`; linear layers initialised as GPT-2's
//! ([`crate::init::gpt2_linear`]).

use tch::nn::{self, Module};
use tch::Tensor;

use crate::init::gpt2_linear;
use crate::Activation;

/// One pre-LayerNorm GPT-2 block.
#[derive(Debug)]
pub struct Gpt2Block {
    ln_1: nn::LayerNorm,
    qkv: nn::Linear,
    proj: nn::Linear,
    ln_2: nn::LayerNorm,
    fc: nn::Linear,
    fc_proj: nn::Linear,
}

impl Gpt2Block {
    /// Creates `ln_1`, `attn.{qkv,proj}`, `ln_2` and `mlp.{fc,proj}` under `p`, for width
    /// `d`.
    pub fn new(p: nn::Path, d: usize) -> Self {
        let ln = |q: nn::Path| nn::layer_norm(q, vec![d as i64], Default::default());
        let attn = &p / "attn";
        let mlp = &p / "mlp";
        Self {
            ln_1: ln(&p / "ln_1"),
            qkv: gpt2_linear(&attn / "qkv", d as i64, 3 * d as i64),
            proj: gpt2_linear(&attn / "proj", d as i64, d as i64),
            ln_2: ln(&p / "ln_2"),
            fc: gpt2_linear(&mlp / "fc", d as i64, 4 * d as i64),
            fc_proj: gpt2_linear(&mlp / "proj", 4 * d as i64, d as i64),
        }
    }

    /// `x` `[batch, tokens, d]` through causal self-attention with `heads` heads and the
    /// MLP with activation `act`; dropout `p` on both residual branches and the attention
    /// weights while `train`.
    pub fn forward(&self, x: &Tensor, heads: i64, act: Activation, p: f64, train: bool) -> Tensor {
        let (b, t, d) = x.size3().expect("[batch, tokens, d]");
        let qkv = self.qkv.forward(&self.ln_1.forward(x));
        let split = |k: i64| {
            qkv.narrow(2, k * d, d)
                .view([b, t, heads, d / heads])
                .transpose(1, 2)
        };
        let y = Tensor::scaled_dot_product_attention(
            &split(0),
            &split(1),
            &split(2),
            None::<Tensor>,
            if train { p } else { 0.0 },
            true,
            None::<f64>,
            false,
        );
        let y = y.transpose(1, 2).contiguous().view([b, t, d]);
        let x = x + self.proj.forward(&y).dropout(p, train);
        let h = act.apply(&self.fc.forward(&self.ln_2.forward(&x)));
        x + self.fc_proj.forward(&h).dropout(p, train)
    }
}
