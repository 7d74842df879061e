//! The data model a pickle is read into and written from.
//!
//! Only plain data: Python scalars, strings, bytes, lists, tuples, dicts and numpy arrays.
//! There is deliberately no variant for "some Python object", so nothing a pickle says
//! can turn into behaviour on our side.

/// A Python value made only of data.
///
/// `bytearray` reads as [`Value::Bytes`]; `collections.OrderedDict` and
/// `collections.defaultdict` read as [`Value::Dict`] (the default factory is dropped);
/// numpy scalars (`np.float64(1.5)`) read as [`Value::Float`], [`Value::Int`] or
/// [`Value::Bool`].
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Python `None`.
    None,
    /// Python `bool`.
    Bool(bool),
    /// Python `int` that fits in an `i64` (larger ints are refused by the reader).
    Int(i64),
    /// Python `float`.
    Float(f64),
    /// Python `str`.
    Str(String),
    /// Python `bytes` or `bytearray`.
    Bytes(Vec<u8>),
    /// Python `list`.
    List(Vec<Value>),
    /// Python `tuple`.
    Tuple(Vec<Value>),
    /// Python `dict` in insertion order, keys unique (a repeated key keeps its first
    /// position and its last value, as in Python).
    Dict(Vec<(Value, Value)>),
    /// A numpy array (always converted to C order and native byte order).
    Array(NdArray),
}

impl Value {
    /// A short Python-style name of the variant, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bytes(_) => "bytes",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Array(_) => "numpy.ndarray",
        }
    }

    /// The entries of a dict.
    pub fn as_dict(&self) -> Option<&[(Value, Value)]> {
        match self {
            Value::Dict(d) => Some(d),
            _ => None,
        }
    }

    /// The elements of a list.
    pub fn as_list(&self) -> Option<&[Value]> {
        match self {
            Value::List(v) => Some(v),
            _ => None,
        }
    }

    /// The elements of a list or a tuple.
    pub fn as_seq(&self) -> Option<&[Value]> {
        match self {
            Value::List(v) | Value::Tuple(v) => Some(v),
            _ => None,
        }
    }

    /// The string, if this is a `str`.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The integer, if this is an `int` (a `bool` is not taken as an int here).
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }

    /// The number as `f64`, if this is a `float` or an `int`.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The flag, if this is a `bool`.
    pub fn as_bool(&self) -> Option<bool> {
        match self {
            Value::Bool(b) => Some(*b),
            _ => None,
        }
    }

    /// The array, if this is a numpy array.
    pub fn as_array(&self) -> Option<&NdArray> {
        match self {
            Value::Array(a) => Some(a),
            _ => None,
        }
    }

    /// Looks up a `str` key in a dict (None if this is not a dict or the key is absent).
    pub fn get(&self, key: &str) -> Option<&Value> {
        self.as_dict()?
            .iter()
            .find(|(k, _)| k.as_str() == Some(key))
            .map(|(_, v)| v)
    }

    /// Takes the elements out of a list or tuple without copying; gives `self` back
    /// otherwise.
    pub fn into_seq(self) -> Result<Vec<Value>, Value> {
        match self {
            Value::List(v) | Value::Tuple(v) => Ok(v),
            other => Err(other),
        }
    }

    /// Takes the entries out of a dict without copying; gives `self` back otherwise.
    pub fn into_dict(self) -> Result<Vec<(Value, Value)>, Value> {
        match self {
            Value::Dict(d) => Ok(d),
            other => Err(other),
        }
    }

    /// Takes the array out without copying; gives `self` back otherwise.
    pub fn into_array(self) -> Result<NdArray, Value> {
        match self {
            Value::Array(a) => Ok(a),
            other => Err(other),
        }
    }
}

/// A numpy array in C (row-major) order.
///
/// Invariant when produced by the reader: `data.len() == shape.iter().product()`
/// (a 0-d array has `shape == []` and one element). [`NdArray::new`] checks it for
/// arrays built by hand; the writer checks it again before writing.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Elements in C order.
    pub data: ArrayData,
}

/// The elements of an [`NdArray`], by element type.
///
/// The reader maps numpy dtypes onto these without loss: `float64`→`F64`,
/// `float32`/`float16`→`F32`, `bool`→`Bool`, `int64`/`uint32`→`I64` (and `uint64` when
/// every value fits), `int32`/`int16`/`int8`/`uint16`→`I32`, `uint8`→`U8`.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    /// `float64` elements.
    F64(Vec<f64>),
    /// `float32` elements.
    F32(Vec<f32>),
    /// `bool` elements.
    Bool(Vec<bool>),
    /// `int64` elements.
    I64(Vec<i64>),
    /// `int32` elements.
    I32(Vec<i32>),
    /// `uint8` elements.
    U8(Vec<u8>),
}

