//! The one error type of this crate.
//!
//! Every public function validates its input up front and reports the first
//! problem it finds with enough context (which argument, which row, which
//! coordinate) to locate it in a results file, instead of panicking or
//! silently producing a NaN metric.

/// Everything that can be wrong with the input of a metric.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// The first point (or the reference point of an empty set) has no
    /// coordinates, so there is no objective space to measure in.
    #[error("{what}: points have zero dimensions (need at least one objective)")]
    ZeroDimension {
        /// Which argument, e.g. `"points"` or `"reference"`.
        what: &'static str,
    },
    /// A point has a different number of coordinates than the others.
    #[error("{what}[{index}] has {got} coordinates, expected {expected}")]
    DimensionMismatch {
        /// Which argument, e.g. `"points"` or `"eval_returns"`.
        what: &'static str,
        /// Row index of the offending point.
        index: usize,
        /// Dimension fixed by the first point (or by a companion argument).
        expected: usize,
        /// Dimension of the offending point.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{what}[{index}][{coordinate}] is not finite ({value})")]
    NonFinite {
        /// Which argument, e.g. `"points"`.
        what: &'static str,
        /// Row index of the offending point.
        index: usize,
        /// Coordinate (objective) index inside that point.
        coordinate: usize,
        /// The offending value.
        value: f64,
    },
    /// The reference point does not have the dimension of the points.
    #[error("reference point has {got} coordinates, but the points have {expected}")]
    ReferenceLength {
        /// Dimension of the points.
        expected: usize,
        /// Length of the reference point.
        got: usize,
    },
    /// A metric of finite inputs came out infinite or NaN: the values are too large for
    /// `f64` (a hypervolume multiplies coordinates together).
    #[error("the {metric} is {value}: it overflows 64-bit floats; rescale the returns (divide them by a constant) and compute it again")]
    NotRepresentable {
        /// Which metric, e.g. `"hypervolume"`.
        metric: &'static str,
        /// What came out.
        value: f64,
    },
    /// A coordinate of the reference point is NaN or infinite.
    #[error("reference[{coordinate}] is not finite ({value})")]
    NonFiniteReference {
        /// Coordinate index inside the reference point.
        coordinate: usize,
        /// The offending value.
        value: f64,
    },
    /// Two arguments that must be parallel arrays have different lengths.
    #[error("{what}: lengths differ ({left} vs {right})")]
    LengthMismatch {
        /// Which pair of arguments, e.g. `"eval_prefs vs eval_returns"`.
        what: &'static str,
        /// Length of the first argument of the pair.
        left: usize,
        /// Length of the second argument of the pair.
        right: usize,
    },
    /// Return mismatch needs at least one reference trajectory to match
    /// evaluated preferences against.
    #[error("the reference set is empty but {n_eval} evaluated preferences need a match")]
    EmptyReferenceSet {
        /// Number of evaluated preferences that could not be matched.
        n_eval: usize,
    },
    /// A metric that is undefined on an empty set got one (the expected utility of no
    /// points or over no weights, the IGD against an empty reference front, the utility
    /// against an empty front, the maximum utility loss of an empty set).
    #[error("{what} is empty: the {metric} needs at least one")]
    Empty {
        /// Which argument, e.g. `"weights"` or `"reference_front"`.
        what: &'static str,
        /// Which metric, e.g. `"expected utility"`.
        metric: &'static str,
    },
    /// A utility weight (or a preference used as one) has a negative coordinate (weights
    /// are non-negative, as on the preference simplex).
    #[error("{what}[{index}][{coordinate}] is negative ({value}); utility weights must be >= 0")]
    NegativeWeight {
        /// Which argument, e.g. `"weights"` or `"preferences"`.
        what: &'static str,
        /// Row index of the offending weight vector.
        index: usize,
        /// Coordinate (objective) index inside it.
        coordinate: usize,
        /// The offending value.
        value: f64,
    },
}

/// `value` of `metric`, or [`MetricsError::NotRepresentable`] when it is not finite.
pub(crate) fn representable(metric: &'static str, value: f64) -> Result<f64, MetricsError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(MetricsError::NotRepresentable { metric, value })
    }
}
