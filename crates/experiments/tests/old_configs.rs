//! Runs recorded before every method's shared settings were nested (`train` for the
//! schedule, `data` for augmentation and scaling) hold them flat in their `config.json`
//! (`train_steps`, `batch_size`, `augmentation`, …). Most committed cells under
//! docs/results/cells are such runs (those written since are nested): each one's
//! configuration still reads as its method's,
//! with the same values, and the experiment runner still counts them as the experiment
//! file's (none "changed").

use std::path::{Path, PathBuf};

use diffmorl_core::config::{json_leaves, nest_flat_keys};
use diffmorl_experiments::experiment::{CellState, ExperimentConfig};
use diffmorl_experiments::runs::{resolve_config, ConfigChoice};
use diffmorl_experiments::Algorithm;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn config_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            config_files(&p, out);
        } else if p.ends_with("run/config.json") {
            out.push(p);
        }
    }
}

#[test]
fn every_committed_flat_config_reads_as_its_method_with_the_same_values() {
    let cells = repo().join("docs/results/cells");
    if !cells.is_dir() {
        eprintln!("SKIPPED: no docs/results/cells in this checkout");
        return;
    }
    let mut files = Vec::new();
    config_files(&cells, &mut files);
    let (mut flat, mut checked) = (0, 0);
    let mut methods = std::collections::BTreeSet::new();
    for f in &files {
        let what = f.display();
        let cell_json = f.parent().unwrap().parent().unwrap().join("cell.json");
        if !cell_json.exists() {
            // A study's run kept without its experiment cell (it names no method).
            continue;
        }
        let cell: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&cell_json).unwrap()).unwrap();
        let algo = cell.pointer("/cell/algo").and_then(|a| a.as_str()).unwrap();
        let algo = Algorithm::parse(algo).unwrap();
        let mut recorded: serde_json::Value =
            serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
        flat += usize::from(recorded.get("train_steps").is_some());
        let choice = ConfigChoice {
            file: Some(f.clone()),
            ..ConfigChoice::default()
        };
        let read = resolve_config(algo, &choice).unwrap_or_else(|e| panic!("{what}: {e}"));
        nest_flat_keys(&mut recorded);
        assert!(recorded.get("train").is_some(), "{what}");
        for (key, value) in json_leaves(&recorded) {
            assert_eq!(
                json_leaves(&read)
                    .into_iter()
                    .find(|(k, _)| *k == key)
                    .map(|(_, v)| v),
                Some(value),
                "{what}: {key}"
            );
        }
        methods.insert(algo.algo().to_string());
        checked += 1;
    }
    // Most committed cells predate the nesting (the rest, written since, are nested and
    // checked the same way), and every method has some.
    assert!(checked > 500, "{checked} of {}", files.len());
    assert!(flat > 500, "{flat} flat of {checked}");
    assert_eq!(
        methods.into_iter().collect::<Vec<_>>(),
        ["bc", "cql", "diffmorl", "modt", "moduli", "morvs"]
    );
}

/// The states of `experiment`'s committed cells in `cells` (the directory under
/// docs/results/cells): none changed, and how many finished. `None` where this build
/// lacks the experiment's tasks (the MuJoCo feature is off when this crate is tested
/// alone).
fn committed_states(experiment: &str, cells: &str) -> Option<usize> {
    let repo = repo();
    let out = repo.join("docs/results/cells").join(cells);
    if !out.is_dir() {
        eprintln!("SKIPPED: no docs/results/cells in this checkout");
        return None;
    }
    let file = repo.join("experiments/cpu").join(experiment);
    let experiment = match ExperimentConfig::from_file(&file) {
        Err(e) if e.to_string().contains("unknown environment") => {
            eprintln!("SKIPPED {}: {e}", file.display());
            return None;
        }
        other => other.unwrap(),
    };
    let mut finished = 0;
    for cell in experiment.cells() {
        match experiment.cell_state(&cell, &out).unwrap() {
            CellState::Changed(why) => panic!("{} {}: {why}", cell.dataset, cell.label),
            CellState::Finished => finished += 1,
            _ => {}
        }
    }
    Some(finished)
}

#[test]
fn the_runner_counts_committed_flat_cells_as_the_experiment_files() {
    // MO-LQR with three objectives (no MuJoCo): three cells finished as the file says
    // (the others are evaluated again with a newer planning default, or not run).
    if let Some(finished) = committed_states("lqr-3obj.toml", "lqr-3obj-cpu") {
        assert_eq!(finished, 3);
    }
    // Table 1: the baselines' 75 cells.
    if let Some(finished) = committed_states("table1.toml", "table1-cpu") {
        assert_eq!(finished, 75);
    }
}
