//! Tables and figures from finished experiment cells, in the paper's layout.
//!
//! [`collect_cells`] finds every `cell.json` under the given directories (each next to its
//! `eval/results.json`); [`build_tables`] groups the cells into rows (environment and
//! dataset) and columns (algorithm labels) and summarises each metric over the training
//! seeds as mean ± standard error, marking the best entry of each row and counting the
//! marks per column ("Best Count", as the paper's tables do). [`write_report`] writes the
//! tables as Markdown and CSV and one Pareto-front figure per (dataset, algorithm).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use diffmorl_core::{OverwritePolicy, PreferenceKind};
use diffmorl_eval::{EvalReport, MeanSe};
use diffmorl_plot::{EvaluatedPoint, ParetoPlot, PlotOptions};
use serde::{Deserialize, Serialize};

use crate::experiment::{slug, CellRecord};
use crate::runs::Algorithm;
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
            return Err(ExperimentError::Invalid(format!(
                "{}: not a directory of experiment results",
                root.display()
            )));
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
        // Results written before the preference-following measures existed get them here.
        report
            .score_preference_following()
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

/// A metric of the tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Metric {
    /// Hypervolume (higher is better).
    Hv,
    /// Sparsity (lower is better).
    Sp,
    /// Return Mismatch inside the lacking region (lower is better).
    RmLacking,
    /// Return Mismatch over all preferences (lower is better).
    RmAll,
    /// Spearman(ω_i, G_i) over the preference grid, averaged over objectives (higher is
    /// better: the return follows the preference).
    Spearman,
    /// The same over the preferences inside the data's preference support (in-distribution
    /// and interpolated): following ω where the data shows how to (higher is better).
    SpearmanSupported,
    /// The end preferences' distance to the known optimum as a fraction of the front's
    /// span, averaged over objectives (MO-LQR; lower is better).
    EndDistance,
    /// Mean ‖G_opt − G‖₁ over the grid (MO-LQR; lower is better).
    OptimalDistance,
    /// Mean ‖G_opt − G‖₁ over the preferences inside the lacking region (MO-LQR; lower
    /// is better).
    OptimalDistanceLacking,
}

impl Metric {
    /// All metrics in table order.
    pub const ALL: [Metric; 9] = [
        Metric::Hv,
        Metric::Sp,
        Metric::RmLacking,
        Metric::RmAll,
        Metric::Spearman,
        Metric::SpearmanSupported,
        Metric::EndDistance,
        Metric::OptimalDistance,
        Metric::OptimalDistanceLacking,
    ];

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Hv => "HV",
            Metric::Sp => "SP",
            Metric::RmLacking => "RM (lacking region)",
            Metric::RmAll => "RM (all)",
            Metric::Spearman => "Spearman(ω_i, G_i), mean over objectives",
            Metric::SpearmanSupported => {
                "Spearman(ω_i, G_i) inside the data's preference range, mean over objectives"
            }
            Metric::EndDistance => "end preferences: ‖G − G_opt‖₂ / span, mean over objectives",
            Metric::OptimalDistance => "mean ‖G_opt − G‖₁",
            Metric::OptimalDistanceLacking => "mean ‖G_opt − G‖₁ in the lacking region",
        }
    }

    fn higher_is_better(self) -> bool {
        matches!(
            self,
            Metric::Hv | Metric::Spearman | Metric::SpearmanSupported
        )
    }

    /// The cell's value: the mean over its evaluation seeds.
    pub fn of(self, r: &EvalReport) -> Option<f64> {
        match self {
            Metric::Hv => Some(r.hv.mean),
            Metric::Sp => Some(r.sp.mean),
            Metric::RmLacking => r.rm_interpolation.map(|m| m.mean),
            Metric::RmAll => r.rm_all.map(|m| m.mean),
            Metric::Spearman => r.mean_spearman(),
            Metric::SpearmanSupported => r.mean_spearman_supported(),
            Metric::EndDistance => r.mean_end_distance(),
            Metric::OptimalDistance => r.mean_optimal_distance.map(|m| m.mean),
            Metric::OptimalDistanceLacking => {
                r.mean_optimal_distance_where(PreferenceKind::Interpolation)
            }
        }
    }
}

/// One row of a table: an (environment, dataset) pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Environment id.
    pub env: String,
    /// Dataset name.
    pub dataset: String,
    /// The behaviour data's HV ("B" in the paper's tables).
    pub behaviour_hv: f64,
    /// Per column (same order as [`Table::columns`]): mean ± s.e. over seeds, and the seed count.
    pub entries: Vec<Option<(MeanSe, usize)>>,
    /// Indices of the best entries (several when tied).
    pub best: Vec<usize>,
}

/// A table of one metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// The metric.
    pub metric: Metric,
    /// Column labels (algorithms).
    pub columns: Vec<String>,
    /// Rows.
    pub rows: Vec<Row>,
    /// Per column, the number of rows it is best in.
    pub best_count: Vec<usize>,
}

