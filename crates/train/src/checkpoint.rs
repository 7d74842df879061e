//! Checkpoints: one safetensors file per run directory, written atomically, shared by
//! the DiffMORL planner and the baselines.
//!
//! Tensors: `model.<var>` (live weights), `ema.<var>` (an exponential average, where the
//! algorithm keeps one), `adam_m.<var>` / `adam_v.<var>` (optimiser moments), all
//! float32. Metadata: `format = "diffmorl-checkpoint"`, `version = "1"`, `step`, `adam_t`,
//! and `meta`, the JSON of the algorithm's metadata type `M` (config, normaliser, task,
//! preference support, dataset fingerprint) — everything needed to act or to resume
//! without the training script.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use diffmorl_core::tensorfile::{write_safetensors, TensorData, TensorEntry};
use diffmorl_core::OverwritePolicy;
use safetensors::SafeTensors;
use serde::de::DeserializeOwned;
use serde::Serialize;
use tch::{nn::VarStore, Device, Kind, Tensor};

/// A checkpoint or run-directory problem; every message names the file (the command
/// line prints it as one line). Callers match the case: a missing file is an [`Io`]
/// error of kind `NotFound` ([`CheckpointError::is_missing`]), another method's run is
/// [`OtherMethod`] or [`ResumeOtherMethod`], a changed setting is [`ResumeChangedConfig`]
/// with the keys.
///
/// [`Io`]: CheckpointError::Io
/// [`OtherMethod`]: CheckpointError::OtherMethod
/// [`ResumeOtherMethod`]: CheckpointError::ResumeOtherMethod
/// [`ResumeChangedConfig`]: CheckpointError::ResumeChangedConfig
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file or folder of the run could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a diffmorl checkpoint, or it is damaged (`what` says how).
    #[error("{}: {what}", path.display())]
    Malformed {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A checkpoint tensor the network needs is not there.
    #[error("{}: tensor '{key}' is missing", path.display())]
    MissingTensor {
        /// The checkpoint file.
        path: PathBuf,
        /// The tensor's name (`model.…`, `ema.…`).
        key: String,
    },
    /// A checkpoint tensor has another shape than the network's variable.
    #[error("{}: '{key}' has shape {found:?}, the network expects {expected:?}", path.display())]
    Shape {
        /// The checkpoint file.
        path: PathBuf,
        /// The tensor's name.
        key: String,
        /// Its shape in the file.
        found: Vec<i64>,
        /// The variable's shape.
        expected: Vec<i64>,
    },
    /// The run was written by another method than the one that opens it.
    #[error("{}: a '{found}' checkpoint, not a {expected} one", path.display())]
    OtherMethod {
        /// The run directory or checkpoint.
        path: PathBuf,
        /// The method that wrote it.
        found: String,
        /// The methods accepted, in words.
        expected: String,
    },
    /// A new run into a directory that already holds one.
    #[error(
        "{} already holds a run ({}); pass --resume to continue it or choose another --out",
        dir.display(),
        checkpoint.display()
    )]
    AlreadyHoldsARun {
        /// The run directory.
        dir: PathBuf,
        /// Its checkpoint.
        checkpoint: PathBuf,
    },
    /// `--resume` where there is no checkpoint.
    #[error("--resume: {} does not exist", checkpoint.display())]
    NothingToResume {
        /// The checkpoint looked for.
        checkpoint: PathBuf,
    },
    /// `--resume` of another method's run.
    #[error("--resume: {} holds a '{found}' run, not '{algo}'", dir.display())]
    ResumeOtherMethod {
        /// The run directory.
        dir: PathBuf,
        /// The method that wrote it.
        found: String,
        /// The method asked for.
        algo: String,
    },
    /// `--resume` with another configuration than the run's (only `train.steps` may
    /// change).
    #[error(
        "--resume: the configuration differs from the one {} was trained with in {} (only \
         train.steps may change)",
        checkpoint.display(),
        if keys.is_empty() { "some key".to_string() } else { keys.join(", ") }
    )]
    ResumeChangedConfig {
        /// The checkpoint.
        checkpoint: PathBuf,
        /// The keys that differ.
        keys: Vec<String>,
    },
    /// `--resume` on other data than the run's.
    #[error(
        "--resume: the dataset differs from the one {} was trained on ({dataset})",
        checkpoint.display()
    )]
    ResumeChangedData {
        /// The checkpoint.
        checkpoint: PathBuf,
        /// The dataset's name.
        dataset: String,
    },
    /// A run or a resume that cannot be done as asked (the message says why and what to
    /// change).
    #[error("{0}")]
    Refused(String),
}

