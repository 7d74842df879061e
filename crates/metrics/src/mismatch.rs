//! Return mismatch (RM).
//!
//! The paper defines RM := Σ_p ‖Ĝ*(ω(p)) − p‖₁; this toolkit reports its mean over
//! the evaluated preferences, separately inside the lacking region (headline)
//! and over all. For an evaluated preference ω with achieved return G(ω), the
//! target G*(ω) is the return of the trajectory of the *complete* expert
//! dataset whose preference is closest to ω in L1; among equally close ones
//! (within [`PREFERENCE_TIE_TOLERANCE`]) the one with the largest scalarised
//! return ωᵀR, using the evaluated ω, wins (then the smallest index).
//!
//! This crate gives the per-preference distances
//! ([`return_mismatch_per_preference`]), the matched reference rows
//! ([`match_reference`], e.g. to plot G*), and [`mean_over`] to average them
//! over a region mask. The cost is one linear scan of the reference set per
//! evaluated preference (501 × 50 000 rows is ~2.5·10⁷ distance evaluations).

use crate::flat::{self, Flat};
use crate::MetricsError;

/// Two reference preferences whose L1 distances to the evaluated ω differ by
/// at most this much count as equally close. Absolute, because preferences
/// live on the simplex (distances are in [0, 2]).
pub const PREFERENCE_TIE_TOLERANCE: f64 = 1e-12;

struct Validated {
    eval_prefs: Flat,
    reference_prefs: Flat,
    reference_returns: Flat,
}

fn validate_sets<A, C, D>(
    eval_prefs: &[A],
    reference_prefs: &[C],
    reference_returns: &[D],
) -> Result<Validated, MetricsError>
where
    A: AsRef<[f64]>,
    C: AsRef<[f64]>,
    D: AsRef<[f64]>,
{
    if reference_prefs.len() != reference_returns.len() {
        return Err(MetricsError::LengthMismatch {
            what: "reference_prefs vs reference_returns",
            left: reference_prefs.len(),
            right: reference_returns.len(),
        });
    }
    if reference_prefs.is_empty() && !eval_prefs.is_empty() {
        return Err(MetricsError::EmptyReferenceSet {
            n_eval: eval_prefs.len(),
        });
    }
    // One dimension for everything: ωᵀR needs preferences and returns to
    // have as many coordinates as there are objectives.
    let eval_prefs = flat::validate("eval_prefs", eval_prefs, None)?;
    let d = (!eval_prefs.data.is_empty()).then_some(eval_prefs.d);
    let reference_prefs = flat::validate("reference_prefs", reference_prefs, d)?;
    let d = d.or((!reference_prefs.data.is_empty()).then_some(reference_prefs.d));
    let reference_returns = flat::validate("reference_returns", reference_returns, d)?;
    Ok(Validated {
        eval_prefs,
        reference_prefs,
        reference_returns,
    })
}

