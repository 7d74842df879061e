//! Exact hypervolume (maximisation).
//!
//! The hypervolume of a set is the Lebesgue measure of the union of the boxes
//! `[reference, p]` over its points. Points with any coordinate below the
//! reference are dropped first (PEDA's convention: reference 0, negative
//! points dropped). PEDA (`modt/utils.py::compute_hypervolume`) calls
//! `InnerHyperVolume(np.zeros(n)).compute(all returns)`; that class is Simon
//! Wessing's Fonseca et al. code as shipped in PGMORL (`morl/hypervolume.py`):
//! it negates the points and keeps exactly those that weakly dominate the
//! reference, so it drops the same points we do, and a point lying *on* the
//! reference in some coordinate is kept and adds zero volume. Unlike that code
//! we do not round the result to 4 decimals.
//!
//! After shifting the reference to the origin:
//!
//! * d = 1: the largest value;
//! * d = 2: sort by x descending and add the strip each point adds above the
//!   running maximum of y, O(n log n);
//! * d = 3: dimension sweep over z (Fonseca et al. 2006, Beume et al. 2009)
//!   with a `BTreeMap` staircase of the (x, y) front whose area is updated
//!   incrementally, O(n log n);
//! * d >= 4: HSO-style slicing along the last objective down to the 3-D
//!   sweep, after removing dominated points at every level. O(n^(d-2) log n)
//!   in the worst case: fine for a few hundred points in 4-D or 5-D.

use std::collections::BTreeMap;
use std::ops::Bound;

use crate::flat::{self, Flat};
use crate::pareto::{nondominated_groups, Key};
use crate::MetricsError;

/// Exact hypervolume dominated by `points` with respect to `reference`,
/// maximising every coordinate.
///
/// Points with any coordinate `< reference` are ignored; dominated points and
/// duplicates are allowed and add nothing. An empty set (or one where every
/// point is dropped) has hypervolume `0`.
///
/// # Errors
/// [`MetricsError`] if the points are ragged, zero-dimensional or non-finite,
/// or if `reference` has the wrong length or a non-finite coordinate.
///
/// ```
/// let hv = diffmorl_metrics::hypervolume(&[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]], &[0.0, 0.0]).unwrap();
/// assert_eq!(hv, 6.0);
/// ```
pub fn hypervolume<P: AsRef<[f64]>>(points: &[P], reference: &[f64]) -> Result<f64, MetricsError> {
    let all = flat::validate("points", points, None)?;
    flat::check_reference(reference, all.d)?;
    let (shifted, _) = flat::above_reference(&all, reference, true);
    crate::error::representable("hypervolume", hv_origin(&shifted))
}

/// Hypervolume of points that are all `>= 0`, reference at the origin.
pub(crate) fn hv_origin(points: &Flat) -> f64 {
    if points.n() == 0 {
        return 0.0;
    }
    match points.d {
        0 => 0.0,
        1 => points.data.iter().copied().fold(0.0, f64::max),
        2 => hv2(points),
        3 => hv3(points),
        _ => hv_slicing(points),
    }
}

fn hv2(points: &Flat) -> f64 {
    let mut xy: Vec<(f64, f64)> = (0..points.n())
        .map(|i| (points.row(i)[0], points.row(i)[1]))
        .collect();
    xy.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(b.1.total_cmp(&a.1)));
    let mut hv = 0.0;
    let mut top = 0.0;
    for (x, y) in xy {
        // Every later point has a smaller x, so what this point adds is
        // exactly the strip [0, x] × (top, y].
        if y > top {
            hv += x * (y - top);
            top = y;
        }
    }
    hv
}

/// Union area of the boxes `[0, x] × [0, y]` of a 2-D front, kept as a
/// staircase: keys x ascending, values y strictly descending.
#[derive(Default)]
struct Staircase {
    steps: BTreeMap<Key, f64>,
    area: f64,
}

