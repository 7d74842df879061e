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
//! * d = 4: sweep over the last objective (the scheme of Guerreiro, Fonseca
//!   and Emmerich's HV4D, 2012): the points enter in decreasing order of it,
//!   and the 3-D volume of the projections so far grows by each one's
//!   exclusive 3-D contribution, computed by a z-sweep over the projections
//!   already in (kept sorted and free of dominated ones) with the 2-D
//!   staircase below. O(n · m log m) for n front points of which m
//!   projections stay non-dominated (m ≤ n), with an early stop once a
//!   projection covers the new point's box. Far faster than re-computing the
//!   3-D volume at every slice, which the slicing below would do;
//! * d >= 5: the same sweep one level up, each point's exclusive (d-1)-D
//!   contribution computed as its box minus the hypervolume of its limit set
//!   (WFG's recursion, While, Bradstreet and Barone 2012), down to the 4-D
//!   sweep. Exponential in d in the worst case; BENCHMARKS.md has its cost
//!   on whole 5-D fronts.
//!
//! [`hypervolume_with_progress`] reports the sweep's progress over the
//! points of the top level, for the long runs that large 4+-D fronts are
//! (BENCHMARKS.md, "Hypervolume").

use std::collections::BTreeMap;
use std::ops::Bound;

use crate::flat::{self, Flat};
use crate::front3::Front3;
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
    hypervolume_with_progress(points, reference, &mut |_, _| {})
}

