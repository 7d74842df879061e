//! CQL(P) through its run directories: the Bellman error falls on a tiny dataset,
//! checkpoint round trip, bit-for-bit resume, mixup, and closeness to the exact optimum on
//! expert MO-LQR data.

use diffmorl_baselines::cql::{train, training_batch, transition_sampler, CqlConfig, CqlPolicy};
use diffmorl_baselines::mlp_policy::{self, MlpPolicyConfig, PolicyKind};
use diffmorl_data::mixup::{Augmentation, MixupConfig};
use diffmorl_data::normaliser::{Normaliser, StateScaling};
use diffmorl_eval::Agent;
use diffmorl_train::TrainRequest;
use tch::Device;

mod common;
use common::{lqr_data, one_thread, quiet, score_on_lqr, ENV};
use diffmorl_train::{DataSettings, TrainSettings};

/// A small, fast configuration for the tests.
fn small(steps: usize) -> CqlConfig {
    CqlConfig {
        hidden: vec![32, 32],
        cql_samples: 4,
        bc_warmup_steps: 10,
        train: TrainSettings {
            batch_size: 64,
            steps,
            checkpoint_every: steps,
            log_every: 10,
            ..CqlConfig::default().train
        },
        ..CqlConfig::default()
    }
}

#[test]
fn bellman_error_falls_tenfold_on_a_tiny_dataset() {
    one_thread();
    let data = lqr_data(4, 0.0, 1);
    let dir = tempfile::tempdir().unwrap();
    // A short effective horizon (γ = 0.9) and fast targets (τ = 0.05) let the values
    // settle within a few hundred steps.
    let cfg = CqlConfig {
        hidden: vec![64, 64],
        discount: 0.9,
        tau: 0.05,
        train: TrainSettings {
            steps: 800,
            log_every: 50,
            checkpoint_every: 800,
            ..small(800).train
        },
        ..small(800)
    };
    let out = train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("tiny"),
        &mut quiet,
    )
    .unwrap();
    let first = out.history.first().unwrap().1;
    let last = out.history.last().unwrap().1;
    eprintln!("tiny: Bellman error {first:.4} → {last:.4}");
    // Measured 91.8 → 4.36 (mean of steps 1–50 → 751–800, a factor 21); the bound leaves
    // a margin.
    assert!(last * 10.0 < first, "Bellman error {first} → {last}");
    let log = std::fs::read_to_string(dir.path().join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 800 / 50);
    assert!(dir.path().join("config.json").exists());
}

