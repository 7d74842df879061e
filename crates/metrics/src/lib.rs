//! Multi-objective metrics for diffmorl (the paper's §5.1), all for **maximisation**:
//!
//! * [`non_dominated`]: indices of the strictly non-dominated points,
//!   O(n log n) sweeps for 2 and 3 objectives;
//! * [`hypervolume`] (HV): exact, w.r.t. a reference point (PEDA's: the
//!   origin), points below it dropped; sweeps for 2-D, 3-D and 4-D, slicing above
//!   ([`hypervolume_with_progress`] reports progress on large fronts);
//! * [`sparsity()`] (SP): PGMORL/PEDA sparsity of the strictly non-dominated
//!   points (see the [`sparsity`](mod@sparsity) module for how we follow PEDA);
//! * [`return_mismatch_per_preference`] (RM): L1 distance between each
//!   evaluated return and its target return from the complete expert dataset,
//!   with [`mean_over`] to report it inside a lacking region and over all;
//! * [`spearman_per_objective`] and [`end_distances`]: whether the achieved return
//!   follows the preference, and how far the end preferences land from a known optimum;
//! * [`expected_utility`] (EUM) over a stated weight set, [`igd`] against a reference
//!   front, [`cardinality`] and [`maximum_utility_loss`] (MUL), as morl-baselines defines
//!   them, and [`multi_policy_metrics`] to compute them on the non-dominated points as
//!   morl-baselines does (see the [`utility`](mod@utility) module);
//! * [`utility_per_preference`]: each evaluated preference's utility U(ω) relative to the
//!   best point of a reference front for ω, and [`utility_summary`] of one seed's values
//!   (mean, 10th percentile, minimum, shares below 0.9 and 0.5);
//! * [`summarize`]: HV, SP and counts in one serialisable [`FrontSummary`].
//!
//! Point sets are slices of anything `AsRef<[f64]>` (`Vec<Vec<f64>>`,
//! `[[f64; 3]]`, ...), one row per point. Every fallible function validates
//! its input (equal dimensions, finite values, matching reference) and
//! returns a [`MetricsError`] saying which row and coordinate is wrong; no
//! function panics on any input.
#![warn(missing_docs)]

mod error;
mod flat;
mod following;
mod front3;
mod hypervolume;
mod mismatch;
mod pareto;
pub mod sparsity;
mod summary;
pub mod utility;

pub use error::MetricsError;
pub use following::{end_distances, spearman, spearman_per_objective};
pub use hypervolume::{hypervolume, hypervolume_with_progress};
pub use mismatch::{
    match_reference, mean, mean_over, return_mismatch_per_preference, PREFERENCE_TIE_TOLERANCE,
};
pub use pareto::{non_dominated, try_non_dominated};
pub use sparsity::{sparsity, sparsity_front, sparsity_of_set, sparsity_with_reference};
pub use summary::{summarize, summarize_with_progress, FrontSummary};
pub use utility::{
    cardinality, expected_utility, igd, maximum_utility_loss, multi_policy_metrics,
    utility_per_preference, utility_summary, MultiPolicyMetrics, UtilitySummary,
};
