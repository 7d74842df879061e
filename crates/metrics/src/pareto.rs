//! Strict Pareto filtering (maximisation).
//!
//! `q` dominates `p` iff `q >= p` in every coordinate and `q > p` in at least
//! one. All dimensions share one preprocessing step: sort the points
//! lexicographically in *descending* order and collapse exact duplicates into
//! groups. Among distinct values sorted that way, a point can only be
//! dominated by a point that comes *before* it, and weak dominance (`>=`
//! everywhere) already implies strict dominance. That turns the filter into a
//! single sweep:
//!
//! * d = 1: only the first group survives;
//! * d = 2: a running maximum of the second coordinate, O(n log n);
//! * d = 3: a `BTreeMap` staircase of the (y, z) projections seen so far,
//!   O(n log n);
//! * d >= 4: compare against the surviving points only, O(n · front).

use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::ops::Range;

use crate::flat::{self, Flat};
use crate::front3::Front3;
use crate::MetricsError;

/// Total order on validated (finite, -0.0-free) values, for sorting and
/// `BTreeMap` keys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Key(pub f64);

impl Eq for Key {}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Result of the shared sweep: `order` is the lexicographically descending
/// order of all rows (ties broken by ascending row index, so the first member
/// of a duplicate group is its smallest index); `fronts` lists, as ranges into
/// `order`, the duplicate groups whose value is non-dominated.
pub(crate) struct Groups {
    pub order: Vec<usize>,
    pub fronts: Vec<Range<usize>>,
}

impl Groups {
    /// One representative (smallest index) per non-dominated value.
    pub fn representatives(&self) -> Vec<usize> {
        self.fronts.iter().map(|g| self.order[g.start]).collect()
    }

    /// Every row whose value is non-dominated, duplicates included.
    pub fn all_members(&self) -> Vec<usize> {
        self.fronts
            .iter()
            .flat_map(|g| self.order[g.clone()].iter().copied())
            .collect()
    }
}

fn lex_desc(a: &[f64], b: &[f64]) -> Ordering {
    for (x, y) in a.iter().zip(b) {
        match y.total_cmp(x) {
            Ordering::Equal => {}
            o => return o,
        }
    }
    Ordering::Equal
}

pub(crate) fn nondominated_groups(points: &Flat) -> Groups {
    let n = points.n();
    let d = points.d;
    let mut order: Vec<usize> = (0..n).collect();
    if n == 0 || d == 0 {
        return Groups {
            order,
            fronts: Vec::new(),
        };
    }
    order.sort_unstable_by(|&a, &b| lex_desc(points.row(a), points.row(b)).then(a.cmp(&b)));

    // Duplicate groups are contiguous after the sort.
    let mut groups: Vec<Range<usize>> = Vec::new();
    let mut start = 0;
    for k in 1..=n {
        if k == n || points.row(order[k]) != points.row(order[start]) {
            groups.push(start..k);
            start = k;
        }
    }

    let rep = |g: &Range<usize>| points.row(order[g.start]);
    let fronts: Vec<Range<usize>> = match d {
        1 => groups.into_iter().take(1).collect(),
        2 => {
            let mut best_y = f64::NEG_INFINITY;
            groups
                .into_iter()
                .filter(|g| {
                    let y = rep(g)[1];
                    // Every earlier group has x >= ours; one with y >= ours
                    // dominates us (values are distinct).
                    let keep = y > best_y;
                    best_y = best_y.max(y);
                    keep
                })
                .collect()
        }
        3 => {
            // Staircase of the maximal (y, z) projections of all processed
            // points: keys y ascending, values z strictly descending.
            let mut stairs: BTreeMap<Key, f64> = BTreeMap::new();
            groups
                .into_iter()
                .filter(|g| {
                    let r = rep(g);
                    let (y, z) = (r[1], r[2]);
                    // Among entries with key >= y the smallest key carries the
                    // largest z, so one lookup answers "is (y, z) covered?".
                    if let Some((_, &zz)) = stairs.range(Key(y)..).next() {
                        if zz >= z {
                            return false;
                        }
                    }
                    // Drop the entries our projection now covers; they sit
                    // contiguously just below y.
                    while let Some((&k, &zz)) = stairs.range(..=Key(y)).next_back() {
                        if zz <= z {
                            stairs.remove(&k);
                        } else {
                            break;
                        }
                    }
                    stairs.insert(Key(y), z);
                    true
                })
                .collect()
        }
        4 => {
            // Every earlier group is lexicographically greater, so its first
            // coordinate is >= ours: a group is dominated iff an earlier one
            // is >= in the other three, which the non-dominated set of the
            // earlier groups' (y, z, w) answers.
            let mut seen = Front3::default();
            groups
                .into_iter()
                .filter(|g| {
                    let r = rep(g);
                    let tail = [r[1], r[2], r[3]];
                    let keep = !seen.weakly_dominates(tail);
                    if keep {
                        seen.add(tail);
                    }
                    keep
                })
                .collect()
        }
        _ => {
            // As for 4: only the last d - 1 coordinates need comparing. The
            // kept values are copied into one contiguous buffer because this
            // scan is the whole cost on large fronts (O(n · |front|)).
            let mut kept: Vec<Range<usize>> = Vec::new();
            let mut kept_tails: Vec<f64> = Vec::new();
            for g in groups {
                let tail = &rep(&g)[1..];
                let dominated = kept_tails
                    .chunks_exact(d - 1)
                    .any(|k| k.iter().zip(tail).all(|(a, b)| a >= b));
                if !dominated {
                    kept_tails.extend_from_slice(tail);
                    kept.push(g);
                }
            }
            kept
        }
    };
    Groups { order, fronts }
}