impl CheckpointError {
    /// `path`'s I/O error `source`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| CheckpointError::Io { path, source }
    }

    /// Whether the error is a file that is not there.
    pub fn is_missing(&self) -> bool {
        matches!(self, CheckpointError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
            || matches!(self, CheckpointError::NothingToResume { .. })
    }
}

/// File name of the checkpoint inside a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// `format` metadata value.
pub const FORMAT_NAME: &str = "diffmorl-checkpoint";
/// Current version.
pub const FORMAT_VERSION: u32 = 1;

/// A loaded checkpoint with metadata of type `M`.
pub struct Checkpoint<M> {
    /// Path it was read from.
    pub path: PathBuf,
    /// Steps completed.
    pub step: usize,
    /// Adam update count.
    pub adam_t: i64,
    /// Metadata.
    pub meta: M,
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
}

fn to_f32(t: &Tensor) -> Vec<f32> {
    let flat = t
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous()
        .view(-1);
    Vec::<f32>::try_from(&flat).expect("float tensor")
}

/// Everything that goes into a checkpoint.
pub struct CheckpointParts<'a, M> {
    /// Steps completed.
    pub step: usize,
    /// Metadata.
    pub meta: &'a M,
    /// Live weights.
    pub model: &'a VarStore,
    /// EMA weights by variable name, for algorithms that keep an average.
    pub ema: Option<&'a BTreeMap<String, Tensor>>,
    /// Optimiser.
    pub adam: &'a diffmorl_nets::optim::Adam,
}

/// Writes a checkpoint atomically to `run_dir/checkpoint.safetensors`, replacing the
/// previous one (the run directory belongs to this run).
pub fn save<M: Serialize>(
    run_dir: &Path,
    parts: &CheckpointParts<'_, M>,
) -> Result<PathBuf, CheckpointError> {
    let mut owned: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let mut vars: Vec<(String, Tensor)> = parts.model.variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, t) in &vars {
        let shape = t.size().iter().map(|&d| d as usize).collect::<Vec<_>>();
        owned.push((format!("model.{name}"), shape.clone(), to_f32(t)));
        if let Some(ema) = parts.ema {
            let e = ema.get(name).ok_or_else(|| {
                CheckpointError::Refused(format!("EMA has no average for variable '{name}'"))
            })?;
            owned.push((format!("ema.{name}"), shape, to_f32(e)));
        }
    }
    for ((name, m), v) in parts
        .adam
        .names()
        .iter()
        .zip(&parts.adam.m)
        .zip(&parts.adam.v)
    {
        let shape = m.size().iter().map(|&d| d as usize).collect::<Vec<_>>();
        owned.push((format!("adam_m.{name}"), shape.clone(), to_f32(m)));
        owned.push((format!("adam_v.{name}"), shape, to_f32(v)));
    }
    let entries: Vec<TensorEntry<'_>> = owned
        .iter()
        .map(|(n, s, d)| TensorEntry::new(n.clone(), s.clone(), TensorData::F32(d)))
        .collect();
    let metadata = BTreeMap::from([
        ("format".to_string(), FORMAT_NAME.to_string()),
        ("version".to_string(), FORMAT_VERSION.to_string()),
        ("step".to_string(), parts.step.to_string()),
        ("adam_t".to_string(), parts.adam.t.to_string()),
        (
            "meta".to_string(),
            serde_json::to_string(parts.meta).expect("meta serialises"),
        ),
    ]);
    let path = run_dir.join(CHECKPOINT_FILE);
    write_safetensors(&path, OverwritePolicy::Replace, &entries, &metadata)
        .map_err(CheckpointError::io(&path))?;
    Ok(path)
}