/// [`hypervolume`], calling `progress(done, total)` as the sweep of the top
/// level advances (for 4 or more objectives, where large fronts take seconds
/// to minutes; 1 to 3 objectives finish in O(n log n) and report once).
/// `total` is the number of points the sweep visits (those above the
/// reference; for 5 or more objectives only the non-dominated ones among
/// them); the last call has `done == total`.
///
/// # Errors
/// As [`hypervolume`].
pub fn hypervolume_with_progress<P: AsRef<[f64]>>(
    points: &[P],
    reference: &[f64],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<f64, MetricsError> {
    let all = flat::validate("points", points, None)?;
    flat::check_reference(reference, all.d)?;
    let (shifted, _) = flat::above_reference(&all, reference, true);
    crate::error::representable("hypervolume", hv_origin(&shifted, progress))
}

/// Hypervolume of points that are all `>= 0`, reference at the origin, with the
/// sweeps' progress (1 to 3 objectives report once, at the end).
pub(crate) fn hv_origin(points: &Flat, progress: &mut dyn FnMut(usize, usize)) -> f64 {
    let n = points.n();
    let hv = match points.d {
        _ if n == 0 => 0.0,
        0 => 0.0,
        1 => points.data.iter().copied().fold(0.0, f64::max),
        2 => hv2(points),
        3 => hv3(points),
        4 => return hv4(points, progress),
        _ => return hv_slicing(points, progress),
    };
    progress(n, n);
    hv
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

/// Points of a front in decreasing order of their last coordinate, dominated
/// points and duplicates removed.
fn sweep_order(points: &Flat) -> Vec<usize> {
    let d = points.d;
    let mut order = nondominated_groups(points).representatives();
    order.sort_unstable_by(|&a, &b| points.row(b)[d - 1].total_cmp(&points.row(a)[d - 1]));
    order
}

/// How often (in points) the sweeps report progress.
const PROGRESS_EVERY: usize = 256;

/// 4-D sweep over the last coordinate: `volume3` is the 3-D hypervolume of
/// the projections of the points entered so far, and it grows by each new
/// point's exclusive contribution ([`exclusive_contribution`]). Dominated
/// points need no filter first: their projection is weakly dominated by one
/// already in (entered earlier, or a later one that dominates that), so they
/// add nothing.
fn hv4(points: &Flat, progress: &mut dyn FnMut(usize, usize)) -> f64 {
    let mut order: Vec<usize> = (0..points.n()).collect();
    order.sort_unstable_by(|&a, &b| points.row(b)[3].total_cmp(&points.row(a)[3]));
    let mut projections = Front3::default();
    let mut volume3 = 0.0;
    let mut volume = 0.0;
    for (k, &i) in order.iter().enumerate() {
        let p = points.row(i);
        let p3 = [p[0], p[1], p[2]];
        let gain = exclusive_contribution(&projections, p3);
        if gain > 0.0 {
            volume3 += gain;
            projections.add(p3);
        }
        // Between this point's last coordinate and the next lower one, the
        // cross-section is the 3-D union of the first k+1 projections.
        let next = order.get(k + 1).map_or(0.0, |&j| points.row(j)[3]);
        volume += (p[3] - next) * volume3;
        if (k + 1) % PROGRESS_EVERY == 0 {
            progress(k + 1, order.len());
        }
    }
    progress(order.len(), order.len());
    volume
}

/// The volume `p` would add to the union of the boxes `[0, q]` of the points
/// in `front`: the integral over z in [0, p_z] of the part of p's (x, y) box
/// that the points with q_z ≥ z leave uncovered. Those points enter a 2-D
/// staircase of their (x, y) clipped to p's box in decreasing z, so one pass
/// computes it; it stops at the first point whose (x, y) covers p's. Zero
/// when `p` is weakly dominated.
fn exclusive_contribution(front: &Front3, p: [f64; 3]) -> f64 {
    let [x, y, z] = p;
    let full = x * y;
    let mut covered = Staircase::default();
    let mut level = z;
    let mut gain = 0.0;
    for q in front.by_decreasing_z() {
        if q[2] < level {
            gain += (level - q[2]) * (full - covered.area);
            level = q[2];
        }
        if q[0] >= x && q[1] >= y {
            // q covers p's whole box from q_z down (all of it if q_z ≥ z).
            return gain;
        }
        covered.insert(q[0].min(x), q[1].min(y));
    }
    gain + level * (full - covered.area)
}

/// d ≥ 5: the same sweep over the last coordinate as [`hv4`], one level up.
/// The (d-1)-D volume of the projections entered so far grows by each new
/// point's exclusive contribution, the volume of its box minus the (d-1)-D
/// hypervolume of its *limit set* (the component-wise minima of it and each
/// projection kept; While, Bradstreet and Barone's WFG, 2012). Limit sets are
/// mostly dominated, so that hypervolume is small. The projections kept are
/// the non-dominated ones (a dominated one adds nothing to any limit set).
fn hv_slicing(points: &Flat, progress: &mut dyn FnMut(usize, usize)) -> f64 {
    let d = points.d;
    let order = sweep_order(points);
    let mut kept = Flat::new(d - 1);
    let mut limit = Flat::new(d - 1);
    let mut below = vec![0.0; d - 1];
    let mut volume_low = 0.0;
    let mut volume = 0.0;
    for (k, &i) in order.iter().enumerate() {
        let p = &points.row(i)[..d - 1];
        limit.data.clear();
        for j in 0..kept.n() {
            for ((b, &a), &q) in below.iter_mut().zip(p).zip(kept.row(j)) {
                *b = a.min(q);
            }
            limit.push(&below);
        }
        let gain = p.iter().product::<f64>() - hv_origin(&limit, &mut |_, _| {});
        if gain > 0.0 {
            volume_low += gain;
            // Drop the kept projections p dominates, then keep p.
            let mut rows = Vec::with_capacity(kept.data.len() + p.len());
            for q in kept.data.chunks_exact(d - 1) {
                if !q.iter().zip(p).all(|(q, a)| q <= a) {
                    rows.extend_from_slice(q);
                }
            }
            kept.data = rows;
            kept.push(p);
        }
        // Between this point's last coordinate and the next lower one, the
        // cross-section is the (d-1)-dimensional union of the first k+1
        // points' projections.
        let next = order.get(k + 1).map_or(0.0, |&j| points.row(j)[d - 1]);
        volume += (points.row(i)[d - 1] - next) * volume_low;
        if (k + 1) % PROGRESS_EVERY == 0 {
            progress(k + 1, order.len());
        }
    }
    progress(order.len(), order.len());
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
