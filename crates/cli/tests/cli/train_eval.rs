//! `diffmorl train` and `diffmorl eval`: every method, their files, resuming, locks, memory and threads.

use super::*;

#[test]
fn train_and_eval_bc_through_the_same_commands() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    ok(&[
        "dataset",
        "collect",
        "--env",
        "MO-LQR-2obj",
        "--trajectories",
        "30",
        "--seed",
        "1",
        "--out",
        &p("lqr.safetensors"),
    ]);
    let train = [
        "train",
        "--env",
        "MO-LQR-2obj",
        "--dataset",
        &p("lqr.safetensors"),
        "--algo",
        "bc",
        "--set",
        "train_steps=60",
        "--set",
        "hidden=[32,32]",
        "--set",
        "log_every=20",
        "--out",
        &p("bc"),
    ];
    ok(&train);
    assert!(dir.path().join("bc/checkpoint.safetensors").exists());
    let log = std::fs::read_to_string(dir.path().join("bc/train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 4, "{log}");
    // Same refusal and resume rules as the planner.
    fails(&train, &["--resume"]);
    let mut longer = train.to_vec();
    longer[8] = "train_steps=80";
    longer.push("--resume");
    ok(&longer);
    fails(
        &[
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            &p("lqr.safetensors"),
            "--algo",
            "bc",
            "--set",
            "dropout=1.5",
            "--out",
            &p("bad"),
        ],
        &["dropout"],
    );
    fails(
        &[
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            &p("lqr.safetensors"),
            "--algo",
            "dqn",
            "--out",
            &p("m"),
        ],
        &[
            "unknown algorithm 'dqn'",
            "modt, morvs, bc, cql, moduli, diffmorl",
        ],
    );
    // MORvS(P) goes through the same commands.
    ok(&[
        "train",
        "--env",
        "MO-LQR-2obj",
        "--dataset",
        &p("lqr.safetensors"),
        "--algo",
        "morvs",
        "--set",
        "train_steps=40",
        "--set",
        "hidden=[16]",
        "--out",
        &p("morvs"),
    ]);
    ok(&[
        "eval",
        "--run",
        &p("morvs"),
        "--prefs",
        "3",
        "--seeds",
        "1",
        "--out",
        &p("res-m"),
    ]);
    let r = std::fs::read_to_string(dir.path().join("res-m/results.json")).unwrap();
    assert!(r.contains("\"agent\": \"morvs\""), "{r}");
    let md = ok(&[
        "eval",
        "--run",
        &p("bc"),
        "--prefs",
        "5",
        "--seeds",
        "1",
        "--out",
        &p("res"),
    ]);
    assert!(md.contains("HV"), "{md}");
    let r = json(&std::fs::read_to_string(dir.path().join("res/results.json")).unwrap());
    assert!(r.to_string().contains(r#""agent":"bc""#), "{r}");
    assert!(dir.path().join("res/pareto.png").exists());
    fails(
        &[
            "eval",
            "--run",
            &p("bc"),
            "--guidance",
            "2",
            "--out",
            &p("res2"),
        ],
        &["--guidance", "bc run"],
    );
}

/// `train` writes train_log.jsonl beside train_log.csv (the same rows; a resumed run
/// rewrites it, repeating no step) and `eval` writes metrics.jsonl with morl-baselines'
/// keys, holding results.json's numbers, which `diffmorl metrics` on the same returns
/// reproduces.
#[test]
fn train_and_eval_write_json_lines_equal_to_their_csv_and_results() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    collect_data("MO-LQR-2obj", 20, 1, &dir.path().join("lqr.safetensors"));
    let (data, out) = (p("lqr.safetensors"), p("bc"));
    let mut train = vec![
        "train",
        "--env",
        "MO-LQR-2obj",
        "--dataset",
        &data,
        "--algo",
        "bc",
        "--set",
        "hidden=[16]",
        "--set",
        "log_every=10",
        "--set",
        "train_steps=30",
        "--out",
        &out,
    ];
    ok(&train);
    let run = dir.path().join("bc");
    let check_log = |n: usize| {
        let csv = std::fs::read_to_string(run.join("train_log.csv")).unwrap();
        let rows: Vec<(u64, f64)> = csv
            .lines()
            .skip(1)
            .map(|l| {
                let (s, v) = l.split_once(',').unwrap();
                (s.parse().unwrap(), v.parse().unwrap())
            })
            .collect();
        let lines = json_lines(&run.join("train_log.jsonl"));
        assert_eq!(lines.len(), n, "{lines:?}");
        assert_eq!(rows.len(), n, "{csv}");
        for (line, (step, loss)) in lines.iter().zip(&rows) {
            let keys: Vec<&String> = line.as_object().unwrap().keys().collect();
            assert_eq!(keys, ["global_step", "train/loss"], "{line}");
            assert_eq!(line["global_step"].as_u64(), Some(*step));
            assert_eq!(line["train/loss"].as_f64(), Some(*loss), "{line}");
        }
        rows.last().unwrap().0
    };
    assert_eq!(check_log(3), 30);
    // Resumed to 50 steps: 5 lines, none twice.
    train[12] = "train_steps=50";
    train.push("--resume");
    ok(&train);
    assert_eq!(check_log(5), 50);

    ok(&[
        "eval",
        "--run",
        &p("bc"),
        "--prefs",
        "5",
        "--seeds",
        "2",
        "--out",
        &p("res"),
    ]);
    let res = dir.path().join("res");
    let r = json(&std::fs::read_to_string(res.join("results.json")).unwrap());
    let lines = json_lines(&res.join("metrics.jsonl"));
    assert_eq!(lines.len(), 1, "{lines:?}");
    let m = &lines[0];
    assert_eq!(m["global_step"], 50);
    assert_eq!(r["setup"]["train_steps"], 50);
    for (key, field) in [
        ("eval/hypervolume", "hv"),
        ("eval/sparsity", "sp"),
        ("eval/eum", "eum"),
        ("eval/cardinality", "cardinality"),
        ("eval/igd", "igd"),
        ("eval/mul", "mul"),
    ] {
        assert!(m[key].is_number(), "{key}: {m}");
        assert_eq!(m[key], r[field]["mean"], "{key}");
    }
    // The utility against the training data's front, per seed summarised, over seeds.
    for (key, stat) in [
        ("eval/utility_mean", "mean"),
        ("eval/utility_p10", "p10"),
        ("eval/utility_min", "min"),
        ("eval/utility_below_0.9", "share_below_0_9"),
        ("eval/utility_below_0.5", "share_below_0_5"),
    ] {
        assert!(m[key].is_number(), "{key}: {m}");
        assert_eq!(m[key], r["utility"][stat]["mean"], "{key}");
    }
    assert_eq!(m["utility_reference"], "dataset_front");
    assert!(m.get("eval/utility_complete_mean").is_none(), "{m}");
    // No RM reference given: no RM keys.
    assert!(m.get("eval/rm_all").is_none(), "{m}");
    assert_eq!(m["hv_reference"], r["setup"]["hv_reference"]);
    assert_eq!(m["eum_weights"], 5);
    assert_eq!(r["eum_weights"], 5);
    // MO-LQR: IGD against its exact front.
    assert_eq!(m["igd_reference"], "optimal_front");
    assert_eq!(r["igd_reference"], "optimal_front");
    assert_eq!(m["env_id"], "MO-LQR-2obj");
    assert_eq!(m["agent"], "bc");
    assert_eq!(m["eval_seeds"], 2);
    // The summary states the reference point, the weights and the reference front.
    let md = std::fs::read_to_string(res.join("summary.md")).unwrap();
    assert!(
        md.contains("HV reference [")
            && md.contains("EUM ↑ (weights: the 5 evaluated preferences)")
            && md.contains("IGD ↓ (reference: the exact optimal front"),
        "{md}"
    );
    // Each seed's numbers are those of `diffmorl metrics` on its returns in returns.csv,
    // with the same reference point, weights (the 5-point lattice) and front.
    let csv = std::fs::read_to_string(res.join("returns.csv")).unwrap();
    let front = dir.path().join("front.json");
    std::fs::write(&front, r["setup"]["optimal"].to_string()).unwrap();
    let hv_ref: Vec<String> = r["setup"]["hv_reference"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.to_string())
        .collect();
    for (k, seed) in r["seeds"].as_array().unwrap().iter().enumerate() {
        let returns: String = csv
            .lines()
            .skip(1)
            .filter(|l| l.split(',').next() == Some(&seed["seed"].to_string()))
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                format!("{},{}\n", f[5], f[6])
            })
            .collect();
        assert_eq!(returns.lines().count(), 5, "{csv}");
        let pts = dir.path().join(format!("seed-{k}.csv"));
        std::fs::write(&pts, returns).unwrap();
        let v = json(&ok(&[
            "metrics",
            pts.to_str().unwrap(),
            "--json",
            &format!("--ref={}", hv_ref.join(",")),
            "--weights",
            "5",
            "--igd-front",
            front.to_str().unwrap(),
        ]));
        for (ours, theirs) in [("hv", "hv"), ("sp", "sp"), ("eum", "eum"), ("igd", "igd")] {
            let (a, b) = (v[ours].as_f64().unwrap(), seed[theirs].as_f64().unwrap());
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1.0),
                "{ours}: {a} vs {b}"
            );
        }
        assert_eq!(v["cardinality"], seed["cardinality"]);
    }
    // Evaluating again into the same directory replaces the line, it does not add one.
    ok(&[
        "eval",
        "--run",
        &p("bc"),
        "--prefs",
        "5",
        "--seeds",
        "1",
        "--out",
        &p("res"),
        "--force",
    ]);
    let lines = json_lines(&res.join("metrics.jsonl"));
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["eval_seeds"], 1);
}

