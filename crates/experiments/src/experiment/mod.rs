//! The experiment runner: one TOML file names datasets, algorithms and seeds; every
//! (dataset, algorithm, seed) *cell* is trained and evaluated by [`crate::runs`] into its
//! own directory, so that a table of the paper is one command.
//!
//! ```toml
//! name = "table1-cpu"
//! seeds = [1, 2, 3]              # training seeds; each cell also evaluates with this seed
//!
//! [eval]                         # crate::runs::EvalSpec (the seeds here are per cell)
//! prefs = 101
//! seeds = 1
//!
//! [[dataset]]
//! name = "hc-expert-uniform"
//! env = "MO-HalfCheetah-v2"
//! source = { kind = "generate", quality = "expert", preferences = "uniform", trajectories = 2000, seed = 0 }
//! incomplete = { centres = [[0.5, 0.5]], radii = [0.1] }   # optional
//!
//! [[algorithm]]
//! algo = "diffmorl"              # diffmorl, bc, morvs, modt, cql, moduli, bc-plain
//! label = "DiffMORL"             # optional; the column name in reports
//! preset = "cpu"                 # optional (cpu | paper), or file = "diffmorl.toml"
//! overrides = ["train_steps=5000"]
//! task_overrides = { "MO-Walker2d-v2" = ["train_steps=16000"] }   # optional, per task
//! ```
//!
//! Sources: `generate` (PGMORL behaviour policies, [`diffmorl_collect::pgmorl::generate`];
//! the policy file comes from `policies = PATH` or `$DIFFMORL_PGMORL`), `collect` (a
//! built-in task's behaviour policy, [`diffmorl_collect::collect()`]) or `file` (a
//! `.safetensors` or D4MORL `.pkl` file). Relative paths are relative to the config file.
//! With `incomplete`, cells train on the data without the lacking region and Return
//! Mismatch is measured against the complete data (paper §4.1).
//!
//! Layout under the output directory: `data/<dataset>.safetensors` (and
//! `<dataset>-complete.safetensors`), `cells/<dataset>/<label>/seed-<s>/{run,eval,cell.json}`.
//! `experiment.json` holds the configuration of the latest run (earlier ones are kept as
//! `experiment.previous-<k>.json`, see [`record_config`]).
//! `cell.json` is written last: a cell that has it is finished and is never redone; a cell
//! with a checkpoint but no `cell.json` resumes its training. Nothing is overwritten: a
//! prepared dataset made from a different source is an error, and so is a changed
//! algorithm configuration: for a started cell, the checkpoint's resume check; for a
//! finished one, a comparison of its `run/config.json` with the configuration the file gives
//! now ([`ExperimentConfig::cell_state`], shown as `changed` by `experiment list`). A
//! finished cell that differs only in the sampler settings (DiffMORL's guidance scale and
//! temperature) is evaluated again from its checkpoint (`re-evaluate`); the earlier
//! evaluation is kept as `eval.previous-<k>` and `cell.previous-<k>.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use diffmorl_core::{LackingRegion, OverwritePolicy, PreferenceBounds, PreferenceSampler};
use diffmorl_data::Dataset;
use serde::{Deserialize, Serialize};
use tch::Device;

use crate::runs::{self, Algorithm, ConfigChoice, EvalSpec, SamplingOverrides};
use crate::ExperimentError;

/// A whole experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name (recorded in every cell).
    pub name: String,
    /// What the experiment reproduces (free text, copied into reports).
    #[serde(default)]
    pub description: String,
    /// Training seeds: one cell per (dataset, algorithm, seed).
    pub seeds: Vec<u64>,
    /// Evaluation of every cell (its `seed` is replaced by the cell's seed).
    #[serde(default)]
    pub eval: EvalSpec,
    /// The datasets.
    #[serde(rename = "dataset")]
    pub datasets: Vec<DatasetSpec>,
    /// The algorithms.
    #[serde(rename = "algorithm")]
    pub algorithms: Vec<AlgorithmSpec>,
}

/// One dataset of an experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetSpec {
    /// Name (a directory name: letters, digits, `-`, `_`, `.`).
    pub name: String,
    /// Environment id.
    pub env: String,
    /// Where the trajectories come from.
    pub source: DataSource,
    /// Optional preference-lacking region to remove (paper §4.1).
    #[serde(default)]
    pub incomplete: Option<IncompleteSpec>,
}

