//! BC(P) and MORvS(P) through their run directories: overfitting, checkpoint round trip,
//! bit-for-bit resume, and closeness to the exact optimum on expert MO-LQR data.

use diffmorl_baselines::mlp_policy::{train as train_kind, MlpPolicy, MlpPolicyConfig, PolicyKind};
use diffmorl_eval::Agent;
use diffmorl_train::checkpoint::TrainProgress;
use diffmorl_train::TrainRequest;
use tch::Device;

mod common;
use common::{lqr_data, one_thread, quiet, score_on_lqr, ENV};
use diffmorl_train::TrainSettings;

#[allow(clippy::too_many_arguments)]
fn train(
    request: &TrainRequest<'_, MlpPolicyConfig>,
    progress: &mut dyn FnMut(&TrainProgress),
) -> Result<diffmorl_train::checkpoint::TrainOutcome, diffmorl_baselines::MethodError> {
    train_kind(PolicyKind::Bc, request, progress)
}

#[test]
fn loss_falls_tenfold_on_a_tiny_dataset() {
    one_thread();
    for kind in [PolicyKind::Bc, PolicyKind::Rvs] {
        loss_falls(kind);
    }
}

fn loss_falls(kind: PolicyKind) {
    let data = lqr_data(4, 0.0, 1);
    let dir = tempfile::tempdir().unwrap();
    let cfg = MlpPolicyConfig {
        hidden: vec![64, 64],
        dropout: 0.0,
        learning_rate: 1e-3,
        train: TrainSettings {
            steps: 600,
            batch_size: 64,
            log_every: 50,
            checkpoint_every: 600,
            ..MlpPolicyConfig::default().train
        },
        ..MlpPolicyConfig::default()
    };
    let out = train_kind(
        kind,
        &TrainRequest::new(&cfg, &data, dir.path()).named("tiny"),
        &mut quiet,
    )
    .unwrap();
    let first = out.history.first().unwrap().1;
    let last = out.history.last().unwrap().1;
    assert!(last * 10.0 < first, "{kind:?}: loss {first} → {last}");
    let log = std::fs::read_to_string(dir.path().join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 600 / 50);
    assert!(dir.path().join("config.json").exists());
}

