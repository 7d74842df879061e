//! Python objects ⇄ the pickle reader's [`Value`], so that trajectory dicts from Python
//! go through the same checks (and messages) as a D4MORL pickle read from disk.

use diffmorl_data::pickle::{ArrayData, NdArray, Value};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::invalid;

/// `obj` as a [`Value`]: dicts, lists, tuples, str, numbers, None and numpy arrays of
/// float64/float32/bool/int64/int32/uint8 (copied into C order).
pub(crate) fn to_value(obj: &Bound<'_, PyAny>, at: &str) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::None);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(Value::Int(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(obj.extract()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::Str(s.extract::<String>()?));
    }
    if let Ok(b) = obj.cast::<PyBytes>() {
        return Ok(Value::Bytes(b.as_bytes().to_vec()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut pairs = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let key = to_value(&k, at)?;
            let name = match &key {
                Value::Str(s) => format!("{at}['{s}']"),
                _ => format!("{at}[…]"),
            };
            pairs.push((key, to_value(&v, &name)?));
        }
        return Ok(Value::Dict(pairs));
    }
    let items = |it: &mut dyn Iterator<Item = Bound<'_, PyAny>>| {
        it.enumerate()
            .map(|(i, x)| to_value(&x, &format!("{at}[{i}]")))
            .collect::<PyResult<Vec<_>>>()
    };
    if let Ok(l) = obj.cast::<PyList>() {
        return Ok(Value::List(items(&mut l.iter())?));
    }
    if let Ok(t) = obj.cast::<PyTuple>() {
        return Ok(Value::Tuple(items(&mut t.iter())?));
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return array(a, at).map(Value::Array);
    }
    Err(invalid(format!(
        "{at}: is a {}, expected a dict, list, number, string or numpy array",
        obj.get_type().name()?
    )))
}

fn array(a: &Bound<'_, PyUntypedArray>, at: &str) -> PyResult<NdArray> {
    let shape = a.shape().to_vec();
    macro_rules! take {
        ($t:ty, $variant:ident) => {
            if let Ok(typed) = a.cast::<PyArrayDyn<$t>>() {
                let data = typed.to_vec().or_else(|_| {
                    // Not contiguous: numpy copies it into C order first.
                    typed
                        .call_method0("copy")?
                        .cast::<PyArrayDyn<$t>>()?
                        .to_vec()
                        .map_err(|e| invalid(format!("{at}: {e}")))
                })?;
                return NdArray::new(shape, ArrayData::$variant(data))
                    .ok_or_else(|| invalid(format!("{at}: array size does not match its shape")));
            }
        };
    }
    take!(f64, F64);
    take!(f32, F32);
    take!(bool, Bool);
    take!(i64, I64);
    take!(i32, I32);
    take!(u8, U8);
    Err(invalid(format!(
        "{at}: has dtype {}, expected float64, float32, bool, int64, int32 or uint8",
        a.dtype()
    )))
}

/// `v` as a Python object: dicts, lists, tuples and numpy arrays (which take over the
/// value's buffer without a copy).
pub(crate) fn to_python<'py>(py: Python<'py>, v: Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::None => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, b).to_owned().into_any(),
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(f) => f.into_pyobject(py)?.into_any(),
        Value::Str(s) => PyString::new(py, &s).into_any(),
        Value::Bytes(b) => PyBytes::new(py, &b).into_any(),
        Value::List(items) => {
            let out = PyList::empty(py);
            for x in items {
                out.append(to_python(py, x)?)?;
            }
            out.into_any()
        }
        Value::Tuple(items) => {
            let items = items
                .into_iter()
                .map(|x| to_python(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyTuple::new(py, items)?.into_any()
        }
        Value::Dict(pairs) => {
            let out = PyDict::new(py);
            for (k, x) in pairs {
                out.set_item(to_python(py, k)?, to_python(py, x)?)?;
            }
            out.into_any()
        }
        Value::Array(a) => {
            let shape = a.shape;
            macro_rules! give {
                ($v:expr) => {
                    PyArray1::from_vec(py, $v).reshape(shape)?.into_any()
                };
            }
            match a.data {
                ArrayData::F64(v) => give!(v),
                ArrayData::F32(v) => give!(v),
                ArrayData::Bool(v) => give!(v),
                ArrayData::I64(v) => give!(v),
                ArrayData::I32(v) => give!(v),
                ArrayData::U8(v) => give!(v),
            }
        }
    })
}
