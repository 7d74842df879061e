//! End-to-end checks of the DiffMORL planner on MO-LQR, whose optimum is known exactly.
//! Run in release mode (`scripts/test.sh`); the front test trains for a few minutes.

use std::path::Path;

use diffmorl_core::{PreferenceBounds, PreferenceGrid, SamplerKind};
use diffmorl_data::mixup::Augmentation;
use diffmorl_eval::{known_front, run_episodes};
use diffmorl_planner::{train, ActionSource, DiffmorlPlanner, PlannerConfig};
use diffmorl_train::TrainRequest;
use tch::Device;

mod common;
use common::{lqr_data, ENV};
use diffmorl_train::TrainSettings;

fn small_config(steps: usize) -> PlannerConfig {
    PlannerConfig {
        horizon: 8,
        dim: 32,
        dim_mults: vec![1, 2],
        action_weight: 10.0,
        train: TrainSettings {
            steps,
            batch_size: 256,
            checkpoint_every: steps,
            log_every: steps,
            ..PlannerConfig::default().train
        },
        ..PlannerConfig::default()
    }
}

/// The CI-sized budget of the two release tests below: the demo's network for 3 000 steps
/// at batch 128 (the demo trains at 256; half the batch halves their minutes of CI, and
/// they keep their margins, printed by `--nocapture`).
fn release_config() -> PlannerConfig {
    PlannerConfig {
        train: TrainSettings {
            batch_size: 128,
            ..small_config(3000).train
        },
        ..small_config(3000)
    }
}

fn quiet(_: &diffmorl_planner::TrainProgress) {}

/// The tests of this file run in parallel on 2 cores: one libtorch thread each.
fn one_thread() {
    tch::set_num_threads(1);
}

