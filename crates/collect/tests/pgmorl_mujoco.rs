//! D4MORL regeneration and the replay check on the MuJoCo tasks (feature `mujoco`;
//! needs PGMORL's policy files in `$DIFFMORL_PGMORL`).
#![cfg(feature = "mujoco")]

use diffmorl_collect::pgmorl::{generate, replay, GenerateConfig, PgmorlPolicies, Quality};
use diffmorl_core::SamplerKind;

/// PGMORL's policies for `id` from `$DIFFMORL_PGMORL` (these tests are ignored unless run
/// with `--ignored`, as scripts/test.sh does where it is set).
fn policies(id: &str) -> PgmorlPolicies {
    let file = diffmorl_collect::pgmorl::policy_file_from_env(id)
        .unwrap_or_else(|| panic!("no {id}.safetensors in $DIFFMORL_PGMORL"));
    PgmorlPolicies::load(&file).unwrap()
}

#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn replayed_policies_reproduce_the_recorded_objectives() {
    // Eight evenly spaced policies per task, one noisy-reset episode each. Bounds are the
    // measured behaviour with a margin (full tables: `diffmorl dataset replay`): the
    // median policy's worst objective within `median_tol`, and the mean ratio of every
    // objective within `mean_tol` of 1. A wrong observation, reward constant, frame
    // skip or model parameter moves these by far more (e.g. energy 4 − Σa² instead of
    // 5 − Σa² shifts HalfCheetah's second objective by 20 %).
    let cases = [
        ("MO-HalfCheetah-v2", 0.01, 0.01),
        ("MO-Hopper-v2", 0.06, 0.06),
        ("MO-Hopper-v3", 0.06, 0.06),
        ("MO-Walker2d-v2", 0.06, 0.06),
        ("MO-Ant-v2", 0.10, 0.08),
        ("MO-Swimmer-v2", 0.05, 0.05),
    ];
    for (id, median_tol, mean_tol) in cases {
        let p = policies(id);
        let n = p.len();
        let picks: Vec<usize> = (0..8).map(|k| (k * (n - 1) + 3) / 7).collect();
        let make = || diffmorl_envs::make_env(id);
        let rows = replay(&p, &make, &picks, 1, 0).unwrap();
        let mut worst: Vec<f64> = rows.iter().map(|r| r.worst_deviation()).collect();
        worst.sort_by(f64::total_cmp);
        let median = worst[worst.len() / 2];
        assert!(
            median <= median_tol,
            "{id}: median worst deviation {median:.4} > {median_tol}: {rows:#?}"
        );
        for k in 0..p.n_objectives() {
            let mean: f64 = rows.iter().map(|r| r.ratio[k]).sum::<f64>() / rows.len() as f64;
            assert!(
                (mean - 1.0).abs() <= mean_tol,
                "{id}: objective {k} mean ratio {mean:.4}"
            );
        }
    }
}

#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn generation_is_deterministic_and_follows_the_recipe() {
    let p = policies("MO-Swimmer-v2");
    let cfg = GenerateConfig {
        env_id: "MO-Swimmer-v2".into(),
        quality: Quality::Expert,
        preferences: SamplerKind::Narrow,
        n_trajectories: 12,
        seed: 5,
    };
    let run = |threads: usize, cfg: &GenerateConfig| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| generate(cfg, &p, &|_| {}).unwrap())
    };
    let a = run(1, &cfg);
    let b = run(2, &cfg);
    assert_eq!(a.returns(), b.returns());
    assert_eq!(a.actions(), b.actions());
    assert_eq!(a.len(), 12);
    // Narrow preferences lie within the policy bounds shrunk by a third at each end.
    let inner = p.preference_bounds().unwrap().shrunk_by_thirds();
    for w in a.preference_rows() {
        assert!(inner.contains(&w), "{w:?} outside {inner:?}");
    }
    // Expert actions are the nearest policy's deterministic action on the recorded
    // observation (clipped to the bounds, stored as f32).
    let t = a.trajectory(3);
    let k = p.nearest(t.preference);
    let obs: Vec<f64> = t.observations[..8].iter().map(|&x| x as f64).collect();
    let act = p.action(k, &obs);
    for (x, y) in act.iter().zip(&t.actions[..2]) {
        let clipped = x.clamp(-1.0, 1.0);
        assert!(
            (clipped - *y as f64).abs() < 1e-4,
            "{act:?} vs {:?}",
            &t.actions[..2]
        );
    }
    // Amateur data differs from expert data but keeps every action within the bounds.
    let amateur = run(
        2,
        &GenerateConfig {
            quality: Quality::Amateur,
            ..cfg.clone()
        },
    );
    assert_ne!(amateur.actions(), a.actions());
    assert!(amateur.actions().iter().all(|x| (-1.0..=1.0).contains(x)));
    assert_eq!(amateur.preference_rows(), a.preference_rows());
}

#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn every_quality_and_preference_variant_generates() {
    let p = policies("MO-Hopper-v2");
    for quality in [Quality::Expert, Quality::Amateur] {
        for preferences in [SamplerKind::Uniform, SamplerKind::Wide, SamplerKind::Narrow] {
            let cfg = GenerateConfig {
                env_id: "MO-Hopper-v2".into(),
                quality,
                preferences,
                n_trajectories: 4,
                seed: 1,
            };
            let d = generate(&cfg, &p, &|_| {}).unwrap();
            assert_eq!(d.len(), 4);
            let hopper_high = [2.0f32, 2.0, 4.0];
            for (i, x) in d.actions().iter().enumerate() {
                assert!(
                    x.abs() <= hopper_high[i % 3],
                    "{quality:?} {preferences:?}: action {x}"
                );
            }
        }
    }
    let swimmer = policies("MO-Swimmer-v2");
    let err = generate(
        &GenerateConfig {
            env_id: "MO-Hopper-v2".into(),
            quality: Quality::Expert,
            preferences: SamplerKind::Uniform,
            n_trajectories: 1,
            seed: 0,
        },
        &swimmer,
        &|_| {},
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("MO-Swimmer-v2"), "{err}");
}
