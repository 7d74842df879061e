//! Checks the fast algorithms against independent, obviously-correct
//! brute-force versions on seeded random inputs, plus hand-computed cases.

use diffmorl_metrics::{
    hypervolume, hypervolume_with_progress, non_dominated, sparsity, summarize, try_non_dominated,
    FrontSummary, MetricsError,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The O(n²) definition: strictly non-dominated, duplicates kept once (first
/// index).
fn naive_non_dominated(points: &[Vec<f64>]) -> Vec<usize> {
    let dominates = |q: &[f64], p: &[f64]| {
        q.iter().zip(p).all(|(a, b)| a >= b) && q.iter().zip(p).any(|(a, b)| a > b)
    };
    (0..points.len())
        .filter(|&i| {
            let p = &points[i];
            !points.iter().any(|q| dominates(q, p)) && !points[..i].iter().any(|q| q == p)
        })
        .collect()
}

/// Union-of-boxes volume on the grid of distinct coordinates: a grid cell is
/// covered iff some point is >= the cell's upper corner in every coordinate.
fn brute_hypervolume(points: &[Vec<f64>], reference: &[f64]) -> f64 {
    let d = reference.len();
    let kept: Vec<&Vec<f64>> = points
        .iter()
        .filter(|p| p.iter().zip(reference).all(|(v, r)| v >= r))
        .collect();
    let axes: Vec<Vec<f64>> = (0..d)
        .map(|j| {
            let mut a: Vec<f64> = kept.iter().map(|p| p[j]).collect();
            a.push(reference[j]);
            a.sort_by(f64::total_cmp);
            a.dedup();
            a
        })
        .collect();
    let cells: Vec<usize> = axes.iter().map(|a| a.len() - 1).collect();
    if cells.contains(&0) {
        return 0.0;
    }
    let mut idx = vec![0usize; d];
    let mut total = 0.0;
    'outer: loop {
        let covered = kept
            .iter()
            .any(|p| (0..d).all(|j| p[j] >= axes[j][idx[j] + 1]));
        if covered {
            total += (0..d)
                .map(|j| axes[j][idx[j] + 1] - axes[j][idx[j]])
                .product::<f64>();
        }
        for j in 0..d {
            idx[j] += 1;
            if idx[j] < cells[j] {
                continue 'outer;
            }
            idx[j] = 0;
        }
        break;
    }
    total
}

fn random_points(rng: &mut ChaCha8Rng, n: usize, d: usize, ints: bool) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            (0..d)
                .map(|_| {
                    if ints {
                        // Few distinct values: many ties and exact duplicates,
                        // some below the reference 0.
                        f64::from(rng.random_range(-1..6i32))
                    } else {
                        rng.random_range(-0.2..1.0)
                    }
                })
                .collect()
        })
        .collect()
}

/// Points on the positive part of a sphere: no point dominates another.
fn sphere_points(rng: &mut ChaCha8Rng, n: usize, d: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            let v: Vec<f64> = (0..d).map(|_| rng.random_range(0.01..1.0)).collect();
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            v.into_iter().map(|x| x / norm).collect()
        })
        .collect()
}

fn assert_close(a: f64, b: f64, what: &str) {
    let tol = 1e-9 * a.abs().max(b.abs()).max(1.0);
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b}");
}

#[test]
fn non_dominated_matches_definition() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for d in 1..=5 {
        for trial in 0..200 {
            let n = rng.random_range(0..40);
            let pts = random_points(&mut rng, n, d, trial % 2 == 0);
            let expected = naive_non_dominated(&pts);
            assert_eq!(non_dominated(&pts), expected, "d={d} trial={trial} {pts:?}");
            assert_eq!(try_non_dominated(&pts).unwrap(), expected);
        }
    }
}

#[test]
fn hypervolume_matches_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (d, max_n, trials) in [
        (1, 30, 50),
        (2, 30, 300),
        (3, 30, 300),
        (4, 16, 200),
        (5, 8, 40),
    ] {
        for trial in 0..trials {
            let n = rng.random_range(0..=max_n);
            let ints = trial % 3 == 0;
            let pts = if trial % 5 == 4 {
                sphere_points(&mut rng, n, d)
            } else {
                random_points(&mut rng, n, d, ints)
            };
            let reference: Vec<f64> = if trial % 4 == 1 {
                (0..d).map(|_| rng.random_range(-0.5..0.3)).collect()
            } else {
                vec![0.0; d]
            };
            let fast = hypervolume(&pts, &reference).unwrap();
            let slow = brute_hypervolume(&pts, &reference);
            assert_close(fast, slow, &format!("d={d} trial={trial}"));
        }
    }
}

