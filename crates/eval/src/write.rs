//! Results files: `results.json` (everything), `returns.csv` (one row per seed and
//! preference), `summary.md`, and `pareto.png` / `pareto.svg`.

use std::path::Path;

use diffmorl_core::{write_atomic, OverwritePolicy};
use diffmorl_plot::{EvaluatedPoint, ParetoPlot, PlotOptions};

use crate::{EvalError, EvalReport};

/// Names of the files [`write_results`] creates.
pub const RESULT_FILES: [&str; 5] = [
    "results.json",
    "returns.csv",
    "summary.md",
    "pareto.png",
    "pareto.svg",
];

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
