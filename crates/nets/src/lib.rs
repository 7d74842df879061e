//! Neural networks of diffmorl (on libtorch through `tch`).
//!
//! * [`TemporalUnet`] (built from a [`UnetConfig`]): the Decision-Diffuser temporal U-Net with
//!   DiffMORL's condition path (diffusion-step, independent preference and return encoders),
//!   implementing [`Denoiser`] for the diffusion crate.
//! * [`Dit1d`](dit::Dit1d) (built from a [`DitConfig`](dit::DitConfig)): CleanDiffuser's
//!   transformer denoiser over fragments (MODULI's planner).
//! * [`transformer`]: GPT-2's causal block (the Decision Transformer of MODT(P)).
//! * [`InvDynamics`](inverse_dynamics::InvDynamics): the inverse-dynamics MLP
//!   (s_t, s_t+1) → a_t of planners that plan states only.
//! * [`Mlp`] (built from an [`MlpConfig`]): the plain Linear/activation/dropout stack the baselines
//!   (BC, MORvS) use.
//! * [`init`]: the weight initialisations of the reference implementations.
//! * [`activation`]: Mish in one fused in-place pass for inference (planning), where libtorch's
//!   would evaluate three transcendental functions per element.
//! * [`bench`](mod@bench): timing of forward and training steps, shared by the `diffmorl bench` command and the
//!   `bench_unet` example so that Rust and `benchmarks/pytorch_unet.py` measure the same thing.
//!
//! Every layer is created under a named [`tch::nn::Path`], so a [`tch::nn::VarStore`] saved to a
//! `.safetensors` file has stable, readable tensor names (e.g. `down.0.res0.block0.conv.weight`);
//! checkpoints and the PyTorch mirror rely on them (see [`unet`] for the full scheme).
//!
//! (`no_run`: rustdoc does not apply the rpath that `.cargo/config.toml` gives ordinary builds,
//! so a doctest binary cannot find libtorch; `tests/unet.rs::crate_doc_example` runs it.)
//! ```no_run
//! use diffmorl_nets::{Condition, Denoiser, UnetConfig};
//! use tch::{nn, Device, Kind, Tensor};
//!
//! let vs = nn::VarStore::new(Device::Cpu);
//! let cfg = UnetConfig::new(32, 23, 2); // horizon, obs_dim + act_dim, objectives
//! let net = cfg.build(&vs.root())?;
//! let opts = (Kind::Float, Device::Cpu);
//! let x_t = Tensor::randn([4, 32, 23], opts);
//! let t = Tensor::from_slice(&[0i64, 5, 10, 19]);
//! let preference = Tensor::from_slice2(&[[0.2f32, 0.8], [0.5, 0.5], [1.0, 0.0], [0.0, 1.0]]);
//! let cond = Condition {
//!     value: &preference * 0.9,
//!     preference,
//!     value_mask: Tensor::from_slice(&[1.0f32, 1.0, 0.0, 0.0]), // last two: null condition
//!     extra: Vec::new(),
//! };
//! let eps = net.denoise(&x_t, &t, &cond, false);
//! assert_eq!(eps.size(), [4, 32, 23]);
//! # Ok::<(), diffmorl_nets::NetError>(())
//! ```
#![warn(missing_docs)]

pub mod activation;
pub mod bench;
pub mod condition;
pub mod dit;
mod error;
pub mod estimate;
pub mod init;
pub mod inverse_dynamics;
mod layers;
pub mod mlp;
pub mod optim;
pub mod transformer;
pub mod unet;

pub use condition::{Condition, ConditionEncoder, Denoiser};
pub use error::NetError;
pub use mlp::{Activation, Mlp, MlpConfig};
pub use unet::{ConditionMode, TemporalUnet, UnetCondition, UnetConfig};

/// Number of scalar trainable parameters in a var store (what papers call the parameter count).
pub fn num_parameters(vs: &tch::nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

/// Runs `build` (which creates network variables) with libtorch's global generator seeded
/// by `seed`, holding a process-wide lock. libtorch initialises weights from that one
/// global generator, so two networks built at the same time on different threads (tests,
/// parallel experiment cells) would otherwise interleave their draws and get weights that
/// depend on scheduling; under the lock every build sees the same stream.
pub fn with_seeded_init<T>(seed: u64, build: impl FnOnce() -> T) -> T {
    static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(seed as i64);
    build()
}

/// Refuses `parameters` when training them would not fit in the memory available now
/// (`MemAvailable` of `/proc/meminfo`; on systems without it nothing is checked), instead
/// of letting libtorch fail (or panic) on an allocation of that size.
pub fn check_fits_in_memory(parameters: u64) -> Result<(), NetError> {
    let Some(available) = available_memory_bytes() else {
        return Ok(());
    };
    let need = parameters.saturating_mul(diffmorl_core::memory::TRAINED_PARAMETER_BYTES as u64);
    if need > available {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(NetError::TooLarge {
            parameters,
            gib: gib(need),
            available_gib: gib(available),
        });
    }
    Ok(())
}

use diffmorl_core::memory::available_bytes as available_memory_bytes;