#[test]
fn hand_cases() {
    let r2 = [0.0, 0.0];
    assert_eq!(
        hypervolume(&[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]], &r2).unwrap(),
        6.0
    );
    // Order, dominated points and duplicates change nothing.
    let messy = [
        [2.0, 2.0],
        [3.0, 1.0],
        [1.0, 1.0],
        [1.0, 3.0],
        [2.0, 2.0],
        [0.0, 0.0],
    ];
    assert_eq!(hypervolume(&messy, &r2).unwrap(), 6.0);
    // Points below the reference are dropped even if they would add volume.
    let below = [
        [1.0, 3.0],
        [2.0, 2.0],
        [3.0, 1.0],
        [10.0, -0.5],
        [-1.0, 10.0],
    ];
    assert_eq!(hypervolume(&below, &r2).unwrap(), 6.0);
    // A point on the reference adds nothing.
    assert_eq!(hypervolume(&[[5.0, 0.0]], &r2).unwrap(), 0.0);

    // 3-D: boxes 2×1×1, 1×2×1, 1×1×2 overlap in the unit cube: 3·2 − 3·1 + 1 = 4.
    let pts3 = [[2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]];
    assert_eq!(hypervolume(&pts3, &[0.0; 3]).unwrap(), 4.0);
    // Add a point covering (0,3)×(0,3)×(0,0.5): 4 + 9·0.5 − overlap(3 unit-ish
    // boxes cut at z = 0.5: area 2+2+1−1−1−1+1 = 3)·0.5 = 4 + 4.5 − 1.5 = 7.
    let mut pts3b = pts3.to_vec();
    pts3b.push([3.0, 3.0, 0.5]);
    assert_eq!(hypervolume(&pts3b, &[0.0; 3]).unwrap(), 7.0);
    // 4-D single box and two nested boxes.
    assert_eq!(
        hypervolume(&[[1.0, 2.0, 3.0, 4.0]], &[0.0; 4]).unwrap(),
        24.0
    );
    assert_eq!(
        hypervolume(&[[1.0, 2.0, 3.0, 4.0], [0.5, 1.0, 1.0, 1.0]], &[0.0; 4]).unwrap(),
        24.0
    );
    // 1-D.
    assert_eq!(hypervolume(&[[2.0], [5.0], [-1.0]], &[1.0]).unwrap(), 4.0);

    // Single point, empty set.
    assert_eq!(hypervolume(&[[2.0, 3.0]], &r2).unwrap(), 6.0);
    let empty: Vec<Vec<f64>> = vec![];
    assert_eq!(hypervolume(&empty, &r2).unwrap(), 0.0);
    assert_eq!(sparsity(&empty).unwrap(), 0.0);
    assert!(non_dominated(&empty).is_empty());
}

#[test]
fn errors_name_the_problem() {
    let r2 = [0.0, 0.0];
    let ragged = vec![vec![1.0, 2.0], vec![1.0, 2.0], vec![3.0]];
    assert_eq!(
        hypervolume(&ragged, &r2),
        Err(MetricsError::DimensionMismatch {
            what: "points",
            index: 2,
            expected: 2,
            got: 1
        })
    );
    let nan = vec![vec![1.0, 2.0], vec![1.0, f64::NAN]];
    assert!(matches!(
        sparsity(&nan),
        Err(MetricsError::NonFinite {
            what: "points",
            index: 1,
            coordinate: 1,
            ..
        })
    ));
    assert_eq!(
        hypervolume(&[[1.0, 2.0]], &[0.0; 3]),
        Err(MetricsError::ReferenceLength {
            expected: 2,
            got: 3
        })
    );
    assert!(matches!(
        hypervolume(&[[1.0, 2.0]], &[0.0, f64::NEG_INFINITY]),
        Err(MetricsError::NonFiniteReference { coordinate: 1, .. })
    ));
    let zero: Vec<Vec<f64>> = vec![vec![]];
    assert_eq!(
        hypervolume(&zero, &[]),
        Err(MetricsError::ZeroDimension { what: "points" })
    );
    let empty: Vec<Vec<f64>> = vec![];
    assert_eq!(
        hypervolume(&empty, &[]),
        Err(MetricsError::ZeroDimension { what: "reference" })
    );
    // Messages carry the context.
    let msg = hypervolume(&ragged, &r2).unwrap_err().to_string();
    assert!(
        msg.contains("points[2]") && msg.contains('1') && msg.contains('2'),
        "{msg}"
    );
}