/// The `meta` JSON of a checkpoint without parsing it into a type (e.g. to read which
/// algorithm wrote it).
pub fn read_meta_json(run: &Path) -> Result<serde_json::Value, CheckpointError> {
    let (path, md) = read_header_metadata(run)?;
    let err = |what: String| CheckpointError::Malformed {
        path: path.clone(),
        what,
    };
    let m = md
        .get("meta")
        .and_then(|m| m.as_str())
        .ok_or_else(|| err("no 'meta'".into()))?;
    parse_meta(m).map_err(|e| err(format!("bad 'meta': {e}")))
}

/// A checkpoint's `meta` JSON as `M` (a method's [`RunMeta`](crate::RunMeta), which reads
/// the layouts of earlier versions too).
fn parse_meta<M: DeserializeOwned>(m: &str) -> Result<M, serde_json::Error> {
    serde_json::from_str(m)
}

/// The training steps a checkpoint holds (its `step` metadata), read from the header
/// only.
pub fn read_step(run: &Path) -> Result<usize, CheckpointError> {
    let (path, md) = read_header_metadata(run)?;
    md.get("step")
        .and_then(|s| s.as_str())
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| CheckpointError::Malformed {
            path,
            what: "no 'step'".into(),
        })
}

/// The checkpoint's path and the `__metadata__` object of its header (`Null` if it has
/// none); the tensors are not read.
fn read_header_metadata(run: &Path) -> Result<(PathBuf, serde_json::Value), CheckpointError> {
    use std::io::Read;
    let path = checkpoint_path(run);
    let not_a_checkpoint = |e: String| CheckpointError::Malformed {
        path: path.clone(),
        what: format!("not a checkpoint ({e})"),
    };
    // Only the header: a safetensors file starts with its length (u64, little-endian) and
    // the JSON header, whose `__metadata__` holds `meta`; the tensors are not read.
    let mut file = std::fs::File::open(&path).map_err(CheckpointError::io(&path))?;
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|e| not_a_checkpoint(e.to_string()))?;
    let len = u64::from_le_bytes(len);
    let file_len = file.metadata().map_err(CheckpointError::io(&path))?.len();
    if len > file_len.saturating_sub(8) {
        return Err(not_a_checkpoint(format!(
            "header of {len} bytes in a file of {file_len}"
        )));
    }
    let mut header = vec![0u8; len as usize];
    file.read_exact(&mut header)
        .map_err(|e| not_a_checkpoint(e.to_string()))?;
    let mut header: serde_json::Value =
        serde_json::from_slice(&header).map_err(|e| not_a_checkpoint(e.to_string()))?;
    let md = header
        .get_mut("__metadata__")
        .map(serde_json::Value::take)
        .unwrap_or_default();
    Ok((path, md))
}

fn checkpoint_path(run: &Path) -> PathBuf {
    if run.is_dir() {
        run.join(CHECKPOINT_FILE)
    } else {
        run.to_path_buf()
    }
}

