//! CleanDiffuser's `DiT1d`, a transformer denoising network over fragments (the version
//! MODULI calls as `DiT1d(obs_dim, emb_dim, d_model, n_heads, depth,
//! timestep_emb_type="positional")`); any method may use it as its denoiser, with a
//! condition embedding of its own added to the diffusion-step embedding.
//!
//! # Layout
//! * input: `x_proj` = Linear(x_dim, d_model), plus a fixed sinusoidal embedding of the
//!   row index (CleanDiffuser's `UntrainablePositionalEmbedding(d_model)`);
//! * embedding: the positional embedding of the diffusion step (`emb_dim`) **plus** the
//!   condition embedding (`emb_dim`; all zeros for the null condition), then `map_emb` =
//!   Linear(emb_dim, d_model) → Mish → Linear(d_model, d_model) → Mish;
//! * `depth` adaLN-Zero blocks: `(shift, scale, gate)×2 = Linear(SiLU(emb))`,
//!   `x ← LN(x)·(1 + scale₁) + shift₁`, `x ← x + gate₁·MHA(x, x, x)` (all rows attend to all
//!   rows, no causal mask), `x ← x + gate₂·MLP(LN(x)·(1 + scale₂) + shift₂)` with
//!   MLP = Linear(d, 4d) → GELU(tanh) → Linear(4d, d). The first line overwrites the
//!   residual stream with its modulated normalisation, as CleanDiffuser's block does;
//! * final layer: `LN(x)·(1 + scale) + shift` from Linear(SiLU(emb), 2d), then
//!   Linear(d_model, x_dim).
//!
//! LayerNorms have no affine parameters (eps 10⁻⁶). Initialisation follows
//! `DiT1d.initialize_weights`: Xavier-uniform weights and zero biases for every linear
//! layer (attention projections included), N(0, 0.02²) for the two `map_emb` weights,
//! zeros for every adaLN modulation and for the output layer — so a fresh network
//! predicts 0.
//!
//! # Variable names
//! Under the path given to [`Dit1d::new`] (the `state_dict` names of CleanDiffuser's
//! module):
//! ```text
//! x_proj.{weight,bias}   map_emb.0.{weight,bias}   map_emb.2.{weight,bias}
//! blocks.{i}.attn.in_proj_weight  blocks.{i}.attn.in_proj_bias  blocks.{i}.attn.out_proj.{weight,bias}
//! blocks.{i}.mlp.0.{weight,bias}  blocks.{i}.mlp.3.{weight,bias}
//! blocks.{i}.adaLN_modulation.1.{weight,bias}
//! final_layer.adaLN_modulation.1.{weight,bias}  final_layer.linear.{weight,bias}
//! ```

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

use crate::condition::{Condition, ConditionEncoder, Denoiser};
use crate::init::{linear, xavier};

/// Sizes of a [`Dit1d`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DitConfig {
    /// Channels of a row (the state dimension: MODULI plans states only).
    pub x_dim: i64,
    /// Width of the diffusion-step and condition embeddings (even).
    pub emb_dim: i64,
    /// Transformer width (even, a multiple of `n_heads`).
    pub d_model: i64,
    /// Attention heads.
    pub n_heads: i64,
    /// Transformer blocks.
    pub depth: i64,
}

/// CleanDiffuser's `PositionalEmbedding(dim)` (max_positions 10 000, no endpoint):
/// `[cos(x·f), sin(x·f)]` with `f_j = 10000^(−j/(dim/2))`, for `x` of shape `[N]`.
pub fn positional_embedding(x: &Tensor, dim: i64) -> Tensor {
    let half = dim / 2;
    let j = Tensor::arange(half, (Kind::Float, x.device())) / half as f64;
    let freqs = (j * -(10_000f64.ln())).exp();
    let arg = x.to_kind(Kind::Float).unsqueeze(1) * freqs.unsqueeze(0);
    Tensor::cat(&[arg.cos(), arg.sin()], 1)
}

fn layer_norm(x: &Tensor, d: i64) -> Tensor {
    x.layer_norm([d], None::<Tensor>, None::<Tensor>, 1e-6, true)
}

/// `x·(1 + scale) + shift` with per-sample `[B, d]` coefficients broadcast over rows.
fn modulate(x: &Tensor, shift: &Tensor, scale: &Tensor) -> Tensor {
    x * (scale.unsqueeze(1) + 1.0) + shift.unsqueeze(1)
}

