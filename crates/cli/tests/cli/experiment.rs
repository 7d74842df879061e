//! `diffmorl experiment`, `diffmorl report` and `diffmorl paper-comparison`.

use super::*;

const TINY_EXPERIMENT: &str = r#"
name = "tiny"
seeds = [1, 2]

[eval]
prefs = 5
seeds = 1

[[dataset]]
name = "lqr"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 40, seed = 3, noise = 0.1 }
incomplete = { centres = [[0.5, 0.5]], radii = [0.1] }

[[algorithm]]
algo = "bc"
overrides = ["train_steps=40", "hidden=[16]"]

[[algorithm]]
algo = "morvs"
overrides = ["train_steps=40", "hidden=[16]"]
"#;

#[test]
fn experiment_runs_every_cell_once_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    std::fs::write(dir.path().join("tiny.toml"), TINY_EXPERIMENT).unwrap();
    let out = p("out");
    let err = run(&[
        "experiment",
        "run",
        &p("tiny.toml"),
        "--out",
        &out,
        "--jobs",
        "2",
    ]);
    assert!(
        err.status.success(),
        "{}",
        String::from_utf8_lossy(&err.stderr)
    );
    let log = String::from_utf8_lossy(&err.stderr).to_string();
    assert!(
        log.contains("4 cells done now, 0 already finished"),
        "{log}"
    );
    let cell = dir.path().join("out/cells/lqr/bc-p/seed-2");
    assert!(cell.join("cell.json").exists() && cell.join("eval/results.json").exists());
    // The incomplete variant trains, the complete data is the RM reference.
    let r = json(&std::fs::read_to_string(cell.join("eval/results.json")).unwrap());
    assert!(r["rm_interpolation"].is_object(), "{r}");
    assert!(r["setup"]["agent"] == "BC(P)", "{}", r["setup"]["agent"]);
    // Finished cells are never redone; a cell without cell.json is (and only it).
    std::fs::remove_file(dir.path().join("out/cells/lqr/morvs-p/seed-1/cell.json")).unwrap();
    let again = run(&["experiment", "run", &p("tiny.toml"), "--out", &out]);
    let log = String::from_utf8_lossy(&again.stderr).to_string();
    assert!(
        log.contains("1 cells done now, 3 already finished"),
        "{log}"
    );
    assert!(log.contains("resuming"), "its checkpoint is reused: {log}");
    let list = ok(&["experiment", "list", &p("tiny.toml"), "--out", &out]);
    assert_eq!(list.matches("finished").count(), 4, "{list}");
    // A changed dataset specification is refused rather than mixed with old cells.
    std::fs::write(
        dir.path().join("changed.toml"),
        TINY_EXPERIMENT.replace("seed = 3", "seed = 4"),
    )
    .unwrap();
    std::fs::remove_file(dir.path().join("out/cells/lqr/bc-p/seed-1/cell.json")).unwrap();
    // (The runner logs a header line first; the error is the last line.)
    let last_error = |args: &[&str], needle: &str| {
        let o = run(args);
        assert!(!o.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let last = err.lines().last().unwrap_or_default();
        assert!(
            last.starts_with("error: ") && last.contains(needle),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    };
    last_error(
        &["experiment", "run", &p("changed.toml"), "--out", &out],
        "records a different specification of dataset 'lqr'",
    );
    last_error(
        &[
            "experiment",
            "run",
            &p("tiny.toml"),
            "--out",
            &out,
            "--cell",
            "9",
        ],
        "cell 9 does not exist",
    );
    // A finished cell whose algorithm settings have changed since is refused, not reused.
    std::fs::write(
        dir.path().join("edited.toml"),
        TINY_EXPERIMENT.replace(
            "algo = \"morvs\"\noverrides = [\"train_steps=40\"",
            "algo = \"morvs\"\noverrides = [\"train_steps=41\"",
        ),
    )
    .unwrap();
    let list = ok(&["experiment", "list", &p("edited.toml"), "--out", &out]);
    assert_eq!(list.matches("changed").count(), 2, "{list}");
    assert!(
        list.contains("train.steps: 40 in the run, 41 now"),
        "{list}"
    );
    let edited = run(&[
        "experiment",
        "run",
        &p("edited.toml"),
        "--out",
        &out,
        "--cell",
        "2",
    ]);
    let log = String::from_utf8_lossy(&edited.stderr).to_string();
    assert!(!edited.status.success(), "{log}");
    assert!(
        log.contains("finished with another configuration (train.steps: 40 in the run, 41 now)"),
        "{log}"
    );
    assert!(dir
        .path()
        .join("out/cells/lqr/morvs-p/seed-1/cell.json")
        .exists());
    // experiment.json follows the configuration of the latest run and keeps the earlier one;
    // the refused dataset change above was not recorded.
    let read = |n: &str| std::fs::read_to_string(dir.path().join("out").join(n)).unwrap();
    assert!(read("experiment.json").contains("train_steps=41"));
    let first = read("experiment.previous-1.json");
    assert!(
        first.contains("train_steps=40") && first.contains("\"seed\": 3"),
        "{first}"
    );
    assert!(!dir.path().join("out/experiment.previous-2.json").exists());
    // Report: the paper's layout, CSV, figures; no silent overwrite.
    ok(&[
        "experiment",
        "run",
        &p("tiny.toml"),
        "--out",
        &out,
        "--cell",
        "0",
    ]);
    assert!(read("experiment.previous-2.json").contains("train_steps=41"));
    assert!(read("experiment.json").contains("train_steps=40"));
    let md = ok(&["report", &out, "--out", &p("report")]);
    assert!(
        md.contains("Best Count") && md.contains("MORvS(P)") && md.contains("BC(P)"),
        "{md}"
    );
    assert!(md.contains("RM (lacking region)"), "{md}");
    let csv = std::fs::read_to_string(dir.path().join("report/tables.csv")).unwrap();
    assert!(csv.starts_with("env,dataset,algorithm,metric,mean,se,seeds,best,reference\n"));
    assert!(csv.contains("MO-LQR-2obj,lqr,BC(P),HV,"), "{csv}");
    // The HV rows name their reference point; EUM, cardinality and IGD have tables too.
    let hv_row = csv.lines().find(|l| l.contains(",HV,")).unwrap();
    assert!(hv_row.ends_with("]\""), "{hv_row}");
    for m in [
        "EUM",
        "cardinality",
        "IGD",
        "utility at the worst 10 % of preferences (p10 of U)",
        "mean utility U",
    ] {
        assert!(csv.contains(&format!(",BC(P),{m},")), "{m}: {csv}");
        assert!(md.contains(&format!("### {m} (")), "{m}: {md}");
    }
    // U against ω0, every method on one figure per dataset.
    assert!(dir
        .path()
        .join("report/figures/lqr__utility-by-w0.png")
        .exists());
    assert!(md.contains("(figures/lqr__utility-by-w0.png)"), "{md}");
    assert!(md.contains("| HV reference |"), "{md}");
    let cell = json(&read("cells/lqr/morvs-p/seed-1/cell.json"));
    let results = json(&read("cells/lqr/morvs-p/seed-1/eval/results.json"));
    assert_eq!(cell["hv_reference"], results["setup"]["hv_reference"]);
    assert_eq!(
        json_lines(
            &dir.path()
                .join("out/cells/lqr/morvs-p/seed-1/eval/metrics.jsonl")
        )[0]["eval/hypervolume"],
        cell["hv"]
    );
    assert!(md.contains("| exact front |"), "{md}");
    assert!(dir.path().join("report/figures/lqr__bc-p.png").exists());
    assert!(dir.path().join("report/figures/lqr__morvs-p.svg").exists());
    // Every method's front on one figure per dataset, linked from the report.
    assert!(dir
        .path()
        .join("report/figures/lqr__all-methods.png")
        .exists());
    assert!(dir
        .path()
        .join("report/figures/lqr__all-methods.svg")
        .exists());
    assert!(md.contains("(figures/lqr__all-methods.png)"), "{md}");
    let all =
        std::fs::read_to_string(dir.path().join("report/figures/lqr__all-methods.svg")).unwrap();
    assert!(
        all.contains("BC(P)") && all.contains("MORvS(P)"),
        "both methods in the legend"
    );
    fails(
        &["report", &out, "--out", &p("report")],
        &["already exists"],
    );
    ok(&["report", &out, "--out", &p("report"), "--force"]);
    // Slurm: one array task per cell, the same command per cell.
    ok(&[
        "experiment",
        "slurm",
        &p("tiny.toml"),
        "--out",
        &out,
        "--sbatch",
        "--time=01:00:00",
    ]);
    let script = std::fs::read_to_string(dir.path().join("out/slurm.sh")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3"), "{script}");
    // The log folder of `--output` exists before any task starts (Slurm opens it first;
    // scripts/slurm-check.sh runs the array on a real scheduler).
    assert!(script.contains(&format!("#SBATCH --output={out}/slurm/%A_%a.log")));
    assert!(dir.path().join("out/slurm").is_dir());
    assert!(script.contains("#SBATCH --time=01:00:00"), "{script}");
    assert!(
        script.contains("experiment run") && script.contains("--cell \"$SLURM_ARRAY_TASK_ID\"")
    );
    // Config errors name the problem before anything runs.
    std::fs::write(
        dir.path().join("bad.toml"),
        TINY_EXPERIMENT.replace("hidden=[16]", "hiden=[16]"),
    )
    .unwrap();
    fails(
        &["experiment", "list", &p("bad.toml")],
        &["bad.toml", "hiden"],
    );
}

const TINY_DIFFMORL_EXPERIMENT: &str = r#"
name = "tiny-diffmorl"
seeds = [1]

[eval]
prefs = 3
seeds = 1

[[dataset]]
name = "lqr"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 20, seed = 3, noise = 0.1 }

[[algorithm]]
algo = "diffmorl"
overrides = ["train_steps=20", "dim=8", "dim_mults=[1,2]", "horizon=8", "batch_size=16"]
"#;

#[test]
fn a_cell_whose_sampler_settings_changed_is_evaluated_again_without_training() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let out = p("out");
    let write = |name: &str, text: String| std::fs::write(dir.path().join(name), text).unwrap();
    write("a.toml", TINY_DIFFMORL_EXPERIMENT.to_string());
    ok(&["experiment", "run", &p("a.toml"), "--out", &out]);
    let cell = dir.path().join("out/cells/lqr/diffmorl/seed-1");
    let read = |f: &str| std::fs::read(cell.join(f)).unwrap();
    let (checkpoint, log) = (
        read("run/checkpoint.safetensors"),
        read("run/train_log.csv"),
    );
    let temperature = |f: &str| {
        json(&String::from_utf8(read(f)).unwrap())["setup"]["settings"]["sampling"]["temperature"]
            .as_f64()
            .unwrap()
    };
    let first = temperature("eval/results.json");

    // Another temperature in the configuration: the training is the same, so the cell is
    // evaluated again from its checkpoint and the earlier evaluation is kept.
    let other = if first == 0.0 { "0.25" } else { "0.0" };
    write(
        "b.toml",
        TINY_DIFFMORL_EXPERIMENT.replace(
            "\"batch_size=16\"",
            &format!("\"batch_size=16\", \"temperature={other}\""),
        ),
    );
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(
        list.contains("re-evaluate") && list.contains("temperature: "),
        "{list}"
    );
    let again = run(&["experiment", "run", &p("b.toml"), "--out", &out]);
    let stderr = String::from_utf8_lossy(&again.stderr).to_string();
    assert!(again.status.success(), "{stderr}");
    assert!(
        stderr.contains("evaluating again") && !stderr.contains("training"),
        "{stderr}"
    );
    assert_eq!(
        read("run/checkpoint.safetensors"),
        checkpoint,
        "no training"
    );
    assert_eq!(read("run/train_log.csv"), log);
    assert_eq!(
        temperature("eval/results.json"),
        other.parse::<f64>().unwrap()
    );
    assert_eq!(temperature("eval.previous-1/results.json"), first);
    assert!(cell.join("cell.previous-1.json").exists());
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(list.contains("finished"), "{list}");
    // The experiment file's own sampling settings count the same way.
    write(
        "c.toml",
        format!(
            "{}sampling = {{ guidance = 2.5 }}\n",
            std::fs::read_to_string(dir.path().join("b.toml")).unwrap()
        ),
    );
    let list = ok(&["experiment", "list", &p("c.toml"), "--out", &out]);
    assert!(
        list.contains("re-evaluate") && list.contains("guidance: "),
        "{list}"
    );
    // Without its checkpoint a cell cannot be evaluated again: refused, results kept.
    std::fs::remove_file(cell.join("run/checkpoint.safetensors")).unwrap();
    let refused = run(&["experiment", "run", &p("c.toml"), "--out", &out]);
    let stderr = String::from_utf8_lossy(&refused.stderr).to_string();
    assert!(!refused.status.success(), "{stderr}");
    assert!(stderr.contains("checkpoint is not there"), "{stderr}");
    assert!(cell.join("cell.json").exists());
    // A training setting is still a change, not a re-evaluation.
    write(
        "d.toml",
        std::fs::read_to_string(dir.path().join("b.toml"))
            .unwrap()
            .replace("train_steps=20", "train_steps=21"),
    );
    let list = ok(&["experiment", "list", &p("d.toml"), "--out", &out]);
    assert!(
        list.contains("changed") && !list.contains("re-evaluate"),
        "{list}"
    );
}

