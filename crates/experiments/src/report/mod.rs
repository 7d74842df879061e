//! Tables and figures from finished experiment cells, in the paper's layout.
//!
//! [`collect_cells`] finds every `cell.json` under the given directories (each next to its
//! `eval/results.json`); [`build_tables`] groups the cells into rows (environment and
//! dataset) and columns (algorithm labels) and summarises each metric over the training
//! seeds as mean ± standard error, marking the best entry of each row and counting the
//! marks per column ("Best Count", as the paper's tables do). [`write_report`] writes the
//! tables as Markdown and CSV, one Pareto-front figure per (dataset, algorithm), one
//! figure per dataset of the utility U(ω) against ω0, and, where datasets differ only in
//! the radius of their lacking region, the metrics against that radius (the paper's
//! Fig. 4).
//!
//! The tables themselves are in the private module `table`, the radius sweeps in `sweep`,
//! the utility curves in `utility` (their items re-exported here).

mod paper;
mod sweep;
mod table;
mod utility;

pub use paper::{
    compare_with_paper, comparison_markdown, read_paper_values, ComparisonRow, PaperClaim,
    PaperRow, PaperValues, Verdict,
};
pub use sweep::{radius_sweeps, RadiusSweep, SWEEP_METRICS};
pub use table::{build_tables, Metric, Row, Table};
pub use utility::{utility_by_preference, UtilityByPreference};

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use diffmorl_core::OverwritePolicy;
use diffmorl_eval::EvalReport;
use diffmorl_plot::{EvaluatedPoint, LinePlot, LineSeries, ParetoPlot, PlotOptions};

use crate::experiment::{slug, CellRecord};
use crate::ExperimentError;

/// One finished cell with its full evaluation.
#[derive(Debug, Clone)]
pub struct FinishedCell {
    /// `cell.json`.
    pub record: CellRecord,
    /// `eval/results.json`.
    pub report: EvalReport,
    /// The cell's directory.
    pub dir: PathBuf,
}

