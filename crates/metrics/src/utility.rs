//! Utility-based indicators: those morl-baselines logs for a multi-policy front besides
//! the hypervolume (expected utility (EUM), inverted generational distance (IGD),
//! cardinality, maximum utility loss (MUL)), and the utility of every evaluated
//! preference against a reference front.
//!
//! Definitions, as in morl-baselines (`morl_baselines/common/performance_indicators.py`
//! and `log_all_multi_policy_metrics` in `morl_baselines/common/evaluation.py`, version
//! 1.3.0):
//!
//! * [`expected_utility`]: the mean over the weights `w` of `max_p w · p`
//!   (`expected_utility(front, weights_set, utility=np.dot)`);
//! * [`igd`]: the mean over the points `r` of the *reference* front of the smallest
//!   Euclidean distance `‖r − p‖₂` to a point `p` of the estimate (`igd(known_front,
//!   current_estimate)`, which is pymoo's unnormalised `IGD(known_front)(current_estimate)`);
//! * [`cardinality`]: the number of points of the front. morl-baselines passes it the
//!   *filtered* front, `filter_pareto_dominated(current_front)`, which keeps the strictly
//!   non-dominated points with duplicates removed; so does [`cardinality`], which counts
//!   the distinct strictly non-dominated values of the points given (what
//!   [`crate::non_dominated`] returns), not the points themselves;
//! * [`maximum_utility_loss`]: the largest, over the weights `w`, of
//!   `max_{r ∈ reference_set} w · r − max_{p ∈ front} w · p`
//!   (`maximum_utility_loss(front, reference_set, weights_set, utility=np.dot)`). The
//!   function filters nothing itself; `log_all_multi_policy_metrics` passes it the
//!   filtered front, which gives the same value (see below).
//!
//! morl-baselines computes all of them on that filtered front; [`multi_policy_metrics`]
//! does the same for EUM, cardinality and IGD in one call. For EUM and MUL this changes
//! nothing (with non-negative weights a dominated point never scores above the point
//! dominating it); for IGD it does: a dominated point can lie closer to a reference point
//! than any front point, and it is left out.
//!
//! # Utility per preference
//!
//! [`utility_per_preference`] is ours, not morl-baselines': for an evaluated preference ω
//! with achieved return vector G(ω), a reference front F (a set of return vectors) and
//! the HV reference point z of the task,
//!
//! ```text
//! U(ω) = ω · (G(ω) − z) / max_{p ∈ F} ω · (p − z)
//! ```
//!
//! U = 1 means the agent does as well for ω as the best point of F does; for the D4MORL
//! tasks z = 0 and F is the training data's non-dominated returns, so U = 1 is as well
//! as the best trajectory of its data. Shifting by z makes U meaningful where returns are
//! negative (MO-LQR, reference (−350, −400)). U(ω) is **undefined** (`None`) where the
//! denominator is ≤ 0 or not finite: no point of F is above z in the direction ω.
//! [`utility_summary`] summarises the defined values of one evaluation seed: mean, 10th
//! percentile (numpy's `np.percentile(U, 10)`, linear interpolation), minimum and the
//! shares below 0.9 and 0.5. Where EUM averages the best utility of the *whole* set over
//! the weights, U scores each preference's own return, so it shows a planner that fails
//! at some preferences even when another preference's return would have served them.
//!
//! Differences from the Python code, all on input it does not define: an empty front, an
//! empty weight set or an empty reference front is an error here (numpy's `max` of an
//! empty array raises, `mean` of none is NaN, pymoo's IGD of an empty estimate is 0), and
//! weights must be non-negative (the definition's equality with the filtered front's EUM
//! and MUL needs it; every weight set morl-baselines uses lies on the simplex).

use serde::{Deserialize, Serialize};

use crate::flat::{self, Flat};
use crate::pareto::nondominated_groups;
use crate::MetricsError;

/// Expected utility (EUM) of `points` over `weights`: the mean over the weights `w` of
/// `max_p w · p`, the utility of the best point for a user with linear utility `w`
/// (morl-baselines' `expected_utility` with its default `utility=np.dot`; Zintgraf et
/// al., 2015). Higher is better.
///
/// The weights may be any non-negative vectors with one entry per objective; the result
/// depends on them, so report which set was used. This crate's callers use a uniform
/// simplex lattice, `{w : w_i = k_i / (L − 1), Σ k_i = L − 1}`, e.g. the evaluated
/// preference grid. Dominated points and duplicates are allowed and change nothing.
///
/// # Errors
/// [`MetricsError`] if `points` or `weights` is empty, either is ragged, zero-dimensional
/// or non-finite, a weight has another dimension than the points or a negative
/// coordinate, or the result overflows `f64`.
///
/// ```
/// // w = (1, 0): best 3; w = (0.5, 0.5): best 2; w = (0, 1): best 3 → mean 8/3.
/// let pts = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]];
/// let w = [[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]];
/// let eum = diffmorl_metrics::expected_utility(&pts, &w).unwrap();
/// assert!((eum - 8.0 / 3.0).abs() < 1e-15);
/// ```
pub fn expected_utility<P: AsRef<[f64]>, W: AsRef<[f64]>>(
    points: &[P],
    weights: &[W],
) -> Result<f64, MetricsError> {
    let points = non_empty("points", "expected utility", points)?;
    let weights = validate_weights(weights, points.d, "expected utility")?;
    crate::error::representable("expected utility", eum(&points, &weights))
}

