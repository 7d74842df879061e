//! One training run and one evaluation, for every algorithm behind one interface: what
//! `diffmorl train`, `diffmorl eval` and the experiment runner all call, so that every
//! method is trained on the same data and evaluated by the same code.
//!
//! [`Algorithm`] names a registered method (`--algo`, see [`crate::methods`]);
//! [`train_run`] resolves its configuration (preset, file, `key=value` overrides) and
//! trains it into a run directory;
//! [`load_agent`] opens any run directory by the `algo` its checkpoint records;
//! [`evaluate`] rolls the agent out over a preference grid for several seeds and builds
//! the report (HV, SP, RM, per-kind breakdown).

use std::path::{Path, PathBuf};

use diffmorl_core::PreferenceGrid;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_diffusion::Sampler;
use diffmorl_eval::report::build_report;
use diffmorl_eval::rollout::RolloutProgress;
use diffmorl_eval::{run_episodes_in_batches, Agent, EvalReport, EvalSetup};
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use serde::{Deserialize, Serialize};
use tch::Device;

pub use crate::method::{Algorithm, TrainRequest};
use crate::ExperimentError;

/// How a run's configuration is chosen: a preset, optionally replaced by a config file,
/// then `key=value` overrides.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfigChoice {
    /// `cpu` (default) or `paper`.
    pub preset: Option<String>,
    /// A `.toml` or `.json` file of the algorithm's configuration (unset keys: defaults).
    pub file: Option<PathBuf>,
    /// `key=value` overrides, e.g. `train.steps=5000` (or its alias `train_steps=5000`).
    pub overrides: Vec<String>,
}

/// The resolved configuration of `algo` as JSON (what its run's `config.json` will hold).
pub fn resolve_config(
    algo: Algorithm,
    choice: &ConfigChoice,
) -> Result<serde_json::Value, ExperimentError> {
    algo.method().resolve_config(choice)
}

/// Loads a dataset for `env_id`: its recorded environment must be `env_id`; a dataset
/// without one (a D4MORL pickle) must have the task's dimensions and is then labelled
/// with it.
pub fn load_dataset(env_id: &str, path: &Path) -> Result<Dataset, ExperimentError> {
    let mut dataset = diffmorl_data::load(path)?;
    match dataset.meta().env_id.clone() {
        Some(id) if id != env_id => {
            return Err(ExperimentError::OtherTask {
                path: path.to_path_buf(),
                recorded: id,
                asked: env_id.to_string(),
            })
        }
        Some(_) => {}
        None => {
            let env = diffmorl_envs::make_env(env_id)?;
            let s = env.spec();
            dataset
                .meta()
                .check_fits(s)
                .map_err(|message| ExperimentError::File {
                    path: path.to_path_buf(),
                    message,
                })?;
            dataset.meta_mut().env_id = Some(env_id.to_string());
            dataset.meta_mut().objective_names = s.objective_names.clone();
        }
    }
    Ok(dataset)
}

/// Trains `algo` as `request` asks (see each method's crate for the run directory's
/// layout and resuming). A run refused or failed before its first checkpoint leaves no
/// trace of itself: the `config.json` and lock file it made go again, and so does the
/// run directory when it made it and nothing else is there.
pub fn train_run(
    algo: Algorithm,
    request: &TrainRequest<'_>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, ExperimentError> {
    use diffmorl_core::io::LOCK_FILE;
    use diffmorl_train::checkpoint::CHECKPOINT_FILE;
    let dir = request.run_dir;
    let made = diffmorl_core::io::MadeHere::before(dir, &["config.json", LOCK_FILE]);
    made.clean_up_after(CHECKPOINT_FILE, || {
        algo.method().train(request, on_progress)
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
    /// DiffMORL's `return_target` (left out when unset, so that older records compare
    /// equal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub return_target: Option<diffmorl_planner::ReturnTarget>,
    /// DiffMORL's `support` (left out when unset, as `return_target`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub support: Option<diffmorl_planner::PreferenceSupport>,
}

/// Reads `--support`: `extrapolate`, `nearest`, `nearest:MARGIN` or
/// `nearest:MARGIN:MIN_UTILITY` (both numbers in [0, 1]).
fn parse_support(s: &str) -> Result<diffmorl_planner::PreferenceSupport, ExperimentError> {
    use diffmorl_planner::PreferenceSupport;
    let refuse = |why: &str| ExperimentError::bad_value("support", format!("--support {s}: {why}"));
    let number = |x: &str, what: &str| match x.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(refuse(&format!("the {what} must be a number in [0, 1]"))),
    };
    let mut parts = s.split(':');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some("extrapolate"), None, _, _) => Ok(PreferenceSupport::Extrapolate),
        (Some("nearest"), margin, min_utility, None) => Ok(PreferenceSupport::Nearest {
            margin: margin.map_or(Ok(0.0), |m| number(m, "margin"))?,
            min_utility: min_utility.map_or(Ok(0.0), |u| number(u, "minimum utility"))?,
        }),
        _ => Err(refuse(
            "expected extrapolate, nearest, nearest:MARGIN or nearest:MARGIN:MIN_UTILITY",
        )),
    }
}

