//! One training run and one evaluation, for every algorithm behind one interface: what
//! `diffmorl train`, `diffmorl eval` and the experiment runner all call, so that every
//! method is trained on the same data and evaluated by the same code.
//!
//! [`Algorithm`] names the method (`--algo`); [`train_run`] resolves its configuration
//! (preset, file, `key=value` overrides) and trains it into a run directory;
//! [`load_agent`] opens any run directory by the `algo` its checkpoint records;
//! [`evaluate`] rolls the agent out over a preference grid for several seeds and builds
//! the report (HV, SP, RM, per-kind breakdown).

use std::path::{Path, PathBuf};

use diffmorl_core::PreferenceGrid;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_diffusion::Sampler;
use diffmorl_eval::report::build_report;
use diffmorl_eval::rollout::RolloutProgress;
use diffmorl_eval::{run_episodes, Agent, EvalReport, EvalSetup};
use diffmorl_nets::checkpoint::{TrainOutcome, TrainProgress};
use serde::{Deserialize, Serialize};
use tch::Device;

use crate::ExperimentError;
use diffmorl_core::config::RunConfig;

/// A method this toolkit trains and evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// DiffMORL (the paper's planner).
    Diffmorl,
    /// BC(P).
    Bc,
    /// MORvS(P).
    Morvs,
    /// MODT(P).
    Modt,
    /// CQL(P).
    Cql,
    /// MODULI.
    Moduli,
}

impl Algorithm {
    /// Every algorithm, in the order of the paper's tables (baselines, then DiffMORL).
    pub const ALL: [Algorithm; 6] = [
        Algorithm::Modt,
        Algorithm::Morvs,
        Algorithm::Bc,
        Algorithm::Cql,
        Algorithm::Moduli,
        Algorithm::Diffmorl,
    ];

    /// The `--algo` name (also the `algo` of its checkpoints).
    pub fn algo(self) -> &'static str {
        match self {
            Algorithm::Diffmorl => "diffmorl",
            Algorithm::Bc => "bc",
            Algorithm::Morvs => "morvs",
            Algorithm::Modt => "modt",
            Algorithm::Cql => "cql",
            Algorithm::Moduli => "moduli",
        }
    }

    /// The name of the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            Algorithm::Diffmorl => "DiffMORL",
            Algorithm::Bc => "BC(P)",
            Algorithm::Morvs => "MORvS(P)",
            Algorithm::Modt => "MODT(P)",
            Algorithm::Cql => "CQL(P)",
            Algorithm::Moduli => "MODULI",
        }
    }

    /// The algorithm called `name`, or an error listing the valid names.
    pub fn parse(name: &str) -> Result<Self, ExperimentError> {
        Self::ALL
            .into_iter()
            .find(|a| a.algo() == name)
            .ok_or_else(|| {
                ExperimentError::Other(format!(
                    "unknown algorithm '{name}' (expected one of {})",
                    Self::ALL.map(|a| a.algo()).join(", ")
                ))
            })
    }
}

/// How a run's configuration is chosen: a preset, optionally replaced by a config file,
/// then `key=value` overrides.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfigChoice {
    /// `cpu` (default) or `paper`.
    pub preset: Option<String>,
    /// A `.toml` or `.json` file of the algorithm's configuration (unset keys: defaults).
    pub file: Option<PathBuf>,
    /// `key=value` overrides, e.g. `train_steps=5000`.
    pub overrides: Vec<String>,
}

impl ConfigChoice {
    fn preset(&self) -> &str {
        self.preset.as_deref().unwrap_or("cpu")
    }
}

/// Resolves a configuration type's preset / file / overrides (every algorithm's config
/// has the same three constructors).
macro_rules! resolve {
    ($cfg:ty, $choice:expr) => {{
        let choice: &ConfigChoice = $choice;
        let base = match &choice.file {
            Some(f) => <$cfg>::from_file(f)?,
            None => <$cfg>::preset(choice.preset())?,
        };
        base.with_overrides(&choice.overrides)?
    }};
}