#[test]
fn summary_counts_and_serde() {
    let pts = [
        [1.0, 5.0],
        [2.0, 3.0],
        [4.0, 1.0],
        [2.0, 3.0],
        [0.5, 0.5],
        [-1.0, 9.0],
    ];
    let s = summarize(&pts, &[0.0, 0.0]).unwrap();
    // HV of (1,5),(2,3),(4,1): 1·5 + 1·3 + 2·1 = 10.
    assert_eq!(s.hv, 10.0);
    // SP front keeps the duplicate (PEDA): 13 / (4 − 1).
    assert!((s.sp - 13.0 / 3.0).abs() < 1e-15);
    assert_eq!(s.n_points, 6);
    // (-1, 9) is non-dominated among all points; the duplicate counts once.
    assert_eq!(s.n_nondominated, 4);
    let json = serde_json::to_string(&s).unwrap();
    let back: FrontSummary = serde_json::from_str(&json).unwrap();
    assert_eq!(back, s);
}

/// 50 000 points must be handled by the O(n log n) paths; this test finishes
/// in a fraction of a second at the test profile's opt-level 1 and would take
/// minutes if anything were quadratic. No timing assertion (CI noise).
#[test]
fn large_fronts_are_not_quadratic() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 50_000;
    // Uniform cube: small front. Sphere: every point on the front, which is
    // the worst case for the staircases.
    for d in [2, 3] {
        for pts in [
            random_points(&mut rng, n, d, false),
            sphere_points(&mut rng, n, d),
        ] {
            let nd = non_dominated(&pts);
            let hv = hypervolume(&pts, &vec![0.0; d]).unwrap();
            let sp = sparsity(&pts).unwrap();
            assert!(!nd.is_empty() && hv > 0.0 && sp >= 0.0);
        }
    }
    // All-front check for the sphere: nothing can be dominated.
    let pts = sphere_points(&mut rng, n, 3);
    assert_eq!(non_dominated(&pts).len(), n);
    // HV of a fine sphere sample approaches the octant volume π/6 from below.
    let hv = hypervolume(&pts, &[0.0; 3]).unwrap();
    assert!(hv < std::f64::consts::PI / 6.0 && hv > 0.45, "{hv}");
}

/// Slicing along the last coordinate with the (separately tested) (d-1)-D
/// hypervolume at every slice: for 4-D the algorithm this crate used before its
/// 4-D sweep, kept here as an independent check at sizes brute force cannot
/// reach (and, one level up, of the 5-D and 6-D sweeps).
fn sliced_hypervolume(points: &[Vec<f64>]) -> f64 {
    let d = points[0].len();
    let mut order: Vec<&Vec<f64>> = points.iter().collect();
    order.sort_by(|a, b| b[d - 1].total_cmp(&a[d - 1]));
    let mut slice: Vec<Vec<f64>> = Vec::new();
    let mut volume = 0.0;
    for (k, p) in order.iter().enumerate() {
        slice.push(p[..d - 1].to_vec());
        let next = order.get(k + 1).map_or(0.0, |q| q[d - 1]);
        volume += (p[d - 1] - next) * hypervolume(&slice, &vec![0.0; d - 1]).unwrap();
    }
    volume
}

/// 5 and 6 objectives: the limit-set sweep against slicing over the 4-D (5-D)
/// sweep, on whole fronts and tie-heavy sets.
#[test]
fn five_and_six_objective_sweeps_match_slicing() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for (d, n) in [(5, 150), (5, 150), (6, 60), (6, 60)] {
        for pts in [
            sphere_points(&mut rng, n, d),
            random_points(&mut rng, n, d, true)
                .into_iter()
                .map(|p| p.into_iter().map(|v| v.max(0.0)).collect())
                .collect(),
        ] {
            let fast = hypervolume(&pts, &vec![0.0; d]).unwrap();
            assert_close(fast, sliced_hypervolume(&pts), &format!("d={d}"));
        }
    }
}

