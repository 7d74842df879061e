//! Preference-lacking regions and the classification of evaluated preferences.
//!
//! The paper's incomplete datasets (§4.1, App. B.2) remove every trajectory whose
//! preference lies in a union of L1 balls. Its "radius r" is per objective: the ball
//! B(c, r) rejects ‖ω − c‖₁ ≤ r · n_objectives (centre [0.5, 0.5], radius 0.1 rejects
//! ω0 ∈ [0.4, 0.6]). Evaluated preferences are then in-distribution, interpolation
//! (inside a lacking region) or extrapolation (outside the data's preference range).

use serde::{Deserialize, Serialize};

/// Slack for boundary comparisons, so that grid points lying exactly on a ball's
/// boundary (e.g. ω0 = 0.4 for the example above) are inside despite round-off.
const BOUNDARY_EPS: f64 = 1e-9;

/// One L1 ball with the paper's per-objective radius convention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct L1Ball {
    /// Centre (a preference).
    pub center: Vec<f64>,
    /// Paper radius r; the ball is ‖ω − c‖₁ ≤ r · n_objectives.
    pub radius: f64,
}

impl L1Ball {
    /// The L1 threshold ε = r · n_objectives.
    pub fn epsilon(&self) -> f64 {
        self.radius * self.center.len() as f64
    }

    /// True if ‖ω − c‖₁ ≤ ε.
    pub fn contains(&self, pref: &[f64]) -> bool {
        let d: f64 = pref
            .iter()
            .zip(&self.center)
            .map(|(a, b)| (a - b).abs())
            .sum();
        d <= self.epsilon() + BOUNDARY_EPS
    }
}

/// A union of L1 balls (possibly empty: a complete dataset).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LackingRegion {
    /// The balls.
    pub balls: Vec<L1Ball>,
}

/// A malformed lacking region.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegionError {
    /// Centres and radii given in different numbers.
    #[error("{centers} centre(s) but {radii} radius/radii: give one --radius per --center")]
    Count {
        /// Centres given.
        centers: usize,
        /// Radii given.
        radii: usize,
    },
    /// A centre has the wrong number of components or is not a preference.
    #[error("centre {index}: {reason}")]
    Center {
        /// Which centre.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A radius is negative or not finite.
    #[error("radius {index} is {radius}; expected a finite number >= 0")]
    Radius {
        /// Which radius.
        index: usize,
        /// Its value.
        radius: f64,
    },
}

impl LackingRegion {
    /// Builds a region from paired centres and radii, checking each centre is a
    /// preference over `n_objectives` objectives.
    pub fn new(
        centers: Vec<Vec<f64>>,
        radii: Vec<f64>,
        n_objectives: usize,
    ) -> Result<Self, RegionError> {
        if centers.len() != radii.len() {
            return Err(RegionError::Count {
                centers: centers.len(),
                radii: radii.len(),
            });
        }
        let mut balls = Vec::with_capacity(centers.len());
        for (index, (center, radius)) in centers.into_iter().zip(radii).enumerate() {
            crate::validate_preference(&center, n_objectives).map_err(|e| RegionError::Center {
                index,
                reason: e.to_string(),
            })?;
            if !(radius.is_finite() && radius >= 0.0) {
                return Err(RegionError::Radius { index, radius });
            }
            balls.push(L1Ball { center, radius });
        }
        Ok(Self { balls })
    }

    /// True if no ball is defined.
    pub fn is_empty(&self) -> bool {
        self.balls.is_empty()
    }

    /// True if `pref` lies in any ball.
    pub fn contains(&self, pref: &[f64]) -> bool {
        self.balls.iter().any(|b| b.contains(pref))
    }
}

/// Where an evaluated preference lies relative to the training data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreferenceKind {
    /// Inside the data's preference range and outside every lacking region.
    InDistribution,
    /// Inside a lacking region (within the data's range).
    Interpolation,
    /// Outside the data's per-objective preference range.
    Extrapolation,
}