/// Where a dataset comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DataSource {
    /// A file (`.safetensors` or D4MORL `.pkl`).
    File {
        /// Its path.
        path: PathBuf,
    },
    /// Regenerated from PGMORL's behaviour policies (MuJoCo tasks).
    Generate {
        /// `expert` or `amateur`.
        quality: String,
        /// `uniform`, `wide` or `narrow`.
        preferences: String,
        /// Number of trajectories.
        trajectories: usize,
        /// Seed.
        #[serde(default)]
        seed: u64,
        /// The policy file (default: `$DIFFMORL_PGMORL/<env>.safetensors`).
        #[serde(default)]
        policies: Option<PathBuf>,
    },
    /// Collected with a built-in task's behaviour policy (MO-LQR, MO-PointMass, MO-Grid).
    Collect {
        /// Number of trajectories.
        trajectories: usize,
        /// Seed.
        #[serde(default)]
        seed: u64,
        /// Behaviour noise (the task's own meaning; 0 = its expert policy).
        #[serde(default)]
        noise: f64,
        /// `uniform`, `wide` or `narrow` over the whole simplex.
        #[serde(default = "uniform")]
        preferences: String,
    },
}

fn uniform() -> String {
    "uniform".into()
}

/// A preference-lacking region: L1 balls (the paper's App. B.2: radius r means ε = r · n_objectives).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IncompleteSpec {
    /// Ball centres (preferences).
    pub centres: Vec<Vec<f64>>,
    /// Radii, one per centre.
    pub radii: Vec<f64>,
}

/// One algorithm (a column of the tables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmSpec {
    /// The method.
    pub algo: Algorithm,
    /// Column name (default: the method's name in the paper, e.g. `MODT(P)`).
    #[serde(default)]
    pub label: Option<String>,
    /// Preset, config file and overrides.
    #[serde(flatten)]
    pub config: ConfigChoice,
    /// DiffMORL sampler settings at evaluation.
    #[serde(default)]
    pub sampling: SamplingOverrides,
    /// More `key=value` overrides for the datasets of one task, by environment id, applied
    /// after `overrides` (e.g. a longer budget on one task:
    /// `task_overrides = { "MO-Walker2d-v2" = ["train_steps=16000"] }`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub task_overrides: BTreeMap<String, Vec<String>>,
}

impl AlgorithmSpec {
    /// The column name.
    pub fn label(&self) -> String {
        self.label
            .clone()
            .unwrap_or_else(|| self.algo.label().to_string())
    }
}

/// One (dataset, algorithm, seed) of an experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Position in [`ExperimentConfig::cells`] (the Slurm array index).
    pub index: usize,
    /// Experiment name.
    pub experiment: String,
    /// Dataset name.
    pub dataset: String,
    /// Environment id.
    pub env: String,
    /// Whether the dataset is an incomplete variant.
    pub incomplete: bool,
    /// Algorithm.
    pub algo: Algorithm,
    /// Column name.
    pub label: String,
    /// Training (and evaluation) seed.
    pub seed: u64,
}

impl Cell {
    /// The cell's directory under the experiment's output directory.
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join("cells")
            .join(&self.dataset)
            .join(slug(&self.label))
            .join(format!("seed-{}", self.seed))
    }

    /// True once the cell's evaluation has been written.
    pub fn is_finished(&self, out: &Path) -> bool {
        self.dir(out).join("cell.json").exists()
    }
}

/// Refuses a name that becomes a directory or file name under the results folder
/// (`results/<experiment>`, `data/<dataset>.safetensors`, `cells/<dataset>/`) unless it is
/// letters, digits, '-', '_' and '.' not in the first place, so that it cannot name a
/// path outside that folder (`/tmp/x`, `../x`) or a hidden one.
fn check_path_name(what: &str, name: &str) -> Result<(), ExperimentError> {
    let ok = name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        && name.chars().next().is_some_and(|c| c != '.');
    if ok {
        return Ok(());
    }
    Err(ExperimentError::bad_value(
        what,
        format!("{what} '{name}': use letters, digits, '-', '_' or '.' (not first)"),
    ))
}

