//! The two ends of a run's life that every method shares: [`start_run`] (open the run
//! directory, refuse another method's run by name, check `--resume`, write `config.json`)
//! and [`load_run`] (read a trained run's checkpoint, refusing another method's by name).
//! A method describes its checkpoint metadata once, with [`RunMeta`].

use std::path::Path;

use diffmorl_core::config::RunConfig;
/// How a configuration scales the states (re-exported for [`run_meta!`](crate::run_meta)).
pub use diffmorl_data::normaliser::StateScaling;
/// The training data's description, as [`RunMeta::data`] returns it (re-exported for
/// [`run_meta!`](crate::run_meta)).
pub use diffmorl_data::TrainingData;
use diffmorl_data::{DataError, Dataset};
use serde::de::DeserializeOwned;
use serde::Serialize;
use tch::Device;

use crate::checkpoint::{self, Checkpoint, CheckpointError};

/// What every method's `train` is asked to do, besides reporting progress: train with
/// `config` on `dataset` into `run_dir`. `C` is the method's configuration type (the
/// experiment runner passes its unresolved `ConfigChoice` the same way).
///
/// ```text
/// let request = TrainRequest::new(&cfg, &dataset, run_dir).named("demo.safetensors");
/// diffmorl_baselines::cql::train(&request, &mut |p| println!("{}", p.step))?;
/// ```
#[derive(Debug)]
pub struct TrainRequest<'a, C> {
    /// The method's configuration.
    pub config: &'a C,
    /// The training data.
    pub dataset: &'a Dataset,
    /// The dataset's name or path, recorded in the checkpoint for provenance.
    pub dataset_name: &'a str,
    /// The run directory (created, or continued when `resume`).
    pub run_dir: &'a Path,
    /// Continue the run in `run_dir` from its checkpoint (a new run refuses a directory
    /// that already holds one).
    pub resume: bool,
    /// Where the networks live.
    pub device: Device,
}

// By hand: a derive would ask `C: Clone`, and a request only borrows its configuration.
impl<C> Clone for TrainRequest<'_, C> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<C> Copy for TrainRequest<'_, C> {}

impl<'a, C> TrainRequest<'a, C> {
    /// A new run of `config` on `dataset` in `run_dir`, on the cpu, with the dataset
    /// recorded as `unnamed`.
    pub fn new(config: &'a C, dataset: &'a Dataset, run_dir: &'a Path) -> Self {
        Self {
            config,
            dataset,
            dataset_name: "unnamed",
            run_dir,
            resume: false,
            device: Device::Cpu,
        }
    }

    /// The same request with the dataset recorded as `name`.
    pub fn named(self, name: &'a str) -> Self {
        Self {
            dataset_name: name,
            ..self
        }
    }

    /// The same request, continuing the run's checkpoint when `resume`.
    pub fn resume(self, resume: bool) -> Self {
        Self { resume, ..self }
    }

    /// The same request on `device`.
    pub fn device(self, device: Device) -> Self {
        Self { device, ..self }
    }

    /// The configuration, the data, the run directory and the device, the four a training
    /// loop reads most.
    pub fn parts(&self) -> (&'a C, &'a Dataset, &'a Path, Device) {
        (self.config, self.dataset, self.run_dir, self.device)
    }

    /// The same request with another configuration (the resolved one in place of a
    /// choice of preset and overrides).
    pub fn with_config<'b, D>(&self, config: &'b D) -> TrainRequest<'b, D>
    where
        'a: 'b,
    {
        TrainRequest {
            config,
            dataset: self.dataset,
            dataset_name: self.dataset_name,
            run_dir: self.run_dir,
            resume: self.resume,
            device: self.device,
        }
    }
}

/// What a method's checkpoint metadata holds that the shared run head needs: the method's
/// name, its configuration and the description of its training data.
pub trait RunMeta: Clone + Serialize + DeserializeOwned {
    /// The method's configuration (`config.json`).
    type Config: Clone + PartialEq + Serialize + RunConfig;

