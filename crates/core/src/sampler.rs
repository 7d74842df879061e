//! The D4MORL preference samplers (the paper's §5.1; PEDA `data_generation/collect_env_new.py`).
//!
//! D4MORL names three preference distributions after how much of the simplex they cover:
//! `uniform` (the paper's High-H), `wide` (Med-H) and `narrow` (Low-H). All three live
//! inside per-objective bounds `[lo, hi]`, which D4MORL takes from the behaviour policies'
//! normalised objective vectors; for the built-in tasks the bounds are a user choice
//! (default: the whole simplex).

use rand::Rng as _;
use rand_distr::{Distribution, Exp1, Gamma};
use serde::{Deserialize, Serialize};

use crate::seed::Rng;

/// Which D4MORL distribution to draw from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    /// Flat Dirichlet rejected into the bounds (High-H).
    Uniform,
    /// Dirichlet with concentrations α ~ U(0, 1e7)ⁿ mapped affinely into the bounds (Med-H).
    Wide,
    /// As `Wide` with α ~ U(1e7/3, 2e7/3)ⁿ and the bounds shrunk by a third at each end (Low-H).
    Narrow,
}

impl std::str::FromStr for SamplerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "uniform" => Ok(Self::Uniform),
            "wide" => Ok(Self::Wide),
            "narrow" => Ok(Self::Narrow),
            _ => Err(format!(
                "unknown preference distribution '{s}' (expected uniform, wide or narrow)"
            )),
        }
    }
}

/// Per-objective bounds `[lo_i, hi_i]` of sampled preferences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreferenceBounds {
    /// Lower bound per objective.
    pub lo: Vec<f64>,
    /// Upper bound per objective.
    pub hi: Vec<f64>,
}

/// Bounds that cannot contain any preference, or malformed bounds.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SamplerError {
    /// lo and hi differ in length or are empty.
    #[error(
        "preference bounds: lo has {lo} entries and hi has {hi}; expected the same non-zero count"
    )]
    Dimension {
        /// Entries of lo.
        lo: usize,
        /// Entries of hi.
        hi: usize,
    },
    /// A bound is outside [0, 1], not finite, or lo > hi.
    #[error(
        "preference bounds for objective {index}: [{lo:?}, {hi:?}] must satisfy 0 <= lo <= hi <= 1"
    )]
    Range {
        /// Objective.
        index: usize,
        /// Its lower bound.
        lo: f64,
        /// Its upper bound.
        hi: f64,
    },
    /// Σlo > 1 or Σhi < 1: no point of the simplex satisfies the bounds.
    #[error(
        "preference bounds exclude the whole simplex (sum of lo = {sum_lo}, sum of hi = {sum_hi})"
    )]
    Empty {
        /// Σ lo.
        sum_lo: f64,
        /// Σ hi.
        sum_hi: f64,
    },
    /// Rejection sampling found nothing after many tries.
    #[error("uniform preference sampling accepted nothing in {0} tries: the bounds are too tight")]
    Rejection(u64),
}

impl PreferenceBounds {
    /// The whole simplex: `[0, 1]` for every objective.
    pub fn simplex(n_objectives: usize) -> Self {
        Self {
            lo: vec![0.0; n_objectives],
            hi: vec![1.0; n_objectives],
        }
    }

    /// Checked bounds.
    pub fn new(lo: Vec<f64>, hi: Vec<f64>) -> Result<Self, SamplerError> {
        let b = Self { lo, hi };
        b.validate()?;
        Ok(b)
    }

    /// Bounds spanned by a set of objective vectors normalised to sum 1 (how D4MORL
    /// derives them from the behaviour policies' `objs`).
    pub fn from_normalised_objectives<P: AsRef<[f64]>>(objs: &[P]) -> Result<Self, SamplerError> {
        let n = objs.first().map(|o| o.as_ref().len()).unwrap_or(0);
        let mut lo = vec![f64::INFINITY; n];
        let mut hi = vec![f64::NEG_INFINITY; n];
        for o in objs {
            let o = o.as_ref();
            let s: f64 = o.iter().sum();
            for i in 0..n.min(o.len()) {
                let w = o[i] / s;
                lo[i] = lo[i].min(w);
                hi[i] = hi[i].max(w);
            }
        }
        Self::new(lo, hi)
    }

