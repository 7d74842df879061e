//! Writing safetensors files with metadata, streamed from slices.
//!
//! Datasets and checkpoints are both safetensors files (readable by Python's
//! `safetensors` package). The format is an 8-byte little-endian header length, a JSON
//! header (`{name: {dtype, shape, data_offsets}}` plus `__metadata__`, a string map) padded
//! with spaces to 8-byte alignment, then the raw little-endian tensor bytes. Writing it
//! here lets large buffers stream to disk without an intermediate copy; reading uses the
//! `safetensors` crate.

use std::collections::BTreeMap;
use std::io::{self, Write};
use std::path::Path;

use crate::io::{write_atomic, OverwritePolicy};

/// The element types this writer knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementType {
    /// float32.
    F32,
    /// float64.
    F64,
    /// int64.
    I64,
    /// uint8.
    U8,
}

impl ElementType {
    /// The safetensors dtype name.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "F32",
            Self::F64 => "F64",
            Self::I64 => "I64",
            Self::U8 => "U8",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::F64 | Self::I64 => 8,
            Self::U8 => 1,
        }
    }
}

/// Borrowed tensor data.
#[derive(Debug, Clone, Copy)]
pub enum TensorData<'a> {
    /// float32.
    F32(&'a [f32]),
    /// float64.
    F64(&'a [f64]),
    /// int64.
    I64(&'a [i64]),
    /// uint8.
    U8(&'a [u8]),
    /// `values` elements already in little-endian bytes in the file at `path` (a tensor
    /// spilled to disk while it was produced); copied into the output as they are.
    File {
        /// Element type.
        element: ElementType,
        /// Number of elements.
        values: usize,
        /// The file holding exactly `values` elements.
        path: &'a Path,
    },
}

impl TensorData<'_> {
    fn element(&self) -> ElementType {
        match self {
            Self::F32(_) => ElementType::F32,
            Self::F64(_) => ElementType::F64,
            Self::I64(_) => ElementType::I64,
            Self::U8(_) => ElementType::U8,
            Self::File { element, .. } => *element,
        }
    }

    fn dtype(&self) -> &'static str {
        self.element().name()
    }

    fn len(&self) -> usize {
        match self {
            Self::F32(v) => v.len(),
            Self::F64(v) => v.len(),
            Self::I64(v) => v.len(),
            Self::U8(v) => v.len(),
            Self::File { values, .. } => *values,
        }
    }

    fn n_bytes(&self) -> usize {
        self.len() * self.element().size()
    }

    fn write_to(&self, w: &mut dyn Write) -> io::Result<()> {
        fn chunked<T: Copy, const N: usize>(
            w: &mut dyn Write,
            v: &[T],
            to: fn(T) -> [u8; N],
        ) -> io::Result<()> {
            let mut buf = Vec::with_capacity(N * 8192);
            for block in v.chunks(8192) {
                buf.clear();
                for &x in block {
                    buf.extend_from_slice(&to(x));
                }
                w.write_all(&buf)?;
            }
            Ok(())
        }
        match self {
            Self::F32(v) => chunked(w, v, f32::to_le_bytes),
            Self::F64(v) => chunked(w, v, f64::to_le_bytes),
            Self::I64(v) => chunked(w, v, i64::to_le_bytes),
            Self::U8(v) => w.write_all(v),
            Self::File { path, .. } => {
                let mut f = std::fs::File::open(path)?;
                let copied = io::copy(&mut f, w)?;
                if copied != self.n_bytes() as u64 {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidData,
                        format!(
                            "{} holds {copied} bytes, expected {}",
                            path.display(),
                            self.n_bytes()
                        ),
                    ));
                }
                Ok(())
            }
        }
    }
}

/// One named tensor to write.
#[derive(Debug, Clone)]
pub struct TensorEntry<'a> {
    /// Tensor name.
    pub name: String,
    /// Shape (the product must equal the data length).
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub data: TensorData<'a>,
}

impl<'a> TensorEntry<'a> {
    /// An entry.
    pub fn new(name: impl Into<String>, shape: Vec<usize>, data: TensorData<'a>) -> Self {
        Self {
            name: name.into(),
            shape,
            data,
        }
    }
}

fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Writes a safetensors file atomically (temp + rename).
pub fn write_safetensors(
    path: &Path,
    policy: OverwritePolicy,
    tensors: &[TensorEntry<'_>],
    metadata: &BTreeMap<String, String>,
) -> io::Result<()> {
    let mut header = String::from("{");
    let meta: Vec<String> = metadata
        .iter()
        .map(|(k, v)| format!("{}:{}", json_string(k), json_string(v)))
        .collect();
    header.push_str(&format!("\"__metadata__\":{{{}}}", meta.join(",")));
    let mut offset = 0usize;
    for t in tensors {
        if t.shape.iter().product::<usize>() != t.data.len() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "tensor '{}' has {} values but shape {:?}",
                    t.name,
                    t.data.len(),
                    t.shape
                ),
            ));
        }
        let end = offset + t.data.n_bytes();
        let shape: Vec<String> = t.shape.iter().map(|d| d.to_string()).collect();
        header.push_str(&format!(
            ",{}:{{\"dtype\":\"{}\",\"shape\":[{}],\"data_offsets\":[{offset},{end}]}}",
            json_string(&t.name),
            t.data.dtype(),
            shape.join(",")
        ));
        offset = end;
    }
    header.push('}');
    let mut header = header.into_bytes();
    while header.len() % 8 != 0 {
        header.push(b' ');
    }
    write_atomic(path, policy, |w| -> io::Result<()> {
        w.write_all(&(header.len() as u64).to_le_bytes())?;
        w.write_all(&header)?;
        for t in tensors {
            t.data.write_to(w)?;
        }
        Ok(())
    })
}
