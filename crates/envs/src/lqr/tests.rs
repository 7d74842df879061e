//! Tests of the task and its exact solution.

use super::*;
use crate::policy::Policy;
use rand::Rng as _;

fn grid2(k: usize) -> Vec<Vec<f64>> {
    (0..k)
        .map(|i| {
            let w = i as f64 / (k - 1) as f64;
            vec![w, 1.0 - w]
        })
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn front_matches_spec_range() {
    let cfg = MoLqrConfig::default();
    let front = optimal_front(&cfg, &grid2(501)).unwrap();
    let lo = front
        .iter()
        .flatten()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let hi = front
        .iter()
        .flatten()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    // The front spans about −272 … −134 per objective.
    assert!((lo - -272.1744).abs() < 1e-3, "lo {lo}");
    assert!((hi - -134.4971).abs() < 1e-3, "hi {hi}");
    // Corners: ω = (1, 0) optimises objective 0 fully.
    assert!((front[500][0] - -134.4971).abs() < 1e-3);
    assert!((front[500][1] - -272.1744).abs() < 1e-3);
    // Symmetric midpoint: −100 · golden ratio.
    assert!((front[250][0] - front[250][1]).abs() < 1e-9);
    assert!((front[250][0] - -161.803_398_87).abs() < 1e-6);
}

#[test]
fn diagonal_returns_match_dense_solution() {
    let mut rng = Rng::seed_from_u64(21);
    for &(n, gamma, std) in &[(2usize, 1.0, 0.0), (3, 1.0, 0.7), (3, 0.93, 2.0)] {
        let cfg = MoLqrConfig {
            n_objectives: n,
            gamma,
            reset_noise_std: std,
            ..MoLqrConfig::default()
        };
        for _ in 0..5 {
            let mut pref: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
            let s: f64 = pref.iter().sum();
            pref.iter_mut().for_each(|v| *v /= s);
            let dense = LqrSolution::solve(&cfg, &pref)
                .unwrap()
                .expected_vector_return(&cfg.x0_mean(), std);
            let moments = vec![cfg.x0_scale.powi(2) + std * std; n];
            let fast = diagonal_vector_return(&cfg, &pref, &moments);
            for (a, b) in fast.iter().zip(&dense) {
                assert!((a - b).abs() < 1e-9 * b.abs(), "{a} vs {b}");
            }
        }
    }
}

#[test]
fn hv_references_are_documented_values() {
    let r2 = MoLqrConfig::with_objectives(2).hv_reference().unwrap();
    let r3 = MoLqrConfig::with_objectives(3).hv_reference().unwrap();
    assert_eq!(r2, vec![-350.0, -350.0]);
    assert_eq!(r3, vec![-400.0, -400.0, -400.0]);
    // The whole optimal front strictly dominates the reference.
    let f2 = optimal_front(&MoLqrConfig::default(), &grid2(101)).unwrap();
    assert!(f2.iter().flatten().all(|&v| v > -350.0 * 0.8));
}

#[test]
fn riccati_identity_and_bellman_optimality() {
    let mut rng = Rng::seed_from_u64(1);
    for &(n, gamma) in &[(2usize, 1.0), (3, 1.0), (3, 0.9)] {
        let cfg = MoLqrConfig {
            n_objectives: n,
            gamma,
            ..MoLqrConfig::default()
        };
        let mut pref: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
        let s: f64 = pref.iter().sum();
        pref.iter_mut().for_each(|v| *v /= s);
        let sol = LqrSolution::solve(&cfg, &pref).unwrap();
        let q = q_of_preference(&pref);
        let r = r_of_preference(&pref);
        for t in 0..cfg.horizon {
            // Textbook form P = Q + γP' − γ² P'(R + γP')⁻¹ P'.
            let p1 = sol.value_matrix(t + 1);
            let s_mat = linalg::add_scaled(&r, gamma, p1);
            let inv_p = linalg::spd_solve(&s_mat, p1, n).unwrap();
            let corr = linalg::matmul(p1, &inv_p, n);
            let textbook: Vec<f64> = (0..n * n)
                .map(|j| q[j] + gamma * p1[j] - gamma * gamma * corr[j])
                .collect();
            for (a, b) in textbook.iter().zip(sol.value_matrix(t)) {
                assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "t {t}: {a} vs {b}");
            }
            // Bellman: V_t(x) = max_u r(x,u) + γ V_{t+1}(x + u), attained at −K_t x.
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
            let q_value = |u: &[f64]| {
                let xn: Vec<f64> = x.iter().zip(u).map(|(a, b)| a + b).collect();
                -linalg::quad_form(&q, &x) - linalg::quad_form(&r, u)
                    + gamma * sol.value(t + 1, &xn)
            };
            let u_star = sol.action(t, &x);
            let best = q_value(&u_star);
            assert!((best - sol.value(t, &x)).abs() < 1e-9 * (1.0 + best.abs()));
            for _ in 0..20 {
                let du: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
                let u: Vec<f64> = u_star.iter().zip(&du).map(|(a, b)| a + b).collect();
                assert!(q_value(&u) < best);
            }
        }
        assert!(sol.value_matrix(cfg.horizon).iter().all(|&v| v == 0.0));
    }
}

