//! The temporal U-Net noise predictor (Decision Diffuser's `TemporalUnet` with DiffMORL's
//! condition path).
//!
//! # Architecture
//! Following DD (`code/diffuser/models/temporal.py`), with `dims = [C_in, dim·m_0, dim·m_1, …]`:
//! * **Conv1dBlock** = Conv1d(k, padding k/2) → GroupNorm(8) → Mish. On a level shorter than
//!   k/2 + 1 the convolution skips the taps that only meet padding (same result; see
//!   `same_conv1d`), and without gradients Mish is the fused [`mish_owned`].
//! * **ResidualTemporalBlock**(in, out): `h = block0(x) + Linear(Mish(emb))[:, :, None]`,
//!   `h = block1(h)`, `return h + res_conv(x)` (1×1 conv when `in ≠ out`, identity otherwise).
//! * **Down path**, per level: res block (in→out), res block (out→out), skip saved, then Downsample1d
//!   (Conv1d k=3, stride 2, padding 1) except at the last level.
//! * **Mid**: two res blocks at the widest width.
//! * **Up path**, over all levels but the first, widest first: concat(x, skip) → res block (2·out→in)
//!   → res block (in→in) → Upsample1d (ConvTranspose1d k=4, stride 2, padding 1). As in DD, the skip
//!   of the first level is saved but never consumed, so the output is at full horizon again.
//! * **Head**: Conv1dBlock(dim·m_0 → dim) → Conv1d 1×1 (dim → transition_dim).
//!
//! # Conditioning (paper App. A, Fig. 7)
//! Three embeddings of width `dim`, concatenated and fed through an MLP whose output (`embed_dim`)
//! is added inside every residual block:
//! * diffusion step: sinusoidal(dim) → Linear(dim, 4·dim) → Mish → Linear(4·dim, dim);
//! * preference ω (**independent preference encoder**, [`ConditionMode::Ipe`] only):
//!   Linear(n_obj, dim) → Mish → Linear(dim, dim);
//! * weighted return ω ⊙ R/R_max (if [`UnetConfig::return_condition`]): same shape of MLP; rows whose
//!   `value_mask` is 0 use the learned null embedding `ret_null` instead (classifier-free guidance).
//!
//! then `cond_mlp` = Linear(k·dim, 4·dim) → Mish → Linear(4·dim, k·dim) with k the number of
//! embeddings. The preference is never dropped: CFG only contrasts "this return" with "any return".
//!
//! In the **PC** ablation ([`ConditionMode::Pc`]) there is no preference encoder; ω is broadcast
//! along the horizon and concatenated to x as `n_objectives` extra input channels, and the network
//! still predicts only the `transition_dim` original channels.
//!
//! # Variable names
//! All names are `.`-separated paths under the [`nn::Path`] given to [`TemporalUnet::new`]:
//! ```text
//! time_mlp.lin0.{weight,bias}     time_mlp.lin1.{weight,bias}
//! pref_enc.lin0.*  pref_enc.lin1.*            (Ipe only)
//! ret_enc.lin0.*   ret_enc.lin1.*   ret_null  (return_condition only; ret_null has shape [dim])
//! cond_mlp.lin0.*  cond_mlp.lin1.*
//! down.{i}.res{0,1}.block{0,1}.conv.{weight,bias}
//! down.{i}.res{0,1}.block{0,1}.norm.{weight,bias}
//! down.{i}.res{0,1}.emb.{weight,bias}
//! down.{i}.res{0,1}.res_conv.{weight,bias}    (only where the block changes the channel count)
//! down.{i}.downsample.{weight,bias}           (all levels but the last)
//! mid.res{0,1}.…                              (same layout as a res block above)
//! up.{j}.res{0,1}.…  up.{j}.upsample.{weight,bias}
//! final_block.conv.*  final_block.norm.*  final_conv.{weight,bias}
//! ```
//! `benchmarks/pytorch_unet.py` uses the same names for its `state_dict`, so a `.safetensors` file
//! saved from the var store loads into the PyTorch mirror unchanged.

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use crate::activation::mish_owned;
use crate::condition::{Condition, ConditionEncoder, Denoiser};
use crate::error::NetError;
use crate::layers;