/// Datasets that differ only in their lacking region (Fig. 4's radii) share one generated or
/// collected set: the second is cut from the first's data, which is what collecting again
/// would give.
#[test]
fn experiment_prepare_reuses_the_data_of_a_dataset_with_the_same_source() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let second = r#"
[[dataset]]
name = "lqr-wide-gap"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 40, seed = 3, noise = 0.1 }
incomplete = { centres = [[0.5, 0.5]], radii = [0.2] }
"#;
    let (head, algorithms) =
        TINY_EXPERIMENT.split_at(TINY_EXPERIMENT.find("[[algorithm]]").unwrap());
    std::fs::write(p("two.toml"), format!("{head}{second}\n{algorithms}")).unwrap();
    let o = run(&["experiment", "prepare", &p("two.toml"), "--out", &p("both")]);
    let log = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{log}");
    assert_eq!(
        log.matches("collecting 40 trajectories").count(),
        1,
        "{log}"
    );
    assert!(
        log.contains("dataset lqr-wide-gap: the same source as dataset lqr, so its data is reused"),
        "{log}"
    );
    // The same dataset prepared alone, with its own collection.
    let alone = TINY_EXPERIMENT
        .replace("name = \"lqr\"", "name = \"lqr-wide-gap\"")
        .replace("radii = [0.1]", "radii = [0.2]");
    std::fs::write(p("alone.toml"), alone).unwrap();
    let log = ok_log(&[
        "experiment",
        "prepare",
        &p("alone.toml"),
        "--out",
        &p("alone"),
    ]);
    assert!(log.contains("collecting 40 trajectories"), "{log}");
    for f in [
        "lqr-wide-gap.safetensors",
        "lqr-wide-gap-complete.safetensors",
    ] {
        let a = std::fs::read(dir.path().join("both/data").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("alone/data").join(f)).unwrap();
        assert!(a == b, "{f} differs from a fresh preparation");
    }
    // The wider gap keeps fewer trajectories than the narrow one.
    let kept = |f: &str| {
        std::fs::metadata(dir.path().join("both/data").join(f))
            .unwrap()
            .len()
    };
    assert!(kept("lqr-wide-gap.safetensors") < kept("lqr.safetensors"));
}

