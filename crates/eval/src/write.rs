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
//! | `eval/utility_mean`, `eval/utility_p10`, `eval/utility_min` | `utility.mean.mean`, `utility.p10.mean`, `utility.min.mean` |
//! | `eval/utility_below_0.9`, `eval/utility_below_0.5` | `utility.share_below_0_9.mean`, `utility.share_below_0_5.mean` |
//! | `eval/mul` | `mul.mean` |
//! | `eval/utility_complete_mean`, …, `eval/mul_complete` | the same of `utility_complete` and `mul_complete` (absent without an RM reference) |
//! | `eval/rm_interpolation`, `eval/rm_all` | `rm_interpolation.mean`, `rm_all.mean` (absent without an RM reference) |
//!
//! `global_step` is the evaluated checkpoint's training step (`setup.train_steps`; absent
//! where unknown). The keys without a `/` describe the numbers: `hv_reference` (the HV
//! reference point, also the z of the utility), `eum_weights` (how many weights EUM and
//! MUL average or maximise over: the evaluated preferences), `igd_reference`
//! (`optimal_front` or `dataset_front`, absent without IGD), `utility_reference`
//! (`dataset_front`: the front of the `eval/utility_*` keys and `eval/mul`) and
//! `utility_complete_reference` (`complete_dataset_front`), `env_id`, `agent` and
//! `eval_seeds` (how many seeds the means are over). `eval/mul` is morl-baselines' key, but
//! morl-baselines measures it against the true front where we use the data's (see
//! [`crate::report`]). The file is written whole and atomically with the others, so it
//! never holds a partial or repeated line; a new evaluation into the same directory
//! (`--force`) replaces it.
//!
//! # `returns.csv`
//!
//! One row per seed and preference: `seed,preference_index,kind`, the preference
//! (`pref_<k>`), the return (`return_<objective>`), then `return_mismatch`,
//! `optimal_distance`, `utility` and `utility_complete` (U(ω) against the training data's
//! and the complete data's front), each empty where undefined or not computed. Readers
//! should look columns up by name: files written before `utility` existed end at
//! `optimal_distance`.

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
    for (suffix, utility, mul) in [
        ("", &report.utility, &report.mul),
        ("_complete", &report.utility_complete, &report.mul_complete),
    ] {
        if let Some(u) = utility {
            for (stat, v) in [
                ("mean", u.mean),
                ("p10", u.p10),
                ("min", u.min),
                ("below_0.9", u.share_below_0_9),
                ("below_0.5", u.share_below_0_5),
            ] {
                put(&format!("eval/utility{suffix}_{stat}"), Some(json!(v.mean)));
            }
        }
        put(&format!("eval/mul{suffix}"), mul.map(|m| json!(m.mean)));
    }
    put(
        "eval/rm_interpolation",
        report.rm_interpolation.map(|r| json!(r.mean)),
    );
    put("eval/rm_all", report.rm_all.map(|r| json!(r.mean)));
    put("hv_reference", Some(json!(s.hv_reference)));
    put("eum_weights", report.eum_weights.map(|n| json!(n)));
    put("igd_reference", report.igd_reference.map(|r| json!(r)));
    put(
        "utility_reference",
        report.utility_reference.map(|r| json!(r)),
    );
    put(
        "utility_complete_reference",
        report.utility_complete_reference.map(|r| json!(r)),
    );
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
    csv += ",return_mismatch,optimal_distance,utility,utility_complete\n";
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
            // Empty where U is undefined at this preference or not computed at all.
            let u = |v: &Option<Vec<Option<f64>>>| {
                v.as_ref()
                    .and_then(|v| v[i])
                    .map(|u| u.to_string())
                    .unwrap_or_default()
            };
            csv += &format!(",{rm},{od},{},{}\n", u(&s.utility), u(&s.utility_complete));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{build_report, EvalSetup};
    use diffmorl_core::PreferenceRegion;

    /// Two objectives, three preferences; the training data's front (1, 1), the complete
    /// data (4, 4), (0, 4) (front: (4, 4)); seed 0 reaches (0, 4), (2, 2), (4, 0).
    fn report(with_complete: bool) -> EvalReport {
        let prefs = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
        let complete = vec![vec![4.0, 4.0], vec![0.0, 4.0]];
        let setup = EvalSetup {
            env_id: "toy".into(),
            agent: "test".into(),
            objective_names: vec!["a".into(), "b".into()],
            region: PreferenceRegion {
                pref_min: vec![0.0, 0.0],
                pref_max: vec![1.0, 1.0],
                lacking: Default::default(),
            },
            prefs: prefs.clone(),
            hv_reference: vec![0.0, 0.0],
            rm_reference_name: with_complete.then(|| "complete".into()),
            rm_reference_prefs: if with_complete {
                vec![vec![0.5, 0.5], vec![0.0, 1.0]]
            } else {
                Vec::new()
            },
            rm_reference_returns: if with_complete { complete } else { Vec::new() },
            optimal: None,
            dataset_front: vec![vec![1.0, 1.0]],
            rm_reference_front: None,
            settings: serde_json::json!({}),
            train_steps: Some(7),
        };
        let returns = vec![vec![0.0, 4.0], vec![2.0, 2.0], vec![4.0, 0.0]];
        build_report(setup, vec![(0, returns)]).unwrap()
    }

    #[test]
    fn returns_csv_and_metrics_jsonl_hold_the_utility() {
        let dir = tempfile::tempdir().unwrap();
        let rep = report(true);
        write_results(dir.path(), &rep, false).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("returns.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert!(
            lines[0].ends_with(",return_mismatch,optimal_distance,utility,utility_complete"),
            "{csv}"
        );
        // U against (1, 1): 4, 2, 4; against (4, 4): 1, 0.5, 1 (utility_complete first).
        fn last(l: &str) -> Vec<&str> {
            l.rsplitn(3, ',').take(2).collect()
        }
        assert_eq!(rep.setup.rm_reference_front, Some(vec![vec![4.0, 4.0]]));
        assert_eq!(last(lines[1]), ["1", "4"]);
        assert_eq!(last(lines[2]), ["0.5", "2"]);
        assert_eq!(last(lines[3]), ["1", "4"]);
        let m = metrics_record(&rep);
        let u = rep.utility.unwrap();
        let c = rep.utility_complete.unwrap();
        for (key, value) in [
            ("eval/utility_mean", u.mean.mean),
            ("eval/utility_p10", u.p10.mean),
            ("eval/utility_min", u.min.mean),
            ("eval/utility_below_0.9", u.share_below_0_9.mean),
            ("eval/utility_below_0.5", u.share_below_0_5.mean),
            ("eval/mul", rep.mul.unwrap().mean),
            ("eval/utility_complete_mean", c.mean.mean),
            ("eval/utility_complete_p10", c.p10.mean),
            ("eval/utility_complete_min", c.min.mean),
            ("eval/utility_complete_below_0.9", c.share_below_0_9.mean),
            ("eval/utility_complete_below_0.5", c.share_below_0_5.mean),
            ("eval/mul_complete", rep.mul_complete.unwrap().mean),
        ] {
            assert_eq!(m[key].as_f64(), Some(value), "{key}: {m}");
        }
        // Seed 0 on the complete front: U = 1, 0.5, 1 → below 0.9 a third, min 0.5; its
        // MUL is 4 − 2 at ω = (0.5, 0.5).
        assert_eq!(m["eval/utility_complete_min"], 0.5);
        assert_eq!(m["eval/utility_complete_below_0.9"], 1.0 / 3.0);
        assert_eq!(m["eval/mul_complete"], 2.0);
        assert_eq!(m["utility_reference"], "dataset_front");
        assert_eq!(m["utility_complete_reference"], "complete_dataset_front");
        // The written line is that record.
        let line = std::fs::read_to_string(dir.path().join("metrics.jsonl")).unwrap();
        assert_eq!(serde_json::from_str::<serde_json::Value>(&line).unwrap(), m);
        // Without a complete dataset: empty utility_complete cells, no _complete keys.
        let dir = tempfile::tempdir().unwrap();
        let rep = report(false);
        write_results(dir.path(), &rep, false).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("returns.csv")).unwrap();
        assert!(
            csv.lines()
                .skip(1)
                .all(|l| l.ends_with(",4,") || l.ends_with(",2,")),
            "{csv}"
        );
        let m = metrics_record(&rep);
        assert!(m.get("eval/utility_complete_mean").is_none(), "{m}");
        assert!(m.get("eval/mul_complete").is_none(), "{m}");
        assert!(m.get("utility_complete_reference").is_none(), "{m}");
        assert_eq!(m["eval/utility_min"], 2.0);
    }
}
