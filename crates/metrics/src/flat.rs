//! Validated, contiguous copy of a point set.
//!
//! The public functions accept anything `AsRef<[f64]>` (`Vec<Vec<f64>>`,
//! `[[f64; 2]]`, ...). Copying once into a flat row-major buffer lets the
//! algorithms index rows cheaply and guarantees, after validation, that every
//! row has the same length and only finite values, which the sorting code
//! relies on (`total_cmp` then agrees with `==`).

use crate::MetricsError;

/// Row-major `n × d` matrix of finite values with `-0.0` normalised to `0.0`.
#[derive(Debug, Clone)]
pub(crate) struct Flat {
    pub d: usize,
    pub data: Vec<f64>,
}

impl Flat {
    pub fn new(d: usize) -> Self {
        Flat {
            d,
            data: Vec::new(),
        }
    }

    pub fn n(&self) -> usize {
        self.data.len().checked_div(self.d).unwrap_or(0)
    }

    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.d..(i + 1) * self.d]
    }

    /// Appends a row; the caller guarantees its length and finiteness.
    pub fn push(&mut self, row: &[f64]) {
        debug_assert_eq!(row.len(), self.d);
        // `+ 0.0` turns -0.0 into +0.0 and leaves every other value alone, so
        // that `total_cmp` (used for sorting and BTreeMap keys) treats the
        // two zeros as the same value, exactly like `==` does.
        self.data.extend(row.iter().map(|&v| v + 0.0));
    }
}

/// Validates `points` and copies them. The dimension is `expected` if given,
/// otherwise the length of the first point (an empty set then has `d = 0`).
pub(crate) fn validate<P: AsRef<[f64]>>(
    what: &'static str,
    points: &[P],
    expected: Option<usize>,
) -> Result<Flat, MetricsError> {
    let d = match (expected, points.first()) {
        (Some(d), _) => d,
        (None, Some(p)) => p.as_ref().len(),
        (None, None) => 0,
    };
    if d == 0 && !points.is_empty() {
        return Err(MetricsError::ZeroDimension { what });
    }
    let mut flat = Flat::new(d);
    // A failed reservation is not an error here: pushing grows as needed.
    let _ = flat.data.try_reserve(points.len().saturating_mul(d));
    for (index, p) in points.iter().enumerate() {
        let row = p.as_ref();
        check_row(what, index, row, d)?;
        flat.push(row);
    }
    Ok(flat)
}

fn check_row(what: &'static str, index: usize, row: &[f64], d: usize) -> Result<(), MetricsError> {
    if row.len() != d {
        return Err(MetricsError::DimensionMismatch {
            what,
            index,
            expected: d,
            got: row.len(),
        });
    }
    if let Some((coordinate, &value)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(MetricsError::NonFinite {
            what,
            index,
            coordinate,
            value,
        });
    }
    Ok(())
}

/// Like [`validate`] but skips invalid rows instead of failing; returns the
/// original index of every kept row. Used by the infallible
/// [`crate::non_dominated`].
pub(crate) fn lenient<P: AsRef<[f64]>>(points: &[P]) -> (Flat, Vec<usize>) {
    let d = points.first().map_or(0, |p| p.as_ref().len());
    let mut flat = Flat::new(d);
    let mut original = Vec::new();
    if d == 0 {
        return (flat, original);
    }
    for (index, p) in points.iter().enumerate() {
        let row = p.as_ref();
        if check_row("points", index, row, d).is_ok() {
            flat.push(row);
            original.push(index);
        }
    }
    (flat, original)
}

/// Checks a reference point against dimension `d` (or fixes `d` from it when
/// the point set was empty and `d == 0`).
pub(crate) fn check_reference(reference: &[f64], d: usize) -> Result<usize, MetricsError> {
    let d = if d == 0 {
        if reference.is_empty() {
            return Err(MetricsError::ZeroDimension { what: "reference" });
        }
        reference.len()
    } else {
        if reference.len() != d {
            return Err(MetricsError::ReferenceLength {
                expected: d,
                got: reference.len(),
            });
        }
        d
    };
    if let Some((coordinate, &value)) = reference.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(MetricsError::NonFiniteReference { coordinate, value });
    }
    Ok(d)
}

/// Keeps the rows whose every coordinate is `>= reference` and shifts them so
/// the reference becomes the origin. Also returns the kept original indices.
pub(crate) fn above_reference(flat: &Flat, reference: &[f64], shift: bool) -> (Flat, Vec<usize>) {
    let mut out = Flat::new(flat.d);
    let mut kept = Vec::new();
    let mut buf = vec![0.0; flat.d];
    for i in 0..flat.n() {
        let row = flat.row(i);
        if row.iter().zip(reference).all(|(v, r)| v >= r) {
            if shift {
                for ((b, v), r) in buf.iter_mut().zip(row).zip(reference) {
                    *b = v - r;
                }
                out.push(&buf);
            } else {
                out.push(row);
            }
            kept.push(i);
        }
    }
    (out, kept)
}