/// Column order: the paper's (baselines, then DiffMORL), labels of the same algorithm
/// together in order of appearance.
fn column_order(cells: &[FinishedCell]) -> Vec<String> {
    let mut cols: Vec<(usize, usize, String)> = Vec::new();
    for (i, c) in cells.iter().enumerate() {
        if cols.iter().any(|(_, _, l)| *l == c.record.cell.label) {
            continue;
        }
        let rank = Algorithm::all()
            .position(|a| a == c.record.cell.algo)
            .unwrap_or(usize::MAX);
        cols.push((rank, i, c.record.cell.label.clone()));
    }
    cols.sort();
    cols.into_iter().map(|(_, _, l)| l).collect()
}

/// The best entries of a row (several when their means tie). A sparsity of 0 is a front of
/// one point, not a dense one: the paper omits such entries, so they are never the best.
fn best_entries(metric: Metric, entries: &[Option<(MeanSe, usize)>]) -> Vec<usize> {
    let values: Vec<(usize, f64)> = entries
        .iter()
        .enumerate()
        .filter_map(|(i, e)| e.map(|(m, _)| (i, m.mean)))
        .filter(|(_, v)| v.is_finite())
        .filter(|(_, v)| !(metric == Metric::Sp && *v == 0.0))
        .collect();
    let top = values
        .iter()
        .map(|&(_, v)| v)
        .reduce(if metric.higher_is_better() {
            f64::max
        } else {
            f64::min
        });
    match top {
        Some(t) => values
            .iter()
            .filter(|&&(_, v)| (v - t).abs() <= 1e-12 * t.abs().max(1e-300))
            .map(|&(i, _)| i)
            .collect(),
        None => Vec::new(),
    }
}

/// The tables of every metric that some cell has.
pub fn build_tables(cells: &[FinishedCell]) -> Vec<Table> {
    let columns = column_order(cells);
    let mut row_keys: Vec<(String, String)> = Vec::new();
    for c in cells {
        let k = (c.record.cell.env.clone(), c.record.cell.dataset.clone());
        if !row_keys.contains(&k) {
            row_keys.push(k);
        }
    }
    let mut tables = Vec::new();
    for metric in Metric::ALL {
        let mut rows = Vec::new();
        let mut any = false;
        for (env, dataset) in &row_keys {
            let in_row: Vec<&FinishedCell> = cells
                .iter()
                .filter(|c| &c.record.cell.env == env && &c.record.cell.dataset == dataset)
                .collect();
            let entries: Vec<Option<(MeanSe, usize)>> = columns
                .iter()
                .map(|col| {
                    let values: Vec<f64> = in_row
                        .iter()
                        .filter(|c| &c.record.cell.label == col)
                        .filter_map(|c| metric.of(&c.report))
                        .collect();
                    MeanSe::of(&values).map(|m| (m, values.len()))
                })
                .collect();
            any |= entries.iter().any(Option::is_some);
            let best = best_entries(metric, &entries);
            rows.push(Row {
                env: env.clone(),
                dataset: dataset.clone(),
                behaviour_hv: in_row[0].report.hv_dataset,
                entries,
                best,
            });
        }
        if !any {
            continue;
        }
        let mut best_count = vec![0; columns.len()];
        for r in &rows {
            for &b in &r.best {
                best_count[b] += 1;
            }
        }
        tables.push(Table {
            metric,
            columns: columns.clone(),
            rows,
            best_count,
        });
    }
    tables
}

/// `v` with 3 significant digits (scientific beyond 1e4 or below 1e-2, as HV and SP span
/// many orders of magnitude across tasks).
fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        format!("{v}")
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        let decimals = (2 - v.abs().log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    }
}

impl Table {
    /// The table as Markdown: best entry per row in bold, a "Best Count" row last.
    pub fn to_markdown(&self) -> String {
        let hv = self.metric == Metric::Hv;
        let mut header = vec!["Env".to_string(), "Dataset".to_string()];
        if hv {
            header.push("B".into());
        }
        header.extend(self.columns.iter().cloned());
        let mut table = diffmorl_core::markdown::Table::new(header);
        for r in &self.rows {
            let mut row = vec![r.env.clone(), r.dataset.clone()];
            if hv {
                row.push(num(r.behaviour_hv));
            }
            for (i, e) in r.entries.iter().enumerate() {
                row.push(match e {
                    Some((m, n)) => {
                        // One seed has no standard error: say so instead of printing ± 0.
                        let t = if *n < 2 {
                            format!("{} (1 seed)", num(m.mean))
                        } else {
                            format!("{} ± {}", num(m.mean), num(m.se))
                        };
                        if r.best.contains(&i) {
                            format!("**{t}**")
                        } else {
                            t
                        }
                    }
                    None => "–".into(),
                });
            }
            table.row(row);
        }
        let mut best = vec!["Best Count".to_string(), String::new()];
        if hv {
            best.push(String::new());
        }
        best.extend(self.best_count.iter().map(|c| c.to_string()));
        table.row(best);
        format!(
            "### {} ({})\n\n{table}",
            self.metric.name(),
            if self.metric.higher_is_better() {
                "higher is better"
            } else {
                "lower is better"
            },
        )
    }

