//! The paper's numbers and claims beside ours: one row per cell of the paper's evaluation,
//! with our mean ± s.e. from the finished cells, the ratio and a one-word verdict.
//!
//! The paper's side is a TOML file typed in from the paper (`docs/results/paper-values.toml`
//! in this repository), each entry naming the table or figure and its row:
//!
//! - `[[value]]`: one row of a paper table for one metric and dataset: the paper's
//!   `mean` and `se` per method of `methods` (in the paper's scale `scale`) and the
//!   behaviour data's value (`data`, HV only). Compared value by value.
//! - `[[claim]]`: a sentence of the paper checked on our cells: `best` (the best mean of
//!   `metric` among `among` is one of `methods`), `near-data` (`methods[0]`'s HV is at least
//!   `1 − tolerance` of the behaviour data's), `not-below` (`methods[0]`'s mean is not
//!   below `among[0]`'s by more than two combined standard errors, in the metric's better
//!   direction) or `stable` (the means over `among` spread by at most `tolerance` of their
//!   mean), or `typed`: a verdict typed in with its `verdict` and `ours` (for results that
//!   are not experiment cells, such as the grid case study).
//!
//! A row whose cells are not there (or whose `experiment` is empty) is "not run". See
//! [`Verdict`] for the thresholds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use diffmorl_eval::MeanSe;
use serde::Deserialize;

use super::table::{best_entries, num};
use super::{FinishedCell, Metric};
use crate::ExperimentError;

/// The paper's values and claims (`docs/results/paper-values.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperValues {
    /// The items (tables, figures) in the order the page shows them; items not named
    /// come after, in the order of the file.
    #[serde(default)]
    pub order: Vec<String>,
    /// Rows of the paper's tables.
    #[serde(default)]
    pub value: Vec<PaperRow>,
    /// Claims of the paper's text and figures.
    #[serde(default)]
    pub claim: Vec<PaperClaim>,
}

/// One row of a paper table: a metric on a dataset, a value per method.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperRow {
    /// The table ("Table 2").
    pub item: String,
    /// Where in the table ("MO-Ant, HV").
    pub row: String,
    /// Our experiment's name (`name` of its TOML); empty where we have none.
    #[serde(default)]
    pub experiment: String,
    /// Our dataset's name in that experiment.
    #[serde(default)]
    pub dataset: String,
    /// The metric, as our tables name it ("HV", "SP", "RM (lacking region)").
    pub metric: String,
    /// The paper's scale of the row (1e6 for "HV (×10⁶)").
    pub scale: f64,
    /// The behaviour data's value in the paper's scale (the "Dataset" column; HV only).
    pub data: Option<f64>,
    /// The methods (our labels), in the paper's column order.
    pub methods: Vec<String>,
    /// Per method, the paper's mean in the paper's scale.
    pub mean: Vec<f64>,
    /// Per method, the paper's standard error in the paper's scale.
    pub se: Vec<f64>,
}

/// A claim of the paper checked on our cells.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperClaim {
    /// The table or figure ("Fig. 4").
    pub item: String,
    /// The paper's words, with the section.
    pub claim: String,
    /// `best`, `near-data`, `not-below`, `stable` or `typed`.
    pub kind: String,
    /// Our experiment's name; empty where we have none.
    #[serde(default)]
    pub experiment: String,
    /// Our dataset's name in that experiment.
    #[serde(default)]
    pub dataset: String,
    /// The metric, as our tables name it.
    #[serde(default)]
    pub metric: String,
    /// The method(s) the claim is about (our labels).
    #[serde(default)]
    pub methods: Vec<String>,
    /// The labels compared (`best`, `stable`; empty: every label of the dataset) or the
    /// one compared with (`not-below`).
    #[serde(default)]
    pub among: Vec<String>,
    /// `near-data` and `stable`: the fraction allowed.
    pub tolerance: Option<f64>,
    /// `typed`: the verdict.
    pub verdict: Option<String>,
    /// `typed`: what we measured, in words.
    pub ours: Option<String>,
    /// `typed`: where our result is (a path relative to the page).
    pub link: Option<String>,
}

/// The one word of a comparison.
///
/// Values: HV and RM are **reproduced** when ours is within two combined standard errors
/// of the paper's or within 2 % (HV) / 20 % (RM) of it, **partly** within 10 % / 100 %;
/// SP depends on the number of evaluated preferences (51 in our cpu cells, 501 or 325 in
/// the paper's), so SP is compared by the method's rank among the row's methods:
/// **reproduced** at the same rank, **partly** one rank away. Claims: see [`PaperClaim`];
/// **partly** where the claim misses by less than two combined standard errors (`best`,
/// `not-below`), by less than 5 × `tolerance` (`near-data`) or 3 × `tolerance` (`stable`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Ours matches the paper's number or claim.
    Reproduced,
    /// Close, not within the bound.
    Partly,
    /// Neither.
    NotReproduced,
    /// No cells.
    NotRun,
}