/// How the preference ω enters the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConditionMode {
    /// Independent preference encoding (DiffMORL): an MLP on ω whose embedding joins the
    /// diffusion-step and return embeddings.
    #[default]
    Ipe,
    /// Preference concatenation (the paper's "PC" ablation): ω repeated along the horizon as extra
    /// input channels of the trajectory; no preference encoder.
    Pc,
}

/// Sizes and options of a [`TemporalUnet`]; [`UnetConfig::build`] (or [`TemporalUnet::new`])
/// turns it into a module.
///
/// Missing fields take their [`Default`] values when deserialising, so configs written before a
/// field existed still load; unknown fields are rejected to catch typos.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UnetConfig {
    /// Planning horizon H (rows of x). Must be divisible by 2^(levels−1). The network has no
    /// horizon-sized weights, so calls with any other multiple of 2^(levels−1) work too.
    pub horizon: usize,
    /// Channels C of x at the API: obs_dim + act_dim. (In PC mode the network internally sees
    /// `transition_dim + n_objectives` input channels; it always outputs `transition_dim`.)
    pub transition_dim: usize,
    /// Number of objectives (length of ω and of the weighted return).
    pub n_objectives: usize,
    /// Base width; the width of level i is `dim * dim_mults[i]`. Also the width of each condition
    /// embedding. Must be even (sinusoidal embedding) and divisible by `norm_groups`.
    pub dim: usize,
    /// Width multipliers, one per resolution level.
    pub dim_mults: Vec<usize>,
    /// Kernel size of the residual blocks' convolutions (odd, so that padding k/2 keeps length).
    pub kernel_size: usize,
    /// Number of GroupNorm groups (8 in DD).
    pub norm_groups: usize,
    /// How ω enters the network.
    pub condition_mode: ConditionMode,
    /// Whether the network has the return encoder (and null embedding) for ω ⊙ R/R_max. When off,
    /// `value` and `value_mask` are ignored.
    pub return_condition: bool,
}

impl Default for UnetConfig {
    /// A CPU-sized network (≈1 M parameters for 23 channels): dim 32, mults [1, 2, 4], kernel 5,
    /// horizon 32, 23 channels (HalfCheetah: 17 + 6), 2 objectives.
    fn default() -> Self {
        Self {
            horizon: 32,
            transition_dim: 23,
            n_objectives: 2,
            dim: 32,
            dim_mults: vec![1, 2, 4],
            kernel_size: 5,
            norm_groups: 8,
            condition_mode: ConditionMode::Ipe,
            return_condition: true,
        }
    }
}

impl UnetConfig {
    /// Default sizes for a task with these dimensions.
    pub fn new(horizon: usize, transition_dim: usize, n_objectives: usize) -> Self {
        Self {
            horizon,
            transition_dim,
            n_objectives,
            ..Self::default()
        }
    }

    /// Decision Diffuser's locomotion size (dim 128, mults [1, 4, 8]; ≈60 M parameters), other fields
    /// as in [`Default`]. Too slow for CPU planning (see BENCHMARKS.md); meant for a GPU.
    pub fn paper() -> Self {
        Self {
            dim: 128,
            dim_mults: vec![1, 4, 8],
            ..Self::default()
        }
    }

    /// Number of resolution levels.
    pub fn levels(&self) -> usize {
        self.dim_mults.len()
    }

    /// Channels the first convolution sees (`transition_dim`, plus `n_objectives` in PC mode).
    pub fn input_channels(&self) -> usize {
        match self.condition_mode {
            ConditionMode::Ipe => self.transition_dim,
            ConditionMode::Pc => self.transition_dim + self.n_objectives,
        }
    }

