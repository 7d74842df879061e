//! The results files committed under docs/results/cells, written before EUM, cardinality,
//! IGD, MUL and the utility per preference existed, still load: the report computes the
//! new indicators from the returns they hold, and their tables appear.

use std::path::{Path, PathBuf};

use diffmorl_eval::report::{IgdReference, UtilityReference};
use diffmorl_eval::EvalReport;
use diffmorl_experiments::report::{build_tables, collect_cells, Metric};

fn committed_cells() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/results/cells");
    dir.is_dir().then_some(dir)
}

fn results_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            results_files(&p, out);
        } else if p.file_name().is_some_and(|n| n == "results.json") {
            out.push(p);
        }
    }
}

#[test]
fn committed_results_load_and_get_the_new_indicators() {
    let Some(dir) = committed_cells() else {
        eprintln!("SKIPPED: no docs/results/cells in this checkout");
        return;
    };
    let mut files = Vec::new();
    results_files(&dir, &mut files);
    assert!(!files.is_empty());
    let mut old = 0;
    for f in &files {
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
        old += usize::from(json.get("eum").is_none());
        let holds_complete_front = json
            .pointer("/setup/rm_reference_front")
            .is_some_and(|f| !f.is_null());
        let mut r: EvalReport =
            serde_json::from_value(json).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        r.score_indicators()
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let what = f.display();
        assert_eq!(r.eum_weights, Some(r.setup.prefs.len()), "{what}");
        assert!(r.eum.unwrap().mean.is_finite(), "{what}");
        for s in &r.seeds {
            // Cardinality is the count the file already held under its own name.
            assert_eq!(s.cardinality, Some(s.n_nondominated), "{what}");
        }
        // Every committed task has its data's front, and MO-LQR its exact one.
        let expected = if r.setup.optimal.is_some() {
            IgdReference::OptimalFront
        } else {
            IgdReference::DatasetFront
        };
        assert_eq!(r.igd_reference, Some(expected), "{what}");
        assert!(r.igd.unwrap().mean >= 0.0, "{what}");
        // The utility against the data's front, per preference, from the returns.
        assert_eq!(
            r.utility_reference,
            Some(UtilityReference::DatasetFront),
            "{what}"
        );
        let u = r.utility.unwrap();
        assert!(u.min.mean <= u.p10.mean, "{what}");
        assert!((0.0..=1.0).contains(&u.share_below_0_5.mean), "{what}");
        assert!(r.mul.unwrap().mean.is_finite(), "{what}");
        for s in &r.seeds {
            assert_eq!(
                s.utility.as_ref().unwrap().len(),
                r.setup.prefs.len(),
                "{what}"
            );
        }
        // U against the complete data's front exactly where the file holds that front
        // (evaluations with --reference written since; none of the older ones).
        assert_eq!(r.utility_complete.is_some(), holds_complete_front, "{what}");
        if holds_complete_front {
            assert_eq!(
                r.utility_complete_reference,
                Some(UtilityReference::CompleteDatasetFront),
                "{what}"
            );
        }
    }
    assert!(old > 0, "some committed results predate the new fields");
    // The report reads the experiment cells among them and tables the new indicators.
    let cells = collect_cells(&[dir]).unwrap();
    assert!(!cells.is_empty());
    let tables = build_tables(&cells);
    for m in [
        Metric::Eum,
        Metric::Cardinality,
        Metric::Igd,
        Metric::UtilityP10,
        Metric::UtilityMean,
    ] {
        let t = tables.iter().find(|t| t.metric == m).unwrap();
        // EUM names its weights and IGD and U their front in every row.
        let named = m != Metric::Cardinality;
        assert!(
            t.rows.iter().all(|r| r.reference.is_some() == named),
            "{m:?}"
        );
    }
    let hv = tables.iter().find(|t| t.metric == Metric::Hv).unwrap();
    let md = hv.to_markdown();
    assert!(md.contains("| HV reference |"), "{md}");
}