impl Verdict {
    /// The word on the page.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Partly => "partly",
            Verdict::NotReproduced => "not reproduced",
            Verdict::NotRun => "not run",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [
            Verdict::Reproduced,
            Verdict::Partly,
            Verdict::NotReproduced,
            Verdict::NotRun,
        ]
        .into_iter()
        .find(|v| v.word() == s)
    }
}

/// One row of the comparison page.
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonRow {
    /// Table or figure.
    pub item: String,
    /// What is compared (row, method, metric; or the claim).
    pub what: String,
    /// The paper's number or claim, as printed.
    pub paper: String,
    /// Ours (mean ± s.e. with the budget), or "—".
    pub ours: String,
    /// Our cells (a directory), where there are any.
    pub cells: Option<PathBuf>,
    /// A link typed in with the claim (relative to the page), for results that are not
    /// cells.
    pub link: Option<String>,
    /// Ours over the paper's (values only).
    pub ratio: Option<f64>,
    /// The word.
    pub verdict: Verdict,
}

/// Reads `path` (a [`PaperValues`] TOML file), checking every metric and kind by name.
pub fn read_paper_values(path: &Path) -> Result<PaperValues, ExperimentError> {
    let text = std::fs::read_to_string(path).map_err(ExperimentError::io(path))?;
    let values: PaperValues =
        toml::from_str(&text).map_err(|e| ExperimentError::file(path, one_line(&e)))?;
    let bad = |what: String| Err(ExperimentError::file(path, what));
    for r in &values.value {
        if metric_named(&r.metric).is_none() {
            return bad(format!(
                "value {} {}: unknown metric {:?}",
                r.item, r.row, r.metric
            ));
        }
        if !(r.scale.is_finite() && r.scale > 0.0) {
            return bad(format!(
                "value {} {}: scale must be positive",
                r.item, r.row
            ));
        }
        if r.mean.len() != r.methods.len() || r.se.len() != r.methods.len() {
            return bad(format!(
                "value {} {}: {} methods, {} means and {} standard errors (one each expected)",
                r.item,
                r.row,
                r.methods.len(),
                r.mean.len(),
                r.se.len()
            ));
        }
    }
    for c in &values.claim {
        let needs_metric = c.kind != "typed";
        if needs_metric && metric_named(&c.metric).is_none() {
            return bad(format!(
                "claim {} {:?}: unknown metric {:?}",
                c.item, c.claim, c.metric
            ));
        }
        let ok = match c.kind.as_str() {
            "best" => !c.methods.is_empty(),
            "near-data" => c.methods.len() == 1 && c.tolerance.is_some(),
            "not-below" => c.methods.len() == 1 && c.among.len() == 1,
            "stable" => c.tolerance.is_some(),
            "typed" => c.verdict.as_deref().and_then(Verdict::parse).is_some() && c.ours.is_some(),
            _ => false,
        };
        if !ok {
            return bad(format!(
                "claim {} {:?}: kind {:?} needs: best — methods; near-data — one method and \
                 tolerance; not-below — one method and one among; stable — tolerance; typed — \
                 verdict (reproduced, partly, not reproduced, not run) and ours",
                c.item, c.claim, c.kind
            ));
        }
    }
    Ok(values)
}

fn one_line(e: &toml::de::Error) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

fn metric_named(name: &str) -> Option<Metric> {
    Metric::ALL.into_iter().find(|m| m.name() == name)
}

/// Our cells of one (experiment, dataset), by label.
struct Group<'a> {
    by_label: BTreeMap<&'a str, Vec<&'a FinishedCell>>,
}