impl Staircase {
    /// Adds the box `[0, x] × [0, y]` and updates the area by what it newly
    /// covers. Amortised O(log n): every step is removed at most once.
    fn insert(&mut self, x: f64, y: f64) {
        if let Some((_, &yy)) = self.steps.range(Key(x)..).next() {
            if yy >= y {
                return; // already covered
            }
        }
        // Walk left from x over the steps the new box covers. On
        // (next step's x, previous x] the old cover height is the y of the
        // step just to the right, so the gain there is (y - that height).
        let mut height = self
            .steps
            .range((Bound::Excluded(Key(x)), Bound::Unbounded))
            .next()
            .map_or(0.0, |(_, &h)| h);
        let mut right = x;
        let mut gain = 0.0;
        loop {
            match self.steps.range(..=Key(x)).next_back() {
                Some((&k, &h)) if h <= y => {
                    gain += (right - k.0) * (y - height);
                    height = h;
                    right = k.0;
                    self.steps.remove(&k);
                }
                Some((&k, _)) => {
                    gain += (right - k.0) * (y - height);
                    break;
                }
                None => {
                    gain += right * (y - height);
                    break;
                }
            }
        }
        self.steps.insert(Key(x), y);
        self.area += gain;
    }
}

fn hv3(points: &Flat) -> f64 {
    let mut order: Vec<usize> = (0..points.n()).collect();
    order.sort_unstable_by(|&a, &b| points.row(b)[2].total_cmp(&points.row(a)[2]));
    let mut stairs = Staircase::default();
    let mut volume = 0.0;
    let mut last_z = points.row(order[0])[2];
    for i in order {
        let p = points.row(i);
        // The slab between the previous z level and this one is covered by
        // exactly the (x, y) front of the points above it.
        volume += stairs.area * (last_z - p[2]);
        last_z = p[2];
        stairs.insert(p[0], p[1]);
    }
    volume + stairs.area * last_z
}

fn hv_slicing(points: &Flat) -> f64 {
    let d = points.d;
    // Dropping dominated points first keeps the recursion small; the
    // projections below are filtered again at their own level.
    let front = nondominated_groups(points).representatives();
    let mut order = front;
    order.sort_unstable_by(|&a, &b| points.row(b)[d - 1].total_cmp(&points.row(a)[d - 1]));
    let mut slice = Flat::new(d - 1);
    let mut volume = 0.0;
    for (k, &i) in order.iter().enumerate() {
        let p = points.row(i);
        slice.push(&p[..d - 1]);
        // Between this point's last coordinate and the next lower one, the
        // cross-section is the (d-1)-dimensional union of the first k+1
        // points' projections.
        let next = order.get(k + 1).map_or(0.0, |&j| points.row(j)[d - 1]);
        let height = p[d - 1] - next;
        if height > 0.0 {
            volume += height * hv_origin(&slice);
        }
    }
    volume
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staircase_2d() {
        let pts = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]];
        assert_eq!(hypervolume(&pts, &[0.0, 0.0]).unwrap(), 6.0);
        // Reference (-1, -1): boxes 2×4, 3×3, 4×2; sweep 4·2 + 3·1 + 2·1.
        assert_eq!(hypervolume(&pts, &[-1.0, -1.0]).unwrap(), 13.0);
    }

    #[test]
    fn staircase_area_updates() {
        let mut s = Staircase::default();
        s.insert(1.0, 3.0);
        assert_eq!(s.area, 3.0);
        s.insert(3.0, 1.0);
        assert_eq!(s.area, 5.0);
        s.insert(2.0, 2.0);
        assert_eq!(s.area, 6.0);
        s.insert(2.0, 2.0);
        s.insert(0.5, 0.5);
        assert_eq!(s.area, 6.0);
        // Covers everything so far.
        s.insert(3.0, 3.0);
        assert_eq!(s.area, 9.0);
        assert_eq!(s.steps.len(), 1);
    }
}
