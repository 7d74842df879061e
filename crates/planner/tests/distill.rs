//! Distillation (`diffmorl_planner::distill`): the student learns the teacher's guided
//! 8-step plans in one unguided evaluation, resumes bit for bit, and refuses what it
//! cannot do. Run in release mode (`scripts/test.sh`).

use std::path::Path;

use diffmorl_core::{PreferenceBounds, SamplerKind};
use diffmorl_data::Dataset;
use diffmorl_diffusion::Sampler;
use diffmorl_planner::distill::{distill, student_config, DistillSettings};
use diffmorl_planner::{train, DiffmorlPlanner, PlannerConfig};
use diffmorl_train::{TrainRequest, TrainSettings};
use tch::Device;

mod common;

/// `n` trajectories of MO-LQR, preferences uniform on the simplex.
fn lqr_data(n: usize, seed: u64) -> Dataset {
    common::lqr_data(
        n,
        0.1,
        seed,
        SamplerKind::Uniform,
        PreferenceBounds::simplex(2),
    )
}

/// A small teacher, trained briefly: its plans are some fixed function of (s, ω), which
/// is all distillation needs.
fn teacher(data: &Dataset, dir: &Path) {
    let cfg = PlannerConfig {
        horizon: 8,
        dim: 8,
        dim_mults: vec![1, 2],
        action_weight: 10.0,
        train: TrainSettings {
            steps: 100,
            checkpoint_every: 100,
            log_every: 100,
            ..PlannerConfig::default().train
        },
        ..PlannerConfig::default()
    };
    train(&TrainRequest::new(&cfg, data, dir).named("d"), &mut |_| {}).unwrap();
}

fn settings(evals: usize, steps: usize) -> DistillSettings {
    DistillSettings {
        evals,
        train_steps: steps,
        learning_rate: 1e-3,
        batch_size: 128,
        ..DistillSettings::default()
    }
}

/// The first actions a planner takes from `states` (raw) for `prefs`.
fn first_actions(planner: &mut DiffmorlPlanner, states: &[f64], prefs: &[Vec<f64>]) -> Vec<f64> {
    let rows: Vec<&[f64]> = prefs.iter().map(Vec::as_slice).collect();
    planner.plan(states, &rows, None).unwrap()
}

fn mean_square_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64
}

#[test]
fn a_one_evaluation_student_plans_what_its_guided_teacher_plans() {
    tch::set_num_threads(1);
    let data = lqr_data(40, 1);
    let dir = tempfile::tempdir().unwrap();
    let (teacher_dir, student_dir) = (dir.path().join("teacher"), dir.path().join("student"));
    teacher(&data, &teacher_dir);
    let tcfg = DiffmorlPlanner::load(&teacher_dir, Device::Cpu)
        .unwrap()
        .meta()
        .config
        .clone();
    let cfg = student_config(&tcfg, &teacher_dir, 100, &settings(1, 300));
    distill(
        &teacher_dir,
        &TrainRequest::new(&cfg, &data, &student_dir).named("d"),
        &mut |_| {},
    )
    .unwrap();

    // States of the data and preferences over the whole simplex (also where a fragment's
    // own ω never was).
    let obs_dim = data.meta().obs_dim;
    let states: Vec<f64> = (0..40)
        .flat_map(|i| {
            let t = data.trajectory(i);
            let k = (7 * i) % t.len();
            t.observations[k * obs_dim..(k + 1) * obs_dim]
                .iter()
                .map(|&v| f64::from(v))
                .collect::<Vec<_>>()
        })
        .collect();
    let prefs: Vec<Vec<f64>> = (0..40)
        .map(|i| {
            let w = (i as f64 * 0.37).fract();
            vec![w, 1.0 - w]
        })
        .collect();
    let mut teacher = DiffmorlPlanner::load(&teacher_dir, Device::Cpu).unwrap();
    let target = first_actions(&mut teacher, &states, &prefs);
    // The profile counts the teacher's plan: 8 network calls (each on the 2B stacked rows).
    let p = teacher.profile();
    assert_eq!((p.plans, p.network_calls), (1, 8));
    assert!(p.network_s > 0.0 && p.sampler_s >= 0.0 && p.actions_s >= 0.0);
    // Before distillation: the teacher's weights in one unguided DDIM step (where the
    // student starts).
    teacher
        .set_sampling(Some(Sampler::ddim(1)), Some(1.0), None)
        .unwrap();
    let before = mean_square_difference(&first_actions(&mut teacher, &states, &prefs), &target);
    let mut student = DiffmorlPlanner::load(&student_dir, Device::Cpu).unwrap();
    assert_eq!(student.sampling().sampler, Sampler::ddim(1));
    assert_eq!(student.sampling().guidance, Some(1.0));
    let d = student
        .meta()
        .config
        .distilled
        .clone()
        .expect("records its teacher");
    assert_eq!(d.teacher_sampler, Sampler::ddim(8));
    assert_eq!(d.teacher_guidance, 1.2);
    assert_eq!(d.teacher_step, 100);
    let after = mean_square_difference(&first_actions(&mut student, &states, &prefs), &target);
    assert_eq!(
        student.profile().network_calls,
        1,
        "one evaluation per decision"
    );
    eprintln!("mean squared first-action difference to the teacher: {before:.4e} before, {after:.4e} after");
    assert!(
        after < 0.2 * before,
        "distillation brought the student's actions from {before:.3e} to {after:.3e} of the teacher's"
    );
}

#[test]
fn distillation_resumes_bit_for_bit_and_refuses_what_it_cannot_do() {
    tch::set_num_threads(1);
    let data = lqr_data(20, 2);
    let dir = tempfile::tempdir().unwrap();
    let teacher_dir = dir.path().join("teacher");
    teacher(&data, &teacher_dir);
    let tcfg = DiffmorlPlanner::load(&teacher_dir, Device::Cpu)
        .unwrap()
        .meta()
        .config
        .clone();
    let mut full = student_config(&tcfg, &teacher_dir, 100, &settings(2, 20));
    full.train.checkpoint_every = 10;
    let mut half = full.clone();
    half.train.steps = 10;
    let run = |req: &TrainRequest<'_, PlannerConfig>,
               p: &mut dyn FnMut(&diffmorl_planner::TrainProgress)| {
        distill(&teacher_dir, req, p)
    };
    let (a, b) = diffmorl_train::testing::straight_and_resumed(
        run,
        &full,
        &half,
        &data,
        &dir.path().join("resume"),
    );
    assert!(
        a == b,
        "a resumed distillation differs from the straight one"
    );

    // The error of a distillation that must be refused.
    let refused = |cfg: &PlannerConfig, data: &Dataset, name: &str| {
        distill(
            &teacher_dir,
            &TrainRequest::new(cfg, data, &dir.path().join(name)).named("d"),
            &mut |_| {},
        )
        .expect_err(name)
        .to_string()
    };
    // 3 evaluations: DDIM's steps for 3 are not among the teacher's 8.
    let three = student_config(&tcfg, &teacher_dir, 100, &settings(3, 5));
    let err = refused(&three, &data, "three");
    assert!(err.contains("not among the teacher's"), "{err}");

    // Another dataset than the teacher's.
    let one = student_config(&tcfg, &teacher_dir, 100, &settings(1, 5));
    let err = refused(&one, &lqr_data(20, 3), "other");
    assert!(err.contains("not the one"), "{err}");

    // A configuration that names no teacher.
    let err = refused(&tcfg, &data, "plain");
    assert!(err.contains("distilled"), "{err}");
}
