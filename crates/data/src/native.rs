//! The native dataset format: a safetensors file with a versioned JSON header.
//!
//! Layout (all tensors little-endian, row-major; N steps, M trajectories, n objectives):
//!
//! | tensor | dtype | shape |
//! |---|---|---|
//! | `offsets` | I64 | [M + 1] — trajectory i is steps `offsets[i]..offsets[i+1]` |
//! | `preferences` | F64 | [M, n] |
//! | `observations` | F32 | [N, obs_dim] |
//! | `next_observations` | F32 | [N, obs_dim] |
//! | `actions` | F32 | [N, act_dim] |
//! | `raw_rewards` | F64 | [N, n] |
//! | `terminals` | U8 | \[N\] (0 or 1) |
//!
//! `__metadata__` holds `format = "diffmorl-dataset"`, `version = "1"` and `meta`, the
//! JSON of [`DatasetMeta`] (env id, dimensions, objective names, lacking region).
//! Readers refuse other formats and newer versions. Because it is plain safetensors,
//! Python reads it with `safetensors.numpy.load_file`. Loading memory-maps the file and
//! copies each tensor once into the [`Dataset`] buffers.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::Path;

use diffmorl_core::tensorfile::{write_safetensors, TensorData, TensorEntry};
use diffmorl_core::OverwritePolicy;
use safetensors::{Dtype, SafeTensors};

use crate::dataset::{Dataset, DatasetBuilder, DatasetMeta, TrajectoryRef};
use crate::DataError;

/// Value of the `format` metadata key.
pub const FORMAT_NAME: &str = "diffmorl-dataset";
/// Current version of the format.
pub const FORMAT_VERSION: u32 = 1;

/// Writes `dataset` to `path` atomically.
pub fn write(dataset: &Dataset, path: &Path, policy: OverwritePolicy) -> Result<(), DataError> {
    let m = dataset.meta();
    let (n_traj, n_steps) = (dataset.len(), dataset.n_steps());
    let offsets: Vec<i64> = dataset.offsets().iter().map(|&o| o as i64).collect();
    let terminals: Vec<u8> = dataset.terminals().iter().map(|&t| t as u8).collect();
    let tensors = [
        TensorEntry::new("offsets", vec![n_traj + 1], TensorData::I64(&offsets)),
        TensorEntry::new(
            "preferences",
            vec![n_traj, m.n_objectives],
            TensorData::F64(dataset.preferences()),
        ),
        TensorEntry::new(
            "observations",
            vec![n_steps, m.obs_dim],
            TensorData::F32(dataset.observations()),
        ),
        TensorEntry::new(
            "next_observations",
            vec![n_steps, m.obs_dim],
            TensorData::F32(dataset.next_observations()),
        ),
        TensorEntry::new(
            "actions",
            vec![n_steps, m.act_dim],
            TensorData::F32(dataset.actions()),
        ),
        TensorEntry::new(
            "raw_rewards",
            vec![n_steps, m.n_objectives],
            TensorData::F64(dataset.raw_rewards()),
        ),
        TensorEntry::new("terminals", vec![n_steps], TensorData::U8(&terminals)),
    ];
    write_safetensors(path, policy, &tensors, &metadata(m)).map_err(|e| DataError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

/// The `__metadata__` of a native file describing `m`.
pub(crate) fn metadata(m: &DatasetMeta) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("format".to_string(), FORMAT_NAME.to_string()),
        ("version".to_string(), FORMAT_VERSION.to_string()),
        (
            "meta".to_string(),
            serde_json::to_string(m).expect("metadata serialises"),
        ),
    ])
}