/// The 4-D sweep against slicing, and the 4-D non-dominated filter against the
/// definition, on whole fronts (every point non-dominated), on tie-heavy integer
/// sets and on uniform ones, with progress reported up to the end.
#[test]
fn four_objective_sweep_matches_slicing() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for trial in 0..12 {
        let pts = match trial % 3 {
            0 => sphere_points(&mut rng, 400, 4),
            1 => random_points(&mut rng, 400, 4, true)
                .into_iter()
                .map(|p| p.into_iter().map(|v| v.max(0.0)).collect())
                .collect(),
            _ => random_points(&mut rng, 2000, 4, false)
                .into_iter()
                .map(|p| p.into_iter().map(|v| v.max(0.0)).collect())
                .collect(),
        };
        let mut calls = Vec::new();
        let fast = hypervolume_with_progress(&pts, &[0.0; 4], &mut |done, total| {
            calls.push((done, total))
        })
        .unwrap();
        assert_close(fast, sliced_hypervolume(&pts), &format!("trial={trial}"));
        assert_eq!(
            non_dominated(&pts),
            naive_non_dominated(&pts),
            "trial={trial}"
        );
        let &(done, total) = calls.last().unwrap();
        assert_eq!(done, total, "the last progress call reports the end");
        assert!(calls
            .windows(2)
            .all(|w| w[0].0 < w[1].0 && w[0].1 == w[1].1));
    }
    // A fine sphere sample's HV approaches the 4-ball's orthant volume π²/32
    // from below.
    let pts = sphere_points(&mut rng, 20_000, 4);
    let hv = hypervolume(&pts, &[0.0; 4]).unwrap();
    let orthant = std::f64::consts::PI.powi(2) / 32.0;
    assert!(hv < orthant && hv > 0.8 * orthant, "{hv} against {orthant}");
}

/// The paper's sizes: 501 evaluated preferences against a 50 000-trajectory dataset.
/// One linear scan per preference; no timing assertion.
#[test]
fn return_mismatch_at_spec_size() {
    use diffmorl_metrics::{match_reference, mean, mean_over, return_mismatch_per_preference};
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n_ref = 50_000;
    let reference_prefs: Vec<[f64; 2]> = (0..n_ref)
        .map(|_| {
            let w = rng.random_range(0.0..1.0);
            [w, 1.0 - w]
        })
        .collect();
    let reference_returns: Vec<[f64; 2]> = reference_prefs
        .iter()
        .map(|w| [100.0 * w[0] + rng.random_range(0.0..5.0), 100.0 * w[1]])
        .collect();
    let eval_prefs: Vec<[f64; 2]> = (0..=500)
        .map(|i| {
            let w = f64::from(i) / 500.0;
            [w, 1.0 - w]
        })
        .collect();
    let eval_returns: Vec<[f64; 2]> = eval_prefs
        .iter()
        .map(|w| [100.0 * w[0], 100.0 * w[1]])
        .collect();
    let rm = return_mismatch_per_preference(
        &eval_prefs,
        &eval_returns,
        &reference_prefs,
        &reference_returns,
    )
    .unwrap();
    let matched = match_reference(&eval_prefs, &reference_prefs, &reference_returns).unwrap();
    assert_eq!(rm.len(), 501);
    // Spot-check against a direct scan for a few preferences.
    for e in [0usize, 137, 250, 500] {
        let w = eval_prefs[e];
        let dist = |r: &[f64; 2]| (w[0] - r[0]).abs() + (w[1] - r[1]).abs();
        let best = reference_prefs
            .iter()
            .map(dist)
            .fold(f64::INFINITY, f64::min);
        let r = matched[e];
        assert!(dist(&reference_prefs[r]) <= best + 1e-12);
        let g = reference_returns[r];
        assert_close(
            rm[e],
            (g[0] - eval_returns[e][0]).abs() + (g[1] - eval_returns[e][1]).abs(),
            "rm",
        );
    }
    let lacking: Vec<bool> = eval_prefs
        .iter()
        .map(|w| (0.4..=0.6).contains(&w[0]))
        .collect();
    assert!(mean_over(&rm, &lacking).unwrap().is_some());
    assert!(mean(&rm).unwrap() >= 0.0);
}

