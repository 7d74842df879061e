//! The two ends of a run's life that every method shares: [`start_run`] (open the run
//! directory, refuse another method's run by name, check `--resume`, write `config.json`)
//! and [`load_run`] (read a trained run's checkpoint, refusing another method's by name).
//! A method's checkpoint metadata is one [`RunMeta`]: its name, its configuration (a
//! [`MethodConfig`]), what it records besides, and its training data.

use std::path::Path;

use diffmorl_core::config::RunConfig;
/// The training data's description, as [`RunMeta::data`] holds it.
pub use diffmorl_data::TrainingData;
use diffmorl_data::{DataError, Dataset};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use tch::Device;

use crate::checkpoint::{self, Checkpoint, CheckpointError};
use crate::{DataSettings, TrainSettings};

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

/// The settings every method's configuration nests: [`TrainSettings`] as `train` and
/// [`DataSettings`] as `data`. [`shared_settings!`](crate::shared_settings) implements it
/// for a configuration with those two fields.
pub trait SharedSettings {
    /// The schedule (`train`).
    fn train_settings(&self) -> &TrainSettings;
    /// The schedule, to change (a resumed run takes the requested `train.steps`).
    fn train_settings_mut(&mut self) -> &mut TrainSettings;
    /// The augmentation and state scaling (`data`).
    fn data_settings(&self) -> &DataSettings;
}

/// Implements [`SharedSettings`] for a configuration whose fields `train` and `data` are
/// the shared settings: `diffmorl_train::shared_settings!(CqlConfig);`.
#[macro_export]
macro_rules! shared_settings {
    ($config:ty) => {
        impl $crate::run::SharedSettings for $config {
            fn train_settings(&self) -> &$crate::TrainSettings {
                &self.train
            }
            fn train_settings_mut(&mut self) -> &mut $crate::TrainSettings {
                &mut self.train
            }
            fn data_settings(&self) -> &$crate::DataSettings {
                &self.data
            }
        }
    };
}

/// A method's configuration as the shared run head reads it: its shared settings, the keys
/// a resumed run may change, and the checks of `--resume` that only the method knows. The
/// defaults fit a run that is `train.steps` long and may change only that on `--resume`
/// (`impl MethodConfig for CqlConfig {}`); MODULI's slider phase overrides them.
pub trait MethodConfig: Clone + PartialEq + Serialize + RunConfig + SharedSettings {
    /// `saved` with the keys that a resumed run may change taken from `requested`:
    /// `train.steps` by default. `--resume` refuses any other difference.
    fn resumable(saved: &Self, requested: &Self) -> Self {
        let mut same = saved.clone();
        same.train_settings_mut().steps = requested.train_settings().steps;
        same
    }

    /// The steps of a run of this configuration and how often it logs and checkpoints
    /// (starting at step 0; [`restore`](crate::restore) moves the start of a resumed
    /// run): `train`'s by default.
    fn schedule(&self) -> crate::Schedule {
        self.train_settings().schedule()
    }

    /// Checks of `--resume` beyond the configuration and the data, given the saved
    /// configuration, the steps the checkpoint at `path` has trained and the requested
    /// configuration (none by default).
    fn check_resume(
        _saved: &Self,
        _trained: usize,
        _path: &Path,
        _requested: &Self,
    ) -> Result<(), CheckpointError> {
        Ok(())
    }
}

/// A method's checkpoint metadata: the method's name, the configuration it trained with,
/// what the method records besides (`extra`, whose fields sit beside the others in the
/// JSON: MODT(P)'s `max_ep_len`, for one) and the description of its training data.
///
/// Reading it also reads the layouts of earlier versions: a configuration written flat,
/// before the shared settings were nested
/// ([`nest_flat_keys`](diffmorl_core::config::nest_flat_keys)), the configuration's own
/// changes ([`RunConfig::upgrade_recorded`]), and DiffMORL's metadata of before this
/// struct, whose training data's fields stood beside `algo` and `config` instead of under
/// `data`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMeta<C, X = NoExtra> {
    /// The method's name as `--algo` spells it.
    pub algo: String,
    /// The exact configuration of the run.
    pub config: C,
    /// What the method records besides.
    #[serde(flatten)]
    pub extra: X,
    /// The training data: task, dimensions, normaliser, preference support and front.
    pub data: TrainingData,
}