    /// The table in long CSV form: `env,dataset,algorithm,metric,mean,se,seeds,best`.
    pub fn to_csv_rows(&self) -> String {
        let mut s = String::new();
        for r in &self.rows {
            for (i, e) in r.entries.iter().enumerate() {
                if let Some((m, n)) = e {
                    s += &format!(
                        "{},{},{},{},{},{},{},{}\n",
                        r.env,
                        r.dataset,
                        self.columns[i],
                        self.metric.name(),
                        m.mean,
                        m.se,
                        n,
                        r.best.contains(&i)
                    );
                }
            }
        }
        s
    }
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
    /// The figures' PNG files.
    pub figures: Vec<PathBuf>,
}

/// Writes `tables.md`, `tables.csv` and `figures/<dataset>__<label>.{png,svg}` (the
/// cell of median HV among the seeds) into `out`. Refuses to replace files unless
/// `force`.
pub fn write_report(
    cells: &[FinishedCell],
    out: &Path,
    force: bool,
) -> Result<WrittenReport, ExperimentError> {
    if cells.is_empty() {
        return Err(ExperimentError::Invalid(
            "no finished cells (no cell.json) under the given directories".into(),
        ));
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
         B is the behaviour data's HV.\n\n",
        experiments.into_iter().collect::<Vec<_>>().join(", "),
        cells.len()
    );
    let mut csv = String::from("env,dataset,algorithm,metric,mean,se,seeds,best\n");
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
    let mut figures = Vec::new();
    for ((_, dataset, label), g) in &groups {
        let mut by_hv = g.clone();
        by_hv.sort_by(|a, b| a.report.hv.mean.total_cmp(&b.report.hv.mean));
        let c = by_hv[by_hv.len() / 2];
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
        plot.evaluated = r
            .mean_returns()
            .into_iter()
            .zip(&r.kinds)
            .map(|(v, &k)| EvaluatedPoint::new(v, k))
            .collect();
        let stem = out
            .join("figures")
            .join(format!("{dataset}__{}", slug(label)));
        let written = plot.write(
            &stem,
            &PlotOptions {
                overwrite: policy,
                ..Default::default()
            },
        )?;
        figures.push(written.png);
    }
    md += "\n### Figures\n\n";
    for f in &figures {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        md += &format!("![{name}](figures/{name})\n");
    }
    let markdown = out.join("tables.md");
    let csv_path = out.join("tables.csv");
    write_text(&markdown, &md, policy)?;
    write_text(&csv_path, &csv, policy)?;
    Ok(WrittenReport {
        markdown,
        csv: csv_path,
        figures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_entries_share_ties_and_skip_one_point_fronts() {
        let e = |v: f64| Some((MeanSe::of(&[v]).unwrap(), 1));
        let row = [e(2.0), None, e(5.0), e(5.0), e(0.0)];
        assert_eq!(best_entries(Metric::Hv, &row), vec![2, 3]);
        // SP: lower is better, but 0 (one point) does not count.
        assert_eq!(best_entries(Metric::Sp, &row), vec![0]);
        assert_eq!(best_entries(Metric::RmAll, &row), vec![4]);
        assert!(best_entries(Metric::Sp, &[e(0.0), None]).is_empty());
    }

    #[test]
    fn a_single_seed_shows_no_standard_error() {
        let entry = |values: &[f64]| Some((MeanSe::of(values).unwrap(), values.len()));
        let table = Table {
            metric: Metric::Sp,
            columns: vec!["BC(P)".into(), "DiffMORL".into()],
            rows: vec![Row {
                env: "MO-LQR".into(),
                dataset: "d".into(),
                behaviour_hv: 1.0,
                entries: vec![entry(&[2.0]), entry(&[1.0, 3.0])],
                best: vec![0],
            }],
            best_count: vec![1, 0],
        };
        let md = table.to_markdown();
        assert!(md.contains("| **2.00 (1 seed)** | 2.00 ± 1.00 |"), "{md}");
    }

    #[test]
    fn numbers_keep_three_significant_digits() {
        assert_eq!(num(360.323), "360");
        assert_eq!(num(15.449), "15.4");
        assert_eq!(num(0.023), "0.0230");
        assert_eq!(num(4.2577e4), "4.26e4");
        assert_eq!(num(7.76e-3), "7.76e-3");
        assert_eq!(num(0.0), "0");
    }
}
