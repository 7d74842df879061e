//! Python dict semantics for keys: equality across int/float/bool, hashability, and
//! the "first position, last value" rule for repeated keys.

use std::collections::HashMap;

use super::value::Value;

/// A hashable view of a dict key with Python's equality (`1 == 1.0 == True`).
#[derive(Debug, PartialEq, Eq, Hash)]
enum Key<'a> {
    None,
    Int(i64),
    Float(u64),
    Str(&'a str),
    Bytes(&'a [u8]),
    Tuple(Vec<Key<'a>>),
}

/// `Ok(None)`: a key that never equals another (contains NaN); `Err`: unhashable.
fn key_of(v: &Value) -> std::result::Result<Option<Key<'_>>, String> {
    Ok(Some(match v {
        Value::None => Key::None,
        Value::Bool(b) => Key::Int(i64::from(*b)),
        Value::Int(i) => Key::Int(*i),
        Value::Float(f) => {
            if f.is_nan() {
                return Ok(None);
            }
            // 2^63: integral floats in [-2^63, 2^63) equal the i64 of the same value.
            let two63 = (1u64 << 63) as f64;
            if f.fract() == 0.0 && *f >= -two63 && *f < two63 {
                Key::Int(*f as i64)
            } else {
                Key::Float(f.to_bits())
            }
        }
        Value::Str(s) => Key::Str(s),
        Value::Bytes(b) => Key::Bytes(b),
        Value::Tuple(items) => {
            let mut ks = Vec::with_capacity(items.len());
            for x in items {
                match key_of(x)? {
                    Some(k) => ks.push(k),
                    None => return Ok(None),
                }
            }
            Key::Tuple(ks)
        }
        other => return Err(format!("unhashable dict key of type {}", other.type_name())),
    }))
}

/// Applies Python's dict semantics to the SETITEM sequence: a repeated key keeps its
/// first position and takes the last value.
pub(crate) fn dedupe_keys(
    pairs: Vec<(Value, Value)>,
) -> std::result::Result<Vec<(Value, Value)>, String> {
    // For each entry, the index of the earlier entry with an equal key, if any.
    let mut dup_of: Vec<Option<usize>> = vec![None; pairs.len()];
    let mut any_dup = false;
    {
        let keys = pairs
            .iter()
            .map(|(k, _)| key_of(k))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let mut first: HashMap<&Key<'_>, usize> = HashMap::with_capacity(keys.len());
        for (i, k) in keys.iter().enumerate() {
            if let Some(k) = k {
                match first.get(k) {
                    Some(&j) => {
                        dup_of[i] = Some(j);
                        any_dup = true;
                    }
                    None => {
                        first.insert(k, i);
                    }
                }
            }
        }
    }
    if !any_dup {
        return Ok(pairs);
    }
    let mut slot = vec![0usize; pairs.len()];
    let mut out: Vec<(Value, Value)> = Vec::with_capacity(pairs.len());
    for (i, (k, v)) in pairs.into_iter().enumerate() {
        match dup_of[i] {
            None => {
                slot[i] = out.len();
                out.push((k, v));
            }
            Some(j) => {
                if let Some(entry) = out.get_mut(slot[j]) {
                    entry.1 = v;
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dict_semantics() {
        let d = vec![
            (Value::Int(1), Value::Int(10)),
            (Value::Str("a".into()), Value::Int(20)),
            (Value::Float(1.0), Value::Int(30)),
            (Value::Bool(true), Value::Int(40)),
        ];
        let out = dedupe_keys(d).unwrap();
        assert_eq!(
            out,
            vec![
                (Value::Int(1), Value::Int(40)),
                (Value::Str("a".into()), Value::Int(20))
            ]
        );
        assert!(dedupe_keys(vec![(Value::List(vec![]), Value::None)]).is_err());
    }
}