#[test]
fn resume_continues_bit_for_bit_and_new_runs_refuse_old_dirs() {
    one_thread();
    let dir = tempfile::tempdir().unwrap();
    let data = lqr_data(
        20,
        0.1,
        1,
        SamplerKind::Uniform,
        PreferenceBounds::simplex(2),
    );
    let mut cfg = small_config(20);
    cfg.dim = 8;
    cfg.train.checkpoint_every = 10;
    cfg.ema.start_step = 0;
    cfg.ema.update_every = 1;
    let mut half = cfg.clone();
    half.train.steps = 10;
    // The inverse-dynamics model's weights, EMA and Adam state resume exactly too.
    let inv_dir = tempfile::tempdir().unwrap();
    let with_inv = |c: &PlannerConfig| PlannerConfig {
        action: ActionSource::InverseDynamics { hidden: 16 },
        ..c.clone()
    };
    let (a, b) = diffmorl_train::testing::straight_and_resumed(
        train,
        &with_inv(&cfg),
        &with_inv(&half),
        &data,
        inv_dir.path(),
    );
    assert!(a == b, "resumed run with inverse dynamics differs");
    // Includes the check that a second new run into the same directory is refused.
    let (a, b) =
        diffmorl_train::testing::straight_and_resumed(train, &cfg, &half, &data, dir.path());
    let (straight, halves) = (dir.path().join("straight"), dir.path().join("halves"));
    assert!(a == b, "resumed run differs from the uninterrupted one");
    // The noise-level diagnostic: one row per diffusion step, ᾱ falling, finite numbers.
    let planner = DiffmorlPlanner::load(&straight, Device::Cpu).unwrap();
    let levels = planner.noise_level_profile(&data, 64, 0).unwrap();
    assert_eq!(levels.len(), cfg.diffusion_steps);
    assert!(levels.windows(2).all(|w| w[1].alpha_bar < w[0].alpha_bar));
    assert!(levels
        .iter()
        .all(|l| l.action_error.is_finite() && l.condition_effect.is_finite()));
    // Resuming with another configuration is refused.
    let mut other = cfg.clone();
    other.learning_rate = cfg.learning_rate * 2.0;
    assert!(train(
        &TrainRequest::new(&other, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet
    )
    .is_err());
}

#[test]
fn tiny_planner_overfits_one_trajectory_and_replays_it() {
    replays_one_trajectory(ActionSource::Plan);
}

/// With the executed action from the inverse-dynamics model, the model must learn the
/// action between recorded states (teacher-forced: a replay also depends on how exactly
/// the plan's next state is planned, which the inverse model amplifies on MO-LQR).
#[test]
fn tiny_planner_with_inverse_dynamics_recovers_the_recorded_actions() {
    one_thread();
    let bounds = PreferenceBounds::new(vec![0.3, 0.7], vec![0.3, 0.7]).unwrap();
    let data = lqr_data(1, 0.0, 2, SamplerKind::Wide, bounds);
    let t = data.trajectory(0);
    let (o, u) = (data.meta().obs_dim, data.meta().act_dim);
    let row = |k: usize| -> Vec<f64> {
        t.observations[k * o..(k + 1) * o]
            .iter()
            .map(|&v| v as f64)
            .collect()
    };
    // Mean |â − a| over every recorded transition (s_t, s_{t+1}) → a_t, after `steps`.
    let action_error = |steps: usize| -> f64 {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = small_config(steps);
        cfg.data.augmentation = Augmentation::None;
        cfg.action = ActionSource::InverseDynamics { hidden: 64 };
        train(
            &TrainRequest::new(&cfg, &data, dir.path()).named("one"),
            &mut quiet,
        )
        .unwrap();
        let planner = DiffmorlPlanner::load(dir.path(), Device::Cpu).unwrap();
        let mut err = 0.0;
        for k in 0..t.len() - 1 {
            let a = planner
                .inverse_dynamics_action(&row(k), &row(k + 1))
                .unwrap()
                .expect("the planner has the model");
            for (j, &pred) in a.iter().enumerate() {
                err += (pred - t.actions[k * u + j] as f64).abs();
            }
        }
        err / ((t.len() - 1) * u) as f64
    };
    let untrained = action_error(1);
    let trained = action_error(500);
    eprintln!("mean |â − a|: {untrained} after 1 step, {trained} after 500");
    assert!(
        trained < untrained / 4.0,
        "mean |â − a| {trained} after 500 steps against {untrained} after 1"
    );
    // A planner without the model has none.
    let plain = tempfile::tempdir().unwrap();
    let mut cfg = small_config(1);
    cfg.data.augmentation = Augmentation::None;
    train(&TrainRequest::new(&cfg, &data, plain.path()), &mut quiet).unwrap();
    let planner = DiffmorlPlanner::load(plain.path(), Device::Cpu).unwrap();
    assert!(planner
        .inverse_dynamics_action(&row(0), &row(1))
        .unwrap()
        .is_none());
}

fn replays_one_trajectory(action: ActionSource) {
    one_thread();
    // One noise-free trajectory of the optimal policy for ω = (0.3, 0.7).
    // Degenerate bounds: the wide sampler's affine map sends every draw to exactly (0.3, 0.7).
    let bounds = PreferenceBounds::new(vec![0.3, 0.7], vec![0.3, 0.7]).unwrap();
    let data = lqr_data(1, 0.0, 2, SamplerKind::Wide, bounds);
    assert_eq!(data.trajectory(0).preference, &[0.3, 0.7]);
    let target = data.trajectory(0).vector_return();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small_config(1500);
    cfg.data.augmentation = Augmentation::None;
    cfg.action = action;
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("one"),
        &mut quiet,
    )
    .unwrap();
    let mut planner = DiffmorlPlanner::load(dir.path(), Device::Cpu).unwrap();
    let returns = run_episodes(&mut planner, ENV, &[vec![0.3, 0.7]], 0, 1, &mut |_| {}).unwrap();
    let rel: Vec<f64> = returns[0]
        .iter()
        .zip(&target)
        .map(|(g, t)| ((g - t) / t).abs())
        .collect();
    assert!(
        rel.iter().all(|&r| r < 0.05),
        "{action:?}: replayed {:?}, recorded {target:?}",
        returns[0]
    );
}