#[test]
fn every_algorithm_trains_and_evaluates_on_the_built_in_tasks() {
    for env in ["MO-LQR-2obj", "MO-PointMass"] {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data.safetensors");
        collect_data(env, 20, 1, &data);
        every_algorithm(env, data.to_str().unwrap(), dir.path(), "5");
    }
}

#[cfg(feature = "mujoco")]
#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn every_algorithm_trains_and_evaluates_on_a_generated_mujoco_dataset() {
    let policies = pgmorl_policy("MO-HalfCheetah-v2");
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("hc.safetensors");
    ok(&[
        "dataset",
        "generate",
        "--env",
        "MO-HalfCheetah-v2",
        "--policies",
        policies.to_str().unwrap(),
        "--quality",
        "expert",
        "--trajectories",
        "4",
        "--out",
        data.to_str().unwrap(),
    ]);
    every_algorithm("MO-HalfCheetah-v2", data.to_str().unwrap(), dir.path(), "2");
}

/// `eval --reference` takes only a dataset of the run's task: another task's data with as
/// many objectives (and, for MO-PointMass, other state dimensions) is refused with one line
/// before anything is evaluated, and no results are written.
#[test]
fn an_rm_reference_of_another_task_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("lqr.safetensors");
    let run_dir = dir.path().join("run");
    collect_data("MO-LQR-2obj", 6, 0, &data);
    train_tiny(
        "MO-LQR-2obj",
        data.to_str().unwrap(),
        "bc",
        run_dir.to_str().unwrap(),
    );
    for other in ["MO-PointMass", "MO-Grid"] {
        let foreign = dir.path().join(format!("{other}.safetensors"));
        collect_data(other, 4, 0, &foreign);
        let out = dir.path().join(format!("eval-{other}"));
        fails(
            &[
                "eval",
                "--run",
                run_dir.to_str().unwrap(),
                "--prefs",
                "3",
                "--reference",
                foreign.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &["--reference", other, "not on MO-LQR-2obj"],
        );
        assert!(!out.join("results.json").exists());
    }
    // The run's own task is accepted.
    ok(&[
        "eval",
        "--run",
        run_dir.to_str().unwrap(),
        "--prefs",
        "3",
        "--reference",
        data.to_str().unwrap(),
        "--out",
        dir.path().join("eval-own").to_str().unwrap(),
    ]);
}