    /// The number of parameters of the U-Net this configuration builds with DiffMORL's
    /// condition encoders, computed from the sizes alone (nothing is allocated), so that a
    /// configuration too large for the machine is refused before libtorch tries.
    pub fn parameter_count(&self) -> u64 {
        // Saturating, so that a huge width gives a huge count instead of a wrapped small one.
        type N = std::num::Saturating<u64>;
        let u = |v: usize| std::num::Saturating(v as u64);
        let (dim, k, n) = (u(self.dim), u(self.kernel_size), u(self.n_objectives));
        let linear = |i: N, o: N| i * o + o;
        let conv = |i: N, o: N, k: N| i * o * k + o;
        let mlp2 = |i: N, h: N, o: N| linear(i, h) + linear(h, o);
        let conv_block = |i: N, o: N| conv(i, o, k) + u(2) * o;
        let embed = u(self.embed_dim());
        let res_block = |i: N, o: N| {
            conv_block(i, o)
                + conv_block(o, o)
                + linear(embed, o)
                + if i != o { conv(i, o, u(1)) } else { u(0) }
        };
        let mut total = mlp2(dim, u(4) * dim, dim) + mlp2(embed, u(4) * dim, embed);
        if self.condition_mode == ConditionMode::Ipe {
            total += mlp2(n, dim, dim);
        }
        if self.return_condition {
            total += mlp2(n, dim, dim) + dim;
        }
        let mut dims = vec![u(self.input_channels())];
        dims.extend(self.dim_mults.iter().map(|&m| dim * u(m)));
        let levels = dims.len() - 1;
        for l in 0..levels {
            let (din, dout) = (dims[l], dims[l + 1]);
            total += res_block(din, dout) + res_block(dout, dout);
            if l + 1 < levels {
                total += conv(dout, dout, u(3));
            }
        }
        let widest = dims[levels];
        total += u(2) * res_block(widest, widest);
        for l in (1..levels).rev() {
            let (din, dout) = (dims[l], dims[l + 1]);
            total += res_block(u(2) * dout, din) + res_block(din, din) + din * din * u(4) + din;
        }
        (total + conv_block(dims[1], dim) + conv(dim, u(self.transition_dim), u(1))).0
    }

    /// Number of condition embeddings concatenated before `cond_mlp` (step, preference, return).
    pub fn n_embeddings(&self) -> usize {
        1 + usize::from(self.condition_mode == ConditionMode::Ipe)
            + usize::from(self.return_condition)
    }

    /// Width of the embedding added inside every residual block (`n_embeddings · dim`, as DD's
    /// `embed_dim = 2·dim` with one condition).
    pub fn embed_dim(&self) -> usize {
        self.n_embeddings() * self.dim
    }

    /// The factor the horizon must be divisible by: 2^(levels−1).
    pub fn horizon_factor(&self) -> usize {
        1usize << self.levels().saturating_sub(1)
    }

    /// Checks that a network can be built from this config.
    pub fn validate(&self) -> Result<(), NetError> {
        let bad = |field, reason: String| Err(NetError::InvalidConfig { field, reason });
        if self.horizon == 0 {
            return bad("horizon", "must be at least 1".into());
        }
        if self.transition_dim == 0 {
            return bad("transition_dim", "must be at least 1".into());
        }
        if self.n_objectives == 0 {
            return bad("n_objectives", "must be at least 1".into());
        }
        // The sinusoidal embedding divides by half−1 = dim/2 − 1.
        if self.dim < 4 || !self.dim.is_multiple_of(2) {
            return bad("dim", format!("{} must be even and at least 4", self.dim));
        }
        if self.dim_mults.is_empty() {
            return bad("dim_mults", "needs at least one level".into());
        }
        if let Some(i) = self.dim_mults.iter().position(|&m| m == 0) {
            return bad("dim_mults", format!("multiplier {i} is 0"));
        }
        // An even kernel with padding k/2 grows the sequence by one, and the skips no longer align.
        if self.kernel_size == 0 || self.kernel_size.is_multiple_of(2) {
            return bad("kernel_size", format!("{} must be odd", self.kernel_size));
        }
        if self.norm_groups == 0 {
            return bad("norm_groups", "must be at least 1".into());
        }
        if self.levels() > 20 {
            return bad(
                "dim_mults",
                format!("{} levels is more than supported (20)", self.levels()),
            );
        }
        let factor = self.horizon_factor();
        if !self.horizon.is_multiple_of(factor) {
            return Err(NetError::HorizonNotDivisible {
                horizon: self.horizon,
                levels: self.levels(),
                factor,
            });
        }
        let groups = self.norm_groups;
        for (i, &m) in self.dim_mults.iter().enumerate() {
            let channels = self.dim * m;
            if !channels.is_multiple_of(groups) {
                return Err(NetError::GroupNormChannels {
                    channels,
                    groups,
                    location: format!("level {i} (dim * dim_mults[{i}])"),
                });
            }
        }
        if !self.dim.is_multiple_of(groups) {
            return Err(NetError::GroupNormChannels {
                channels: self.dim,
                groups,
                location: "the output block (dim)".into(),
            });
        }
        Ok(())
    }

