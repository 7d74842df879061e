//! MODT(P) through its run directory: overfitting, checkpoint round trip, bit-for-bit
//! resume, mixup batches, and closeness to the exact optimum on expert MO-LQR data.

use diffmorl_baselines::modt::{self, train, Modt, ModtConfig};
use diffmorl_data::mixup::{Augmentation, MixupConfig};
use diffmorl_data::TrainingData;
use diffmorl_eval::Agent;
use diffmorl_train::TrainRequest;
use tch::Device;

mod common;
use common::{lqr_data, one_thread, quiet, score_on_lqr, ENV};
use diffmorl_train::{DataSettings, TrainSettings};

/// A small network for tests: d 32, 2 layers, 2 heads, context 10.
fn small() -> ModtConfig {
    ModtConfig {
        context_len: 10,
        eval_context: 10,
        embed_dim: 32,
        n_layer: 2,
        n_head: 2,
        warmup_steps: 20,
        train: TrainSettings {
            batch_size: 32,
            ..ModtConfig::default().train
        },
        ..ModtConfig::default()
    }
}

#[test]
fn loss_falls_tenfold_on_a_tiny_dataset() {
    one_thread();
    let data = lqr_data(4, 0.0, 1);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModtConfig {
        dropout: 0.0,
        learning_rate: 1e-3,
        train: TrainSettings {
            steps: 400,
            log_every: 50,
            checkpoint_every: 400,
            ..small().train
        },
        ..small()
    };
    let out = train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("tiny"),
        &mut quiet,
    )
    .unwrap();
    let first = out.history.first().unwrap().1;
    let last = out.history.last().unwrap().1;
    eprintln!(
        "MODT tiny-data loss {first:.4} → {last:.5} ({:.0}×)",
        first / last
    );
    // Measured 0.804 → 0.00105 (765×, this build, one thread); the bound leaves a margin.
    assert!(last * 10.0 < first, "loss {first} → {last}");
    let log = std::fs::read_to_string(dir.path().join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 400 / 50);
    assert!(dir.path().join("config.json").exists());
}

