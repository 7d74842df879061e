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
//! - [`memory`]: counts checked against the memory available before they are allocated.

pub mod config;
pub mod grid;
pub mod io;
pub mod markdown;
pub mod memory;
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

/// The one-line message of an error and its sources, joined by ": " as `anyhow`'s `{:#}`
/// joins them, but without repeating a source whose text the message above it already
/// contains (many errors here print their cause inside their own message). The command line
/// and the Python package print errors with it.
pub fn error_message(error: &(dyn std::error::Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(s) = source {
        let part = s.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = s.source();
    }
    text
}

#[cfg(test)]
mod error_message_tests {
    #[derive(Debug)]
    struct Layer(&'static str, Option<Box<Layer>>);
    impl std::fmt::Display for Layer {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }
    impl std::error::Error for Layer {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            self.1.as_deref().map(|l| l as _)
        }
    }

    #[test]
    fn sources_are_joined_once() {
        let io = Layer("No such file (os error 2)", None);
        let read = Layer(
            "reading x.pkl: No such file (os error 2)",
            Some(Box::new(io)),
        );
        let top = Layer("cannot load", Some(Box::new(read)));
        assert_eq!(
            super::error_message(&top),
            "cannot load: reading x.pkl: No such file (os error 2)"
        );
    }
}
