//! The indicators morl-baselines logs for a multi-policy front besides the hypervolume:
//! expected utility (EUM), inverted generational distance (IGD) and cardinality.
//!
//! Definitions, as in morl-baselines (`morl_baselines/common/performance_indicators.py`
//! and `log_all_multi_policy_metrics` in `morl_baselines/common/evaluation.py`):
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
//!   [`crate::non_dominated`] returns), not the points themselves.
//!
//! morl-baselines computes all three on that filtered front; [`multi_policy_metrics`]
//! does the same in one call. For EUM this changes nothing (with non-negative weights a
//! dominated point never scores above the point dominating it); for IGD it does: a
//! dominated point can lie closer to a reference point than any front point, and it is
//! left out.
//!
//! Differences from the Python code, all on input it does not define: an empty front, an
//! empty weight set or an empty reference front is an error here (numpy's `max` of an
//! empty array raises, `mean` of none is NaN, pymoo's IGD of an empty estimate is 0), and
//! weights must be non-negative (the definition's equality with the filtered front's EUM
//! needs it; every weight set morl-baselines uses lies on the simplex).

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
    let weights = validate_weights(weights, points.d)?;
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
    let weights = validate_weights(weights, all.d)?;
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

fn validate_weights<W: AsRef<[f64]>>(weights: &[W], d: usize) -> Result<Flat, MetricsError> {
    if weights.is_empty() {
        return Err(MetricsError::Empty {
            what: "weights",
            metric: "expected utility",
        });
    }
    let w = flat::validate("weights", weights, Some(d))?;
    for index in 0..w.n() {
        if let Some((coordinate, &value)) = w.row(index).iter().enumerate().find(|(_, v)| **v < 0.0)
        {
            return Err(MetricsError::NegativeWeight {
                index,
                coordinate,
                value,
            });
        }
    }
    Ok(w)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Both sets validated and non-empty, of equal dimension.
fn eum(points: &Flat, weights: &Flat) -> f64 {
    let total: f64 = (0..weights.n())
        .map(|k| {
            let w = weights.row(k);
            (0..points.n())
                .map(|i| dot(w, points.row(i)))
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .sum();
    total / weights.n() as f64
}

/// Both sets validated and non-empty, of equal dimension.
fn igd_flat(reference: &Flat, points: &Flat) -> f64 {
    let total: f64 = (0..reference.n())
        .map(|r| {
            let a = reference.row(r);
            (0..points.n())
                .map(|i| {
                    a.iter()
                        .zip(points.row(i))
                        .map(|(x, y)| (x - y) * (x - y))
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum();
    total / reference.n() as f64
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
    }
}
