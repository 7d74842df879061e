//! The D4MORL MuJoCo tasks: model parity against the published reference models and the
//! task semantics of the paper's App. B.1 (PGMORL / PEDA environment code). Needs the cargo feature `mujoco`.
//!
//! The reference models are the published D4MORL/PGMORL XML files (MuJoCo 2.3.3 re-saves
//! where 3.17 does not compile the originals), not part of this repository: the parity
//! test reads them from `$DIFFMORL_MUJOCO_MODELS` and is ignored where it is not set.
#![cfg(feature = "mujoco")]

use std::path::PathBuf;
use std::sync::Arc;

use diffmorl_envs::mujoco::{compile_model, MujocoEnv, Task, RESET_NOISE};
use diffmorl_envs::{make_env, MoEnv, VecEnv};
use mujoco_rs::wrappers::mj_data::MjData;
use mujoco_rs::wrappers::mj_model::{MjModel, MjtObjBase};

/// `$DIFFMORL_MUJOCO_MODELS`, the folder of the published reference models (the parity
/// test is ignored unless run with `--ignored`, as scripts/test.sh does where it is set).
fn models_dir() -> PathBuf {
    let dir = PathBuf::from(
        std::env::var_os("DIFFMORL_MUJOCO_MODELS").expect("DIFFMORL_MUJOCO_MODELS is not set"),
    );
    assert!(
        dir.is_dir(),
        "DIFFMORL_MUJOCO_MODELS={} is not a folder",
        dir.display()
    );
    dir
}

/// The reference file MuJoCo 3.17 loads for each model: the published file where it
/// compiles, else MuJoCo 2.3.3's re-save of it (see the README in that folder).
fn reference_file(task: Task) -> &'static str {
    match task {
        Task::HalfCheetah => "half_cheetah.xml",
        Task::Hopper | Task::Hopper3 => "hopper.mj3.xml",
        Task::Walker2d => "walker2d.mj3.xml",
        Task::Ant => "ant.xml",
        Task::Swimmer => "swimmer.mj3.xml",
    }
}

/// Joint ranges as the published files state them, in degrees. The re-saves round the
/// converted radians to six significant digits (−150° became −2.61799, off by 3.9e-6;
/// ±100° became ±1.74533, off by 7.5e-7); diffmorl's models keep the published degrees.
fn published_ranges(task: Task) -> &'static [(&'static str, f64, f64)] {
    match task {
        Task::Walker2d => &[
            ("thigh_joint", -150.0, 0.0),
            ("leg_joint", -150.0, 0.0),
            ("foot_joint", -45.0, 45.0),
            ("thigh_left_joint", -150.0, 0.0),
            ("leg_left_joint", -150.0, 0.0),
            ("foot_left_joint", -45.0, 45.0),
        ],
        Task::Swimmer => &[("rot2", -100.0, 100.0), ("rot3", -100.0, 100.0)],
        _ => &[],
    }
}

fn load_reference(dir: &std::path::Path, task: Task, restore_ranges: bool) -> MjModel {
    let path = dir.join(reference_file(task));
    let xml = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut model = compile_model(&xml).unwrap();
    if restore_ranges {
        for &(joint, lo, hi) in published_ranges(task) {
            let id = model
                .name_to_id(MjtObjBase::mjOBJ_JOINT, joint)
                .unwrap_or_else(|| panic!("{joint} not in {}", path.display()));
            model.jnt_range_mut()[id] = [lo.to_radians(), hi.to_radians()];
        }
    }
    model
}

/// A deterministic action sequence that sweeps past the control limits (so clamping and
/// joint limits are exercised) without any random-number library.
fn action(t: usize, nu: usize, high: &[f64]) -> Vec<f64> {
    (0..nu)
        .map(|j| {
            1.2 * high[j]
                * ((0.37 * t as f64 + 1.3 * j as f64).sin()
                    + 0.5 * (0.11 * t as f64 * (j + 1) as f64).cos())
                / 1.5
        })
        .collect()
}

