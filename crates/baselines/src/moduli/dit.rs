//! The networks of MODULI: CleanDiffuser's `DiT1d` (the version MODULI calls as
//! `DiT1d(obs_dim, emb_dim, d_model, n_heads, depth, timestep_emb_type="positional")`),
//! its `EmbMLPCondition` on [ω, value], and `MlpInvDynamic`.
//!
//! # DiT1d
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
//! predicts 0. The condition MLP keeps PyTorch's default initialisation; the inverse
//! dynamics uses orthogonal weights and zero biases (`MlpInvDynamic._init_weights`).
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
//! [`ConditionMlp`]: `mlp.0.*`, `mlp.2.*`; [`InvDynamics`]: `mlp.0.*`, `mlp.2.*`, `mlp.4.*`
//! (indices of a flat `Sequential` of linear layers and activations).

use diffmorl_nets::{Condition, Denoiser};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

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

/// `nn.init.xavier_uniform_` for a `[fan_out, fan_in]` weight.
fn xavier(fan_in: i64, fan_out: i64) -> nn::Init {
    let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    nn::Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

fn linear(p: nn::Path, i: i64, o: i64, ws_init: nn::Init) -> nn::Linear {
    nn::linear(
        p,
        i,
        o,
        nn::LinearConfig {
            ws_init,
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    )
}

/// `torch.nn.Linear`'s own initialisation, U(±1/√fan_in) for weights and biases.
fn torch_linear(p: nn::Path, i: i64, o: i64) -> nn::Linear {
    let b = 1.0 / (i.max(1) as f64).sqrt();
    let init = nn::Init::Uniform { lo: -b, up: b };
    nn::linear(
        p,
        i,
        o,
        nn::LinearConfig {
            ws_init: init,
            bs_init: Some(init),
            bias: true,
        },
    )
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

/// MODULI's `EmbMLPCondition(2·n_obj, emb_dim, [hidden], SiLU)`: Linear → SiLU → Linear
/// on `[ω, value]`, multiplied by the condition mask (0 = the null condition, whose
/// embedding is all zeros, as CleanDiffuser's label dropout).
#[derive(Debug)]
pub struct ConditionMlp {
    lin0: nn::Linear,
    lin2: nn::Linear,
}

impl ConditionMlp {
    /// Creates `mlp.0` and `mlp.2` under `p`.
    pub fn new(p: &nn::Path, n_objectives: i64, hidden: i64, emb_dim: i64) -> Self {
        let mlp = p / "mlp";
        Self {
            lin0: torch_linear(&mlp / 0, 2 * n_objectives, hidden),
            lin2: torch_linear(&mlp / 2, hidden, emb_dim),
        }
    }

    /// The embedding `[B, emb_dim]` of `cond`: MLP([ω, value]) · mask. The value is
    /// carried in [`Condition::weighted_return`] (MODULI's value label, not ω ⊙ R), and
    /// `return_mask` = 0 drops ω together with the value: unlike DiffMORL, whose null
    /// condition keeps ω, MODULI's unconditional model knows neither.
    pub fn embed(&self, cond: &Condition) -> Tensor {
        let input = Tensor::cat(&[&cond.preference, &cond.weighted_return], 1);
        let e = input.apply(&self.lin0).silu().apply(&self.lin2);
        e * cond.return_mask.to_kind(Kind::Float).unsqueeze(1)
    }
}

/// The planner: condition MLP + DiT1d over state sequences, predicting the clean
/// fragment x₀ as MODULI does (`predict_noise=False`).
#[derive(Debug)]
pub struct PlannerNet {
    /// `condition.*`.
    pub condition: ConditionMlp,
    /// `diffusion.*`.
    pub diffusion: Dit1d,
}

impl PlannerNet {
    /// Creates `condition.*` and `diffusion.*` under `p`.
    pub fn new(p: &nn::Path, dit: DitConfig, n_objectives: i64, cond_hidden: i64) -> Self {
        Self {
            condition: ConditionMlp::new(
                &(p / "condition"),
                n_objectives,
                cond_hidden,
                dit.emb_dim,
            ),
            diffusion: Dit1d::new(&(p / "diffusion"), dit),
        }
    }

    /// x̂₀ `[B, H, obs_dim]` for `x_t` at steps `t` under `cond`. There is no dropout
    /// anywhere (MODULI's DiT dropout is 0), so training and planning share this.
    pub fn predict_x0(&self, x_t: &Tensor, t: &Tensor, cond: &Condition) -> Tensor {
        let emb = self.condition.embed(cond);
        self.diffusion.forward(x_t, t, Some(&emb))
    }
}

/// The planner as the sampler's [`Denoiser`]: its output is x̂₀, which the MODULI
/// diffusion process ([`Prediction::Sample`](diffmorl_diffusion::Prediction)) takes as is.
impl Denoiser for PlannerNet {
    fn denoise(&self, x_t: &Tensor, t: &Tensor, cond: &Condition, _train: bool) -> Tensor {
        self.predict_x0(x_t, t, cond)
    }
}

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
    fn fresh_dit_predicts_zero_and_names_are_pytorch_s() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = PlannerNet::new(&vs.root(), cfg(), 2, 8);
        let x = Tensor::randn([2, 5, 3], (Kind::Float, Device::Cpu));
        let t = Tensor::from_slice(&[0i64, 7]);
        let cond = Condition {
            preference: Tensor::from_slice2(&[[0.2f32, 0.8], [0.5, 0.5]]),
            weighted_return: Tensor::ones([2, 2], (Kind::Float, Device::Cpu)),
            return_mask: Tensor::from_slice(&[1.0f32, 0.0]),
        };
        let y = net.predict_x0(&x, &t, &cond);
        assert_eq!(y.size(), [2, 5, 3]);
        assert_eq!(y.abs().max().double_value(&[]), 0.0);
        let names = vs.variables();
        for n in [
            "diffusion.x_proj.weight",
            "diffusion.map_emb.2.bias",
            "diffusion.blocks.1.attn.in_proj_weight",
            "diffusion.blocks.0.attn.out_proj.weight",
            "diffusion.blocks.0.mlp.3.weight",
            "diffusion.blocks.0.adaLN_modulation.1.weight",
            "diffusion.final_layer.linear.bias",
            "condition.mlp.2.weight",
        ] {
            assert!(names.contains_key(n), "{n} missing: {:?}", names.keys());
        }
        // The null condition embeds to zeros; a real one does not.
        let e = net.condition.embed(&cond);
        assert_eq!(e.get(1).abs().sum(Kind::Float).double_value(&[]), 0.0);
        assert!(e.get(0).abs().sum(Kind::Float).double_value(&[]) > 0.0);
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