    /// The method's name as `--algo` spells it (`"algo"` in the metadata).
    fn algo(&self) -> &str;
    /// The configuration the run was trained with.
    fn config(&self) -> &Self::Config;
    /// Replaces the configuration (a resumed run records the one it continues with).
    fn set_config(&mut self, config: Self::Config);
    /// The training data the run was started on.
    fn data(&self) -> &TrainingData;
    /// How `config` scales the states (recorded in the description of the training data).
    fn state_scaling(config: &Self::Config) -> StateScaling;
    /// `saved` with the keys that a resumed run may change taken from `requested`
    /// (`train.steps` for every method). `--resume` refuses any other difference.
    fn resumable(saved: &Self::Config, requested: &Self::Config) -> Self::Config;
    /// The steps of a run of `config` and how often it logs and checkpoints (starting at
    /// step 0; [`restore`](crate::restore) moves the start of a resumed run).
    fn schedule(config: &Self::Config) -> crate::Schedule;
    /// Checks of `--resume` beyond the configuration and the data (none by default).
    fn check_resume(
        _previous: &Checkpoint<Self>,
        _requested: &Self::Config,
    ) -> Result<(), CheckpointError> {
        Ok(())
    }
}

/// Implements [`RunMeta`] for a metadata struct with the fields `algo: String`,
/// `config` (of a configuration type with the shared `train: TrainSettings` and `data:
/// DataSettings` fields, [`crate::settings`]) and `data: TrainingData`, where a run is
/// `train.steps` long and `train.steps` is the only key a resumed run may change:
/// `run_meta!(CqlMeta, CqlConfig);`. A method with more to check implements the trait
/// itself.
#[macro_export]
macro_rules! run_meta {
    ($meta:ty, $config:ty) => {
        impl $crate::RunMeta for $meta {
            type Config = $config;
            fn algo(&self) -> &str {
                &self.algo
            }
            fn config(&self) -> &$config {
                &self.config
            }
            fn set_config(&mut self, config: $config) {
                self.config = config;
            }
            fn data(&self) -> &$crate::run::TrainingData {
                &self.data
            }
            fn state_scaling(config: &$config) -> $crate::run::StateScaling {
                config.data.state_scaling
            }
            fn resumable(saved: &$config, requested: &$config) -> $config {
                let mut same = saved.clone();
                same.train.steps = requested.train.steps;
                same
            }
            fn schedule(config: &$config) -> $crate::Schedule {
                config.train.schedule()
            }
        }
    };
}

/// The `algo` recorded in the checkpoint of `run` (a run directory or a checkpoint file),
/// if the file can be read; read before the metadata is parsed as one method's, so that
/// another method's run is refused by name rather than by its first foreign field.
pub fn recorded_algo(run: &Path) -> Option<String> {
    checkpoint::read_meta_json(run)
        .ok()?
        .get("algo")?
        .as_str()
        .map(str::to_string)
}

