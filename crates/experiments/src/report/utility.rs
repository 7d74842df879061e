//! The utility U(ω) of every evaluated preference against the preference, per dataset: where
//! along the preference simplex each method falls short of its training data's best
//! trajectory (see [`diffmorl_eval::report`] for U).
//!
//! [`utility_by_preference`] gives, per (environment, dataset), one curve per method: at
//! every ω0 of the evaluated grid, the mean U over the method's training seeds, each seed's
//! value being its mean over the evaluation seeds (and, with three or more objectives, over
//! the grid preferences that share that ω0). Cells written before U existed get it from
//! their returns when read ([`super::collect_cells`]).

use std::collections::BTreeMap;

use super::FinishedCell;

/// U against ω0 for the cells of one (environment, dataset).
#[derive(Debug, Clone, PartialEq)]
pub struct UtilityByPreference {
    /// Environment id.
    pub env: String,
    /// Dataset name.
    pub dataset: String,
    /// The objective names (of the first cell), for the axis.
    pub objective_names: Vec<String>,
    /// Whether a grid value of ω0 stands for several preferences (three or more
    /// objectives), whose U is averaged.
    pub averaged_over_other_weights: bool,
    /// One curve per method label, in the tables' column order: (ω0, mean U over the
    /// training seeds), ascending in ω0. An ω0 where no seed of the method has U
    /// defined is left out; a method without any U is left out entirely.
    pub methods: Vec<(String, Vec<(f64, f64)>)>,
}

/// Per ω0 (keyed by its bits; grid values are exact), the mean of a cell's defined U over
/// its evaluation seeds and the preferences with that ω0.
fn cell_curve(c: &FinishedCell) -> BTreeMap<u64, f64> {
    let prefs = &c.report.setup.prefs;
    let mut sums: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
    for s in &c.report.seeds {
        let Some(u) = &s.utility else { continue };
        for (p, u) in prefs.iter().zip(u) {
            if let (Some(&w0), Some(u)) = (p.first(), u) {
                // `+ 0.0` makes −0.0 and 0.0 one key.
                let e = sums.entry((w0 + 0.0).to_bits()).or_default();
                e.0 += u;
                e.1 += 1;
            }
        }
    }
    sums.into_iter()
        .map(|(k, (sum, n))| (k, sum / n as f64))
        .collect()
}