/// Two `train` processes into one `--out`: the second is refused with one line naming the
/// directory and the first's process id, and writes nothing there. A killed holder leaves
/// no lock behind: the next `train --resume` gets past it.
#[cfg(unix)]
#[test]
fn a_second_writer_into_a_run_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 6, 0, &data);
    let run_dir = dir.path().join("run");
    let long = |resume: bool| {
        let mut c = bin();
        c.args([
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            data.to_str().unwrap(),
            "--algo",
            "bc",
            "--out",
            run_dir.to_str().unwrap(),
            "--set",
            "train_steps=100000000",
            "--set",
            "hidden=[16]",
            "--set",
            "checkpoint_every=20",
        ]);
        if resume {
            c.arg("--resume");
        }
        c.stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let wait_for = |f: &Path| {
        for _ in 0..600 {
            if f.exists() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        panic!("{} never appeared", f.display());
    };
    let mut first = long(false);
    wait_for(&run_dir.join("checkpoint.safetensors"));
    let config = std::fs::read(run_dir.join("config.json")).unwrap();
    let pid = first.id().to_string();
    for resume in [false, true] {
        let mut args = vec![
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            data.to_str().unwrap(),
            "--algo",
            "bc",
            "--out",
            run_dir.to_str().unwrap(),
            "--set",
            "train_steps=100",
        ];
        if resume {
            args.push("--resume");
        }
        fails(&args, &["run", "in use by another diffmorl process", &pid]);
    }
    assert_eq!(std::fs::read(run_dir.join("config.json")).unwrap(), config);
    first.kill().unwrap();
    first.wait().unwrap();
    // The lock went with the process.
    let mut second = long(true);
    std::thread::sleep(std::time::Duration::from_secs(3));
    let still_running = second.try_wait().unwrap().is_none();
    second.kill().ok();
    let out = second.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(still_running, "the resumed run stopped: {stderr}");
    assert!(!stderr.contains("in use"), "{stderr}");
}

/// `train --resume` to fewer steps than the checkpoint holds is refused, and `config.json`
/// keeps the length the checkpoint was trained to.
#[test]
fn resuming_to_fewer_steps_than_trained_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 6, 0, &data);
    let run_dir = dir.path().join("run");
    let train = |steps: &str, resume: bool| {
        let mut args = vec![
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            data.to_str().unwrap(),
            "--algo",
            "bc",
            "--out",
            run_dir.to_str().unwrap(),
            "--set",
            "hidden=[16]",
            "--set",
            steps,
        ];
        if resume {
            args.push("--resume");
        }
        args.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let args = train("train_steps=40", false);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let config = std::fs::read(run_dir.join("config.json")).unwrap();
    let args = train("train_steps=20", true);
    fails(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        &["--resume", "has trained 40 steps", "more than the 20"],
    );
    assert_eq!(std::fs::read(run_dir.join("config.json")).unwrap(), config);
    // As long as it has trained is accepted (nothing left to do).
    let args = train("train_steps=40", true);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
}