/// Indices (ascending) of the strictly non-dominated points, maximising every
/// coordinate.
///
/// `q` dominates `p` iff `q >= p` in every coordinate and `q > p` in at least
/// one. Exact duplicates of a non-dominated value are reported once, by their
/// first index (`0.0` and `-0.0` count as equal).
///
/// This function never fails: the dimension is taken from the first point and
/// rows with another length or with a NaN/infinite coordinate are ignored
/// (never returned, never dominating). Use [`try_non_dominated`] to get an
/// error for such input instead.
///
/// Runs in O(n log n) for 1 to 3 objectives, O(n · m) for 4 (m: the points whose
/// last three coordinates no earlier point's dominate, usually far fewer than the
/// front) and O(n · |front|) above.
pub fn non_dominated<P: AsRef<[f64]>>(points: &[P]) -> Vec<usize> {
    let (flat, original) = flat::lenient(points);
    let mut out: Vec<usize> = nondominated_groups(&flat)
        .representatives()
        .into_iter()
        .map(|i| original[i])
        .collect();
    out.sort_unstable();
    out
}

/// Like [`non_dominated`], but rejects ragged, zero-dimensional or non-finite
/// input with a [`MetricsError`] instead of skipping those rows.
pub fn try_non_dominated<P: AsRef<[f64]>>(points: &[P]) -> Result<Vec<usize>, MetricsError> {
    let flat = flat::validate("points", points, None)?;
    let mut out = nondominated_groups(&flat).representatives();
    out.sort_unstable();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staircase_2d_keeps_all() {
        let pts = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]];
        assert_eq!(non_dominated(&pts), vec![0, 1, 2]);
    }

    #[test]
    fn duplicates_kept_once_first_index() {
        let pts = [
            [1.0, 1.0],
            [2.0, 2.0],
            [0.5, 3.0],
            [2.0, 2.0],
            [-0.0, 3.0],
            [0.0, 3.0],
        ];
        // (0.5,3) dominates (0,3); the two (2,2) collapse onto index 1.
        assert_eq!(non_dominated(&pts), vec![1, 2]);
        let pts = [[0.0, 3.0], [2.0, 2.0], [-0.0, 3.0]];
        assert_eq!(non_dominated(&pts), vec![0, 1]);
    }

    #[test]
    fn weak_ties_are_dominated() {
        // Same x, larger y dominates; same (x, y), larger z dominates.
        assert_eq!(non_dominated(&[[1.0, 1.0], [1.0, 2.0]]), vec![1]);
        assert_eq!(non_dominated(&[[1.0, 2.0, 3.0], [1.0, 2.0, 4.0]]), vec![1]);
        assert_eq!(
            non_dominated(&[[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 5.0]]),
            vec![1]
        );
    }

    #[test]
    fn one_dimension_and_empty() {
        assert_eq!(non_dominated(&[[1.0], [3.0], [2.0], [3.0]]), vec![1]);
        let empty: [[f64; 2]; 0] = [];
        assert!(non_dominated(&empty).is_empty());
        assert!(non_dominated(&[Vec::<f64>::new()]).is_empty());
    }

    #[test]
    fn lenient_skips_bad_rows_strict_reports_them() {
        let pts = vec![
            vec![1.0, 1.0],
            vec![5.0],
            vec![f64::NAN, 9.0],
            vec![0.0, 2.0],
        ];
        assert_eq!(non_dominated(&pts), vec![0, 3]);
        assert_eq!(
            try_non_dominated(&pts),
            Err(MetricsError::DimensionMismatch {
                what: "points",
                index: 1,
                expected: 2,
                got: 1
            })
        );
        let pts = vec![vec![1.0, 1.0], vec![2.0, f64::INFINITY]];
        assert!(matches!(
            try_non_dominated(&pts),
            Err(MetricsError::NonFinite {
                index: 1,
                coordinate: 1,
                ..
            })
        ));
    }
}
