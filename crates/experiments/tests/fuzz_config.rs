//! Configuration fuzzing: for every method in the registry and every key of its
//! configuration, hostile values (0, negatives, huge numbers, NaN, ±inf, wrong types, empty
//! and zero arrays) are written into a config file, and each case must either train a tiny
//! job and evaluate it to the end, or be refused with an error of one line that names the
//! key. Never a panic, and never memory beyond the limit this test binary sets on itself
//! (an address-space limit of 8 GB; the estimates refuse what would not fit under it, and
//! a Rust allocation beyond it would abort the binary).
//!
//! The draw is seeded; `DIFFMORL_FUZZ_CONFIG_VALUES` values per key (default 2) keep the
//! test within a minute or two in CI. Raise it for a longer local run. A case that once
//! failed is kept in [`REGRESSIONS`] and run every time.

use std::panic::AssertUnwindSafe;
use std::path::Path;

use diffmorl_core::{PreferenceBounds, PreferenceSampler, SamplerKind};
use diffmorl_experiments::runs::{self, ConfigChoice, EvalSpec, SamplingOverrides, TrainRequest};
use diffmorl_experiments::Algorithm;
use rand::{Rng, SeedableRng};
use serde_json::Value;

const ENV: &str = "MO-LQR-2obj";

/// Keys whose large values are legitimate and only make a run long (a run of 10^18 steps
/// is not an error): they get the hostile values that are not large.
const RUN_LENGTH_KEYS: &[&str] = &["train.steps", "slider.steps"];

/// Cases that once failed (algorithm, key, value).
const REGRESSIONS: &[(&str, &str, &str)] = &[
    ("diffmorl", "batch_size", "1000000000"),
    ("diffmorl", "augmentation.lambda0", "-3"),
    ("diffmorl", "guidance", "1e300"),
    ("diffmorl", "horizon", "100000"),
    ("modt", "context_len", "100000"),
    ("bc", "hidden", "[10000000, 10000000]"),
];

/// Tiny settings per method, so that an accepted case trains and evaluates in a second.
fn tiny(algo: &str) -> &'static [&'static str] {
    match algo {
        "diffmorl" => &[
            "train_steps=3",
            "dim=8",
            "dim_mults=[1,2]",
            "horizon=4",
            "batch_size=8",
            "checkpoint_every=3",
            "log_every=1",
        ],
        "bc" | "bc-plain" | "morvs" => &["train_steps=3", "hidden=[8]", "batch_size=8"],
        "modt" => &[
            "train_steps=3",
            "embed_dim=8",
            "n_layer=1",
            "n_head=1",
            "context_len=3",
            "eval_context=3",
            "batch_size=4",
            "warmup_steps=1",
        ],
        "cql" => &[
            "train_steps=3",
            "hidden=[8]",
            "batch_size=8",
            "cql_samples=2",
        ],
        "moduli" => &[
            "train_steps=3",
            "emb_dim=8",
            "d_model=8",
            "n_heads=2",
            "depth=1",
            "cond_hidden=8",
            "invdyn_hidden=8",
            "horizon=4",
            "batch_size=8",
            "sample_steps=2",
            "slider.steps=2",
            "slider.d_model=8",
            "slider.n_heads=2",
        ],
        other => panic!("no tiny settings for {other}"),
    }
}

/// The hostile values, as TOML text (TOML, unlike JSON, writes NaN and infinities).
const HOSTILE: &[&str] = &[
    "0",
    "-1",
    "-1e300",
    "1e300",
    "1e18",
    "18446744073709551616",
    "nan",
    "-inf",
    "inf",
    "\"x\"",
    "true",
    "[]",
    "[0]",
    "[1000000000000]",
    "{}",
    "1000000000",
];

/// Hostile values that are not large, for [`RUN_LENGTH_KEYS`].
const NOT_LARGE: &[&str] = &["0", "-1", "nan", "inf", "\"x\"", "[]", "{}"];

/// The configuration as TOML lines `dotted.key = value` (nulls, i.e. unset options, left
/// out), with `key` set to the TOML text `value`.
fn toml_with(config: &Value, key: &str, value: &str) -> String {
    let all = diffmorl_core::config::json_leaves(config);
    let mut out = format!("{key} = {value}\n");
    for (path, v) in all {
        if path != key && !v.is_null() {
            out.push_str(&format!("{path} = {v}\n"));
        }
    }
    out
}

