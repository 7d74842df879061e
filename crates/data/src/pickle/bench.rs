//! Timing helpers for the benchmark command (not tests): how fast D4MORL-layout pickles
//! load and write.

use std::fs::File;
use std::io::{self, BufWriter};
use std::path::Path;
use std::time::Instant;

use super::{read_pickle_file, ArrayData, NdArray, PickleError, PickleWriter, Value};

/// What one timed load did.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadTiming {
    /// Size of the file.
    pub file_bytes: u64,
    /// Wall-clock seconds for [`read_pickle_file`].
    pub seconds: f64,
    /// `file_bytes / seconds`, in MB/s (10^6 bytes).
    pub mb_per_s: f64,
    /// numpy arrays in the result.
    pub arrays: usize,
    /// Bytes of array data in the result.
    pub array_bytes: u64,
}

fn count_arrays(v: &Value, arrays: &mut usize, bytes: &mut u64) {
    match v {
        Value::Array(a) => {
            *arrays += 1;
            *bytes += (a.len() * a.data.itemsize()) as u64;
        }
        Value::List(items) | Value::Tuple(items) => {
            items.iter().for_each(|x| count_arrays(x, arrays, bytes))
        }
        Value::Dict(pairs) => pairs.iter().for_each(|(k, x)| {
            count_arrays(k, arrays, bytes);
            count_arrays(x, arrays, bytes);
        }),
        _ => {}
    }
}

/// Loads `path` with [`read_pickle_file`] and reports how long it took. The value is
/// returned too, so the caller can keep it or check it.
pub fn time_read_pickle_file(path: &Path) -> Result<(Value, LoadTiming), PickleError> {
    let file_bytes = std::fs::metadata(path)
        .map_err(|source| PickleError::Io { offset: 0, source })?
        .len();
    let t0 = Instant::now();
    let value = read_pickle_file(path)?;
    let seconds = t0.elapsed().as_secs_f64();
    let (mut arrays, mut array_bytes) = (0, 0);
    count_arrays(&value, &mut arrays, &mut array_bytes);
    Ok((
        value,
        LoadTiming {
            file_bytes,
            seconds,
            mb_per_s: file_bytes as f64 / seconds.max(1e-9) / 1e6,
            arrays,
            array_bytes,
        },
    ))
}

/// Shape of a synthetic D4MORL-layout file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyntheticSpec {
    /// Number of trajectories (D4MORL: 50 000).
    pub trajectories: usize,
    /// Steps per trajectory (D4MORL: at most 500).
    pub steps: usize,
    /// Observation width (Hopper 11, Ant 27).
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Number of objectives.
    pub n_obj: usize,
}

/// Writes a D4MORL-layout pickle of deterministic pseudo-random float64 data (a list
/// of dicts with `observations`, `next_observations`, `actions`, `preference`,
/// `terminals`, `raw_rewards`) with [`PickleWriter`], streaming one trajectory at a
/// time. Returns the file size.
pub fn write_synthetic_d4morl(path: &Path, spec: SyntheticSpec, seed: u64) -> io::Result<u64> {
    let mut state = seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        // xorshift64*: fast, deterministic, good enough for filler data.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    };
    let t = spec.steps;
    let mut w = PickleWriter::new(BufWriter::with_capacity(1 << 20, File::create(path)?))?;
    w.begin_list()?;
    for _ in 0..spec.trajectories {
        let arr = |cols: usize, f: &mut dyn FnMut() -> f64| {
            let data: Vec<f64> = (0..t * cols).map(|_| f()).collect();
            let shape = if cols == 0 { vec![t] } else { vec![t, cols] };
            Value::Array(NdArray {
                shape,
                data: ArrayData::F64(data),
            })
        };
        let pref0 = next();
        let mut pref_row = vec![pref0, 1.0 - pref0];
        pref_row.resize(spec.n_obj, 0.0);
        let mut k = 0;
        let mut pref = || {
            let x = pref_row[k % spec.n_obj];
            k += 1;
            x
        };
        let mut terminals = vec![false; t];
        if let Some(last) = terminals.last_mut() {
            *last = true;
        }
        let traj = Value::Dict(vec![
            (
                Value::Str("observations".into()),
                arr(spec.obs_dim, &mut next),
            ),
            (Value::Str("actions".into()), arr(spec.act_dim, &mut next)),
            (
                Value::Str("next_observations".into()),
                arr(spec.obs_dim, &mut next),
            ),
            (Value::Str("preference".into()), arr(spec.n_obj, &mut pref)),
            (
                Value::Str("terminals".into()),
                Value::Array(NdArray {
                    shape: vec![t],
                    data: ArrayData::Bool(terminals),
                }),
            ),
            (Value::Str("raw_rewards".into()), arr(spec.n_obj, &mut next)),
        ]);
        w.write_value(&traj)?;
    }
    w.end_list()?;
    w.finish()?
        .into_inner()
        .map_err(|e| e.into_error())?
        .sync_all()?;
    std::fs::metadata(path).map(|m| m.len())
}