/// Inverted generational distance (IGD) of `points` against `reference_front`: the mean,
/// over the points `r` of the reference front, of the smallest Euclidean distance from
/// `r` to a point of `points` (morl-baselines' `igd(known_front, current_estimate)`,
/// i.e. pymoo's `IGD(known_front)` without normalisation). Lower is better; 0 when every
/// reference point is among `points`.
///
/// Every point given counts, dominated ones included; morl-baselines passes the
/// non-dominated points of the evaluated front, as [`multi_policy_metrics`] does.
///
/// # Errors
/// [`MetricsError`] if either set is empty, ragged, zero-dimensional or non-finite, the
/// points have another dimension than the reference front, or the result overflows
/// `f64`.
///
/// ```
/// // (0, 2) is 1 away from (1, 2); (2, 0) is √2 away from (1, 1).
/// let front = [[0.0, 2.0], [2.0, 0.0]];
/// let igd = diffmorl_metrics::igd(&front, &[[1.0, 2.0], [1.0, 1.0]]).unwrap();
/// assert!((igd - (1.0 + 2f64.sqrt()) / 2.0).abs() < 1e-15);
/// ```
pub fn igd<R: AsRef<[f64]>, P: AsRef<[f64]>>(
    reference_front: &[R],
    points: &[P],
) -> Result<f64, MetricsError> {
    let reference = non_empty("reference_front", "IGD", reference_front)?;
    if points.is_empty() {
        return Err(MetricsError::Empty {
            what: "points",
            metric: "IGD",
        });
    }
    let points = flat::validate("points", points, Some(reference.d))?;
    crate::error::representable("IGD", igd_flat(&reference, &points))
}

/// Cardinality of the front of `points`: the number of distinct strictly non-dominated
/// values among them (morl-baselines' `cardinality(filter_pareto_dominated(front))`,
/// duplicates removed). Equal to `non_dominated(points).len()` for valid input; 0 for
/// an empty set. Higher is better (more distinct trade-offs).
///
/// # Errors
/// [`MetricsError`] if the points are ragged, zero-dimensional or non-finite.
///
/// ```
/// // (1, 1) is dominated and the second (2, 2) is a duplicate.
/// let pts = [[1.0, 3.0], [2.0, 2.0], [1.0, 1.0], [2.0, 2.0]];
/// assert_eq!(diffmorl_metrics::cardinality(&pts).unwrap(), 2);
/// ```
pub fn cardinality<P: AsRef<[f64]>>(points: &[P]) -> Result<usize, MetricsError> {
    Ok(crate::try_non_dominated(points)?.len())
}

/// EUM, cardinality and (given a reference front) IGD of one evaluated point set, each
/// computed as morl-baselines' `log_all_multi_policy_metrics` does: on the distinct
/// strictly non-dominated points (see the [module](self) docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultiPolicyMetrics {
    /// [`expected_utility`] over the weights given.
    pub eum: f64,
    /// [`cardinality`].
    pub cardinality: usize,
    /// [`igd`] of the non-dominated points against the reference front; `None` without
    /// a reference front.
    pub igd: Option<f64>,
}

/// [`MultiPolicyMetrics`] of `points`: EUM over `weights`, cardinality, and IGD against
/// `reference_front` when one is given, all on the distinct strictly non-dominated
/// points of `points` (as morl-baselines computes them).
///
/// # Errors
/// As [`expected_utility`], [`igd`] and [`cardinality`]; in particular an empty point set
/// or weight set.
pub fn multi_policy_metrics<P, W, R>(
    points: &[P],
    weights: &[W],
    reference_front: Option<&[R]>,
) -> Result<MultiPolicyMetrics, MetricsError>
where
    P: AsRef<[f64]>,
    W: AsRef<[f64]>,
    R: AsRef<[f64]>,
{
    let all = non_empty("points", "expected utility", points)?;
    let weights = validate_weights(weights, all.d, "expected utility")?;
    let mut front = Flat::new(all.d);
    for i in nondominated_groups(&all).representatives() {
        front.push(all.row(i));
    }
    let igd = match reference_front {
        Some(r) => {
            let reference = non_empty("reference_front", "IGD", r)?;
            if reference.d != front.d {
                return Err(MetricsError::DimensionMismatch {
                    what: "points",
                    index: 0,
                    expected: reference.d,
                    got: front.d,
                });
            }
            Some(crate::error::representable(
                "IGD",
                igd_flat(&reference, &front),
            )?)
        }
        None => None,
    };
    Ok(MultiPolicyMetrics {
        eum: crate::error::representable("expected utility", eum(&front, &weights))?,
        cardinality: front.n(),
        igd,
    })
}