/// The release test of DiffMORL's defaults: at a CI-sized budget (the demo's network, 3 000
/// steps) on complete MO-LQR-2obj data it must follow the preference (Spearman(ω_i, G_i)
/// ≥ 0.9 on both objectives) and come within 3 % of the optimal front's hypervolume. With
/// the earlier defaults (ε-prediction, an EMA that lagged by thousands of steps) Spearman
/// was about 0.2 and HV / optimal 0.89 (docs/results/diffmorl-diagnosis.md).
#[test]
fn planner_follows_the_preference_and_reaches_the_optimal_front_on_complete_data() {
    one_thread();
    let data = lqr_data(
        1000,
        0.1,
        3,
        SamplerKind::Uniform,
        PreferenceBounds::simplex(2),
    );
    let dir = tempfile::tempdir().unwrap();
    let cfg = release_config();
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("lqr"),
        &mut quiet,
    )
    .unwrap();
    let mut planner = DiffmorlPlanner::load(dir.path(), Device::Cpu).unwrap();
    let grid = PreferenceGrid::with_count(2, 51).unwrap();
    let returns = run_episodes(&mut planner, ENV, grid.points(), 0, 1, &mut |_| {}).unwrap();
    let reference = diffmorl_envs::make_env(ENV)
        .unwrap()
        .spec()
        .hv_reference
        .clone();
    let hv = diffmorl_metrics::hypervolume(&returns, &reference).unwrap();
    let opt = diffmorl_metrics::hypervolume(&known_front(ENV, grid.points()).unwrap(), &reference)
        .unwrap();
    let ratio = hv / opt;
    let rho = diffmorl_metrics::spearman_per_objective(grid.points(), &returns).unwrap();
    eprintln!("HV {hv:.1} / optimal {opt:.1} = {ratio:.4}; Spearman {rho:?}");
    for (i, r) in rho.iter().enumerate() {
        let r = r.expect("ω_i varies over the grid");
        assert!(
            r >= 0.9,
            "Spearman(ω{i}, G{i}) = {r:.3}: the planner ignores ω"
        );
    }
    assert!(
        ratio >= 0.97,
        "DiffMORL reached {ratio:.4} of the optimal front's hypervolume"
    );
    assert!(Path::new(&dir.path().join("train_log.csv")).exists());
}