impl Group<'_> {
    /// Mean ± s.e. over training seeds of `metric` for `label` (its `n` is the seed count).
    fn metric(&self, label: &str, metric: Metric) -> Option<MeanSe> {
        let cells = self.by_label.get(label)?;
        let values: Vec<f64> = cells.iter().filter_map(|c| metric.of(&c.report)).collect();
        MeanSe::of(&values)
    }

    fn behaviour_hv(&self) -> Option<f64> {
        self.by_label
            .values()
            .flat_map(|cells| cells.iter())
            .map(|c| c.report.hv_dataset)
            .next()
    }

    fn cells_dir(&self, label: &str) -> Option<PathBuf> {
        let c = self.by_label.get(label)?.first()?;
        c.dir.parent().map(Path::to_path_buf)
    }

    /// The dataset's folder of cells (holding one folder per label).
    fn dataset_dir(&self) -> Option<PathBuf> {
        let label = self.by_label.keys().next()?;
        self.cells_dir(label)?.parent().map(Path::to_path_buf)
    }

    /// "8000 steps, 51 prefs, 3 seeds" for `label`.
    fn budget(&self, label: &str) -> String {
        let Some(cells) = self.by_label.get(label) else {
            return String::new();
        };
        let mut steps: Vec<usize> = cells.iter().map(|c| c.record.train_steps).collect();
        steps.sort_unstable();
        steps.dedup();
        let steps = steps
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join("/");
        let prefs = cells.first().map_or(0, |c| c.report.setup.prefs.len());
        format!("{steps} steps, {prefs} prefs, {}", seeds_text(cells.len()))
    }
}

fn groups(cells: &[FinishedCell]) -> BTreeMap<(&str, &str), Group<'_>> {
    let mut out: BTreeMap<(&str, &str), Group> = BTreeMap::new();
    for c in cells {
        let k = &c.record.cell;
        out.entry((k.experiment.as_str(), k.dataset.as_str()))
            .or_insert_with(|| Group {
                by_label: BTreeMap::new(),
            })
            .by_label
            .entry(k.label.as_str())
            .or_default()
            .push(c);
    }
    out
}

/// The number as the paper prints it: in `scale`, three significant digits.
fn scaled(v: f64, scale: f64) -> String {
    let x = v / scale;
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (2 - x.abs().log10().floor() as i64).clamp(0, 6) as usize;
    format!("{x:.digits$}")
}

/// `mean ± se` in `scale`, the standard error with the mean's decimals (as the paper
/// prints them).
fn mean_se_text(m: MeanSe, scale: f64) -> String {
    let mean = scaled(m.mean, scale);
    let decimals = mean.split_once('.').map_or(0, |(_, d)| d.len());
    format!("{mean} ± {:.decimals$}", m.se / scale)
}

/// `mean ± se` of our cells, three significant digits each.
fn ours_text(m: MeanSe) -> String {
    format!("{} ± {}", num(m.mean), num(m.se))
}

fn seeds_text(n: usize) -> String {
    if n == 1 {
        "1 seed".into()
    } else {
        format!("{n} seeds")
    }
}

fn scale_text(scale: f64) -> String {
    if scale == 1.0 {
        String::new()
    } else {
        format!(" (×10^{})", scale.log10().round() as i64)
    }
}

/// Rank (0 = best) of `label` among `entries` by mean in `metric`'s better direction.
fn rank(metric: Metric, entries: &[(String, f64)], label: &str) -> Option<usize> {
    let mine = entries.iter().find(|(l, _)| l == label)?.1;
    Some(
        entries
            .iter()
            .filter(|(_, v)| {
                if metric.higher_is_better() {
                    *v > mine
                } else {
                    *v < mine
                }
            })
            .count(),
    )
}

fn value_verdict(metric: Metric, paper: MeanSe, ours: MeanSe) -> Verdict {
    let tolerance = if metric == Metric::Hv { 0.02 } else { 0.2 };
    let gap = (ours.mean - paper.mean).abs();
    let within_se = gap <= 2.0 * (paper.se.powi(2) + ours.se.powi(2)).sqrt();
    let relative = gap / paper.mean.abs();
    if within_se || relative <= tolerance {
        Verdict::Reproduced
    } else if relative <= 5.0 * tolerance {
        Verdict::Partly
    } else {
        Verdict::NotReproduced
    }
}

