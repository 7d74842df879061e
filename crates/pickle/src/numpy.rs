//! numpy dtypes and arrays: turning `(dtype, shape, raw bytes, order)` into an
//! [`NdArray`] in C order and native byte order.

use super::value::{ArrayData, NdArray};

/// Element type of a numpy array we can read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    F8,
    F4,
    F2,
    I8,
    I4,
    I2,
    I1,
    U8,
    U4,
    U2,
    U1,
    B1,
}

impl Kind {
    pub(crate) fn itemsize(self) -> usize {
        match self {
            Kind::F8 | Kind::I8 | Kind::U8 => 8,
            Kind::F4 | Kind::I4 | Kind::U4 => 4,
            Kind::F2 | Kind::I2 | Kind::U2 => 2,
            Kind::I1 | Kind::U1 | Kind::B1 => 1,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Kind::F8 => "f8",
            Kind::F4 => "f4",
            Kind::F2 => "f2",
            Kind::I8 => "i8",
            Kind::I4 => "i4",
            Kind::I2 => "i2",
            Kind::I1 => "i1",
            Kind::U8 => "u8",
            Kind::U4 => "u4",
            Kind::U2 => "u2",
            Kind::U1 => "u1",
            Kind::B1 => "b1",
        }
    }
}

/// Byte order of a dtype, as numpy spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Order {
    /// `<`
    Little,
    /// `>`
    Big,
    /// `=`: the byte order of the machine reading the data (numpy writes `<`/`>` when
    /// pickling, so this only appears in hand-made pickles).
    Native,
    /// `|`: not applicable (1-byte types).
    NotApplicable,
}

impl Order {
    pub(crate) fn from_char(c: &str) -> Option<Order> {
        match c {
            "<" => Some(Order::Little),
            ">" => Some(Order::Big),
            "=" => Some(Order::Native),
            "|" => Some(Order::NotApplicable),
            _ => None,
        }
    }

    fn char(self) -> char {
        match self {
            Order::Little => '<',
            Order::Big => '>',
            Order::Native => '=',
            Order::NotApplicable => '|',
        }
    }

    fn is_little(self) -> bool {
        match self {
            Order::Little => true,
            Order::Big => false,
            Order::Native | Order::NotApplicable => cfg!(target_endian = "little"),
        }
    }
}

/// A numpy dtype object under construction (`numpy.dtype(...)` then `BUILD`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Dtype {
    pub(crate) kind: Kind,
    pub(crate) order: Order,
}

impl Dtype {
    pub(crate) fn describe(self) -> String {
        format!("{}{}", self.order.char(), self.kind.name())
    }
}

/// Parses the first argument of `numpy.dtype(...)` as numpy pickles it (`'f8'`, `'b1'`,
/// `'<i4'`...); a few common aliases are accepted too.
pub(crate) fn parse_dtype(s: &str) -> Result<Dtype, String> {
    let (order, rest) = match s.get(..1).and_then(Order::from_char) {
        Some(o) => (Some(o), &s[1..]),
        None => (None, s),
    };
    let kind = match rest {
        "f8" | "d" | "float64" => Kind::F8,
        "f4" | "f" | "float32" => Kind::F4,
        "f2" | "e" | "float16" => Kind::F2,
        "i8" | "q" | "int64" => Kind::I8,
        "i4" | "i" | "int32" => Kind::I4,
        "i2" | "h" | "int16" => Kind::I2,
        "i1" | "b" | "int8" => Kind::I1,
        "u8" | "Q" | "uint64" => Kind::U8,
        "u4" | "I" | "uint32" => Kind::U4,
        "u2" | "H" | "uint16" => Kind::U2,
        "u1" | "B" | "uint8" => Kind::U1,
        "b1" | "?" | "bool" => Kind::B1,
        _ => {
            return Err(format!(
                "unknown or unsupported numpy dtype {s:?} (supported: float64/32/16, int64/32/16/8, uint64/32/16/8, bool)"
            ))
        }
    };
    let order = order.unwrap_or(if kind.itemsize() == 1 {
        Order::NotApplicable
    } else {
        Order::Native
    });
    Ok(Dtype { kind, order })
}

/// Number of elements of `shape`, or an error when it overflows.
pub(crate) fn element_count(shape: &[usize]) -> Result<usize, String> {
    shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| format!("array shape {shape:?} has more elements than fit in memory"))
}

/// Decodes fixed-size elements. `chunks_exact` guarantees every chunk has `N` bytes,
/// so the copy cannot fail; the loop compiles to a plain (vectorised) copy for the
/// native byte order.
fn decode<const N: usize, T>(raw: &[u8], f: impl Fn([u8; N]) -> T) -> Vec<T> {
    raw.chunks_exact(N)
        .map(|c| {
            let mut a = [0u8; N];
            a.copy_from_slice(c);
            f(a)
        })
        .collect()
}