/// A configuration too large for the machine is refused with one line naming its key,
/// before any allocation and before the run directory exists: a U-Net width (once a panic
/// inside libtorch's variable store), a batch size and mixup's b′ (once an abort, exit
/// 134), a DiT width and an MLP's hidden widths (once panics), a horizon and MODT's context
/// (once gigabytes with no output; here longer than every trajectory of the data).
#[test]
fn a_configuration_too_large_for_memory_is_refused_with_one_line() {
    if !Path::new("/proc/meminfo").exists() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 4, 0, &data);
    let run_dir = dir.path().join("run");
    let cases: &[(&str, &[&str], &str)] = &[
        ("diffmorl", &["dim=100000"], "dim = 100000"),
        (
            "diffmorl",
            &["batch_size=1000000000"],
            "batch_size = 1000000000",
        ),
        (
            "diffmorl",
            &["augmentation.kind=mixup", "augmentation.extra=1000000000"],
            "augmentation.extra = 1000000000",
        ),
        (
            "diffmorl",
            &["network.kind=dit", "network.d_model=100000"],
            "network.d_model = 100000",
        ),
        (
            "diffmorl",
            &["diffusion_steps=10000000000"],
            "diffusion_steps",
        ),
        ("diffmorl", &["horizon=1000000"], "horizon = 1000000"),
        ("bc", &["hidden=[10000000,10000000]"], "hidden"),
        (
            "modt",
            &["context_len=100000", "eval_context=1"],
            "context_len = 100000",
        ),
    ];
    // Beyond the data's 50-step trajectories, these two are refused for that first.
    let beyond_the_data = |key: &str| key.starts_with("horizon") || key.starts_with("context_len");
    for (algo, sets, key) in cases {
        let mut args = vec![
            "train",
            "--env",
            "MO-LQR-2obj",
            "--algo",
            algo,
            "--dataset",
            data.to_str().unwrap(),
            "--out",
            run_dir.to_str().unwrap(),
        ];
        for s in *sets {
            args.extend(["--set", s]);
        }
        if beyond_the_data(key) {
            fails(
                &args,
                &[
                    key,
                    "longer than the longest trajectory of the data (50 steps)",
                ],
            );
        } else {
            fails(&args, &[key, "GiB available", &format!("training {algo}")]);
        }
        assert!(
            !run_dir.exists(),
            "{algo} {sets:?} left {}",
            run_dir.display()
        );
    }
}