/// The comparison rows of `values` against `cells`, in the file's order: the value rows
/// (one per method and the data), then the claims.
pub fn compare_with_paper(values: &PaperValues, cells: &[FinishedCell]) -> Vec<ComparisonRow> {
    let groups = groups(cells);
    let mut rows = Vec::new();
    for r in &values.value {
        let metric = metric_named(&r.metric).expect("checked when read");
        let g = groups.get(&(r.experiment.as_str(), r.dataset.as_str()));
        let unit = scale_text(r.scale);
        if let Some(d) = r.data {
            let ours = g.and_then(Group::behaviour_hv);
            rows.push(ComparisonRow {
                item: r.item.clone(),
                what: format!("{}, dataset{unit}", r.row),
                paper: scaled(d * r.scale, r.scale),
                ours: ours.map_or("—".into(), |v| {
                    format!("{} (our data)", scaled(v, r.scale))
                }),
                cells: g.and_then(Group::dataset_dir),
                link: None,
                ratio: ours.map(|v| v / (d * r.scale)),
                verdict: match ours {
                    None => Verdict::NotRun,
                    Some(v) => value_verdict(
                        Metric::Hv,
                        MeanSe {
                            mean: d * r.scale,
                            se: 0.0,
                            n: 1,
                        },
                        MeanSe {
                            mean: v,
                            se: 0.0,
                            n: 1,
                        },
                    ),
                },
            });
        }
        let paper_means: Vec<(String, f64)> =
            r.methods.iter().cloned().zip(r.mean.clone()).collect();
        let our_means: Vec<(String, f64)> = r
            .methods
            .iter()
            .filter_map(|l| Some((l.clone(), g?.metric(l, metric)?.mean)))
            .collect();
        for ((label, mean), se) in r.methods.iter().zip(&r.mean).zip(&r.se) {
            // The paper's tables are over 3 training seeds.
            let paper = MeanSe {
                mean: mean * r.scale,
                se: se * r.scale,
                n: 3,
            };
            let ours = g.and_then(|g| g.metric(label, metric));
            let (ours_text, verdict, ratio) = match ours {
                None => ("—".to_string(), Verdict::NotRun, None),
                Some(m) => {
                    let budget = g.map(|g| g.budget(label)).unwrap_or_default();
                    let ranks = if metric == Metric::Sp {
                        let p = rank(metric, &paper_means, label);
                        let o = rank(metric, &our_means, label);
                        Some((p, o))
                    } else {
                        None
                    };
                    let verdict = match ranks {
                        Some((Some(p), Some(o))) if our_means.len() == paper_means.len() => {
                            match p.abs_diff(o) {
                                0 => Verdict::Reproduced,
                                1 => Verdict::Partly,
                                _ => Verdict::NotReproduced,
                            }
                        }
                        Some(_) => Verdict::NotRun,
                        None => value_verdict(metric, paper, m),
                    };
                    let rank_text = match ranks {
                        Some((Some(p), Some(o))) => {
                            format!("; rank {} (paper {})", o + 1, p + 1)
                        }
                        _ => String::new(),
                    };
                    (
                        format!("{} ({budget}{rank_text})", mean_se_text(m, r.scale)),
                        verdict,
                        Some(m.mean / paper.mean),
                    )
                }
            };
            rows.push(ComparisonRow {
                item: r.item.clone(),
                what: format!("{}, {label}{unit}", r.row),
                paper: mean_se_text(paper, r.scale),
                ours: ours_text,
                cells: g.and_then(|g| g.cells_dir(label)),
                link: None,
                ratio,
                verdict,
            });
        }
    }
    for c in &values.claim {
        rows.push(check_claim(
            c,
            groups.get(&(c.experiment.as_str(), c.dataset.as_str())),
        ));
    }
    // Stable: within an item, the file's order.
    let position = |item: &str| {
        values
            .order
            .iter()
            .position(|o| o == item)
            .unwrap_or(values.order.len())
    };
    rows.sort_by_key(|r| position(&r.item));
    rows
}

