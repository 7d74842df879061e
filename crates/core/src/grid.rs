//! Evaluation grids over the preference simplex (the paper's §5.1).
//!
//! The field evaluates a whole Pareto front by running one episode per preference of a
//! fixed grid: 501 points for two objectives (ω0 = linspace(0, 1, 501)) and 325 points for
//! three (PEDA's triangle with 25 levels). Both are simplex lattices with step
//! 1/(levels − 1); [`PreferenceGrid::lattice`] builds them for any number of objectives.

use serde::{Deserialize, Serialize};

/// A list of preferences to evaluate, row-major `[len, n_objectives]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreferenceGrid {
    n_objectives: usize,
    points: Vec<Vec<f64>>,
}

/// Why a grid cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// Fewer than one objective or fewer than two levels.
    #[error("a preference grid needs at least 1 objective and 2 levels (got {n_objectives} objectives, {levels} levels)")]
    TooSmall {
        /// Objectives asked for.
        n_objectives: usize,
        /// Levels asked for.
        levels: usize,
    },
    /// No lattice over this many objectives has exactly this many points.
    #[error("no simplex lattice over {n_objectives} objectives has {count} points; nearest counts: {below} and {above}")]
    Count {
        /// Objectives asked for.
        n_objectives: usize,
        /// Points asked for.
        count: usize,
        /// Nearest achievable count below.
        below: usize,
        /// Nearest achievable count above.
        above: usize,
    },
    /// The grid would not fit in memory.
    #[error(transparent)]
    TooLarge(#[from] crate::memory::TooLarge),
}

/// Number of points of the simplex lattice with `levels` levels over `n` objectives:
/// C(levels − 1 + n − 1, n − 1) = C(a + b, min(a, b)) with a = n − 1, b = levels − 1,
/// computed in min(a, b) exact steps (so 10^12 objectives take one step, not 10^12),
/// saturating at `usize::MAX`.
fn lattice_size(n: usize, levels: usize) -> usize {
    let (a, b) = (
        n.saturating_sub(1) as u128,
        levels.saturating_sub(1) as u128,
    );
    let (small, large) = (a.min(b), a.max(b));
    let mut c: u128 = 1;
    for k in 1..=small {
        // c · (large + k) is divisible by k: c is C(large + k − 1, k − 1).
        match c.checked_mul(large + k) {
            Some(v) => c = v / k,
            None => return usize::MAX,
        }
        if c > usize::MAX as u128 {
            return usize::MAX;
        }
    }
    c as usize
}

impl PreferenceGrid {
    /// The default grid of PEDA's and MODULI's evaluations: 501 points for 2 objectives, 325 for 3; for other
    /// counts a lattice of comparable density (1 objective: the single point `[1]`).
    pub fn default_for(n_objectives: usize) -> Self {
        match n_objectives {
            0 | 1 => Self {
                n_objectives: 1,
                points: vec![vec![1.0]],
            },
            2 => Self::lattice(2, 501).expect("valid"),
            3 => Self::lattice(3, 25).expect("valid"),
            n => Self::lattice(n, 8).expect("valid"),
        }
    }

    /// The simplex lattice {ω : ω_i = k_i/(levels − 1), Σ k_i = levels − 1}, ordered as
    /// PEDA orders its grids (first objective outermost, ascending).
    pub fn lattice(n_objectives: usize, levels: usize) -> Result<Self, GridError> {
        if n_objectives < 1 || levels < 2 {
            return Err(GridError::TooSmall {
                n_objectives,
                levels,
            });
        }
        let steps = levels - 1;
        let size = lattice_size(n_objectives, levels);
        // Each point is a Vec of n f64 (and its 24-byte header).
        crate::memory::check_fits(
            || format!("a grid of {size} preferences over {n_objectives} objectives"),
            size as u128,
            (24 + 8 * n_objectives) as u128,
        )?;
        let mut points = Vec::with_capacity(size);
        let mut counts = vec![0usize; n_objectives];
        fill(&mut points, &mut counts, 0, steps, steps);
        Ok(Self {
            n_objectives,
            points,
        })
    }

    /// A grid with exactly `count` points: for 2 objectives linspace(0, 1, count); for 3 or
    /// more the lattice whose size is `count` (an error names the nearest sizes otherwise).
    pub fn with_count(n_objectives: usize, count: usize) -> Result<Self, GridError> {
        if n_objectives == 0 || (n_objectives == 1 && count != 1) {
            // One objective has the single preference [1].
            return Err(GridError::TooSmall {
                n_objectives,
                levels: count,
            });
        }
        if n_objectives == 1 {
            return Ok(Self::default_for(1));
        }
        // Before searching the lattices for `count` points (a search as long as the count
        // is large): a count that cannot be held is refused at once.
        crate::memory::check_fits(
            || format!("a grid of {count} preferences over {n_objectives} objectives"),
            count as u128,
            24 + 8 * n_objectives as u128,
        )?;
        if n_objectives == 2 {
            return Self::lattice(2, count);
        }
        let mut levels = 2;
        loop {
            let size = lattice_size(n_objectives, levels);
            if size == count {
                return Self::lattice(n_objectives, levels);
            }
            if size > count {
                let below = if levels > 2 {
                    lattice_size(n_objectives, levels - 1)
                } else {
                    0
                };
                return Err(GridError::Count {
                    n_objectives,
                    count,
                    below,
                    above: size,
                });
            }
            levels += 1;
        }
    }

