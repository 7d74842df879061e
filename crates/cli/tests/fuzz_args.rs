//! Argument fuzzing of the command line: every numeric argument of `eval`, `metrics` and
//! `dataset collect` gets hostile values (0, negatives, huge numbers, NaN, ±inf, text,
//! empty, wrong lengths), each in a process of its own under an 8 GB address-space limit.
//! Each case must end normally or with one error line naming the argument (exit 1 or 2):
//! never a panic (101), an abort (134), a kill or a hang. The draw is seeded;
//! `DIFFMORL_FUZZ_ARG_VALUES` values per argument (default 4) keep it short in CI.

use std::process::Command;

use rand::{Rng, SeedableRng};

/// Hostile scalar values.
const SCALARS: &[&str] = &[
    "0",
    "-1",
    "-1e300",
    "1e300",
    "1e18",
    "18446744073709551616",
    "nan",
    "inf",
    "-inf",
    "x",
    "",
    "1,2",
    "1e-300",
    "1000000000",
];

/// Hostile values of comma-separated vectors (two objectives here).
const VECTORS: &[&str] = &[
    "nan,0",
    "1e300,1e300",
    "-1e300,-1e300",
    "0",
    "0,0,0",
    "x,y",
    "",
    "inf,-inf",
    "1,",
];

/// Hostile values of arguments whose large values only make a job long (10^9 episodes are
/// not an error): the ones that are not large.
const NOT_LARGE: &[&str] = &["0", "-1", "nan", "inf", "x", "", "1,2", "1e-300"];

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_diffmorl")
}

fn ok(args: &[&str]) {
    let o = Command::new(bin()).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Runs `args` under the memory limit and a minute's timeout; `Err` says what was wrong.
fn run_case(args: &[String], option: &str) -> Result<(), String> {
    let o = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 8000000; exec timeout 60 \"$@\"")
        .arg("sh")
        .arg(bin())
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    match o.status.code() {
        Some(0) => Ok(()),
        Some(1) | Some(2) => {
            let last = err.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
            let errors = err.lines().filter(|l| l.starts_with("error")).count();
            let name = option.trim_start_matches('-');
            if err.contains("panicked") {
                Err(format!("panicked: {err}"))
            } else if errors != 1 || !last.starts_with("error: ") {
                Err(format!("not one error line: {err}"))
            } else if !last.contains(name) {
                Err(format!("error does not name {option}: {last}"))
            } else {
                Ok(())
            }
        }
        Some(124) => Err("still running after 60 s".into()),
        other => Err(format!("exit {other:?}: {err}")),
    }
}

#[test]
fn every_numeric_argument_runs_or_is_refused_by_name() {
    let per_arg: usize = std::env::var("DIFFMORL_FUZZ_ARG_VALUES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let data = p("lqr.safetensors");
    ok(&[
        "dataset",
        "collect",
        "--env",
        "MO-LQR-2obj",
        "--trajectories",
        "4",
        "--out",
        &data,
    ]);
    ok(&[
        "train",
        "--env",
        "MO-LQR-2obj",
        "--dataset",
        &data,
        "--out",
        &p("run"),
        "--set",
        "train_steps=3",
        "--set",
        "dim=8",
        "--set",
        "dim_mults=[1,2]",
        "--set",
        "batch_size=8",
    ]);
    std::fs::write(p("points.csv"), "1,2\n2,1\n3,0.5\n").unwrap();
    let run = p("run");
    let points = p("points.csv");
    // (command before the argument, the argument, its values).
    let eval = |out: &str| {
        vec![
            "eval".to_string(),
            "--run".into(),
            run.clone(),
            "--prefs".into(),
            "3".into(),
            "--seeds".into(),
            "1".into(),
            "--out".into(),
            out.to_string(),
            "--force".into(),
        ]
    };
    let collect = |out: &str| {
        vec![
            "dataset".to_string(),
            "collect".into(),
            "--env".into(),
            "MO-LQR-2obj".into(),
            "--trajectories".into(),
            "3".into(),
            "--out".into(),
            out.to_string(),
            "--force".into(),
        ]
    };
    let metrics = || vec!["metrics".to_string(), points.clone()];
    let targets: Vec<(Vec<String>, &str, &[&str])> = vec![
        (eval(&p("e")), "--prefs", SCALARS),
        (eval(&p("e")), "--seeds", NOT_LARGE),
        (eval(&p("e")), "--episodes", NOT_LARGE),
        (eval(&p("e")), "--batch", SCALARS),
        (eval(&p("e")), "--seed", SCALARS),
        (eval(&p("e")), "--steps", SCALARS),
        (eval(&p("e")), "--guidance", SCALARS),
        (eval(&p("e")), "--temperature", SCALARS),
        (eval(&p("e")), "--ref", VECTORS),
        (
            eval(&p("e")),
            "--support",
            &[
                "nearest:nan",
                "nearest:-1",
                "nearest:1e300",
                "x",
                "nearest:0.02:nan",
                "nearest:0.02:2",
                "nearest:0:0:0",
                "extrapolate:0.1",
            ],
        ),
        (metrics(), "--weights", SCALARS),
        (metrics(), "--ref", VECTORS),
        (collect(&p("c.safetensors")), "--trajectories", NOT_LARGE),
        (collect(&p("c.safetensors")), "--seed", SCALARS),
        (collect(&p("c.safetensors")), "--noise", SCALARS),
        (collect(&p("c.safetensors")), "--pref-min", VECTORS),
        (collect(&p("c.safetensors")), "--pref-max", VECTORS),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(38);
    let mut failures = Vec::new();
    let mut n = 0;
    for (base, option, pool) in &targets {
        for _ in 0..per_arg {
            let value = pool[rng.random_range(0..pool.len())];
            let mut args = base.clone();
            // Replaced where the base already sets it (eval's --prefs and --seeds).
            match args.iter().position(|a| a == option) {
                Some(i) => args[i + 1] = value.to_string(),
                None => args.extend([option.to_string(), value.to_string()]),
            }
            // `--opt=value`, so that a value starting with '-' is not read as an option.
            let i = args.iter().position(|a| a == option).unwrap();
            let joined = format!("{option}={value}");
            args.splice(i..i + 2, [joined]);
            n += 1;
            if let Err(why) = run_case(&args, option) {
                failures.push(format!("{}: {why}", args.join(" ")));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {n} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