#[derive(Debug)]
struct Attention {
    in_w: Tensor,
    in_b: Tensor,
    out: nn::Linear,
    heads: i64,
}

impl Attention {
    fn new(p: nn::Path, d: i64, heads: i64) -> Self {
        Self {
            in_w: p.var("in_proj_weight", &[3 * d, d], xavier(d, 3 * d)),
            in_b: p.var("in_proj_bias", &[3 * d], nn::Init::Const(0.0)),
            out: linear(&p / "out_proj", d, d, xavier(d, d)),
            heads,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let (b, l, d) = x.size3().expect("[B, H, d]");
        let dh = d / self.heads;
        let qkv = x.linear(&self.in_w, Some(&self.in_b)).chunk(3, -1);
        let split = |t: &Tensor| t.view([b, l, self.heads, dh]).transpose(1, 2);
        let o = Tensor::scaled_dot_product_attention(
            &split(&qkv[0]),
            &split(&qkv[1]),
            &split(&qkv[2]),
            None::<Tensor>,
            0.0,
            false,
            None,
            false,
        );
        o.transpose(1, 2).reshape([b, l, d]).apply(&self.out)
    }
}

#[derive(Debug)]
struct Block {
    attn: Attention,
    mlp0: nn::Linear,
    mlp3: nn::Linear,
    ada: nn::Linear,
    d: i64,
}

impl Block {
    fn new(p: nn::Path, d: i64, heads: i64) -> Self {
        let mlp = &p / "mlp";
        Self {
            attn: Attention::new(&p / "attn", d, heads),
            mlp0: linear(&mlp / 0, d, 4 * d, xavier(d, 4 * d)),
            mlp3: linear(&mlp / 3, 4 * d, d, xavier(4 * d, d)),
            ada: linear(&p / "adaLN_modulation" / 1, d, 6 * d, nn::Init::Const(0.0)),
            d,
        }
    }

    fn forward(&self, x: &Tensor, emb: &Tensor) -> Tensor {
        let m = emb.silu().apply(&self.ada).chunk(6, 1);
        let x = modulate(&layer_norm(x, self.d), &m[0], &m[1]);
        let x = &x + m[2].unsqueeze(1) * self.attn.forward(&x);
        let h = modulate(&layer_norm(&x, self.d), &m[3], &m[4]);
        let h = h.apply(&self.mlp0).gelu("tanh").apply(&self.mlp3);
        x + m[5].unsqueeze(1) * h
    }
}

/// CleanDiffuser's DiT1d (see the module docs).
#[derive(Debug)]
pub struct Dit1d {
    cfg: DitConfig,
    x_proj: nn::Linear,
    map0: nn::Linear,
    map2: nn::Linear,
    blocks: Vec<Block>,
    final_ada: nn::Linear,
    final_linear: nn::Linear,
}

impl Dit1d {
    /// Creates the variables under `p` (call inside `with_seeded_init` for reproducible
    /// weights).
    pub fn new(p: &nn::Path, cfg: DitConfig) -> Self {
        let (x, e, d) = (cfg.x_dim, cfg.emb_dim, cfg.d_model);
        let normal = nn::Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        };
        let map = p / "map_emb";
        let fin = p / "final_layer";
        Self {
            x_proj: linear(p / "x_proj", x, d, xavier(x, d)),
            map0: linear(&map / 0, e, d, normal),
            map2: linear(&map / 2, d, d, normal),
            blocks: (0..cfg.depth)
                .map(|i| Block::new(p / "blocks" / i, d, cfg.n_heads))
                .collect(),
            final_ada: linear(
                &fin / "adaLN_modulation" / 1,
                d,
                2 * d,
                nn::Init::Const(0.0),
            ),
            final_linear: linear(&fin / "linear", d, x, nn::Init::Const(0.0)),
            cfg,
        }
    }

    /// The sizes.
    pub fn config(&self) -> &DitConfig {
        &self.cfg
    }