/// Largest |difference| of qpos and qvel over `steps` environment steps of raw physics
/// (no reset noise) under the same actions.
fn trajectory_difference(a: &MjModel, b: &MjModel, task: Task, steps: usize) -> f64 {
    let high: Vec<f64> = task.spec().action_high;
    let mut da = MjData::new(a);
    let mut db = MjData::new(b);
    let mut worst = 0.0f64;
    for t in 0..steps {
        let u = action(t, high.len(), &high);
        da.ctrl_mut().copy_from_slice(&u);
        db.ctrl_mut().copy_from_slice(&u);
        for _ in 0..task.frame_skip() {
            da.step();
            db.step();
        }
        for (x, y) in da
            .qpos()
            .iter()
            .zip(db.qpos())
            .chain(da.qvel().iter().zip(db.qvel()))
        {
            worst = worst.max((x - y).abs());
        }
    }
    worst
}

#[test]
#[ignore = "needs the reference MuJoCo models: set DIFFMORL_MUJOCO_MODELS to their folder (scripts/test.sh then runs it)"]
fn models_match_the_reference_models_bit_for_bit() {
    let dir = models_dir();
    for task in [
        Task::HalfCheetah,
        Task::Hopper,
        Task::Walker2d,
        Task::Ant,
        Task::Swimmer,
    ] {
        let ours = compile_model(task.model_xml()).unwrap();
        let reference = load_reference(&dir, task, true);
        // The physical parameters, compared exactly.
        let pairs: [(&str, Vec<f64>, Vec<f64>); 10] = [
            (
                "body_mass",
                ours.body_mass().to_vec(),
                reference.body_mass().to_vec(),
            ),
            (
                "body_inertia",
                ours.body_inertia().concat(),
                reference.body_inertia().concat(),
            ),
            (
                "body_ipos",
                ours.body_ipos().concat(),
                reference.body_ipos().concat(),
            ),
            (
                "geom_size",
                ours.geom_size().concat(),
                reference.geom_size().concat(),
            ),
            (
                "geom_friction",
                ours.geom_friction().concat(),
                reference.geom_friction().concat(),
            ),
            (
                "dof_damping",
                ours.dof_damping().to_vec(),
                reference.dof_damping().to_vec(),
            ),
            (
                "dof_armature",
                ours.dof_armature().to_vec(),
                reference.dof_armature().to_vec(),
            ),
            (
                "jnt_range",
                ours.jnt_range().concat(),
                reference.jnt_range().concat(),
            ),
            (
                "actuator_gear",
                ours.actuator_gear().concat(),
                reference.actuator_gear().concat(),
            ),
            (
                "actuator_ctrlrange",
                ours.actuator_ctrlrange().concat(),
                reference.actuator_ctrlrange().concat(),
            ),
        ];
        for (name, x, y) in pairs {
            assert_eq!(
                x,
                y,
                "{}: {name} differs from {}",
                task.id(),
                reference_file(task)
            );
        }
        assert_eq!(
            ours.opt().timestep,
            reference.opt().timestep,
            "{}",
            task.id()
        );
        let diff = trajectory_difference(&ours, &reference, task, 1000);
        assert_eq!(diff, 0.0, "{}: trajectories differ by {diff:e}", task.id());
        if !published_ranges(task).is_empty() {
            // Documented, not asserted: what the re-save's rounded joint limits change.
            let rounded = load_reference(&dir, task, false);
            let d = trajectory_difference(&ours, &rounded, task, 1000);
            eprintln!("{}: against the re-save with its rounded joint ranges the trajectories differ by up to {d:e}", task.id());
        }
    }
}

fn run_episode(
    env: &mut dyn MoEnv,
    seed: u64,
    mut policy: impl FnMut(usize, &[f64]) -> Vec<f64>,
) -> (usize, Vec<f64>, bool) {
    let spec = env.spec().clone();
    let mut obs = env.reset(seed);
    let mut ret = vec![0.0; spec.n_objectives];
    for t in 0..spec.max_episode_steps {
        let s = env.step(&policy(t, &obs));
        for (g, r) in ret.iter_mut().zip(&s.reward) {
            *g += r;
        }
        obs = s.obs;
        if s.terminated || s.truncated {
            return (t + 1, ret, s.terminated);
        }
    }
    unreachable!("truncation at max_episode_steps")
}

