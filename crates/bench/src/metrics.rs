//! Hypervolume, sparsity and non-dominated filtering on large seeded point sets: the cost
//! of `diffmorl metrics` (and of every evaluation's metrics) as the front grows.

use std::fmt;
use std::str::FromStr;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::BenchError;

/// How the points are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PointShape {
    /// On the positive part of the unit sphere: every point is on the front (the worst
    /// case for every algorithm).
    Sphere,
    /// Uniform in the unit cube: only a few hundred are on the front.
    Uniform,
}

impl FromStr for PointShape {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sphere" => Ok(Self::Sphere),
            "uniform" => Ok(Self::Uniform),
            _ => Err(format!(
                "unknown point shape '{s}' (expected sphere or uniform)"
            )),
        }
    }
}

/// What `bench metrics` times.
#[derive(Debug, Clone)]
pub struct MetricsOptions {
    /// Objectives (coordinates per point).
    pub objectives: usize,
    /// Point counts to time, one after the other.
    pub points: Vec<usize>,
    /// How the points are drawn.
    pub shape: PointShape,
    /// Seed of the points.
    pub seed: u64,
}

/// One point count's timings.
#[derive(Debug, Clone, Serialize)]
pub struct MetricsRow {
    /// Points.
    pub points: usize,
    /// Of them non-dominated.
    pub non_dominated: usize,
    /// Seconds of the non-dominated filter.
    pub filter_seconds: f64,
    /// Seconds of the hypervolume (reference at the origin).
    pub hypervolume_seconds: f64,
    /// Seconds of the sparsity.
    pub sparsity_seconds: f64,
    /// The hypervolume (so that runs can be compared).
    pub hypervolume: f64,
}

/// Timings per point count.
#[derive(Debug, Clone, Serialize)]
pub struct MetricsReport {
    /// Objectives.
    pub objectives: usize,
    /// How the points were drawn.
    pub shape: PointShape,
    /// Seed.
    pub seed: u64,
    /// One row per point count.
    pub rows: Vec<MetricsRow>,
}

/// Points of `shape` in `d` dimensions, seeded.
pub fn draw_points(shape: PointShape, n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| match shape {
            PointShape::Uniform => (0..d).map(|_| rng.random_range(0.0..1.0)).collect(),
            PointShape::Sphere => {
                // |N(0, 1)| per coordinate by Box–Muller, normalised: uniform on the
                // positive part of the sphere.
                let v: Vec<f64> = (0..d)
                    .map(|_| {
                        let (u1, u2): (f64, f64) = (
                            rng.random_range(f64::EPSILON..1.0),
                            rng.random_range(0.0..1.0),
                        );
                        ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()).abs()
                    })
                    .collect();
                let norm = v
                    .iter()
                    .map(|x| x * x)
                    .sum::<f64>()
                    .sqrt()
                    .max(f64::MIN_POSITIVE);
                v.into_iter().map(|x| x / norm).collect()
            }
        })
        .collect()
}

/// Times the filter, the hypervolume and the sparsity for each point count.
pub fn metrics(opts: &MetricsOptions) -> Result<MetricsReport, BenchError> {
    if opts.objectives == 0 {
        return Err(BenchError::Io("--objectives must be at least 1".into()));
    }
    let reference = vec![0.0; opts.objectives];
    let mut rows = Vec::new();
    for &n in &opts.points {
        let pts = draw_points(opts.shape, n, opts.objectives, opts.seed);
        let t = Instant::now();
        let non_dominated = diffmorl_metrics::non_dominated(&pts).len();
        let filter_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let hypervolume = diffmorl_metrics::hypervolume(&pts, &reference)?;
        let hypervolume_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        diffmorl_metrics::sparsity(&pts)?;
        let sparsity_seconds = t.elapsed().as_secs_f64();
        rows.push(MetricsRow {
            points: n,
            non_dominated,
            filter_seconds,
            hypervolume_seconds,
            sparsity_seconds,
            hypervolume,
        });
    }
    Ok(MetricsReport {
        objectives: opts.objectives,
        shape: opts.shape,
        seed: opts.seed,
        rows,
    })
}

impl fmt::Display for MetricsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} objectives, {:?} points (seed {}), one thread:",
            self.objectives, self.shape, self.seed
        )?;
        writeln!(
            f,
            "| points | non-dominated | filter (s) | hypervolume (s) | sparsity (s) | HV |"
        )?;
        write!(f, "|---:|---:|---:|---:|---:|---:|")?;
        for r in &self.rows {
            write!(
                f,
                "\n| {} | {} | {:.3} | {:.3} | {:.3} | {:.6} |",
                r.points,
                r.non_dominated,
                r.filter_seconds,
                r.hypervolume_seconds,
                r.sparsity_seconds,
                r.hypervolume
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_points_are_unit_and_mutually_non_dominated() {
        let pts = draw_points(PointShape::Sphere, 300, 4, 1);
        for p in &pts {
            let n: f64 = p.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((n - 1.0).abs() < 1e-12 && p.iter().all(|&x| x >= 0.0));
        }
        assert_eq!(diffmorl_metrics::non_dominated(&pts).len(), 300);
        assert_eq!(pts, draw_points(PointShape::Sphere, 300, 4, 1));
    }

    #[test]
    fn the_report_has_a_row_per_count() {
        let r = metrics(&MetricsOptions {
            objectives: 4,
            points: vec![10, 200],
            shape: PointShape::Uniform,
            seed: 0,
        })
        .unwrap();
        assert_eq!(r.rows.len(), 2);
        assert!(r.rows[1].non_dominated < 200 && r.rows[1].hypervolume > 0.0);
        assert_eq!(r.to_string().lines().count(), 5); // title, header, rule, 2 rows
        assert!("cube".parse::<PointShape>().is_err());
    }
}