    /// Builds the network under `vs` (shorthand for [`TemporalUnet::new`]).
    pub fn build(&self, vs: &nn::Path) -> Result<TemporalUnet, NetError> {
        TemporalUnet::new(vs, self)
    }
}

/// Two linear layers with Mish between: the shape of every condition encoder.
#[derive(Debug)]
struct Mlp2 {
    lin0: nn::Linear,
    lin1: nn::Linear,
}

impl Mlp2 {
    fn new(vs: nn::Path, i: i64, hidden: i64, o: i64) -> Self {
        Self {
            lin0: layers::linear(&vs / "lin0", i, hidden),
            lin1: layers::linear(&vs / "lin1", hidden, o),
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        mish_owned(x.apply(&self.lin0)).apply(&self.lin1)
    }

    /// The dtype of the weights (inputs are converted to it).
    fn kind(&self) -> Kind {
        self.lin0.ws.kind()
    }
}

/// Conv1d (stride 1, padding k/2) → GroupNorm → Mish.
#[derive(Debug)]
struct Conv1dBlock {
    conv: nn::Conv1D,
    norm: nn::GroupNorm,
}

impl Conv1dBlock {
    fn new(vs: nn::Path, i: i64, o: i64, k: i64, groups: i64) -> Self {
        Self {
            conv: layers::conv1d(&vs / "conv", i, o, k, 1, k / 2),
            norm: layers::group_norm(&vs / "norm", groups, o),
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        mish_owned(same_conv1d(&self.conv, x).apply(&self.norm))
    }
}

/// A stride-1 convolution with `k/2` zero padding on each side, computed without the kernel taps
/// that can only ever meet padding.
///
/// On a sequence of length L < k/2 + 1, output position j sees input j + d only for
/// |d| ≤ L − 1, so the outer taps multiply zeros everywhere. The U-Net's coarsest levels are that
/// short at small horizons (horizon 4 gives lengths 4, 2 and 1), where those taps were most of the
/// network's arithmetic: at length 1 the convolution is a matrix product with the centre tap, at
/// length 2 a 3-tap convolution. The result is the same sum without its zero terms (libtorch may
/// add the remaining terms in another order, so it agrees to float rounding), and the gradient
/// of a dropped tap is zero either way, so training uses it too.
fn same_conv1d(conv: &nn::Conv1D, x: &Tensor) -> Tensor {
    let len = x.size()[2];
    let k = conv.ws.size()[2];
    let pad = k / 2;
    if len > pad {
        return x.apply(conv);
    }
    let reach = len - 1;
    let taps = conv.ws.narrow(2, pad - reach, 2 * reach + 1);
    if reach == 0 {
        x.squeeze_dim(2)
            .linear(&taps.squeeze_dim(2), conv.bs.as_ref())
            .unsqueeze(2)
    } else {
        x.conv1d(&taps, conv.bs.as_ref(), [1], [reach], [1], 1)
    }
}

/// DD's ResidualTemporalBlock.
#[derive(Debug)]
struct ResBlock {
    block0: Conv1dBlock,
    block1: Conv1dBlock,
    emb: nn::Linear,
    res_conv: Option<nn::Conv1D>,
}

impl ResBlock {
    fn new(vs: nn::Path, i: i64, o: i64, embed: i64, k: i64, groups: i64) -> Self {
        Self {
            block0: Conv1dBlock::new(&vs / "block0", i, o, k, groups),
            block1: Conv1dBlock::new(&vs / "block1", o, o, k, groups),
            emb: layers::linear(&vs / "emb", embed, o),
            res_conv: (i != o).then(|| layers::conv1d(&vs / "res_conv", i, o, 1, 1, 0)),
        }
    }