impl ArrayData {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            ArrayData::F64(v) => v.len(),
            ArrayData::F32(v) => v.len(),
            ArrayData::Bool(v) => v.len(),
            ArrayData::I64(v) => v.len(),
            ArrayData::I32(v) => v.len(),
            ArrayData::U8(v) => v.len(),
        }
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The numpy dtype string this data is written as (`"<f8"`, `"|b1"`, ...).
    pub fn dtype_str(&self) -> &'static str {
        match self {
            ArrayData::F64(_) => "<f8",
            ArrayData::F32(_) => "<f4",
            ArrayData::Bool(_) => "|b1",
            ArrayData::I64(_) => "<i8",
            ArrayData::I32(_) => "<i4",
            ArrayData::U8(_) => "|u1",
        }
    }

    /// Bytes per element.
    pub fn itemsize(&self) -> usize {
        match self {
            ArrayData::F64(_) | ArrayData::I64(_) => 8,
            ArrayData::F32(_) | ArrayData::I32(_) => 4,
            ArrayData::Bool(_) | ArrayData::U8(_) => 1,
        }
    }
}

impl NdArray {
    /// An array from a shape and C-order data; `None` if the element count does not
    /// match the shape.
    pub fn new(shape: Vec<usize>, data: ArrayData) -> Option<Self> {
        let n = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))?;
        (n == data.len()).then_some(NdArray { shape, data })
    }

    /// A float64 array; `None` if the element count does not match the shape.
    pub fn from_f64(shape: Vec<usize>, data: Vec<f64>) -> Option<Self> {
        Self::new(shape, ArrayData::F64(data))
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Number of dimensions.
    pub fn ndim(&self) -> usize {
        self.shape.len()
    }

    /// The elements as `f64` slice, without copying, when the array is float64.
    pub fn as_f64_slice(&self) -> Option<&[f64]> {
        match &self.data {
            ArrayData::F64(v) => Some(v),
            _ => None,
        }
    }

    /// The elements as `f32` slice, without copying, when the array is float32.
    pub fn as_f32_slice(&self) -> Option<&[f32]> {
        match &self.data {
            ArrayData::F32(v) => Some(v),
            _ => None,
        }
    }

    /// The elements as `bool` slice, without copying, when the array is bool.
    pub fn as_bool_slice(&self) -> Option<&[bool]> {
        match &self.data {
            ArrayData::Bool(v) => Some(v),
            _ => None,
        }
    }

    /// Every element converted to `f64` (bools as 0/1; int64 beyond 2^53 rounds).
    pub fn to_f64_vec(&self) -> Vec<f64> {
        match &self.data {
            ArrayData::F64(v) => v.clone(),
            ArrayData::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            ArrayData::Bool(v) => v.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect(),
            ArrayData::I64(v) => v.iter().map(|&x| x as f64).collect(),
            ArrayData::I32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            ArrayData::U8(v) => v.iter().map(|&x| f64::from(x)).collect(),
        }
    }

    /// Like [`NdArray::to_f64_vec`] but moves the buffer out when it already is float64
    /// (no copy: the usual case for D4MORL files).
    pub fn into_f64_vec(self) -> Vec<f64> {
        match self.data {
            ArrayData::F64(v) => v,
            _ => self.to_f64_vec(),
        }
    }

    /// Every element converted to `f32` (float64 rounds to nearest).
    pub fn to_f32_vec(&self) -> Vec<f32> {
        match &self.data {
            ArrayData::F64(v) => v.iter().map(|&x| x as f32).collect(),
            ArrayData::F32(v) => v.clone(),
            ArrayData::Bool(v) => v.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect(),
            ArrayData::I64(v) => v.iter().map(|&x| x as f32).collect(),
            ArrayData::I32(v) => v.iter().map(|&x| x as f32).collect(),
            ArrayData::U8(v) => v.iter().map(|&x| f32::from(x)).collect(),
        }
    }

    /// Every element as a truth value (non-zero is true, as `bool(x)` in numpy; NaN is
    /// true).
    pub fn to_bool_vec(&self) -> Vec<bool> {
        match &self.data {
            ArrayData::F64(v) => v.iter().map(|&x| x != 0.0).collect(),
            ArrayData::F32(v) => v.iter().map(|&x| x != 0.0).collect(),
            ArrayData::Bool(v) => v.clone(),
            ArrayData::I64(v) => v.iter().map(|&x| x != 0).collect(),
            ArrayData::I32(v) => v.iter().map(|&x| x != 0).collect(),
            ArrayData::U8(v) => v.iter().map(|&x| x != 0).collect(),
        }
    }
}