    /// Output `[B, H, x_dim]` for `x` `[B, H, x_dim]` at diffusion steps `t` (`[B]`)
    /// with an optional condition embedding `[B, emb_dim]` (added to the step embedding).
    pub fn forward(&self, x: &Tensor, t: &Tensor, cond_emb: Option<&Tensor>) -> Tensor {
        let h = x.size()[1];
        let d = self.cfg.d_model;
        let rows = positional_embedding(&Tensor::arange(h, (Kind::Float, x.device())), d);
        let mut x = x.apply(&self.x_proj) + rows.unsqueeze(0);
        let mut emb = positional_embedding(t, self.cfg.emb_dim);
        if let Some(c) = cond_emb {
            emb += c;
        }
        let emb = emb.apply(&self.map0).mish().apply(&self.map2).mish();
        for block in &self.blocks {
            x = block.forward(&x, &emb);
        }
        let m = emb.silu().apply(&self.final_ada).chunk(2, 1);
        modulate(&layer_norm(&x, d), &m[0], &m[1]).apply(&self.final_linear)
    }
}

/// DiffMORL's condition path for a DiT backbone (paper §4.2, Fig. 7's encoders without the
/// U-Net): the preference and the weighted return each through their own MLP (Linear →
/// Mish → Linear, `emb_dim` wide), summed; the return embedding is multiplied by the
/// return mask, so the null condition keeps ω and drops ω ⊙ R (eq. 7–8). Variables
/// `preference.{0,2}.*` and `return.{0,2}.*`.
#[derive(Debug)]
pub struct PreferenceReturnEncoder {
    preference: (nn::Linear, nn::Linear),
    ret: (nn::Linear, nn::Linear),
    dim: i64,
}

impl PreferenceReturnEncoder {
    /// Creates the two encoders under `p` for `n_objectives` objectives.
    pub fn new(p: &nn::Path, n_objectives: i64, emb_dim: i64) -> Self {
        let mlp = |q: nn::Path| {
            (
                crate::init::torch_linear(&q / 0, n_objectives, emb_dim),
                crate::init::torch_linear(&q / 2, emb_dim, emb_dim),
            )
        };
        Self {
            preference: mlp(p / "preference"),
            ret: mlp(p / "return"),
            dim: emb_dim,
        }
    }
}

impl ConditionEncoder for PreferenceReturnEncoder {
    fn dim(&self) -> i64 {
        self.dim
    }

    fn embed(&self, cond: &Condition) -> Tensor {
        let mlp = |(a, b): &(nn::Linear, nn::Linear), x: &Tensor| x.apply(a).mish().apply(b);
        let w = mlp(&self.preference, &cond.preference);
        let r = mlp(&self.ret, &cond.value);
        w + r * cond.value_mask.to_kind(Kind::Float).unsqueeze(1)
    }
}

/// A DiT under a condition encoder: a [`Denoiser`] for any method whose condition an
/// [`ConditionEncoder`] embeds. Variables `condition.*` (the encoder's) and `diffusion.*`
/// (the DiT's).
#[derive(Debug)]
pub struct ConditionedDit<E> {
    /// The condition encoder.
    pub condition: E,
    /// The DiT.
    pub diffusion: Dit1d,
}

impl<E: ConditionEncoder> ConditionedDit<E> {
    /// The DiT of `cfg` under `p / "diffusion"` with `condition` (built under `p /
    /// "condition"` by the caller; its width must be `cfg.emb_dim`).
    pub fn new(p: &nn::Path, cfg: DitConfig, condition: E) -> Self {
        assert_eq!(
            condition.dim(),
            cfg.emb_dim,
            "condition width must be emb_dim"
        );
        Self {
            condition,
            diffusion: Dit1d::new(&(p / "diffusion"), cfg),
        }
    }
}

impl<E: ConditionEncoder> Denoiser for ConditionedDit<E> {
    fn denoise(&self, x_t: &Tensor, t: &Tensor, cond: &Condition, _train: bool) -> Tensor {
        let emb = self.condition.embed(cond);
        self.diffusion.forward(x_t, t, Some(&emb))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn cfg() -> DitConfig {
        DitConfig {
            x_dim: 3,
            emb_dim: 8,
            d_model: 16,
            n_heads: 4,
            depth: 2,
        }
    }

    #[test]
    fn fresh_dit_predicts_zero_with_pytorch_s_names() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = Dit1d::new(&vs.root(), cfg());
        let x = Tensor::randn([2, 5, 3], (Kind::Float, Device::Cpu));
        let t = Tensor::from_slice(&[0i64, 7]);
        let emb = Tensor::ones([2, 8], (Kind::Float, Device::Cpu));
        let y = net.forward(&x, &t, Some(&emb));
        assert_eq!(y.size(), [2, 5, 3]);
        assert_eq!(y.abs().max().double_value(&[]), 0.0);
        let names = vs.variables();
        for n in [
            "x_proj.weight",
            "map_emb.2.bias",
            "blocks.1.attn.in_proj_weight",
            "blocks.0.attn.out_proj.weight",
            "blocks.0.mlp.3.weight",
            "blocks.0.adaLN_modulation.1.weight",
            "final_layer.linear.bias",
        ] {
            assert!(names.contains_key(n), "{n} missing: {:?}", names.keys());
        }
    }

