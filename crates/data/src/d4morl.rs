//! D4MORL pickles: `{env}_50000_{quality}_{preferences}.pkl`, a Python list with one
//! dict per trajectory holding numpy arrays (the paper's §5.1, PEDA `collect_env_new.py`):
//!
//! | key | shape | notes |
//! |---|---|---|
//! | `observations` | (T, obs) | state before each step |
//! | `next_observations` | (T, obs) | state after each step |
//! | `actions` | (T, act) | clipped action sent to the env |
//! | `preference` | (T, n_obj) | the trajectory's ω, same row repeated |
//! | `terminals` | (T,) bool | last is True even on a time-out |
//! | `raw_rewards` | (T, n_obj) | unweighted objective vectors |
//!
//! Arrays may be float64 or float32 (terminals bool, or 0/1 numbers); a 1-D `actions`
//! array is read as act_dim 1 and a 1-D `preference` as one row. Other keys (such as
//! PEDA's derived `rewards`) are ignored. Reading goes through the data-only
//! [`crate::pickle`] reader, which cannot execute code.
//!
//! Writing produces the same layout with float64 arrays, so Python code written for
//! D4MORL (PEDA, MODULI) reads our datasets unchanged. The layout has no place for
//! environment id, objective names or lacking regions; those are kept only by the native
//! format.

use std::path::Path;

use diffmorl_core::{write_atomic, OverwritePolicy};

use crate::dataset::{Dataset, DatasetBuilder, DatasetMeta, TrajectoryRef};
use crate::pickle::{self, ArrayData, NdArray, PickleWriter, Value};
use crate::DataError;

/// The keys every trajectory dict must have.
pub const REQUIRED_KEYS: [&str; 6] = [
    "observations",
    "next_observations",
    "actions",
    "preference",
    "terminals",
    "raw_rewards",
];

fn bad(path: &Path, trajectory: usize, field: &str, message: impl Into<String>) -> DataError {
    DataError::Invalid {
        path: Some(path.to_path_buf()),
        trajectory,
        field: field.to_string(),
        message: message.into(),
    }
}

fn dtype_name(d: &ArrayData) -> &'static str {
    match d {
        ArrayData::F64(_) => "float64",
        ArrayData::F32(_) => "float32",
        ArrayData::Bool(_) => "bool",
        ArrayData::I64(_) => "int64",
        ArrayData::I32(_) => "int32",
        ArrayData::U8(_) => "uint8",
    }
}

/// A (T, width) float array as f64 rows; 1-D arrays are (T, 1).
fn matrix(
    path: &Path,
    i: usize,
    field: &str,
    a: NdArray,
) -> Result<(usize, usize, Vec<f64>), DataError> {
    let (rows, cols) = match a.shape.as_slice() {
        [t] => (*t, 1),
        [t, w] => (*t, *w),
        s => {
            return Err(bad(
                path,
                i,
                field,
                format!("has shape {s:?}, expected (T, width)"),
            ))
        }
    };
    let data = match a.data {
        // Moved, not copied: D4MORL files are several GB of float64.
        ArrayData::F64(v) => v,
        ArrayData::F32(v) => v.iter().map(|&x| x as f64).collect(),
        other => {
            return Err(bad(
                path,
                i,
                field,
                format!(
                    "has dtype {}, expected float64 or float32",
                    dtype_name(&other)
                ),
            ))
        }
    };
    Ok((rows, cols, data))
}

fn terminal_flags(path: &Path, i: usize, a: &NdArray) -> Result<Vec<bool>, DataError> {
    let ok_shape = matches!(a.shape.as_slice(), [_] | [_, 1]);
    if !ok_shape {
        return Err(bad(
            path,
            i,
            "terminals",
            format!("has shape {:?}, expected (T,)", a.shape),
        ));
    }
    // Numbers must be 0 or 1, as the native format's flags: a 3 is not a flag but a sign
    // of a field written from something else.
    let flags = |values: Vec<f64>| -> Result<Vec<bool>, DataError> {
        match values.iter().position(|&x| x != 0.0 && x != 1.0) {
            Some(pos) => Err(bad(
                path,
                i,
                "terminals",
                format!("has value {} at step {pos}, expected 0 or 1", values[pos]),
            )),
            None => Ok(values.iter().map(|&x| x == 1.0).collect()),
        }
    };
    match &a.data {
        ArrayData::Bool(v) => Ok(v.clone()),
        ArrayData::U8(v) => flags(v.iter().map(|&x| f64::from(x)).collect()),
        ArrayData::I64(v) => flags(v.iter().map(|&x| x as f64).collect()),
        ArrayData::I32(v) => flags(v.iter().map(|&x| f64::from(x)).collect()),
        ArrayData::F64(v) => flags(v.clone()),
        ArrayData::F32(v) => flags(v.iter().map(|&x| f64::from(x)).collect()),
    }
}