/// Finite points whose metrics overflow f64 are refused with the metric's name, not
/// returned as infinity (which JSON would write as null).
#[test]
fn metrics_that_overflow_are_refused() {
    use diffmorl_metrics::MetricsError;
    let huge = vec![vec![1e308, 1e308], vec![1.5e308, 0.5e308]];
    for e in [
        diffmorl_metrics::hypervolume(&huge, &[0.0, 0.0]).unwrap_err(),
        diffmorl_metrics::sparsity(&huge).unwrap_err(),
    ] {
        assert!(matches!(e, MetricsError::NotRepresentable { .. }), "{e}");
        assert!(e.to_string().contains("overflows"), "{e}");
    }
    let far = vec![vec![-1e308, -1e308]];
    let e = diffmorl_metrics::return_mismatch_per_preference(
        &[vec![0.5, 0.5]],
        &[vec![1e308, 1e308]],
        &[vec![0.5, 0.5]],
        &far,
    )
    .unwrap_err();
    assert!(e.to_string().contains("return mismatch"), "{e}");
    // Large but representable values still work.
    assert!(
        diffmorl_metrics::hypervolume(&[vec![1e150, 1e150]], &[0.0, 0.0])
            .unwrap()
            .is_finite()
    );
}

/// EUM, IGD and cardinality against their definitions written out as loops, on seeded
/// random sets with ties, duplicates and dominated points; and the equalities
/// morl-baselines relies on when it computes them on the filtered front.
#[test]
fn eum_igd_and_cardinality_match_their_definitions() {
    use diffmorl_metrics::{cardinality, expected_utility, igd, multi_policy_metrics};
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for d in 1..=4 {
        for trial in 0..100 {
            let n = rng.random_range(1..30);
            let pts = random_points(&mut rng, n, d, trial % 2 == 0);
            let weights: Vec<Vec<f64>> = (0..rng.random_range(1..12))
                .map(|_| {
                    let raw: Vec<f64> = (0..d).map(|_| rng.random_range(0.0..1.0)).collect();
                    let s: f64 = raw.iter().sum();
                    raw.into_iter().map(|v| v / s).collect()
                })
                .collect();
            let n_ref = rng.random_range(1..15);
            let reference = random_points(&mut rng, n_ref, d, false);
            // mean over weights of max over points of w · p
            let mut eum = 0.0;
            for w in &weights {
                let mut best = f64::NEG_INFINITY;
                for p in &pts {
                    best = best.max(w.iter().zip(p).map(|(a, b)| a * b).sum::<f64>());
                }
                eum += best;
            }
            eum /= weights.len() as f64;
            // mean over reference points of min Euclidean distance
            let naive_igd = |est: &[Vec<f64>]| {
                reference
                    .iter()
                    .map(|r| {
                        est.iter()
                            .map(|p| {
                                r.iter()
                                    .zip(p)
                                    .map(|(a, b)| (a - b).powi(2))
                                    .sum::<f64>()
                                    .sqrt()
                            })
                            .fold(f64::INFINITY, f64::min)
                    })
                    .sum::<f64>()
                    / reference.len() as f64
            };
            let front: Vec<Vec<f64>> = naive_non_dominated(&pts)
                .into_iter()
                .map(|i| pts[i].clone())
                .collect();
            let what = format!("d={d} trial={trial}");
            assert_close(expected_utility(&pts, &weights).unwrap(), eum, &what);
            assert_close(expected_utility(&front, &weights).unwrap(), eum, &what);
            assert_close(igd(&reference, &pts).unwrap(), naive_igd(&pts), &what);
            assert_eq!(cardinality(&pts).unwrap(), front.len(), "{what}");
            let m = multi_policy_metrics(&pts, &weights, Some(&reference[..])).unwrap();
            assert_eq!(m.cardinality, front.len(), "{what}");
            assert_close(m.eum, eum, &what);
            assert_close(m.igd.unwrap(), naive_igd(&front), &what);
            // The front never lies closer to the reference than all the points do.
            assert!(m.igd.unwrap() >= igd(&reference, &pts).unwrap());
        }
    }
}

