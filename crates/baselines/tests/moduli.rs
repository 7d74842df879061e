//! MODULI through its run directories: the loss falls on a tiny dataset, checkpoint round
//! trip and bit-for-bit resume (base and slider phases), mixup batches, closeness to the
//! exact optimum on expert MO-LQR data, and the slider's loss and direction on a toy
//! task whose next state is linear in the preference.

use diffmorl_baselines::moduli::{train, training_batch, Moduli, ModuliConfig, SliderConfig, ALGO};
use diffmorl_data::mixup::{Augmentation, MixupConfig};
use diffmorl_data::{Dataset, DatasetBuilder, DatasetMeta, TrajectoryRef};
use diffmorl_eval::Agent;
use diffmorl_train::TrainRequest;
use tch::Device;

mod common;
use common::{lqr_data, one_thread, quiet, score_on_lqr, ENV};
use diffmorl_core::config::RunConfig;
use diffmorl_train::{DataSettings, TrainSettings};

/// A small network for tests.
fn small(steps: usize) -> ModuliConfig {
    ModuliConfig {
        emb_dim: 32,
        d_model: 32,
        n_heads: 2,
        depth: 1,
        cond_hidden: 32,
        invdyn_hidden: 64,
        train: TrainSettings {
            steps,
            checkpoint_every: steps.max(1),
            log_every: 50,
            ..ModuliConfig::default().train
        },
        ..ModuliConfig::default()
    }
}

fn first_last(history: &[(usize, f64)], from: usize, to: usize) -> (f64, f64) {
    let inside: Vec<f64> = history
        .iter()
        .filter(|(s, _)| *s > from && *s <= to)
        .map(|h| h.1)
        .collect();
    (inside[0], *inside.last().unwrap())
}

#[test]
fn loss_falls_on_a_tiny_dataset() {
    one_thread();
    let data = lqr_data(4, 0.0, 1);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModuliConfig {
        learning_rate: 1e-3,
        invdyn_learning_rate: 1e-3,
        ..small(600)
    };
    let t = std::time::Instant::now();
    let out = train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("tiny"),
        &mut quiet,
    )
    .unwrap();
    let (first, last) = first_last(&out.history, 0, 600);
    eprintln!(
        "tiny: loss {first:.4} → {last:.4} in {:.1}s",
        t.elapsed().as_secs_f64()
    );
    assert!(last * FALL < first, "loss {first} → {last}");
    let log = std::fs::read_to_string(dir.path().join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 600 / 50);
    assert!(dir.path().join("config.json").exists());
}

// Measured 0.960 → 0.040 (24×); the bound leaves a margin.
const FALL: f64 = 10.0;

