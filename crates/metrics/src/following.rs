//! Preference following: does the achieved return move with the preference?
//!
//! Hypervolume against a far reference point rewards any return in the middle of the
//! front, so a planner that ignores ω and always plans "the average" can still score
//! well. These two measures look at what a reader of the Pareto figure looks at:
//!
//! * [`spearman`]: the rank correlation between ω_i and the achieved G_i over a
//!   preference grid (1 = the return on objective i rises with its weight everywhere);
//! * [`end_distances`]: for each objective i, how far the return at the grid preference
//!   closest to the vertex e_i lies from the optimal return there, as a fraction of the
//!   optimal front's span (needs a known optimum, such as MO-LQR's Riccati solve).

use crate::error::MetricsError;
use crate::flat::validate;

/// Average ranks (1-based; ties share the mean of their ranks).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut out = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            out[k] = rank;
        }
        i = j + 1;
    }
    out
}

/// Spearman's rank correlation of `x` and `y` (the Pearson correlation of their
/// average ranks, so ties are handled as `scipy.stats.spearmanr` does).
///
/// `None` when `x` is constant (no preference variation: nothing to follow). When `x`
/// varies but `y` is constant, the return does not move with the preference at all,
/// and the result is `Some(0.0)`. Errors on unequal lengths or non-finite values.
pub fn spearman(x: &[f64], y: &[f64]) -> Result<Option<f64>, MetricsError> {
    if x.len() != y.len() {
        return Err(MetricsError::LengthMismatch {
            what: "spearman x vs y",
            left: x.len(),
            right: y.len(),
        });
    }
    for (what, v) in [("spearman x", x), ("spearman y", y)] {
        if let Some((i, &value)) = v.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(MetricsError::NonFinite {
                what,
                index: i,
                coordinate: 0,
                value,
            });
        }
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let mean = (n + 1.0) / 2.0;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mean) * (b - mean);
        sxx += (a - mean).powi(2);
        syy += (b - mean).powi(2);
    }
    if sxx == 0.0 {
        return Ok(None);
    }
    if syy == 0.0 {
        return Ok(Some(0.0));
    }
    Ok(Some((sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0)))
}

/// Per objective i, Spearman(ω_i, G_i) over the rows of `prefs` and `returns` (see
/// [`spearman`]).
pub fn spearman_per_objective<P: AsRef<[f64]>, R: AsRef<[f64]>>(
    prefs: &[P],
    returns: &[R],
) -> Result<Vec<Option<f64>>, MetricsError> {
    if prefs.len() != returns.len() {
        return Err(MetricsError::LengthMismatch {
            what: "prefs vs returns",
            left: prefs.len(),
            right: returns.len(),
        });
    }
    let d = validate("returns", returns, None)?.d;
    let dp = validate("prefs", prefs, None)?.d;
    if dp != d {
        return Err(MetricsError::DimensionMismatch {
            what: "prefs",
            index: 0,
            expected: d,
            got: dp,
        });
    }
    (0..d)
        .map(|i| {
            let w: Vec<f64> = prefs.iter().map(|p| p.as_ref()[i]).collect();
            let g: Vec<f64> = returns.iter().map(|r| r.as_ref()[i]).collect();
            spearman(&w, &g)
        })
        .collect()
}