/// An evaluation of 10^6 preferences runs in batches (1024 by default): within a 3 GB
/// address-space limit, where one batch of all of them fails (the test above), and it says
/// so batch by batch off a terminal, the first line after one batch's rollout.
#[cfg(unix)]
#[test]
fn a_million_preferences_run_in_batches_within_a_memory_limit_and_show_progress() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 4, 0, &data);
    train_tiny("MO-LQR-2obj", data.to_str().unwrap(), "diffmorl", &p("run"));
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 3000000; exec \"$0\" eval --run \"$1\" --prefs 1000000 --batch 250 --out \"$2\"")
        .arg(env!("CARGO_BIN_EXE_diffmorl"))
        .arg(p("run"))
        .arg(p("e"))
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    // Two batches' lines, or what the command said before it ended; killed after 300 s.
    let (finished, waiting) = std::sync::mpsc::channel::<()>();
    let watchdog = std::thread::spawn(move || {
        if waiting
            .recv_timeout(std::time::Duration::from_secs(300))
            .is_err()
        {
            let _ = Command::new("kill").arg(pid.to_string()).status();
        }
    });
    let lines: Vec<String> = std::io::BufReader::new(child.stderr.take().unwrap())
        .lines()
        .map_while(Result::ok)
        .take(2)
        .collect();
    let _ = child.kill();
    let _ = child.wait();
    // The child is reaped: stop the watchdog before its pid can be anyone else's.
    let _ = finished.send(());
    watchdog.join().unwrap();
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(
        lines[0].starts_with("eval seed 0: episode 1/1, batch 1/4000 (250 preferences) in ")
            && lines[1].starts_with("eval seed 0: episode 1/1, batch 2/4000 (250 preferences) in "),
        "{lines:?}"
    );
}