/// DiffMORL with the DiT backbone (`network = { kind = "dit" }`): same training loop,
/// sampler and planner as the U-Net's. It resumes bit for bit, refuses settings the DiT
/// cannot take, and overfits one trajectory well enough to replay it.
#[test]
fn dit_planner_resumes_bit_for_bit_and_replays_one_trajectory() {
    use diffmorl_core::config::RunConfig;
    use diffmorl_planner::Network;
    one_thread();
    let dit = Network::Dit {
        emb_dim: 32,
        d_model: 32,
        n_heads: 4,
        depth: 2,
    };
    let bad = PlannerConfig {
        network: Network::Dit {
            emb_dim: 32,
            d_model: 30,
            n_heads: 4,
            depth: 2,
        },
        ..PlannerConfig::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("network.d_model = 30"), "{e}");
    let pc = PlannerConfig {
        network: dit,
        condition_mode: diffmorl_nets::ConditionMode::Pc,
        ..PlannerConfig::default()
    };
    assert!(pc
        .validate()
        .unwrap_err()
        .to_string()
        .contains("condition_mode"));

    let dir = tempfile::tempdir().unwrap();
    let data = lqr_data(
        20,
        0.1,
        1,
        SamplerKind::Uniform,
        PreferenceBounds::simplex(2),
    );
    let mut cfg = small_config(20);
    cfg.network = dit;
    cfg.train.checkpoint_every = 10;
    let straight = dir.path().join("straight");
    train(
        &TrainRequest::new(&cfg, &data, &straight).named("d"),
        &mut quiet,
    )
    .unwrap();
    let halves = dir.path().join("halves");
    let mut half = cfg.clone();
    half.train.steps = 10;
    train(
        &TrainRequest::new(&half, &data, &halves).named("d"),
        &mut quiet,
    )
    .unwrap();
    train(
        &TrainRequest::new(&cfg, &data, &halves)
            .named("d")
            .resume(true),
        &mut quiet,
    )
    .unwrap();
    let a = std::fs::read(straight.join("checkpoint.safetensors")).unwrap();
    let b = std::fs::read(halves.join("checkpoint.safetensors")).unwrap();
    assert!(
        a == b,
        "a resumed DiT run differs from the uninterrupted one"
    );

    let bounds = PreferenceBounds::new(vec![0.3, 0.7], vec![0.3, 0.7]).unwrap();
    let one = lqr_data(1, 0.0, 2, SamplerKind::Wide, bounds);
    let target = one.trajectory(0).vector_return();
    let mut cfg = small_config(1500);
    cfg.network = dit;
    cfg.learning_rate = 1e-3;
    cfg.data.augmentation = Augmentation::None;
    let run = dir.path().join("one");
    train(
        &TrainRequest::new(&cfg, &one, &run).named("one"),
        &mut quiet,
    )
    .unwrap();
    let mut planner = DiffmorlPlanner::load(&run, Device::Cpu).unwrap();
    let returns = run_episodes(&mut planner, ENV, &[vec![0.3, 0.7]], 0, 1, &mut |_| {}).unwrap();
    let rel: Vec<f64> = returns[0]
        .iter()
        .zip(&target)
        .map(|(g, t)| ((g - t) / t).abs())
        .collect();
    assert!(
        rel.iter().all(|&r| r < 0.05),
        "replayed {:?}, recorded {target:?}",
        returns[0]
    );
}

#[test]
fn the_learner_profile_times_every_phase_of_its_steps() {
    use diffmorl_train::TrainStep;
    one_thread();
    let data = lqr_data(
        10,
        0.1,
        3,
        SamplerKind::Uniform,
        PreferenceBounds::simplex(2),
    );
    let mut cfg = small_config(5);
    cfg.dim = 8;
    cfg.ema.start_step = 0;
    cfg.ema.update_every = 1;
    let described =
        diffmorl_data::TrainingData::describe(&data, "lqr", cfg.data.state_scaling).unwrap();
    let mut learner =
        diffmorl_planner::train::learner(&cfg, &data, &described, Device::Cpu).unwrap();
    learner.step(0).unwrap();
    assert_eq!(learner.profile().steps, 1);
    learner.reset_profile();
    assert_eq!(learner.profile(), diffmorl_planner::TrainProfile::default());
    let start = std::time::Instant::now();
    for step in 1..=3 {
        learner.step(step).unwrap();
    }
    let wall = start.elapsed().as_secs_f64();
    let p = learner.profile();
    assert_eq!(p.steps, 3);
    let phases = [p.batch_s, p.forward_s, p.backward_s, p.adam_s, p.ema_s];
    assert!(phases.iter().all(|&s| s > 0.0), "{p:?}");
    // The phases are consecutive laps of one clock inside each step: their sum is the steps'
    // time up to the loss's read-back, never more than the wall time around them.
    let sum: f64 = phases.iter().sum();
    assert!(
        sum <= wall && sum > 0.5 * wall,
        "phases {sum} s, wall {wall} s: {p:?}"
    );
}