/// For each objective i: the index of the row of `prefs` with the largest ω_i (the grid
/// preference closest to the vertex e_i; the first such row on ties) and
/// ‖G − G*‖₂ / ‖max G* − min G*‖₂ there, where max and min are taken per objective over
/// `optimal` (the optimal return of every row), so 0 is the optimum and 1 is a whole
/// front's diagonal away. `None` for an objective when the optimal front has no extent.
pub fn end_distances<P: AsRef<[f64]>, R: AsRef<[f64]>, O: AsRef<[f64]>>(
    prefs: &[P],
    returns: &[R],
    optimal: &[O],
) -> Result<Vec<(usize, Option<f64>)>, MetricsError> {
    for (what, len) in [
        ("prefs vs returns", returns.len()),
        ("prefs vs optimal", optimal.len()),
    ] {
        if prefs.len() != len {
            return Err(MetricsError::LengthMismatch {
                what,
                left: prefs.len(),
                right: len,
            });
        }
    }
    let d = validate("returns", returns, None)?.d;
    for (what, dim) in [
        ("prefs", validate("prefs", prefs, None)?.d),
        ("optimal", validate("optimal", optimal, None)?.d),
    ] {
        if dim != d {
            return Err(MetricsError::DimensionMismatch {
                what,
                index: 0,
                expected: d,
                got: dim,
            });
        }
    }
    let span2: f64 = (0..d)
        .map(|i| {
            let col = optimal.iter().map(|o| o.as_ref()[i]);
            let (lo, hi) = col.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            (hi - lo).powi(2)
        })
        .sum();
    Ok((0..d)
        .map(|i| {
            let row = (0..prefs.len())
                .reduce(|best, r| {
                    if prefs[r].as_ref()[i] > prefs[best].as_ref()[i] {
                        r
                    } else {
                        best
                    }
                })
                .expect("d > 0 only for a non-empty set");
            let dist2: f64 = returns[row]
                .as_ref()
                .iter()
                .zip(optimal[row].as_ref())
                .map(|(g, o)| (g - o).powi(2))
                .sum();
            let frac = (span2 > 0.0).then(|| (dist2 / span2).sqrt());
            (row, frac)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: Pearson correlation of ranks computed by counting.
    fn brute_spearman(x: &[f64], y: &[f64]) -> f64 {
        let rank = |v: &[f64], i: usize| {
            let less = v.iter().filter(|&&u| u < v[i]).count() as f64;
            let equal = v.iter().filter(|&&u| u == v[i]).count() as f64;
            less + (equal + 1.0) / 2.0
        };
        let rx: Vec<f64> = (0..x.len()).map(|i| rank(x, i)).collect();
        let ry: Vec<f64> = (0..y.len()).map(|i| rank(y, i)).collect();
        let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (mx, my) = (m(&rx), m(&ry));
        let c: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
        let sx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
        let sy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
        c / (sx * sy).sqrt()
    }

    #[test]
    fn spearman_of_monotone_reversed_and_tied_data() {
        let x = [0.0, 0.1, 0.2, 0.3, 0.4];
        assert_eq!(
            spearman(&x, &[1.0, 5.0, 6.0, 9.0, 100.0]).unwrap(),
            Some(1.0)
        );
        assert_eq!(
            spearman(&x, &[3.0, 2.0, 1.0, 0.0, -7.0]).unwrap(),
            Some(-1.0)
        );
        // Without ties: 1 − 6 Σd² / (n(n² − 1)); y ranks 2,1,3,5,4 → Σd² = 4 → 0.8.
        let r = spearman(&x, &[2.0, 1.0, 3.0, 5.0, 4.0]).unwrap().unwrap();
        assert!((r - 0.8).abs() < 1e-12, "{r}");
        // Ties: scipy.stats.spearmanr([1,2,3,4,5],[1,1,2,2,3]) = 0.9486832980505138.
        let r = spearman(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1.0, 1.0, 2.0, 2.0, 3.0])
            .unwrap()
            .unwrap();
        assert!((r - 0.948_683_298_050_513_8).abs() < 1e-12, "{r}");
        assert_eq!(spearman(&[1.0; 4], &[1.0, 2.0, 3.0, 4.0]).unwrap(), None);
        assert_eq!(spearman(&x, &[7.0; 5]).unwrap(), Some(0.0));
        assert!(spearman(&x, &[1.0]).is_err());
        assert!(spearman(&[0.0, f64::NAN], &[1.0, 2.0]).is_err());
    }

    #[test]
    fn spearman_matches_brute_force_on_random_tied_data() {
        let mut s = 12345u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) % 7) as f64
        };
        for n in [2usize, 3, 10, 41] {
            let x: Vec<f64> = (0..n).map(|_| next()).collect();
            let y: Vec<f64> = (0..n).map(|_| next()).collect();
            if let Some(r) = spearman(&x, &y).unwrap() {
                let b = brute_spearman(&x, &y);
                if b.is_finite() {
                    assert!((r - b).abs() < 1e-12, "n {n}: {r} vs {b}");
                }
            }
        }
    }

    #[test]
    fn per_objective_and_end_distances_by_hand() {
        let prefs = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
        let optimal = vec![vec![0.0, 4.0], vec![3.0, 3.0], vec![4.0, 0.0]];
        // A planner that follows ω on objective 0 but returns 2 on objective 1 everywhere.
        let returns = vec![vec![0.0, 2.0], vec![2.0, 2.0], vec![4.0, 2.0]];
        let rho = spearman_per_objective(&prefs, &returns).unwrap();
        assert_eq!(rho, vec![Some(1.0), Some(0.0)]);
        let ends = end_distances(&prefs, &returns, &optimal).unwrap();
        // Span (4, 4): diagonal √32. Objective 0's end is row 2: off by (0, 2) → 2/√32.
        // Objective 1's end is row 0: off by (0, 2) as well.
        let want = 2.0 / 32f64.sqrt();
        assert_eq!(ends[0].0, 2);
        assert_eq!(ends[1].0, 0);
        assert!((ends[0].1.unwrap() - want).abs() < 1e-12);
        assert!((ends[1].1.unwrap() - want).abs() < 1e-12);
        let flat = end_distances(&prefs, &returns, &[[1.0, 1.0]; 3]).unwrap();
        assert_eq!(flat[0].1, None);
        assert!(end_distances(&prefs, &returns[..2], &optimal).is_err());
        assert!(spearman_per_objective(&prefs, &[[1.0, 2.0, 3.0]; 3]).is_err());
    }
}