/// An allocation libtorch cannot make is one error line, not a panic, and the failed
/// command leaves no folder behind: here an evaluation of 10^6 preferences in one batch
/// (`--batch 1000000`) under a 3 GB address-space limit, whose planning batch (512 MB a
/// tensor) does not fit.
#[cfg(unix)]
#[test]
fn a_failed_libtorch_allocation_is_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 4, 0, &data);
    train_tiny("MO-LQR-2obj", data.to_str().unwrap(), "diffmorl", &p("run"));
    let o = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 3000000; exec \"$0\" eval --run \"$1\" --prefs 1000000 --batch 1000000 --out \"$2\"")
        .arg(env!("CARGO_BIN_EXE_diffmorl"))
        .arg(p("run"))
        .arg(p("e"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let last = err.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
    assert!(
        last.starts_with("error: libtorch could not allocate memory (") && last.contains("--batch"),
        "{err}"
    );
    assert!(
        !err.contains("frame #") && !err.contains("panicked"),
        "{err}"
    );
    assert!(
        !dir.path().join("e").exists(),
        "the failed eval left its --out"
    );
}

/// The global `--threads` sets libtorch's thread count: a run with `--threads 1` equals, byte
/// for byte, the run made with `OMP_NUM_THREADS=1` (the count changes results, so a flag that
/// were ignored would give the default's numbers on a machine with more than one core).
#[test]
fn the_threads_flag_sets_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 10, 0, &data);
    let train = |out: &str, flag: bool| {
        let mut c = bin();
        if flag {
            c.args(["--threads", "1"]);
        } else {
            c.env("OMP_NUM_THREADS", "1");
        }
        let run_dir = dir.path().join(out);
        let o = c
            .args(["train", "--env", "MO-LQR-2obj", "--dataset"])
            .arg(&data)
            .args(["--out"])
            .arg(&run_dir)
            .args(["--set", "train_steps=30"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(run_dir.join("checkpoint.safetensors")).unwrap()
    };
    assert!(train("flag", true) == train("env", false));
}

/// Training uses one libtorch thread unless `--threads` or `OMP_NUM_THREADS` asks for more
/// (BENCHMARKS.md, "Training under a competing load": only one thread keeps its speed when
/// another process takes a core), and a run with the default equals one with `--threads 1`.
#[test]
fn training_uses_one_thread_unless_asked() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 20, 0, &data);
    let data = data.to_str().unwrap();
    let train = |out: &str, extra: &[&str], omp: Option<&str>| -> String {
        let mut cmd = bin();
        cmd.env_remove("OMP_NUM_THREADS");
        if let Some(n) = omp {
            cmd.env("OMP_NUM_THREADS", n);
        }
        let run_dir = dir.path().join(out);
        cmd.args(extra).args([
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            data,
            "--out",
            run_dir.to_str().unwrap(),
        ]);
        for o in tiny_overrides("diffmorl") {
            cmd.args(["--set", o]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stderr).unwrap()
    };
    assert!(train("default", &[], None).contains("on 1 libtorch thread)"));
    assert!(train("one", &["--threads", "1"], None).contains("on 1 libtorch thread)"));
    assert!(train("two", &["--threads", "2"], None).contains("on 2 libtorch threads)"));
    assert!(train("omp", &[], Some("2")).contains("on 2 libtorch threads)"));
    let ckpt =
        |run: &str| std::fs::read(dir.path().join(run).join("checkpoint.safetensors")).unwrap();
    assert_eq!(ckpt("default"), ckpt("one"));
}

/// A checkpoint whose recorded task is not the one its networks were built for (an edited
/// `meta.env_id`) is refused before any rollout, naming both, instead of running a network
/// made for 2-D states on a 4-D task and labelling the returns with the other task's
/// objectives.
#[test]
fn a_checkpoint_whose_task_does_not_match_its_networks_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 4, 0, &data);
    for algo in ["diffmorl", "bc"] {
        let run = p(&format!("run-{algo}"));
        train_tiny("MO-LQR-2obj", data.to_str().unwrap(), algo, &run);
        let ckpt = Path::new(&run).join("checkpoint.safetensors");
        edit_checkpoint_env_id(&ckpt, "MO-PointMass");
        let meta = std::fs::read(&ckpt).unwrap();
        assert!(String::from_utf8_lossy(&meta).contains("MO-PointMass"));
        fails(
            &[
                "eval",
                "--run",
                &run,
                "--prefs",
                "3",
                "--out",
                &p(&format!("e-{algo}")),
            ],
            &["MO-PointMass", "meta.env_id does not match the networks"],
        );
        assert!(!dir.path().join(format!("e-{algo}/results.json")).exists());
    }
}