/// IEEE half → single precision (exact: every f16 is representable as f32).
pub(crate) fn f16_to_f32(h: u16) -> f32 {
    let sign = u32::from(h >> 15) << 31;
    let exp = u32::from((h >> 10) & 0x1f);
    let mant = u32::from(h & 0x3ff);
    let bits = match (exp, mant) {
        (0, 0) => sign,
        (0, _) => {
            // Subnormal half: normalise the mantissa into an f32 exponent.
            let mut e: u32 = 127 - 15 + 1;
            let mut m = mant;
            while m & 0x400 == 0 {
                m <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((m & 0x3ff) << 13)
        }
        (31, _) => sign | (0xff << 23) | (mant << 13),
        _ => sign | ((exp + 127 - 15) << 23) | (mant << 13),
    };
    f32::from_bits(bits)
}

/// Converts raw element bytes to typed data (byte order handled, no layout change).
/// Consumes `raw` so that uint8 data is moved rather than copied.
fn typed(dtype: Dtype, raw: Vec<u8>) -> Result<ArrayData, String> {
    let le = dtype.order.is_little();
    macro_rules! dec {
        ($n:literal, $t:ty) => {
            if le {
                decode::<$n, $t>(&raw, <$t>::from_le_bytes)
            } else {
                decode::<$n, $t>(&raw, <$t>::from_be_bytes)
            }
        };
    }
    Ok(match dtype.kind {
        Kind::F8 => ArrayData::F64(dec!(8, f64)),
        Kind::F4 => ArrayData::F32(dec!(4, f32)),
        Kind::F2 => ArrayData::F32(dec!(2, u16).into_iter().map(f16_to_f32).collect()),
        Kind::I8 => ArrayData::I64(dec!(8, i64)),
        Kind::I4 => ArrayData::I32(dec!(4, i32)),
        Kind::I2 => ArrayData::I32(dec!(2, i16).into_iter().map(i32::from).collect()),
        Kind::I1 => ArrayData::I32(raw.iter().map(|&b| i32::from(b as i8)).collect()),
        Kind::U8 => {
            let v = dec!(8, u64);
            let mut out = Vec::with_capacity(v.len());
            for x in v {
                out.push(i64::try_from(x).map_err(|_| {
                    format!("uint64 array holds {x}, which does not fit the int64 this reader stores uint64 as")
                })?);
            }
            ArrayData::I64(out)
        }
        Kind::U4 => ArrayData::I64(dec!(4, u32).into_iter().map(i64::from).collect()),
        Kind::U2 => ArrayData::I32(dec!(2, u16).into_iter().map(i32::from).collect()),
        Kind::U1 => ArrayData::U8(raw),
        Kind::B1 => ArrayData::Bool(raw.iter().map(|&b| b != 0).collect()),
    })
}

/// Reorders Fortran-order (column-major) elements into C order.
fn fortran_to_c<T: Copy>(data: Vec<T>, shape: &[usize]) -> Vec<T> {
    let n = data.len();
    if shape.len() < 2 || n == 0 {
        return data;
    }
    // Column-major strides: the first index varies fastest.
    let mut fstride = Vec::with_capacity(shape.len());
    let mut s = 1usize;
    for &d in shape {
        fstride.push(s);
        s *= d;
    }
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; shape.len()];
    let mut off = 0usize;
    for _ in 0..n {
        // `off` stays below n: it is a valid column-major offset of `idx`, and the
        // caller checked that n is the product of `shape`.
        if let Some(&x) = data.get(off) {
            out.push(x);
        }
        // Advance the C-order index (last dimension fastest), keeping `off` in step.
        for k in (0..shape.len()).rev() {
            idx[k] += 1;
            off += fstride[k];
            if idx[k] < shape[k] {
                break;
            }
            off -= fstride[k] * shape[k];
            idx[k] = 0;
        }
    }
    out
}

fn to_c_order(data: ArrayData, shape: &[usize]) -> ArrayData {
    match data {
        ArrayData::F64(v) => ArrayData::F64(fortran_to_c(v, shape)),
        ArrayData::F32(v) => ArrayData::F32(fortran_to_c(v, shape)),
        ArrayData::Bool(v) => ArrayData::Bool(fortran_to_c(v, shape)),
        ArrayData::I64(v) => ArrayData::I64(fortran_to_c(v, shape)),
        ArrayData::I32(v) => ArrayData::I32(fortran_to_c(v, shape)),
        ArrayData::U8(v) => ArrayData::U8(fortran_to_c(v, shape)),
    }
}

/// Assembles an array from its pickled parts, checking that the byte length matches
/// the shape before converting anything.
pub(crate) fn build_array(
    dtype: Dtype,
    shape: Vec<usize>,
    raw: Vec<u8>,
    fortran: bool,
) -> Result<NdArray, String> {
    let n = element_count(&shape)?;
    let need = n.checked_mul(dtype.kind.itemsize()).ok_or_else(|| {
        format!(
            "array shape {shape:?} of dtype {} overflows",
            dtype.describe()
        )
    })?;
    if raw.len() != need {
        return Err(format!(
            "array data has {} bytes but shape {shape:?} of dtype {} needs {need}",
            raw.len(),
            dtype.describe()
        ));
    }
    let data = typed(dtype, raw)?;
    let data = if fortran {
        to_c_order(data, &shape)
    } else {
        data
    };
    Ok(NdArray { shape, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_precision_values() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert_eq!(f16_to_f32(0x8000).to_bits(), (-0.0f32).to_bits());
        assert!(f16_to_f32(0x7c00).is_infinite());
        assert!(f16_to_f32(0x7e00).is_nan());
    }

    #[test]
    fn fortran_transpose_3d() {
        // shape (2,3,4) in F order: element (i,j,k) at i + 2j + 6k.
        let shape = [2usize, 3, 4];
        let f: Vec<i64> = (0..24).collect();
        let c = fortran_to_c(f.clone(), &shape);
        let mut expect = Vec::new();
        for i in 0..2 {
            for j in 0..3 {
                for k in 0..4 {
                    expect.push(f[i + 2 * j + 6 * k]);
                }
            }
        }
        assert_eq!(c, expect);
    }

    #[test]
    fn dtype_strings() {
        assert_eq!(parse_dtype("f8").map(|d| d.kind), Ok(Kind::F8));
        assert_eq!(parse_dtype(">i4").map(|d| d.order), Ok(Order::Big));
        assert_eq!(parse_dtype("b1").map(|d| d.order), Ok(Order::NotApplicable));
        assert!(parse_dtype("c16").is_err());
        assert!(parse_dtype("").is_err());
        assert!(parse_dtype("<").is_err());
    }
}