/// Every finished cell under `roots` (searched recursively), sorted by experiment,
/// dataset, label and seed. A `cell.json` without a readable `eval/results.json` is an
/// error naming the file.
pub fn collect_cells(roots: &[PathBuf]) -> Result<Vec<FinishedCell>, ExperimentError> {
    let mut found = Vec::new();
    for root in roots {
        if !root.is_dir() {
            return Err(ExperimentError::File {
                path: root.clone(),
                message: "not a directory of experiment results".into(),
            });
        }
        walk(root, &mut found)?;
    }
    let mut cells = Vec::new();
    for dir in found {
        let read = |p: PathBuf| std::fs::read(&p).map_err(ExperimentError::io(&p));
        let cell_path = dir.join("cell.json");
        let record: CellRecord = serde_json::from_slice(&read(cell_path.clone())?)
            .map_err(|e| ExperimentError::file(&cell_path, e))?;
        let results = dir.join("eval").join("results.json");
        let mut report: EvalReport = serde_json::from_slice(&read(results.clone())?)
            .map_err(|e| ExperimentError::file(&results, e))?;
        // Results written before the preference-following measures, morl-baselines'
        // indicators (EUM, cardinality, IGD, MUL) or the utility per preference existed
        // get them here, from their returns.
        report
            .score_preference_following()
            .and_then(|()| report.score_indicators())
            .map_err(|e| ExperimentError::file(&results, e))?;
        cells.push(FinishedCell {
            record,
            report,
            dir,
        });
    }
    cells.sort_by(|a, b| {
        let k = |c: &FinishedCell| {
            (
                c.record.cell.experiment.clone(),
                c.record.cell.dataset.clone(),
                c.record.cell.label.clone(),
                c.record.cell.seed,
            )
        };
        k(a).cmp(&k(b))
    });
    Ok(cells)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), ExperimentError> {
    if dir.join("cell.json").is_file() {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    let entries = std::fs::read_dir(dir).map_err(ExperimentError::io(dir))?;
    let mut subdirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    for d in subdirs {
        walk(&d, out)?;
    }
    Ok(())
}

fn write_text(path: &Path, text: &str, policy: OverwritePolicy) -> Result<(), ExperimentError> {
    diffmorl_core::write_atomic(path, policy, |w| {
        std::io::Write::write_all(w, text.as_bytes())
    })
    .map_err(|e: std::io::Error| ExperimentError::io(path)(e))
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenReport {
    /// `tables.md`.
    pub markdown: PathBuf,
    /// `tables.csv`.
    pub csv: PathBuf,
    /// The figures' PNG files: the every-method figures first, then the utility against
    /// ω0 per dataset, then the radius sweeps, then one per dataset and method.
    pub figures: Vec<PathBuf>,
}

/// Writes `tables.md`, `tables.csv`, `figures/<dataset>__<label>.{png,svg}` (the cell of
/// median HV among the seeds), `figures/<dataset>__all-methods.{png,svg}` (those cells
/// of every method on one figure), `figures/<dataset>__utility-by-w0.{png,svg}` (every
/// method's [`UtilityByPreference`] curve) and, for every [`RadiusSweep`],
/// `figures/<experiment>__<env>__lacking-<centre>__<metric>-by-radius.{png,svg}` into
/// `out`. Refuses to replace files unless `force`.
pub fn write_report(
    cells: &[FinishedCell],
    out: &Path,
    force: bool,
) -> Result<WrittenReport, ExperimentError> {
    if cells.is_empty() {
        return Err(ExperimentError::NoCells);
    }
    let policy = if force {
        OverwritePolicy::Replace
    } else {
        OverwritePolicy::Refuse
    };
    std::fs::create_dir_all(out.join("figures")).map_err(ExperimentError::io(out))?;
    let tables = build_tables(cells);
    let experiments: BTreeSet<&str> = cells
        .iter()
        .map(|c| c.record.cell.experiment.as_str())
        .collect();
    let mut md = format!(
        "# Results: {}\n\n{} finished cells; entries are mean ± standard error over training seeds \
         (each seed's value is the mean over its evaluation seeds); **bold** is the best of a row. \
         An SP of 0 (a front of one point) is never marked best; the paper omits such entries. \
         B is the behaviour data's HV, w.r.t. the same reference point. EUM, cardinality and IGD \
         are morl-baselines' indicators, on the non-dominated returns: EUM with the evaluated \
         preferences as weights, IGD against the exact front where known (MO-LQR), else the \
         training data's front. The utility of a preference ω is \
         U(ω) = ω·(G(ω) − z) / max_{{p ∈ F}} ω·(p − z) with z the HV reference point and F the \
         training data's non-dominated returns: 1 is as good for ω as the data's best \
         trajectory; its p10 is the 10th percentile over the evaluated preferences (the worst \
         10 %), per evaluation seed.\n\n",
        experiments.into_iter().collect::<Vec<_>>().join(", "),
        cells.len()
    );
    let mut csv = String::from("env,dataset,algorithm,metric,mean,se,seeds,best,reference\n");
    for t in &tables {
        md += &t.to_markdown();
        md += "\n";
        csv += &t.to_csv_rows();
    }
    // Timing: what each column cost.
    md += "### Cost\n\n";
    let mut cost = diffmorl_core::markdown::Table::new([
        "Env",
        "Dataset",
        "Algorithm",
        "train steps",
        "train steps/s",
        "eval s",
    ]);
    let mut groups: BTreeMap<(String, String, String), Vec<&FinishedCell>> = BTreeMap::new();
    for c in cells {
        let k = &c.record.cell;
        groups
            .entry((k.env.clone(), k.dataset.clone(), k.label.clone()))
            .or_default()
            .push(c);
    }
    for ((env, dataset, label), g) in &groups {
        let n = g.len() as f64;
        cost.row([
            env.clone(),
            dataset.clone(),
            label.clone(),
            g[0].record.train_steps.to_string(),
            format!(
                "{:.1}",
                g.iter().map(|c| c.record.train_steps_per_sec).sum::<f64>() / n
            ),
            format!(
                "{:.0}",
                g.iter().map(|c| c.record.eval_seconds).sum::<f64>() / n
            ),
        ]);
    }
    md += &cost.render();
    // Each (dataset, method)'s figure shows its cell of median HV among the seeds.
    fn median<'a>(g: &[&'a FinishedCell]) -> &'a FinishedCell {
        let mut by_hv = g.to_vec();
        by_hv.sort_by(|a, b| a.report.hv.mean.total_cmp(&b.report.hv.mean));
        by_hv[by_hv.len() / 2]
    }
    let points = |c: &FinishedCell, series: usize| -> Vec<EvaluatedPoint> {
        c.report
            .mean_returns()
            .into_iter()
            .zip(&c.report.kinds)
            .map(|(v, &k)| EvaluatedPoint::new(v, k).in_series(series))
            .collect()
    };
    let plot_options = PlotOptions {
        overwrite: policy,
        ..Default::default()
    };
    let write_plot = |plot: &ParetoPlot, stem: String| -> Result<PathBuf, ExperimentError> {
        Ok(plot
            .write(&out.join("figures").join(stem), &plot_options)?
            .png)
    };
    let medians: Vec<(&(String, String, String), &FinishedCell)> =
        groups.iter().map(|(k, g)| (k, median(g))).collect();
    // First, per dataset, every method's front on one figure.
    let mut overviews = Vec::new();
    let mut datasets: BTreeMap<(String, String), Vec<(&String, &FinishedCell)>> = BTreeMap::new();
    for &((env, dataset, label), c) in &medians {
        datasets
            .entry((env.clone(), dataset.clone()))
            .or_default()
            .push((label, c));
    }
    for ((env, dataset), methods) in &datasets {
        let first = &methods[0].1.report.setup;
        let mut plot = ParetoPlot::new(
            format!("{env} · {dataset} · every method (median-HV seed each)"),
            first.objective_names.clone(),
        );
        plot.dataset_front = first.dataset_front.clone();
        plot.true_front = first.optimal.clone();
        plot.series = methods.iter().map(|(l, _)| (*l).clone()).collect();
        plot.evaluated = methods
            .iter()
            .enumerate()
            .flat_map(|(i, (_, c))| points(c, i))
            .collect();
        overviews.push(write_plot(&plot, format!("{dataset}__all-methods"))?);
    }
    // Then, per dataset, U against ω0: where along the preferences each method falls short.
    let mut utility_figures = Vec::new();
    for u in utility_by_preference(cells) {
        let w0 = u
            .objective_names
            .first()
            .map_or("ω0".to_string(), |n| format!("ω0 (weight of {n})"));
        let mut plot = LinePlot::new(
            format!(
                "{} · {} · utility per preference (mean over training seeds)",
                u.env, u.dataset
            ),
            if u.averaged_over_other_weights {
                format!("{w0}; U averaged over the preferences with this ω0")
            } else {
                w0
            },
            "U(ω) vs the training data's front (1 = its best for ω)",
        );
        for (label, points) in u.methods {
            plot = plot.with_series(label, points);
        }
        utility_figures.push(
            plot.write(
                &out.join("figures")
                    .join(format!("{}__utility-by-w0", u.dataset)),
                &plot_options,
            )?
            .png,
        );
    }
    // Then, where the datasets differ only in the lacking region's radius, each metric
    // against the radius (the paper's Fig. 4).
    let mut sweeps = Vec::new();
    for s in radius_sweeps(cells) {
        let center = s
            .center
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", ");
        let mut plot = LinePlot::new(
            format!(
                "{} · {} · lacking region around ω = ({center}) · {} (mean ± s.e. over training seeds)",
                s.experiment,
                s.env,
                s.metric.name()
            ),
            "radius r of the lacking region (‖ω − c‖₁ ≤ r · objectives)",
            s.metric.name(),
        );
        if !s.data.is_empty() {
            plot = plot.with_series("behaviour data", s.data.clone());
        }
        for (label, points) in s.methods {
            let (means, errors) = points.iter().map(|&(r, m)| ((r, m.mean), m.se)).unzip();
            plot = plot.with_line(LineSeries::new(label, means).with_errors(errors));
        }
        let stem = format!(
            "{}__{}__lacking-{}__{}-by-radius",
            slug(&s.experiment),
            slug(&s.env),
            slug(&center),
            slug(s.metric.name())
        );
        sweeps.push(
            plot.write(&out.join("figures").join(stem), &plot_options)?
                .png,
        );
    }
    let mut figures = Vec::new();
    for &((_, dataset, label), c) in &medians {
        let r = &c.report;
        let mut plot = ParetoPlot::new(
            format!(
                "{} · {dataset} · {label} (seed {}, median HV)",
                r.setup.env_id, c.record.cell.seed
            ),
            r.setup.objective_names.clone(),
        );
        plot.dataset_front = r.setup.dataset_front.clone();
        plot.true_front = r.setup.optimal.clone();
        plot.evaluated = points(c, 0);
        figures.push(write_plot(&plot, format!("{dataset}__{}", slug(label)))?);
    }
    md += "\n### Every method's front, per dataset\n\n";
    md += "Colour: the method (its training seed of median HV); shape: where the preference lies \
           (circle in the data's range, triangle in a lacking region, square outside); grey: \
           the behaviour data's returns.\n\n";
    let links = |files: &[PathBuf]| -> String {
        files
            .iter()
            .map(|f| {
                let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
                format!("![{name}](figures/{name})\n")
            })
            .collect()
    };
    md += &links(&overviews);
    if !utility_figures.is_empty() {
        md += "\n### Utility per preference, per dataset\n\n";
        md += "U(ω) against ω0 (the tables' U), one line per method: its mean over the \
               training seeds, each seed's the mean over its evaluation seeds. Below 1 the \
               method does worse for ω than the best trajectory of its training data; with \
               three objectives, U is averaged over the preferences that share ω0.\n\n";
        md += &links(&utility_figures);
    }
    if !sweeps.is_empty() {
        md += "\n### Against the lacking region's radius\n\n";
        md += "Datasets of one task that differ only in the radius of their lacking region: \
               each method's mean over its training seeds at every radius (the rows of the \
               tables above) with its standard error as a bar, and on the HV figure the \
               behaviour data's HV.\n\n";
        md += &links(&sweeps);
    }
    md += "\n### Figures, per dataset and method\n\n";
    md += &links(&figures);
    let markdown = out.join("tables.md");
    let csv_path = out.join("tables.csv");
    write_text(&markdown, &md, policy)?;
    write_text(&csv_path, &csv, policy)?;
    overviews.extend(utility_figures);
    overviews.extend(sweeps);
    overviews.extend(figures);
    Ok(WrittenReport {
        markdown,
        csv: csv_path,
        figures: overviews,
    })
}