/// The `extra` of a method that records nothing besides its configuration and data.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NoExtra {}

impl<'de, C, X> Deserialize<'de> for RunMeta<C, X>
where
    C: RunConfig,
    X: DeserializeOwned,
{
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        #[derive(Deserialize)]
        #[serde(bound = "C: DeserializeOwned, X: DeserializeOwned")]
        struct Layout<C, X> {
            algo: String,
            config: C,
            #[serde(flatten)]
            extra: X,
            data: TrainingData,
        }
        let mut v = serde_json::Value::deserialize(d)?;
        let o = v
            .as_object_mut()
            .ok_or_else(|| D::Error::custom("run metadata: expected a JSON object"))?;
        if !o.contains_key("data") {
            // DiffMORL's metadata of before: the data's fields beside `algo` and `config`
            // (it recorded nothing besides).
            let mut data = std::mem::take(o);
            for key in ["algo", "config"] {
                if let Some(value) = data.remove(key) {
                    o.insert(key.into(), value);
                }
            }
            o.insert("data".into(), data.into());
        }
        if let Some(config) = o.get_mut("config") {
            diffmorl_core::config::nest_flat_keys(config);
            C::upgrade_recorded(config);
        }
        let l: Layout<C, X> = serde_json::from_value(v).map_err(D::Error::custom)?;
        Ok(Self {
            algo: l.algo,
            config: l.config,
            extra: l.extra,
            data: l.data,
        })
    }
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
/// metadata of the method's name, the configuration, the description of the training
/// data (with states scaled as the configuration's `data.state_scaling` says) and what
/// `extra` builds from the configuration and that description (which it may complete:
/// DiffMORL adds the data's preference quality); with `resume`, the checkpoint
/// must be one of `algo`'s, with the same configuration up to
/// [`MethodConfig::resumable`] and the same data, and its metadata is kept with the new
/// configuration. Writes `config.json` only once every check has passed, so a refused
/// resume leaves the run as it was.
///
/// Returns the checkpoint to continue from (for [`crate::restore`]) and the run's
/// metadata.
#[allow(clippy::type_complexity)]
pub fn start_run<C, X, E>(
    request: &TrainRequest<'_, C>,
    algo: &str,
    extra: impl FnOnce(&C, &mut TrainingData) -> Result<X, E>,
) -> Result<(Option<Checkpoint<RunMeta<C, X>>>, RunMeta<C, X>), E>
where
    C: MethodConfig,
    X: Clone + Serialize + DeserializeOwned,
    E: From<CheckpointError> + From<DataError> + From<C::Error>,
{
    let (run_dir, config, resume) = (request.run_dir, request.config, request.resume);
    config.validate()?;
    // Before the run directory exists: a configuration too large for the machine is
    // refused by its key instead of aborting on an allocation, and leaves nothing behind.
    let task = request.dataset.task_shape();
    config.check_task(&task)?;
    config.check_footprint(&format!("training {algo}"), &task)?;
    let total = config.schedule().total;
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
    let previous: Option<Checkpoint<RunMeta<C, X>>> = checkpoint::open_run(run_dir, resume)?;
    let meta = match &previous {
        Some(p) => {
            if p.meta.algo != algo {
                return Err(refuse(&p.meta.algo).into());
            }
            let data = &p.meta.data;
            checkpoint::ensure_resumable(
                &p.path,
                &C::resumable(&p.meta.config, config),
                config,
                &data.dataset_fingerprint,
                &data.dataset_name,
                request.dataset,
            )?;
            C::check_resume(&p.meta.config, p.step, &p.path, config)?;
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
            RunMeta {
                config: config.clone(),
                ..p.meta.clone()
            }
        }
        None => {
            let mut data = TrainingData::describe(
                request.dataset,
                request.dataset_name,
                config.data_settings().state_scaling,
            )?;
            let extra = extra(config, &mut data)?;
            RunMeta {
                algo: algo.to_string(),
                config: config.clone(),
                extra,
                data,
            }
        }
    };
    checkpoint::write_config(run_dir, &meta.config)?;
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