    /// Number of objectives.
    pub fn n_objectives(&self) -> usize {
        self.lo.len()
    }

    /// Checks shape, ranges and non-emptiness.
    pub fn validate(&self) -> Result<(), SamplerError> {
        if self.lo.len() != self.hi.len() || self.lo.is_empty() {
            return Err(SamplerError::Dimension {
                lo: self.lo.len(),
                hi: self.hi.len(),
            });
        }
        for (index, (&lo, &hi)) in self.lo.iter().zip(&self.hi).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 1.0) {
                return Err(SamplerError::Range { index, lo, hi });
            }
        }
        let sum_lo: f64 = self.lo.iter().sum();
        let sum_hi: f64 = self.hi.iter().sum();
        if sum_lo > 1.0 + 1e-12 || sum_hi < 1.0 - 1e-12 {
            return Err(SamplerError::Empty { sum_lo, sum_hi });
        }
        Ok(())
    }

    /// True if every component of `pref` lies within its bounds.
    pub fn contains(&self, pref: &[f64]) -> bool {
        pref.iter()
            .zip(self.lo.iter().zip(&self.hi))
            .all(|(&w, (&lo, &hi))| lo - 1e-12 <= w && w <= hi + 1e-12)
    }

    /// The narrow sampler's bounds: each interval shrunk by a third of its width at both ends.
    pub fn shrunk_by_thirds(&self) -> Self {
        let (lo, hi) = self
            .lo
            .iter()
            .zip(&self.hi)
            .map(|(&lo, &hi)| {
                let third = (hi - lo) / 3.0;
                (lo + third, hi - third)
            })
            .unzip();
        Self { lo, hi }
    }
}

/// Draws preferences from one of the D4MORL distributions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreferenceSampler {
    /// The distribution.
    pub kind: SamplerKind,
    /// The per-objective bounds (before the narrow sampler's shrinking).
    pub bounds: PreferenceBounds,
}

/// Rejection sampling gives up after this many draws for one preference.
const MAX_REJECTIONS: u64 = 10_000_000;

impl PreferenceSampler {
    /// A sampler; fails on malformed bounds.
    pub fn new(kind: SamplerKind, bounds: PreferenceBounds) -> Result<Self, SamplerError> {
        bounds.validate()?;
        Ok(Self { kind, bounds })
    }

    /// Number of objectives.
    pub fn n_objectives(&self) -> usize {
        self.bounds.n_objectives()
    }

    /// One preference.
    pub fn sample(&self, rng: &mut Rng) -> Result<Vec<f64>, SamplerError> {
        match self.kind {
            SamplerKind::Uniform => {
                for _ in 0..MAX_REJECTIONS {
                    // Exp(1) draws normalised to sum 1 are a flat Dirichlet.
                    let k: Vec<f64> = (0..self.n_objectives()).map(|_| Exp1.sample(rng)).collect();
                    let s: f64 = k.iter().sum();
                    let w: Vec<f64> = k.iter().map(|x| x / s).collect();
                    if self.bounds.contains(&w) {
                        return Ok(w);
                    }
                }
                Err(SamplerError::Rejection(MAX_REJECTIONS))
            }
            SamplerKind::Wide => Ok(affine_dirichlet(rng, &self.bounds, 0.0, 1e7)),
            SamplerKind::Narrow => Ok(affine_dirichlet(
                rng,
                &self.bounds.shrunk_by_thirds(),
                1e7 / 3.0,
                2e7 / 3.0,
            )),
        }
    }

    /// `n` preferences from one generator.
    pub fn sample_many(&self, rng: &mut Rng, n: usize) -> Result<Vec<Vec<f64>>, SamplerError> {
        (0..n).map(|_| self.sample(rng)).collect()
    }
}

