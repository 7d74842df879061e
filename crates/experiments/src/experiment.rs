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
//! ```
//!
//! Sources: `generate` (PGMORL behaviour policies, [`diffmorl_data::pgmorl::generate`];
//! the policy file comes from `policies = PATH` or `$DIFFMORL_PGMORL`), `collect` (a
//! built-in task's behaviour policy, [`diffmorl_data::collect()`]) or `file` (a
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
//! now ([`ExperimentConfig::cell_state`], shown as `changed` by `experiment list`).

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
            toml::from_str(&text).map_err(|e| ExperimentError::file(path)(e.to_string()))?;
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
        cfg.validate()
            .map_err(|e| ExperimentError::file(path)(e.to_string()))?;
        Ok(cfg)
    }

    /// Checks names, counts and every algorithm's configuration (so that a typo fails
    /// before hours of training, not in the middle).
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let bad = |m: String| Err(ExperimentError::Invalid(m));
        if self.seeds.is_empty() || self.datasets.is_empty() || self.algorithms.is_empty() {
            return bad("needs at least one seed, one [[dataset]] and one [[algorithm]]".into());
        }
        let mut seeds = self.seeds.clone();
        seeds.sort_unstable();
        seeds.dedup();
        if seeds.len() != self.seeds.len() {
            return bad(format!("seeds {:?} repeat a seed", self.seeds));
        }
        let mut names = std::collections::BTreeSet::new();
        for d in &self.datasets {
            let ok = !d.name.is_empty()
                && d.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
            if !ok {
                return bad(format!(
                    "dataset name '{}': use letters, digits, '-', '_' or '.'",
                    d.name
                ));
            }
            if !names.insert(d.name.clone()) {
                return bad(format!("dataset name '{}' appears twice", d.name));
            }
            let env = diffmorl_envs::make_env(&d.env)?;
            if let Some(inc) = &d.incomplete {
                LackingRegion::new(
                    inc.centres.clone(),
                    inc.radii.clone(),
                    env.spec().n_objectives,
                )
                .map_err(|e| ExperimentError::Invalid(format!("dataset {}: {e}", d.name)))?;
            }
        }
        let mut labels = std::collections::BTreeSet::new();
        for a in &self.algorithms {
            if !labels.insert(slug(&a.label())) {
                return bad(format!(
                    "algorithm label '{}' is used twice (set distinct `label`s)",
                    a.label()
                ));
            }
            runs::resolve_config(a.algo, &a.config)
                .map_err(|e| ExperimentError::Invalid(format!("algorithm {}: {e}", a.label())))?;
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
    /// overwritten.
    pub fn cell_state(&self, cell: &Cell, out: &Path) -> Result<CellState, ExperimentError> {
        let dir = cell.dir(out);
        if !cell.is_finished(out) {
            return Ok(if dir.join("run/checkpoint.safetensors").exists() {
                CellState::Started
            } else {
                CellState::Pending
            });
        }
        let recorded_path = dir.join("run/config.json");
        let recorded: serde_json::Value = match std::fs::read(&recorded_path) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map_err(|e| ExperimentError::file(&recorded_path)(e.to_string()))?,
            Err(e) => {
                return Ok(CellState::Changed(format!(
                    "{} cannot be read ({e})",
                    recorded_path.display()
                )))
            }
        };
        let wanted = runs::resolve_config(cell.algo, &self.cell_config(cell))?;
        let differing: Vec<String> = match (&wanted, &recorded) {
            (serde_json::Value::Object(w), serde_json::Value::Object(r)) => w
                .keys()
                .chain(r.keys().filter(|k| !w.contains_key(*k)))
                .filter(|k| w.get(*k) != r.get(*k))
                .map(|k| {
                    let show = |v: Option<&serde_json::Value>| {
                        v.map_or("(unset)".to_string(), |v| v.to_string())
                    };
                    format!("{k}: {} in the run, {} now", show(r.get(k)), show(w.get(k)))
                })
                .collect(),
            _ if wanted == recorded => Vec::new(),
            _ => vec!["the whole configuration".into()],
        };
        Ok(if differing.is_empty() {
            CellState::Finished
        } else {
            CellState::Changed(differing.join("; "))
        })
    }

    /// The configuration choice a cell trains with: its algorithm's, seeded.
    fn cell_config(&self, cell: &Cell) -> runs::ConfigChoice {
        let mut choice = self.algorithm(&cell.label).config.clone();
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

/// The prepared files of a dataset: what cells train on and, for an incomplete variant,
/// the complete data for Return Mismatch.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedData {
    /// Training data.
    pub train: PathBuf,
    /// Complete data (Return Mismatch reference), for incomplete variants.
    pub complete: Option<PathBuf>,
}