/// The resolved configuration of `algo` as JSON (what its run's `config.json` will hold).
pub fn resolve_config(
    algo: Algorithm,
    choice: &ConfigChoice,
) -> Result<serde_json::Value, ExperimentError> {
    let v = match algo {
        Algorithm::Diffmorl => {
            serde_json::to_value(resolve!(diffmorl_planner::PlannerConfig, choice))
        }
        Algorithm::Bc | Algorithm::Morvs => {
            serde_json::to_value(resolve!(diffmorl_baselines::MlpPolicyConfig, choice))
        }
        Algorithm::Modt => {
            serde_json::to_value(resolve!(diffmorl_baselines::modt::ModtConfig, choice))
        }
        Algorithm::Cql => {
            serde_json::to_value(resolve!(diffmorl_baselines::cql::CqlConfig, choice))
        }
        Algorithm::Moduli => {
            serde_json::to_value(resolve!(diffmorl_baselines::moduli::ModuliConfig, choice))
        }
    };
    v.map_err(|e| ExperimentError::Other(e.to_string()))
}

/// Loads a dataset for `env_id`: its recorded environment must be `env_id`; a dataset
/// without one (a D4MORL pickle) must have the task's dimensions and is then labelled
/// with it.
pub fn load_dataset(env_id: &str, path: &Path) -> Result<Dataset, ExperimentError> {
    let mut dataset = diffmorl_data::load(path)?;
    match dataset.meta().env_id.clone() {
        Some(id) if id != env_id => {
            return Err(ExperimentError::Other(format!(
                "--env {env_id} but {} was collected on {id}",
                path.display()
            )))
        }
        Some(_) => {}
        None => {
            let env = diffmorl_envs::make_env(env_id)?;
            let s = env.spec();
            let m = dataset.meta();
            if (s.obs_dim, s.act_dim, s.n_objectives) != (m.obs_dim, m.act_dim, m.n_objectives) {
                return Err(ExperimentError::Other(format!(
                    "{} has (obs {}, act {}, objectives {}) but {env_id} has ({}, {}, {})",
                    path.display(),
                    m.obs_dim,
                    m.act_dim,
                    m.n_objectives,
                    s.obs_dim,
                    s.act_dim,
                    s.n_objectives
                )));
            }
            dataset.meta_mut().env_id = Some(env_id.to_string());
            dataset.meta_mut().objective_names = s.objective_names.clone();
        }
    }
    Ok(dataset)
}

/// Trains `algo` on `dataset` into `run_dir` (see each algorithm's module for the
/// directory layout and resuming; `dataset_name` is recorded for provenance).
#[allow(clippy::too_many_arguments)]
pub fn train_run(
    algo: Algorithm,
    choice: &ConfigChoice,
    dataset: &Dataset,
    dataset_name: &str,
    run_dir: &Path,
    resume: bool,
    device: Device,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, ExperimentError> {
    use diffmorl_baselines::mlp_policy::{self, PolicyKind};
    Ok(match algo {
        Algorithm::Diffmorl => {
            let cfg = resolve!(diffmorl_planner::PlannerConfig, choice);
            diffmorl_planner::train(
                &cfg,
                dataset,
                dataset_name,
                run_dir,
                resume,
                device,
                on_progress,
            )?
        }
        Algorithm::Bc | Algorithm::Morvs => {
            let cfg = resolve!(diffmorl_baselines::MlpPolicyConfig, choice);
            let kind = if algo == Algorithm::Bc {
                PolicyKind::Bc
            } else {
                PolicyKind::Rvs
            };
            mlp_policy::train(
                kind,
                &cfg,
                dataset,
                dataset_name,
                run_dir,
                resume,
                device,
                on_progress,
            )?
        }
        Algorithm::Modt => {
            let cfg = resolve!(diffmorl_baselines::modt::ModtConfig, choice);
            diffmorl_baselines::modt::train(
                &cfg,
                dataset,
                dataset_name,
                run_dir,
                resume,
                device,
                on_progress,
            )?
        }
        Algorithm::Cql => {
            let cfg = resolve!(diffmorl_baselines::cql::CqlConfig, choice);
            diffmorl_baselines::cql::train(
                &cfg,
                dataset,
                dataset_name,
                run_dir,
                resume,
                device,
                on_progress,
            )?
        }
        Algorithm::Moduli => {
            let cfg = resolve!(diffmorl_baselines::moduli::ModuliConfig, choice);
            diffmorl_baselines::moduli::train(
                &cfg,
                dataset,
                dataset_name,
                run_dir,
                resume,
                device,
                on_progress,
            )?
        }
    })
}

/// Sampler settings that replace a DiffMORL run's own at evaluation (all optional; other
/// algorithms refuse them).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SamplingOverrides {
    /// `ddim` or `ddpm`.
    pub sampler: Option<String>,
    /// DDIM steps.
    pub steps: Option<usize>,
    /// Guidance scale w.
    pub guidance: Option<f64>,
    /// Sampler noise scale.
    pub temperature: Option<f64>,
}