/// Planning conditions: `support = nearest` plans a preference outside the data's range
/// for the nearest one inside it (shrunk by its margin) and leaves those inside alone;
/// `return_target = front` asks for the normalised return of the data front's best point
/// for that preference instead of ω ⊙ 1; the paper's setting conditions on ω ⊙ 1 as asked.
/// Every plan records the next state it expects, in the environment's units.
#[test]
fn planning_conditions_follow_the_support_and_the_return_target() {
    use diffmorl_eval::Agent;
    use diffmorl_planner::{PreferenceSupport, ReturnTarget};
    one_thread();
    let bounds = PreferenceBounds::new(vec![0.4, 0.4], vec![0.6, 0.6]).unwrap();
    let data = lqr_data(40, 0.1, 4, SamplerKind::Uniform, bounds);
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small_config(10);
    cfg.dim = 8;
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("narrow"),
        &mut quiet,
    )
    .unwrap();
    let mut planner = DiffmorlPlanner::load(dir.path(), Device::Cpu).unwrap();
    let region = planner.meta().data.region.clone();
    let (lo, hi) = (region.pref_min[0], region.pref_max[0]);
    assert!(lo >= 0.4 && hi <= 0.6 && lo < hi, "{region:?}");
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
    let nearest = |margin, min_utility| {
        Some(PreferenceSupport::Nearest {
            margin,
            min_utility,
        })
    };
    // The cpu default: the nearest preference 0.02 inside the range, the front's return.
    assert_eq!(
        planner.conditioning(),
        (
            ReturnTarget::Front,
            PreferenceSupport::Nearest {
                margin: 0.02,
                min_utility: 0.5
            }
        )
    );
    // … in the part of the range where the data does well (recorded by training; here
    // the whole range or less).
    let data_quality = &planner.meta().data;
    assert_eq!(data_quality.preference_quality.len(), 40);
    let reliable = data_quality.reliable_region(0.5).unwrap();
    let top = reliable.pref_max[0];
    assert!(top <= hi && reliable.pref_min[0] >= lo, "{reliable:?}");
    let (w, _) = planner.condition_for(&[0.9, 0.1], None);
    assert!(close(&w, &[top - 0.02, 1.0 - top + 0.02]), "{w:?}");
    assert_eq!(planner.support_note(), None);
    // A threshold no preference reaches plans in the whole range, and says so.
    planner.set_conditioning(None, nearest(0.02, 1.0));
    assert!(planner.support_note().unwrap().contains("no preference"));
    let (w, _) = planner.condition_for(&[0.9, 0.1], None);
    assert!(close(&w, &[hi - 0.02, 1.0 - hi + 0.02]), "{w:?}");
    // The paper's setting: as asked, ω ⊙ 1.
    planner.set_conditioning(
        Some(ReturnTarget::Unit),
        Some(PreferenceSupport::Extrapolate),
    );
    let (w, r) = planner.condition_for(&[0.9, 0.1], None);
    assert!(
        close(&w, &[0.9, 0.1]) && close(&r, &[0.9, 0.1]),
        "{w:?} {r:?}"
    );
    // Nearest: outside → the range's edge (margin 0) or the margin inside it.
    planner.set_conditioning(None, nearest(0.0, 0.0));
    let (w, r) = planner.condition_for(&[0.9, 0.1], None);
    assert!(close(&w, &[hi, 1.0 - hi]) && close(&r, &w), "{w:?} {r:?}");
    planner.set_conditioning(None, nearest(0.02, 0.0));
    let (w, _) = planner.condition_for(&[0.0, 1.0], None);
    let edge = lo + 0.02;
    assert!(close(&w, &[edge, 1.0 - edge]), "{w:?} against {edge}");
    let inside = [0.5 * (lo + hi), 1.0 - 0.5 * (lo + hi)];
    assert!(close(&planner.condition_for(&inside, None).0, &inside));
    // Front: the normalised return of argmax_p ω·p over the recorded front, times ω.
    planner.set_conditioning(Some(ReturnTarget::Front), None);
    let front = planner.meta().data.dataset_front.clone();
    let best = front
        .iter()
        .max_by(|a, b| {
            let u = |p: &Vec<f64>| inside[0] * p[0] + inside[1] * p[1];
            u(a).total_cmp(&u(b))
        })
        .unwrap();
    let goal = planner.meta().data.normaliser.normalise_return(best);
    let (w, r) = planner.condition_for(&inside, None);
    assert!(
        close(&r, &[w[0] * goal[0], w[1] * goal[1]]),
        "{r:?} {goal:?}"
    );
    assert!(goal.iter().all(|g| *g <= 1.0 + 1e-9) && goal.iter().any(|g| *g < 1.0 - 1e-3));
    // An explicit target replaces R̂.
    let (_, r) = planner.condition_for(&inside, Some(&[0.5, 0.25]));
    assert!(close(&r, &[inside[0] * 0.5, inside[1] * 0.25]), "{r:?}");
    // The plan's next state, de-normalised: as many values as states, finite, and near the
    // current state (MO-LQR moves by the action, a few units at most).
    planner.reset(&[inside.to_vec()], 0).unwrap();
    let obs = [10.0, 10.0];
    planner.act(&[0], &obs).unwrap();
    let next = planner.planned_next_observations().unwrap();
    assert_eq!(next.len(), 2);
    assert!(
        next.iter()
            .all(|v| v.is_finite() && (v - 10.0).abs() < 20.0),
        "{next:?}"
    );
}