#[test]
fn registry_has_the_six_tasks_with_the_spec_dimensions() {
    let dims = [
        ("MO-HalfCheetah-v2", 17, 6, 2),
        ("MO-Hopper-v2", 11, 3, 2),
        ("MO-Hopper-v3", 11, 3, 3),
        ("MO-Walker2d-v2", 17, 6, 2),
        ("MO-Ant-v2", 27, 8, 2),
        ("MO-Swimmer-v2", 8, 2, 2),
    ];
    for (id, obs, act, obj) in dims {
        let env = make_env(id).unwrap();
        let s = env.spec();
        assert_eq!(
            (s.obs_dim, s.act_dim, s.n_objectives),
            (obs, act, obj),
            "{id}"
        );
        assert_eq!(s.max_episode_steps, 500, "{id}");
        assert_eq!(s.hv_reference, vec![0.0; obj]);
    }
    let hopper = make_env("MO-Hopper-v2").unwrap();
    assert_eq!(hopper.spec().action_high, vec![2.0, 2.0, 4.0]);
    assert_eq!(hopper.spec().action_low, vec![-2.0, -2.0, -4.0]);
}

#[test]
fn reset_adds_small_seeded_noise_and_hopper_keeps_its_height() {
    for task in Task::ALL {
        let mut env = MujocoEnv::new(task).unwrap();
        let model = diffmorl_envs::mujoco::shared_model(task).unwrap();
        let qpos0 = model.qpos0().to_vec();
        let a = env.reset(7);
        let qpos = env.qpos().to_vec();
        let qvel = env.qvel().to_vec();
        assert_eq!(env.reset(7), a, "{}: same seed, same start", task.id());
        assert_ne!(
            env.reset(8),
            a,
            "{}: another seed, another start",
            task.id()
        );
        env.reset(7);
        for (q, q0) in qpos.iter().zip(&qpos0) {
            assert!(
                (q - q0).abs() <= RESET_NOISE,
                "{}: qpos noise {}",
                task.id(),
                q - q0
            );
        }
        assert!(
            qpos.iter().zip(&qpos0).any(|(q, q0)| q != q0),
            "{}: no qpos noise",
            task.id()
        );
        // Gaussian velocity noise has std 1e-3: allow 6 sigma.
        assert!(
            qvel.iter().all(|v| v.abs() <= 6.0 * RESET_NOISE),
            "{}",
            task.id()
        );
        assert!(
            qvel.iter().any(|&v| v != 0.0),
            "{}: no qvel noise",
            task.id()
        );
        if matches!(task, Task::Hopper | Task::Hopper3) {
            assert_eq!(qpos[1], 1.25, "Hopper keeps its initial height");
        }
        // The observation is qpos without the unobserved coordinates, then qvel.
        let skip = qpos.len() + qvel.len() - a.len();
        assert_eq!(&a[..qpos.len() - skip], &qpos[skip..], "{}", task.id());
    }
}