impl SamplingOverrides {
    /// Parses the command line's `--return-target` (`unit` | `front`) and `--support`
    /// (`extrapolate` | `nearest[:MARGIN[:MIN_UTILITY]]`) into these settings' fields.
    pub fn with_conditioning(
        mut self,
        return_target: Option<&str>,
        support: Option<&str>,
    ) -> Result<Self, ExperimentError> {
        use diffmorl_planner::ReturnTarget;
        self.return_target = match return_target {
            None => None,
            Some("unit") => Some(ReturnTarget::Unit),
            Some("front") => Some(ReturnTarget::Front),
            Some(other) => {
                return Err(ExperimentError::bad_value(
                    "return_target",
                    format!("--return-target {other}: expected unit or front"),
                ))
            }
        };
        self.support = match support {
            None => None,
            Some(s) => Some(parse_support(s)?),
        };
        Ok(self)
    }

    /// Checks the guidance scale and the temperature against the sampler's bounds
    /// ([`diffmorl_diffusion::check_guidance`], [`diffmorl_diffusion::check_temperature`]),
    /// so that a bad value fails before the run is opened, not in the rollouts.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let check = |key: &str, r: diffmorl_diffusion::Result<()>| {
            r.map_err(|e| ExperimentError::bad_value(key, e))
        };
        if let Some(w) = self.guidance {
            check("guidance", diffmorl_diffusion::check_guidance(w))?;
        }
        if let Some(t) = self.temperature {
            check("temperature", diffmorl_diffusion::check_temperature(t))?;
        }
        Ok(())
    }

    /// The sampler these settings select (`None`: the run's own).
    pub fn sampler(&self) -> Result<Option<Sampler>, ExperimentError> {
        let bad = |m: &str| Err(ExperimentError::bad_value("sampler", m));
        match (self.sampler.as_deref(), self.steps) {
            (None, None) => Ok(None),
            (Some("ddpm"), None) => Ok(Some(Sampler::Ddpm)),
            (Some("ddpm"), Some(_)) => {
                bad("--steps applies to --sampler ddim and dpm2m only (DDPM uses all K steps)")
            }
            (Some("ddim") | None, Some(s)) => Ok(Some(Sampler::ddim(s))),
            (Some("ddim"), None) => Ok(Some(Sampler::ddim(8))),
            (Some("dpm2m"), s) => Ok(Some(Sampler::DpmSolver2m {
                steps: s.unwrap_or(8),
            })),
            (Some(other), _) => bad(&format!("--sampler {other}: expected ddim, ddpm or dpm2m")),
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
    sampling.validate()?;
    let name = diffmorl_train::checkpoint::read_meta_json(run)?["algo"]
        .as_str()
        .unwrap_or("diffmorl")
        .to_string();
    let algo = Algorithm::parse(&name).map_err(|e| ExperimentError::file(run, e))?;
    let opened = algo.method().load(run, device, sampling)?;
    check_task_dimensions(run, &opened.data)?;
    Ok(LoadedAgent {
        algo,
        agent: opened.agent,
        data: opened.data,
        sampling: opened.sampling,
    })
}

/// Refuses a run whose recorded task is not the one its networks were built for: the
/// state, action and objective counts the checkpoint records (which the networks' weight
/// shapes were checked against when they loaded) must be the task's. An edited or
/// mislabelled `meta.env_id` would otherwise run a network on observations of another
/// size, or label its returns with another task's objectives.
fn check_task_dimensions(run: &Path, data: &TrainingData) -> Result<(), ExperimentError> {
    let env = diffmorl_envs::make_env(&data.env_id).map_err(|e| ExperimentError::file(run, e))?;
    let spec = env.spec();
    let recorded = (data.obs_dim, data.act_dim, data.n_objectives);
    let task = (spec.obs_dim, spec.act_dim, spec.n_objectives);
    if recorded != task {
        return Err(ExperimentError::file(
            run,
            format!(
                "the checkpoint's networks take {} states, {} actions and {} objectives, \
                 but its task {} has {}, {} and {} (meta.env_id does not match the networks)",
                recorded.0, recorded.1, recorded.2, data.env_id, task.0, task.1, task.2
            ),
        ));
    }
    Ok(())
}

/// How an evaluation is run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalSpec {
    /// Number of preferences (default: 501 / 325, the grids of PEDA's and MODULI's evaluations).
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
    /// Most preferences rolled out at once (default [`diffmorl_eval::DEFAULT_BATCH`]):
    /// more are run in batches of this size, which bounds the evaluation's memory; the
    /// environments' seeds do not depend on it.
    pub batch: usize,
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
            batch: diffmorl_eval::DEFAULT_BATCH,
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
        return Err(ExperimentError::bad_value(
            "seeds",
            "seeds must be at least 1",
        ));
    }
    if spec.batch == 0 {
        return Err(ExperimentError::bad_value(
            "batch",
            "batch must be at least 1",
        ));
    }
    let meta = &loaded.data;
    let env = diffmorl_envs::make_env(&meta.env_id)?;
    let n_obj = env.spec().n_objectives;
    let grid = match spec.prefs {
        Some(n) => PreferenceGrid::with_count(n_obj, n)
            .map_err(|e| ExperimentError::bad_value("prefs", format!("prefs: {e}")))?,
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
            return Err(ExperimentError::bad_value(
                "hv_reference",
                format!(
                    "HV reference point {r:?} has {} values, {} has {n_obj} objectives",
                    r.len(),
                    meta.env_id
                ),
            ));
        }
        // Checked before the rollouts, not when the report is built: a reference so far
        // below the returns that the HV overflows even for the training data's front.
        if !meta.dataset_front.is_empty()
            && !diffmorl_metrics::hypervolume(&meta.dataset_front, r).is_ok_and(f64::is_finite)
        {
            return Err(ExperimentError::bad_value(
                "hv_reference",
                format!(
                    "HV reference point {r:?}: the hypervolume of the training data's front \
                     against it is not a finite 64-bit number; choose a reference point near \
                     the returns (the origin for the D4MORL tasks)"
                ),
            ));
        }
        setup.hv_reference = r.clone();
    }
    if let Some(p) = &spec.reference {
        // The reference must be a dataset of the run's task: another task's data with as
        // many objectives would give a Return Mismatch that means nothing.
        let reference = load_dataset(&meta.env_id, p).map_err(|e| e.within("--reference"))?;
        setup = setup.with_rm_reference(&p.display().to_string(), &reference)?;
    }
    // The checkpoint's training step: `global_step` of the evaluation's metrics.jsonl.
    setup.train_steps = diffmorl_train::checkpoint::read_step(run).ok();
    setup.settings = serde_json::json!({
        "run": run.display().to_string(),
        "sampling": loaded.sampling,
        "episodes": spec.episodes,
        "seeds": spec.seeds,
        "batch": spec.batch,
        "device": device_name,
    });
    let mut runs = Vec::new();
    for s in 0..spec.seeds as u64 {
        let seed = spec.seed + s;
        let start = std::time::Instant::now();
        let returns = run_episodes_in_batches(
            loaded.agent.as_mut(),
            &setup.env_id,
            &setup.prefs,
            seed,
            spec.episodes,
            spec.batch,
            &mut |p| on_progress(seed, p),
        )?;
        on_seed(seed, start.elapsed().as_secs_f64());
        runs.push((seed, returns));
    }
    Ok(build_report(setup, runs)?)
}