/// Maximum utility loss (MUL) of `front` against `reference_set` over `weights`: the
/// largest, over the weights `w`, of `max_{r ∈ reference_set} w · r − max_{p ∈ front} w · p`,
/// what a user with linear utility `w` loses by choosing from `front` instead of from the
/// reference set (morl-baselines' `maximum_utility_loss(front, reference_set, weights_set)`
/// with its default `utility=np.dot`; Zintgraf et al., 2015). Lower is better; 0 when the
/// front contains the reference set's best point for every weight, negative when the front
/// beats the reference set for every weight (a reference set that is not the true front,
/// such as the training data's returns).
///
/// Like morl-baselines' function it filters neither set; dominated points and duplicates
/// change nothing (the weights are non-negative), so this equals its value on the filtered
/// front that `log_all_multi_policy_metrics` passes. A shift of both sets by the same
/// vector changes nothing either, so no reference point is needed.
///
/// # Errors
/// [`MetricsError`] if any of the three sets is empty, ragged, zero-dimensional or
/// non-finite, the reference set or a weight has another dimension than the front, a
/// weight has a negative coordinate, or the result overflows `f64`.
///
/// ```
/// // w = (1, 0): the reference reaches 4, the front 3 → loss 1; w = (0, 1): 4 vs 4 → 0.
/// let front = [[3.0, 1.0], [0.0, 4.0]];
/// let reference = [[4.0, 0.0], [0.0, 4.0]];
/// let w = [[1.0, 0.0], [0.0, 1.0]];
/// let mul = diffmorl_metrics::maximum_utility_loss(&front, &reference, &w).unwrap();
/// assert_eq!(mul, 1.0);
/// ```
pub fn maximum_utility_loss<P, R, W>(
    front: &[P],
    reference_set: &[R],
    weights: &[W],
) -> Result<f64, MetricsError>
where
    P: AsRef<[f64]>,
    R: AsRef<[f64]>,
    W: AsRef<[f64]>,
{
    const METRIC: &str = "maximum utility loss";
    let front = non_empty("front", METRIC, front)?;
    if reference_set.is_empty() {
        return Err(MetricsError::Empty {
            what: "reference_set",
            metric: METRIC,
        });
    }
    let reference = flat::validate("reference_set", reference_set, Some(front.d))?;
    let weights = validate_weights(weights, front.d, METRIC)?;
    let loss = (0..weights.n())
        .map(|k| {
            let w = weights.row(k);
            best(w, &reference) - best(w, &front)
        })
        .fold(f64::NEG_INFINITY, f64::max);
    crate::error::representable(METRIC, loss)
}

/// The utility U(ω) of every evaluated preference (same order as `preferences`):
///
/// ```text
/// U(ω) = ω · (G(ω) − z) / max_{p ∈ F} ω · (p − z)
/// ```
///
/// with G(ω) the matching row of `returns`, F = `front` and z = `reference` (the task's HV
/// reference point; the origin for the D4MORL tasks). U = 1: the return is as good for ω
/// as the best point of the front; U can exceed 1 where the return beats every point of
/// the front for ω. Higher is better. See the [module](self) docs.
///
/// `None` where U is undefined: the denominator is ≤ 0 or not finite (no point of the
/// front lies above z in the direction ω). The front may hold dominated points and
/// duplicates; they change nothing, as the preferences are non-negative.
///
/// # Errors
/// [`MetricsError`] if `preferences` and `returns` differ in length, the front is empty,
/// any set is ragged, zero-dimensional or non-finite, a preference or return has another
/// dimension than the front, the reference point has another length or is not finite, a
/// preference has a negative coordinate, or a numerator or quotient overflows `f64`.
/// No preferences give an empty vector.
///
/// ```
/// use diffmorl_metrics::utility_per_preference;
/// let front = [[4.0, 0.0], [2.0, 2.0], [0.0, 4.0]];
/// let prefs = [[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]];
/// // The best of the front for each ω is 4, 2 and 4.
/// let returns = [[2.0, 1.0], [2.0, 2.0], [1.0, 0.0]];
/// let u = utility_per_preference(&prefs, &returns, &front, &[0.0, 0.0]).unwrap();
/// assert_eq!(u, vec![Some(0.5), Some(1.0), Some(0.0)]);
/// // With z = (1, 1): (2−1)/(4−1) at ω = (1, 0); (1·0.5 + 1·0.5)/(1) at (0.5, 0.5) …
/// let u = utility_per_preference(&prefs, &returns, &front, &[1.0, 1.0]).unwrap();
/// assert_eq!(u, vec![Some(1.0 / 3.0), Some(1.0), Some(-1.0 / 3.0)]);
/// // … and undefined where no point of the front is above z in the direction ω.
/// let u = utility_per_preference(&prefs, &returns, &front, &[5.0, 0.0]).unwrap();
/// assert_eq!(u[0], None);
/// ```
pub fn utility_per_preference<W, G, F>(
    preferences: &[W],
    returns: &[G],
    front: &[F],
    reference: &[f64],
) -> Result<Vec<Option<f64>>, MetricsError>
where
    W: AsRef<[f64]>,
    G: AsRef<[f64]>,
    F: AsRef<[f64]>,
{
    const METRIC: &str = "utility";
    if preferences.len() != returns.len() {
        return Err(MetricsError::LengthMismatch {
            what: "preferences vs returns",
            left: preferences.len(),
            right: returns.len(),
        });
    }
    let front = non_empty("front", METRIC, front)?;
    let d = flat::check_reference(reference, front.d)?;
    let prefs = flat::validate("preferences", preferences, Some(d))?;
    non_negative("preferences", &prefs)?;
    let returns = flat::validate("returns", returns, Some(d))?;
    // The front shifted by z once, not once per preference.
    let mut shifted = Flat::new(d);
    let mut row = vec![0.0; d];
    for i in 0..front.n() {
        for ((r, p), z) in row.iter_mut().zip(front.row(i)).zip(reference) {
            *r = p - z;
        }
        shifted.push(&row);
    }
    (0..prefs.n())
        .map(|i| {
            let w = prefs.row(i);
            let denominator = best(w, &shifted);
            if !(denominator.is_finite() && denominator > 0.0) {
                return Ok(None);
            }
            let numerator: f64 = w
                .iter()
                .zip(returns.row(i))
                .zip(reference)
                .map(|((w, g), z)| w * (g - z))
                .sum();
            let u = crate::error::representable(METRIC, numerator)? / denominator;
            crate::error::representable(METRIC, u).map(Some)
        })
        .collect()
}