impl SamplingOverrides {
    fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    fn sampler(&self) -> Result<Option<Sampler>, ExperimentError> {
        let bad = |m: &str| Err(ExperimentError::Other(m.to_string()));
        match (self.sampler.as_deref(), self.steps) {
            (None, None) => Ok(None),
            (Some("ddpm"), None) => Ok(Some(Sampler::Ddpm)),
            (Some("ddpm"), Some(_)) => {
                bad("--steps applies to --sampler ddim only (DDPM uses all K steps)")
            }
            (Some("ddim") | None, Some(s)) => Ok(Some(Sampler::ddim(s))),
            (Some("ddim"), None) => Ok(Some(Sampler::ddim(8))),
            (Some(other), _) => bad(&format!("--sampler {other}: expected ddim or ddpm")),
        }
    }
}

/// A trained run opened for evaluation.
pub struct LoadedAgent {
    /// The algorithm its checkpoint records.
    pub algo: Algorithm,
    /// The policy or planner.
    pub agent: Box<dyn Agent>,
    /// Its training data's description.
    pub data: TrainingData,
    /// The sampler settings in use (DiffMORL), recorded with the results.
    pub sampling: serde_json::Value,
}

/// Opens the run directory (or checkpoint file) `run` by the `algo` of its checkpoint
/// (runs written before baselines existed carry none and are DiffMORL runs).
pub fn load_agent(
    run: &Path,
    device: Device,
    sampling: &SamplingOverrides,
) -> Result<LoadedAgent, ExperimentError> {
    let name = diffmorl_nets::checkpoint::read_meta_json(run)?["algo"]
        .as_str()
        .unwrap_or("diffmorl")
        .to_string();
    let algo = Algorithm::parse(&name)
        .map_err(|e| ExperimentError::Other(format!("{}: {e}", run.display())))?;
    if algo != Algorithm::Diffmorl && !sampling.is_empty() {
        return Err(ExperimentError::Other(format!(
            "--sampler, --steps, --guidance and --temperature apply to diffmorl runs; {} is a {name} run",
            run.display()
        )));
    }
    // Only DiffMORL has sampler settings to record with the results.
    let mut recorded = serde_json::Value::Null;
    let (data, agent): (TrainingData, Box<dyn Agent>) = match algo {
        Algorithm::Diffmorl => {
            let mut planner = diffmorl_planner::DiffmorlPlanner::load(run, device)?;
            planner.set_sampling(sampling.sampler()?, sampling.guidance, sampling.temperature)?;
            recorded = serde_json::to_value(planner.sampling())
                .map_err(|e| ExperimentError::Other(e.to_string()))?;
            (planner.meta().data.clone(), Box::new(planner))
        }
        Algorithm::Bc | Algorithm::Morvs => {
            let p = diffmorl_baselines::MlpPolicy::load(run, device)?;
            (p.meta().data.clone(), Box::new(p))
        }
        Algorithm::Modt => {
            let p = diffmorl_baselines::modt::Modt::load(run, device)?;
            (p.meta().data.clone(), Box::new(p))
        }
        Algorithm::Cql => {
            let p = diffmorl_baselines::cql::CqlPolicy::load(run, device)?;
            (p.meta().data.clone(), Box::new(p))
        }
        Algorithm::Moduli => {
            let p = diffmorl_baselines::moduli::Moduli::load(run, device)?;
            (p.meta().data.clone(), Box::new(p))
        }
    };
    Ok(LoadedAgent {
        algo,
        agent,
        data,
        sampling: recorded,
    })
}

