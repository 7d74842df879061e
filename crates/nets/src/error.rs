//! Errors of this crate.

/// What can go wrong when building or calling a network.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// A configuration field has a value the network cannot be built with.
    #[error("invalid network config: {field}: {reason}")]
    InvalidConfig {
        /// The offending field (as named in the config struct).
        field: &'static str,
        /// Why the value is rejected and what would be accepted.
        reason: String,
    },
    /// The horizon cannot be halved by every down-sampling level of the U-Net (the skip
    /// connections would then have lengths that do not match on the way up).
    #[error(
        "horizon {horizon} must be divisible by {factor} (2^(levels-1) for {levels} levels of dim_mults)"
    )]
    HorizonNotDivisible {
        /// The horizon that was asked for.
        horizon: usize,
        /// Number of resolution levels (`dim_mults.len()`).
        levels: usize,
        /// `2^(levels-1)`.
        factor: usize,
    },
    /// A layer would have a channel count that GroupNorm cannot split into equal groups.
    #[error("{channels} channels at {location} are not divisible into {groups} GroupNorm groups")]
    GroupNormChannels {
        /// Channel count of the layer.
        channels: usize,
        /// Number of GroupNorm groups.
        groups: usize,
        /// Which layer, e.g. `level 1 (dim * dim_mults[1])`.
        location: String,
    },
    /// The network's parameters alone would not fit in the memory this machine has free.
    #[error(
        "the network would have {parameters} parameters, {gib:.1} GiB for weights, gradients, \
         Adam moments and the average, but {available_gib:.1} GiB of memory is available; \
         lower dim or dim_mults"
    )]
    TooLarge {
        /// Parameters the configuration asks for.
        parameters: u64,
        /// Memory training would need for them (GiB).
        gib: f64,
        /// Memory available now (GiB).
        available_gib: f64,
    },
    /// Inputs given to a network do not have the shapes or dtypes it was built for.
    #[error("bad network input: {0}")]
    Shape(String),
    /// An error reported by libtorch.
    #[error(transparent)]
    Torch(#[from] tch::TchError),
}