#[test]
fn checkpoint_round_trip_and_bit_for_bit_resume() {
    one_thread();
    let data = lqr_data(20, 0.1, 2);
    let dir = tempfile::tempdir().unwrap();
    // The warm-up ends inside the first half, so both actor losses cross the resume.
    let cfg = CqlConfig {
        train: TrainSettings {
            checkpoint_every: 20,
            ..small(40).train
        },
        ..small(40)
    };
    let half = CqlConfig {
        train: TrainSettings {
            steps: 20,
            ..cfg.train.clone()
        },
        ..cfg.clone()
    };
    // Includes the check that a second new run into the same directory is refused.
    let (a, b) =
        diffmorl_train::testing::straight_and_resumed(train, &cfg, &half, &data, dir.path());
    let (straight, halves) = (dir.path().join("straight"), dir.path().join("halves"));
    assert!(
        a == b,
        "resumed CQL run differs from the uninterrupted one (networks, targets, α or Adam)"
    );
    // Every network and every optimiser's moments are in the file.
    let text = String::from_utf8_lossy(&a);
    for name in [
        "model.actor.lin0.weight",
        "model.q1.lin0.weight",
        "model.q2.lin2.bias",
        "model.q1_target.lin0.weight",
        "model.q2_target.lin2.bias",
        "model.log_alpha",
        "adam_m.actor.lin0.weight",
        "adam_v.q2.lin1.weight",
        "adam_m.log_alpha",
    ] {
        assert!(text.contains(&format!("\"{name}\"")), "{name} missing");
    }
    let other = CqlConfig {
        cql_alpha: 10.0,
        ..cfg.clone()
    };
    let err = train(
        &TrainRequest::new(&other, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("configuration differs"), "{err}");
    // ... and names the key that changed, with both values.
    assert!(
        err.to_string().contains("cql_alpha: 5.0 then, 10.0 now"),
        "{err}"
    );
    // Loading twice gives the same policy; the metadata names the algorithm and data.
    let mut p = CqlPolicy::load(&straight, Device::Cpu).unwrap();
    let mut q = CqlPolicy::load(&halves, Device::Cpu).unwrap();
    assert_eq!(p.meta().algo, "cql");
    assert_eq!(p.meta().data.env_id, ENV);
    let prefs = vec![vec![0.3, 0.7], vec![0.9, 0.1]];
    p.reset(&prefs, 0).unwrap();
    q.reset(&prefs, 0).unwrap();
    let obs = [10.0, 10.0, 3.0, -2.0];
    let acts = p.act(&[0, 1], &obs).unwrap();
    assert_eq!(acts, q.act(&[0, 1], &obs).unwrap());
    assert_eq!(acts.len(), 4);
    // One environment of the batch alone gets the same action as in the batch (up to
    // the rounding of a different matrix shape).
    let alone = p.act(&[1], &obs[2..]).unwrap();
    assert!(
        alone
            .iter()
            .zip(&acts[2..])
            .all(|(x, y)| (x - y).abs() < 1e-5),
        "{alone:?} vs {acts:?}"
    );
    // A missing checkpoint names the file; a BC(P) checkpoint is refused by name.
    let missing = dir.path().join("nothing");
    let e = CqlPolicy::load(&missing, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("nothing"), "{e}");
    let bc = dir.path().join("bc");
    let bc_cfg = MlpPolicyConfig {
        hidden: vec![8],
        train: TrainSettings {
            steps: 2,
            ..MlpPolicyConfig::default().train
        },
        ..MlpPolicyConfig::default()
    };
    mlp_policy::train(
        PolicyKind::Bc,
        &TrainRequest::new(&bc_cfg, &data, &bc).named("d"),
        &mut quiet,
    )
    .unwrap();
    let e = CqlPolicy::load(&bc, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("'bc'"), "{e}");
    let e = train(
        &TrainRequest::new(&cfg, &data, &bc).named("d").resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("'bc'"), "{e}");
}

#[test]
fn mixup_trains_on_larger_batches_with_soft_terminations() {
    one_thread();
    let data = lqr_data(20, 0.1, 4);
    let mixup = CqlConfig {
        data: DataSettings {
            augmentation: Augmentation::Mixup(MixupConfig::default()),
            ..small(30).data
        },
        ..small(30)
    };
    let plain = small(30);
    let sampler = transition_sampler(&data, &Normaliser::fit(&data, StateScaling::MinMax)).unwrap();
    let b = training_batch(&mixup, &sampler, 0);
    // b′ = b/2 mixed transitions appended, with their rewards and flags mixed too.
    assert_eq!(b.size, 64 + 32);
    assert_eq!(b.reward.len(), b.size * 2 * 2);
    assert_eq!(b.done.len(), b.size * 2);
    assert_eq!(training_batch(&plain, &sampler, 0).size, 64);
    // Training runs and learns something other than the plain run.
    let dir = tempfile::tempdir().unwrap();
    let out = train(
        &TrainRequest::new(&mixup, &data, &dir.path().join("mt")).named("d"),
        &mut quiet,
    )
    .unwrap();
    assert!(out.history.iter().all(|(_, l)| l.is_finite()));
    train(
        &TrainRequest::new(&plain, &data, &dir.path().join("ct")).named("d"),
        &mut quiet,
    )
    .unwrap();
    let a = std::fs::read(dir.path().join("mt/checkpoint.safetensors")).unwrap();
    let c = std::fs::read(dir.path().join("ct/checkpoint.safetensors")).unwrap();
    assert!(a != c);
    let mut p = CqlPolicy::load(&dir.path().join("mt"), Device::Cpu).unwrap();
    assert!(matches!(
        p.meta().config.data.augmentation,
        Augmentation::Mixup(_)
    ));
    p.reset(&[vec![0.5, 0.5]], 0).unwrap();
    assert!(p
        .act(&[0], &[1.0, 2.0])
        .unwrap()
        .iter()
        .all(|v| v.is_finite()));
}

#[test]
fn expert_lqr_reaches_most_of_the_optimal_hypervolume() {
    one_thread();
    let data = lqr_data(500, 0.1, 3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = CqlConfig {
        cql_samples: 4,
        train: TrainSettings {
            steps: 2500,
            checkpoint_every: 2500,
            log_every: 500,
            ..CqlConfig::default().train
        },
        ..CqlConfig::default()
    };
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    let mut agent = CqlPolicy::load(dir.path(), Device::Cpu).unwrap();
    let score = score_on_lqr(&mut agent);
    let (worst, ratio) = (score.worst_regret, score.hv_ratio);
    eprintln!("CQL(P) on expert LQR: worst scalarised regret {worst:.4}, HV ratio {ratio:.4}");
    assert!(ratio > LQR_HV, "HV ratio {ratio:.4}");
    assert!(worst < LQR_REGRET, "worst scalarised regret {worst:.4}");
}

// Measured HV ratio 0.906 and worst regret 0.132 (this build, one thread; 2 500 steps take
// about 30 s here); the bounds leave a margin. Behaviour cloning reaches 0.95 on the same
// data (tests/mlp_policy.rs): on expert data CQL's conservatism has little to add.
const LQR_HV: f64 = 0.85;
const LQR_REGRET: f64 = 0.25;