    /// Number of objectives.
    pub fn n_objectives(&self) -> usize {
        self.n_objectives
    }

    /// Number of preferences.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True if the grid has no points (never for grids built by this type).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The preferences.
    pub fn points(&self) -> &[Vec<f64>] {
        &self.points
    }
}

fn fill(out: &mut Vec<Vec<f64>>, counts: &mut [usize], i: usize, left: usize, steps: usize) {
    let n = counts.len();
    if i == n - 1 {
        counts[i] = left;
        let mut p: Vec<f64> = counts.iter().map(|&c| c as f64 / steps as f64).collect();
        // Make the last component absorb round-off so every point sums to 1 exactly-ish.
        let head: f64 = p[..n - 1].iter().sum();
        p[n - 1] = (1.0 - head).max(0.0);
        out.push(p);
        return;
    }
    for k in 0..=left {
        counts[i] = k;
        fill(out, counts, i + 1, left - k, steps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate_preference;

    /// Huge objective counts or point counts are refused at once (10^12 objectives once
    /// looped 10^12 times), 0 objectives and a count other than 1 for one objective are
    /// errors, and the sizes are the binomial coefficients.
    #[test]
    fn huge_or_degenerate_grids_are_refused_at_once() {
        assert_eq!(lattice_size(3, 25), 325);
        assert_eq!(lattice_size(4, 8), 120);
        assert_eq!(lattice_size(2, 501), 501);
        assert_eq!(lattice_size(1_000_000_000_000, 2), 1_000_000_000_000);
        assert_eq!(lattice_size(usize::MAX, usize::MAX), usize::MAX);
        let start = std::time::Instant::now();
        assert!(PreferenceGrid::with_count(1_000_000_000_000, 3).is_err());
        assert!(PreferenceGrid::with_count(3, usize::MAX).is_err());
        assert!(start.elapsed().as_secs() < 2, "{:?}", start.elapsed());
        assert!(PreferenceGrid::with_count(0, 3).is_err());
        assert!(PreferenceGrid::with_count(1, 3).is_err());
        assert_eq!(PreferenceGrid::with_count(1, 1).unwrap().len(), 1);
        assert_eq!(PreferenceGrid::with_count(3, 325).unwrap().len(), 325);
    }

    #[test]
    fn default_sizes_match_spec() {
        let g2 = PreferenceGrid::default_for(2);
        assert_eq!(g2.len(), 501);
        assert_eq!(g2.points()[0], vec![0.0, 1.0]);
        assert_eq!(g2.points()[250], vec![0.5, 0.5]);
        assert_eq!(g2.points()[500], vec![1.0, 0.0]);
        let g3 = PreferenceGrid::default_for(3);
        assert_eq!(g3.len(), 325);
        for g in [&g2, &g3] {
            for p in g.points() {
                validate_preference(p, g.n_objectives()).unwrap();
            }
        }
    }

    #[test]
    fn three_objective_grid_matches_peda_construction() {
        // PEDA: i = linspace(0,1,25); j = linspace(0, 1-i, 25 - index(i)); ω = (i, j, 1-i-j).
        let mut peda = Vec::new();
        for (a, i) in (0..25).map(|a| (a, a as f64 / 24.0)) {
            let n = 25 - a;
            for b in 0..n {
                let j = if n == 1 {
                    0.0
                } else {
                    (1.0 - i) * b as f64 / (n - 1) as f64
                };
                peda.push([i, j, 1.0 - i - j]);
            }
        }
        let g = PreferenceGrid::default_for(3);
        assert_eq!(peda.len(), g.len());
        for (p, q) in peda.iter().zip(g.points()) {
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() < 1e-12, "{p:?} vs {q:?}");
            }
        }
    }

    #[test]
    fn counts() {
        assert_eq!(PreferenceGrid::with_count(2, 11).unwrap().len(), 11);
        assert_eq!(PreferenceGrid::with_count(3, 325).unwrap().len(), 325);
        assert_eq!(PreferenceGrid::with_count(3, 6).unwrap().len(), 6);
        match PreferenceGrid::with_count(3, 100) {
            Err(GridError::Count { below, above, .. }) => {
                assert_eq!((below, above), (91, 105))
            }
            other => panic!("{other:?}"),
        }
        assert!(PreferenceGrid::with_count(2, 1).is_err());
        assert_eq!(PreferenceGrid::lattice(4, 3).unwrap().len(), 10);
    }
}
