//! Results files: `results.json` (everything), `returns.csv` (one row per seed and
//! preference), `summary.md`, `metrics.jsonl` (the headline metrics under
//! morl-baselines' log keys) and `pareto.png` / `pareto.svg`.
//!
//! # `metrics.jsonl`
//!
//! One JSON object on one line ([`metrics_record`]), for forwarding to an experiment
//! tracker (wandb, TensorBoard, …) with the keys morl-baselines logs
//! (`log_all_multi_policy_metrics`): every key holding a `/` is a number, the mean over
//! the evaluation seeds of the value in `results.json`:
//!
//! | key | `results.json` |
//! |---|---|
//! | `eval/hypervolume` | `hv.mean` |
//! | `eval/sparsity` | `sp.mean` |
//! | `eval/eum` | `eum.mean` |
//! | `eval/cardinality` | `cardinality.mean` |
//! | `eval/igd` | `igd.mean` (absent without a reference front) |
//! | `eval/rm_interpolation`, `eval/rm_all` | `rm_interpolation.mean`, `rm_all.mean` (absent without an RM reference) |
//!
//! `global_step` is the evaluated checkpoint's training step (`setup.train_steps`; absent
//! where unknown). The keys without a `/` describe the numbers: `hv_reference` (the HV
//! reference point), `eum_weights` (how many weights EUM averages over: the evaluated
//! preferences), `igd_reference` (`optimal_front` or `dataset_front`, absent without IGD),
//! `env_id`, `agent` and `eval_seeds` (how many seeds the means are over). The file is
//! written whole and atomically with the others, so it never holds a partial or repeated
//! line; a new evaluation into the same directory (`--force`) replaces it.

use std::path::Path;

use diffmorl_core::{write_atomic, OverwritePolicy};
use diffmorl_plot::{EvaluatedPoint, ParetoPlot, PlotOptions};

use crate::{EvalError, EvalReport};

/// Names of the files [`write_results`] creates.
pub const RESULT_FILES: [&str; 6] = [
    "results.json",
    "returns.csv",
    "summary.md",
    "metrics.jsonl",
    "pareto.png",
    "pareto.svg",
];

/// The line of `metrics.jsonl` (see the [module](self) docs): the report's headline
/// metrics under morl-baselines' keys, with the reference point, weight count and
/// reference front they were computed with.
pub fn metrics_record(report: &EvalReport) -> serde_json::Value {
    use serde_json::{json, Map, Value};
    let mut m = Map::new();
    let mut put = |k: &str, v: Option<Value>| {
        if let Some(v) = v {
            m.insert(k.to_string(), v);
        }
    };
    let s = &report.setup;
    put("global_step", s.train_steps.map(|t| json!(t)));
    put("eval/hypervolume", Some(json!(report.hv.mean)));
    put("eval/sparsity", Some(json!(report.sp.mean)));
    put("eval/eum", report.eum.map(|e| json!(e.mean)));
    put(
        "eval/cardinality",
        report.cardinality.map(|c| json!(c.mean)),
    );
    put("eval/igd", report.igd.map(|i| json!(i.mean)));
    put(
        "eval/rm_interpolation",
        report.rm_interpolation.map(|r| json!(r.mean)),
    );
    put("eval/rm_all", report.rm_all.map(|r| json!(r.mean)));
    put("hv_reference", Some(json!(s.hv_reference)));
    put("eum_weights", report.eum_weights.map(|n| json!(n)));
    put("igd_reference", report.igd_reference.map(|r| json!(r)));
    put("env_id", Some(json!(s.env_id)));
    put("agent", Some(json!(s.agent)));
    put("eval_seeds", Some(json!(report.seeds.len())));
    Value::Object(m)
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> EvalError {
    EvalError::Io(format!("{}: {e}", path.display()))
}

/// Writes the results of `report` into `dir` (created if needed). Refuses if any of the
/// files exists unless `force`, so earlier results are never overwritten silently.
pub fn write_results(dir: &Path, report: &EvalReport, force: bool) -> Result<(), EvalError> {
    let policy = if force {
        OverwritePolicy::Replace
    } else {
        OverwritePolicy::Refuse
    };
    if !force {
        for f in RESULT_FILES {
            let p = dir.join(f);
            if p.exists() {
                return Err(EvalError::Io(format!(
                    "{} already exists; refusing to overwrite earlier results (choose another --out or pass --force)",
                    p.display()
                )));
            }
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let json = serde_json::to_vec_pretty(report).map_err(|e| io_err(dir, e))?;
    let p = dir.join("results.json");
    write_atomic(&p, policy, |w| std::io::Write::write_all(w, &json)).map_err(|e| io_err(&p, e))?;

    let mut csv = String::from("seed,preference_index,kind");
    let n_obj = report.setup.prefs[0].len();
    for k in 0..n_obj {
        csv += &format!(",pref_{k}");
    }
    for k in 0..n_obj {
        let name = report
            .setup
            .objective_names
            .get(k)
            .cloned()
            .unwrap_or_else(|| format!("obj_{k}"));
        csv += &format!(",return_{name}");
    }
    csv += ",return_mismatch,optimal_distance\n";
    for s in &report.seeds {
        for (i, (p, r)) in report.setup.prefs.iter().zip(&s.returns).enumerate() {
            csv += &format!("{},{i},{}", s.seed, report.kinds[i].label());
            for v in p.iter().chain(r) {
                csv += &format!(",{v}");
            }
            let rm = s
                .rm_per_preference
                .as_ref()
                .map(|v| v[i].to_string())
                .unwrap_or_default();
            let od = s
                .optimal_distance
                .as_ref()
                .map(|v| v[i].to_string())
                .unwrap_or_default();
            csv += &format!(",{rm},{od}\n");
        }
    }
    let p = dir.join("returns.csv");
    write_atomic(&p, policy, |w| std::io::Write::write_all(w, csv.as_bytes()))
        .map_err(|e| io_err(&p, e))?;
    let p = dir.join("metrics.jsonl");
    let mut line = serde_json::to_string(&metrics_record(report)).map_err(|e| io_err(&p, e))?;
    line.push('\n');
    write_atomic(&p, policy, |w| {
        std::io::Write::write_all(w, line.as_bytes())
    })
    .map_err(|e| io_err(&p, e))?;
    let p = dir.join("summary.md");
    let md = report.to_markdown();
    write_atomic(&p, policy, |w| std::io::Write::write_all(w, md.as_bytes()))
        .map_err(|e| io_err(&p, e))?;

    if (2..=3).contains(&n_obj) {
        let mut plot = ParetoPlot::new(
            format!(
                "{} on {} (mean over {} seed(s))",
                report.setup.agent,
                report.setup.env_id,
                report.seeds.len()
            ),
            report.setup.objective_names.clone(),
        );
        plot.dataset_front = report.setup.dataset_front.clone();
        plot.true_front = report.setup.optimal.clone();
        plot.evaluated = report
            .mean_returns()
            .into_iter()
            .zip(&report.kinds)
            .map(|(r, &k)| EvaluatedPoint::new(r, k))
            .collect();
        let opts = PlotOptions {
            overwrite: policy,
            ..Default::default()
        };
        plot.write(&dir.join("pareto"), &opts)
            .map_err(|e| EvalError::Io(e.to_string()))?;
    }
    Ok(())
}
