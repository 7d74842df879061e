//! `diffmorl bench`.

use super::*;

#[test]
fn bench_env_runs_on_a_builtin_task() {
    let table = ok(&[
        "bench",
        "env",
        "--envs",
        "MO-PointMass",
        "--steps",
        "200",
        "--copies",
        "3",
        "--python",
        "none",
    ]);
    assert!(table.contains("| MO-PointMass |"), "{table}");
}

#[test]
fn bench_planner_and_train_take_the_horizon() {
    for (what, extra) in [("planner", "--batch"), ("train", "--batch")] {
        let line = ok(&[
            "bench",
            what,
            "--size",
            "cpu",
            "--horizon",
            "4",
            "--reps",
            "1",
            extra,
            "4",
        ]);
        assert!(line.contains("horizon 4"), "{what}: {line}");
        // The training step is timed phase by phase (BENCHMARKS.md compares them with PyTorch's).
        assert_eq!(
            line.contains("phases (mean of 1 steps): batch"),
            what == "train",
            "{what}: {line}"
        );
    }
    // A horizon the U-Net cannot halve twice is refused with the reason, not a libtorch panic.
    fails(
        &[
            "bench",
            "planner",
            "--horizon",
            "6",
            "--reps",
            "1",
            "--batch",
            "2",
        ],
        &["horizon", "6"],
    );
}

#[test]
fn bench_eval_keeps_the_batch_full_for_the_requested_decisions() {
    // MO-LQR episodes last 50 steps and never terminate early: 60 decisions for 3
    // preferences restart each episode exactly once.
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data.safetensors");
    let run_dir = dir.path().join("run");
    collect_data("MO-LQR-2obj", 10, 0, &data);
    train_tiny(
        "MO-LQR-2obj",
        data.to_str().unwrap(),
        "diffmorl",
        run_dir.to_str().unwrap(),
    );
    let bench_eval = |steps: &str| {
        ok(&[
            "bench",
            "eval",
            "--run",
            run_dir.to_str().unwrap(),
            "--prefs",
            "3",
            "--steps",
            steps,
        ])
    };
    let out = bench_eval("60");
    assert!(
        out.contains("MO-LQR-2obj | 3 preferences × 60 decisions"),
        "{out}"
    );
    assert!(out.contains("| 3 episodes restarted |"), "{out}");
    // Episodes that end with the last decision are complete, not restarted.
    let out = bench_eval("50");
    assert!(out.contains("| 0 episodes restarted |"), "{out}");
}