#[test]
fn utility_and_maximum_utility_loss_match_their_definitions() {
    use diffmorl_metrics::{maximum_utility_loss, utility_per_preference, utility_summary};
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut undefined_seen = 0;
    for d in 1..=4 {
        for trial in 0..100 {
            let n = rng.random_range(1..30);
            let data = random_points(&mut rng, n, d, trial % 2 == 0);
            let front: Vec<Vec<f64>> = naive_non_dominated(&data)
                .into_iter()
                .map(|i| data[i].clone())
                .collect();
            let n_prefs = rng.random_range(1..20);
            let prefs: Vec<Vec<f64>> = (0..n_prefs)
                .map(|k| {
                    // Some simplex vertices (weights with zeros), the rest random.
                    if k < d && trial % 3 == 0 {
                        (0..d).map(|j| f64::from(u8::from(j == k))).collect()
                    } else {
                        let raw: Vec<f64> = (0..d).map(|_| rng.random_range(0.0..1.0)).collect();
                        let s: f64 = raw.iter().sum();
                        raw.into_iter().map(|v| v / s).collect()
                    }
                })
                .collect();
            let returns = random_points(&mut rng, n_prefs, d, false);
            let z: Vec<f64> = if trial % 4 == 1 {
                (0..d).map(|_| rng.random_range(-1.0..0.5)).collect()
            } else {
                vec![0.0; d]
            };
            let what = format!("d={d} trial={trial}");
            // U: the formula, point by point, over every data point (not only the front).
            let naive: Vec<Option<f64>> = prefs
                .iter()
                .zip(&returns)
                .map(|(w, g)| {
                    let shift =
                        |p: &[f64]| -> Vec<f64> { p.iter().zip(&z).map(|(a, b)| a - b).collect() };
                    let den = data
                        .iter()
                        .map(|p| dot(w, &shift(p)))
                        .fold(f64::NEG_INFINITY, f64::max);
                    (den > 0.0).then(|| dot(w, &shift(g)) / den)
                })
                .collect();
            for set in [&data, &front] {
                let u = utility_per_preference(&prefs, &returns, set, &z).unwrap();
                assert_eq!(u.len(), naive.len(), "{what}");
                for (a, b) in u.iter().zip(&naive) {
                    match (a, b) {
                        (Some(a), Some(b)) => assert_close(*a, *b, &what),
                        (None, None) => undefined_seen += 1,
                        _ => panic!("{what}: {a:?} vs {b:?}"),
                    }
                }
            }
            // The summary: sorted values, 10th percentile by the textbook linear rule.
            let u = utility_per_preference(&prefs, &returns, &data, &z).unwrap();
            let mut defined: Vec<f64> = u.iter().flatten().copied().collect();
            match utility_summary(&u) {
                None => assert!(defined.is_empty(), "{what}"),
                Some(s) => {
                    defined.sort_by(f64::total_cmp);
                    let m = defined.len();
                    let h = (m - 1) as f64 * 0.1;
                    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
                    let p10 = defined[lo] + (h - lo as f64) * (defined[hi] - defined[lo]);
                    assert_close(s.p10, p10, &what);
                    assert_close(s.mean, defined.iter().sum::<f64>() / m as f64, &what);
                    assert_eq!(s.min, defined[0], "{what}");
                    let share =
                        |t: f64| defined.iter().filter(|&&v| v < t).count() as f64 / m as f64;
                    assert_eq!(s.share_below_0_9, share(0.9), "{what}");
                    assert_eq!(s.share_below_0_5, share(0.5), "{what}");
                    assert_eq!((s.defined, s.undefined), (m, u.len() - m), "{what}");
                    assert!(s.min <= s.p10, "{what}");
                }
            }
            // MUL: the largest loss over the weights, with dominated points in either set
            // or not.
            let n_ref = rng.random_range(1..15);
            let reference = random_points(&mut rng, n_ref, d, false);
            let best = |w: &[f64], set: &[Vec<f64>]| {
                set.iter()
                    .map(|p| dot(w, p))
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let mul = prefs
                .iter()
                .map(|w| best(w, &reference) - best(w, &data))
                .fold(f64::NEG_INFINITY, f64::max);
            assert_close(
                maximum_utility_loss(&data, &reference, &prefs).unwrap(),
                mul,
                &what,
            );
            assert_close(
                maximum_utility_loss(&front, &reference, &prefs).unwrap(),
                mul,
                &what,
            );
            assert_eq!(
                maximum_utility_loss(&data, &data, &prefs).unwrap(),
                0.0,
                "{what}"
            );
        }
    }
    // The random sets include points below z in every direction, so the undefined case
    // is exercised, not only the defined one.
    assert!(undefined_seen > 0);
}
