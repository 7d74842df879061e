//! Preference vectors ω: points of the probability simplex.

use thiserror::Error;

/// Largest allowed |Σω − 1|. Loose enough for preferences stored as float32
/// (D4MORL's are float64, but users' own data may not be), tight enough to catch
/// unnormalised weights such as `[1, 1]`.
pub const PREF_SUM_TOLERANCE: f64 = 1e-5;

/// Why a vector is not a valid preference.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PreferenceError {
    /// Wrong number of components.
    #[error("preference has {got} components, expected {expected}")]
    Dimension {
        /// Number of objectives expected.
        expected: usize,
        /// Number of components given.
        got: usize,
    },
    /// A component is NaN or infinite.
    #[error("preference component {index} is not finite ({value})")]
    NotFinite {
        /// Offending component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A component is negative.
    #[error("preference component {index} is negative ({value})")]
    Negative {
        /// Offending component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The components do not sum to one.
    #[error("preference sums to {sum}, expected 1 (tolerance {PREF_SUM_TOLERANCE})")]
    Sum {
        /// The actual sum.
        sum: f64,
    },
}

/// Checks that `pref` is a preference over `n_objectives` objectives: finite,
/// non-negative components that sum to 1 within [`PREF_SUM_TOLERANCE`].
pub fn validate_preference(pref: &[f64], n_objectives: usize) -> Result<(), PreferenceError> {
    if pref.len() != n_objectives {
        return Err(PreferenceError::Dimension {
            expected: n_objectives,
            got: pref.len(),
        });
    }
    for (index, &value) in pref.iter().enumerate() {
        if !value.is_finite() {
            return Err(PreferenceError::NotFinite { index, value });
        }
        // Tiny negative values come from `1 - x` round-off; anything beyond that is an error.
        if value < -1e-12 {
            return Err(PreferenceError::Negative { index, value });
        }
    }
    let sum: f64 = pref.iter().sum();
    if (sum - 1.0).abs() > PREF_SUM_TOLERANCE {
        return Err(PreferenceError::Sum { sum });
    }
    Ok(())
}

/// Parses a comma-separated list of numbers, e.g. `"0.5,0.5"` (used by the CLI for
/// centres, reference points and preferences).
pub fn parse_vector(text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|part| {
            let part = part.trim();
            part.parse::<f64>()
                .map_err(|_| format!("'{part}' in '{text}' is not a number"))
                .and_then(|v| {
                    if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(format!("'{part}' in '{text}' is not finite"))
                    }
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_simplex_points() {
        assert!(validate_preference(&[0.3, 0.7], 2).is_ok());
        assert!(validate_preference(&[1.0, 0.0, 0.0], 3).is_ok());
        assert!(validate_preference(&[0.1, 0.2, 0.7000001], 3).is_ok());
    }

    #[test]
    fn rejects_bad_vectors() {
        assert!(matches!(
            validate_preference(&[0.5, 0.5], 3),
            Err(PreferenceError::Dimension {
                expected: 3,
                got: 2
            })
        ));
        assert!(matches!(
            validate_preference(&[f64::NAN, 1.0], 2),
            Err(PreferenceError::NotFinite { index: 0, .. })
        ));
        assert!(matches!(
            validate_preference(&[1.5, -0.5], 2),
            Err(PreferenceError::Negative { index: 1, .. })
        ));
        assert!(matches!(
            validate_preference(&[1.0, 1.0], 2),
            Err(PreferenceError::Sum { .. })
        ));
    }

    #[test]
    fn parses_vectors() {
        assert_eq!(parse_vector("0.5, 0.5").unwrap(), vec![0.5, 0.5]);
        assert!(parse_vector("0.5,x").unwrap_err().contains("'x'"));
        assert!(parse_vector("inf,1").is_err());
    }
}