fn check_claim(c: &PaperClaim, g: Option<&Group>) -> ComparisonRow {
    let mut row = ComparisonRow {
        item: c.item.clone(),
        what: if c.dataset.is_empty() {
            c.metric.clone()
        } else {
            format!("{}, {}", c.dataset, c.metric)
        },
        paper: c.claim.clone(),
        ours: "—".into(),
        cells: None,
        link: None,
        ratio: None,
        verdict: Verdict::NotRun,
    };
    if c.kind == "typed" {
        row.what = c.dataset.clone();
        row.ours = c.ours.clone().unwrap_or_default();
        row.link = c.link.clone();
        row.verdict = c
            .verdict
            .as_deref()
            .and_then(Verdict::parse)
            .unwrap_or(Verdict::NotRun);
        return row;
    }
    let Some(g) = g else { return row };
    let metric = metric_named(&c.metric).expect("checked when read");
    let among: Vec<&str> = if c.among.is_empty() {
        g.by_label.keys().copied().collect()
    } else {
        c.among.iter().map(String::as_str).collect()
    };
    let entries: Vec<(&str, MeanSe)> = among
        .iter()
        .filter_map(|l| g.metric(l, metric).map(|m| (*l, m)))
        .collect();
    let seeds = entries.iter().map(|e| e.1.n).min().unwrap_or(0);
    let combined = |a: MeanSe, b: MeanSe| 2.0 * (a.se.powi(2) + b.se.powi(2)).sqrt();
    let better = |a: f64, b: f64| {
        if metric.higher_is_better() {
            a > b
        } else {
            a < b
        }
    };
    row.cells = g.dataset_dir();
    match c.kind.as_str() {
        "best" => {
            if entries.len() < among.len() || entries.is_empty() {
                return row;
            }
            let all: Vec<Option<(MeanSe, usize)>> =
                entries.iter().map(|e| Some((e.1, e.1.n))).collect();
            // The tables' rule: ties share the mark, and an SP of 0 (one point) is never best.
            let best: Vec<usize> = best_entries(metric, &all);
            let claimed = entries
                .iter()
                .enumerate()
                .filter(|(_, e)| c.methods.iter().any(|m| m == e.0))
                .reduce(|a, b| {
                    if better(b.1 .1.mean, a.1 .1.mean) {
                        b
                    } else {
                        a
                    }
                });
            let Some(&top) = best.first() else { return row };
            let top = entries[top];
            row.ours = format!(
                "best: {} {}; {}: {} ({})",
                best.iter()
                    .map(|&i| entries[i].0)
                    .collect::<Vec<_>>()
                    .join(", "),
                ours_text(top.1),
                c.methods.join(" / "),
                claimed.map_or("—".into(), |(_, e)| ours_text(e.1)),
                seeds_text(seeds)
            );
            row.verdict = match claimed {
                Some((i, _)) if best.contains(&i) => Verdict::Reproduced,
                Some((_, e)) if (e.1.mean - top.1.mean).abs() <= combined(e.1, top.1) => {
                    Verdict::Partly
                }
                Some(_) => Verdict::NotReproduced,
                None => Verdict::NotRun,
            };
        }
        "near-data" => {
            let (Some(m), Some(data)) = (g.metric(&c.methods[0], metric), g.behaviour_hv()) else {
                return row;
            };
            let tolerance = c.tolerance.expect("checked when read");
            let ratio = m.mean / data;
            row.ours = format!(
                "{} {} = {ratio:.3} × the data's {} ({})",
                c.methods[0],
                ours_text(m),
                num(data),
                seeds_text(m.n)
            );
            row.ratio = Some(ratio);
            row.verdict = if ratio >= 1.0 - tolerance {
                Verdict::Reproduced
            } else if ratio >= 1.0 - 5.0 * tolerance {
                Verdict::Partly
            } else {
                Verdict::NotReproduced
            };
        }
        "not-below" => {
            let (Some(m), Some(r)) = (
                g.metric(&c.methods[0], metric),
                g.metric(&c.among[0], metric),
            ) else {
                return row;
            };
            row.ours = format!(
                "{} {}, {} {} ({})",
                c.methods[0],
                ours_text(m),
                c.among[0],
                ours_text(r),
                seeds_text(m.n)
            );
            row.ratio = Some(m.mean / r.mean);
            row.verdict = if !better(r.mean, m.mean) {
                Verdict::Reproduced
            } else if (r.mean - m.mean).abs() <= combined(m, r) {
                Verdict::Partly
            } else {
                Verdict::NotReproduced
            };
        }
        "stable" => {
            if entries.len() < among.len() || entries.is_empty() {
                return row;
            }
            let means: Vec<f64> = entries.iter().map(|e| e.1.mean).collect();
            let (lo, hi) = means
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                    (l.min(v), h.max(v))
                });
            let centre = means.iter().sum::<f64>() / means.len() as f64;
            let spread = (hi - lo) / centre.abs();
            let tolerance = c.tolerance.expect("checked when read");
            row.ours = format!(
                "{} to {} over {}: a spread of {:.1} % ({})",
                num(lo),
                num(hi),
                among.join(", "),
                100.0 * spread,
                seeds_text(seeds)
            );
            row.verdict = if spread <= tolerance {
                Verdict::Reproduced
            } else if spread <= 3.0 * tolerance {
                Verdict::Partly
            } else {
                Verdict::NotReproduced
            };
        }
        _ => unreachable!("checked when read"),
    }
    row
}

/// `to` relative to the directory `from` (both made absolute), for links on a page.
fn relative(from: &Path, to: &Path) -> PathBuf {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let (from, to) = (abs(from), abs(to));
    let common = from
        .components()
        .zip(to.components())
        .take_while(|(a, b)| a == b)
        .count();
    let mut out = PathBuf::new();
    for _ in from.components().skip(common) {
        out.push("..");
    }
    for c in to.components().skip(common) {
        out.push(c);
    }
    out
}

