//! Shared foundations of diffmorl.
//!
//! Everything here is about the *preference space* (the probability simplex that a
//! multi-objective agent is conditioned on) plus the two pieces of plumbing that every
//! later stage needs: deterministic seed streams and safe file output.
//!
//! - [`preference`]: validation of preference vectors ω (finite, non-negative, sum to 1).
//! - [`grid`]: the evaluation grids of the paper's §5.1 ([`PreferenceGrid`]).
//! - [`sampler`]: the D4MORL preference samplers uniform / wide / narrow ([`PreferenceSampler`]).
//! - [`region`]: preference-lacking regions (unions of L1 balls) and the
//!   in-distribution / interpolation / extrapolation classification ([`PreferenceRegion`]).
//! - [`seed`]: one master seed → independent, reproducible streams ([`SeedStream`]).
//! - [`io`]: atomic writes (temp + rename) that never silently overwrite ([`write_atomic`]).
//! - [`markdown`]: the one Markdown table formatter ([`markdown::Table`]).

pub mod config;
pub mod grid;
pub mod io;
pub mod markdown;
pub mod preference;
pub mod region;
pub mod sampler;
pub mod seed;
pub mod tensorfile;

pub use grid::PreferenceGrid;
pub use io::{write_atomic, OverwritePolicy};
pub use preference::{validate_preference, PreferenceError, PREF_SUM_TOLERANCE};
pub use region::{L1Ball, LackingRegion, PreferenceKind, PreferenceRegion};
pub use sampler::{PreferenceBounds, PreferenceSampler, SamplerKind};
pub use seed::SeedStream;