#[cfg(test)]
mod error_tests {
    use super::*;

    #[test]
    fn bad_arguments_name_their_key_without_parsing_the_message() {
        let key_of = |r: Result<SamplingOverrides, ExperimentError>| {
            r.err().and_then(|e| e.key().map(str::to_string))
        };
        let base = SamplingOverrides::default;
        assert_eq!(
            key_of(base().with_conditioning(Some("half"), None)).as_deref(),
            Some("return_target")
        );
        assert_eq!(
            key_of(base().with_conditioning(None, Some("nearest:2"))).as_deref(),
            Some("support")
        );
        for bad in [
            "nearest:0.02:1.5",
            "nearest:0.02:x",
            "nearest:0:0:0",
            "extrapolate:1",
        ] {
            assert_eq!(
                key_of(base().with_conditioning(None, Some(bad))).as_deref(),
                Some("support"),
                "{bad}"
            );
        }
        use diffmorl_planner::PreferenceSupport;
        let support = |s: &str| base().with_conditioning(None, Some(s)).unwrap().support;
        let nearest = |margin, min_utility| {
            Some(PreferenceSupport::Nearest {
                margin,
                min_utility,
            })
        };
        assert_eq!(support("nearest"), nearest(0.0, 0.0));
        assert_eq!(support("nearest:0.02"), nearest(0.02, 0.0));
        assert_eq!(support("nearest:0.02:0.5"), nearest(0.02, 0.5));
        assert_eq!(support("extrapolate"), Some(PreferenceSupport::Extrapolate));
        let hot = SamplingOverrides {
            temperature: Some(1e9),
            ..SamplingOverrides::default()
        };
        let e = hot.validate().unwrap_err();
        assert_eq!(e.key(), Some("temperature"), "{e}");
        let odd = SamplingOverrides {
            sampler: Some("euler".into()),
            ..SamplingOverrides::default()
        };
        let e = odd.sampler().unwrap_err();
        assert_eq!(e.key(), Some("sampler"), "{e}");
        assert!(
            e.to_string().starts_with("--sampler euler: expected"),
            "{e}"
        );
        // A method's configuration error keeps its key too.
        let e = resolve_config(
            Algorithm::parse("bc").unwrap(),
            &ConfigChoice {
                preset: None,
                file: None,
                overrides: vec!["learning_rate=-1".into()],
            },
        )
        .unwrap_err();
        assert_eq!(e.key(), Some("learning_rate"), "{e}");
        // Inside an experiment file's algorithm the key is still read, under the same line.
        let within = e.within("algorithm BC(P)");
        assert_eq!(within.key(), Some("learning_rate"));
        assert!(
            within.to_string().starts_with("algorithm BC(P): config: "),
            "{within}"
        );
    }
}