/// The summary of one evaluation seed's utilities ([`utility_per_preference`]), over the
/// preferences where U is defined.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UtilitySummary {
    /// Mean U.
    pub mean: f64,
    /// The 10th percentile of U, with numpy's default linear interpolation
    /// (`np.percentile(U, 10)`): how well the planner does at its worst 10 % of
    /// preferences.
    pub p10: f64,
    /// The smallest U.
    pub min: f64,
    /// The share of the preferences (with U defined) where U < 0.9.
    pub share_below_0_9: f64,
    /// The share of the preferences (with U defined) where U < 0.5.
    pub share_below_0_5: f64,
    /// The number of preferences with U defined, which the statistics above are over.
    pub defined: usize,
    /// The number of preferences with U undefined, left out of them.
    pub undefined: usize,
}

/// [`UtilitySummary`] of `utilities` (one seed's [`utility_per_preference`]); `None` and
/// non-finite values count as undefined and are left out. `None` if no value is defined.
///
/// ```
/// use diffmorl_metrics::utility_summary;
/// let u = [Some(1.0), Some(0.2), None, Some(0.8), Some(0.6), Some(1.0)];
/// let s = utility_summary(&u).unwrap();
/// assert_eq!((s.defined, s.undefined), (5, 1));
/// assert!((s.mean - 0.72).abs() < 1e-15);
/// // np.percentile([0.2, 0.6, 0.8, 1, 1], 10): index 0.4, 0.2 + 0.4 · (0.6 − 0.2) = 0.36.
/// assert!((s.p10 - 0.36).abs() < 1e-15);
/// assert_eq!((s.min, s.share_below_0_9, s.share_below_0_5), (0.2, 0.6, 0.2));
/// assert_eq!(utility_summary(&[None]), None);
/// ```
pub fn utility_summary(utilities: &[Option<f64>]) -> Option<UtilitySummary> {
    let mut values: Vec<f64> = utilities
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    // Summed in the preferences' order, as numpy's mean of the array would (for short
    // arrays, bit for bit).
    let mean = values.iter().sum::<f64>() / n;
    values.sort_by(f64::total_cmp);
    let share = |limit: f64| values.iter().filter(|&&v| v < limit).count() as f64 / n;
    Some(UtilitySummary {
        mean,
        p10: percentile_linear(&values, 10.0),
        min: values[0],
        share_below_0_9: share(0.9),
        share_below_0_5: share(0.5),
        defined: values.len(),
        undefined: utilities.len() - values.len(),
    })
}

/// `np.percentile(sorted, q)` with numpy's default method (`"linear"`) on ascending,
/// finite, non-empty `sorted`, computed as numpy does so that the values agree to the
/// last bit: the virtual index `(n − 1) · q/100` between the neighbours `a ≤ b`, with
/// numpy's `_lerp` (`a + (b − a)·t`, or `b − (b − a)·(1 − t)` for `t ≥ 0.5`).
fn percentile_linear(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let index = (n - 1) as f64 * (q / 100.0);
    let below = index.floor();
    let t = index - below;
    let lo = (below as usize).min(n - 1);
    let (a, b) = (sorted[lo], sorted[(lo + 1).min(n - 1)]);
    let diff = b - a;
    if t >= 0.5 {
        b - diff * (1.0 - t)
    } else {
        a + diff * t
    }
}