impl<M: DeserializeOwned> Checkpoint<M> {
    /// Reads `run_dir/checkpoint.safetensors` (or a checkpoint file given directly).
    pub fn load(run: &Path) -> Result<Self, CheckpointError> {
        let path = checkpoint_path(run);
        let err = |what: String| CheckpointError::Malformed {
            path: path.clone(),
            what,
        };
        let bytes = std::fs::read(&path).map_err(CheckpointError::io(&path))?;
        let (_, header) = SafeTensors::read_metadata(&bytes)
            .map_err(|e| err(format!("not a checkpoint ({e})")))?;
        let md = header.metadata().clone().unwrap_or_default();
        if md.get("format").map(String::as_str) != Some(FORMAT_NAME) {
            return Err(err(format!(
                "metadata 'format' is {:?}, expected \"{FORMAT_NAME}\"",
                md.get("format")
            )));
        }
        let version: u32 = md
            .get("version")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| err("no version".into()))?;
        if version > FORMAT_VERSION {
            return Err(err(format!(
                "checkpoint version {version} is newer than this diffmorl reads ({FORMAT_VERSION})"
            )));
        }
        let step = md
            .get("step")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| err("no 'step'".into()))?;
        let adam_t = md
            .get("adam_t")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| err("no 'adam_t'".into()))?;
        let meta: M = md
            .get("meta")
            .ok_or_else(|| err("no 'meta'".into()))
            .and_then(|m| parse_meta(m).map_err(|e| err(format!("bad 'meta': {e}"))))?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| err(format!("corrupt ({e})")))?;
        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(err(format!(
                    "tensor '{name}' is {:?}, expected F32",
                    view.dtype()
                )));
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(err(format!(
                    "tensor '{name}' has a non-finite value at {i}"
                )));
            }
            tensors.insert(name, (view.shape().to_vec(), data));
        }
        Ok(Self {
            path,
            step,
            adam_t,
            meta,
            tensors,
        })
    }
}

impl<M> Checkpoint<M> {
    /// The tensor `prefix.name` on `device`.
    pub fn tensor(
        &self,
        prefix: &str,
        name: &str,
        device: Device,
    ) -> Result<Tensor, CheckpointError> {
        let key = format!("{prefix}.{name}");
        let (shape, data) =
            self.tensors
                .get(&key)
                .ok_or_else(|| CheckpointError::MissingTensor {
                    path: self.path.clone(),
                    key: key.clone(),
                })?;
        let shape: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
        Ok(Tensor::from_slice(data)
            .view(shape.as_slice())
            .to_device(device))
    }

    /// Copies the `prefix` weights (`model` or `ema`) into every variable of `vs`.
    pub fn load_into(&self, prefix: &str, vs: &mut VarStore) -> Result<(), CheckpointError> {
        let _g = tch::no_grad_guard();
        let device = vs.device();
        for (name, mut var) in vs.variables() {
            let t = self.tensor(prefix, &name, device)?;
            if t.size() != var.size() {
                return Err(CheckpointError::Shape {
                    path: self.path.clone(),
                    key: format!("{prefix}.{name}"),
                    found: t.size(),
                    expected: var.size(),
                });
            }
            var.copy_(&t);
        }
        Ok(())
    }
}

/// Opens a run directory for training: `None` for a new run (refusing a directory that
/// already holds a checkpoint unless `resume`), the checkpoint to continue from with
/// `resume` (refusing a missing one).
pub fn open_run<M: DeserializeOwned>(
    run_dir: &Path,
    resume: bool,
) -> Result<Option<Checkpoint<M>>, CheckpointError> {
    let ckpt_path = run_dir.join(CHECKPOINT_FILE);
    if ckpt_path.exists() {
        if !resume {
            return Err(CheckpointError::AlreadyHoldsARun {
                dir: run_dir.to_path_buf(),
                checkpoint: ckpt_path,
            });
        }
        Ok(Some(Checkpoint::load(run_dir)?))
    } else if resume {
        Err(CheckpointError::NothingToResume {
            checkpoint: ckpt_path,
        })
    } else {
        Ok(None)
    }
}

/// Creates `run_dir` and writes `config.json` (the exact configuration) atomically.
pub fn write_config<C: Serialize>(run_dir: &Path, config: &C) -> Result<(), CheckpointError> {
    std::fs::create_dir_all(run_dir).map_err(CheckpointError::io(run_dir))?;
    let json = serde_json::to_vec_pretty(config).expect("config serialises");
    let path = run_dir.join("config.json");
    diffmorl_core::write_atomic(&path, OverwritePolicy::Replace, |w| {
        std::io::Write::write_all(w, &json)
    })
    .map_err(CheckpointError::io(&path))
}

