//! The training harness every method of diffmorl shares, in the shape of burn-train's
//! `TrainStep` / `Learner`: the algorithm supplies its optimisation step and the weights
//! that go into a checkpoint; this crate owns the rest.
//!
//! - [`checkpoint`]: the run directory (`config.json`, `checkpoint.safetensors`,
//!   `train_log.csv`), atomic checkpoints, `--resume` checks, the loss log and progress;
//! - [`learner`]: the one training loop ([`learner::fit`]) over a [`learner::TrainStep`],
//!   and [`learner::restore`], the resume head (live weights, Adam moments, loss history).
#![warn(missing_docs)]

pub mod checkpoint;
pub mod learner;

pub use learner::{fit, restore, AdamRef, Diverged, Schedule, TrainStep, Weights};
