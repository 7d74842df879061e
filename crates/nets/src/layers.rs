//! Layer constructors with PyTorch's default initialisation.
//!
//! `tch`'s defaults differ from PyTorch's: Kaiming-uniform with the ReLU gain (bound √(6/fan_in),
//! about 2.4× PyTorch's 1/√fan_in) and zero conv biases. Decision Diffuser was tuned with PyTorch's
//! defaults, and `benchmarks/pytorch_unet.py` mirrors this network, so every layer here draws
//! weights and biases from U(−1/√fan_in, 1/√fan_in) exactly as `torch.nn` does.

use tch::nn;

/// U(−1/√fan_in, 1/√fan_in), PyTorch's `kaiming_uniform_(a=√5)` for weights and its bias rule.
fn torch_uniform(fan_in: i64) -> nn::Init {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    nn::Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// `torch.nn.Linear(i, o)`.
pub(crate) fn linear(vs: nn::Path, i: i64, o: i64) -> nn::Linear {
    let init = torch_uniform(i);
    nn::linear(
        vs,
        i,
        o,
        nn::LinearConfig {
            ws_init: init,
            bs_init: Some(init),
            bias: true,
        },
    )
}

/// `torch.nn.Conv1d(i, o, k, stride, padding)`.
pub(crate) fn conv1d(
    vs: nn::Path,
    i: i64,
    o: i64,
    k: i64,
    stride: i64,
    padding: i64,
) -> nn::Conv1D {
    let init = torch_uniform(i * k);
    let cfg = nn::ConvConfig {
        stride,
        padding,
        ws_init: init,
        bs_init: init,
        ..Default::default()
    };
    nn::conv1d(vs, i, o, k, cfg)
}

/// `torch.nn.ConvTranspose1d(i, o, k, stride, padding)`.
pub(crate) fn conv_transpose1d(
    vs: nn::Path,
    i: i64,
    o: i64,
    k: i64,
    stride: i64,
    padding: i64,
) -> nn::ConvTranspose1D {
    // PyTorch computes fan_in of a transposed conv from weight.size(1) * k, i.e. the *output*
    // channels (weight layout [in, out, k]); follow it so both implementations match.
    let init = torch_uniform(o * k);
    let cfg = nn::ConvTransposeConfig {
        stride,
        padding,
        ws_init: init,
        bs_init: init,
        ..Default::default()
    };
    nn::conv_transpose1d(vs, i, o, k, cfg)
}

/// `torch.nn.GroupNorm(groups, channels)` (weight 1, bias 0, eps 1e-5).
pub(crate) fn group_norm(vs: nn::Path, groups: i64, channels: i64) -> nn::GroupNorm {
    nn::group_norm(vs, groups, channels, Default::default())
}