#[test]
fn optimal_return_equals_rollout_and_env() {
    for n in [2usize, 3] {
        let cfg = MoLqrConfig::with_objectives(n);
        let mut env = MoLqr::new(cfg.clone()).unwrap();
        let mut pref = vec![0.15; n];
        pref[0] = 1.0 - 0.15 * (n as f64 - 1.0);
        let sol = LqrSolution::solve(&cfg, &pref).unwrap();
        let x0 = cfg.x0_mean();
        let closed = sol.vector_return(&x0);
        let rolled = sol.rollout_return(&x0);
        let mut obs = env.reset(3);
        let mut ret = vec![0.0; n];
        for t in 0..cfg.horizon {
            let u = sol.action(t, &obs);
            let st = env.step(&u);
            for (g, r) in ret.iter_mut().zip(&st.reward) {
                *g += r;
            }
            obs = st.obs;
            assert_eq!(st.truncated, t + 1 == cfg.horizon);
        }
        for i in 0..n {
            assert!((closed[i] - rolled[i]).abs() < 1e-9 * closed[i].abs());
            assert!((closed[i] - ret[i]).abs() < 1e-9 * closed[i].abs());
        }
        // Scalarised optimum equals the value function at t = 0.
        assert!((dot(&pref, &closed) - sol.value(0, &x0)).abs() < 1e-9 * closed[0].abs());
    }
}