#[test]
fn checkpoint_round_trip_and_bit_for_bit_resume() {
    one_thread();
    let data = lqr_data(20, 0.1, 2);
    let dir = tempfile::tempdir().unwrap();
    let cfg = MlpPolicyConfig {
        hidden: vec![32, 32],
        train: TrainSettings {
            steps: 40,
            checkpoint_every: 20,
            log_every: 10,
            ..MlpPolicyConfig::default().train
        },
        ..MlpPolicyConfig::default()
    };
    let half = MlpPolicyConfig {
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
        "resumed BC run differs from the uninterrupted one (dropout included)"
    );
    let other = MlpPolicyConfig {
        learning_rate: 1e-3,
        ..cfg.clone()
    };
    assert!(train(
        &TrainRequest::new(&other, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet
    )
    .is_err());
    // Loading twice gives the same policy; the metadata names the algorithm and data.
    let mut p = MlpPolicy::load(&straight, Device::Cpu).unwrap();
    let mut q = MlpPolicy::load(&halves, Device::Cpu).unwrap();
    assert_eq!(p.meta().algo, "bc");
    assert_eq!(p.meta().data.env_id, ENV);
    let prefs = vec![vec![0.3, 0.7], vec![0.9, 0.1]];
    p.reset(&prefs, 0).unwrap();
    q.reset(&prefs, 0).unwrap();
    let obs = [10.0, 10.0, 3.0, -2.0];
    assert_eq!(p.act(&[0, 1], &obs).unwrap(), q.act(&[0, 1], &obs).unwrap());
    // A planner-shaped or missing checkpoint is refused with the file's name.
    let missing = dir.path().join("nothing");
    let e = MlpPolicy::load(&missing, Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("nothing"), "{e}");
}

/// A run written before the shared settings were nested (flat `train_steps`, `batch_size`,
/// `augmentation`, … in its `config.json` and checkpoint) loads with the same
/// configuration and resumes to the same bytes as a run trained straight through.
#[test]
fn a_run_recorded_in_the_flat_layout_loads_and_resumes_bit_for_bit() {
    one_thread();
    let data = lqr_data(20, 0.1, 2);
    let dir = tempfile::tempdir().unwrap();
    let full = MlpPolicyConfig {
        hidden: vec![16],
        train: TrainSettings {
            steps: 30,
            checkpoint_every: 15,
            log_every: 5,
            ..MlpPolicyConfig::default().train
        },
        ..MlpPolicyConfig::default()
    };
    let half = MlpPolicyConfig {
        train: TrainSettings {
            steps: 15,
            ..full.train.clone()
        },
        ..full.clone()
    };
    let (straight, old) = (dir.path().join("straight"), dir.path().join("old"));
    let run = |cfg: &MlpPolicyConfig, at: &std::path::Path, resume: bool| {
        train(
            &TrainRequest::new(cfg, &data, at).named("d").resume(resume),
            &mut quiet,
        )
        .unwrap();
    };
    run(&full, &straight, false);
    run(&half, &old, false);
    diffmorl_train::testing::rewrite_recorded_config(&old, diffmorl_train::testing::flat_layout);
    let recorded = std::fs::read_to_string(old.join("config.json")).unwrap();
    assert!(recorded.contains("\"train_steps\": 15"), "{recorded}");
    assert!(!recorded.contains("\"train\""), "{recorded}");
    let meta = diffmorl_train::checkpoint::read_meta_json(&old).unwrap();
    assert_eq!(
        meta["config"]["train_steps"], 15,
        "the checkpoint is flat: {meta}"
    );
    assert_eq!(
        MlpPolicy::load(&old, Device::Cpu).unwrap().meta().config,
        half
    );
    run(&full, &old, true);
    let read = |d: &std::path::Path| std::fs::read(d.join("checkpoint.safetensors")).unwrap();
    assert!(read(&straight) == read(&old), "the resumed old run differs");
}

#[test]
fn expert_lqr_bc_is_close_to_the_optimum_in_distribution() {
    one_thread();
    let (worst, ratio) = expert_lqr(PolicyKind::Bc);
    assert!(worst < 0.05, "worst scalarised regret {worst:.4}");
    assert!(ratio > 0.95, "HV ratio {ratio:.4}");
}

#[test]
fn expert_lqr_morvs_reaches_most_of_the_optimal_hypervolume() {
    one_thread();
    let (worst, ratio) = expert_lqr(PolicyKind::Rvs);
    assert!(worst < MORVS_REGRET, "worst scalarised regret {worst:.4}");
    assert!(ratio > MORVS_HV, "HV ratio {ratio:.4}");
}

/// (worst scalarised regret over 21 in-distribution preferences, HV / optimal HV).
fn expert_lqr(kind: PolicyKind) -> (f64, f64) {
    let data = lqr_data(500, 0.1, 3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = MlpPolicyConfig {
        hidden: vec![256, 256],
        dropout: 0.0,
        learning_rate: 1e-3,
        train: TrainSettings {
            batch_size: 256,
            steps: 3000,
            checkpoint_every: 3000,
            log_every: 500,
            ..MlpPolicyConfig::default().train
        },
        ..MlpPolicyConfig::default()
    };
    train_kind(
        kind,
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    let mut bc = MlpPolicy::load(dir.path(), Device::Cpu).unwrap();
    let score = score_on_lqr(&mut bc);
    let (worst, ratio) = (score.worst_regret, score.hv_ratio);
    eprintln!("{kind:?} on expert LQR: worst scalarised regret {worst:.4}, HV ratio {ratio:.4}");
    (worst, ratio)
}

// Measured 0.456 and 0.853 (this build, one thread); the bounds leave a margin.
const MORVS_REGRET: f64 = 0.6;
const MORVS_HV: f64 = 0.8;

#[test]
fn plain_bc_ignores_the_preference_and_falls_short_of_bc_p() {
    // The sanity baseline (`--algo bc-plain`): the same MLP without ω in its input. It
    // must act the same for every preference, so its front collapses to one point.
    one_thread();
    let data = lqr_data(200, 0.1, 3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = MlpPolicyConfig {
        hidden: vec![64, 64],
        dropout: 0.0,
        learning_rate: 1e-3,
        train: TrainSettings {
            batch_size: 128,
            steps: 300,
            checkpoint_every: 300,
            log_every: 100,
            ..MlpPolicyConfig::default().train
        },
        ..MlpPolicyConfig::default()
    };
    train_kind(
        PolicyKind::Plain,
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    let mut p = MlpPolicy::load(dir.path(), Device::Cpu).unwrap();
    assert_eq!(p.meta().algo, "bc-plain");
    let prefs = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
    p.reset(&prefs, 0).unwrap();
    let obs = [10.0, 10.0, 10.0, 10.0, 10.0, 10.0];
    let a = p.act(&[0, 1, 2], &obs).unwrap();
    assert_eq!(a[0..2], a[2..4], "plain BC's action depends on ω: {a:?}");
    assert_eq!(a[2..4], a[4..6], "plain BC's action depends on ω: {a:?}");
    let score = score_on_lqr(&mut p);
    eprintln!("plain BC on expert LQR: HV ratio {:.4}", score.hv_ratio);
    // BC(P) on this kind of data reaches more than 0.95 (the test above).
    assert!(score.hv_ratio < 0.9, "HV ratio {:.4}", score.hv_ratio);
}

/// A value out of range is matched by its key, not by parsing the message, and prints as
/// before.
#[test]
fn a_bad_value_is_matched_by_its_key() {
    use diffmorl_core::config::RunConfig;
    let e = diffmorl_baselines::mlp_policy::MlpPolicyConfig::default()
        .with_overrides(&["learning_rate=0".into()])
        .unwrap_err();
    assert_eq!(e.to_string(), "config: learning_rate = 0 must be in (0, 1]");
    match e {
        diffmorl_baselines::MethodError::Settings(c) => {
            assert_eq!(c.key(), Some("learning_rate"))
        }
        e => panic!("{e:?}"),
    }
}