fn format_err(path: &Path, message: impl Into<String>) -> DataError {
    DataError::Format {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

struct Reader<'a> {
    path: &'a Path,
    st: SafeTensors<'a>,
}

impl Reader<'_> {
    fn tensor(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<&[u8], DataError> {
        let t = self
            .st
            .tensor(name)
            .map_err(|_| format_err(self.path, format!("tensor '{name}' is missing")))?;
        if t.dtype() != dtype {
            return Err(format_err(
                self.path,
                format!(
                    "tensor '{name}' has dtype {:?}, expected {dtype:?}",
                    t.dtype()
                ),
            ));
        }
        if t.shape() != shape {
            return Err(format_err(
                self.path,
                format!(
                    "tensor '{name}' has shape {:?}, expected {shape:?}",
                    t.shape()
                ),
            ));
        }
        Ok(t.data())
    }
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn f64s(b: &[u8]) -> Vec<f64> {
    b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

/// Reads a native dataset, validating every trajectory (shapes, finiteness, preferences).
pub fn read(path: &Path) -> Result<Dataset, DataError> {
    let file = File::open(path).map_err(|e| DataError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    // SAFETY: the map is read-only and dropped before returning; diffmorl never writes a
    // file in place (writes go to a temp file and are renamed), so our own writers cannot
    // change it under us.
    let mmap = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| DataError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let (_, header) = SafeTensors::read_metadata(&mmap)
        .map_err(|e| format_err(path, format!("not a safetensors file ({e})")))?;
    let md: HashMap<String, String> = header.metadata().clone().unwrap_or_default();
    match md.get("format").map(String::as_str) {
        Some(FORMAT_NAME) => {}
        other => {
            return Err(format_err(
                path,
                format!("safetensors metadata 'format' is {other:?}, expected \"{FORMAT_NAME}\" (is this a diffmorl dataset?)"),
            ))
        }
    }
    let version: u32 = md
        .get("version")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| format_err(path, "metadata 'version' is missing or not a number"))?;
    if version > FORMAT_VERSION {
        return Err(format_err(
            path,
            format!("format version {version} is newer than this diffmorl reads ({FORMAT_VERSION}); upgrade diffmorl"),
        ));
    }
    let meta: DatasetMeta = md
        .get("meta")
        .ok_or_else(|| format_err(path, "metadata 'meta' is missing"))
        .and_then(|m| {
            serde_json::from_str(m)
                .map_err(|e| format_err(path, format!("metadata 'meta' is invalid: {e}")))
        })?;
    let st = SafeTensors::deserialize(&mmap)
        .map_err(|e| format_err(path, format!("corrupt safetensors data ({e})")))?;
    let r = Reader { path, st };
    let n_traj =
        r.st.tensor("offsets")
            .map_err(|_| format_err(path, "tensor 'offsets' is missing"))?
            .shape()
            .first()
            .copied()
            .unwrap_or(0)
            .checked_sub(1)
            .ok_or_else(|| format_err(path, "tensor 'offsets' is empty"))?;
    let offsets: Vec<i64> = r
        .tensor("offsets", Dtype::I64, &[n_traj + 1])?
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let n_steps =
        r.st.tensor("terminals")
            .map_err(|_| format_err(path, "tensor 'terminals' is missing"))?
            .shape()
            .first()
            .copied()
            .unwrap_or(0);
    if offsets[0] != 0
        || offsets.windows(2).any(|w| w[1] < w[0])
        || offsets[n_traj] as usize != n_steps
    {
        return Err(format_err(
            path,
            format!("tensor 'offsets' must rise from 0 to the number of steps ({n_steps})"),
        ));
    }
    let (o, u, n) = (meta.obs_dim, meta.act_dim, meta.n_objectives);
    let prefs = f64s(r.tensor("preferences", Dtype::F64, &[n_traj, n])?);
    let obs = f32s(r.tensor("observations", Dtype::F32, &[n_steps, o])?);
    let next = f32s(r.tensor("next_observations", Dtype::F32, &[n_steps, o])?);
    let act = f32s(r.tensor("actions", Dtype::F32, &[n_steps, u])?);
    let rew = f64s(r.tensor("raw_rewards", Dtype::F64, &[n_steps, n])?);
    let term_bytes = r.tensor("terminals", Dtype::U8, &[n_steps])?;
    if let Some(pos) = term_bytes.iter().position(|&b| b > 1) {
        return Err(format_err(
            path,
            format!(
                "tensor 'terminals' has value {} at step {pos}, expected 0 or 1",
                term_bytes[pos]
            ),
        ));
    }
    let term: Vec<bool> = term_bytes.iter().map(|&b| b == 1).collect();
    let mut b = DatasetBuilder::new(meta);
    b.reserve(n_traj, n_steps);
    for i in 0..n_traj {
        let (s, e) = (offsets[i] as usize, offsets[i + 1] as usize);
        b.push(TrajectoryRef {
            preference: &prefs[i * n..(i + 1) * n],
            observations: &obs[s * o..e * o],
            next_observations: &next[s * o..e * o],
            actions: &act[s * u..e * u],
            raw_rewards: &rew[s * n..e * n],
            terminals: &term[s..e],
        })
        .map_err(|e| e.in_file(path))?;
    }
    b.finish().map_err(|e| e.in_file(path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::tests::toy;

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.safetensors");
        let mut d = toy(7);
        d.meta_mut().env_id = Some("MO-LQR-2obj".into());
        d.meta_mut().lacking =
            diffmorl_core::LackingRegion::new(vec![vec![0.5, 0.5]], vec![0.1], 2).unwrap();
        write(&d, &p, OverwritePolicy::Refuse).unwrap();
        let back = read(&p).unwrap();
        assert_eq!(back, d);
        // Never overwrite silently.
        assert!(write(&d, &p, OverwritePolicy::Refuse).is_err());
    }

    #[test]
    fn corrupt_files_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.safetensors");
        write(&toy(3), &p, OverwritePolicy::Refuse).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        for cut in [0, 4, 8, 20, bytes.len() / 2, bytes.len() - 1] {
            let q = dir.path().join(format!("cut{cut}.safetensors"));
            std::fs::write(&q, &bytes[..cut]).unwrap();
            let e = read(&q).unwrap_err().to_string();
            assert!(e.contains(&format!("cut{cut}.safetensors")), "{e}");
        }
        // A NaN planted in the rewards is reported with its trajectory and field.
        let mut d = bytes.clone();
        let n = d.len();
        // raw_rewards come just before the 6 terminal bytes; the last reward is trajectory 2's.
        d[n - 6 - 8..n - 6].copy_from_slice(&f64::NAN.to_le_bytes());
        let q = dir.path().join("nan.safetensors");
        std::fs::write(&q, &d).unwrap();
        let e = read(&q).unwrap_err().to_string();
        assert!(e.contains("trajectory 2, field 'raw_rewards'"), "{e}");
    }
}
