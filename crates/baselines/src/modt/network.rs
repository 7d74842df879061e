//! The Decision Transformer network of MODT(P) (GPT-2 blocks from the parts library).

use super::*;

/// The Decision Transformer network: `(returns, states, actions, ω, timesteps) → actions`.
#[derive(Debug)]
pub(super) struct DecisionTransformer {
    embed_timestep: nn::Embedding,
    embed_return: nn::Linear,
    embed_state: nn::Linear,
    embed_action: nn::Linear,
    embed_ln: nn::LayerNorm,
    blocks: Vec<Gpt2Block>,
    ln_f: nn::LayerNorm,
    predict_action: nn::Linear,
    d: i64,
    heads: i64,
    max_ep_len: i64,
    act: Activation,
    dropout: f64,
}

impl DecisionTransformer {
    fn new(root: &nn::Path, meta: &ModtMeta) -> Self {
        let cfg = &meta.config;
        let (o, u, n) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
        let d = cfg.embed_dim;
        let lin = |name: &str, inp: usize, out: usize| {
            nn::linear(root / name, inp as i64, out as i64, Default::default())
        };
        Self {
            embed_timestep: nn::embedding(
                root / "embed_timestep",
                meta.extra.max_ep_len as i64,
                d as i64,
                Default::default(),
            ),
            embed_return: lin("embed_return", 2 * n, d),
            embed_state: lin("embed_state", o + n, d),
            embed_action: lin("embed_action", u + n, d),
            embed_ln: nn::layer_norm(root / "embed_ln", vec![d as i64], Default::default()),
            blocks: (0..cfg.n_layer)
                .map(|i| Gpt2Block::new(root / "blocks" / i, d))
                .collect(),
            ln_f: nn::layer_norm(root / "ln_f", vec![d as i64], Default::default()),
            predict_action: lin("predict_action", d, u),
            d: d as i64,
            heads: cfg.n_head as i64,
            max_ep_len: meta.extra.max_ep_len as i64,
            act: cfg.activation,
            dropout: cfg.dropout,
        }
    }

    /// Normalised actions `[B, L, act_dim]` predicted at every step's state token, from
    /// `states [B, L, o]`, `actions [B, L, u]`, return-to-go labels `ret [B, L, n]`
    /// (weighted by ω here), `pref [B, n]` and `timesteps [B, L]` (any float; rounded and
    /// clamped to the embedding's rows).
    pub(super) fn forward(
        &self,
        states: &Tensor,
        actions: &Tensor,
        ret: &Tensor,
        pref: &Tensor,
        timesteps: &Tensor,
        train: bool,
    ) -> Tensor {
        let (b, l, _) = states.size3().expect("[batch, steps, obs]");
        let n = pref.size()[1];
        let w = pref.unsqueeze(1).expand([b, l, n], false);
        let t = timesteps
            .round()
            .clamp(0.0, (self.max_ep_len - 1) as f64)
            .to_kind(Kind::Int64);
        let time = self.embed_timestep.forward(&t);
        let r = self
            .embed_return
            .forward(&Tensor::cat(&[&(ret * &w), &w], 2))
            + &time;
        let s = self.embed_state.forward(&Tensor::cat(&[states, &w], 2)) + &time;
        let a = self.embed_action.forward(&Tensor::cat(&[actions, &w], 2)) + &time;
        // (R_1, s_1, a_1, R_2, …): stacking on dim 2 interleaves the three tokens of a step.
        let x = Tensor::stack(&[r, s, a], 2).view([b, 3 * l, self.d]);
        let mut x = self.embed_ln.forward(&x).dropout(self.dropout, train);
        for block in &self.blocks {
            x = block.forward(&x, self.heads, self.act, self.dropout, train);
        }
        let x = self.ln_f.forward(&x).view([b, l, 3, self.d]).select(2, 1);
        self.predict_action.forward(&x).tanh()
    }
}

pub(super) fn build(meta: &ModtMeta, vs: &nn::VarStore) -> DecisionTransformer {
    diffmorl_nets::with_seeded_init(splitmix64(meta.config.train.seed), || {
        DecisionTransformer::new(&vs.root(), meta)
    })
}