#[test]
fn checkpoint_round_trip_and_bit_for_bit_resume() {
    one_thread();
    let data = lqr_data(20, 0.1, 2);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModtConfig {
        train: TrainSettings {
            steps: 40,
            checkpoint_every: 20,
            log_every: 10,
            ..small().train
        },
        ..small()
    };
    let half = ModtConfig {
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
        "resumed MODT run differs from the uninterrupted one (dropout, warm-up and clipping included)"
    );
    // Resuming with another configuration, or on other data, is refused.
    let other = ModtConfig {
        learning_rate: 1e-3,
        ..cfg.clone()
    };
    let e = train(
        &TrainRequest::new(&other, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("configuration"), "{e}");
    let more = ModtConfig {
        train: TrainSettings {
            steps: 60,
            ..cfg.train.clone()
        },
        ..cfg.clone()
    };
    let e = train(
        &TrainRequest::new(&more, &lqr_data(20, 0.1, 9), &halves)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("dataset"), "{e}");
    // Loading twice gives the same policy; the metadata names the algorithm and data.
    let mut p = Modt::load(&straight, Device::Cpu).unwrap();
    let mut q = Modt::load(&halves, Device::Cpu).unwrap();
    assert_eq!(p.meta().algo, "modt");
    assert_eq!(p.meta().data.env_id, ENV);
    assert_eq!(p.meta().extra.max_ep_len, 50);
    let prefs = vec![vec![0.3, 0.7], vec![0.9, 0.1]];
    p.reset(&prefs, 0).unwrap();
    q.reset(&prefs, 0).unwrap();
    let obs = [10.0, 10.0, 3.0, -2.0];
    for _ in 0..3 {
        let ap = p.act(&[0, 1], &obs).unwrap();
        assert_eq!(ap, q.act(&[0, 1], &obs).unwrap());
        p.observe(&[0, 1], &[-5.0, -8.0, -1.0, -2.0]);
        q.observe(&[0, 1], &[-5.0, -8.0, -1.0, -2.0]);
    }
    // Missing and foreign checkpoints are refused with the file's name.
    let missing = dir.path().join("nothing");
    let e = Modt::load(&missing, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("nothing"), "{e}");
    let e = train(
        &TrainRequest::new(&cfg, &data, &missing)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("does not exist"), "{e}");
    let bc = dir.path().join("bc");
    diffmorl_baselines::mlp_policy::train(
        diffmorl_baselines::PolicyKind::Bc,
        &TrainRequest::new(
            &diffmorl_baselines::MlpPolicyConfig {
                hidden: vec![8],
                train: TrainSettings {
                    steps: 1,
                    ..diffmorl_baselines::MlpPolicyConfig::default().train
                },
                ..Default::default()
            },
            &data,
            &bc,
        )
        .named("d"),
        &mut quiet,
    )
    .unwrap();
    let e = Modt::load(&bc, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("'bc' checkpoint"), "{e}");
}

#[test]
fn return_token_starts_at_one_and_falls_by_the_normalised_reward() {
    one_thread();
    let data = lqr_data(20, 0.1, 4);
    let cfg = ModtConfig {
        eval_context: 3,
        train: TrainSettings {
            steps: 2,
            ..small().train
        },
        ..small()
    };
    let mut p = modt::train_in_memory(&cfg, &data, Device::Cpu, &mut |_, _| {}).unwrap();
    let norm = TrainingData::describe(&data, "d", cfg.data.state_scaling)
        .unwrap()
        .normaliser;
    p.reset(&[vec![0.25, 0.75], vec![1.0, 0.0]], 0).unwrap();
    assert_eq!(p.return_label(0), &[1.0, 1.0]);
    let obs = [1.0, -1.0, 0.5, 0.5];
    // More steps than the context: histories are truncated to the last 3 steps.
    for _ in 0..5 {
        let a = p.act(&[0, 1], &obs).unwrap();
        assert_eq!(a.len(), 4);
        assert!(a.iter().all(|v| v.is_finite()));
        p.observe(&[0, 1], &[-2.0, -4.0, -1.0, -1.0]);
    }
    for k in 0..2 {
        let span = norm.r_max[k] - norm.ret_low[k];
        let want = 1.0 - 5.0 * [-2.0, -4.0][k] / span;
        assert!((p.return_label(0)[k] - want).abs() < 1e-12);
    }
    // An environment that finished drops out; the others carry on.
    let a = p.act(&[1], &obs[2..]).unwrap();
    assert_eq!(a.len(), 2);
    assert!(p.set_eval_context(11).is_err());
    p.set_eval_context(1).unwrap();
    assert!(p.act(&[0], &obs[..1]).is_err(), "wrong observation width");
}

#[test]
fn mixup_trains_on_larger_batches() {
    one_thread();
    let data = lqr_data(20, 0.1, 5);
    let plain = small();
    let mixed = ModtConfig {
        train: TrainSettings {
            steps: 30,
            checkpoint_every: 30,
            log_every: 10,
            ..small().train
        },
        data: DataSettings {
            augmentation: Augmentation::Mixup(MixupConfig::default()),
            ..small().data
        },
        ..small()
    };
    let norm = TrainingData::describe(&data, "d", plain.data.state_scaling)
        .unwrap()
        .normaliser;
    let sampler = modt::sampler(&plain, &data, &norm).unwrap();
    let b0 = modt::training_batch(&plain, &sampler, 7);
    let b1 = modt::training_batch(&mixed, &sampler, 7);
    assert_eq!(b0.size, 32);
    assert_eq!(b1.size, 48, "b + b/2 mixed fragments");
    assert_eq!(b1.timestep.len(), 48 * 10);
    assert_eq!(b1.row_ret.len(), 48 * 10 * 2);
    // The first b fragments are the plain batch; mixed timesteps can be fractional.
    assert_eq!(&b1.x[..b0.x.len()], &b0.x[..]);
    assert!(b1.timestep[320..].iter().any(|t| t.fract() != 0.0));
    let dir = tempfile::tempdir().unwrap();
    let out = train(
        &TrainRequest::new(&mixed, &data, dir.path()).named("d"),
        &mut quiet,
    )
    .unwrap();
    assert_eq!(out.step, 30);
    assert!(out.history.iter().all(|(_, l)| l.is_finite()));
    let p = Modt::load(dir.path(), Device::Cpu).unwrap();
    assert!(matches!(
        p.meta().config.data.augmentation,
        Augmentation::Mixup(_)
    ));
}

#[test]
fn expert_lqr_reaches_most_of_the_optimal_hypervolume() {
    one_thread();
    let data = lqr_data(500, 0.1, 3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModtConfig {
        context_len: 10,
        eval_context: 10,
        embed_dim: 64,
        n_layer: 2,
        n_head: 1,
        dropout: 0.0,
        learning_rate: 1e-3,
        warmup_steps: 100,
        train: TrainSettings {
            batch_size: 64,
            steps: 1000,
            checkpoint_every: 1000,
            log_every: 500,
            ..ModtConfig::default().train
        },
        ..ModtConfig::default()
    };
    let t0 = std::time::Instant::now();
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    let train_s = t0.elapsed().as_secs_f64();
    let mut agent = Modt::load(dir.path(), Device::Cpu).unwrap();
    let score = score_on_lqr(&mut agent);
    let (worst, ratio) = (score.worst_regret, score.hv_ratio);
    eprintln!(
        "MODT on expert LQR: worst scalarised regret {worst:.4}, HV ratio {ratio:.4} (training {train_s:.1} s)"
    );
    // Measured regret 0.0128 and HV ratio 0.9924 (this build, one thread; 0.0078 and
    // 0.9945 after 1 500 steps); the bounds leave a margin.
    assert!(worst < 0.1, "worst scalarised regret {worst:.4}");
    assert!(ratio > 0.9, "HV ratio {ratio:.4}");
}