#[cfg(feature = "mujoco")]
#[test]
fn shipped_experiment_configs_parse_and_list_their_cells() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments");
    let mut n = 0;
    for size in ["cpu", "paper"] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(size))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        for f in files {
            let out = tempfile::tempdir().unwrap();
            let list = ok(&[
                "experiment",
                "list",
                f.to_str().unwrap(),
                "--out",
                out.path().to_str().unwrap(),
            ]);
            assert!(list.contains("pending"), "{}: {list}", f.display());
            n += 1;
        }
    }
    assert!(n >= 14, "{n} configs");
}

/// A finished cell whose dataset recipe changed (the behaviour noise here) is `changed`,
/// not `finished`: `experiment run` refuses before it rewrites `experiment.json`, and the
/// finished results stay as they were.
#[test]
fn a_changed_dataset_recipe_is_refused_not_reported_as_finished() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let out = p("out");
    let write = |name: &str, text: String| std::fs::write(dir.path().join(name), text).unwrap();
    write("a.toml", TINY_DIFFMORL_EXPERIMENT.to_string());
    ok(&["experiment", "run", &p("a.toml"), "--out", &out]);
    let recorded = std::fs::read(dir.path().join("out/experiment.json")).unwrap();
    let cell = dir.path().join("out/cells/lqr/diffmorl/seed-1/cell.json");
    let finished = std::fs::read(&cell).unwrap();
    assert!(
        json(&String::from_utf8(finished.clone()).unwrap())["dataset"]["source"]["noise"] == 0.1
    );
    write(
        "b.toml",
        TINY_DIFFMORL_EXPERIMENT.replace("noise = 0.1", "noise = 0.5"),
    );
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(
        list.contains("changed") && list.contains("source.noise: 0.1 then, 0.5 now"),
        "{list}"
    );
    let refused = run(&["experiment", "run", &p("b.toml"), "--out", &out]);
    let stderr = String::from_utf8_lossy(&refused.stderr).to_string();
    assert!(!refused.status.success(), "{stderr}");
    let error: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("error: "))
        .collect();
    assert_eq!(error.len(), 1, "{stderr}");
    assert!(
        error[0].contains("dataset 'lqr' changed")
            && error[0].contains("source.noise: 0.1 then, 0.5 now"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(dir.path().join("out/experiment.json")).unwrap(),
        recorded
    );
    assert_eq!(std::fs::read(&cell).unwrap(), finished);
    // A cell finished before cells recorded their dataset is judged by the prepared data's
    // record.
    let mut old: serde_json::Value = serde_json::from_slice(&finished).unwrap();
    old.as_object_mut().unwrap().remove("dataset");
    std::fs::write(&cell, serde_json::to_vec_pretty(&old).unwrap()).unwrap();
    let list = ok(&["experiment", "list", &p("b.toml"), "--out", &out]);
    assert!(list.contains("source.noise: 0.1 then, 0.5 now"), "{list}");
    let list = ok(&["experiment", "list", &p("a.toml"), "--out", &out]);
    assert!(list.contains("finished"), "{list}");
}