    /// `emb_act` is Mish(embedding), computed once per forward pass rather than in every block
    /// (DD applies the same Mish inside each block; the result is identical).
    fn forward(&self, x: &Tensor, emb_act: &Tensor) -> Tensor {
        let h = self.block0.forward(x) + emb_act.apply(&self.emb).unsqueeze(-1);
        let h = self.block1.forward(&h);
        match &self.res_conv {
            Some(conv) => h + x.apply(conv),
            None => h + x,
        }
    }
}

#[derive(Debug)]
struct DownLevel {
    res0: ResBlock,
    res1: ResBlock,
    downsample: Option<nn::Conv1D>,
}

#[derive(Debug)]
struct UpLevel {
    res0: ResBlock,
    res1: ResBlock,
    upsample: nn::ConvTranspose1D,
}

/// DiffMORL's condition encoders inside the U-Net (paper Fig. 7): the independent
/// preference encoder ([`ConditionMode::Ipe`] only) and the return encoder with its learned
/// null embedding ([`UnetConfig::return_condition`] only), each an MLP of width `dim`. Their
/// embeddings are concatenated ([preference, return]); the U-Net puts its diffusion-step
/// embedding in front and mixes all of them with `cond_mlp`. Variables `pref_enc.*`,
/// `ret_enc.*` and `ret_null`, directly under the U-Net's path.
#[derive(Debug)]
pub struct UnetCondition {
    preference: Option<Mlp2>,
    ret: Option<(Mlp2, Tensor)>,
    dim: i64,
}

impl UnetCondition {
    /// The encoders `cfg` asks for, under `vs`.
    pub fn new(vs: &nn::Path, cfg: &UnetConfig) -> Self {
        let (dim, n_obj) = (cfg.dim as i64, cfg.n_objectives as i64);
        let preference = (cfg.condition_mode == ConditionMode::Ipe)
            .then(|| Mlp2::new(vs / "pref_enc", n_obj, dim, dim));
        let ret = cfg.return_condition.then(|| {
            // Starts at zero, i.e. exactly DD's "zeroed return embedding"; training then moves
            // it (see `return_embedding` for why it is learned).
            let null = vs.var("ret_null", &[dim], nn::Init::Const(0.0));
            (Mlp2::new(vs / "ret_enc", n_obj, dim, dim), null)
        });
        let parts = usize::from(preference.is_some()) + usize::from(ret.is_some());
        Self {
            preference,
            ret,
            dim: parts as i64 * dim,
        }
    }

    /// Return embedding with classifier-free "blocking": rows with `value_mask` 0 get `ret_null`.
    ///
    /// The null is a learned vector rather than DD's zero: the return encoder ends in a biased
    /// Linear, so zero is an ordinary point of its output space that some real return may map
    /// near, and the network could not tell "no return condition" from that return. A learned
    /// vector is trained only by the blocked rows and settles wherever the unconditional
    /// prediction is best served. Rows are selected with `where` rather than multiplied by the
    /// mask, so a blocked row's output does not depend on its `value` at all (even NaN
    /// placeholders are harmless).
    fn return_embedding(&self, cond: &Condition) -> Option<Tensor> {
        let (enc, null) = self.ret.as_ref()?;
        let r = enc.forward(&cond.value.to_kind(enc.kind()));
        let keep = cond.value_mask.gt(0.5).unsqueeze(1);
        Some(r.where_self(&keep, &null.unsqueeze(0)))
    }
}

impl ConditionEncoder for UnetCondition {
    fn dim(&self) -> i64 {
        self.dim
    }

    fn embed(&self, cond: &Condition) -> Tensor {
        let mut parts = Vec::with_capacity(2);
        self.push_parts(cond, &mut parts);
        match parts.len() {
            0 => Tensor::zeros(
                [cond.batch_size(), 0],
                (Kind::Float, cond.preference.device()),
            ),
            1 => parts.pop().expect("one part"),
            _ => Tensor::cat(&parts, 1),
        }
    }