/// Converts the unpickled value of a D4MORL file into a [`Dataset`].
pub fn from_value(path: &Path, value: Value) -> Result<Dataset, DataError> {
    let items = match value {
        Value::List(items) | Value::Tuple(items) => items,
        _ => {
            return Err(DataError::Format {
                path: path.to_path_buf(),
                message: "top-level object is not a list of trajectory dicts".into(),
            })
        }
    };
    if items.is_empty() {
        return Err(DataError::Empty {
            path: Some(path.to_path_buf()),
        });
    }
    let mut builder: Option<DatasetBuilder> = None;
    for (i, item) in items.into_iter().enumerate() {
        let Value::Dict(mut pairs) = item else {
            return Err(bad(path, i, "(trajectory)", "is not a dict"));
        };
        // Takes the array out of the dict so its buffer is moved, not copied.
        let mut get = |key: &str| -> Result<NdArray, DataError> {
            let at = pairs
                .iter()
                .position(|(k, _)| matches!(k, Value::Str(s) if s == key))
                .ok_or_else(|| bad(path, i, key, "is missing"))?;
            match pairs.swap_remove(at).1 {
                Value::Array(a) => Ok(a),
                _ => Err(bad(path, i, key, "is not a numpy array")),
            }
        };
        let (t_obs, obs_dim, obs) = matrix(path, i, "observations", get("observations")?)?;
        let (t_next, next_dim, next) =
            matrix(path, i, "next_observations", get("next_observations")?)?;
        let (t_act, act_dim, act) = matrix(path, i, "actions", get("actions")?)?;
        let (t_rew, n_obj, rew) = matrix(path, i, "raw_rewards", get("raw_rewards")?)?;
        let pref_arr = get("preference")?;
        let pref_is_row = pref_arr.shape.len() == 1;
        let (t_pref, pref_dim, pref) = matrix(path, i, "preference", pref_arr)?;
        let (t_pref, pref_dim) = if pref_is_row {
            (1, t_pref)
        } else {
            (t_pref, pref_dim)
        };
        let term = terminal_flags(path, i, &get("terminals")?)?;
        let t = term.len();
        if t == 0 {
            // The message a native file's empty trajectory gets (`DatasetBuilder::push`).
            return Err(bad(
                path,
                i,
                "terminals",
                "trajectory has 0 steps (expected at least 1)",
            ));
        }
        for (field, rows) in [
            ("observations", t_obs),
            ("next_observations", t_next),
            ("actions", t_act),
            ("raw_rewards", t_rew),
        ] {
            if rows != t {
                return Err(bad(
                    path,
                    i,
                    field,
                    format!("has {rows} rows but terminals has {t}"),
                ));
            }
        }
        if next_dim != obs_dim {
            return Err(bad(
                path,
                i,
                "next_observations",
                format!("has width {next_dim}, observations has {obs_dim}"),
            ));
        }
        if pref_dim != n_obj {
            return Err(bad(
                path,
                i,
                "preference",
                format!("has {pref_dim} objectives, raw_rewards has {n_obj}"),
            ));
        }
        if t_pref == 0 {
            return Err(bad(path, i, "preference", "has no rows"));
        }
        let row0 = &pref[..n_obj];
        if let Some(r) = pref
            .chunks_exact(n_obj)
            .position(|row| row.iter().zip(row0).any(|(a, b)| (a - b).abs() > 1e-9))
        {
            return Err(bad(
                path,
                i,
                "preference",
                format!("row {r} differs from row 0; expected the trajectory's preference repeated on every row"),
            ));
        }
        let b = builder
            .get_or_insert_with(|| DatasetBuilder::new(DatasetMeta::new(obs_dim, act_dim, n_obj)));
        let first = b_meta_dims(b);
        if first != (obs_dim, act_dim, n_obj) {
            return Err(bad(
                path,
                i,
                "(dimensions)",
                format!(
                    "has (obs {obs_dim}, act {act_dim}, objectives {n_obj}) but trajectory 0 has (obs {}, act {}, objectives {})",
                    first.0, first.1, first.2
                ),
            ));
        }
        let obs32: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        let next32: Vec<f32> = next.iter().map(|&x| x as f32).collect();
        let act32: Vec<f32> = act.iter().map(|&x| x as f32).collect();
        b.push(TrajectoryRef {
            preference: row0,
            observations: &obs32,
            next_observations: &next32,
            actions: &act32,
            raw_rewards: &rew,
            terminals: &term,
        })
        .map_err(|e| e.in_file(path))?;
    }
    builder
        .expect("non-empty")
        .finish()
        .map_err(|e| e.in_file(path))
}