/// Writes `train_log.csv` (`step,loss`) and `train_log.jsonl` (the same rows as
/// `{"global_step": step, "train/loss": loss}`, one JSON object a line, in the key style
/// of morl-baselines' logs; a non-finite loss is `null`) atomically, each replaced whole.
/// A resumed run rewrites both from the history up to its checkpoint ([`read_log`]), so
/// neither ever repeats or loses a step.
pub fn write_log(run_dir: &Path, history: &[(usize, f64)]) -> Result<(), CheckpointError> {
    let mut csv = String::from("step,loss\n");
    let mut jsonl = String::new();
    for (s, l) in history {
        csv += &format!("{s},{l}\n");
        jsonl += &serde_json::json!({"global_step": s, "train/loss": l}).to_string();
        jsonl.push('\n');
    }
    for (name, text) in [("train_log.csv", csv), ("train_log.jsonl", jsonl)] {
        let p = run_dir.join(name);
        diffmorl_core::write_atomic(&p, OverwritePolicy::Replace, |w| {
            std::io::Write::write_all(w, text.as_bytes())
        })
        .map_err(CheckpointError::io(&p))?;
    }
    Ok(())
}

/// The rows of `train_log.csv` up to step `upto` (what a resumed run continues).
pub fn read_log(run_dir: &Path, upto: usize) -> Vec<(usize, f64)> {
    std::fs::read_to_string(run_dir.join("train_log.csv"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let (s, v) = l.split_once(',')?;
            Some((s.parse().ok()?, v.parse().ok()?))
        })
        .filter(|(s, _)| *s <= upto)
        .collect()
}

/// Restores Adam's moments and step count from a checkpoint.
pub fn restore_adam<M>(
    ckpt: &Checkpoint<M>,
    adam: &mut diffmorl_nets::optim::Adam,
    device: Device,
) -> Result<(), CheckpointError> {
    let _g = tch::no_grad_guard();
    for (k, name) in adam.names().to_vec().iter().enumerate() {
        adam.m[k].copy_(&ckpt.tensor("adam_m", name, device)?);
        adam.v[k].copy_(&ckpt.tensor("adam_v", name, device)?);
    }
    adam.t = ckpt.adam_t;
    Ok(())
}

/// Reported every `log_every` steps.
#[derive(Debug, Clone, Copy)]
pub struct TrainProgress {
    /// Steps done.
    pub step: usize,
    /// Steps in total.
    pub total: usize,
    /// Mean loss over the last reporting window.
    pub loss: f64,
    /// Training steps per second over the window.
    pub steps_per_sec: f64,
}

/// What a finished (or resumed-and-finished) run reports.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Final step.
    pub step: usize,
    /// Mean loss of the last window.
    pub final_loss: f64,
    /// Steps per second over this invocation.
    pub steps_per_sec: f64,
    /// (step, loss) history of this run, including resumed parts.
    pub history: Vec<(usize, f64)>,
}

/// The loss bookkeeping of a training loop: the mean loss of every `log_every` steps (and
/// of the last, shorter window), reported with its steps/s, and the `(step, loss)` history
/// that goes into `train_log.csv`.
pub struct LossLog {
    history: Vec<(usize, f64)>,
    total: usize,
    log_every: usize,
    started: std::time::Instant,
    window_start: std::time::Instant,
    window_sum: f64,
    window_n: usize,
    last: f64,
    first_step: usize,
}

impl LossLog {
    /// A log continuing `history` (empty for a new run) from step `start` of `total`.
    pub fn new(history: Vec<(usize, f64)>, start: usize, total: usize, log_every: usize) -> Self {
        let now = std::time::Instant::now();
        Self {
            last: history.last().map(|h| h.1).unwrap_or(f64::NAN),
            history,
            total,
            log_every: log_every.max(1),
            started: now,
            window_start: now,
            window_sum: 0.0,
            window_n: 0,
            first_step: start,
        }
    }

