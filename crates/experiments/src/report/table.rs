//! The paper's tables from finished cells: rows (environment and dataset) × columns
//! (algorithm labels), mean ± standard error over the training seeds, the best entry of
//! each row marked and counted per column ("Best Count").

use diffmorl_eval::report::{IgdReference, UtilityReference};
use diffmorl_eval::EvalReport;

use diffmorl_core::PreferenceKind;
use diffmorl_eval::MeanSe;
use serde::{Deserialize, Serialize};

use super::FinishedCell;
use crate::runs::Algorithm;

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
    /// Expected utility over the evaluated preferences as weights (morl-baselines' EUM;
    /// higher is better).
    Eum,
    /// Distinct non-dominated returns (morl-baselines' cardinality; higher is better).
    Cardinality,
    /// IGD against the exact front where known (MO-LQR), else against the training
    /// data's front (lower is better).
    Igd,
    /// The 10th percentile over the evaluated preferences of the utility U(ω) against the
    /// training data's front (see [`diffmorl_eval::report`]): how close to the data's best
    /// trajectory the method comes at its worst 10 % of preferences (higher is better).
    UtilityP10,
    /// The mean over the evaluated preferences of U(ω) against the training data's front
    /// (higher is better).
    UtilityMean,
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
    pub const ALL: [Metric; 14] = [
        Metric::Hv,
        Metric::Sp,
        Metric::RmLacking,
        Metric::RmAll,
        Metric::Eum,
        Metric::Cardinality,
        Metric::Igd,
        Metric::UtilityP10,
        Metric::UtilityMean,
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
            Metric::Eum => "EUM",
            Metric::Cardinality => "cardinality",
            Metric::Igd => "IGD",
            Metric::UtilityP10 => "utility at the worst 10 % of preferences (p10 of U)",
            Metric::UtilityMean => "mean utility U",
            Metric::Spearman => "Spearman(ω_i, G_i), mean over objectives",
            Metric::SpearmanSupported => {
                "Spearman(ω_i, G_i) inside the data's preference range, mean over objectives"
            }
            Metric::EndDistance => "end preferences: ‖G − G_opt‖₂ / span, mean over objectives",
            Metric::OptimalDistance => "mean ‖G_opt − G‖₁",
            Metric::OptimalDistanceLacking => "mean ‖G_opt − G‖₁ in the lacking region",
        }
    }

    /// Whether a higher value is better.
    pub fn higher_is_better(self) -> bool {
        matches!(
            self,
            Metric::Hv
                | Metric::Eum
                | Metric::Cardinality
                | Metric::UtilityP10
                | Metric::UtilityMean
                | Metric::Spearman
                | Metric::SpearmanSupported
        )
    }

    /// What the metric was computed against in `r`, for the metrics that depend on a
    /// choice: the HV reference point, the number of EUM weights, the IGD and utility
    /// reference fronts.
    pub fn reference(self, r: &EvalReport) -> Option<String> {
        match self {
            Metric::Hv => Some(format!(
                "[{}]",
                r.setup
                    .hv_reference
                    .iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            Metric::Eum => r.eum_weights.map(|n| format!("{n} preferences")),
            Metric::Igd => r.igd_reference.map(|f| {
                match f {
                    IgdReference::OptimalFront => "exact front",
                    IgdReference::DatasetFront => "data's front",
                }
                .to_string()
            }),
            Metric::UtilityP10 | Metric::UtilityMean => r.utility_reference.map(|f| {
                match f {
                    UtilityReference::DatasetFront => "data's front",
                    UtilityReference::CompleteDatasetFront => "complete data's front",
                }
                .to_string()
            }),
            _ => None,
        }
    }

    /// The header of the [`Self::reference`] column.
    fn reference_header(self) -> &'static str {
        match self {
            Metric::Hv => "HV reference",
            Metric::Eum => "weights",
            _ => "reference front",
        }
    }

    /// The cell's value: the mean over its evaluation seeds.
    pub fn of(self, r: &EvalReport) -> Option<f64> {
        match self {
            Metric::Hv => Some(r.hv.mean),
            Metric::Sp => Some(r.sp.mean),
            Metric::RmLacking => r.rm_interpolation.map(|m| m.mean),
            Metric::RmAll => r.rm_all.map(|m| m.mean),
            Metric::Eum => r.eum.map(|m| m.mean),
            Metric::Cardinality => r.cardinality.map(|m| m.mean),
            Metric::Igd => r.igd.map(|m| m.mean),
            Metric::UtilityP10 => r.utility.map(|u| u.p10.mean),
            Metric::UtilityMean => r.utility.map(|u| u.mean.mean),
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
    /// What the row's values were computed against ([`Metric::reference`]; distinct
    /// ones joined by "; " should the row's cells differ), `None` for metrics without a
    /// choice.
    pub reference: Option<String>,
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
pub(super) fn column_order(cells: &[FinishedCell]) -> Vec<String> {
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
pub(super) fn best_entries(metric: Metric, entries: &[Option<(MeanSe, usize)>]) -> Vec<usize> {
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
            let mut references: Vec<String> = Vec::new();
            for r in in_row.iter().filter_map(|c| metric.reference(&c.report)) {
                if !references.contains(&r) {
                    references.push(r);
                }
            }
            rows.push(Row {
                env: env.clone(),
                dataset: dataset.clone(),
                behaviour_hv: in_row[0].report.hv_dataset,
                reference: (!references.is_empty()).then(|| references.join("; ")),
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
/// `text` as one CSV field (RFC 4180): quoted, with its quotes doubled, where it holds a
/// comma, a quote or a line break (metric names such as "Spearman(ω_i, G_i), …" do).
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// A number with three significant digits (exponent notation outside [0.01, 10⁴)).
pub(super) fn num(v: f64) -> String {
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
        let with_reference = self.rows.iter().any(|r| r.reference.is_some());
        let mut header = vec!["Env".to_string(), "Dataset".to_string()];
        if with_reference {
            header.push(self.metric.reference_header().to_string());
        }
        if hv {
            header.push("B".into());
        }
        header.extend(self.columns.iter().cloned());
        let mut table = diffmorl_core::markdown::Table::new(header);
        for r in &self.rows {
            let mut row = vec![r.env.clone(), r.dataset.clone()];
            if with_reference {
                row.push(r.reference.clone().unwrap_or_else(|| "–".into()));
            }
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
        if with_reference {
            best.push(String::new());
        }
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

    /// The table in long CSV form: `env,dataset,algorithm,metric,mean,se,seeds,best,reference`
    /// (`reference`: [`Row::reference`] in double quotes, empty for metrics without one).
    pub fn to_csv_rows(&self) -> String {
        let mut s = String::new();
        for r in &self.rows {
            let reference = r.reference.as_deref().map_or(String::new(), csv_field);
            for (i, e) in r.entries.iter().enumerate() {
                if let Some((m, n)) = e {
                    s += &format!(
                        "{},{},{},{},{},{},{},{},{reference}\n",
                        csv_field(&r.env),
                        csv_field(&r.dataset),
                        csv_field(&self.columns[i]),
                        csv_field(self.metric.name()),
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
                reference: None,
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

    /// Splits one CSV line (RFC 4180 quoting) into its fields.
    fn csv_fields(line: &str) -> Vec<String> {
        let (mut fields, mut field, mut quoted) = (Vec::new(), String::new(), false);
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match (c, quoted) {
                ('"', true) if chars.peek() == Some(&'"') => {
                    field.push('"');
                    chars.next();
                }
                ('"', _) => quoted = !quoted,
                (',', false) => fields.push(std::mem::take(&mut field)),
                (c, _) => field.push(c),
            }
        }
        fields.push(field);
        fields
    }

    /// Every row of tables.csv has its nine fields, whatever commas or quotes the metric
    /// name, the labels and the reference hold (the Spearman metrics' names have commas).
    #[test]
    fn csv_rows_quote_fields_with_commas_and_quotes() {
        let entry = Some((MeanSe::of(&[0.5]).unwrap(), 1));
        let table = Table {
            metric: Metric::Spearman,
            columns: vec!["b'=32, \"x\"".into()],
            rows: vec![Row {
                env: "MO-LQR".into(),
                dataset: "d,1".into(),
                behaviour_hv: 1.0,
                reference: Some("[0, 0]".into()),
                entries: vec![entry],
                best: vec![0],
            }],
            best_count: vec![1],
        };
        let csv = table.to_csv_rows();
        let fields = csv_fields(csv.trim_end());
        assert_eq!(
            fields,
            [
                "MO-LQR",
                "d,1",
                "b'=32, \"x\"",
                Metric::Spearman.name(),
                "0.5",
                "0",
                "1",
                "true",
                "[0, 0]"
            ],
            "{csv}"
        );
    }
}