/// ω ~ Dir(α) with α_i ~ U(a_lo, a_hi), then ω ← ω·(hi − lo) + lo, renormalised.
fn affine_dirichlet(rng: &mut Rng, bounds: &PreferenceBounds, a_lo: f64, a_hi: f64) -> Vec<f64> {
    let n = bounds.n_objectives();
    let g: Vec<f64> = (0..n)
        .map(|_| {
            // U(0, 1e7) can return exactly 0, which is not a valid Gamma shape.
            let alpha = rng.random_range(a_lo..a_hi).max(f64::MIN_POSITIVE);
            Gamma::new(alpha, 1.0).expect("positive shape").sample(rng)
        })
        .collect();
    let s: f64 = g.iter().sum();
    let mut w: Vec<f64> = if s > 0.0 {
        g.iter().map(|x| x / s).collect()
    } else {
        vec![1.0 / n as f64; n]
    };
    for (wi, (lo, hi)) in w.iter_mut().zip(bounds.lo.iter().zip(&bounds.hi)) {
        *wi = *wi * (hi - lo) + lo;
    }
    let s: f64 = w.iter().sum();
    w.iter().map(|x| x / s).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{validate_preference, SeedStream};

    fn bounds2() -> PreferenceBounds {
        PreferenceBounds::new(vec![0.2, 0.3], vec![0.7, 0.8]).unwrap()
    }

    #[test]
    fn uniform_respects_bounds_and_is_flat() {
        let s = PreferenceSampler::new(SamplerKind::Uniform, bounds2()).unwrap();
        let mut rng = SeedStream::new(1, "t").rng(0);
        let ws = s.sample_many(&mut rng, 20_000).unwrap();
        let mut hist = [0usize; 5];
        for w in &ws {
            validate_preference(w, 2).unwrap();
            assert!(s.bounds.contains(w));
            hist[(((w[0] - 0.2) / 0.5 * 5.0) as usize).min(4)] += 1;
        }
        // Flat Dirichlet on 2 objectives is uniform in ω0: each fifth gets about 4000.
        for h in hist {
            assert!((3600..4400).contains(&h), "{hist:?}");
        }
    }

    #[test]
    fn wide_and_narrow_stay_in_their_bounds() {
        let mut rng = SeedStream::new(2, "t").rng(0);
        let b = PreferenceBounds::new(vec![0.1, 0.2, 0.1], vec![0.6, 0.7, 0.5]).unwrap();
        let wide = PreferenceSampler::new(SamplerKind::Wide, b.clone()).unwrap();
        let narrow = PreferenceSampler::new(SamplerKind::Narrow, b.clone()).unwrap();
        let nb = b.shrunk_by_thirds();
        let (mut wide_min, mut wide_max) = (1.0f64, 0.0f64);
        let (mut narrow_min, mut narrow_max) = (1.0f64, 0.0f64);
        for _ in 0..2000 {
            let w = wide.sample(&mut rng).unwrap();
            validate_preference(&w, 3).unwrap();
            let v = narrow.sample(&mut rng).unwrap();
            validate_preference(&v, 3).unwrap();
            // After renormalisation a point can leave the box slightly; it stays near it.
            for i in 0..3 {
                assert!(w[i] > b.lo[i] * 0.5 && w[i] < b.hi[i] * 1.5);
                assert!(v[i] > nb.lo[i] * 0.8 && v[i] < nb.hi[i] * 1.2);
            }
            (wide_min, wide_max) = (wide_min.min(w[0]), wide_max.max(w[0]));
            (narrow_min, narrow_max) = (narrow_min.min(v[0]), narrow_max.max(v[0]));
        }
        // Narrow covers clearly less of the simplex than wide.
        assert!(narrow_max - narrow_min < 0.6 * (wide_max - wide_min));
    }

    #[test]
    fn same_seed_same_preferences() {
        let s = PreferenceSampler::new(SamplerKind::Wide, bounds2()).unwrap();
        let a = s
            .sample_many(&mut SeedStream::new(3, "t").rng(0), 10)
            .unwrap();
        let b = s
            .sample_many(&mut SeedStream::new(3, "t").rng(0), 10)
            .unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn bad_bounds_are_rejected() {
        assert!(matches!(
            PreferenceBounds::new(vec![0.6, 0.6], vec![0.9, 0.9]),
            Err(SamplerError::Empty { .. })
        ));
        assert!(matches!(
            PreferenceBounds::new(vec![0.5], vec![0.4]),
            Err(SamplerError::Range { .. })
        ));
        assert!(PreferenceBounds::new(vec![0.0], vec![1.0, 1.0]).is_err());
        let b = PreferenceBounds::from_normalised_objectives(&[[1.0, 3.0], [3.0, 1.0]]).unwrap();
        assert_eq!(b.lo, vec![0.25, 0.25]);
        assert_eq!(b.hi, vec![0.75, 0.75]);
    }
}