    /// Records the loss of step `done − 1` (so `done` steps are complete); at the end of a
    /// window, appends to the history and calls `on_progress`.
    pub fn record(&mut self, done: usize, loss: f64, on_progress: &mut dyn FnMut(&TrainProgress)) {
        self.window_sum += loss;
        self.window_n += 1;
        if done.is_multiple_of(self.log_every) || done == self.total {
            self.last = self.window_sum / self.window_n as f64;
            self.history.push((done, self.last));
            let secs = self.window_start.elapsed().as_secs_f64().max(1e-9);
            on_progress(&TrainProgress {
                step: done,
                total: self.total,
                loss: self.last,
                steps_per_sec: self.window_n as f64 / secs,
            });
            self.window_sum = 0.0;
            self.window_n = 0;
            self.window_start = std::time::Instant::now();
        }
    }

    /// The `(step, loss)` history so far.
    pub fn history(&self) -> &[(usize, f64)] {
        &self.history
    }

    /// Whether a loop with `done` steps complete writes its checkpoint now: every
    /// `every` steps and after the last, so that a finished run always has one.
    pub fn checkpoint_due(&self, done: usize, every: usize) -> bool {
        done.is_multiple_of(every.max(1)) || done == self.total
    }

    /// Writes the checkpoint and, beside it, `train_log.csv` and `train_log.jsonl` with
    /// the history so far ([`write_log`]), so that a resumed run continues all three from
    /// the same step.
    pub fn save_checkpoint<M: Serialize>(
        &self,
        run_dir: &Path,
        parts: &CheckpointParts<'_, M>,
    ) -> Result<(), CheckpointError> {
        save(run_dir, parts)?;
        write_log(run_dir, &self.history)
    }

    /// What the run reports when its loop ends.
    pub fn finish(self) -> TrainOutcome {
        let ran = self.total.saturating_sub(self.first_step);
        TrainOutcome {
            step: self.total.max(self.first_step),
            final_loss: self.last,
            steps_per_sec: ran as f64 / self.started.elapsed().as_secs_f64().max(1e-9),
            history: self.history,
        }
    }
}