    /// [preference, return], each present only if configured.
    fn push_parts(&self, cond: &Condition, parts: &mut Vec<Tensor>) {
        if let Some(enc) = &self.preference {
            parts.push(enc.forward(&cond.preference.to_kind(enc.kind())));
        }
        if let Some(ret) = self.return_embedding(cond) {
            parts.push(ret);
        }
    }
}

/// The temporal U-Net noise predictor; see the [module docs](self) for the architecture and the
/// variable names. The condition encoder `E` embeds ω and the return ([`UnetCondition`],
/// DiffMORL's, unless built [`with_condition`](TemporalUnet::with_condition)).
#[derive(Debug)]
pub struct TemporalUnet<E = UnetCondition> {
    cfg: UnetConfig,
    time_mlp: Mlp2,
    condition: E,
    cond_mlp: Mlp2,
    down: Vec<DownLevel>,
    mid: [ResBlock; 2],
    up: Vec<UpLevel>,
    final_block: Conv1dBlock,
    final_conv: nn::Conv1D,
}

impl TemporalUnet {
    /// Validates `cfg` and creates the network's variables under `vs`, initialised like PyTorch's
    /// defaults (U(±1/√fan_in) for weights and biases) from libtorch's global generator, so
    /// `tch::manual_seed` fixes the initialisation. The condition encoder is DiffMORL's
    /// ([`UnetCondition`]).
    pub fn new(vs: &nn::Path, cfg: &UnetConfig) -> Result<Self, NetError> {
        cfg.validate()?;
        if vs.device() == tch::Device::Cpu {
            crate::check_fits_in_memory(cfg.parameter_count())?;
        }
        // The step embedding's variables come first, then the condition's, as they always
        // have: the order fixes the initialisation drawn from the global generator.
        let time_mlp = Self::time_mlp(vs, cfg);
        let condition = UnetCondition::new(vs, cfg);
        Self::build(vs, cfg, time_mlp, condition)
    }
}

impl<E: ConditionEncoder> TemporalUnet<E> {
    /// The U-Net of `cfg` under another method's condition encoder (built by the caller; its
    /// embedding joins the diffusion-step embedding in front of `cond_mlp`).
    /// `cfg.condition_mode` still decides whether ω is concatenated to the input channels;
    /// `cfg.return_condition` has no effect.
    pub fn with_condition(vs: &nn::Path, cfg: &UnetConfig, condition: E) -> Result<Self, NetError> {
        cfg.validate()?;
        let time_mlp = Self::time_mlp(vs, cfg);
        Self::build(vs, cfg, time_mlp, condition)
    }

    fn time_mlp(vs: &nn::Path, cfg: &UnetConfig) -> Mlp2 {
        let dim = cfg.dim as i64;
        Mlp2::new(vs / "time_mlp", dim, 4 * dim, dim)
    }

    fn build(
        vs: &nn::Path,
        cfg: &UnetConfig,
        time_mlp: Mlp2,
        condition: E,
    ) -> Result<Self, NetError> {
        let i = |v: usize| v as i64;
        let dim = i(cfg.dim);
        let k = i(cfg.kernel_size);
        let g = i(cfg.norm_groups);
        let embed = dim + condition.dim();
        let cond_mlp = Mlp2::new(vs / "cond_mlp", embed, 4 * dim, embed);

        let mut dims = vec![i(cfg.input_channels())];
        dims.extend(cfg.dim_mults.iter().map(|&m| dim * i(m)));
        let in_out: Vec<(i64, i64)> = dims.windows(2).map(|w| (w[0], w[1])).collect();
        let levels = in_out.len();

        let down = in_out
            .iter()
            .enumerate()
            .map(|(l, &(din, dout))| {
                let p = vs / "down" / l;
                DownLevel {
                    res0: ResBlock::new(&p / "res0", din, dout, embed, k, g),
                    res1: ResBlock::new(&p / "res1", dout, dout, embed, k, g),
                    downsample: (l + 1 < levels)
                        .then(|| layers::conv1d(&p / "downsample", dout, dout, 3, 2, 1)),
                }
            })
            .collect();

        let widest = dims[levels];
        let mid = [
            ResBlock::new(vs / "mid" / "res0", widest, widest, embed, k, g),
            ResBlock::new(vs / "mid" / "res1", widest, widest, embed, k, g),
        ];

        let up = in_out[1..]
            .iter()
            .rev()
            .enumerate()
            .map(|(l, &(din, dout))| {
                let p = vs / "up" / l;
                UpLevel {
                    res0: ResBlock::new(&p / "res0", 2 * dout, din, embed, k, g),
                    res1: ResBlock::new(&p / "res1", din, din, embed, k, g),
                    upsample: layers::conv_transpose1d(&p / "upsample", din, din, 4, 2, 1),
                }
            })
            .collect();

        // DD writes Conv1dBlock(dim, dim); the up path ends at dims[1] = dim·m_0, which equals dim
        // for DD's mults (m_0 = 1) and keeps the network buildable when m_0 ≠ 1.
        let final_block = Conv1dBlock::new(vs / "final_block", dims[1], dim, k, g);
        let final_conv = layers::conv1d(vs / "final_conv", dim, i(cfg.transition_dim), 1, 1, 0);

        Ok(Self {
            cfg: cfg.clone(),
            time_mlp,
            condition,
            cond_mlp,
            down,
            mid,
            up,
            final_block,
            final_conv,
        })
    }