impl PreferenceKind {
    /// Lower-case label used in tables and files.
    pub fn label(self) -> &'static str {
        match self {
            Self::InDistribution => "in_distribution",
            Self::Interpolation => "interpolation",
            Self::Extrapolation => "extrapolation",
        }
    }
}

/// The training data's preference support: per-objective range minus a lacking region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreferenceRegion {
    /// Smallest preference component per objective in the training data.
    pub pref_min: Vec<f64>,
    /// Largest preference component per objective in the training data.
    pub pref_max: Vec<f64>,
    /// Regions removed from the data.
    pub lacking: LackingRegion,
}

impl PreferenceRegion {
    /// Classifies one preference. Outside the range wins over inside a ball: a ball that
    /// sticks out of the data's range does not turn extrapolation into interpolation.
    pub fn classify(&self, pref: &[f64]) -> PreferenceKind {
        let inside_range = pref
            .iter()
            .zip(self.pref_min.iter().zip(&self.pref_max))
            .all(|(&w, (&lo, &hi))| lo - BOUNDARY_EPS <= w && w <= hi + BOUNDARY_EPS);
        if !inside_range {
            PreferenceKind::Extrapolation
        } else if self.lacking.contains(pref) {
            PreferenceKind::Interpolation
        } else {
            PreferenceKind::InDistribution
        }
    }

    /// The preference of the data's range nearest to `pref` (Euclidean): `pref` itself
    /// when it lies inside the per-objective range [`Self::pref_min`], [`Self::pref_max`],
    /// else its projection onto that box intersected with the simplex. Lacking regions
    /// are ignored: they lie inside the range, and planning into them is what the
    /// paper's interpolation asks for.
    ///
    /// The projection is `ω'_i = clamp(ω_i − τ, lo_i, hi_i)` with the one τ that makes
    /// `Σ ω'_i = 1` (the KKT conditions of the projection onto a box under one equality),
    /// found by bisection. A range that holds no preference (Σ lo > 1 or Σ hi < 1,
    /// which no dataset's range can be) or a `pref` of another dimension is returned
    /// unchanged.
    ///
    /// ```
    /// use diffmorl_core::{LackingRegion, PreferenceRegion};
    /// let r = PreferenceRegion {
    ///     pref_min: vec![0.3, 0.4],
    ///     pref_max: vec![0.6, 0.7],
    ///     lacking: LackingRegion::default(),
    /// };
    /// assert_eq!(r.nearest_in_range(&[0.5, 0.5]), vec![0.5, 0.5]);
    /// let p = r.nearest_in_range(&[1.0, 0.0]);
    /// assert!((p[0] - 0.6).abs() < 1e-12 && (p[1] - 0.4).abs() < 1e-12);
    /// ```
    pub fn nearest_in_range(&self, pref: &[f64]) -> Vec<f64> {
        self.nearest_in_shrunk_range(pref, 0.0)
    }

    /// [`Self::nearest_in_range`], moved up to `margin` (preference units) further
    /// inside the range: the edges of a data range hold the fewest trajectories, so a
    /// planner asked for a preference outside the range is given one a little inside
    /// them. The move is `min(margin, d)`, `d` the largest coordinate distance of `pref`
    /// from the range (`max_i |ω_i − ω'_i|` to its projection ω'): a preference just
    /// outside lands just inside, the result is continuous in `pref`, and preferences
    /// inside the range are unchanged. Per objective the shrunk range keeps at least its
    /// midpoint.
    pub fn nearest_in_shrunk_range(&self, pref: &[f64], margin: f64) -> Vec<f64> {
        let (lo, hi) = (&self.pref_min, &self.pref_max);
        let edge = project_onto_box_simplex(pref, lo, hi);
        let outside = pref
            .iter()
            .zip(&edge)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let m = if margin.is_finite() {
            margin.max(0.0).min(outside)
        } else {
            0.0
        };
        if m == 0.0 {
            return edge;
        }
        let (lo_m, hi_m): (Vec<f64>, Vec<f64>) = lo
            .iter()
            .zip(hi)
            .map(|(&l, &h)| {
                let m = m.min(0.5 * (h - l).max(0.0));
                (l + m, h - m)
            })
            .unzip();
        let holds_a_preference = lo_m.iter().sum::<f64>() <= 1.0 + BOUNDARY_EPS
            && hi_m.iter().sum::<f64>() >= 1.0 - BOUNDARY_EPS;
        if holds_a_preference {
            project_onto_box_simplex(pref, &lo_m, &hi_m)
        } else {
            edge
        }
    }
}