/// Two experiment runners on one folder: the second is refused on the cell the first is
/// training (one writer per cell directory), and says who holds it.
#[cfg(unix)]
#[test]
fn a_second_runner_on_a_cell_in_training_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let out = p("out");
    std::fs::write(
        dir.path().join("long.toml"),
        TINY_DIFFMORL_EXPERIMENT.replace("train_steps=20", "train_steps=100000000"),
    )
    .unwrap();
    let mut first = bin()
        .args(["experiment", "run", &p("long.toml"), "--out", &out])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let config = dir
        .path()
        .join("out/cells/lqr/diffmorl/seed-1/run/config.json");
    for _ in 0..1200 {
        if config.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(config.exists(), "the first runner never started training");
    let second = run(&[
        "experiment",
        "run",
        &p("long.toml"),
        "--out",
        &out,
        "--cell",
        "0",
    ]);
    first.kill().unwrap();
    first.wait().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{err}");
    assert!(
        err.contains("in use by another diffmorl process") && err.contains(&first.id().to_string()),
        "{err}"
    );
}

/// docs/results/paper-comparison.md is what the committed cells and the paper's values give
/// (a page left stale by new cells fails here), and `--check` of a stale page is one error
/// line that says how to regenerate it.
#[test]
fn the_paper_comparison_page_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let args = |out: &str| {
        vec![
            "paper-comparison".to_string(),
            "--values".into(),
            "docs/results/paper-values.toml".into(),
            "--cells".into(),
            "docs/results/cells".into(),
            "--out".into(),
            out.to_string(),
            "--check".into(),
        ]
    };
    let o = bin()
        .current_dir(&root)
        .args(args("docs/results/paper-comparison.md"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = tempfile::tempdir().unwrap();
    let stale = dir.path().join("page.md");
    std::fs::write(&stale, "# an older page\n").unwrap();
    let o = bin()
        .current_dir(&root)
        .args(args(stale.to_str().unwrap()))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("is not what the cells") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(&stale).unwrap(),
        "# an older page\n"
    );
}
