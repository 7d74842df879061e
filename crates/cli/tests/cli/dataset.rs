//! `diffmorl dataset` (collect, stats, convert, incomplete, generate, replay) and reading datasets.

use super::*;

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

#[cfg(feature = "mujoco")]
#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn generate_writes_d4morl_pickles_python_reads_and_replay_prints_the_table() {
    let policies = pgmorl_policy("MO-Swimmer-v2");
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
