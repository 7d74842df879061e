//! The command line on real files: exit codes, one-line errors naming the file, outputs
//! that other tools (Python + numpy) read back.
//!
//! Shared helpers are here; the tests are in one module per subcommand.

mod bench;
mod dataset;
mod docs;
mod experiment;
mod metrics;
mod process;
mod train_eval;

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

/// PGMORL's policy file for `id` from `$DIFFMORL_PGMORL` (the tests that need it are
/// ignored unless run with `--ignored`, as scripts/test.sh does where it is set).
#[cfg(feature = "mujoco")]
fn pgmorl_policy(id: &str) -> PathBuf {
    diffmorl_collect::pgmorl::policy_file_from_env(id)
        .unwrap_or_else(|| panic!("no {id}.safetensors in $DIFFMORL_PGMORL"))
}

/// Every line of a JSON-lines file, parsed.
fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "{}: {text}", path.display());
    text.lines().map(json).collect()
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

fn ok_log(args: &[&str]) -> String {
    let o = run(args);
    let log = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{args:?} failed: {log}");
    log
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
    // Every method's metadata holds the data's description under `data`.
    let data = &mut meta["data"];
    assert!(data.get("env_id").is_some(), "{meta}");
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