fn l1(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn matches(v: &Validated) -> Vec<usize> {
    let n_ref = v.reference_prefs.n();
    let mut dist = vec![0.0; n_ref];
    (0..v.eval_prefs.n())
        .map(|e| {
            let w = v.eval_prefs.row(e);
            // Two passes over a reused buffer: the tie set is only known once
            // the minimum is, and ωᵀR is computed for that (small) set only.
            let mut best = f64::INFINITY;
            for (r, slot) in dist.iter_mut().enumerate() {
                *slot = l1(w, v.reference_prefs.row(r));
                best = best.min(*slot);
            }
            let mut chosen = 0;
            let mut chosen_score = f64::NEG_INFINITY;
            for (r, &dr) in dist.iter().enumerate() {
                if dr <= best + PREFERENCE_TIE_TOLERANCE {
                    let score = dot(w, v.reference_returns.row(r));
                    if score > chosen_score {
                        chosen = r;
                        chosen_score = score;
                    }
                }
            }
            chosen
        })
        .collect()
}

/// For every evaluated preference, the index of its target G*(ω) in the
/// reference set: the reference row whose preference is L1-closest to ω,
/// ties (within [`PREFERENCE_TIE_TOLERANCE`]) going to the largest ωᵀR and
/// then to the smallest index.
///
/// # Errors
/// [`MetricsError`] if the reference arrays differ in length, the reference
/// set is empty while `eval_prefs` is not, or any row is ragged, has another
/// dimension than the others or holds a non-finite value.
pub fn match_reference<A, C, D>(
    eval_prefs: &[A],
    reference_prefs: &[C],
    reference_returns: &[D],
) -> Result<Vec<usize>, MetricsError>
where
    A: AsRef<[f64]>,
    C: AsRef<[f64]>,
    D: AsRef<[f64]>,
{
    Ok(matches(&validate_sets(
        eval_prefs,
        reference_prefs,
        reference_returns,
    )?))
}

/// ‖G*(ω) − G(ω)‖₁ for every evaluated preference ω (same order as
/// `eval_prefs`), with G*(ω) chosen as in [`match_reference`] and G(ω) the
/// matching row of `eval_returns`.
///
/// The RM this toolkit reports is the mean of these values; use [`mean_over`] to take it
/// over a region.
///
/// # Errors
/// As [`match_reference`], plus `eval_returns` with another length than
/// `eval_prefs` or another dimension.
pub fn return_mismatch_per_preference<A, B, C, D>(
    eval_prefs: &[A],
    eval_returns: &[B],
    reference_prefs: &[C],
    reference_returns: &[D],
) -> Result<Vec<f64>, MetricsError>
where
    A: AsRef<[f64]>,
    B: AsRef<[f64]>,
    C: AsRef<[f64]>,
    D: AsRef<[f64]>,
{
    if eval_prefs.len() != eval_returns.len() {
        return Err(MetricsError::LengthMismatch {
            what: "eval_prefs vs eval_returns",
            left: eval_prefs.len(),
            right: eval_returns.len(),
        });
    }
    let v = validate_sets(eval_prefs, reference_prefs, reference_returns)?;
    let d = if v.eval_prefs.data.is_empty() {
        None
    } else {
        Some(v.eval_prefs.d)
    };
    let eval_returns = flat::validate("eval_returns", eval_returns, d)?;
    matches(&v)
        .into_iter()
        .enumerate()
        .map(|(e, r)| {
            crate::error::representable(
                "return mismatch",
                l1(v.reference_returns.row(r), eval_returns.row(e)),
            )
        })
        .collect()
}

/// Mean of the `values` whose `mask` entry is `true`; `Ok(None)` when the mask
/// selects nothing (e.g. a run without a lacking region).
///
/// # Errors
/// [`MetricsError::LengthMismatch`] if `values` and `mask` differ in length.
pub fn mean_over(values: &[f64], mask: &[bool]) -> Result<Option<f64>, MetricsError> {
    if values.len() != mask.len() {
        return Err(MetricsError::LengthMismatch {
            what: "values vs mask",
            left: values.len(),
            right: mask.len(),
        });
    }
    let (sum, count) = values
        .iter()
        .zip(mask)
        .filter(|(_, &m)| m)
        .fold((0.0, 0usize), |(s, c), (&v, _)| (s + v, c + 1));
    Ok((count > 0).then(|| sum / count as f64))
}

/// Mean of all `values`; `None` if there are none.
pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_then_largest_scalarised_return() {
        let reference_prefs = [[0.0, 1.0], [0.5, 0.5], [0.5, 0.5], [1.0, 0.0]];
        let reference_returns = [[0.0, 10.0], [4.0, 4.0], [6.0, 3.0], [10.0, 0.0]];
        let eval_prefs = [[0.5, 0.5], [0.1, 0.9], [0.75, 0.25], [0.7, 0.3]];
        let eval_returns = [[5.0, 5.0], [1.0, 8.0], [0.0, 0.0], [6.0, 3.0]];
        // ω=(.5,.5): rows 1 and 2 both at distance 0; ωᵀR 4 vs 4.5 → row 2.
        // ω=(.1,.9): row 0 (0.2) beats rows 1/2 (0.8).
        // ω=(.75,.25): rows 1, 2 and 3 all at distance 0.5 (within 1e-12):
        //   ωᵀR = 4, 5.25, 7.5 → row 3.
        // ω=(.7,.3): rows 1/2 at 0.4, row 3 at 0.6 → row 2 (ωᵀR 5.1 > 4).
        let m = match_reference(&eval_prefs, &reference_prefs, &reference_returns).unwrap();
        assert_eq!(m, vec![2, 0, 3, 2]);
        let rm = return_mismatch_per_preference(
            &eval_prefs,
            &eval_returns,
            &reference_prefs,
            &reference_returns,
        )
        .unwrap();
        assert_eq!(rm, vec![1.0 + 2.0, 1.0 + 2.0, 10.0, 0.0]);
        assert_eq!(
            mean_over(&rm, &[true, false, true, false]).unwrap(),
            Some(6.5)
        );
        assert_eq!(mean_over(&rm, &[false; 4]).unwrap(), None);
        assert_eq!(mean(&rm), Some(16.0 / 4.0));
        assert!(mean_over(&rm, &[true]).is_err());
    }

    #[test]
    fn tie_tolerance_is_absolute_1e_12() {
        // Row 0 is closer by 1e-9: no tie, even though row 1 scores higher.
        let reference_prefs = [[0.5, 0.5], [0.5 + 5e-10, 0.5 - 5e-10]];
        let reference_returns = [[0.0, 0.0], [100.0, 100.0]];
        let m = match_reference(&[[0.5, 0.5]], &reference_prefs, &reference_returns).unwrap();
        assert_eq!(m, vec![0]);
        // Equal distance and equal ωᵀR: the smallest index wins.
        let reference_prefs = [[0.0, 1.0], [0.5, 0.5], [0.5, 0.5]];
        let reference_returns = [[0.0, 0.0], [4.0, 4.0], [5.0, 3.0]];
        let m = match_reference(&[[0.5, 0.5]], &reference_prefs, &reference_returns).unwrap();
        assert_eq!(m, vec![1]);
    }

    #[test]
    fn errors() {
        let r = [[0.5, 0.5]];
        let empty: [[f64; 2]; 0] = [];
        assert_eq!(
            return_mismatch_per_preference(&r, &empty, &r, &r),
            Err(MetricsError::LengthMismatch {
                what: "eval_prefs vs eval_returns",
                left: 1,
                right: 0
            })
        );
        assert_eq!(
            return_mismatch_per_preference(&r, &r, &empty, &empty),
            Err(MetricsError::EmptyReferenceSet { n_eval: 1 })
        );
        assert_eq!(
            return_mismatch_per_preference(&r, &[[1.0, 2.0, 3.0]], &r, &r),
            Err(MetricsError::DimensionMismatch {
                what: "eval_returns",
                index: 0,
                expected: 2,
                got: 3
            })
        );
        assert!(matches!(
            match_reference(&r, &r, &[[f64::NAN, 0.0]]),
            Err(MetricsError::NonFinite {
                what: "reference_returns",
                index: 0,
                coordinate: 0,
                ..
            })
        ));
        assert_eq!(
            return_mismatch_per_preference(&empty, &empty, &empty, &empty),
            Ok(vec![])
        );
        assert_eq!(
            return_mismatch_per_preference(&empty, &empty, &r, &r),
            Ok(vec![])
        );
    }
}
