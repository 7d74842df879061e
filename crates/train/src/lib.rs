//! The training harness every method of diffmorl shares, in the shape of burn-train's
//! `TrainStep` / `Learner`: the algorithm supplies its optimisation step and the weights
//! that go into a checkpoint; this crate owns the rest.
//!
//! - [`checkpoint`]: the run directory (`config.json`, `checkpoint.safetensors`,
//!   `train_log.csv` and its JSON-lines twin `train_log.jsonl`), atomic checkpoints, `--resume` checks, the loss log and progress;
//! - [`learner`]: the one training loop ([`learner::fit`]) over a [`learner::TrainStep`],
//!   and [`learner::restore`], the resume head (live weights, Adam moments, loss history);
//! - [`run`]: opening a run for training ([`run::start_run`]: the `--resume` checks and
//!   `config.json`) and a trained run for use ([`run::load_run`]), for every method's
//!   metadata ([`run::RunMeta`], over its [`run::MethodConfig`]);
//! - [`settings`]: [`TrainSettings`] and [`DataSettings`], the schedule and the data
//!   settings every method's configuration nests (`train`, `data`), checked once;
//! - [`error`]: [`MethodError`], the one error type of every method.
#![warn(missing_docs)]

pub mod checkpoint;
pub mod error;
pub mod learner;
pub mod run;
pub mod settings;
pub mod testing;

pub use error::MethodError;
pub use learner::{fit, restore, AdamRef, Diverged, Schedule, TrainStep, Weights};
pub use run::{
    in_temporary_run, load_run, start_run, MethodConfig, NoExtra, RunMeta, TrainRequest,
};
pub use settings::{DataSettings, TrainSettings};