/// The outcome of one case: `Ok` when it trained and evaluated or was refused properly.
fn run_case(
    algo: Algorithm,
    dataset: &diffmorl_data::Dataset,
    work: &Path,
    case: usize,
    key: &str,
    value: &str,
) -> Result<(), String> {
    let base = runs::resolve_config(
        algo,
        &ConfigChoice {
            preset: Some("cpu".into()),
            file: None,
            overrides: tiny(algo.algo()).iter().map(|s| s.to_string()).collect(),
        },
    )
    .expect("tiny settings resolve");
    let file = work.join(format!("case-{case}.toml"));
    std::fs::write(&file, toml_with(&base, key, value)).unwrap();
    let choice = ConfigChoice {
        preset: None,
        file: Some(file),
        overrides: Vec::new(),
    };
    let run_dir = work.join(format!("run-{case}"));
    let request = TrainRequest {
        config: &choice,
        dataset,
        dataset_name: "fuzz",
        run_dir: &run_dir,
        resume: false,
        device: tch::Device::Cpu,
    };
    let job = || -> Result<(), diffmorl_experiments::ExperimentError> {
        runs::train_run(algo, &request, &mut |_| {})?;
        let mut loaded =
            runs::load_agent(&run_dir, tch::Device::Cpu, &SamplingOverrides::default())?;
        let spec = EvalSpec {
            prefs: Some(2),
            ..EvalSpec::default()
        };
        runs::evaluate(
            &mut loaded,
            &run_dir,
            &spec,
            "cpu",
            &mut |_, _| {},
            &mut |_, _| {},
        )?;
        Ok(())
    };
    match std::panic::catch_unwind(AssertUnwindSafe(job)) {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => {
            let message = diffmorl_core::error_message(&e);
            let last = key.rsplit('.').next().unwrap_or(key);
            if message.lines().count() != 1 {
                Err(format!(
                    "error of {} lines: {message}",
                    message.lines().count()
                ))
            } else if !message.contains(last) {
                Err(format!("error does not name '{last}': {message}"))
            } else {
                Ok(())
            }
        }
        Err(panic) => Err(format!(
            "panicked: {}",
            panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("?")
        )),
    }
}

#[test]
fn every_key_of_every_method_runs_or_is_refused_by_name() {
    #[cfg(unix)]
    {
        // SAFETY: sets this process's own soft address-space limit, once, before any thread
        // of the test allocates much.
        let limit = libc::rlimit {
            rlim_cur: 8_000_000_000,
            rlim_max: libc::RLIM_INFINITY,
        };
        unsafe { libc::setrlimit(libc::RLIMIT_AS, &limit) };
    }
    let per_key: usize = std::env::var("DIFFMORL_FUZZ_CONFIG_VALUES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2);
    let sampler =
        PreferenceSampler::new(SamplerKind::Uniform, PreferenceBounds::simplex(2)).unwrap();
    let collect = diffmorl_collect::CollectConfig::new(ENV, 8, 0, sampler);
    let behaviour = diffmorl_envs::behaviour_policy(ENV, 0.3).unwrap();
    let dataset = diffmorl_collect::collect(&collect, behaviour.as_ref(), None, &|_| {}).unwrap();
    let work = tempfile::tempdir().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(38);
    let mut cases: Vec<(Algorithm, String, String)> = REGRESSIONS
        .iter()
        .map(|(a, k, v)| (Algorithm::parse(a).unwrap(), k.to_string(), v.to_string()))
        .collect();
    for algo in Algorithm::all() {
        let base = runs::resolve_config(
            algo,
            &ConfigChoice {
                preset: Some("cpu".into()),
                file: None,
                overrides: tiny(algo.algo()).iter().map(|s| s.to_string()).collect(),
            },
        )
        .unwrap();
        for (key, _) in diffmorl_core::config::json_leaves(&base) {
            let pool = if RUN_LENGTH_KEYS.contains(&key.as_str()) {
                NOT_LARGE
            } else {
                HOSTILE
            };
            for _ in 0..per_key {
                let value = pool[rng.random_range(0..pool.len())];
                cases.push((algo, key.clone(), value.to_string()));
            }
        }
    }
    let mut failures = Vec::new();
    for (i, (algo, key, value)) in cases.iter().enumerate() {
        // Printed first, so that an abort (which ends the binary) names its case.
        eprintln!("case {i}: {} {key} = {value}", algo.algo());
        if let Err(why) = run_case(*algo, &dataset, work.path(), i, key, value) {
            failures.push(format!("{} {key} = {value}: {why}", algo.algo()));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