/// The checks of `--resume`: the configuration may differ from the checkpoint's only in
/// its step count (`saved_with_new_steps` is the saved configuration with the new
/// `train.steps` put in), and the training data must have the recorded fingerprint.
pub fn ensure_resumable<C: PartialEq + Serialize>(
    checkpoint_path: &Path,
    saved_with_new_steps: &C,
    config: &C,
    saved_fingerprint: &diffmorl_data::DatasetFingerprint,
    dataset_name: &str,
    dataset: &diffmorl_data::Dataset,
) -> Result<(), CheckpointError> {
    if saved_with_new_steps != config {
        let then = serde_json::to_value(saved_with_new_steps).expect("configs serialise");
        let now = serde_json::to_value(config).expect("configs serialise");
        let keys = diffmorl_core::config::json_differences(&then, &now);
        return Err(CheckpointError::ResumeChangedConfig {
            checkpoint: checkpoint_path.to_path_buf(),
            keys,
        });
    }
    if !saved_fingerprint.matches(dataset) {
        return Err(CheckpointError::ResumeChangedData {
            checkpoint: checkpoint_path.to_path_buf(),
            dataset: dataset_name.to_string(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_fall_on_multiples_of_every_and_on_the_last_step() {
        let log = LossLog::new(Vec::new(), 0, 25, 5);
        let due: Vec<usize> = (1..=25).filter(|&d| log.checkpoint_due(d, 10)).collect();
        assert_eq!(due, vec![10, 20, 25]);
        // A resumed log keeps its total, so the last step is still due.
        let resumed = LossLog::new(vec![(20, 1.0)], 20, 25, 5);
        assert!(resumed.checkpoint_due(25, 10) && !resumed.checkpoint_due(23, 10));
    }

    #[test]
    fn a_checkpoint_is_written_with_its_loss_log() {
        let dir = std::env::temp_dir().join(format!("diffmorl-ckpt-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let vs = VarStore::new(Device::Cpu);
        let w = vs.root().zeros("w", &[2, 3]);
        let adam = diffmorl_nets::optim::Adam::new(vec![("w".to_string(), w)], 1e-3);
        let mut log = LossLog::new(Vec::new(), 0, 4, 2);
        for done in 1..=4 {
            log.record(done, done as f64, &mut |_| {});
        }
        let meta = serde_json::json!({"algo": "test"});
        log.save_checkpoint(
            &dir,
            &CheckpointParts {
                step: 4,
                meta: &meta,
                model: &vs,
                ema: None,
                adam: &adam,
            },
        )
        .unwrap();
        assert_eq!(read_log(&dir, 4), vec![(2, 1.5), (4, 3.5)]);
        assert_eq!(read_meta_json(&dir).unwrap(), meta);
        assert_eq!(read_step(&dir).unwrap(), 4);
        // The same rows as JSON lines, in morl-baselines' key style.
        let jsonl = std::fs::read_to_string(dir.join("train_log.jsonl")).unwrap();
        let rows: Vec<serde_json::Value> = jsonl
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(
            rows,
            vec![
                serde_json::json!({"global_step": 2, "train/loss": 1.5}),
                serde_json::json!({"global_step": 4, "train/loss": 3.5}),
            ]
        );
        // A non-finite loss (CSV "NaN") is null, so that every line stays valid JSON.
        write_log(&dir, &[(1, f64::NAN)]).unwrap();
        let jsonl = std::fs::read_to_string(dir.join("train_log.jsonl")).unwrap();
        assert_eq!(jsonl, "{\"global_step\":1,\"train/loss\":null}\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Callers tell the cases apart by variant, not by message: a missing file, a
    /// checkpoint of another method, a damaged file, a new run into a used directory.
    #[test]
    fn errors_are_matched_by_case_and_print_one_line_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let missing = Checkpoint::<serde_json::Value>::load(&run).err().unwrap();
        assert!(missing.is_missing(), "{missing:?}");
        assert!(matches!(missing, CheckpointError::Io { .. }));
        let resume = open_run::<serde_json::Value>(&run, true).err().unwrap();
        assert!(resume.is_missing() && matches!(resume, CheckpointError::NothingToResume { .. }));

        let vs = VarStore::new(Device::Cpu);
        let w = vs.root().zeros("w", &[2, 3]);
        let adam = diffmorl_nets::optim::Adam::new(vec![("w".to_string(), w)], 1e-3);
        std::fs::create_dir_all(&run).unwrap();
        let meta = serde_json::json!({"algo": "bc"});
        save(
            &run,
            &CheckpointParts {
                step: 1,
                meta: &meta,
                model: &vs,
                ema: None,
                adam: &adam,
            },
        )
        .unwrap();
        let other = crate::run::load_run::<serde_json::Value>(&run, &["cql"], "CQL(P)")
            .err()
            .unwrap();
        match &other {
            CheckpointError::OtherMethod { found, .. } => assert_eq!(found, "bc"),
            e => panic!("{e:?}"),
        }
        assert!(!other.is_missing());
        let used = open_run::<serde_json::Value>(&run, false).err().unwrap();
        assert!(
            matches!(used, CheckpointError::AlreadyHoldsARun { .. }),
            "{used:?}"
        );
        // A network of another shape.
        let Ok(ckpt) = Checkpoint::<serde_json::Value>::load(&run) else {
            panic!("the checkpoint just written does not load")
        };
        let mut wide = VarStore::new(Device::Cpu);
        let _ = wide.root().zeros("w", &[2, 4]);
        match ckpt.load_into("model", &mut wide).unwrap_err() {
            CheckpointError::Shape {
                found, expected, ..
            } => {
                assert_eq!((found, expected), (vec![2, 3], vec![2, 4]))
            }
            e => panic!("{e:?}"),
        }
        // A damaged file.
        std::fs::write(run.join(CHECKPOINT_FILE), b"not safetensors").unwrap();
        let bad = Checkpoint::<serde_json::Value>::load(&run).err().unwrap();
        assert!(matches!(bad, CheckpointError::Malformed { .. }), "{bad:?}");
        for e in [missing, other, used, bad] {
            let text = e.to_string();
            assert!(text.contains("run") && !text.contains('\n'), "{text}");
        }
    }
}