#[test]
fn expert_lqr_reaches_most_of_the_optimal_hypervolume() {
    one_thread();
    let data = lqr_data(500, 0.1, 3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModuliConfig {
        emb_dim: 32,
        d_model: 64,
        n_heads: 4,
        depth: 2,
        learning_rate: 1e-3,
        invdyn_learning_rate: 1e-3,
        train: TrainSettings {
            batch_size: 128,
            ..small(1000).train
        },
        ..small(1000)
    };
    let t = std::time::Instant::now();
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    let trained = t.elapsed().as_secs_f64();
    let mut agent = Moduli::load(dir.path(), Device::Cpu).unwrap();
    let score = score_on_lqr(&mut agent);
    let (ratio, corr, worst) = (score.hv_ratio, score.corr_w0_g0, score.worst_regret);
    eprintln!(
        "MODULI on expert LQR: HV ratio {ratio:.4}, corr(ω₀, G₀) {corr:.3}, worst scalarised \
         regret {worst:.3} (train {trained:.1}s, eval {:.1}s)",
        t.elapsed().as_secs_f64() - trained
    );
    assert!(ratio > LQR_HV, "HV ratio {ratio:.4}");
    assert!(corr > LQR_CORR, "corr(ω₀, G₀) {corr:.3}");
    assert!(worst < LQR_REGRET, "worst scalarised regret {worst:.3}");
}

// Measured HV ratio 0.988, corr(ω₀, G₀) 0.906 and worst scalarised regret 0.066 (this
// build, one thread); the bounds leave a margin.
const LQR_HV: f64 = 0.95;
const LQR_CORR: f64 = 0.8;
const LQR_REGRET: f64 = 0.15;

#[test]
fn checkpoint_round_trip_and_bit_for_bit_resume() {
    one_thread();
    let data = lqr_data(20, 0.1, 2);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModuliConfig {
        train: TrainSettings {
            checkpoint_every: 20,
            log_every: 10,
            ..small(40).train
        },
        ..small(40)
    };
    let half = ModuliConfig {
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
        "resumed MODULI run differs from the uninterrupted one"
    );
    let other = ModuliConfig {
        learning_rate: 1e-3,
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
    let fresh = dir.path().join("fresh");
    let err = train(
        &TrainRequest::new(&cfg, &data, &fresh)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("does not exist"), "{err}");
    // Loading twice gives the same planner; the metadata names the algorithm and data.
    let mut p = Moduli::load(&straight, Device::Cpu).unwrap();
    let mut q = Moduli::load(&halves, Device::Cpu).unwrap();
    assert_eq!(p.meta().algo, ALGO);
    assert_eq!(p.meta().data.env_id, ENV);
    assert_eq!(p.meta().extra.horizon, 4);
    assert!(p.meta().extra.preference_support.is_empty());
    let prefs = vec![vec![0.3, 0.7], vec![0.9, 0.1]];
    p.reset(&prefs, 7).unwrap();
    q.reset(&prefs, 7).unwrap();
    let obs = [10.0, 10.0, 3.0, -2.0];
    let (pa, qa) = (p.act(&[0, 1], &obs).unwrap(), q.act(&[0, 1], &obs).unwrap());
    assert_eq!(pa, qa);
    assert_eq!(pa.len(), 4);
    // One environment of the batch alone gets its own row of the same call shape.
    assert_eq!(p.act(&[1], &obs[2..]).unwrap().len(), 2);
    // Bad input is an error, not a panic.
    assert!(p.act(&[0, 1], &obs[..3]).is_err());
    assert!(p.act(&[5], &obs[..2]).is_err());
    assert!(p.reset(&[vec![1.0, 0.0, 0.0]], 0).is_err());
    assert!(p.set_slider(true).is_err(), "no slider was trained");
    // A missing checkpoint is refused with the file's name, another algorithm's by name.
    let missing = dir.path().join("nothing");
    let e = Moduli::load(&missing, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("nothing"), "{e}");
    let bc = dir.path().join("bc");
    let bc_cfg = diffmorl_baselines::MlpPolicyConfig {
        hidden: vec![8],
        train: TrainSettings {
            steps: 2,
            ..diffmorl_baselines::MlpPolicyConfig::default().train
        },
        ..Default::default()
    };
    diffmorl_baselines::mlp_policy::train(
        diffmorl_baselines::PolicyKind::Bc,
        &TrainRequest::new(&bc_cfg, &data, &bc).named("d"),
        &mut quiet,
    )
    .unwrap();
    let e = Moduli::load(&bc, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("'bc' checkpoint"), "{e}");
    let e = train(
        &TrainRequest::new(&cfg, &data, &bc).named("d").resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("holds a 'bc' run"), "{e}");
    // A bad configuration is refused before anything is written.
    let bad = ModuliConfig {
        horizon: Some(1),
        ..cfg.clone()
    };
    assert!(bad.validate().is_err());
    assert!(cfg
        .with_overrides(&["d_model=30".into(), "n_heads=4".into()])
        .is_err());
}

#[test]
fn slider_phase_resumes_bit_for_bit() {
    one_thread();
    let data = lqr_data(20, 0.1, 5);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModuliConfig {
        slider: SliderConfig {
            steps: 20,
            d_model: 16,
            n_heads: 2,
            depth: 1,
            ..SliderConfig::default()
        },
        train: TrainSettings {
            checkpoint_every: 5,
            log_every: 5,
            ..small(10).train
        },
        ..small(10)
    };
    let straight = dir.path().join("straight");
    train(
        &TrainRequest::new(&cfg, &data, &straight).named("d"),
        &mut quiet,
    )
    .unwrap();
    // Stop 5 steps into the slider phase, then resume with the full slider phase.
    let short = ModuliConfig {
        slider: SliderConfig {
            steps: 5,
            ..cfg.slider.clone()
        },
        ..cfg.clone()
    };
    let halves = dir.path().join("halves");
    train(
        &TrainRequest::new(&short, &data, &halves).named("d"),
        &mut quiet,
    )
    .unwrap();
    let longer_base = ModuliConfig {
        train: TrainSettings {
            steps: 12,
            ..cfg.train.clone()
        },
        ..cfg.clone()
    };
    let err = train(
        &TrainRequest::new(&longer_base, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .err()
    .unwrap();
    assert!(
        err.to_string().contains("train.steps can no longer change"),
        "{err}"
    );
    train(
        &TrainRequest::new(&cfg, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .unwrap();
    let a = std::fs::read(straight.join("checkpoint.safetensors")).unwrap();
    let b = std::fs::read(halves.join("checkpoint.safetensors")).unwrap();
    assert!(a == b, "a run resumed inside the slider phase differs");
    let agent = Moduli::load(&straight, Device::Cpu).unwrap();
    assert_eq!(agent.meta().extra.preference_support.len(), 20);
}

#[test]
fn mixup_trains_on_larger_batches() {
    one_thread();
    let data = lqr_data(20, 0.1, 4);
    let plain = small(30);
    let mixed = ModuliConfig {
        data: DataSettings {
            augmentation: Augmentation::Mixup(MixupConfig::default()),
            ..plain.data
        },
        ..plain.clone()
    };
    let b0 = training_batch(&plain, &data, 3).unwrap();
    let b1 = training_batch(&mixed, &data, 3).unwrap();
    assert_eq!((b0.size, b1.size), (64, 96));
    // Mixup appends to the same drawn batch.
    assert_eq!(b0.x[..], b1.x[..b0.x.len()]);
    // MODULI's labels: normalised values in [0, 1] (mixup may extrapolate them).
    assert!(
        b0.ret.iter().all(|v| (0.0..=1.0 + 1e-6).contains(v)),
        "{:?}",
        b0.ret
    );
    let data_prefs: Vec<f32> = data.preferences().iter().map(|&p| p as f32).collect();
    let novel = b1.preference[2 * 64..]
        .chunks(2)
        .filter(|p| !data_prefs.chunks(2).any(|d| d == *p))
        .count();
    assert!(novel > 20, "{novel} of 32 mixed preferences are new");
    let dir = tempfile::tempdir().unwrap();
    let out = train(
        &TrainRequest::new(&mixed, &data, &dir.path().join("m")).named("d"),
        &mut quiet,
    )
    .unwrap();
    assert!(out.final_loss.is_finite());
    train(
        &TrainRequest::new(&plain, &data, &dir.path().join("p")).named("d"),
        &mut quiet,
    )
    .unwrap();
    let a = std::fs::read(dir.path().join("m/checkpoint.safetensors")).unwrap();
    let b = std::fs::read(dir.path().join("p/checkpoint.safetensors")).unwrap();
    assert!(a != b);
}

/// One-dimensional toy: a trajectory with preference ω moves by ω₀ every step
/// (s_{t+1} = s_t + ω₀, a_t = ω₀), for ω₀ ∈ [0.2, 0.6] only. Rewards are constant, so
/// every value label is 0.
fn line_data() -> Dataset {
    let mut meta = DatasetMeta::new(1, 1, 2);
    meta.env_id = Some("toy-line".into());
    let mut b = DatasetBuilder::new(meta);
    let len = 10;
    for i in 0..100 {
        let w0 = 0.2 + 0.4 * i as f64 / 99.0;
        let obs: Vec<f32> = (0..len).map(|t| (t as f64 * w0) as f32).collect();
        let next: Vec<f32> = (1..=len).map(|t| (t as f64 * w0) as f32).collect();
        let act = vec![w0 as f32; len];
        let rew = vec![1.0; 2 * len];
        let mut term = vec![false; len];
        term[len - 1] = true;
        b.push(TrajectoryRef {
            preference: &[w0, 1.0 - w0],
            observations: &obs,
            next_observations: &next,
            actions: &act,
            raw_rewards: &rew,
            terminals: &term,
        })
        .unwrap();
    }
    b.finish().unwrap()
}

#[test]
fn slider_extrapolates_in_the_direction_of_the_preference() {
    one_thread();
    let data = line_data();
    let dir = tempfile::tempdir().unwrap();
    let base_steps = 800;
    let cfg = ModuliConfig {
        learning_rate: 1e-3,
        invdyn_learning_rate: 1e-3,
        target_value: 0.0,
        slider: SliderConfig {
            steps: 600,
            d_model: 32,
            n_heads: 2,
            depth: 1,
            learning_rate: 1e-3,
            ..SliderConfig::default()
        },
        ..small(base_steps)
    };
    let t = std::time::Instant::now();
    let out = train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("line"),
        &mut quiet,
    )
    .unwrap();
    let (first, last) = first_last(&out.history, base_steps, base_steps + 600);
    eprintln!(
        "slider loss {first:.3e} → {last:.3e} ({:.1}s)",
        t.elapsed().as_secs_f64()
    );
    assert!(last * SLIDER_FALL < first, "slider loss {first} → {last}");
    let mut agent = Moduli::load(dir.path(), Device::Cpu).unwrap();
    // ω₀ = 0.9 is 0.3 beyond the data: planned from ω₀ = 0.6 plus the slider; ω₀ = 0.4
    // is inside and planned as is.
    agent.reset(&[vec![0.9, 0.1], vec![0.4, 0.6]], 1).unwrap();
    let far = agent.slide_target(0).unwrap().clone();
    assert!((far.condition[0] - 0.6).abs() < 1e-6 && (far.delta - 0.3).abs() < 1e-6);
    assert_eq!(agent.slide_target(1).unwrap().delta, 0.0);
    let obs = [2.0, 2.0];
    let (_, slid) = agent.plan(&[0, 1], &obs).unwrap();
    agent.set_slider(false).unwrap();
    agent.reset(&[vec![0.6, 0.4], vec![0.4, 0.6]], 1).unwrap();
    let (_, plain) = agent.plan(&[0, 1], &obs).unwrap();
    eprintln!(
        "next state from 2: plain at 0.6 {:.3}, slider at 0.9 {:.3}, at 0.4 {:.3} / {:.3}",
        plain[0], slid[0], slid[1], plain[1]
    );
    // The in-distribution preference plans identically with and without the slider.
    assert_eq!(slid[1], plain[1]);
    // The slider moves the extrapolated plan further along +ω₀ (data: +ω₀ per step).
    assert!(
        slid[0] - plain[0] > SLIDE_SHIFT,
        "shift {}",
        slid[0] - plain[0]
    );
}

// Measured: slider loss 2.33e-3 → 9.64e-5 (24×); next state from s = 2: 2.562 planned
// at ω₀ = 0.6 without the slider, 2.722 at ω₀ = 0.9 with it (a shift of 0.16 of the
// data's 0.3; the base flattens near the edge of its data, and the slider learns the
// base's derivative). The bounds leave a margin.
const SLIDER_FALL: f64 = 5.0;
const SLIDE_SHIFT: f64 = 0.08;

/// The `cpu` preset end to end on the expert MO-LQR data with two threads (too slow for
/// the default run: `cargo test --test moduli -- --ignored cpu_preset`); it reached an HV
/// ratio of 0.979 when it was written.
#[test]
#[ignore]
fn cpu_preset_on_expert_lqr() {
    tch::set_num_threads(2);
    let data = lqr_data(500, 0.1, 3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModuliConfig::default();
    let t = std::time::Instant::now();
    let out = train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    eprintln!(
        "cpu preset: {} steps in {:.1}s, loss {:?}",
        cfg.train.steps,
        t.elapsed().as_secs_f64(),
        out.history.iter().step_by(5).collect::<Vec<_>>()
    );
    let mut agent = Moduli::load(dir.path(), Device::Cpu).unwrap();
    let t = std::time::Instant::now();
    let ratio = score_on_lqr(&mut agent).hv_ratio;
    eprintln!(
        "cpu preset HV ratio {ratio:.4}, eval {:.1}s",
        t.elapsed().as_secs_f64()
    );
}