/// The release test of planning at every preference: on MO-LQR-2obj data whose preferences
/// cover only ω0 ∈ [0.4, 0.6], DiffMORL at a CI-sized budget (the demo's network, 3 000
/// steps) with its defaults must do, at every preference of a 21-point grid, at least 0.9 of
/// what the best trajectory of its data does there: U(ω) = ω·(G − z) / max_p ω·(p − z) ≥ 0.9
/// over the data's non-dominated returns p, z the task's HV reference point. Outside the
/// range the default plans for the nearest preference inside it (`support = nearest`);
/// conditioning on those preferences as asked (the paper's) is measured alongside and
/// printed (docs/results/diffmorl-per-preference.md).
#[test]
fn planner_does_at_every_preference_what_its_data_does_for_it() {
    use diffmorl_planner::PreferenceSupport;
    one_thread();
    let bounds = PreferenceBounds::new(vec![0.4, 0.4], vec![0.6, 0.6]).unwrap();
    let data = lqr_data(1000, 0.1, 3, SamplerKind::Uniform, bounds);
    let dir = tempfile::tempdir().unwrap();
    let cfg = release_config();
    train(
        &TrainRequest::new(&cfg, &data, dir.path()).named("narrow"),
        &mut quiet,
    )
    .unwrap();
    let mut planner = DiffmorlPlanner::load(dir.path(), Device::Cpu).unwrap();
    let grid = PreferenceGrid::with_count(2, 21).unwrap();
    let front = planner.meta().data.dataset_front.clone();
    let reference = diffmorl_envs::make_env(ENV)
        .unwrap()
        .spec()
        .hv_reference
        .clone();
    let utility = |planner: &mut DiffmorlPlanner| -> Vec<f64> {
        let returns = run_episodes(planner, ENV, grid.points(), 0, 1, &mut |_| {}).unwrap();
        diffmorl_metrics::utility_per_preference(grid.points(), &returns, &front, &reference)
            .unwrap()
            .into_iter()
            .map(|u| u.expect("MO-LQR's returns lie above its HV reference point"))
            .collect()
    };
    let ours = utility(&mut planner);
    planner.set_conditioning(None, Some(PreferenceSupport::Extrapolate));
    let papers = utility(&mut planner);
    let show = |u: &[f64]| {
        grid.points()
            .iter()
            .zip(u)
            .map(|(w, u)| format!("{:.2}:{u:.3}", w[0]))
            .collect::<Vec<_>>()
            .join(" ")
    };
    eprintln!(
        "U by ω0, nearest: {}\nU by ω0, as asked: {}",
        show(&ours),
        show(&papers)
    );
    let (worst, at) = ours
        .iter()
        .zip(grid.points())
        .min_by(|a, b| a.0.total_cmp(b.0))
        .unwrap();
    assert!(
        *worst >= 0.9,
        "U({at:?}) = {worst:.3} < 0.9: the planner does not do at every preference what its data does"
    );
}