fn b_meta_dims(b: &DatasetBuilder) -> (usize, usize, usize) {
    let m = b.meta();
    (m.obs_dim, m.act_dim, m.n_objectives)
}

/// Reads a D4MORL pickle.
pub fn read(path: &Path) -> Result<Dataset, DataError> {
    let value = pickle::read_pickle_file(path).map_err(|source| DataError::Pickle {
        path: path.to_path_buf(),
        source,
    })?;
    from_value(path, value)
}

fn f64_array(shape: Vec<usize>, data: Vec<f64>) -> Value {
    Value::Array(NdArray {
        shape,
        data: ArrayData::F64(data),
    })
}

/// One trajectory as the dict a D4MORL pickle holds for it (float64 arrays, the
/// preference repeated on every row, bool terminals): what [`write`] writes and what the
/// Python package hands out as a trajectory.
pub fn trajectory_value(meta: &DatasetMeta, t: TrajectoryRef<'_>) -> Value {
    let steps = t.len();
    let widen = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let pref_rows: Vec<f64> = (0..steps)
        .flat_map(|_| t.preference.iter().copied())
        .collect();
    Value::Dict(vec![
        (
            Value::Str("observations".into()),
            f64_array(vec![steps, meta.obs_dim], widen(t.observations)),
        ),
        (
            Value::Str("next_observations".into()),
            f64_array(vec![steps, meta.obs_dim], widen(t.next_observations)),
        ),
        (
            Value::Str("actions".into()),
            f64_array(vec![steps, meta.act_dim], widen(t.actions)),
        ),
        (
            Value::Str("preference".into()),
            f64_array(vec![steps, meta.n_objectives], pref_rows),
        ),
        (
            Value::Str("terminals".into()),
            Value::Array(NdArray {
                shape: vec![steps],
                data: ArrayData::Bool(t.terminals.to_vec()),
            }),
        ),
        (
            Value::Str("raw_rewards".into()),
            f64_array(vec![steps, meta.n_objectives], t.raw_rewards.to_vec()),
        ),
    ])
}

/// Writes `dataset` as a D4MORL pickle (float64 arrays, bool terminals), atomically.
pub fn write(dataset: &Dataset, path: &Path, policy: OverwritePolicy) -> Result<(), DataError> {
    let m = dataset.meta();
    write_atomic(path, policy, |w| -> std::io::Result<()> {
        let mut pw = PickleWriter::new(w)?;
        pw.begin_list()?;
        for t in dataset.iter() {
            let dict = trajectory_value(m, t);
            pw.write_value(&dict)?;
        }
        pw.end_list()?;
        pw.finish()?;
        Ok(())
    })
    .map_err(|e| DataError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Numeric terminal flags are 0 or 1, as the native format's; a 3 (once read as
    /// `true`), 0.5 or NaN is refused naming the file, the field and the step.
    #[test]
    fn numeric_terminals_must_be_zero_or_one() {
        let p = Path::new("t.pkl");
        let flags = |data: ArrayData| {
            terminal_flags(
                p,
                2,
                &NdArray {
                    shape: vec![3],
                    data,
                },
            )
        };
        let want = vec![false, false, true];
        assert_eq!(flags(ArrayData::I64(vec![0, 0, 1])).unwrap(), want);
        assert_eq!(flags(ArrayData::F32(vec![0.0, 0.0, 1.0])).unwrap(), want);
        assert_eq!(flags(ArrayData::Bool(want.clone())).unwrap(), want);
        for data in [
            ArrayData::I64(vec![0, 3, 1]),
            ArrayData::U8(vec![0, 7, 1]),
            ArrayData::F64(vec![0.0, 0.5, 1.0]),
            ArrayData::F64(vec![0.0, f64::NAN, 1.0]),
        ] {
            let e = flags(data).unwrap_err().to_string();
            assert!(
                e.contains("t.pkl")
                    && e.contains("terminals")
                    && e.contains("at step 1, expected 0 or 1"),
                "{e}"
            );
        }
    }
}