/// Finished cells for the report's tests.
#[cfg(test)]
pub(crate) mod test_cells {
    use super::FinishedCell;
    use crate::experiment::{Cell, CellRecord};
    use crate::runs::Algorithm;
    use diffmorl_eval::EvalReport;

    /// `report` as the finished cell of the method `label` (trained as BC(P)) on
    /// `dataset` in `experiment`, training seed `seed`.
    pub(crate) fn finished(
        experiment: &str,
        dataset: &str,
        label: &str,
        seed: u64,
        report: EvalReport,
    ) -> FinishedCell {
        FinishedCell {
            record: CellRecord {
                cell: Cell {
                    index: 0,
                    experiment: experiment.into(),
                    dataset: dataset.into(),
                    env: report.setup.env_id.clone(),
                    incomplete: !report.setup.region.lacking.balls.is_empty(),
                    algo: Algorithm::parse("bc").unwrap(),
                    label: label.into(),
                    seed,
                },
                train_steps: 1,
                final_loss: 0.0,
                train_steps_per_sec: 1.0,
                eval_seconds: 1.0,
                hv: report.hv.mean,
                hv_reference: None,
                sp: report.sp.mean,
                dataset: None,
            },
            report,
            dir: std::path::PathBuf::from("unused"),
        }
    }
}
