//! Checkpoints: one safetensors file per run directory, written atomically.
//!
//! Tensors: `model.<var>` (live weights), `ema.<var>` (the average used for planning),
//! `adam_m.<var>` / `adam_v.<var>` (optimiser moments), all float32. Metadata:
//! `format = "diffmorl-checkpoint"`, `version = "1"`, `step`, `adam_t`, and `meta`, the
//! JSON of [`PlannerMeta`] (config, normaliser, task, preference support, dataset
//! fingerprint) — everything needed to plan or to resume without the training script.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use diffmorl_core::tensorfile::{write_safetensors, TensorData, TensorEntry};
use diffmorl_core::{OverwritePolicy, PreferenceRegion};
use diffmorl_data::fragments::Normaliser;
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};
use tch::{nn::VarStore, Device, Kind, Tensor};

use crate::{PlannerConfig, PlannerError};

/// File name of the checkpoint inside a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// `format` metadata value.
pub const FORMAT_NAME: &str = "diffmorl-checkpoint";
/// Current version.
pub const FORMAT_VERSION: u32 = 1;

/// What a trained planner needs besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerMeta {
    /// Algorithm label (`diffmorl`).
    pub algo: String,
    /// The exact configuration of the run.
    pub config: PlannerConfig,
    /// Environment id of the training data.
    pub env_id: String,
    /// Objective names.
    pub objective_names: Vec<String>,
    /// State dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Objectives.
    pub n_objectives: usize,
    /// Normalisation of states, actions and returns.
    pub normaliser: Normaliser,
    /// Preference range and lacking regions of the training data.
    pub region: PreferenceRegion,
    /// Non-dominated returns of the training data (for plots).
    pub dataset_front: Vec<Vec<f64>>,
    /// Training data: (trajectories, steps, Σ of all returns) — resuming on other data is refused.
    pub dataset_fingerprint: (usize, usize, f64),
    /// Where the training data came from.
    pub dataset_name: String,
}

/// A loaded checkpoint.
pub struct Checkpoint {
    /// Path it was read from.
    pub path: PathBuf,
    /// Steps completed.
    pub step: usize,
    /// Adam update count.
    pub adam_t: i64,
    /// Metadata.
    pub meta: PlannerMeta,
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
pub struct CheckpointParts<'a> {
    /// Steps completed.
    pub step: usize,
    /// Metadata.
    pub meta: &'a PlannerMeta,
    /// Live weights.
    pub model: &'a VarStore,
    /// EMA weights by variable name.
    pub ema: &'a BTreeMap<String, Tensor>,
    /// Optimiser.
    pub adam: &'a crate::optim::Adam,
}

/// Writes a checkpoint atomically to `run_dir/checkpoint.safetensors`, replacing the
/// previous one (the run directory belongs to this run).
pub fn save(run_dir: &Path, parts: &CheckpointParts<'_>) -> Result<PathBuf, PlannerError> {
    let mut owned: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let mut vars: Vec<(String, Tensor)> = parts.model.variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, t) in &vars {
        let shape = t.size().iter().map(|&d| d as usize).collect::<Vec<_>>();
        owned.push((format!("model.{name}"), shape.clone(), to_f32(t)));
        let e = parts.ema.get(name).ok_or_else(|| {
            PlannerError::Checkpoint(format!("EMA has no average for variable '{name}'"))
        })?;
        owned.push((format!("ema.{name}"), shape, to_f32(e)));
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
        .map_err(|e| PlannerError::Checkpoint(format!("{}: {e}", path.display())))?;
    Ok(path)
}

impl Checkpoint {
    /// Reads `run_dir/checkpoint.safetensors` (or a checkpoint file given directly).
    pub fn load(run: &Path) -> Result<Self, PlannerError> {
        let path = if run.is_dir() {
            run.join(CHECKPOINT_FILE)
        } else {
            run.to_path_buf()
        };
        let err = |m: String| PlannerError::Checkpoint(format!("{}: {m}", path.display()));
        let bytes = std::fs::read(&path).map_err(|e| err(e.to_string()))?;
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
        let meta: PlannerMeta = md
            .get("meta")
            .ok_or_else(|| err("no 'meta'".into()))
            .and_then(|m| serde_json::from_str(m).map_err(|e| err(format!("bad 'meta': {e}"))))?;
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

    /// The tensor `prefix.name` on `device`.
    pub fn tensor(&self, prefix: &str, name: &str, device: Device) -> Result<Tensor, PlannerError> {
        let key = format!("{prefix}.{name}");
        let (shape, data) = self.tensors.get(&key).ok_or_else(|| {
            PlannerError::Checkpoint(format!(
                "{}: tensor '{key}' is missing",
                self.path.display()
            ))
        })?;
        let shape: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
        Ok(Tensor::from_slice(data)
            .view(shape.as_slice())
            .to_device(device))
    }

    /// Copies the `prefix` weights (`model` or `ema`) into every variable of `vs`.
    pub fn load_into(&self, prefix: &str, vs: &mut VarStore) -> Result<(), PlannerError> {
        let _g = tch::no_grad_guard();
        let device = vs.device();
        for (name, mut var) in vs.variables() {
            let t = self.tensor(prefix, &name, device)?;
            if t.size() != var.size() {
                return Err(PlannerError::Checkpoint(format!(
                    "{}: '{prefix}.{name}' has shape {:?}, the network expects {:?}",
                    self.path.display(),
                    t.size(),
                    var.size()
                )));
            }
            var.copy_(&t);
        }
        Ok(())
    }
}