/// `label` as a directory name: `MODT(P)` → `modt-p`.
pub fn slug(label: &str) -> String {
    let mut s = String::new();
    for c in label.chars() {
        if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('-') && !s.is_empty() {
            s.push('-');
        }
    }
    s.trim_end_matches('-').to_string()
}

impl ExperimentConfig {
    /// Reads and checks a TOML experiment file; relative paths in it become relative to
    /// the file's directory.
    pub fn from_file(path: &Path) -> Result<Self, ExperimentError> {
        let text = std::fs::read_to_string(path).map_err(ExperimentError::io(path))?;
        let mut cfg: Self =
            diffmorl_core::config::parse_toml(&text).map_err(|e| ExperimentError::file(path, e))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let rebase = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        for d in &mut cfg.datasets {
            match &mut d.source {
                DataSource::File { path } => rebase(path),
                DataSource::Generate {
                    policies: Some(p), ..
                } => rebase(p),
                _ => {}
            }
        }
        for a in &mut cfg.algorithms {
            if let Some(f) = &mut a.config.file {
                rebase(f);
            }
        }
        if let Some(r) = &mut cfg.eval.reference {
            rebase(r);
        }
        cfg.validate().map_err(|e| ExperimentError::file(path, e))?;
        Ok(cfg)
    }

