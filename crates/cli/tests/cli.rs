//! The command line on real files: exit codes, one-line errors naming the file, outputs
//! that other tools (Python + numpy) read back.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_diffmorl"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run diffmorl")
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(
        o.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// Fails, with a single error line that contains every `needles`.
fn fails(args: &[&str], needles: &[&str]) {
    let o = run(args);
    assert!(!o.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one error line expected, got: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for n in needles {
        assert!(lines[0].contains(n), "'{n}' not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

fn python() -> PathBuf {
    if let Ok(p) = std::env::var("DIFFMORL_PYTHON") {
        return PathBuf::from(p);
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    assert!(
        p.exists(),
        "no Python with numpy: run scripts/setup.sh (or set DIFFMORL_PYTHON)"
    );
    p
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("{e}: {s}"))
}

#[test]
fn metrics_on_csv_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("front.csv");
    std::fs::write(&csv, "run,energy\n1,3\n2,2\n3,1\n1,1\n").unwrap();
    let v = json(&ok(&["metrics", csv.to_str().unwrap(), "--json"]));
    assert_eq!(v["hv"], 6.0);
    assert_eq!(v["n_points"], 4);
    assert_eq!(v["n_nondominated"], 3);
    // SP on (1,3),(2,2),(3,1): per objective gaps 1,1 → (1+1+1+1)/2 = 2.
    assert_eq!(v["sp"], 2.0);
    let js = dir.path().join("front.json");
    std::fs::write(&js, "[[1,3],[2,2],[3,1]]").unwrap();
    let v = json(&ok(&[
        "metrics",
        js.to_str().unwrap(),
        "--json",
        "--ref",
        "1,1",
    ]));
    // Above (1,1) only the box [1,2]×[1,2] has area.
    assert_eq!(v["hv"], 1.0);
    assert_eq!(v["hv_reference"], serde_json::json!([1.0, 1.0]));
    // EUM over the default grid (501 weights); no IGD without a reference front.
    assert_eq!(v["eum_weights"], 501);
    assert_eq!(v["cardinality"], 3);
    assert!(v["igd"].is_null() && v["igd_reference"].is_null(), "{v}");
    // 3 weights (0,1), (½,½), (1,0): best utilities 3, 2, 3. IGD against (0,4), (4,0):
    // both are √2 from (1,3) and (3,1).
    let front = dir.path().join("ref.json");
    std::fs::write(&front, "[[0,4],[4,0]]").unwrap();
    let v = json(&ok(&[
        "metrics",
        csv.to_str().unwrap(),
        "--json",
        "--weights",
        "3",
        "--igd-front",
        front.to_str().unwrap(),
    ]));
    assert_eq!(v["hv_reference"], serde_json::json!([0.0, 0.0]));
    assert_eq!(v["eum_weights"], 3);
    assert!(
        (v["eum"].as_f64().unwrap() - 8.0 / 3.0).abs() < 1e-12,
        "{v}"
    );
    assert!(
        (v["igd"].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-12,
        "{v}"
    );
    assert_eq!(v["igd_reference"], front.to_str().unwrap());
    fails(
        &["metrics", csv.to_str().unwrap(), "--weights", "1"],
        &["--weights"],
    );
    std::fs::write(&front, "[[0,4,1]]").unwrap();
    fails(
        &[
            "metrics",
            csv.to_str().unwrap(),
            "--igd-front",
            front.to_str().unwrap(),
        ],
        &["--igd-front", "3 values"],
    );
    let text = ok(&["metrics", js.to_str().unwrap()]);
    assert!(
        text.contains("hypervolume")
            && text.contains("non-dominated:  3")
            && text.contains("(reference point [0, 0])")
            && text.contains("EUM:")
            && text.contains("IGD:            n/a"),
    );
}

#[test]
fn metrics_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "1,2\n3\n").unwrap();
    fails(&["metrics", bad.to_str().unwrap()], &["bad.csv", "point 1"]);
    fails(&["metrics", "/nonexistent/x.csv"], &["/nonexistent/x.csv"]);
    let good = dir.path().join("good.csv");
    std::fs::write(&good, "1,2\n").unwrap();
    fails(
        &["metrics", good.to_str().unwrap(), "--ref", "0,0,0"],
        &["--ref", "3 values"],
    );
}

#[test]
fn collect_stats_convert_incomplete_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    ok(&[
        "dataset",
        "collect",
        "--env",
        "MO-LQR-2obj",
        "--trajectories",
        "200",
        "--seed",
        "3",
        "--out",
        &p("lqr.safetensors"),
    ]);
    let s = json(&ok(&["dataset", "stats", &p("lqr.safetensors"), "--json"]));
    for key in [
        "n_trajectories",
        "n_steps",
        "obs_dim",
        "act_dim",
        "n_objectives",
        "r_max",
        "pref_min",
        "pref_max",
        "hv",
        "sp",
    ] {
        assert!(s.get(key).is_some(), "missing {key}: {s}");
    }
    assert_eq!(s["n_trajectories"], 200);
    assert_eq!(s["n_steps"], 200 * 50);
    assert!(
        s["hv"].as_f64().unwrap() > 0.0,
        "LQR stats use the task's reference point"
    );
    // Same seed, same data.
    ok(&[
        "dataset",
        "collect",
        "--env",
        "MO-LQR-2obj",
        "--trajectories",
        "200",
        "--seed",
        "3",
        "--out",
        &p("again.safetensors"),
    ]);
    assert_eq!(
        std::fs::read(p("lqr.safetensors")).unwrap(),
        std::fs::read(p("again.safetensors")).unwrap()
    );
    // Never overwrite silently.
    fails(
        &[
            "dataset",
            "collect",
            "--env",
            "MO-LQR-2obj",
            "--out",
            &p("lqr.safetensors"),
        ],
        &["already exists"],
    );
    // Native → pickle → native keeps every number the pickle can hold (f32 obs widened to f64).
    ok(&["dataset", "convert", &p("lqr.safetensors"), &p("lqr.pkl")]);
    ok(&["dataset", "convert", &p("lqr.pkl"), &p("back.safetensors")]);
    let a = json(&ok(&[
        "dataset",
        "stats",
        &p("lqr.safetensors"),
        "--json",
        "--ref",
        "-350,-350",
    ]));
    let b = json(&ok(&[
        "dataset",
        "stats",
        &p("back.safetensors"),
        "--json",
        "--ref",
        "-350,-350",
    ]));
    for key in [
        "n_trajectories",
        "n_steps",
        "r_max",
        "pref_min",
        "pref_max",
        "hv",
        "sp",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
    // Incomplete: ω0 ∈ [0.4, 0.6] removed.
    ok(&[
        "dataset",
        "make-incomplete",
        &p("lqr.safetensors"),
        &p("inc.safetensors"),
        "--center",
        "0.5,0.5",
        "--radius",
        "0.1",
    ]);
    let d = diffmorl_data::load(Path::new(&p("inc.safetensors"))).unwrap();
    assert!(d.iter().all(|t| !(0.4..=0.6).contains(&t.preference[0])));
    assert!(d.len() < 200 && d.len() > 100);
    assert_eq!(d.meta().lacking.balls.len(), 1);
    fails(
        &[
            "dataset",
            "make-incomplete",
            &p("lqr.safetensors"),
            &p("x.safetensors"),
            "--center",
            "0.5,0.6",
            "--radius",
            "0.1",
        ],
        &["centre 0", "sums to"],
    );
    assert!(!Path::new(&p("x.safetensors")).exists());
    fails(
        &[
            "dataset",
            "collect",
            "--env",
            "MO-Nope",
            "--out",
            &p("n.safetensors"),
        ],
        &["MO-Nope", "MO-LQR-2obj"],
    );
}

#[test]
fn grid_case_study_data_keeps_only_requested_goals() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grid.safetensors");
    ok(&[
        "dataset",
        "collect",
        "--env",
        "MO-Grid",
        "--trajectories",
        "100",
        "--goals",
        "2,4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let d = diffmorl_data::load(&out).unwrap();
    assert_eq!(d.len(), 100);
    for t in d.iter() {
        let g = t.vector_return();
        // g2 = (1 right, 3 ups), g4 = (3, 1); the preference is the normalised return.
        assert!(g == vec![1.0, 3.0] || g == vec![3.0, 1.0], "{g:?}");
        assert_eq!(t.preference[0], g[0] / 4.0);
    }
}

#[test]
fn python_reads_our_pickles_and_we_read_pythons() {
    let dir = tempfile::tempdir().unwrap();
    let py_pkl = dir.path().join("MO-Toy_50000_expert_uniform.pkl");
    // A D4MORL-layout pickle written by real numpy: 3 trajectories, known returns.
    let script = r#"
import pickle, sys, numpy as np
trajs = []
for i, T in enumerate([5, 3, 4]):
    w = np.array([i / 2, 1 - i / 2])
    trajs.append({
        'observations': np.arange(T * 3, dtype=np.float64).reshape(T, 3) + i,
        'next_observations': np.arange(T * 3, dtype=np.float64).reshape(T, 3) + i + 1,
        'actions': np.full((T, 2), 0.25 * i),
        'preference': np.tile(w, (T, 1)),
        'terminals': np.array([False] * (T - 1) + [True]),
        'raw_rewards': np.tile(np.array([1.0 + i, 2.0 - i]), (T, 1)),
    })
with open(sys.argv[1], 'wb') as f:
    pickle.dump(trajs, f, protocol=4)
"#;
    let st = Command::new(python())
        .arg("-c")
        .arg(script)
        .arg(&py_pkl)
        .status()
        .unwrap();
    assert!(st.success());
    let s = json(&ok(&[
        "dataset",
        "stats",
        py_pkl.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(s["n_trajectories"], 3);
    assert_eq!(s["n_steps"], 12);
    // Returns: (5, 10), (6, 3), (12, 0) → R_max = (12, 10).
    assert_eq!(s["r_max"], serde_json::json!([12.0, 10.0]));
    assert_eq!(
        (s["obs_dim"].as_u64(), s["act_dim"].as_u64()),
        (Some(3), Some(2))
    );
    // And back to Python through our writer.
    let ours = dir.path().join("ours.pkl");
    ok(&[
        "dataset",
        "convert",
        py_pkl.to_str().unwrap(),
        ours.to_str().unwrap(),
    ]);
    let check = r#"
import pickle, sys, numpy as np
a = pickle.load(open(sys.argv[1], 'rb')); b = pickle.load(open(sys.argv[2], 'rb'))
assert len(a) == len(b) == 3
for x, y in zip(a, b):
    for k in ['observations', 'next_observations', 'actions', 'preference', 'terminals', 'raw_rewards']:
        assert x[k].shape == y[k].shape, (k, x[k].shape, y[k].shape)
        assert x[k].dtype == y[k].dtype, (k, x[k].dtype, y[k].dtype)
        assert np.array_equal(x[k], y[k]), k
print('ok')
"#;
    let o = Command::new(python())
        .arg("-W")
        .arg("error")
        .arg("-c")
        .arg(check)
        .arg(&py_pkl)
        .arg(&ours)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A truncated pickle: clear error, no output file.
    let bytes = std::fs::read(&py_pkl).unwrap();
    let cut = dir.path().join("cut.pkl");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("never.safetensors");
    fails(
        &[
            "dataset",
            "convert",
            cut.to_str().unwrap(),
            out.to_str().unwrap(),
        ],
        &["cut.pkl"],
    );
    assert!(!out.exists());
    // NaN in a reward: names the trajectory and field.
    let nan = dir.path().join("nan.pkl");
    let script_nan = r#"
import pickle, sys, numpy as np
r = np.ones((4, 2)); r[2, 1] = np.nan
t = {'observations': np.zeros((4, 3)), 'next_observations': np.zeros((4, 3)), 'actions': np.zeros((4, 2)),
     'preference': np.tile([0.5, 0.5], (4, 1)), 'terminals': np.array([0, 0, 0, 1], dtype=bool), 'raw_rewards': r}
pickle.dump([t, t], open(sys.argv[1], 'wb'), protocol=5)
"#;
    assert!(Command::new(python())
        .arg("-c")
        .arg(script_nan)
        .arg(&nan)
        .status()
        .unwrap()
        .success());
    fails(
        &["dataset", "stats", nan.to_str().unwrap()],
        &["nan.pkl", "trajectory 0", "raw_rewards", "step 2, column 1"],
    );
}

fn shared_pgmorl(id: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("DIFFMORL_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let f = dir.join(format!("pgmorl/{id}.safetensors"));
    if f.is_file() {
        Some(f)
    } else {
        eprintln!("SKIPPED: no {} (set DIFFMORL_SHARED)", f.display());
        None
    }
}

#[cfg(feature = "mujoco")]
#[test]
fn generate_writes_d4morl_pickles_python_reads_and_replay_prints_the_table() {
    let Some(policies) = shared_pgmorl("MO-Swimmer-v2") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let pkl = dir.path().join("MO-Swimmer-v2_3_amateur_wide.pkl");
    let p = policies.to_str().unwrap();
    let args = [
        "dataset",
        "generate",
        "--env",
        "MO-Swimmer-v2",
        "--policies",
        p,
        "--quality",
        "amateur",
        "--preferences",
        "wide",
        "--trajectories",
        "3",
        "--seed",
        "4",
        "--out",
        pkl.to_str().unwrap(),
    ];
    ok(&args);
    // Never overwritten silently.
    fails(&args, &["already exists"]);
    let script = "import pickle, sys, numpy as np\n\
        d = pickle.load(open(sys.argv[1], 'rb'))\n\
        assert isinstance(d, list) and len(d) == 3\n\
        for t in d:\n\
        \x20   T = len(t['actions'])\n\
        \x20   assert T == 500 and t['observations'].shape == (T, 8) and t['next_observations'].shape == (T, 8)\n\
        \x20   assert t['actions'].shape == (T, 2) and t['raw_rewards'].shape == (T, 2)\n\
        \x20   assert t['preference'].shape == (T, 2) and abs(t['preference'][0].sum() - 1) < 1e-9\n\
        \x20   assert t['terminals'].dtype == bool and t['terminals'][-1] and not t['terminals'][:-1].any()\n\
        \x20   assert np.abs(t['actions']).max() <= 1.0\n\
        print('ok')";
    let out = Command::new(python())
        .args(["-B", "-W", "error", "-c", script, pkl.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats = json(&ok(&["dataset", "stats", pkl.to_str().unwrap(), "--json"]));
    assert_eq!(stats["n_trajectories"], 3);
    assert_eq!(stats["n_steps"], 1500);

    let table = ok(&[
        "dataset",
        "replay",
        "--env",
        "MO-Swimmer-v2",
        "--policies",
        p,
        "--only",
        "0,173",
    ]);
    assert!(
        table.contains("| policy | recorded | replayed | ratio | length |"),
        "{table}"
    );
    assert!(
        table.contains("| 173 |") && table.contains("2 policies replayed"),
        "{table}"
    );
    let v = json(&ok(&[
        "dataset",
        "replay",
        "--env",
        "MO-Swimmer-v2",
        "--policies",
        p,
        "--only",
        "5",
        "--json",
        "--reset-noise",
        "0",
    ]));
    let row = &v["rows"][0];
    assert_eq!(row["policy"], 5);
    let ratio = row["ratio"][0].as_f64().unwrap();
    assert!((ratio - 1.0).abs() < 0.1, "{v}");

    // Errors name what is wrong.
    fails(
        &[
            "dataset",
            "replay",
            "--env",
            "MO-Hopper-v2",
            "--policies",
            p,
        ],
        &["MO-Swimmer-v2", "MO-Hopper-v2"],
    );
    fails(
        &[
            "dataset",
            "replay",
            "--env",
            "MO-Swimmer-v2",
            "--policies",
            p,
            "--only",
            "174",
        ],
        &["policy 174", "174 policies"],
    );
    let missing = dir.path().join("none.safetensors");
    fails(
        &[
            "dataset",
            "replay",
            "--env",
            "MO-Swimmer-v2",
            "--policies",
            missing.to_str().unwrap(),
        ],
        &["none.safetensors"],
    );
    fails(
        &[
            "dataset",
            "generate",
            "--env",
            "MO-Swimmer-v2",
            "--policies",
            p,
            "--quality",
            "novice",
            "--out",
            dir.path().join("x.pkl").to_str().unwrap(),
        ],
        &["novice", "expert or amateur"],
    );
}

#[test]
fn generate_without_policy_file_says_where_to_get_one() {
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .env_remove("DIFFMORL_PGMORL")
        .args([
            "dataset",
            "generate",
            "--env",
            "MO-Hopper-v2",
            "--out",
            dir.path().join("h.safetensors").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    if cfg!(feature = "mujoco") {
        assert!(
            err.contains("--policies") && err.contains("DIFFMORL_PGMORL") && err.contains("PEDA"),
            "{err}"
        );
    } else {
        assert!(err.contains("unknown environment"), "{err}");
    }
}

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

/// Every line of a JSON-lines file, parsed.
fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "{}: {text}", path.display());
    text.lines().map(json).collect()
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

const TINY_EXPERIMENT: &str = r#"
name = "tiny"
seeds = [1, 2]

[eval]
prefs = 5
seeds = 1

[[dataset]]
name = "lqr"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 40, seed = 3, noise = 0.1 }
incomplete = { centres = [[0.5, 0.5]], radii = [0.1] }

[[algorithm]]
algo = "bc"
overrides = ["train_steps=40", "hidden=[16]"]

[[algorithm]]
algo = "morvs"
overrides = ["train_steps=40", "hidden=[16]"]
"#;

#[test]
fn experiment_runs_every_cell_once_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    std::fs::write(dir.path().join("tiny.toml"), TINY_EXPERIMENT).unwrap();
    let out = p("out");
    let err = run(&[
        "experiment",
        "run",
        &p("tiny.toml"),
        "--out",
        &out,
        "--jobs",
        "2",
    ]);
    assert!(
        err.status.success(),
        "{}",
        String::from_utf8_lossy(&err.stderr)
    );
    let log = String::from_utf8_lossy(&err.stderr).to_string();
    assert!(
        log.contains("4 cells done now, 0 already finished"),
        "{log}"
    );
    let cell = dir.path().join("out/cells/lqr/bc-p/seed-2");
    assert!(cell.join("cell.json").exists() && cell.join("eval/results.json").exists());
    // The incomplete variant trains, the complete data is the RM reference.
    let r = json(&std::fs::read_to_string(cell.join("eval/results.json")).unwrap());
    assert!(r["rm_interpolation"].is_object(), "{r}");
    assert!(r["setup"]["agent"] == "BC(P)", "{}", r["setup"]["agent"]);
    // Finished cells are never redone; a cell without cell.json is (and only it).
    std::fs::remove_file(dir.path().join("out/cells/lqr/morvs-p/seed-1/cell.json")).unwrap();
    let again = run(&["experiment", "run", &p("tiny.toml"), "--out", &out]);
    let log = String::from_utf8_lossy(&again.stderr).to_string();
    assert!(
        log.contains("1 cells done now, 3 already finished"),
        "{log}"
    );
    assert!(log.contains("resuming"), "its checkpoint is reused: {log}");
    let list = ok(&["experiment", "list", &p("tiny.toml"), "--out", &out]);
    assert_eq!(list.matches("finished").count(), 4, "{list}");
    // A changed dataset specification is refused rather than mixed with old cells.
    std::fs::write(
        dir.path().join("changed.toml"),
        TINY_EXPERIMENT.replace("seed = 3", "seed = 4"),
    )
    .unwrap();
    std::fs::remove_file(dir.path().join("out/cells/lqr/bc-p/seed-1/cell.json")).unwrap();
    // (The runner logs a header line first; the error is the last line.)
    let last_error = |args: &[&str], needle: &str| {
        let o = run(args);
        assert!(!o.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let last = err.lines().last().unwrap_or_default();
        assert!(
            last.starts_with("error: ") && last.contains(needle),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    };
    last_error(
        &["experiment", "run", &p("changed.toml"), "--out", &out],
        "records a different specification of dataset 'lqr'",
    );
    last_error(
        &[
            "experiment",
            "run",
            &p("tiny.toml"),
            "--out",
            &out,
            "--cell",
            "9",
        ],
        "cell 9 does not exist",
    );
    // A finished cell whose algorithm settings have changed since is refused, not reused.
    std::fs::write(
        dir.path().join("edited.toml"),
        TINY_EXPERIMENT.replace(
            "algo = \"morvs\"\noverrides = [\"train_steps=40\"",
            "algo = \"morvs\"\noverrides = [\"train_steps=41\"",
        ),
    )
    .unwrap();
    let list = ok(&["experiment", "list", &p("edited.toml"), "--out", &out]);
    assert_eq!(list.matches("changed").count(), 2, "{list}");
    assert!(
        list.contains("train_steps: 40 in the run, 41 now"),
        "{list}"
    );
    let edited = run(&[
        "experiment",
        "run",
        &p("edited.toml"),
        "--out",
        &out,
        "--cell",
        "2",
    ]);
    let log = String::from_utf8_lossy(&edited.stderr).to_string();
    assert!(!edited.status.success(), "{log}");
    assert!(
        log.contains("finished with another configuration (train_steps: 40 in the run, 41 now)"),
        "{log}"
    );
    assert!(dir
        .path()
        .join("out/cells/lqr/morvs-p/seed-1/cell.json")
        .exists());
    // experiment.json follows the configuration of the latest run and keeps the earlier one;
    // the refused dataset change above was not recorded.
    let read = |n: &str| std::fs::read_to_string(dir.path().join("out").join(n)).unwrap();
    assert!(read("experiment.json").contains("train_steps=41"));
    let first = read("experiment.previous-1.json");
    assert!(
        first.contains("train_steps=40") && first.contains("\"seed\": 3"),
        "{first}"
    );
    assert!(!dir.path().join("out/experiment.previous-2.json").exists());
    // Report: the paper's layout, CSV, figures; no silent overwrite.
    ok(&[
        "experiment",
        "run",
        &p("tiny.toml"),
        "--out",
        &out,
        "--cell",
        "0",
    ]);
    assert!(read("experiment.previous-2.json").contains("train_steps=41"));
    assert!(read("experiment.json").contains("train_steps=40"));
    let md = ok(&["report", &out, "--out", &p("report")]);
    assert!(
        md.contains("Best Count") && md.contains("MORvS(P)") && md.contains("BC(P)"),
        "{md}"
    );
    assert!(md.contains("RM (lacking region)"), "{md}");
    let csv = std::fs::read_to_string(dir.path().join("report/tables.csv")).unwrap();
    assert!(csv.starts_with("env,dataset,algorithm,metric,mean,se,seeds,best,reference\n"));
    assert!(csv.contains("MO-LQR-2obj,lqr,BC(P),HV,"), "{csv}");
    // The HV rows name their reference point; EUM, cardinality and IGD have tables too.
    let hv_row = csv.lines().find(|l| l.contains(",HV,")).unwrap();
    assert!(hv_row.ends_with("]\""), "{hv_row}");
    for m in [
        "EUM",
        "cardinality",
        "IGD",
        "utility at the worst 10 % of preferences (p10 of U)",
        "mean utility U",
    ] {
        assert!(csv.contains(&format!(",BC(P),{m},")), "{m}: {csv}");
        assert!(md.contains(&format!("### {m} (")), "{m}: {md}");
    }
    // U against ω0, every method on one figure per dataset.
    assert!(dir
        .path()
        .join("report/figures/lqr__utility-by-w0.png")
        .exists());
    assert!(md.contains("(figures/lqr__utility-by-w0.png)"), "{md}");
    assert!(md.contains("| HV reference |"), "{md}");
    let cell = json(&read("cells/lqr/morvs-p/seed-1/cell.json"));
    let results = json(&read("cells/lqr/morvs-p/seed-1/eval/results.json"));
    assert_eq!(cell["hv_reference"], results["setup"]["hv_reference"]);
    assert_eq!(
        json_lines(
            &dir.path()
                .join("out/cells/lqr/morvs-p/seed-1/eval/metrics.jsonl")
        )[0]["eval/hypervolume"],
        cell["hv"]
    );
    assert!(md.contains("| exact front |"), "{md}");
    assert!(dir.path().join("report/figures/lqr__bc-p.png").exists());
    assert!(dir.path().join("report/figures/lqr__morvs-p.svg").exists());
    // Every method's front on one figure per dataset, linked from the report.
    assert!(dir
        .path()
        .join("report/figures/lqr__all-methods.png")
        .exists());
    assert!(dir
        .path()
        .join("report/figures/lqr__all-methods.svg")
        .exists());
    assert!(md.contains("(figures/lqr__all-methods.png)"), "{md}");
    let all =
        std::fs::read_to_string(dir.path().join("report/figures/lqr__all-methods.svg")).unwrap();
    assert!(
        all.contains("BC(P)") && all.contains("MORvS(P)"),
        "both methods in the legend"
    );
    fails(
        &["report", &out, "--out", &p("report")],
        &["already exists"],
    );
    ok(&["report", &out, "--out", &p("report"), "--force"]);
    // Slurm: one array task per cell, the same command per cell.
    ok(&[
        "experiment",
        "slurm",
        &p("tiny.toml"),
        "--out",
        &out,
        "--sbatch",
        "--time=01:00:00",
    ]);
    let script = std::fs::read_to_string(dir.path().join("out/slurm.sh")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3"), "{script}");
    // The log folder of `--output` exists before any task starts (Slurm opens it first;
    // scripts/slurm-check.sh runs the array on a real scheduler).
    assert!(script.contains(&format!("#SBATCH --output={out}/slurm/%A_%a.log")));
    assert!(dir.path().join("out/slurm").is_dir());
    assert!(script.contains("#SBATCH --time=01:00:00"), "{script}");
    assert!(
        script.contains("experiment run") && script.contains("--cell \"$SLURM_ARRAY_TASK_ID\"")
    );
    // Config errors name the problem before anything runs.
    std::fs::write(
        dir.path().join("bad.toml"),
        TINY_EXPERIMENT.replace("hidden=[16]", "hiden=[16]"),
    )
    .unwrap();
    fails(
        &["experiment", "list", &p("bad.toml")],
        &["bad.toml", "hiden"],
    );
}

const TINY_DIFFMORL_EXPERIMENT: &str = r#"
name = "tiny-diffmorl"
seeds = [1]

[eval]
prefs = 3
seeds = 1

[[dataset]]
name = "lqr"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 20, seed = 3, noise = 0.1 }

[[algorithm]]
algo = "diffmorl"
overrides = ["train_steps=20", "dim=8", "dim_mults=[1,2]", "horizon=8", "batch_size=16"]
"#;

#[test]
fn a_cell_whose_sampler_settings_changed_is_evaluated_again_without_training() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let out = p("out");
    let write = |name: &str, text: String| std::fs::write(dir.path().join(name), text).unwrap();
    write("a.toml", TINY_DIFFMORL_EXPERIMENT.to_string());
    ok(&["experiment", "run", &p("a.toml"), "--out", &out]);
    let cell = dir.path().join("out/cells/lqr/diffmorl/seed-1");
    let read = |f: &str| std::fs::read(cell.join(f)).unwrap();
    let (checkpoint, log) = (
        read("run/checkpoint.safetensors"),
        read("run/train_log.csv"),
    );
    let temperature = |f: &str| {
        json(&String::from_utf8(read(f)).unwrap())["setup"]["settings"]["sampling"]["temperature"]
            .as_f64()
            .unwrap()
    };
    let first = temperature("eval/results.json");

    // Another temperature in the configuration: the training is the same, so the cell is
    // evaluated again from its checkpoint and the earlier evaluation is kept.
    let other = if first == 0.0 { "0.25" } else { "0.0" };
    write(
        "b.toml",
        TINY_DIFFMORL_EXPERIMENT.replace(
            "\"batch_size=16\"",
            &format!("\"batch_size=16\", \"temperature={other}\""),
        ),
    );
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(
        list.contains("re-evaluate") && list.contains("temperature: "),
        "{list}"
    );
    let again = run(&["experiment", "run", &p("b.toml"), "--out", &out]);
    let stderr = String::from_utf8_lossy(&again.stderr).to_string();
    assert!(again.status.success(), "{stderr}");
    assert!(
        stderr.contains("evaluating again") && !stderr.contains("training"),
        "{stderr}"
    );
    assert_eq!(
        read("run/checkpoint.safetensors"),
        checkpoint,
        "no training"
    );
    assert_eq!(read("run/train_log.csv"), log);
    assert_eq!(
        temperature("eval/results.json"),
        other.parse::<f64>().unwrap()
    );
    assert_eq!(temperature("eval.previous-1/results.json"), first);
    assert!(cell.join("cell.previous-1.json").exists());
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(list.contains("finished"), "{list}");
    // The experiment file's own sampling settings count the same way.
    write(
        "c.toml",
        format!(
            "{}sampling = {{ guidance = 2.5 }}\n",
            std::fs::read_to_string(dir.path().join("b.toml")).unwrap()
        ),
    );
    let list = ok(&["experiment", "list", &p("c.toml"), "--out", &out]);
    assert!(
        list.contains("re-evaluate") && list.contains("guidance: "),
        "{list}"
    );
    // Without its checkpoint a cell cannot be evaluated again: refused, results kept.
    std::fs::remove_file(cell.join("run/checkpoint.safetensors")).unwrap();
    let refused = run(&["experiment", "run", &p("c.toml"), "--out", &out]);
    let stderr = String::from_utf8_lossy(&refused.stderr).to_string();
    assert!(!refused.status.success(), "{stderr}");
    assert!(stderr.contains("checkpoint is not there"), "{stderr}");
    assert!(cell.join("cell.json").exists());
    // A training setting is still a change, not a re-evaluation.
    write(
        "d.toml",
        std::fs::read_to_string(dir.path().join("b.toml"))
            .unwrap()
            .replace("train_steps=20", "train_steps=21"),
    );
    let list = ok(&["experiment", "list", &p("d.toml"), "--out", &out]);
    assert!(
        list.contains("changed") && !list.contains("re-evaluate"),
        "{list}"
    );
}

/// Tiny settings per algorithm, so that every method goes through `train` and `eval`
/// in seconds.
fn tiny_overrides(algo: &str) -> Vec<&'static str> {
    match algo {
        "diffmorl" => vec![
            "train_steps=20",
            "dim=8",
            "dim_mults=[1,2]",
            "horizon=8",
            "batch_size=16",
        ],
        "bc" | "morvs" => vec!["train_steps=20", "hidden=[16]"],
        "modt" => vec![
            "train_steps=20",
            "embed_dim=16",
            "n_layer=1",
            "context_len=5",
            "eval_context=5",
            "batch_size=8",
            "warmup_steps=5",
        ],
        "cql" => vec!["train_steps=20", "hidden=[16]", "batch_size=16"],
        "moduli" => vec![
            "train_steps=20",
            "emb_dim=16",
            "d_model=16",
            "n_heads=2",
            "depth=1",
            "cond_hidden=16",
            "invdyn_hidden=16",
            "horizon=4",
            "batch_size=16",
            "slider.steps=5",
            "slider.d_model=16",
            "slider.n_heads=2",
        ],
        other => panic!("no tiny settings for {other}"),
    }
}

const ALGOS: [&str; 6] = ["diffmorl", "bc", "morvs", "modt", "cql", "moduli"];

/// `dataset collect` of `trajectories` from `env`'s built-in behaviour policy.
fn collect_data(env: &str, trajectories: usize, seed: u64, out: &Path) {
    ok(&[
        "dataset",
        "collect",
        "--env",
        env,
        "--trajectories",
        &trajectories.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        out.to_str().unwrap(),
    ]);
}

/// `train --algo algo` on `data` with the tiny settings of [`tiny_overrides`].
fn train_tiny(env: &str, data: &str, algo: &str, run_dir: &str) {
    let mut args = vec![
        "train",
        "--env",
        env,
        "--dataset",
        data,
        "--algo",
        algo,
        "--out",
        run_dir,
    ];
    for o in tiny_overrides(algo) {
        args.push("--set");
        args.push(o);
    }
    ok(&args);
}

/// Trains and evaluates every algorithm on `data` through the CLI; returns the HV of each.
fn every_algorithm(env: &str, data: &str, dir: &Path, prefs: &str) {
    for algo in ALGOS {
        let run_dir = dir.join(format!("run-{algo}"));
        let run_dir = run_dir.to_str().unwrap();
        train_tiny(env, data, algo, run_dir);
        let log = std::fs::read_to_string(Path::new(run_dir).join("train_log.csv")).unwrap();
        assert!(log.lines().count() >= 2, "{algo}: {log}");
        let res = dir.join(format!("eval-{algo}"));
        ok(&[
            "eval",
            "--run",
            run_dir,
            "--prefs",
            prefs,
            "--seeds",
            "1",
            "--out",
            res.to_str().unwrap(),
        ]);
        let r = json(&std::fs::read_to_string(res.join("results.json")).unwrap());
        assert_eq!(r["setup"]["agent"], algo, "{algo}");
        assert_eq!(r["setup"]["env_id"], env, "{algo}");
        assert!(r["hv"]["mean"].as_f64().unwrap().is_finite(), "{algo}: {r}");
        assert!(res.join("pareto.svg").exists(), "{algo}");
    }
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
fn every_algorithm_trains_and_evaluates_on_a_generated_mujoco_dataset() {
    let Some(policies) = shared_pgmorl("MO-HalfCheetah-v2") else {
        return;
    };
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

/// Datasets that differ only in their lacking region (Fig. 4's radii) share one generated or
/// collected set: the second is cut from the first's data, which is what collecting again
/// would give.
#[test]
fn experiment_prepare_reuses_the_data_of_a_dataset_with_the_same_source() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let second = r#"
[[dataset]]
name = "lqr-wide-gap"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 40, seed = 3, noise = 0.1 }
incomplete = { centres = [[0.5, 0.5]], radii = [0.2] }
"#;
    let (head, algorithms) =
        TINY_EXPERIMENT.split_at(TINY_EXPERIMENT.find("[[algorithm]]").unwrap());
    std::fs::write(p("two.toml"), format!("{head}{second}\n{algorithms}")).unwrap();
    let o = run(&["experiment", "prepare", &p("two.toml"), "--out", &p("both")]);
    let log = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{log}");
    assert_eq!(
        log.matches("collecting 40 trajectories").count(),
        1,
        "{log}"
    );
    assert!(
        log.contains("dataset lqr-wide-gap: the same source as dataset lqr, so its data is reused"),
        "{log}"
    );
    // The same dataset prepared alone, with its own collection.
    let alone = TINY_EXPERIMENT
        .replace("name = \"lqr\"", "name = \"lqr-wide-gap\"")
        .replace("radii = [0.1]", "radii = [0.2]");
    std::fs::write(p("alone.toml"), alone).unwrap();
    let log = ok_log(&[
        "experiment",
        "prepare",
        &p("alone.toml"),
        "--out",
        &p("alone"),
    ]);
    assert!(log.contains("collecting 40 trajectories"), "{log}");
    for f in [
        "lqr-wide-gap.safetensors",
        "lqr-wide-gap-complete.safetensors",
    ] {
        let a = std::fs::read(dir.path().join("both/data").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("alone/data").join(f)).unwrap();
        assert!(a == b, "{f} differs from a fresh preparation");
    }
    // The wider gap keeps fewer trajectories than the narrow one.
    let kept = |f: &str| {
        std::fs::metadata(dir.path().join("both/data").join(f))
            .unwrap()
            .len()
    };
    assert!(kept("lqr-wide-gap.safetensors") < kept("lqr.safetensors"));
}

fn ok_log(args: &[&str]) -> String {
    let o = run(args);
    let log = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{args:?} failed: {log}");
    log
}

#[cfg(feature = "mujoco")]
#[test]
fn shipped_experiment_configs_parse_and_list_their_cells() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments");
    let mut n = 0;
    for size in ["cpu", "paper"] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(size))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        for f in files {
            let out = tempfile::tempdir().unwrap();
            let list = ok(&[
                "experiment",
                "list",
                f.to_str().unwrap(),
                "--out",
                out.path().to_str().unwrap(),
            ]);
            assert!(list.contains("pending"), "{}: {list}", f.display());
            n += 1;
        }
    }
    assert!(n >= 14, "{n} configs");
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

/// `diffmorl envs | head -0`: the reader is gone before the first line is written. The
/// process must end without a panic message (killed by SIGPIPE, as `cat` would be).
#[cfg(unix)]
#[test]
fn output_into_a_closed_pipe_ends_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = bin()
        .arg("envs")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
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

/// A native dataset labelled with a task whose shapes it does not have is refused where it
/// is loaded (train, dataset stats), naming the file, the field and both values, instead of
/// training and failing only at evaluation.
#[test]
fn a_dataset_labelled_with_the_wrong_task_is_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    let three = dir.path().join("three.safetensors");
    collect_data("MO-LQR-3obj", 4, 0, &three);
    let mut d = diffmorl_data::load(&three).unwrap();
    d.meta_mut().env_id = Some("MO-LQR-2obj".into());
    let bad = dir.path().join("bad.safetensors");
    diffmorl_data::native::write(&d, &bad, diffmorl_core::OverwritePolicy::Refuse).unwrap();
    let needles = [
        "bad.safetensors",
        "labelled MO-LQR-2obj",
        "obs_dim is 3, but MO-LQR-2obj has 2",
    ];
    fails(&["dataset", "stats", bad.to_str().unwrap()], &needles);
    d.meta_mut().env_id = Some("MO-Nope".into());
    let nope = dir.path().join("nope.safetensors");
    diffmorl_data::native::write(&d, &nope, diffmorl_core::OverwritePolicy::Refuse).unwrap();
    fails(
        &["dataset", "stats", nope.to_str().unwrap()],
        &["nope.safetensors", "labelled with task 'MO-Nope'"],
    );
    let run_dir = dir.path().join("run");
    fails(
        &[
            "train",
            "--env",
            "MO-LQR-2obj",
            "--dataset",
            bad.to_str().unwrap(),
            "--algo",
            "bc",
            "--out",
            run_dir.to_str().unwrap(),
        ],
        &needles,
    );
    assert!(!run_dir.join("checkpoint.safetensors").exists());
}

/// A finished cell whose dataset recipe changed (the behaviour noise here) is `changed`,
/// not `finished`: `experiment run` refuses before it rewrites `experiment.json`, and the
/// finished results stay as they were.
#[test]
fn a_changed_dataset_recipe_is_refused_not_reported_as_finished() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let out = p("out");
    let write = |name: &str, text: String| std::fs::write(dir.path().join(name), text).unwrap();
    write("a.toml", TINY_DIFFMORL_EXPERIMENT.to_string());
    ok(&["experiment", "run", &p("a.toml"), "--out", &out]);
    let recorded = std::fs::read(dir.path().join("out/experiment.json")).unwrap();
    let cell = dir.path().join("out/cells/lqr/diffmorl/seed-1/cell.json");
    let finished = std::fs::read(&cell).unwrap();
    assert!(
        json(&String::from_utf8(finished.clone()).unwrap())["dataset"]["source"]["noise"] == 0.1
    );
    write(
        "b.toml",
        TINY_DIFFMORL_EXPERIMENT.replace("noise = 0.1", "noise = 0.5"),
    );
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(
        list.contains("changed") && list.contains("source.noise: 0.1 then, 0.5 now"),
        "{list}"
    );
    let refused = run(&["experiment", "run", &p("b.toml"), "--out", &out]);
    let stderr = String::from_utf8_lossy(&refused.stderr).to_string();
    assert!(!refused.status.success(), "{stderr}");
    let error: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("error: "))
        .collect();
    assert_eq!(error.len(), 1, "{stderr}");
    assert!(
        error[0].contains("dataset 'lqr' changed")
            && error[0].contains("source.noise: 0.1 then, 0.5 now"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(dir.path().join("out/experiment.json")).unwrap(),
        recorded
    );
    assert_eq!(std::fs::read(&cell).unwrap(), finished);
    // A cell finished before cells recorded their dataset is judged by the prepared data's
    // record.
    let mut old: serde_json::Value = serde_json::from_slice(&finished).unwrap();
    old.as_object_mut().unwrap().remove("dataset");
    std::fs::write(&cell, serde_json::to_vec_pretty(&old).unwrap()).unwrap();
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(list.contains("source.noise: 0.1 then, 0.5 now"), "{list}");
    let list = ok(&["experiment", "list", &p("a.toml"), "--out", &out]);
    assert!(list.contains("finished"), "{list}");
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

/// A pickle of ten million empty lists (20 MB) is refused within a 600 MB data-segment
/// limit, instead of growing to about 1.5 GB (about 150 bytes of memory per object) and
/// dying there: every object is charged to the same budget as array data.
#[cfg(unix)]
#[test]
fn a_pickle_of_tiny_objects_is_refused_within_a_memory_limit() {
    use diffmorl_data::pickle::{write_pickle, Value};
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("empties.pkl");
    let empties = Value::List(vec![Value::List(Vec::new()); 10_000_000]);
    let mut out = std::io::BufWriter::new(std::fs::File::create(&file).unwrap());
    write_pickle(&mut out, &empties).unwrap();
    drop(out);
    drop(empties);
    let o = Command::new("sh")
        .arg("-c")
        .arg("ulimit -d 600000; exec \"$0\" dataset stats \"$1\"")
        .arg(env!("CARGO_BIN_EXE_diffmorl"))
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("pickle limit exceeded"),
        "{err}"
    );
    assert!(err.contains("memory for objects"), "{err}");
}

/// Bad arguments are refused before any work, with one line: a directory or a FIFO as a
/// dataset, a config file of an unknown format, `demo --steps 0` (no folder left behind),
/// `eval --out` naming a file, `train_steps=0`.
#[cfg(unix)]
#[test]
fn bad_arguments_are_refused_before_work_starts() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let fifo = p("fifo.safetensors");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    fails(
        &["dataset", "stats", &fifo],
        &["fifo.safetensors", "not a regular file"],
    );
    fails(
        &["dataset", "stats", dir.path().to_str().unwrap()],
        &["is a directory", "expected a dataset file"],
    );
    let data = dir.path().join("lqr.safetensors");
    collect_data("MO-LQR-2obj", 4, 0, &data);
    std::fs::write(p("c.yaml"), "train_steps: 5\n").unwrap();
    let train = |extra: &[&str]| {
        let mut args = vec![
            "train".to_string(),
            "--env".into(),
            "MO-LQR-2obj".into(),
            "--dataset".into(),
            data.to_str().unwrap().into(),
            "--out".into(),
            p("run"),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        args
    };
    let a = train(&["--config", &p("c.yaml")]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &[
            "c.yaml",
            ".yaml config files are not read",
            ".toml or .json",
        ],
    );
    std::fs::write(p("bad.toml"), "train_steps = \"x\"\n").unwrap();
    let a = train(&["--config", &p("bad.toml")]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["bad.toml", "line 1, column 15", "expected usize"],
    );
    std::fs::write(p("bad-experiment.toml"), "name = \n").unwrap();
    fails(
        &["experiment", "list", &p("bad-experiment.toml")],
        &["bad-experiment.toml", "line 1, column 8"],
    );
    let a = train(&["--set", "train_steps=0"]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["train_steps is 0"],
    );
    assert!(!dir.path().join("run/checkpoint.safetensors").exists());
    // Refused once the run has started (by the network): its config.json, lock file and
    // directory go again.
    let a = train(&["--set", "horizon=5"]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["horizon 5 must be divisible by 4"],
    );
    assert!(
        !dir.path().join("run").exists(),
        "a refused train left its directory"
    );
    fails(
        &["demo", "--steps", "0", "--out", &p("demo")],
        &["--steps 0", "at least 1 training step"],
    );
    assert!(!dir.path().join("demo").exists(), "no folder left behind");
    std::fs::write(p("file"), "x").unwrap();
    fails(
        &["eval", "--run", &p("no-run"), "--out", &p("file")],
        &["--out", "is a file"],
    );
    fails(
        &[
            "dataset",
            "collect",
            "--env",
            "MO-Grid",
            "--goals",
            "2,9",
            "--trajectories",
            "5",
            "--out",
            &p("grid.safetensors"),
        ],
        &["--goals", "goals 1 to 5", "no goal 9"],
    );
    // A count whose memory cannot exist (once an abort, exit 134).
    std::fs::write(p("points.csv"), "1,2\n2,1\n").unwrap();
    fails(
        &["metrics", &p("points.csv"), "--weights", "1000000000000"],
        &[
            "--weights",
            "a grid of 1000000000000 preferences",
            "GiB available",
        ],
    );
    // Finite doubles that overflow the sampler's float32 (once a panic in the sampler),
    // refused at parse time in one line; so are --jobs 0 and a bad OMP_NUM_THREADS.
    fails(
        &[
            "eval",
            "--run",
            &p("no-run"),
            "--out",
            &p("e"),
            "--guidance",
            "1e300",
        ],
        &["--guidance", "1e300", "[-100, 100]"],
    );
    fails(
        &[
            "eval",
            "--run",
            &p("no-run"),
            "--out",
            &p("e"),
            "--temperature",
            "1e30",
        ],
        &["--temperature", "[0, 10]"],
    );
    fails(
        &[
            "experiment",
            "run",
            &p("x.toml"),
            "--out",
            &p("x"),
            "--jobs",
            "0",
        ],
        &["--jobs", "at least 1"],
    );
    for (set, key) in [
        ("guidance=1e300", "guidance"),
        ("augmentation.lambda0=-3", "augmentation.lambda0"),
        ("augmentation.lambda0=1e9", "augmentation.lambda0"),
    ] {
        let a = train(&["--set", set]);
        fails(&a.iter().map(String::as_str).collect::<Vec<_>>(), &[key]);
        assert!(!dir.path().join("run/checkpoint.safetensors").exists());
    }
    let o = bin()
        .args(["methods"])
        .env("OMP_NUM_THREADS", "abc")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "OMP_NUM_THREADS=abc ran: {err}");
    let last = err.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
    assert!(last.starts_with("error: OMP_NUM_THREADS = 'abc'"), "{err}");
}

/// Two experiment runners on one folder: the second is refused on the cell the first is
/// training (one writer per cell directory), and says who holds it.
#[cfg(unix)]
#[test]
fn a_second_runner_on_a_cell_in_training_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let out = p("out");
    std::fs::write(
        dir.path().join("long.toml"),
        TINY_DIFFMORL_EXPERIMENT.replace("train_steps=20", "train_steps=100000000"),
    )
    .unwrap();
    let mut first = bin()
        .args(["experiment", "run", &p("long.toml"), "--out", &out])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let config = dir
        .path()
        .join("out/cells/lqr/diffmorl/seed-1/run/config.json");
    for _ in 0..1200 {
        if config.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(config.exists(), "the first runner never started training");
    let second = run(&[
        "experiment",
        "run",
        &p("long.toml"),
        "--out",
        &out,
        "--cell",
        "0",
    ]);
    first.kill().unwrap();
    first.wait().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{err}");
    assert!(
        err.contains("in use by another diffmorl process") && err.contains(&first.id().to_string()),
        "{err}"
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

/// Rewrites the checkpoint's recorded `meta.env_id` (as a user editing the file would),
/// keeping the safetensors layout: an 8-byte header length, the JSON header, the data.
// `usize::is_multiple_of` needs Rust 1.87; the workspace declares 1.85.
#[allow(clippy::manual_is_multiple_of)]
fn edit_checkpoint_env_id(path: &Path, env_id: &str) {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let meta = header["__metadata__"]["meta"].as_str().unwrap().to_string();
    let mut meta: serde_json::Value = serde_json::from_str(&meta).unwrap();
    // DiffMORL's metadata holds the data's description at its top, the baselines' under
    // `data`.
    let data = if meta.get("data").is_some() {
        &mut meta["data"]
    } else {
        &mut meta
    };
    assert!(data.get("env_id").is_some(), "{data}");
    data["env_id"] = serde_json::Value::String(env_id.into());
    header["__metadata__"]["meta"] = serde_json::Value::String(meta.to_string());
    let mut text = serde_json::to_vec(&header).unwrap();
    while text.len() % 8 != 0 {
        text.push(b' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    std::fs::write(path, out).unwrap();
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

/// docs/results/paper-comparison.md is what the committed cells and the paper's values give
/// (a page left stale by new cells fails here), and `--check` of a stale page is one error
/// line that says how to regenerate it.
#[test]
fn the_paper_comparison_page_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let args = |out: &str| {
        vec![
            "paper-comparison".to_string(),
            "--values".into(),
            "experiments/paper/values.toml".into(),
            "--cells".into(),
            "docs/results/cells".into(),
            "--out".into(),
            out.to_string(),
            "--check".into(),
        ]
    };
    let o = bin()
        .current_dir(&root)
        .args(args("docs/results/paper-comparison.md"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = tempfile::tempdir().unwrap();
    let stale = dir.path().join("page.md");
    std::fs::write(&stale, "# an older page\n").unwrap();
    let o = bin()
        .current_dir(&root)
        .args(args(stale.to_str().unwrap()))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("is not what the cells") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(&stale).unwrap(),
        "# an older page\n"
    );
}
