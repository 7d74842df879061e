//! One-call summary of a front, as written to a run's results files.

use serde::{Deserialize, Serialize};

use crate::{hypervolume_with_progress, sparsity_with_reference, try_non_dominated, MetricsError};

/// Hypervolume, sparsity and point counts of one evaluated point set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrontSummary {
    /// Exact hypervolume w.r.t. the reference ([`crate::hypervolume`]).
    pub hv: f64,
    /// PEDA-compatible sparsity with points below the same reference dropped
    /// ([`sparsity_with_reference`]).
    pub sp: f64,
    /// Number of input points (all of them, before any filtering).
    pub n_points: usize,
    /// Number of distinct strictly non-dominated values among *all* points
    /// ([`crate::non_dominated`]; points below the reference are not
    /// dropped and duplicates count once).
    pub n_nondominated: usize,
}

/// Computes a [`FrontSummary`] of `points` with respect to `reference`
/// (PEDA's evaluation, which the paper's §5.1 follows, uses the origin).
///
/// # Errors
/// As [`crate::hypervolume`]: ragged, zero-dimensional or non-finite points, or a bad
/// reference.
pub fn summarize<P: AsRef<[f64]>>(
    points: &[P],
    reference: &[f64],
) -> Result<FrontSummary, MetricsError> {
    summarize_with_progress(points, reference, &mut |_, _| {})
}

/// [`summarize`], reporting the hypervolume sweep's progress as
/// [`hypervolume_with_progress`] does (the part that takes long on large
/// fronts of 4 or more objectives).
///
/// # Errors
/// As [`summarize`].
pub fn summarize_with_progress<P: AsRef<[f64]>>(
    points: &[P],
    reference: &[f64],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FrontSummary, MetricsError> {
    Ok(FrontSummary {
        hv: hypervolume_with_progress(points, reference, progress)?,
        sp: sparsity_with_reference(points, reference)?,
        n_points: points.len(),
        n_nondominated: try_non_dominated(points)?.len(),
    })
}