    /// The condition encoder.
    pub fn condition(&self) -> &E {
        &self.condition
    }

    /// The config this network was built from.
    pub fn config(&self) -> &UnetConfig {
        &self.cfg
    }

    /// Checks shapes, dtypes and devices of the inputs against the network.
    pub fn check_inputs(&self, x_t: &Tensor, t: &Tensor, cond: &Condition) -> Result<(), NetError> {
        let shape = |m: String| Err(NetError::Shape(m));
        let xs = x_t.size();
        if xs.len() != 3 {
            return shape(format!("x_t must be [B, H, C], got {xs:?}"));
        }
        let (b, h, c) = (xs[0], xs[1], xs[2]);
        if c != self.cfg.transition_dim as i64 {
            return shape(format!(
                "x_t has {c} channels, the network {} (transition_dim)",
                self.cfg.transition_dim
            ));
        }
        let factor = self.cfg.horizon_factor() as i64;
        if h == 0 || h % factor != 0 {
            return shape(format!(
                "horizon {h} of x_t is not a positive multiple of {factor} (2^(levels-1))"
            ));
        }
        let ws = &self.final_conv.ws;
        if x_t.kind() != ws.kind() || x_t.device() != ws.device() {
            return shape(format!(
                "x_t is {:?} on {:?}, the network's parameters {:?} on {:?}",
                x_t.kind(),
                x_t.device(),
                ws.kind(),
                ws.device()
            ));
        }
        if t.size() != [b] {
            return shape(format!("t must be [B] = [{b}], got {:?}", t.size()));
        }
        let n = self.cfg.n_objectives as i64;
        for (name, tensor) in [("preference", &cond.preference), ("value", &cond.value)] {
            if tensor.size() != [b, n] {
                return shape(format!(
                    "cond.{name} must be [B, n_objectives] = [{b}, {n}], got {:?}",
                    tensor.size()
                ));
            }
        }
        if cond.value_mask.size() != [b] {
            return shape(format!(
                "cond.value_mask must be [B] = [{b}], got {:?}",
                cond.value_mask.size()
            ));
        }
        Ok(())
    }

    /// [`Self::forward`] after [`Self::check_inputs`].
    pub fn try_forward(
        &self,
        x_t: &Tensor,
        t: &Tensor,
        cond: &Condition,
    ) -> Result<Tensor, NetError> {
        self.check_inputs(x_t, t, cond)?;
        Ok(self.forward(x_t, t, cond))
    }

    /// Predicted noise for `x_t` (`[B, H, C]`) at steps `t` (`[B]`) under `cond`; output `[B, H, C]`.
    /// Does not check shapes (libtorch panics on a mismatch); see [`Self::try_forward`].
    pub fn forward(&self, x_t: &Tensor, t: &Tensor, cond: &Condition) -> Tensor {
        let x = match self.cfg.condition_mode {
            ConditionMode::Ipe => x_t.shallow_clone(),
            ConditionMode::Pc => {
                let (b, h) = (x_t.size()[0], x_t.size()[1]);
                let n = self.cfg.n_objectives as i64;
                let w = cond
                    .preference
                    .to_kind(x_t.kind())
                    .unsqueeze(1)
                    .expand([b, h, n], false);
                Tensor::cat(&[x_t.shallow_clone(), w], 2)
            }
        };
        // Convolutions run over the horizon: [B, H, C] → [B, C, H].
        let mut h = x.permute([0, 2, 1]);
        let emb_act = mish_owned(self.embedding(t, cond));

        let mut skips = Vec::with_capacity(self.down.len());
        for level in &self.down {
            h = level.res0.forward(&h, &emb_act);
            h = level.res1.forward(&h, &emb_act);
            skips.push(h.shallow_clone());
            if let Some(down) = &level.downsample {
                h = h.apply(down);
            }
        }
        for block in &self.mid {
            h = block.forward(&h, &emb_act);
        }
        for level in &self.up {
            let skip = skips
                .pop()
                .expect("one skip per down level, one fewer up level");
            h = Tensor::cat(&[h, skip], 1);
            h = level.res0.forward(&h, &emb_act);
            h = level.res1.forward(&h, &emb_act);
            h = level.upsample.forward(&h);
        }
        let out = self.final_conv.forward(&self.final_block.forward(&h));
        // Back to [B, H, C]; made contiguous (a copy of B·H·C floats, negligible next to the
        // convolutions) so callers can `view`, save or hand the result to FFI without surprises.
        out.permute([0, 2, 1]).contiguous()
    }

