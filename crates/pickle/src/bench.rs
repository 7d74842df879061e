//! Synthetic D4MORL-layout pickles for the benchmark command (not tests), written as fast
//! as the writer goes.

use std::fs::File;
use std::io::{self, BufWriter};
use std::path::Path;

use super::{ArrayData, NdArray, PickleWriter, Value};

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
