//! Weight initialisations of the reference implementations, as `tch` linear layers: the
//! networks ported from PyTorch code initialise the way their sources do, so that a fresh
//! network has the same distribution of weights (and, where a test pins it, the same
//! outputs) as the original.

use tch::nn;

/// `nn.init.xavier_uniform_` for a `[fan_out, fan_in]` weight.
pub fn xavier(fan_in: i64, fan_out: i64) -> nn::Init {
    let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    nn::Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// A linear layer `i → o` with weights from `ws_init` and zero biases.
pub fn linear(p: nn::Path, i: i64, o: i64, ws_init: nn::Init) -> nn::Linear {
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
pub fn torch_linear(p: nn::Path, i: i64, o: i64) -> nn::Linear {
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

/// GPT-2's initialisation of a transformer's linear layers: N(0, 0.02²) weights, zero
/// biases.
pub fn gpt2_linear(p: nn::Path, i: i64, o: i64) -> nn::Linear {
    linear(
        p,
        i,
        o,
        nn::Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        },
    )
}