    /// The joint condition embedding `[B, dim + condition.dim()]` (before the blocks' Mish +
    /// Linear): the diffusion-step embedding and the condition encoder's, mixed by `cond_mlp`.
    pub fn embedding(&self, t: &Tensor, cond: &Condition) -> Tensor {
        let kind = self.final_conv.ws.kind();
        // One concatenation of [step, condition parts], as before the encoder was a part.
        let mut parts = Vec::with_capacity(3);
        parts.push(
            self.time_mlp
                .forward(&sinusoidal_embedding(t, self.cfg.dim as i64, kind)),
        );
        self.condition.push_parts(cond, &mut parts);
        self.cond_mlp.forward(&Tensor::cat(&parts, 1))
    }
}

impl<E: ConditionEncoder> Denoiser for TemporalUnet<E> {
    /// The U-Net has no dropout or batch statistics, so `train` has no effect.
    ///
    /// # Panics
    /// If the inputs do not match the network (see [`TemporalUnet::check_inputs`]); the message
    /// says which input is wrong.
    fn denoise(&self, x_t: &Tensor, t: &Tensor, cond: &Condition, _train: bool) -> Tensor {
        self.try_forward(x_t, t, cond)
            .unwrap_or_else(|e| panic!("TemporalUnet::denoise: {e}"))
    }
}

/// DD's SinusoidalPosEmb: `[sin(t·f_k), cos(t·f_k)]` with `f_k = exp(−k·ln 10000 / (half−1))`,
/// `k = 0..half`, `half = dim/2`. `t` holds (integer) diffusion step indices.
pub fn sinusoidal_embedding(t: &Tensor, dim: i64, kind: Kind) -> Tensor {
    let half = dim / 2;
    let scale = 10000f64.ln() / (half - 1) as f64;
    let freqs = (Tensor::arange(half, (Kind::Float, t.device())) * -scale).exp();
    let args = t.to_kind(Kind::Float).unsqueeze(1) * freqs.unsqueeze(0);
    Tensor::cat(&[args.sin(), args.cos()], 1).to_kind(kind)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    /// The trimmed convolution against libtorch's full one, values and weight gradients, for
    /// every short length and a few kernel sizes (and one length where nothing is trimmed).
    #[test]
    fn same_conv1d_equals_the_padded_convolution() {
        tch::manual_seed(3);
        for k in [3i64, 5, 7] {
            for len in 1..=(k / 2 + 1) {
                let vs = nn::VarStore::new(Device::Cpu);
                let conv = layers::conv1d(vs.root() / "c", 6, 4, k, 1, k / 2);
                let x = Tensor::randn([5, 6, len], (Kind::Float, Device::Cpu));
                let full = x.apply(&conv);
                let trimmed = same_conv1d(&conv, &x);
                assert_eq!(trimmed.size(), full.size(), "k {k} len {len}");
                assert!(
                    trimmed.allclose(&full, 1e-5, 1e-6, false),
                    "k {k} len {len}: max |Δ| {}",
                    (&trimmed - &full).abs().max().double_value(&[])
                );
                // Gradient of a random projection of the output.
                let r = full.randn_like();
                let grad = |y: Tensor| {
                    let loss = (y * &r).sum(Kind::Float);
                    Tensor::run_backward(&[loss], &[&conv.ws], false, false).remove(0)
                };
                let (gf, gt) = (grad(full.shallow_clone()), grad(trimmed));
                assert!(
                    gt.allclose(&gf, 1e-5, 1e-5, false),
                    "k {k} len {len}: weight gradients differ"
                );
            }
        }
    }
}