/// How an evaluation is run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalSpec {
    /// Number of preferences (default: SPEC's 501 / 325).
    pub prefs: Option<usize>,
    /// Evaluation seeds (seed i is `seed + i`).
    pub seeds: usize,
    /// Episodes per preference and seed.
    pub episodes: usize,
    /// Base seed.
    pub seed: u64,
    /// Complete dataset for Return Mismatch.
    pub reference: Option<PathBuf>,
    /// Hypervolume reference point (default: the task's).
    pub hv_reference: Option<Vec<f64>>,
    /// The agent's name in the results (default: the algorithm's `--algo` name).
    pub label: Option<String>,
}

impl Default for EvalSpec {
    fn default() -> Self {
        Self {
            prefs: None,
            seeds: 3,
            episodes: 1,
            seed: 0,
            reference: None,
            hv_reference: None,
            label: None,
        }
    }
}

/// Evaluates `loaded` (from [`load_agent`]; `run` is recorded) with `spec`;
/// `on_progress(seed, progress)` sees every rollout step, `on_seed(seed, seconds)` every
/// finished seed.
pub fn evaluate(
    loaded: &mut LoadedAgent,
    run: &Path,
    spec: &EvalSpec,
    device_name: &str,
    on_progress: &mut dyn FnMut(u64, RolloutProgress),
    on_seed: &mut dyn FnMut(u64, f64),
) -> Result<EvalReport, ExperimentError> {
    if spec.seeds == 0 {
        return Err(ExperimentError::Other("seeds must be at least 1".into()));
    }
    let meta = &loaded.data;
    let env = diffmorl_envs::make_env(&meta.env_id)?;
    let n_obj = env.spec().n_objectives;
    let grid = match spec.prefs {
        Some(n) => PreferenceGrid::with_count(n_obj, n)
            .map_err(|e| ExperimentError::Other(format!("prefs: {e}")))?,
        None => PreferenceGrid::default_for(n_obj),
    };
    let mut setup = EvalSetup::for_task(
        &meta.env_id,
        spec.label.as_deref().unwrap_or(loaded.algo.algo()),
        grid.points().to_vec(),
        meta.region.clone(),
        meta.dataset_front.clone(),
    )?;
    if let Some(r) = &spec.hv_reference {
        if r.len() != n_obj {
            return Err(ExperimentError::Other(format!(
                "HV reference point {r:?} has {} values, {} has {n_obj} objectives",
                r.len(),
                meta.env_id
            )));
        }
        setup.hv_reference = r.clone();
    }
    if let Some(p) = &spec.reference {
        setup = setup.with_rm_reference(&p.display().to_string(), &diffmorl_data::load(p)?)?;
    }
    setup.settings = serde_json::json!({
        "run": run.display().to_string(),
        "sampling": loaded.sampling,
        "episodes": spec.episodes,
        "seeds": spec.seeds,
        "device": device_name,
    });
    let mut runs = Vec::new();
    for s in 0..spec.seeds as u64 {
        let seed = spec.seed + s;
        let start = std::time::Instant::now();
        let returns = run_episodes(
            loaded.agent.as_mut(),
            &setup.env_id,
            &setup.prefs,
            seed,
            spec.episodes,
            &mut |p| on_progress(seed, p),
        )?;
        on_seed(seed, start.elapsed().as_secs_f64());
        runs.push((seed, returns));
    }
    Ok(build_report(setup, runs)?)
}