/// Makes (or finds) the files of dataset `spec` under `out/data`. A dataset already there
/// is reused only if it was made from the same specification (`<name>.json` records it).
pub fn prepare_dataset(
    spec: &DatasetSpec,
    out: &Path,
    log: &(dyn Fn(&str) + Sync),
) -> Result<PreparedData, ExperimentError> {
    let dir = out.join("data");
    std::fs::create_dir_all(&dir).map_err(|e| ExperimentError::io(&dir)(e))?;
    let record = dir.join(format!("{}.json", spec.name));
    let want = serde_json::to_string_pretty(spec).expect("plain data");
    let complete_path = dir.join(format!("{}-complete.safetensors", spec.name));
    let train_path = dir.join(format!("{}.safetensors", spec.name));
    let prepared = PreparedData {
        train: train_path.clone(),
        complete: spec.incomplete.as_ref().map(|_| complete_path.clone()),
    };
    if record.exists() {
        let had = std::fs::read_to_string(&record).map_err(|e| ExperimentError::io(&record)(e))?;
        if had != want {
            return Err(ExperimentError::Invalid(format!(
                "{} records a different specification of dataset '{}'; remove {} (and its data) or rename the dataset",
                record.display(),
                spec.name,
                record.display()
            )));
        }
        if train_path.exists() && prepared.complete.as_ref().is_none_or(|p| p.exists()) {
            return Ok(prepared);
        }
    }
    let complete = match (&spec.source, same_source_data(spec, &dir)) {
        (_, Some((other, path))) => {
            log(&format!(
                "dataset {}: the same source as dataset {other}, so its data is reused ({})",
                spec.name,
                path.display()
            ));
            runs::load_dataset(&spec.env, &path)?
        }
        (DataSource::File { path }, None) => runs::load_dataset(&spec.env, path)?,
        (
            DataSource::Generate {
                quality,
                preferences,
                trajectories,
                seed,
                policies,
            },
            None,
        ) => generate(
            &spec.env,
            quality,
            preferences,
            *trajectories,
            *seed,
            policies,
            log,
        )?,
        (
            DataSource::Collect {
                trajectories,
                seed,
                noise,
                preferences,
            },
            None,
        ) => {
            let n = diffmorl_envs::make_env(&spec.env)?.spec().n_objectives;
            let kind = preferences
                .parse()
                .map_err(|e: String| ExperimentError::Invalid(format!("preferences: {e}")))?;
            let sampler = PreferenceSampler::new(kind, PreferenceBounds::simplex(n))
                .map_err(|e| ExperimentError::Invalid(e.to_string()))?;
            let policy = diffmorl_envs::behaviour_policy(&spec.env, *noise)?;
            log(&format!(
                "collecting {trajectories} trajectories of {} for dataset {}",
                spec.env, spec.name
            ));
            diffmorl_data::collect(
                &diffmorl_data::CollectConfig::new(&spec.env, *trajectories, *seed, sampler),
                policy.as_ref(),
                None,
                &|_| {},
            )?
        }
    };
    let write = |d: &Dataset, p: &Path| -> Result<(), ExperimentError> {
        Ok(diffmorl_data::save(d, p, OverwritePolicy::Replace)?)
    };
    match &spec.incomplete {
        Some(inc) => {
            let region = LackingRegion::new(
                inc.centres.clone(),
                inc.radii.clone(),
                complete.meta().n_objectives,
            )
            .map_err(|e| ExperimentError::Invalid(e.to_string()))?;
            let kept = diffmorl_data::make_incomplete(&complete, &region)?;
            log(&format!(
                "dataset {}: {} of {} trajectories kept outside the lacking region",
                spec.name,
                kept.len(),
                complete.len()
            ));
            write(&complete, &complete_path)?;
            write(&kept, &train_path)?;
        }
        None => write(&complete, &train_path)?,
    }
    diffmorl_core::write_atomic(&record, OverwritePolicy::Replace, |w| {
        std::io::Write::write_all(w, want.as_bytes())
    })
    .map_err(|e: std::io::Error| ExperimentError::io(&record)(e))?;
    Ok(prepared)
}

