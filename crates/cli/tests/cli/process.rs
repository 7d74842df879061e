//! What every command does: a closed pipe, arguments checked before the work.

use super::*;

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
    std::fs::write(p("bad.toml"), "[train]\nsteps = \"x\"\n").unwrap();
    let a = train(&["--config", &p("bad.toml")]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["bad.toml", "line 2, column 9", "expected usize"],
    );
    // A file of the flat layout of before names the key it holds.
    std::fs::write(p("old.toml"), "train_steps = \"x\"\n").unwrap();
    let a = train(&["--config", &p("old.toml")]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &[
            "old.toml",
            "train_steps (now train.steps)",
            "expected usize",
        ],
    );
    std::fs::write(p("bad-experiment.toml"), "name = \n").unwrap();
    fails(
        &["experiment", "list", &p("bad-experiment.toml")],
        &["bad-experiment.toml", "line 1, column 8"],
    );
    let a = train(&["--set", "train_steps=0"]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["train.steps is 0"],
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