#[test]
fn objectives_follow_the_spec_formulas() {
    // Re-derive every objective from the physics state around each step.
    for task in Task::ALL {
        let mut env = MujocoEnv::new(task).unwrap();
        let spec = env.spec().clone();
        let dt = diffmorl_envs::mujoco::shared_model(task)
            .unwrap()
            .opt()
            .timestep
            * task.frame_skip() as f64;
        env.reset(3);
        for t in 0..60 {
            let raw = action(t, spec.act_dim, &spec.action_high);
            let a = spec.clip_action(&raw);
            let sq: f64 = a.iter().map(|x| x * x).sum();
            let x0 = env.qpos()[0];
            let torso0 = env.torso_xpos();
            let s = env.step(&raw);
            let q = env.qpos().to_vec();
            let v = (q[0] - x0) / dt;
            let torso1 = env.torso_xpos();
            let (vx, vy) = ((torso1[0] - torso0[0]) / dt, (torso1[1] - torso0[1]) / dt);
            let expected: Vec<f64> = match task {
                Task::HalfCheetah => vec![v.min(4.0) + 1.0, 5.0 - sq],
                Task::Hopper => vec![
                    1.5 * v + 1.0 - 2e-4 * sq,
                    12.0 * (q[1] - 1.25) + 1.0 - 2e-4 * sq,
                ],
                Task::Hopper3 => vec![1.5 * v + 1.0, 12.0 * (q[1] - 1.25) + 1.0, 5.0 - sq],
                Task::Walker2d => vec![v + 1.0, 5.0 - sq],
                Task::Ant => vec![vx + 1.0 - 0.5 * sq, vy + 1.0 - 0.5 * sq],
                Task::Swimmer => vec![v, 0.3 - 0.15 * sq],
            };
            for (k, (r, e)) in s.reward.iter().zip(&expected).enumerate() {
                assert!(
                    (r - e).abs() <= 1e-9 * (1.0 + e.abs()),
                    "{} step {t} objective {k}: {r} vs {e}",
                    task.id()
                );
            }
            if task == Task::Ant && t > 0 {
                // Gym's lag: xpos is one substep behind the free joint's position.
                assert_ne!(torso1[0], q[0], "Ant step {t}: xpos should lag qpos");
                assert!((torso1[0] - q[0]).abs() < 0.05);
            }
            if s.terminated {
                break;
            }
        }
    }
}

#[test]
fn terminations_follow_the_spec() {
    // Zero torque: the Hopper and the Walker fall over and the episode ends early, in a
    // state that violates the healthy test; the Swimmer and the Ant never terminate.
    for task in [Task::Hopper, Task::Walker2d] {
        let mut env = MujocoEnv::new(task).unwrap();
        let act = vec![0.0; env.spec().act_dim];
        let (len, _, terminated) = run_episode(&mut env, 1, |_, _| act.clone());
        assert!(terminated && len < 500, "{}: len {len}", task.id());
        let q = env.qpos();
        let healthy = match task {
            Task::Hopper => {
                q[1] > 0.4
                    && q[2..6]
                        .iter()
                        .all(|a| a.abs() < std::f64::consts::FRAC_PI_2)
            }
            _ => 0.8 < q[1] && q[1] < 2.0 && -1.0 < q[2] && q[2] < 1.0,
        };
        assert!(!healthy, "{}: terminated while healthy: {q:?}", task.id());
    }
    for task in [Task::Swimmer, Task::Ant] {
        let mut env = MujocoEnv::new(task).unwrap();
        let high = env.spec().action_high.clone();
        let (len, ret, terminated) = run_episode(&mut env, 1, |t, _| action(t, high.len(), &high));
        assert!(!terminated && len == 500, "{}", task.id());
        assert!(ret.iter().all(|r| r.is_finite()));
    }
}

#[test]
fn batched_stepping_is_deterministic_across_thread_counts() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut v = VecEnv::new("MO-HalfCheetah-v2", 16).unwrap();
            let seeds: Vec<u64> = (0..16).collect();
            v.reset(&seeds);
            let high = v.spec().action_high.clone();
            for t in 0..50 {
                let acts: Vec<f64> = (0..16)
                    .flat_map(|i| action(t + i, high.len(), &high))
                    .collect();
                v.step(&acts);
            }
            v.returns().to_vec()
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn with_model_rejects_a_model_of_the_wrong_shape() {
    let model = Arc::new(compile_model(Task::Swimmer.model_xml()).unwrap());
    let err = MujocoEnv::with_model(Task::HalfCheetah, model)
        .err()
        .unwrap();
    assert!(err.to_string().contains("MO-HalfCheetah-v2"), "{err}");
    let bad = compile_model("<mujoco><worldbody><body><geom size='1'/></worldbody></mujoco>");
    assert!(bad.is_err());
}