/// The complete data of another dataset already prepared in `dir` from the same environment
/// and generated or collected source as `spec` (they differ only in their lacking region):
/// its name and file. Generation and collection are deterministic given their seed, so this
/// is the data `spec` would make, without making it again (Fig. 4's four radii share one
/// MO-Walker2d set). File sources are read anyway, so they are not matched.
fn same_source_data(spec: &DatasetSpec, dir: &Path) -> Option<(String, PathBuf)> {
    if matches!(spec.source, DataSource::File { .. }) {
        return None;
    }
    let mut records: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    records.sort();
    records.into_iter().find_map(|record| {
        let other: DatasetSpec = serde_json::from_slice(&std::fs::read(&record).ok()?).ok()?;
        if other.name == spec.name || other.env != spec.env || other.source != spec.source {
            return None;
        }
        // The record is written after the data, so the file is whole if the record exists.
        let file = match other.incomplete {
            Some(_) => dir.join(format!("{}-complete.safetensors", other.name)),
            None => dir.join(format!("{}.safetensors", other.name)),
        };
        file.exists().then_some((other.name, file))
    })
}

fn generate(
    env: &str,
    quality: &str,
    preferences: &str,
    trajectories: usize,
    seed: u64,
    policies: &Option<PathBuf>,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Dataset, ExperimentError> {
    use diffmorl_data::pgmorl::{GenerateConfig, PgmorlPolicies};
    let file = match policies {
        Some(p) => p.clone(),
        None => diffmorl_data::pgmorl::policy_file_from_env(env).ok_or_else(|| {
            ExperimentError::Invalid(format!(
                "no policy file for {env}: set `policies = PATH` in the dataset or DIFFMORL_PGMORL to a folder holding {env}.safetensors. {}",
                diffmorl_data::pgmorl::POLICY_SOURCE
            ))
        })?,
    };
    let policies = PgmorlPolicies::load(&file)?;
    let cfg = GenerateConfig {
        env_id: env.to_string(),
        quality: quality.parse().map_err(ExperimentError::Invalid)?,
        preferences: preferences.parse().map_err(ExperimentError::Invalid)?,
        n_trajectories: trajectories,
        seed,
    };
    log(&format!(
        "generating {trajectories} {quality}-{preferences} trajectories of {env} from {}",
        file.display()
    ));
    Ok(diffmorl_data::pgmorl::generate(&cfg, &policies, &|_| {})?)
}

/// Where a cell stands (see [`ExperimentConfig::cell_state`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CellState {
    /// Nothing trained yet.
    Pending,
    /// A checkpoint but no evaluation: the next run resumes it.
    Started,
    /// Evaluated with the configuration the experiment file gives now.
    Finished,
    /// Evaluated, but with another configuration (what differs); the runner refuses it.
    Changed(String),
}

impl CellState {
    /// One word for listings.
    pub fn word(&self) -> &'static str {
        match self {
            CellState::Pending => "pending",
            CellState::Started => "started",
            CellState::Finished => "finished",
            CellState::Changed(_) => "changed",
        }
    }
}

/// What happened to a cell in [`run`].
#[derive(Debug)]
pub enum CellOutcome {
    /// Finished in an earlier run; left alone.
    AlreadyDone,
    /// Trained (or resumed) and evaluated now, in this many seconds.
    Done(f64),
    /// Failed; the others went on.
    Failed(ExperimentError),
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Cells in parallel (each then uses `threads / jobs` libtorch threads).
    pub jobs: usize,
    /// Only these cell indices (all when empty).
    pub only: Vec<usize>,
    /// Device.
    pub device: Device,
    /// Device name recorded with the results.
    pub device_name: String,
}