/// Validated `points`, refusing an empty set (`metric` names what needs a point).
fn non_empty<P: AsRef<[f64]>>(
    what: &'static str,
    metric: &'static str,
    points: &[P],
) -> Result<Flat, MetricsError> {
    if points.is_empty() {
        return Err(MetricsError::Empty { what, metric });
    }
    flat::validate(what, points, None)
}

/// Validated non-empty, non-negative `weights` of dimension `d` (`metric` names what
/// needs a weight).
fn validate_weights<W: AsRef<[f64]>>(
    weights: &[W],
    d: usize,
    metric: &'static str,
) -> Result<Flat, MetricsError> {
    if weights.is_empty() {
        return Err(MetricsError::Empty {
            what: "weights",
            metric,
        });
    }
    let w = flat::validate("weights", weights, Some(d))?;
    non_negative("weights", &w)?;
    Ok(w)
}

/// Refuses a negative coordinate: utility weights lie on the simplex, and only there does
/// the best point of a set lie on its non-dominated front.
fn non_negative(what: &'static str, w: &Flat) -> Result<(), MetricsError> {
    for index in 0..w.n() {
        if let Some((coordinate, &value)) = w.row(index).iter().enumerate().find(|(_, v)| **v < 0.0)
        {
            return Err(MetricsError::NegativeWeight {
                what,
                index,
                coordinate,
                value,
            });
        }
    }
    Ok(())
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `max_p w · p` over the (validated, non-empty) `points`.
fn best(w: &[f64], points: &Flat) -> f64 {
    (0..points.n())
        .map(|i| dot(w, points.row(i)))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Both sets validated and non-empty, of equal dimension.
fn eum(points: &Flat, weights: &Flat) -> f64 {
    let total: f64 = (0..weights.n()).map(|k| best(weights.row(k), points)).sum();
    total / weights.n() as f64
}

/// Both sets validated and non-empty, of equal dimension. Squared distances beyond
/// `f64::MAX` (coordinates around 1e155 and up) are measured again on a scale where they
/// fit, so that an IGD that fits in a double is never reported as infinite; results that
/// do not overflow are computed exactly as before.
fn igd_flat(reference: &Flat, points: &Flat) -> f64 {
    let distances: Vec<f64> = (0..reference.n())
        .map(|r| {
            let a = reference.row(r);
            let squared = (0..points.n())
                .map(|i| {
                    a.iter()
                        .zip(points.row(i))
                        .map(|(x, y)| (x - y) * (x - y))
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min);
            if squared.is_finite() {
                squared.sqrt()
            } else {
                (0..points.n())
                    .map(|i| scaled_distance(a, points.row(i)))
                    .fold(f64::INFINITY, f64::min)
            }
        })
        .collect();
    let n = reference.n() as f64;
    let mean = distances.iter().sum::<f64>() / n;
    if mean.is_finite() {
        mean
    } else {
        distances.iter().map(|d| d / n).sum()
    }
}

/// The Euclidean distance of `a` and `b` computed on the scale of their largest
/// coordinate difference (no overflow of the squares).
fn scaled_distance(a: &[f64], b: &[f64]) -> f64 {
    let diffs: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let scale = diffs.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    scale
        * diffs
            .iter()
            .map(|d| (d / scale) * (d / scale))
            .sum::<f64>()
            .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eum_by_hand() {
        let pts = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]];
        // w = (0.25, 0.75): 2.5, 2, 1.5 → 2.5; w = (0.75, 0.25): 2.5.
        let w = [[0.25, 0.75], [0.75, 0.25]];
        assert_eq!(expected_utility(&pts, &w).unwrap(), 2.5);
        // Dominated points and duplicates change nothing.
        let more = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [0.0, 0.0], [2.0, 2.0]];
        assert_eq!(expected_utility(&more, &w).unwrap(), 2.5);
        // Negative returns: the best of (−1, −2) and (−3, 0) at w = (1, 0) is −1.
        assert_eq!(
            expected_utility(&[[-1.0, -2.0], [-3.0, 0.0]], &[[1.0, 0.0]]).unwrap(),
            -1.0
        );
    }

    /// A front at 1e200 against points at the origin: the squared distances overflow, the
    /// IGD itself (about 1.41e200) does not.
    #[test]
    fn igd_of_fronts_far_from_the_points_fits_in_a_double() {
        let igd = igd(&[[1e200, 1e200], [2e200, 0.0]], &[[0.0, 0.0]]).unwrap();
        let want = (2f64.sqrt() * 1e200 + 2e200) / 2.0;
        assert!((igd / want - 1.0).abs() < 1e-14, "{igd} vs {want}");
        // Coordinates whose differences overflow themselves stay an error.
        assert!(super::igd(&[[1.7e308, 0.0]], &[[-1.7e308, 0.0]]).is_err());
    }

    #[test]
    fn igd_by_hand() {
        let front = [[0.0, 2.0], [2.0, 0.0]];
        assert_eq!(igd(&front, &front).unwrap(), 0.0);
        // A single point at (1, 1): both are √2 away.
        assert!((igd(&front, &[[1.0, 1.0]]).unwrap() - 2f64.sqrt()).abs() < 1e-15);
        // The estimate's extra points cost nothing; the reference's do.
        assert_eq!(
            igd(&front, &[[0.0, 2.0], [2.0, 0.0], [5.0, 5.0]]).unwrap(),
            0.0
        );
        assert_eq!(igd(&[[0.0, 2.0]], &[[0.0, 2.0], [9.0, 9.0]]).unwrap(), 0.0);
        assert_eq!(igd(&[[0.0, 0.0], [3.0, 4.0]], &[[0.0, 0.0]]).unwrap(), 2.5);
    }

    #[test]
    fn multi_policy_metrics_use_the_filtered_front() {
        // (0.5, 1.5) is dominated by (1, 2) but is the reference point itself; the
        // second (1, 2) is a duplicate.
        let pts = [[1.0, 2.0], [2.0, 0.5], [0.5, 1.5], [1.0, 2.0]];
        let reference = [[0.5, 1.5]];
        let w = [[1.0, 0.0], [0.0, 1.0]];
        let m = multi_policy_metrics(&pts, &w, Some(&reference[..])).unwrap();
        assert_eq!(m.cardinality, 2);
        // Over all points the IGD would be 0; over the front it is ‖(0.5, 0.5)‖.
        assert_eq!(igd(&reference, &pts).unwrap(), 0.0);
        assert!((m.igd.unwrap() - 0.5f64.hypot(0.5)).abs() < 1e-15);
        assert_eq!(m.eum, expected_utility(&pts, &w).unwrap());
        assert_eq!(m.eum, 2.0);
        let none: Option<&[[f64; 2]]> = None;
        assert_eq!(multi_policy_metrics(&pts, &w, none).unwrap().igd, None);
    }

    #[test]
    fn maximum_utility_loss_by_hand() {
        let reference = [[4.0, 0.0], [3.0, 3.0], [0.0, 4.0]];
        let w = [[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]];
        // The reference's best: 4, 3, 4. A front of (2, 2) reaches 2, 2, 2: losses 2, 1, 2.
        assert_eq!(
            maximum_utility_loss(&[[2.0, 2.0]], &reference, &w).unwrap(),
            2.0
        );
        // The reference itself loses nothing; dominated points and duplicates in either
        // set change nothing.
        assert_eq!(
            maximum_utility_loss(&reference, &reference, &w).unwrap(),
            0.0
        );
        let with_dominated = [[4.0, 0.0], [3.0, 3.0], [1.0, 1.0], [0.0, 4.0], [3.0, 3.0]];
        assert_eq!(
            maximum_utility_loss(&with_dominated, &reference, &w).unwrap(),
            0.0
        );
        assert_eq!(
            maximum_utility_loss(&[[2.0, 2.0]], &with_dominated, &w).unwrap(),
            2.0
        );
        // The largest loss, not the mean: only ω = (0.5, 0.5) loses (3 − 2.5).
        let front = [[4.0, 0.0], [2.5, 2.5], [0.0, 4.0]];
        assert_eq!(maximum_utility_loss(&front, &reference, &w).unwrap(), 0.5);
        // A front beyond the reference set for every weight: a negative loss (−1 at every
        // weight).
        let beyond = [[5.0, 0.0], [4.0, 4.0], [0.0, 5.0]];
        assert_eq!(maximum_utility_loss(&beyond, &reference, &w).unwrap(), -1.0);
        // A shift of both sets changes nothing (no reference point is needed).
        let shift = |s: &[[f64; 2]]| -> Vec<[f64; 2]> {
            s.iter().map(|p| [p[0] - 350.0, p[1] - 400.0]).collect()
        };
        assert_eq!(
            maximum_utility_loss(&shift(&front), &shift(&reference), &w).unwrap(),
            0.5
        );
    }

    #[test]
    fn utility_by_hand() {
        let front = [[4.0, 0.0], [3.0, 3.0], [0.0, 4.0], [1.0, 1.0]];
        let prefs = [[1.0, 0.0], [0.5, 0.5], [0.25, 0.75], [0.0, 1.0]];
        let returns = [[2.0, 0.0], [3.0, 3.0], [0.0, 4.0], [1.0, 5.0]];
        let u = utility_per_preference(&prefs, &returns, &front, &[0.0, 0.0]).unwrap();
        // ω = (0.25, 0.75): the front's best is (3, 3) with 3, the return scores 3 too;
        // ω = (0, 1): 5 against the front's 4.
        assert_eq!(u, vec![Some(0.5), Some(1.0), Some(1.0), Some(1.25)]);
        // MO-LQR-like negative returns with the reference point below them: the shift
        // matters. Front (−100, −300), (−300, −100); z = (−350, −400).
        let front = [[-100.0, -300.0], [-300.0, -100.0]];
        let z = [-350.0, -400.0];
        let prefs = [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]];
        let returns = [[-225.0, -350.0], [-200.0, -400.0], [-200.0, -200.0]];
        let u = utility_per_preference(&prefs, &returns, &front, &z).unwrap();
        // (−225 + 350) / (−100 + 350) = 0.5; (−400 + 400) / (−100 + 400) = 0;
        // (75 + 100) / max(125 + 50, 25 + 150) = 1.
        assert_eq!(u, vec![Some(0.5), Some(0.0), Some(1.0)]);
        // Without the shift (z = 0) every denominator is negative and U undefined, where
        // the bare ratio −225 / −100 would claim 2.25 at ω = (1, 0).
        let unshifted = utility_per_preference(&prefs, &returns, &front, &[0.0, 0.0]).unwrap();
        assert_eq!(unshifted, vec![None, None, None]);
        // Undefined where the front is not above z in the direction ω: here at ω = (1, 0)
        // the best is exactly z (denominator 0), at (0, 1) below it.
        let u = utility_per_preference(
            &[[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]],
            &[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]],
            &[[0.0, -1.0]],
            &[0.0, 0.0],
        )
        .unwrap();
        assert_eq!(u, vec![None, None, None]);
        let u = utility_per_preference(
            &[[1.0, 0.0], [0.0, 1.0]],
            &[[1.0, 1.0], [1.0, 1.0]],
            &[[2.0, 0.0]],
            &[0.0, 0.0],
        )
        .unwrap();
        assert_eq!(u, vec![Some(0.5), None]);
        // No preferences: nothing to score.
        let none: [[f64; 2]; 0] = [];
        assert_eq!(
            utility_per_preference(&none, &none, &[[1.0, 1.0]], &[0.0, 0.0]).unwrap(),
            Vec::<Option<f64>>::new()
        );
    }

    #[test]
    fn utility_summary_by_hand() {
        // Ten values 0.0, 0.1, …, 0.9 in shuffled order: p10 at index 0.9, between 0.0 and
        // 0.1 → 0.09 (numpy's `b − (b − a)(1 − t)` branch, t ≥ 0.5).
        let u: Vec<Option<f64>> = [3, 0, 9, 5, 1, 8, 2, 7, 4, 6]
            .iter()
            .map(|&k| Some(f64::from(k) / 10.0))
            .collect();
        let s = utility_summary(&u).unwrap();
        assert!((s.p10 - 0.09).abs() < 1e-15, "{s:?}");
        assert!((s.mean - 0.45).abs() < 1e-15);
        assert_eq!(s.min, 0.0);
        // Below 0.9: 0.0 … 0.8 (nine of ten); below 0.5: 0.0 … 0.4.
        assert_eq!((s.share_below_0_9, s.share_below_0_5), (0.9, 0.5));
        assert_eq!((s.defined, s.undefined), (10, 0));
        // 0.9 itself is not below 0.9; undefined values (None, NaN) are left out.
        let s = utility_summary(&[Some(0.9), None, Some(f64::NAN), Some(0.5)]).unwrap();
        assert_eq!((s.share_below_0_9, s.share_below_0_5), (0.5, 0.0));
        assert_eq!((s.defined, s.undefined), (2, 2));
        // numpy: np.percentile([0.5, 0.9], 10) = 0.5 + 0.1 · 0.4.
        assert!((s.p10 - 0.54).abs() < 1e-15);
        // One value is every statistic.
        let s = utility_summary(&[Some(0.7)]).unwrap();
        assert_eq!((s.mean, s.p10, s.min), (0.7, 0.7, 0.7));
        assert_eq!(utility_summary(&[]), None);
        assert_eq!(utility_summary(&[None, Some(f64::INFINITY)]), None);
    }

    #[test]
    fn bad_input_is_named() {
        let pts = [[1.0, 2.0]];
        let empty: [[f64; 2]; 0] = [];
        assert_eq!(
            expected_utility(&empty, &[[1.0, 0.0]]),
            Err(MetricsError::Empty {
                what: "points",
                metric: "expected utility"
            })
        );
        assert_eq!(
            expected_utility(&pts, &empty),
            Err(MetricsError::Empty {
                what: "weights",
                metric: "expected utility"
            })
        );
        assert_eq!(
            expected_utility(&pts, &[vec![0.5, 0.5], vec![1.0]]),
            Err(MetricsError::DimensionMismatch {
                what: "weights",
                index: 1,
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            expected_utility(&pts, &[[0.5, 0.5], [1.5, -0.5]]),
            Err(MetricsError::NegativeWeight {
                what: "weights",
                index: 1,
                coordinate: 1,
                value: -0.5
            })
        );
        assert!(matches!(
            expected_utility(&pts, &[[f64::NAN, 1.0]]),
            Err(MetricsError::NonFinite {
                what: "weights",
                index: 0,
                coordinate: 0,
                ..
            })
        ));
        assert_eq!(
            igd(&empty, &pts),
            Err(MetricsError::Empty {
                what: "reference_front",
                metric: "IGD"
            })
        );
        assert_eq!(
            igd(&pts, &empty),
            Err(MetricsError::Empty {
                what: "points",
                metric: "IGD"
            })
        );
        assert_eq!(
            igd(&pts, &[[1.0, 2.0, 3.0]]),
            Err(MetricsError::DimensionMismatch {
                what: "points",
                index: 0,
                expected: 2,
                got: 3
            })
        );
        assert!(matches!(
            igd(&[vec![1.0, 2.0], vec![f64::INFINITY, 0.0]], &pts),
            Err(MetricsError::NonFinite {
                what: "reference_front",
                index: 1,
                coordinate: 0,
                ..
            })
        ));
        assert!(matches!(
            multi_policy_metrics(&pts, &[[1.0, 0.0]], Some(&[[1.0, 2.0, 3.0]][..])),
            Err(MetricsError::DimensionMismatch {
                what: "points",
                expected: 3,
                got: 2,
                ..
            })
        ));
        assert_eq!(cardinality(&empty).unwrap(), 0);
        assert!(cardinality(&[vec![1.0], vec![1.0, 2.0]]).is_err());
        let z = [0.0, 0.0];
        assert_eq!(
            utility_per_preference(&[[1.0, 0.0]], &empty, &pts, &z),
            Err(MetricsError::LengthMismatch {
                what: "preferences vs returns",
                left: 1,
                right: 0
            })
        );
        assert_eq!(
            utility_per_preference(&[[1.0, 0.0]], &pts, &empty, &z),
            Err(MetricsError::Empty {
                what: "front",
                metric: "utility"
            })
        );
        assert_eq!(
            utility_per_preference(&[[1.0, 0.0]], &pts, &pts, &[0.0]),
            Err(MetricsError::ReferenceLength {
                expected: 2,
                got: 1
            })
        );
        assert!(matches!(
            utility_per_preference(&[[1.0, 0.0]], &pts, &pts, &[f64::NAN, 0.0]),
            Err(MetricsError::NonFiniteReference { coordinate: 0, .. })
        ));
        assert_eq!(
            utility_per_preference(&[vec![1.0, 0.0, 0.0]], &pts, &pts, &z),
            Err(MetricsError::DimensionMismatch {
                what: "preferences",
                index: 0,
                expected: 2,
                got: 3
            })
        );
        assert_eq!(
            utility_per_preference(&[[1.5, -0.5]], &pts, &pts, &z),
            Err(MetricsError::NegativeWeight {
                what: "preferences",
                index: 0,
                coordinate: 1,
                value: -0.5
            })
        );
        assert!(matches!(
            utility_per_preference(&[[1.0, 0.0]], &[[f64::NAN, 0.0]], &pts, &z),
            Err(MetricsError::NonFinite {
                what: "returns",
                index: 0,
                coordinate: 0,
                ..
            })
        ));
        assert!(matches!(
            utility_per_preference(&[[1.0, 0.0]], &pts, &[[f64::INFINITY, 0.0]], &z),
            Err(MetricsError::NonFinite { what: "front", .. })
        ));
        let w = [[1.0, 0.0]];
        assert_eq!(
            maximum_utility_loss(&empty, &pts, &w),
            Err(MetricsError::Empty {
                what: "front",
                metric: "maximum utility loss"
            })
        );
        assert_eq!(
            maximum_utility_loss(&pts, &empty, &w),
            Err(MetricsError::Empty {
                what: "reference_set",
                metric: "maximum utility loss"
            })
        );
        assert_eq!(
            maximum_utility_loss(&pts, &pts, &empty),
            Err(MetricsError::Empty {
                what: "weights",
                metric: "maximum utility loss"
            })
        );
        assert_eq!(
            maximum_utility_loss(&pts, &[[1.0, 2.0, 3.0]], &w),
            Err(MetricsError::DimensionMismatch {
                what: "reference_set",
                index: 0,
                expected: 2,
                got: 3
            })
        );
        assert!(matches!(
            maximum_utility_loss(&pts, &pts, &[[-1.0, 2.0]]),
            Err(MetricsError::NegativeWeight {
                what: "weights",
                ..
            })
        ));
        // Overflow is refused, not returned as infinity.
        let huge = [[1e308, 1e308]];
        assert!(matches!(
            expected_utility(&huge, &[[1.0, 1.0]]),
            Err(MetricsError::NotRepresentable { .. })
        ));
        assert!(matches!(
            igd(&huge, &[[-1e308, -1e308]]),
            Err(MetricsError::NotRepresentable { .. })
        ));
        assert!(matches!(
            maximum_utility_loss(&[[-1e308, -1e308]], &huge, &[[1.0, 1.0]]),
            Err(MetricsError::NotRepresentable { .. })
        ));
        // A numerator that overflows is refused; a denominator that does leaves U undefined.
        assert!(matches!(
            utility_per_preference(&[[1.0, 1.0]], &huge, &[[1.0, 1.0]], &z),
            Err(MetricsError::NotRepresentable {
                metric: "utility",
                ..
            })
        ));
        assert_eq!(
            utility_per_preference(&[[1.0, 1.0]], &[[1.0, 1.0]], &huge, &z),
            Ok(vec![None])
        );
    }
}