/// Validates the configuration and opens `request.run_dir` for training `algo`: a new run
/// (refusing a directory that already holds a checkpoint unless `request.resume`) gets the
/// metadata `fresh` builds from the method's name, the configuration and the description
/// of the training data (with states scaled as [`RunMeta::state_scaling`] says); with
/// `resume`, the checkpoint must be one of `algo`'s, with the same configuration up to
/// [`RunMeta::resumable`] and the same data, and its metadata is kept with the new
/// configuration. Writes `config.json` only once every check has passed, so a refused
/// resume leaves the run as it was.
///
/// Returns the checkpoint to continue from (for [`crate::restore`]) and the run's
/// metadata.
pub fn start_run<M, E>(
    request: &TrainRequest<'_, M::Config>,
    algo: &str,
    fresh: impl FnOnce(String, M::Config, TrainingData) -> Result<M, E>,
) -> Result<(Option<Checkpoint<M>>, M), E>
where
    M: RunMeta,
    E: From<CheckpointError> + From<DataError> + From<<M::Config as RunConfig>::Error>,
{
    let (run_dir, config, resume) = (request.run_dir, request.config, request.resume);
    config.validate()?;
    // Before the run directory exists: a configuration too large for the machine is
    // refused by its key instead of aborting on an allocation, and leaves nothing behind.
    let task = request.dataset.task_shape();
    config.check_task(&task)?;
    config.check_footprint(&format!("training {algo}"), &task)?;
    let total = M::schedule(config).total;
    if total == 0 {
        return Err(CheckpointError::Refused(
            "train.steps is 0: a run needs at least 1 step (it would leave no checkpoint)".into(),
        )
        .into());
    }
    // One writer per run directory: a second process training into it is refused here,
    // before it reads or writes anything there.
    std::fs::create_dir_all(run_dir)
        .and_then(|()| diffmorl_core::io::lock_dir(run_dir))
        .map_err(CheckpointError::io(run_dir))?;
    let refuse = |found: &str| CheckpointError::ResumeOtherMethod {
        dir: run_dir.to_path_buf(),
        found: found.to_string(),
        algo: algo.to_string(),
    };
    if resume {
        if let Some(found) = recorded_algo(run_dir).filter(|a| a != algo) {
            return Err(refuse(&found).into());
        }
    }
    let previous: Option<Checkpoint<M>> = checkpoint::open_run(run_dir, resume)?;
    let meta = match &previous {
        Some(p) => {
            if p.meta.algo() != algo {
                return Err(refuse(p.meta.algo()).into());
            }
            let data = p.meta.data();
            checkpoint::ensure_resumable(
                &p.path,
                &M::resumable(p.meta.config(), config),
                config,
                &data.dataset_fingerprint,
                &data.dataset_name,
                request.dataset,
            )?;
            M::check_resume(p, config)?;
            // A run cannot be resumed to fewer steps than it has: config.json would record
            // a length the checkpoint already exceeds.
            if total < p.step {
                return Err(CheckpointError::Refused(format!(
                    "--resume: {} has trained {} steps, more than the {total} this \
                     configuration runs; set train.steps so that the run is at least {} steps",
                    p.path.display(),
                    p.step,
                    p.step
                ))
                .into());
            }
            let mut meta = p.meta.clone();
            meta.set_config(config.clone());
            meta
        }
        None => fresh(
            algo.to_string(),
            config.clone(),
            TrainingData::describe(
                request.dataset,
                request.dataset_name,
                M::state_scaling(config),
            )?,
        )?,
    };
    checkpoint::write_config(run_dir, meta.config())?;
    Ok((previous, meta))
}

/// Reads the checkpoint of a trained run (a run directory or a checkpoint file) whose
/// `algo` is one of `algos`; another method's is refused by name (`what` names the
/// accepted methods in that message).
pub fn load_run<M: DeserializeOwned>(
    run: &Path,
    algos: &[&str],
    what: &str,
) -> Result<Checkpoint<M>, CheckpointError> {
    // An unreadable file gets its own message from the load below.
    if let Ok(meta) = checkpoint::read_meta_json(run) {
        let found = meta.get("algo").and_then(|a| a.as_str()).unwrap_or("?");
        if !algos.contains(&found) {
            return Err(CheckpointError::OtherMethod {
                path: run.to_path_buf(),
                found: found.to_string(),
                expected: what.to_string(),
            });
        }
    }
    Checkpoint::load(run)
}

/// Trains into a temporary run directory with `train`, then opens the result with `load`:
/// for callers that need a trained policy but no files (the grid case study, tests).
pub fn in_temporary_run<T, E: From<CheckpointError>>(
    name: &str,
    train: impl FnOnce(&Path) -> Result<(), E>,
    load: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, E> {
    let dir = tempfile::tempdir().map_err(CheckpointError::io("a temporary run"))?;
    let run = dir.path().join(name);
    train(&run)?;
    load(&run)
}