/// Runs the cells of `cfg` into `out` (see the module docs for resuming), `opts.jobs` at a
/// time; `log` gets one line per event. Returns every selected cell's outcome.
pub fn run(
    cfg: &ExperimentConfig,
    out: &Path,
    opts: &RunOptions,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Vec<(Cell, CellOutcome)>, ExperimentError> {
    let cells = cfg.cells();
    for &i in &opts.only {
        if i >= cells.len() {
            return Err(ExperimentError::Invalid(format!(
                "cell {i} does not exist ({} has {} cells, 0..{})",
                cfg.name,
                cells.len(),
                cells.len()
            )));
        }
    }
    let selected: Vec<Cell> = cells
        .into_iter()
        .filter(|c| opts.only.is_empty() || opts.only.contains(&c.index))
        .collect();
    std::fs::create_dir_all(out).map_err(|e| ExperimentError::io(out)(e))?;
    // Data first, once per dataset that a pending cell needs.
    let mut prepared = std::collections::BTreeMap::new();
    for c in &selected {
        if !c.is_finished(out) && !prepared.contains_key(&c.dataset) {
            let p = prepare_dataset(cfg.dataset(&c.dataset), out, log)?;
            prepared.insert(c.dataset.clone(), p);
        }
    }
    // After the data: a configuration whose datasets conflict with the prepared ones is refused
    // there and not recorded.
    record_config(cfg, out, log)?;
    let jobs = opts.jobs.max(1);
    if jobs > 1 {
        // One libtorch pool is shared by all cells: split the cores between them.
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        tch::set_num_threads((cores / jobs).max(1) as i32);
    }
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<CellOutcome>>> =
        Mutex::new((0..selected.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(selected.len()) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(cell) = selected.get(k) else { break };
                let start = std::time::Instant::now();
                let attempt = match cfg.cell_state(cell, out) {
                    Ok(CellState::Finished) => None,
                    Ok(CellState::Changed(what)) => Some(Err(ExperimentError::CellChanged {
                        index: cell.index,
                        cell: format!("{} / {} / seed {}", cell.dataset, cell.label, cell.seed),
                        what,
                        dir: cell.dir(out),
                    })),
                    Ok(CellState::Pending | CellState::Started) => Some(run_cell(
                        cfg,
                        cell,
                        &prepared[&cell.dataset],
                        out,
                        opts,
                        log,
                    )),
                    Err(e) => Some(Err(e)),
                };
                let outcome = match attempt {
                    None => CellOutcome::AlreadyDone,
                    Some(Ok(())) => CellOutcome::Done(start.elapsed().as_secs_f64()),
                    Some(Err(e)) => {
                        log(&format!("cell {} failed: {e}", cell.index));
                        CellOutcome::Failed(e)
                    }
                };
                results.lock().unwrap_or_else(|e| e.into_inner())[k] = Some(outcome);
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    Ok(selected
        .into_iter()
        .zip(results)
        .map(|(c, r)| (c, r.expect("every cell ran")))
        .collect())
}

/// Writes `cfg` to `out/experiment.json`, the configuration that the directory's cells were
/// last run with. When the file holds another configuration (the TOML was edited between runs:
/// a seed or an algorithm added, say), the earlier one is first kept as
/// `experiment.previous-<k>.json` with the first free `k`, so that the history of a results
/// directory stays readable. The cells themselves are protected separately: each one checks its
/// own configuration ([`ExperimentConfig::cell_state`]).
pub fn record_config(
    cfg: &ExperimentConfig,
    out: &Path,
    log: &(dyn Fn(&str) + Sync),
) -> Result<(), ExperimentError> {
    let path = out.join("experiment.json");
    let io_err = |p: &Path, e: std::io::Error| ExperimentError::io(p)(e);
    let json = serde_json::to_vec_pretty(cfg).expect("plain data");
    match std::fs::read(&path) {
        Ok(old) if old == json => return Ok(()),
        Ok(old) => {
            let mut k = 1;
            let kept = loop {
                let candidate = out.join(format!("experiment.previous-{k}.json"));
                match diffmorl_core::io::write_bytes_atomic(
                    &candidate,
                    OverwritePolicy::Refuse,
                    &old,
                ) {
                    Ok(()) => break candidate,
                    Err(_) if candidate.exists() => k += 1,
                    Err(e) => return Err(io_err(&candidate, e)),
                }
            };
            log(&format!(
                "the configuration of {} changed since {} was written; the earlier one is kept \
                 as {}",
                cfg.name,
                path.display(),
                kept.display()
            ));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err(&path, e)),
    }
    diffmorl_core::io::write_bytes_atomic(&path, OverwritePolicy::Replace, &json)
        .map_err(|e| io_err(&path, e))
}

/// Trains (resuming a checkpoint if one is there) and evaluates one cell.
fn run_cell(
    cfg: &ExperimentConfig,
    cell: &Cell,
    data: &PreparedData,
    out: &Path,
    opts: &RunOptions,
    log: &(dyn Fn(&str) + Sync),
) -> Result<(), ExperimentError> {
    let dir = cell.dir(out);
    let run_dir = dir.join("run");
    let alg = cfg.algorithm(&cell.label);
    let choice = cfg.cell_config(cell);
    let dataset = runs::load_dataset(&cell.env, &data.train)?;
    let resume = run_dir.join("checkpoint.safetensors").exists();
    log(&format!(
        "cell {} [{} · {} · seed {}]: {} {}",
        cell.index,
        cell.dataset,
        cell.label,
        cell.seed,
        if resume { "resuming" } else { "training" },
        cell.algo.label()
    ));
    let mut last_report = std::time::Instant::now();
    let dataset_name = data.train.display().to_string();
    let request = runs::TrainRequest {
        config: &choice,
        dataset: &dataset,
        dataset_name: &dataset_name,
        run_dir: &run_dir,
        resume,
        device: opts.device,
    };
    let outcome = runs::train_run(cell.algo, &request, &mut |p| {
        if last_report.elapsed().as_secs_f64() >= 30.0 || p.step == p.total {
            last_report = std::time::Instant::now();
            log(&format!(
                "cell {}: step {}/{} loss {:.5} {:.1} steps/s",
                cell.index, p.step, p.total, p.loss, p.steps_per_sec
            ));
        }
    })?;
    let mut spec = cfg.eval.clone();
    spec.seed = cell.seed;
    spec.label = Some(cell.label.clone());
    if spec.reference.is_none() {
        spec.reference = data.complete.clone();
    }
    let mut loaded = runs::load_agent(&run_dir, opts.device, &alg.sampling)?;
    let start = std::time::Instant::now();
    let report = runs::evaluate(
        &mut loaded,
        &run_dir,
        &spec,
        &opts.device_name,
        &mut |_, _| {},
        &mut |_, _| {},
    )?;
    let eval_secs = start.elapsed().as_secs_f64();
    // A partial evaluation of an interrupted earlier attempt is replaced: it never
    // reached cell.json, so nothing finished is overwritten.
    diffmorl_eval::write_results(&dir.join("eval"), &report, true)?;
    let record = CellRecord {
        cell: cell.clone(),
        train_steps: outcome.step,
        final_loss: outcome.final_loss,
        train_steps_per_sec: outcome.steps_per_sec,
        eval_seconds: eval_secs,
        hv: report.hv.mean,
        sp: report.sp.mean,
    };
    let json = serde_json::to_vec_pretty(&record).expect("plain data");
    let cell_json = dir.join("cell.json");
    diffmorl_core::write_atomic(&cell_json, OverwritePolicy::Refuse, |w| {
        std::io::Write::write_all(w, &json)
    })
    .map_err(ExperimentError::io(&cell_json))?;
    log(&format!(
        "cell {} done: HV {:.4e}, SP {:.4e} (eval {eval_secs:.0} s)",
        cell.index, report.hv.mean, report.sp.mean
    ));
    Ok(())
}

/// What `cell.json` holds: the cell and a summary of its run (the full results are in
/// `eval/results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    /// The cell.
    pub cell: Cell,
    /// Training steps done.
    pub train_steps: usize,
    /// Final logged loss.
    pub final_loss: f64,
    /// Training speed.
    pub train_steps_per_sec: f64,
    /// Evaluation wall time.
    pub eval_seconds: f64,
    /// Hypervolume (mean over the cell's evaluation seeds).
    pub hv: f64,
    /// Sparsity (mean over the cell's evaluation seeds).
    pub sp: f64,
}

/// A Slurm job-array script that runs every cell of the experiment in `config` as one
/// array task (`diffmorl experiment run CONFIG --out OUT --cell $SLURM_ARRAY_TASK_ID`),
/// with the same outputs as a local run. `extra` lines (e.g. `#SBATCH --gres=gpu:1`) go
/// into the header.
pub fn slurm_script(
    cfg: &ExperimentConfig,
    config: &Path,
    out: &Path,
    device: &str,
    extra: &[String],
) -> String {
    let n = cfg.cells().len();
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=diffmorl-{}\n", slug(&cfg.name));
    s += &format!("#SBATCH --array=0-{}\n", n.saturating_sub(1));
    s += &format!("#SBATCH --output={}/slurm/%A_%a.log\n", out.display());
    for line in extra {
        s += line;
        s += "\n";
    }
    s += &format!(
        "# {n} cells of experiment '{}' ({} datasets × {} algorithms × {} seeds).\n",
        cfg.name,
        cfg.datasets.len(),
        cfg.algorithms.len(),
        cfg.seeds.len()
    );
    s += "# Prepare the datasets once before submitting, so that array tasks do not race:\n";
    s += &format!(
        "#   diffmorl experiment prepare {} --out {}\n",
        config.display(),
        out.display()
    );
    s += "# Finished cells are skipped, so resubmitting the script redoes only what failed.\n";
    s += "set -euo pipefail\n";
    s += &format!("mkdir -p {}/slurm\n", out.display());
    s += &format!(
        "diffmorl experiment run {} --out {} --device {device} --cell \"$SLURM_ARRAY_TASK_ID\"\n",
        config.display(),
        out.display()
    );
    s
}