    #[test]
    fn diffmorl_s_encoder_keeps_the_preference_in_the_null_condition() {
        let vs = nn::VarStore::new(Device::Cpu);
        let enc = PreferenceReturnEncoder::new(&(vs.root() / "condition"), 2, 8);
        let net = ConditionedDit::new(&vs.root(), cfg(), enc);
        let pref = Tensor::from_slice2(&[[0.2f32, 0.8], [0.2, 0.8], [0.9, 0.1]]);
        let cond = |mask: [f32; 3], ret: f32| Condition {
            extra: Vec::new(),
            preference: pref.shallow_clone(),
            value: Tensor::full([3, 2], ret as f64, (Kind::Float, Device::Cpu)),
            value_mask: Tensor::from_slice(&mask),
        };
        let e = net.condition.embed(&cond([1.0, 0.0, 0.0], 0.5));
        // Rows 0 and 1 share ω and differ only in the mask; row 2 has another ω.
        let d01 = (e.get(0) - e.get(1))
            .abs()
            .sum(Kind::Float)
            .double_value(&[]);
        let d12 = (e.get(1) - e.get(2))
            .abs()
            .sum(Kind::Float)
            .double_value(&[]);
        assert!(d01 > 0.0 && d12 > 0.0);
        // Masked rows ignore the return: another return gives the same embedding.
        let e2 = net.condition.embed(&cond([1.0, 0.0, 0.0], -0.7));
        assert_eq!(
            (e.get(1) - e2.get(1))
                .abs()
                .sum(Kind::Float)
                .double_value(&[]),
            0.0
        );
        assert!(
            (e.get(0) - e2.get(0))
                .abs()
                .sum(Kind::Float)
                .double_value(&[])
                > 0.0
        );
        let names = vs.variables();
        for n in [
            "condition.preference.0.weight",
            "condition.return.2.bias",
            "diffusion.x_proj.weight",
        ] {
            assert!(names.contains_key(n), "{n} missing");
        }
        let x = Tensor::randn([3, 5, 3], (Kind::Float, Device::Cpu));
        let y = net.denoise(
            &x,
            &Tensor::from_slice(&[1i64, 2, 3]),
            &cond([1.0; 3], 0.5),
            false,
        );
        assert_eq!(y.size(), [3, 5, 3]);
    }

    #[test]
    fn rows_attend_to_later_rows_too() {
        // Not causal: changing the last row changes the output of the first.
        let vs = nn::VarStore::new(Device::Cpu);
        let net = Dit1d::new(&vs.root(), cfg());
        tch::no_grad(|| {
            for (_, mut v) in vs.variables() {
                let r = Tensor::randn(v.size(), (Kind::Float, Device::Cpu)) * 0.3;
                v.copy_(&r);
            }
        });
        let x = Tensor::randn([1, 4, 3], (Kind::Float, Device::Cpu));
        let t = Tensor::from_slice(&[3i64]);
        let y0 = net.forward(&x, &t, None);
        let x2 = x.copy();
        let _ = x2.narrow(1, 3, 1).fill_(5.0);
        let y1 = net.forward(&x2, &t, None);
        let d = (y1.narrow(1, 0, 1) - y0.narrow(1, 0, 1)).abs().max();
        assert!(d.double_value(&[]) > 1e-4);
    }

    #[test]
    fn positional_embedding_matches_cleandiffuser() {
        let e = positional_embedding(&Tensor::from_slice(&[0.0f32, 2.0]), 4);
        let v: Vec<f32> = Vec::try_from(e.view(-1)).unwrap();
        // f = (1, 10000^(-1/2) = 0.01): [cos 0, cos 0, sin 0, sin 0], [cos 2, cos .02, sin 2, sin .02]
        let want = [
            1.0,
            1.0,
            0.0,
            0.0,
            2f32.cos(),
            0.02f32.cos(),
            2f32.sin(),
            0.02f32.sin(),
        ];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{v:?}");
        }
    }
}