#[test]
fn no_perturbed_linear_policy_beats_riccati() {
    let mut rng = Rng::seed_from_u64(9);
    for n in [2usize, 3] {
        let cfg = MoLqrConfig::with_objectives(n);
        let x0 = cfg.x0_mean();
        for trial in 0..10 {
            let mut pref: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
            let s: f64 = pref.iter().sum();
            pref.iter_mut().for_each(|v| *v /= s);
            let sol = LqrSolution::solve(&cfg, &pref).unwrap();
            let best = dot(&pref, &sol.vector_return(&x0));
            let scale = [1e-3, 1e-2, 0.1, 0.5][trial % 4];
            for _ in 0..20 {
                let gains: Vec<Vec<f64>> = (0..cfg.horizon)
                    .map(|t| {
                        sol.gain(t)
                            .iter()
                            .map(|k| k + scale * rng.random_range(-1.0..1.0))
                            .collect()
                    })
                    .collect();
                let other = dot(&pref, &linear_policy_return(&gains, &x0, 1.0));
                assert!(other < best, "perturbed {other} beats optimum {best}");
            }
            // Random stationary diagonal gains, a different family.
            for _ in 0..20 {
                let k: Vec<f64> = (0..n * n)
                    .map(|j| {
                        if j % (n + 1) == 0 {
                            rng.random_range(0.0..1.5)
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let other = dot(
                    &pref,
                    &linear_policy_return(&vec![k; cfg.horizon], &x0, 1.0),
                );
                assert!(other < best);
            }
        }
    }
}

#[test]
fn front_is_monotone_in_w0() {
    let front = optimal_front(&MoLqrConfig::default(), &grid2(101)).unwrap();
    for w in front.windows(2) {
        assert!(w[1][0] > w[0][0], "{:?}", w);
        assert!(w[1][1] < w[0][1], "{:?}", w);
    }
}

#[test]
fn stationary_gain_is_limit_of_finite_horizon() {
    for &gamma in &[1.0, 0.95] {
        let pref = [0.3, 0.7];
        let st = stationary_solution(2, &pref, gamma).unwrap();
        // Fixed point of the Riccati step.
        let (k, p) = riccati_step(
            &st.value,
            &q_of_preference(&pref),
            &r_of_preference(&pref),
            gamma,
            2,
        )
        .unwrap();
        for (a, b) in p.iter().zip(&st.value) {
            assert!((a - b).abs() < 1e-10);
        }
        for (a, b) in k.iter().zip(&st.gain) {
            assert!((a - b).abs() < 1e-10);
        }
        let cfg = MoLqrConfig {
            gamma,
            ..MoLqrConfig::default()
        };
        let sol = LqrSolution::solve(&cfg, &pref).unwrap();
        for (a, b) in sol.gain(0).iter().zip(&st.gain) {
            assert!((a - b).abs() < 1e-8, "{a} vs {b}");
        }
    }
}

#[test]
fn diagonal_fast_path_matches_dense_gains() {
    let cfg = MoLqrConfig {
        gamma: 0.97,
        ..MoLqrConfig::with_objectives(3)
    };
    let pref = [0.2, 0.5, 0.3];
    let sol = LqrSolution::solve(&cfg, &pref).unwrap();
    let (q, r) = scalarised_diagonals(&pref);
    let mut k = [0.0; 3];
    for t in 0..cfg.horizon + 3 {
        diagonal_gain_into(&q, &r, cfg.gamma, cfg.horizon, t, &mut k);
        let dense = sol.gain(t);
        for j in 0..3 {
            assert!((k[j] - dense[j * 3 + j]).abs() < 1e-12);
            for i in 0..3 {
                if i != j {
                    assert_eq!(dense[i * 3 + j], 0.0);
                }
            }
        }
    }
    // The last step of a finite horizon spends nothing on the future.
    assert!(sol.gain(cfg.horizon - 1).iter().all(|&v| v == 0.0));
}

#[test]
fn optimal_policy_never_hits_action_bounds() {
    let cfg = MoLqrConfig::default();
    let b = cfg.effective_action_bound();
    assert_eq!(b, 20.0);
    for pref in grid2(21) {
        let sol = LqrSolution::solve(&cfg, &pref).unwrap();
        let mut x = cfg.x0_mean();
        for t in 0..cfg.horizon {
            let u = sol.action(t, &x);
            assert!(u.iter().all(|v| v.abs() <= b / 2.0 + 1e-12));
            x.iter_mut().zip(&u).for_each(|(a, b)| *a += b);
        }
    }
}

#[test]
fn env_clips_and_resets_deterministically() {
    let cfg = MoLqrConfig {
        reset_noise_std: 1.0,
        ..MoLqrConfig::default()
    };
    assert_eq!(cfg.id(), "MO-LQR-2obj-custom");
    let mut a = MoLqr::new(cfg.clone()).unwrap();
    let mut b = MoLqr::new(cfg).unwrap();
    assert_eq!(a.reset(5), b.reset(5));
    let o6 = a.reset(6);
    assert_ne!(o6, b.reset(5));
    // Clipping: a huge action acts as the bound.
    let bound = a.spec().action_high[0];
    let mut c = a.clone();
    let s1 = a.step(&[1e9, -1e9]);
    let s2 = c.step(&[bound, -bound]);
    assert_eq!(s1, s2);
    assert!((s1.obs[0] - (o6[0] + bound)).abs() < 1e-12);
}

#[test]
fn time_feature_appends_progress() {
    let cfg = MoLqrConfig {
        time_feature: true,
        ..MoLqrConfig::default()
    };
    let mut env = MoLqr::new(cfg).unwrap();
    assert_eq!(env.spec().obs_dim, 3);
    let o = env.reset(0);
    assert_eq!(o, vec![10.0, 10.0, 0.0]);
    let s = env.step(&[0.0, 0.0]);
    assert_eq!(s.obs[2], 1.0 / 50.0);
}

#[test]
fn policy_is_optimal_without_noise() {
    let cfg = MoLqrConfig::default();
    let pol = LqrPolicy::new(cfg.clone(), 0.0).unwrap();
    let pref = [0.4, 0.6];
    let sol = LqrSolution::solve(&cfg, &pref).unwrap();
    let mut rng = Rng::seed_from_u64(0);
    let x = [3.0, -2.0];
    for t in 0..cfg.horizon {
        let a = pol.act(&x, &pref, t, &mut rng);
        let b = sol.action(t, &x);
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    }
    let noisy = LqrPolicy::new(cfg, 1.0).unwrap();
    let a = noisy.act(&x, &pref, 0, &mut rng);
    assert!((a[0] - sol.action(0, &x)[0]).abs() > 1e-9);
}

#[test]
fn invalid_inputs_are_rejected() {
    assert!(MoLqr::new(MoLqrConfig::with_objectives(1)).is_err());
    assert!(LqrSolution::solve(&MoLqrConfig::default(), &[0.5, 0.6]).is_err());
    assert!(LqrPolicy::new(MoLqrConfig::default(), -1.0).is_err());
    assert!(MoLqr::new(MoLqrConfig {
        gamma: 0.0,
        ..MoLqrConfig::default()
    })
    .is_err());
}