/// The Euclidean projection of `pref` onto `{ω : lo ≤ ω ≤ hi, Σ ω = 1}` (see
/// [`PreferenceRegion::nearest_in_range`]); `pref` itself when it is inside, or when the
/// set is empty or of another dimension.
fn project_onto_box_simplex(pref: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    let d = pref.len();
    let inside = pref
        .iter()
        .zip(lo.iter().zip(hi))
        .all(|(&w, (&l, &h))| l <= w && w <= h);
    let holds_a_preference = lo.iter().sum::<f64>() <= 1.0 + BOUNDARY_EPS
        && hi.iter().sum::<f64>() >= 1.0 - BOUNDARY_EPS;
    if lo.len() != d || hi.len() != d || inside || !holds_a_preference {
        return pref.to_vec();
    }
    let at = |tau: f64| -> Vec<f64> {
        pref.iter()
            .zip(lo.iter().zip(hi))
            .map(|(&w, (&l, &h))| (w - tau).clamp(l, h))
            .collect()
    };
    // Σ clamp(ω_i − τ, lo_i, hi_i) falls from Σ hi to Σ lo as τ runs over [−span, span].
    let span = pref
        .iter()
        .zip(lo.iter().zip(hi))
        .map(|(&w, (&l, &h))| (w - l).abs().max((w - h).abs()))
        .fold(0.0, f64::max)
        + 1.0;
    let (mut a, mut b) = (-span, span);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if at(m).iter().sum::<f64>() > 1.0 {
            a = m;
        } else {
            b = m;
        }
    }
    at(0.5 * (a + b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_in_range_is_the_projection_onto_the_range_and_the_simplex() {
        let r = PreferenceRegion {
            pref_min: vec![0.2, 0.1, 0.1],
            pref_max: vec![0.5, 0.6, 0.4],
            lacking: LackingRegion::new(vec![vec![0.4, 0.3, 0.3]], vec![0.02], 3).unwrap(),
        };
        // Inside the range (also inside the lacking ball): unchanged.
        assert_eq!(r.nearest_in_range(&[0.4, 0.3, 0.3]), vec![0.4, 0.3, 0.3]);
        // Brute force over a fine lattice of the box ∩ simplex: no feasible point is
        // nearer than the projection, and the projection is feasible.
        let feasible = |p: &[f64]| {
            (p.iter().sum::<f64>() - 1.0).abs() < 1e-9
                && p.iter()
                    .zip(r.pref_min.iter().zip(&r.pref_max))
                    .all(|(&w, (&l, &h))| l - 1e-9 <= w && w <= h + 1e-9)
        };
        let dist = |a: &[f64], b: &[f64]| -> f64 {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let n = 200;
        for w in [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.1, 0.1, 0.8],
        ] {
            let p = r.nearest_in_range(&w);
            assert!(feasible(&p), "{w:?} → {p:?}");
            let mut best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let q = [
                        i as f64 / n as f64,
                        j as f64 / n as f64,
                        (n - i - j) as f64 / n as f64,
                    ];
                    if feasible(&q) {
                        best = best.min(dist(&w, &q));
                    }
                }
            }
            assert!(
                dist(&w, &p) <= best + 1e-9,
                "{w:?} → {p:?}: {} > {best}",
                dist(&w, &p)
            );
        }
        // The margin: far outside → `margin` inside the edge; just outside → as far inside
        // as it was outside; inside → unchanged.
        let r2m = PreferenceRegion {
            pref_min: vec![0.3, 0.4],
            pref_max: vec![0.6, 0.7],
            lacking: LackingRegion::default(),
        };
        let near = |w: f64| r2m.nearest_in_shrunk_range(&[w, 1.0 - w], 0.02)[0];
        assert!((near(1.0) - 0.58).abs() < 1e-9, "{}", near(1.0));
        assert!((near(0.0) - 0.32).abs() < 1e-9, "{}", near(0.0));
        assert!((near(0.605) - 0.595).abs() < 1e-9, "{}", near(0.605));
        assert!((near(0.45) - 0.45).abs() < 1e-12);
        assert!((near(0.6) - 0.6).abs() < 1e-12);
        // Two objectives: the nearer end of the range.
        let r2 = PreferenceRegion {
            pref_min: vec![0.3, 0.4],
            pref_max: vec![0.6, 0.7],
            lacking: LackingRegion::default(),
        };
        let p = r2.nearest_in_range(&[0.1, 0.9]);
        assert!(
            (p[0] - 0.3).abs() < 1e-12 && (p[1] - 0.7).abs() < 1e-12,
            "{p:?}"
        );
    }

    #[test]
    fn paper_example_radius_convention() {
        let r = LackingRegion::new(vec![vec![0.5, 0.5]], vec![0.1], 2).unwrap();
        assert!(r.contains(&[0.4, 0.6]));
        assert!(r.contains(&[0.6, 0.4]));
        assert!(r.contains(&[0.5, 0.5]));
        assert!(!r.contains(&[0.39, 0.61]));
        assert!(!r.contains(&[0.61, 0.39]));
    }

    #[test]
    fn several_balls_and_three_objectives() {
        let r =
            LackingRegion::new(vec![vec![0.2, 0.8], vec![0.8, 0.2]], vec![0.05, 0.1], 2).unwrap();
        assert!(r.contains(&[0.24, 0.76]));
        assert!(!r.contains(&[0.26, 0.74]));
        assert!(r.contains(&[0.89, 0.11]));
        assert!(!r.contains(&[0.5, 0.5]));
        let r3 = LackingRegion::new(vec![vec![1.0 / 3.0; 3]], vec![0.1], 3).unwrap();
        // ε = 0.3 in L1.
        assert!(r3.contains(&[0.4, 0.3, 0.3]));
        assert!(!r3.contains(&[0.5, 0.25, 0.25]));
    }

    #[test]
    fn malformed_regions() {
        assert!(matches!(
            LackingRegion::new(vec![vec![0.5, 0.5]], vec![], 2),
            Err(RegionError::Count { .. })
        ));
        assert!(matches!(
            LackingRegion::new(vec![vec![0.7, 0.7]], vec![0.1], 2),
            Err(RegionError::Center { index: 0, .. })
        ));
        assert!(matches!(
            LackingRegion::new(vec![vec![0.5, 0.5]], vec![-0.1], 2),
            Err(RegionError::Radius { .. })
        ));
    }

    #[test]
    fn classification() {
        let region = PreferenceRegion {
            pref_min: vec![0.1, 0.1],
            pref_max: vec![0.9, 0.9],
            lacking: LackingRegion::new(vec![vec![0.5, 0.5]], vec![0.1], 2).unwrap(),
        };
        assert_eq!(
            region.classify(&[0.05, 0.95]),
            PreferenceKind::Extrapolation
        );
        assert_eq!(region.classify(&[0.5, 0.5]), PreferenceKind::Interpolation);
        assert_eq!(region.classify(&[0.3, 0.7]), PreferenceKind::InDistribution);
        assert_eq!(region.classify(&[0.1, 0.9]), PreferenceKind::InDistribution);
    }
}