/// The page: the rules, a count of the verdicts per item, and one table row per
/// [`ComparisonRow`], each of ours linked to its cells relative to `page_dir`.
pub fn comparison_markdown(rows: &[ComparisonRow], values_file: &Path, page_dir: &Path) -> String {
    let mut md = String::from(
        "# DiffMORL's paper beside this implementation\n\n\
         Every number and claim of the paper's evaluation that we have a cell for, beside ours \
         at the cpu size (mean ± standard error over training seeds, with the budget: training \
         steps, evaluated preferences, seeds). The paper's values are typed in from the paper \
         in ",
    );
    md += &format!(
        "[`{}`]({}), each with its table and row. Regenerate with \
         `diffmorl paper-comparison --values {} --cells docs/results/cells --out \
         docs/results/paper-comparison.md --force`.\n\n",
        values_file.display(),
        relative(page_dir, values_file).display(),
        values_file.display()
    );
    md += "**The words.** HV and RM are *reproduced* within two combined standard errors of the \
           paper's value or within 2 % (HV) / 20 % (RM), *partly* within 10 % / 100 %. SP \
           grows with fewer evaluated preferences (51 in our cells against the paper's 501 or \
           325), so SP compares the method's rank in its row: *reproduced* at the paper's rank, \
           *partly* one rank away. A claim is *reproduced* when it holds on our cells and \
           *partly* when it misses by less than two combined standard errors (for `near-data` \
           and `stable`: by a few times its tolerance). *Not run*: we have no cells for it \
           yet. Our budgets are far below the paper's (8 000–20 000 training steps, 51 \
           preferences), so a value not reproduced is not by itself a failure of the paper; \
           the claims are the fairer test.\n\n";
    // Counts per item.
    let mut counts: Vec<(String, [usize; 4])> = Vec::new();
    for r in rows {
        let i = match counts.iter().position(|(item, _)| *item == r.item) {
            Some(i) => i,
            None => {
                counts.push((r.item.clone(), [0; 4]));
                counts.len() - 1
            }
        };
        counts[i].1[r.verdict as usize] += 1;
    }
    let mut summary = diffmorl_core::markdown::Table::new([
        "item",
        "reproduced",
        "partly",
        "not reproduced",
        "not run",
    ]);
    let mut total = [0; 4];
    for (item, c) in &counts {
        summary.row([
            item.clone(),
            c[0].to_string(),
            c[1].to_string(),
            c[2].to_string(),
            c[3].to_string(),
        ]);
        for (t, v) in total.iter_mut().zip(c) {
            *t += v;
        }
    }
    summary.row([
        "all".to_string(),
        total[0].to_string(),
        total[1].to_string(),
        total[2].to_string(),
        total[3].to_string(),
    ]);
    md += &summary.render();
    md += "\n";
    let mut item = "";
    for r in rows {
        if r.item != item {
            item = &r.item;
            md += &format!(
                "\n## {item}\n\n| cell | paper | ours | ratio | verdict |\n|---|---|---|---|---|\n"
            );
        }
        let ours = match (&r.cells, &r.link) {
            (Some(dir), _) => format!("[{}]({}/)", r.ours, relative(page_dir, dir).display()),
            (None, Some(link)) => format!("[{}]({link})", r.ours),
            (None, None) => r.ours.clone(),
        };
        let cell = |s: &str| s.replace('|', "\\|");
        md += &format!(
            "| {} | {} | {} | {} | {} |\n",
            cell(&r.what),
            cell(&r.paper),
            cell(&ours),
            r.ratio.map_or("—".into(), |x| format!("{x:.2}")),
            r.verdict.word()
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::test_cells::finished;
    use diffmorl_core::PreferenceRegion;
    use diffmorl_eval::report::{build_report, EvalSetup};

    /// A finished MO-LQR-2obj cell of `label` on dataset "d" of experiment "e", its returns
    /// `scale` times the data's front, with its directory `root/cells/d/<label>/seed-<seed>`.
    fn cell(label: &str, seed: u64, scale: f64) -> FinishedCell {
        let prefs: Vec<Vec<f64>> = (0..=10)
            .map(|i| vec![i as f64 / 10.0, 1.0 - i as f64 / 10.0])
            .collect();
        let region = PreferenceRegion {
            pref_min: vec![0.0; 2],
            pref_max: vec![1.0; 2],
            lacking: Default::default(),
        };
        let front: Vec<Vec<f64>> = prefs
            .iter()
            .map(|p| vec![-10.0 * (1.0 - p[0]), -10.0 * (1.0 - p[1])])
            .collect();
        let setup =
            EvalSetup::for_task("MO-LQR-2obj", label, prefs, region, front.clone()).unwrap();
        let returns = front
            .iter()
            .map(|g| g.iter().map(|v| v * scale).collect())
            .collect();
        let report = build_report(setup, vec![(0, returns)]).unwrap();
        let mut c = finished("e", "d", label, seed, report);
        c.dir = PathBuf::from(format!("/r/cells/d/{label}/seed-{seed}"));
        c
    }

    fn hv(c: &FinishedCell) -> f64 {
        Metric::Hv.of(&c.report).unwrap()
    }

    fn values(toml: &str) -> PaperValues {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("values.toml");
        std::fs::write(&path, toml).unwrap();
        read_paper_values(&path).unwrap()
    }

    fn verdicts(rows: &[ComparisonRow]) -> Vec<(String, Verdict)> {
        rows.iter().map(|r| (r.what.clone(), r.verdict)).collect()
    }

    #[test]
    fn values_are_reproduced_near_ours_partly_a_little_further_and_not_run_without_cells() {
        let cells = vec![cell("A", 1, 1.0), cell("A", 2, 1.0), cell("B", 1, 0.5)];
        let (a, b) = (hv(&cells[0]), hv(&cells[2]));
        assert!(a != b);
        let data = cells[0].report.hv_dataset;
        let v = values(&format!(
            r#"
[[value]]
item = "T"
row = "near"
experiment = "e"
dataset = "d"
metric = "HV"
scale = 1e3
data = {}
methods = ["A", "B", "C"]
mean = [{}, {}, 1.0]
se = [0.0, 0.0, 0.0]
"#,
            data / 1e3,
            a * 1.015 / 1e3,
            b * 0.95 / 1e3,
        ));
        let rows = compare_with_paper(&v, &cells);
        assert_eq!(
            verdicts(&rows),
            [
                ("near, dataset (×10^3)".to_string(), Verdict::Reproduced),
                ("near, A (×10^3)".to_string(), Verdict::Reproduced),
                ("near, B (×10^3)".to_string(), Verdict::Partly),
                ("near, C (×10^3)".to_string(), Verdict::NotRun),
            ]
        );
        assert!((rows[1].ratio.unwrap() - 1.0 / 1.015).abs() < 1e-9);
        assert!(
            rows[1].ours.contains("1 steps, 11 prefs, 2 seeds"),
            "{}",
            rows[1].ours
        );
        assert_eq!(rows[1].cells.as_deref(), Some(Path::new("/r/cells/d/A")));
        // 0.8 × ours is more than 10 % away: not reproduced.
        let far = values(&format!(
            "[[value]]\nitem = \"T\"\nrow = \"far\"\nexperiment = \"e\"\ndataset = \"d\"\n\
             metric = \"HV\"\nscale = 1.0\nmethods = [\"A\"]\nmean = [{}]\nse = [0.0]\n",
            a * 0.8
        ));
        assert_eq!(
            compare_with_paper(&far, &cells)[0].verdict,
            Verdict::NotReproduced
        );
    }

    #[test]
    fn sparsity_compares_ranks_not_values() {
        let cells = vec![cell("A", 1, 1.0), cell("B", 1, 2.0), cell("C", 1, 3.0)];
        let sp: Vec<f64> = cells
            .iter()
            .map(|c| Metric::Sp.of(&c.report).unwrap())
            .collect();
        // Our ranks by ascending SP; the paper's numbers are a thousand times smaller but
        // in the same order except that it swaps the first two.
        let mut order: Vec<usize> = (0..3).collect();
        order.sort_by(|&i, &j| sp[i].total_cmp(&sp[j]));
        let mut paper = [0.0; 3];
        for (rank, &i) in order.iter().enumerate() {
            paper[i] = (rank + 1) as f64;
        }
        let (first, second) = (order[0], order[1]);
        paper.swap(first, second);
        let v = values(&format!(
            "[[value]]\nitem = \"T\"\nrow = \"r\"\nexperiment = \"e\"\ndataset = \"d\"\n\
             metric = \"SP\"\nscale = 1.0\nmethods = [\"A\", \"B\", \"C\"]\nmean = [{}, {}, {}]\n\
             se = [0.0, 0.0, 0.0]\n",
            paper[0], paper[1], paper[2]
        ));
        let rows = compare_with_paper(&v, &cells);
        let verdict = |i: usize| rows[i].verdict;
        assert_eq!(verdict(order[2]), Verdict::Reproduced);
        assert_eq!(verdict(first), Verdict::Partly);
        assert_eq!(verdict(second), Verdict::Partly);
    }

    #[test]
    fn claims_hold_miss_or_are_not_run() {
        let cells = vec![cell("A", 1, 1.0), cell("B", 1, 0.5), cell("C", 1, 0.52)];
        let (a, b) = (hv(&cells[0]), hv(&cells[1]));
        let (better, worse) = if a > b { ("A", "B") } else { ("B", "A") };
        let data_ratio = hv(&cells[0]) / cells[0].report.hv_dataset;
        let v = values(&format!(
            r#"
[[claim]]
item = "F"
claim = "the better is best"
kind = "best"
experiment = "e"
dataset = "d"
metric = "HV"
methods = ["{better}"]
among = ["A", "B"]

[[claim]]
item = "F"
claim = "the worse is best"
kind = "best"
experiment = "e"
dataset = "d"
metric = "HV"
methods = ["{worse}"]
among = ["A", "B"]

[[claim]]
item = "F"
claim = "not below"
kind = "not-below"
experiment = "e"
dataset = "d"
metric = "HV"
methods = ["{better}"]
among = ["{worse}"]

[[claim]]
item = "F"
claim = "near the data"
kind = "near-data"
experiment = "e"
dataset = "d"
metric = "HV"
methods = ["A"]
tolerance = {}

[[claim]]
item = "F"
claim = "B and C alike"
kind = "stable"
experiment = "e"
dataset = "d"
metric = "HV"
among = ["B", "C"]
tolerance = 0.5

[[claim]]
item = "F"
claim = "not ours"
kind = "best"
experiment = "elsewhere"
dataset = "d"
metric = "HV"
methods = ["A"]

[[claim]]
item = "G"
claim = "typed"
kind = "typed"
dataset = "grid"
verdict = "partly"
ours = "as measured"
link = "../README.md#x"
"#,
            (1.0 - data_ratio).abs() + 0.01
        ));
        let rows = compare_with_paper(&v, &cells);
        let got: Vec<Verdict> = rows.iter().map(|r| r.verdict).collect();
        assert_eq!(
            got,
            [
                Verdict::Reproduced,
                Verdict::NotReproduced,
                Verdict::Reproduced,
                Verdict::Reproduced,
                Verdict::Reproduced,
                Verdict::NotRun,
                Verdict::Partly,
            ],
            "{rows:#?}"
        );
        assert_eq!(rows[6].link.as_deref(), Some("../README.md#x"));
        assert_eq!(rows[0].cells.as_deref(), Some(Path::new("/r/cells/d")));
    }

    #[test]
    fn the_order_key_orders_the_items() {
        let v = values(
            r#"order = ["Second", "First"]
[[claim]]
item = "First"
claim = "a"
kind = "typed"
verdict = "reproduced"
ours = "x"
[[claim]]
item = "Second"
claim = "b"
kind = "typed"
verdict = "not run"
ours = "y"
"#,
        );
        let rows = compare_with_paper(&v, &[]);
        let items: Vec<&str> = rows.iter().map(|r| r.item.as_str()).collect();
        assert_eq!(items, ["Second", "First"]);
        let md = comparison_markdown(&rows, Path::new("/r/v.toml"), Path::new("/r/docs"));
        assert!(md.contains("| all | 1 | 0 | 0 | 1 |"), "{md}");
        assert!(md.find("## Second").unwrap() < md.find("## First").unwrap());
        assert!(md.contains("(../v.toml)"), "{md}");
    }

    #[test]
    fn bad_files_are_refused_naming_the_file_and_the_entry() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("values.toml");
        for (text, expected) in [
            (
                "[[value]]\nitem = \"T\"\nrow = \"r\"\nmetric = \"HVV\"\nscale = 1.0\nmethods = []\nmean = []\nse = []\n",
                "unknown metric \"HVV\"",
            ),
            (
                "[[value]]\nitem = \"T\"\nrow = \"r\"\nmetric = \"HV\"\nscale = 1.0\nmethods = [\"A\"]\nmean = []\nse = [1.0]\n",
                "1 methods, 0 means and 1 standard errors",
            ),
            (
                "[[claim]]\nitem = \"F\"\nclaim = \"c\"\nkind = \"best\"\nmetric = \"HV\"\n",
                "kind \"best\" needs",
            ),
            (
                "[[claim]]\nitem = \"F\"\nclaim = \"c\"\nkind = \"typed\"\nverdict = \"maybe\"\nours = \"x\"\n",
                "kind \"typed\" needs",
            ),
            ("[[value]]\nitem = \"T\"\nrows = \"r\"\n", "unknown field `rows`"),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = read_paper_values(&path).unwrap_err().to_string();
            assert!(
                e.contains("values.toml") && e.contains(expected) && !e.contains('\n'),
                "{e}"
            );
        }
    }

    #[test]
    fn links_are_relative_to_the_page() {
        assert_eq!(
            relative(
                Path::new("/a/docs/results"),
                Path::new("/a/docs/results/cells/x")
            ),
            Path::new("cells/x")
        );
        assert_eq!(
            relative(
                Path::new("/a/docs/results"),
                Path::new("/a/experiments/v.toml")
            ),
            Path::new("../../experiments/v.toml")
        );
    }
}