    /// Checks names, counts and every algorithm's configuration (so that a typo fails
    /// before hours of training, not in the middle).
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let bad = |key: &str, m: String| Err(ExperimentError::bad_value(key, m));
        if self.seeds.is_empty() || self.datasets.is_empty() || self.algorithms.is_empty() {
            return bad(
                "experiment",
                "needs at least one seed, one [[dataset]] and one [[algorithm]]".into(),
            );
        }
        let mut seeds = self.seeds.clone();
        seeds.sort_unstable();
        seeds.dedup();
        if seeds.len() != self.seeds.len() {
            return bad("seeds", format!("seeds {:?} repeat a seed", self.seeds));
        }
        check_path_name("experiment name", &self.name)?;
        let mut names = std::collections::BTreeSet::new();
        for d in &self.datasets {
            check_path_name("dataset name", &d.name)?;
            if !names.insert(d.name.clone()) {
                return bad(
                    "dataset name",
                    format!("dataset name '{}' appears twice", d.name),
                );
            }
            let env = diffmorl_envs::make_env(&d.env)?;
            if let Some(inc) = &d.incomplete {
                LackingRegion::new(
                    inc.centres.clone(),
                    inc.radii.clone(),
                    env.spec().n_objectives,
                )
                .map_err(|e| ExperimentError::from(e).within(format!("dataset {}", d.name)))?;
            }
        }
        let mut labels = std::collections::BTreeSet::new();
        for a in &self.algorithms {
            if !labels.insert(slug(&a.label())) {
                return bad(
                    "label",
                    format!(
                        "algorithm label '{}' is used twice (set distinct `label`s)",
                        a.label()
                    ),
                );
            }
            runs::resolve_config(a.algo, &a.config)
                .map_err(|e| e.within(format!("algorithm {}", a.label())))?;
            a.sampling
                .validate()
                .map_err(|e| e.within(format!("algorithm {} (sampling)", a.label())))?;
            for (env, overrides) in &a.task_overrides {
                if !self.datasets.iter().any(|d| d.env == *env) {
                    return bad(
                        "task_overrides",
                        format!(
                            "algorithm {}: task_overrides names {env}, which no [[dataset]] of this file is on",
                            a.label()
                        ),
                    );
                }
                let mut choice = a.config.clone();
                choice.overrides.extend(overrides.iter().cloned());
                runs::resolve_config(a.algo, &choice).map_err(|e| {
                    e.within(format!("algorithm {} on {env} (task_overrides)", a.label()))
                })?;
            }
        }
        Ok(())
    }

    /// Every cell, datasets outermost, then algorithms, then seeds.
    pub fn cells(&self) -> Vec<Cell> {
        let mut out = Vec::new();
        for d in &self.datasets {
            for a in &self.algorithms {
                for &seed in &self.seeds {
                    out.push(Cell {
                        index: out.len(),
                        experiment: self.name.clone(),
                        dataset: d.name.clone(),
                        env: d.env.clone(),
                        incomplete: d.incomplete.is_some(),
                        algo: a.algo,
                        label: a.label(),
                        seed,
                    });
                }
            }
        }
        out
    }

    fn dataset(&self, name: &str) -> &DatasetSpec {
        self.datasets
            .iter()
            .find(|d| d.name == name)
            .expect("cells name configured datasets")
    }

    /// Where `cell` stands under `out`. A finished cell whose run was made with a
    /// configuration other than the one this file now gives is [`CellState::Changed`]:
    /// its results are neither reused as if they answered the new question nor
    /// overwritten. Where only the method's sampler settings
    /// ([`crate::method::Method::sampling_keys`]) differ from the ones its evaluation used,
    /// the training still answers the question and the cell is
    /// [`CellState::Resample`]: the runner evaluates it again from its checkpoint.
    pub fn cell_state(&self, cell: &Cell, out: &Path) -> Result<CellState, ExperimentError> {
        let dir = cell.dir(out);
        if !cell.is_finished(out) {
            return Ok(if dir.join("run/checkpoint.safetensors").exists() {
                CellState::Started
            } else {
                CellState::Pending
            });
        }
        // The data first: a cell trained on another recipe of its dataset answers another
        // question, whatever its configuration.
        let cell_json = dir.join("cell.json");
        let record: serde_json::Value = std::fs::read(&cell_json)
            .map_err(ExperimentError::io(&cell_json))
            .and_then(|b| {
                serde_json::from_slice(&b).map_err(|e| ExperimentError::file(&cell_json, e))
            })?;
        let trained_on = match record.get("dataset") {
            Some(spec) => Some(spec.clone()),
            None => data::recorded_spec(&cell.dataset, out)?,
        };
        if let Some(then) = trained_on {
            let now = serde_json::to_value(self.dataset(&cell.dataset)).expect("plain data");
            let differences = data::spec_differences(&then, &now);
            if !differences.is_empty() {
                return Ok(CellState::Changed(format!(
                    "dataset '{}': {}",
                    cell.dataset,
                    differences.join("; ")
                )));
            }
        }
        let recorded_path = dir.join("run/config.json");
        let mut recorded: serde_json::Value = match std::fs::read(&recorded_path) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map_err(|e| ExperimentError::file(&recorded_path, e))?,
            Err(e) => {
                return Ok(CellState::Changed(format!(
                    "{} cannot be read ({e})",
                    recorded_path.display()
                )))
            }
        };
        // A run recorded before the shared settings were nested compares in today's layout.
        diffmorl_core::config::nest_flat_keys(&mut recorded);
        let wanted = runs::resolve_config(cell.algo, &self.cell_config(cell))?;
        let sampling_keys = cell.algo.method().sampling_keys();
        let show = diffmorl_core::config::show_json;
        let differing: Vec<String> = match (&wanted, &recorded) {
            // Key by key, so that a message names `train.steps`, not all of `train`; a
            // planning-time key is compared with the evaluation below.
            (serde_json::Value::Object(_), serde_json::Value::Object(_)) => {
                diffmorl_core::config::json_key_differences(&recorded, &wanted)
                    .into_iter()
                    .filter(|(key, _, _)| {
                        !sampling_keys.contains(&key.split('.').next().unwrap_or(key))
                    })
                    .map(|(key, r, w)| format!("{key}: {} in the run, {} now", show(r), show(w)))
                    .collect()
            }
            _ if wanted == recorded => Vec::new(),
            _ => vec!["the whole configuration".into()],
        };
        if !differing.is_empty() {
            return Ok(CellState::Changed(differing.join("; ")));
        }
        if sampling_keys.is_empty() {
            return Ok(CellState::Finished);
        }
        // The sampler settings the evaluation used (recorded with its results; a results
        // file without them used the run's own).
        let results_path = dir.join("eval/results.json");
        let results: serde_json::Value = std::fs::read(&results_path)
            .map_err(ExperimentError::io(&results_path))
            .and_then(|b| {
                serde_json::from_slice(&b).map_err(|e| ExperimentError::file(&results_path, e))
            })?;
        let evaluated = results.pointer("/setup/settings/sampling");
        let now = self.cell_sampling(cell, &wanted)?;
        let now = serde_json::to_value(&now).expect("plain data");
        let stale: Vec<String> = sampling_keys
            .iter()
            .filter_map(|k| {
                let used = evaluated
                    .and_then(|e| e.get(*k))
                    .or_else(|| recorded.get(*k));
                (used != now.get(*k)).then(|| {
                    format!(
                        "{k}: {} in the evaluation, {} now",
                        show(used),
                        show(now.get(*k))
                    )
                })
            })
            .collect();
        Ok(if stale.is_empty() {
            CellState::Finished
        } else {
            CellState::Resample(stale.join("; "))
        })
    }

    /// The sampler settings `cell` is evaluated with: the algorithm's `sampling` in this
    /// file, and for each of the method's sampling keys it leaves unset, the value in the
    /// cell's resolved configuration `wanted`.
    pub(crate) fn cell_sampling(
        &self,
        cell: &Cell,
        wanted: &serde_json::Value,
    ) -> Result<SamplingOverrides, ExperimentError> {
        let given = &self.algorithm(&cell.label).sampling;
        let mut merged = serde_json::to_value(given).expect("plain data");
        for k in cell.algo.method().sampling_keys() {
            if merged.get(*k).is_none_or(|v| v.is_null()) {
                if let Some(v) = wanted.get(*k) {
                    merged[*k] = v.clone();
                }
            }
        }
        serde_json::from_value(merged).map_err(|e| {
            ExperimentError::bad_value(
                "sampling",
                format!(
                    "{}: the sampler settings of {} do not read as sampling overrides ({e})",
                    cell.label, self.name
                ),
            )
        })
    }

    /// The configuration choice a cell trains with: its algorithm's, seeded.
    fn cell_config(&self, cell: &Cell) -> runs::ConfigChoice {
        let spec = self.algorithm(&cell.label);
        let mut choice = spec.config.clone();
        if let Some(more) = spec.task_overrides.get(&cell.env) {
            choice.overrides.extend(more.iter().cloned());
        }
        choice.overrides.push(format!("seed={}", cell.seed));
        choice
    }

    fn algorithm(&self, label: &str) -> &AlgorithmSpec {
        self.algorithms
            .iter()
            .find(|a| a.label() == label)
            .expect("cells name configured algorithms")
    }
}