/// Every (environment, dataset) of `cells` with its U-against-ω0 curve per method, in
/// order of first appearance; datasets where no cell has U are left out. At every ω0 of
/// the grid a method's value is the mean over its training seeds of each seed's mean over
/// its evaluation seeds (and, with three or more objectives, over the preferences sharing
/// that ω0) of the utility against the training data's front.
pub fn utility_by_preference(cells: &[FinishedCell]) -> Vec<UtilityByPreference> {
    let columns = super::table::column_order(cells);
    let mut datasets: Vec<(&str, &str)> = Vec::new();
    for c in cells {
        let k = (c.record.cell.env.as_str(), c.record.cell.dataset.as_str());
        if !datasets.contains(&k) {
            datasets.push(k);
        }
    }
    let mut out = Vec::new();
    for (env, dataset) in datasets {
        let in_row: Vec<&FinishedCell> = cells
            .iter()
            .filter(|c| c.record.cell.env == env && c.record.cell.dataset == dataset)
            .collect();
        let methods: Vec<(String, Vec<(f64, f64)>)> = columns
            .iter()
            .filter_map(|label| {
                // ω0 → the training seeds' values there.
                let mut by_w0: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
                for c in in_row.iter().filter(|c| &c.record.cell.label == label) {
                    for (k, u) in cell_curve(c) {
                        by_w0.entry(k).or_default().push(u);
                    }
                }
                let mut points: Vec<(f64, f64)> = by_w0
                    .into_iter()
                    .map(|(k, v)| (f64::from_bits(k), v.iter().sum::<f64>() / v.len() as f64))
                    .collect();
                // Bits order positive floats as numbers do, but not across signs.
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                (!points.is_empty()).then(|| (label.clone(), points))
            })
            .collect();
        if methods.is_empty() {
            continue;
        }
        let setup = &in_row[0].report.setup;
        out.push(UtilityByPreference {
            env: env.to_string(),
            dataset: dataset.to_string(),
            objective_names: setup.objective_names.clone(),
            averaged_over_other_weights: setup.prefs.first().is_some_and(|p| p.len() > 2),
            methods,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::test_cells::finished;
    use crate::report::{build_tables, collect_cells, write_report, Metric};
    use diffmorl_core::PreferenceRegion;
    use diffmorl_eval::report::{build_report, EvalSetup};

    /// A cell of `label` on dataset "d" whose training data's front is the single point
    /// (2, 2) for two objectives ((1, 1, 1) for three): U(ω) = ω · G / 2 (or ω · G). One
    /// entry of `runs` per evaluation seed.
    fn cell(label: &str, seed: u64, prefs: &[Vec<f64>], runs: Vec<Vec<Vec<f64>>>) -> FinishedCell {
        let d = prefs[0].len();
        let setup = EvalSetup {
            env_id: "toy".into(),
            agent: label.into(),
            objective_names: (0..d).map(|i| format!("obj{i}")).collect(),
            region: PreferenceRegion {
                pref_min: vec![0.0; d],
                pref_max: vec![1.0; d],
                lacking: Default::default(),
            },
            prefs: prefs.to_vec(),
            hv_reference: vec![0.0; d],
            rm_reference_name: None,
            rm_reference_prefs: Vec::new(),
            rm_reference_returns: Vec::new(),
            optimal: None,
            dataset_front: vec![vec![if d == 2 { 2.0 } else { 1.0 }; d]],
            rm_reference_front: None,
            settings: serde_json::json!({}),
            train_steps: None,
        };
        let runs = runs
            .into_iter()
            .enumerate()
            .map(|(i, r)| (i as u64, r))
            .collect();
        finished(
            "utility",
            "d",
            label,
            seed,
            build_report(setup, runs).unwrap(),
        )
    }

    fn v(rows: &[[f64; 2]]) -> Vec<Vec<f64>> {
        rows.iter().map(|r| r.to_vec()).collect()
    }

    /// Method A: two training seeds (the second with two evaluation seeds), B: one.
    fn two_methods() -> Vec<FinishedCell> {
        let prefs = v(&[[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]);
        vec![
            // U = 1, 0.5, 1.
            cell(
                "A",
                1,
                &prefs,
                vec![v(&[[0.0, 2.0], [1.0, 1.0], [2.0, 0.0]])],
            ),
            // U = 1, 1, 1 and 0, 0, 1: per ω0 0.5, 0.5, 1.
            cell(
                "A",
                2,
                &prefs,
                vec![
                    v(&[[0.0, 2.0], [2.0, 2.0], [2.0, 0.0]]),
                    v(&[[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]]),
                ],
            ),
            // U = 2, 0, 2: beyond the data at the ends, nothing in the middle.
            cell(
                "B",
                1,
                &prefs,
                vec![v(&[[0.0, 4.0], [0.0, 0.0], [4.0, 0.0]])],
            ),
        ]
    }

    #[test]
    fn curves_average_evaluation_then_training_seeds_per_w0() {
        let curves = utility_by_preference(&two_methods());
        assert_eq!(curves.len(), 1);
        let u = &curves[0];
        assert_eq!((u.env.as_str(), u.dataset.as_str()), ("toy", "d"));
        assert!(!u.averaged_over_other_weights);
        assert_eq!(
            u.methods,
            vec![
                (
                    "A".to_string(),
                    vec![
                        (0.0, (1.0 + 0.5) / 2.0),
                        (0.5, (0.5 + 0.5) / 2.0),
                        (1.0, 1.0)
                    ]
                ),
                ("B".to_string(), vec![(0.0, 2.0), (0.5, 0.0), (1.0, 2.0)]),
            ]
        );
    }

    #[test]
    fn three_objectives_average_the_preferences_sharing_w0() {
        let prefs = vec![
            vec![0.0, 0.0, 1.0],
            vec![0.0, 1.0, 0.0],
            vec![1.0, 0.0, 0.0],
            vec![0.5, 0.5, 0.0],
        ];
        // Against (1, 1, 1): U = 1, 0.5, 0.2, 1.
        let returns = vec![
            vec![0.0, 0.0, 1.0],
            vec![0.0, 0.5, 0.0],
            vec![0.2, 0.0, 0.0],
            vec![1.0, 1.0, 0.0],
        ];
        let curves = utility_by_preference(&[cell("A", 1, &prefs, vec![returns])]);
        assert!(curves[0].averaged_over_other_weights);
        assert_eq!(
            curves[0].methods[0].1,
            vec![(0.0, 0.75), (0.5, 1.0), (1.0, 0.2)]
        );
    }

    #[test]
    fn tables_of_p10_and_mean_utility() {
        let cells = two_methods();
        let tables = build_tables(&cells);
        let table = |m: Metric| tables.iter().find(|t| t.metric == m).unwrap();
        let p10 = table(Metric::UtilityP10);
        assert_eq!(p10.columns, ["A", "B"]);
        let row = &p10.rows[0];
        assert_eq!(row.reference.as_deref(), Some("data's front"));
        // A: p10 of (1, 0.5, 1) is 0.6; of (1, 1, 1) and (0, 0, 1) 1 and 0 → 0.5.
        let (a, n) = row.entries[0].unwrap();
        assert_eq!(n, 2);
        assert!(
            (a.mean - 0.55).abs() < 1e-12 && (a.se - 0.05).abs() < 1e-12,
            "{a:?}"
        );
        // B: p10 of (0, 2, 2) is 0.4; A is best.
        assert!((row.entries[1].unwrap().0.mean - 0.4).abs() < 1e-12);
        assert_eq!(row.best, vec![0]);
        let md = p10.to_markdown();
        assert!(
            md.starts_with(
                "### utility at the worst 10 % of preferences (p10 of U) (higher is better)"
            ) && md.contains("| reference front |")
                && md.contains("| **0.550 ± 0.0500** | 0.400 (1 seed) |"),
            "{md}"
        );
        // Mean U: A (2.5/3 and (1 + 1/3)/2) 0.75, B 4/3: B is best.
        let mean = table(Metric::UtilityMean);
        let row = &mean.rows[0];
        assert!((row.entries[0].unwrap().0.mean - 0.75).abs() < 1e-12);
        assert!((row.entries[1].unwrap().0.mean - 4.0 / 3.0).abs() < 1e-12);
        assert_eq!(row.best, vec![1]);
    }

    #[test]
    fn the_report_draws_utility_against_w0_per_dataset() {
        let out = tempfile::tempdir().unwrap();
        let written = write_report(&two_methods(), out.path(), false).unwrap();
        let md = std::fs::read_to_string(&written.markdown).unwrap();
        assert!(
            md.contains("### Utility per preference, per dataset"),
            "{md}"
        );
        assert!(
            md.contains("### utility at the worst 10 % of preferences"),
            "{md}"
        );
        assert!(md.contains("### mean utility U"), "{md}");
        let png = out.path().join("figures/d__utility-by-w0.png");
        assert!(png.is_file());
        assert!(md.contains("(figures/d__utility-by-w0.png)"), "{md}");
        // After the every-method figure, before those per method.
        assert_eq!(written.figures[1], png);
        let svg = std::fs::read_to_string(out.path().join("figures/d__utility-by-w0.svg")).unwrap();
        assert!(
            svg.contains(">\nA\n</text>") && svg.contains(">\nB\n</text>"),
            "both methods in the legend"
        );
        let csv = std::fs::read_to_string(&written.csv).unwrap();
        assert!(
            csv.contains("toy,d,A,utility at the worst 10 % of preferences (p10 of U),0.5"),
            "{csv}"
        );
    }

    #[test]
    fn cells_written_before_the_utility_get_it_when_read() {
        let dir = tempfile::tempdir().unwrap();
        let fresh = &two_methods()[0];
        let cell_dir = dir.path().join("cells/d/a/seed-1");
        std::fs::create_dir_all(cell_dir.join("eval")).unwrap();
        std::fs::write(
            cell_dir.join("cell.json"),
            serde_json::to_vec(&fresh.record).unwrap(),
        )
        .unwrap();
        // The results file as written before U and MUL existed.
        let mut json = serde_json::to_value(&fresh.report).unwrap();
        for k in ["utility", "mul", "utility_reference"] {
            json.as_object_mut().unwrap().remove(k).unwrap();
        }
        for k in ["utility", "utility_summary", "mul"] {
            json["seeds"][0].as_object_mut().unwrap().remove(k).unwrap();
        }
        std::fs::write(
            cell_dir.join("eval/results.json"),
            serde_json::to_vec(&json).unwrap(),
        )
        .unwrap();
        let cells = collect_cells(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!(cells.len(), 1);
        let read = &cells[0].report;
        assert_eq!(read.seeds[0].utility, fresh.report.seeds[0].utility);
        assert_eq!(read.utility, fresh.report.utility);
        assert_eq!(read.mul, fresh.report.mul);
        assert!(read.utility.is_some());
        assert_eq!(utility_by_preference(&cells)[0].methods[0].1.len(), 3);
    }
}
