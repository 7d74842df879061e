//! Producing offline multi-objective datasets by running environments:
//!
//! - collected from any behaviour policy on any environment ([`collect()`]), in memory or
//!   written while it is produced, in bounded memory ([`collect_to_file`], through
//!   [`diffmorl_data::stream`]);
//! - D4MORL's datasets regenerated and replayed with PGMORL's behaviour policies
//!   ([`pgmorl`]).
//!
//! What is produced is a [`diffmorl_data::Dataset`] or its file; training reads it through
//! `diffmorl-data` alone.
#![warn(missing_docs)]

pub mod collect;
pub mod pgmorl;

pub use collect::{behaviour_dataset, collect, collect_to_file, CollectConfig};