mod data;
mod runner;
mod slurm;

pub use data::{prepare_dataset, PreparedData};
pub use runner::{record_config, run, CellOutcome, CellRecord, CellState, RunOptions};
pub use slurm::slurm_script;

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(task_overrides: &str) -> Result<ExperimentConfig, ExperimentError> {
        parse_named("t", "lqr", task_overrides)
    }

    fn parse_named(
        name: &str,
        dataset: &str,
        task_overrides: &str,
    ) -> Result<ExperimentConfig, ExperimentError> {
        let text = format!(
            r#"
name = "{name}"
seeds = [1]
[[dataset]]
name = "{dataset}"
env = "MO-LQR-2obj"
source = {{ kind = "collect", trajectories = 10 }}
[[dataset]]
name = "pm"
env = "MO-PointMass"
source = {{ kind = "collect", trajectories = 10 }}
[[algorithm]]
algo = "diffmorl"
overrides = ["train_steps=5"]
{task_overrides}
"#
        );
        let cfg: ExperimentConfig =
            toml::from_str(&text).map_err(|e| ExperimentError::bad_value("experiment", e))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// `task_overrides` reach the cells of their task only, after the algorithm's own
    /// overrides, and a task no dataset is on or a bad key is refused before any work.
    #[test]
    fn task_overrides_apply_to_their_task_only() {
        let cfg = parse(r#"task_overrides = { "MO-PointMass" = ["train_steps=7"] }"#).unwrap();
        let steps = |dataset: &str| {
            let cell = cfg
                .cells()
                .into_iter()
                .find(|c| c.dataset == dataset)
                .unwrap();
            runs::resolve_config(cell.algo, &cfg.cell_config(&cell)).unwrap()["train"]["steps"]
                .as_u64()
                .unwrap()
        };
        assert_eq!((steps("lqr"), steps("pm")), (5, 7));
        // Without the key, files read as before and serialise without it.
        let plain = parse("").unwrap();
        assert!(plain.algorithms[0].task_overrides.is_empty());
        let json = serde_json::to_value(&plain.algorithms[0]).unwrap();
        assert!(json.get("task_overrides").is_none(), "{json}");
        let e = parse(r#"task_overrides = { "MO-Hopper-v2" = ["train_steps=7"] }"#).unwrap_err();
        assert!(e.to_string().contains("MO-Hopper-v2"), "{e}");
        let e = parse(r#"task_overrides = { "MO-PointMass" = ["trian_steps=7"] }"#).unwrap_err();
        assert!(e.to_string().contains("trian_steps"), "{e}");
    }

    /// Experiment and dataset names become paths under the results folder: one that
    /// would leave it, or hide there, is refused by name before any work.
    #[test]
    fn names_that_would_leave_the_results_folder_are_refused() {
        for bad in ["/tmp/x", "../x", "..", ".hidden", "a/b", "", "x y"] {
            let e = parse_named(bad, "lqr", "").unwrap_err().to_string();
            assert!(
                e.contains("experiment name") && e.contains(bad),
                "{bad}: {e}"
            );
            let e = parse_named("t", bad, "").unwrap_err().to_string();
            assert!(e.contains("dataset name") && e.contains(bad), "{bad}: {e}");
        }
        assert!(parse_named("table1-cpu_v2.1", "hc-expert.narrow", "").is_ok());
    }

    /// A caller tells the experiment file's mistakes, a changed dataset and an empty report
    /// apart by case and key, not by parsing the message (which stays one line).
    #[test]
    fn experiment_errors_are_matched_by_case_and_key() {
        let e = parse_named("../x", "lqr", "").unwrap_err();
        assert_eq!(e.key(), Some("experiment name"), "{e}");
        let e = parse_named("t", "a b", "").unwrap_err();
        assert_eq!(e.key(), Some("dataset name"), "{e}");
        let cfg = parse("").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let opts = RunOptions {
            jobs: 1,
            only: vec![999],
            device: tch::Device::Cpu,
            device_name: "cpu".into(),
        };
        let e = run(&cfg, dir.path(), &opts, &|_| {}).unwrap_err();
        assert_eq!(e.key(), Some("cell"), "{e}");
        assert!(e.to_string().contains("cell 999 does not exist"), "{e}");

        let e = crate::report::collect_cells(&[dir.path().join("none")]).unwrap_err();
        assert!(
            matches!(&e, ExperimentError::File { path, .. } if path.ends_with("none")),
            "{e}"
        );
        let e = crate::report::write_report(&[], &dir.path().join("r"), false).unwrap_err();
        assert!(matches!(e, ExperimentError::NoCells), "{e}");

        // A dataset whose recorded recipe differs: the case names it and its record.
        let data = dir.path().join("data");
        std::fs::create_dir_all(&data).unwrap();
        let mut other = cfg.datasets[0].clone();
        other.source = DataSource::Collect {
            trajectories: 11,
            seed: 0,
            noise: 0.1,
            preferences: "uniform".into(),
        };
        std::fs::write(data.join("lqr.json"), serde_json::to_vec(&other).unwrap()).unwrap();
        let e = data::check_recorded_spec(&cfg.datasets[0], dir.path()).unwrap_err();
        match &e {
            ExperimentError::DatasetChanged {
                dataset, record, ..
            } => {
                assert_eq!(dataset, "lqr");
                assert!(record.ends_with("data/lqr.json"));
            }
            _ => panic!("{e}"),
        }
        assert!(!e.to_string().contains('\n'));
    }

    /// Sampler settings of an algorithm are checked with the file, not in the rollouts.
    #[test]
    fn sampling_settings_out_of_range_are_refused_with_the_file() {
        let e = parse("sampling = { guidance = 1e300 }")
            .unwrap_err()
            .to_string();
        assert!(e.contains("guidance") && e.contains("DiffMORL"), "{e}");
        let e = parse("sampling = { temperature = -1 }")
            .unwrap_err()
            .to_string();
        assert!(e.contains("temperature"), "{e}");
        assert!(parse("sampling = { guidance = 1.5, temperature = 0.5 }").is_ok());
    }
}
