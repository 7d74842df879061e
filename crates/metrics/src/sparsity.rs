//! Sparsity (SP) of a Pareto front, as in PGMORL / PEDA.
//!
//! SP = Σ_j Σ_i (v_j(i+1) − v_j(i))² / (N − 1), where v_j(1..=N) are the values of
//! objective j over the N front points, sorted ascending; 0 if N < 2.
//!
//! # What PEDA does (baitingzbt/PEDA)
//!
//! * `modt/utils.py::compute_sparsity(ep_objs_batch)`: exactly the formula
//!   above; `len(ep_objs_batch) < 2` gives 0; no filtering of its own.
//! * `modt/training/visualizer.py::visualize` calls it as
//!   `compute_sparsity(rollout_original_raw_r[undominated_indices(rollout_original_raw_r, tolerance=0)])`,
//!   i.e. on the strictly non-dominated returns of all evaluated preferences.
//! * `modt/utils.py::undominated_indices(obj_batch, tolerance=0)` keeps a
//!   point iff `(obj >= 0).all()` **and** no point of the whole batch
//!   dominates it (`>=` everywhere and `>` somewhere). So points with a
//!   negative coordinate are dropped, and **exact duplicates are all kept**:
//!   an identical copy never dominates (it is not `>` anywhere). Duplicates
//!   add zero gaps but increase N, lowering SP.
//!
//! # What we do
//!
//! [`sparsity`] reproduces that: drop points with a coordinate `< 0`, keep the
//! strictly non-dominated ones **with their duplicates**, apply the formula.
//! This deliberately differs from [`crate::non_dominated`], which reports each
//! duplicate value once: deterministic toy environments often return the very
//! same vector for many preferences, and we want SP numbers comparable with
//! PEDA's. [`sparsity_with_reference`] uses another threshold than 0 (the HV
//! reference, as [`crate::summarize`] does), [`sparsity_front`] returns the
//! indices SP is computed on, and [`sparsity_of_set`] is the bare formula.

use crate::flat::{self, Flat};
use crate::pareto::nondominated_groups;
use crate::MetricsError;

/// PEDA-compatible sparsity of the front of `points` (reference 0).
///
/// Drops points with any coordinate `< 0`, keeps the strictly non-dominated
/// ones (duplicates included, as PEDA does) and returns
/// Σ_objectives Σ squared gaps between consecutive sorted values / (N − 1),
/// or 0 if fewer than two points remain. See the module docs.
///
/// # Errors
/// [`MetricsError`] if the points are ragged, zero-dimensional or non-finite.
pub fn sparsity<P: AsRef<[f64]>>(points: &[P]) -> Result<f64, MetricsError> {
    let all = flat::validate("points", points, None)?;
    let zero = vec![0.0; all.d];
    crate::error::representable("sparsity", formula(&front_rows(&all, &zero)))
}

/// [`sparsity`] with points below `reference` (in any coordinate) dropped
/// instead of points below 0.
///
/// # Errors
/// As [`sparsity`], plus a wrong-length or non-finite `reference`.
pub fn sparsity_with_reference<P: AsRef<[f64]>>(
    points: &[P],
    reference: &[f64],
) -> Result<f64, MetricsError> {
    let all = flat::validate("points", points, None)?;
    flat::check_reference(reference, all.d)?;
    crate::error::representable("sparsity", formula(&front_rows(&all, reference)))
}

/// Indices (ascending) of the points [`sparsity_with_reference`] is computed
/// on: every point `>= reference` whose value is strictly non-dominated,
/// exact duplicates included.
///
/// # Errors
/// As [`sparsity_with_reference`].
pub fn sparsity_front<P: AsRef<[f64]>>(
    points: &[P],
    reference: &[f64],
) -> Result<Vec<usize>, MetricsError> {
    let all = flat::validate("points", points, None)?;
    flat::check_reference(reference, all.d)?;
    let (kept, original) = flat::above_reference(&all, reference, false);
    let mut idx: Vec<usize> = nondominated_groups(&kept)
        .all_members()
        .into_iter()
        .map(|i| original[i])
        .collect();
    idx.sort_unstable();
    Ok(idx)
}

/// The bare sparsity formula (PEDA's `compute_sparsity`) on `points` as given:
/// no filtering of negative, dominated or duplicate points.
///
/// # Errors
/// [`MetricsError`] if the points are ragged, zero-dimensional or non-finite.
pub fn sparsity_of_set<P: AsRef<[f64]>>(points: &[P]) -> Result<f64, MetricsError> {
    crate::error::representable(
        "sparsity",
        formula(&flat::validate("points", points, None)?),
    )
}

fn front_rows(all: &Flat, reference: &[f64]) -> Flat {
    let (kept, _) = flat::above_reference(all, reference, false);
    let mut front = Flat::new(kept.d);
    for i in nondominated_groups(&kept).all_members() {
        front.push(kept.row(i));
    }
    front
}

fn formula(points: &Flat) -> f64 {
    let n = points.n();
    if n < 2 {
        return 0.0;
    }
    let mut column = Vec::with_capacity(n);
    let mut total = 0.0;
    for j in 0..points.d {
        column.clear();
        column.extend((0..n).map(|i| points.row(i)[j]));
        column.sort_unstable_by(f64::total_cmp);
        total += column
            .windows(2)
            .map(|w| (w[1] - w[0]).powi(2))
            .sum::<f64>();
    }
    total / (n - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_case() {
        // x sorted: 1,2,4 -> gaps 1,2 -> 1+4; y sorted: 1,3,5 -> 2,2 -> 4+4.
        // (13) / (3 - 1) = 6.5
        let pts = [[1.0, 5.0], [2.0, 3.0], [4.0, 1.0]];
        assert_eq!(sparsity(&pts).unwrap(), 6.5);
        assert_eq!(sparsity_of_set(&pts).unwrap(), 6.5);
    }

    #[test]
    fn drops_negative_and_dominated_keeps_duplicates() {
        let pts = [
            [1.0, 5.0],
            [2.0, 3.0],
            [4.0, 1.0],
            [0.5, 0.5],  // dominated
            [-1.0, 9.0], // negative: dropped (it would otherwise be on the front)
            [2.0, 3.0],  // duplicate: kept, as in PEDA
        ];
        assert_eq!(sparsity_front(&pts, &[0.0, 0.0]).unwrap(), vec![0, 1, 2, 5]);
        // Same squared gaps (13), now divided by 4 - 1.
        assert!((sparsity(&pts).unwrap() - 13.0 / 3.0).abs() < 1e-15);
        // With reference -2 the point (-1, 9) counts and dominates nothing else:
        // x: -1,1,2,2,4 -> 4+1+0+4 = 9; y: 1,3,3,5,9 -> 4+0+4+16 = 24 → 33/4.
        assert_eq!(
            sparsity_with_reference(&pts, &[-2.0, -2.0]).unwrap(),
            33.0 / 4.0
        );
    }

    #[test]
    fn small_sets_are_zero() {
        let empty: [[f64; 3]; 0] = [];
        assert_eq!(sparsity(&empty).unwrap(), 0.0);
        assert_eq!(sparsity(&[[1.0, 2.0]]).unwrap(), 0.0);
        // Two points, one dominated.
        assert_eq!(sparsity(&[[1.0, 2.0], [0.0, 1.0]]).unwrap(), 0.0);
    }
}
