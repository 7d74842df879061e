//! Writing pickles that Python's `pickle.load` (with numpy) reads back.
//!
//! Output is protocol 4, framed like CPython's pickler (64 KiB frames; payloads of
//! 64 KiB or more are written outside frames, straight from the array). numpy arrays
//! are written the way `ndarray.__reduce__` does it:
//! `numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')`, then BUILD with
//! `(1, shape, dtype, False, raw_bytes)`.
//!
//! Module path: `numpy.core.multiarray`, not `numpy._core.multiarray`. numpy 1.x has
//! only `numpy.core` (`numpy._core` exists from 1.26 on), and numpy 2.x keeps
//! `numpy.core.multiarray._reconstruct` as an explicitly warning-free alias for old
//! pickles (numpy/core/multiarray.py). Checked: numpy 2.4.6 and 1.26.4 both load our
//! output under `python -W error`.

use std::io::{self, Write};

use super::opcodes as op;
use super::value::{ArrayData, NdArray, Value};

/// CPython's frame size target (`pickle._Framer._FRAME_SIZE_TARGET`).
const FRAME_TARGET: usize = 64 * 1024;

/// Items per APPENDS / SETITEMS batch, as CPython (`pickle._BATCHSIZE`).
const BATCH: usize = 1000;

/// Elements converted per chunk when streaming large arrays.
const CHUNK_ELEMS: usize = 8192;

const RECONSTRUCT: &[u8] = b"numpy.core.multiarray\n_reconstruct\n";

fn misuse(msg: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg.to_string())
}

/// Memo slots of objects written once and referred to afterwards.
#[derive(Default)]
struct Memo {
    next: u32,
    reconstruct: Option<u32>,
    ndarray: Option<u32>,
    typecode_b: Option<u32>,
    dtype_global: Option<u32>,
    /// One dtype object per [`ArrayData`] variant, in `dtype_index` order.
    dtypes: [Option<u32>; 6],
}

fn dtype_index(d: &ArrayData) -> usize {
    match d {
        ArrayData::F64(_) => 0,
        ArrayData::F32(_) => 1,
        ArrayData::Bool(_) => 2,
        ArrayData::I64(_) => 3,
        ArrayData::I32(_) => 4,
        ArrayData::U8(_) => 5,
    }
}

/// Streaming pickle writer (protocol 4).
///
/// Write one top-level value with [`PickleWriter::write_value`], or open a top-level
/// list with [`PickleWriter::begin_list`] and append to it element by element (nothing
/// but the current element is held in memory: a 50 000-trajectory dataset streams
/// straight to disk), then [`PickleWriter::end_list`] and [`PickleWriter::finish`].
/// Lists may be nested: `begin_list` inside an open list opens an element list.
///
/// ```
/// use diffmorl_pickle::{PickleWriter, Value};
/// let mut w = PickleWriter::new(Vec::new())?;
/// w.begin_list()?;
/// w.write_value(&Value::Int(1))?;
/// w.write_value(&Value::Str("two".into()))?;
/// w.end_list()?;
/// let bytes = w.finish()?;
/// # Ok::<(), std::io::Error>(())
/// ```
pub struct PickleWriter<W: Write> {
    out: W,
    /// Current frame (or, unframed, just an output buffer).
    frame: Vec<u8>,
    framing: bool,
    memo: Memo,
    /// For every open list: items since its last APPENDS (0 = no MARK written yet).
    open: Vec<usize>,
    top_written: bool,
    scratch: Vec<u8>,
}

impl<W: Write> PickleWriter<W> {
    /// A framed protocol-4 writer (what `pickle.dump(obj, f, protocol=4)` produces).
    pub fn new(out: W) -> io::Result<Self> {
        Self::with_framing(out, true)
    }

    /// A protocol-4 writer; `framing = false` omits FRAME opcodes (still valid
    /// protocol 4, read by any Python ≥ 3.4).
    pub fn with_framing(mut out: W, framing: bool) -> io::Result<Self> {
        // PROTO precedes the first frame, as in CPython.
        out.write_all(&[op::PROTO, 4])?;
        Ok(PickleWriter {
            out,
            frame: Vec::with_capacity(FRAME_TARGET + 1024),
            framing,
            memo: Memo::default(),
            open: Vec::new(),
            top_written: false,
            scratch: Vec::new(),
        })
    }

    /// Opens a list: the top-level value if nothing is open, else an element of the
    /// innermost open list.
    pub fn begin_list(&mut self) -> io::Result<()> {
        self.element_begin()?;
        self.frame.push(op::EMPTY_LIST);
        self.open.push(0);
        Ok(())
    }

    /// Writes `value` as the next element of the innermost open list, or as the
    /// top-level value if no list is open.
    pub fn write_value(&mut self, value: &Value) -> io::Result<()> {
        self.element_begin()?;
        self.value(value)?;
        self.element_end()
    }

    /// Closes the innermost open list.
    pub fn end_list(&mut self) -> io::Result<()> {
        let pending = self
            .open
            .pop()
            .ok_or_else(|| misuse("PickleWriter::end_list without an open list"))?;
        if pending > 0 {
            self.frame.push(op::APPENDS);
        }
        self.element_end()
    }

    /// Writes STOP, flushes and gives the output back. Fails if a list is still open
    /// or nothing was written.
    pub fn finish(mut self) -> io::Result<W> {
        if !self.open.is_empty() {
            return Err(misuse("PickleWriter::finish with a list still open"));
        }
        if !self.top_written {
            return Err(misuse("PickleWriter::finish before any value was written"));
        }
        self.frame.push(op::STOP);
        self.commit()?;
        self.out.flush()?;
        Ok(self.out)
    }

    fn element_begin(&mut self) -> io::Result<()> {
        match self.open.last() {
            Some(0) => self.frame.push(op::MARK),
            Some(_) => {}
            None if self.top_written => {
                return Err(misuse(
                    "PickleWriter: a second top-level value (open a list with begin_list first)",
                ))
            }
            None => {}
        }
        Ok(())
    }

    fn element_end(&mut self) -> io::Result<()> {
        match self.open.last_mut() {
            Some(n) => {
                *n += 1;
                if *n == BATCH {
                    self.frame.push(op::APPENDS);
                    *n = 0;
                }
            }
            None => self.top_written = true,
        }
        self.maybe_commit()
    }

    // ------------------------------------------------------------ framing

    fn maybe_commit(&mut self) -> io::Result<()> {
        if self.frame.len() >= FRAME_TARGET {
            self.commit()?;
        }
        Ok(())
    }

    /// Writes the current frame out (at an opcode boundary).
    fn commit(&mut self) -> io::Result<()> {
        if self.frame.is_empty() {
            return Ok(());
        }
        if self.framing {
            let mut h = [0u8; 9];
            h[0] = op::FRAME;
            h[1..].copy_from_slice(&(self.frame.len() as u64).to_le_bytes());
            self.out.write_all(&h)?;
        }
        self.out.write_all(&self.frame)?;
        self.frame.clear();
        Ok(())
    }

    // ------------------------------------------------------------ memo

    fn memoize(&mut self) -> u32 {
        self.frame.push(op::MEMOIZE);
        let i = self.memo.next;
        self.memo.next += 1;
        i
    }

    fn get(&mut self, i: u32) {
        match u8::try_from(i) {
            Ok(b) => self.frame.extend_from_slice(&[op::BINGET, b]),
            Err(_) => {
                self.frame.push(op::LONG_BINGET);
                self.frame.extend_from_slice(&i.to_le_bytes());
            }
        }
    }

    /// Writes a GLOBAL the first time, a memo GET afterwards.
    fn global(&mut self, slot: fn(&mut Memo) -> &mut Option<u32>, text: &[u8]) {
        match *slot(&mut self.memo) {
            Some(i) => self.get(i),
            None => {
                self.frame.push(op::GLOBAL);
                self.frame.extend_from_slice(text);
                let i = self.memoize();
                *slot(&mut self.memo) = Some(i);
            }
        }
    }

    // ------------------------------------------------------------ values

    fn int(&mut self, v: i64) {
        if (0..=0xff).contains(&v) {
            self.frame.extend_from_slice(&[op::BININT1, v as u8]);
        } else if (0..=0xffff).contains(&v) {
            self.frame.push(op::BININT2);
            self.frame.extend_from_slice(&(v as u16).to_le_bytes());
        } else if let Ok(v32) = i32::try_from(v) {
            self.frame.push(op::BININT);
            self.frame.extend_from_slice(&v32.to_le_bytes());
        } else {
            // Shortest little-endian two's complement, as Python's encode_long.
            let bytes = v.to_le_bytes();
            let mut n = 8;
            while n > 1 {
                let top = bytes[n - 1];
                let next_sign = bytes[n - 2] & 0x80;
                if (top == 0x00 && next_sign == 0) || (top == 0xff && next_sign != 0) {
                    n -= 1;
                } else {
                    break;
                }
            }
            self.frame.extend_from_slice(&[op::LONG1, n as u8]);
            self.frame.extend_from_slice(&bytes[..n]);
        }
    }

    fn str(&mut self, s: &str) -> io::Result<()> {
        let b = s.as_bytes();
        match u32::try_from(b.len()) {
            Ok(n) => {
                let mut h = vec![op::BINUNICODE];
                h.extend_from_slice(&n.to_le_bytes());
                self.raw_payload(&h, b)
            }
            Err(_) => {
                let mut h = vec![op::BINUNICODE8];
                h.extend_from_slice(&(b.len() as u64).to_le_bytes());
                self.raw_payload(&h, b)
            }
        }
    }

    fn bytes_header(len: usize) -> Vec<u8> {
        let mut h = Vec::with_capacity(9);
        if let Ok(n) = u8::try_from(len) {
            h.extend_from_slice(&[op::SHORT_BINBYTES, n]);
        } else if let Ok(n) = u32::try_from(len) {
            h.push(op::BINBYTES);
            h.extend_from_slice(&n.to_le_bytes());
        } else {
            h.push(op::BINBYTES8);
            h.extend_from_slice(&(len as u64).to_le_bytes());
        }
        h
    }

    /// An opcode with a payload; large payloads go outside frames, as CPython's
    /// `_Framer.write_large_bytes`.
    fn raw_payload(&mut self, header: &[u8], payload: &[u8]) -> io::Result<()> {
        if payload.len() >= FRAME_TARGET {
            self.commit()?;
            self.out.write_all(header)?;
            self.out.write_all(payload)
        } else {
            self.frame.extend_from_slice(header);
            self.frame.extend_from_slice(payload);
            self.maybe_commit()
        }
    }

    fn value(&mut self, v: &Value) -> io::Result<()> {
        match v {
            Value::None => self.frame.push(op::NONE),
            Value::Bool(true) => self.frame.push(op::NEWTRUE),
            Value::Bool(false) => self.frame.push(op::NEWFALSE),
            Value::Int(i) => self.int(*i),
            Value::Float(f) => {
                self.frame.push(op::BINFLOAT);
                self.frame.extend_from_slice(&f.to_be_bytes());
            }
            Value::Str(s) => self.str(s)?,
            Value::Bytes(b) => {
                let h = Self::bytes_header(b.len());
                self.raw_payload(&h, b)?;
            }
            Value::List(items) => {
                self.frame.push(op::EMPTY_LIST);
                for chunk in items.chunks(BATCH) {
                    if let [one] = chunk {
                        self.value(one)?;
                        self.frame.push(op::APPEND);
                    } else {
                        self.frame.push(op::MARK);
                        for x in chunk {
                            self.value(x)?;
                        }
                        self.frame.push(op::APPENDS);
                    }
                    self.maybe_commit()?;
                }
            }
            Value::Tuple(items) => self.tuple(items)?,
            Value::Dict(pairs) => {
                self.frame.push(op::EMPTY_DICT);
                for chunk in pairs.chunks(BATCH) {
                    if let [(k, x)] = chunk {
                        self.value(k)?;
                        self.value(x)?;
                        self.frame.push(op::SETITEM);
                    } else {
                        self.frame.push(op::MARK);
                        for (k, x) in chunk {
                            self.value(k)?;
                            self.value(x)?;
                        }
                        self.frame.push(op::SETITEMS);
                    }
                    self.maybe_commit()?;
                }
            }
            Value::Array(a) => self.array(a)?,
        }
        self.maybe_commit()
    }

    fn tuple(&mut self, items: &[Value]) -> io::Result<()> {
        match items.len() {
            0 => self.frame.push(op::EMPTY_TUPLE),
            1..=3 => {
                for x in items {
                    self.value(x)?;
                }
                self.frame.push(op::TUPLE1 + (items.len() as u8 - 1));
            }
            _ => {
                self.frame.push(op::MARK);
                for x in items {
                    self.value(x)?;
                }
                self.frame.push(op::TUPLE);
            }
        }
        Ok(())
    }

    /// A short ASCII str as BINUNICODE (used for dtype codes, never large).
    fn short_text(&mut self, s: &str) {
        self.frame.push(op::BINUNICODE);
        self.frame
            .extend_from_slice(&(s.len() as u32).to_le_bytes());
        self.frame.extend_from_slice(s.as_bytes());
    }

    fn dtype(&mut self, data: &ArrayData) {
        let idx = dtype_index(data);
        if let Some(i) = self.memo.dtypes[idx] {
            self.get(i);
            return;
        }
        let dt = data.dtype_str();
        let (order, code) = dt.split_at(1);
        // numpy.dtype(code, False, True), then BUILD (3, order, None, None, None, -1, -1, 0).
        self.global(|m| &mut m.dtype_global, b"numpy\ndtype\n");
        self.short_text(code);
        self.frame
            .extend_from_slice(&[op::NEWFALSE, op::NEWTRUE, op::TUPLE3, op::REDUCE]);
        self.frame.extend_from_slice(&[op::MARK, op::BININT1, 3]);
        self.short_text(order);
        self.frame
            .extend_from_slice(&[op::NONE, op::NONE, op::NONE]);
        for _ in 0..2 {
            self.frame.push(op::BININT);
            self.frame.extend_from_slice(&(-1i32).to_le_bytes());
        }
        self.frame
            .extend_from_slice(&[op::BININT1, 0, op::TUPLE, op::BUILD]);
        let i = self.memoize();
        self.memo.dtypes[idx] = Some(i);
    }

    fn array(&mut self, a: &NdArray) -> io::Result<()> {
        let n = a
            .shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| misuse("NdArray shape overflows"))?;
        if n != a.data.len() {
            return Err(misuse(&format!(
                "NdArray shape {:?} needs {n} elements but the data has {}",
                a.shape,
                a.data.len()
            )));
        }
        // _reconstruct(numpy.ndarray, (0,), b'b')
        self.global(|m| &mut m.reconstruct, RECONSTRUCT);
        self.global(|m| &mut m.ndarray, b"numpy\nndarray\n");
        self.frame.extend_from_slice(&[op::BININT1, 0, op::TUPLE1]);
        match self.memo.typecode_b {
            Some(i) => self.get(i),
            None => {
                self.frame.extend_from_slice(&[op::SHORT_BINBYTES, 1, b'b']);
                let i = self.memoize();
                self.memo.typecode_b = Some(i);
            }
        }
        self.frame.extend_from_slice(&[op::TUPLE3, op::REDUCE]);
        // BUILD (1, shape, dtype, is_fortran=False, rawdata)
        self.frame.extend_from_slice(&[op::MARK, op::BININT1, 1]);
        let shape: Vec<Value> = a.shape.iter().map(|&d| Value::Int(d as i64)).collect();
        self.tuple(&shape)?;
        self.dtype(&a.data);
        self.frame.push(op::NEWFALSE);
        self.array_bytes(&a.data)?;
        self.frame.extend_from_slice(&[op::TUPLE, op::BUILD]);
        Ok(())
    }

    /// The array payload, little-endian, converted in chunks so that large arrays
    /// stream without an intermediate copy of the whole buffer.
    fn array_bytes(&mut self, data: &ArrayData) -> io::Result<()> {
        let nbytes = data.len() * data.itemsize();
        let header = Self::bytes_header(nbytes);
        if let ArrayData::U8(v) = data {
            return self.raw_payload(&header, v);
        }
        let large = nbytes >= FRAME_TARGET;
        if large {
            self.commit()?;
            self.out.write_all(&header)?;
        } else {
            self.frame.extend_from_slice(&header);
        }
        let mut start = 0;
        while start < data.len() {
            let end = (start + CHUNK_ELEMS).min(data.len());
            let buf = if large {
                &mut self.scratch
            } else {
                &mut self.frame
            };
            if large {
                buf.clear();
            }
            encode_le(data, start, end, buf);
            if large {
                self.out.write_all(&self.scratch)?;
            }
            start = end;
        }
        if !large {
            self.maybe_commit()?;
        }
        Ok(())
    }
}

/// Appends elements `start..end` of `data` to `buf` as little-endian bytes.
fn encode_le(data: &ArrayData, start: usize, end: usize, buf: &mut Vec<u8>) {
    match data {
        ArrayData::F64(v) => v[start..end]
            .iter()
            .for_each(|x| buf.extend_from_slice(&x.to_le_bytes())),
        ArrayData::F32(v) => v[start..end]
            .iter()
            .for_each(|x| buf.extend_from_slice(&x.to_le_bytes())),
        ArrayData::I64(v) => v[start..end]
            .iter()
            .for_each(|x| buf.extend_from_slice(&x.to_le_bytes())),
        ArrayData::I32(v) => v[start..end]
            .iter()
            .for_each(|x| buf.extend_from_slice(&x.to_le_bytes())),
        ArrayData::Bool(v) => buf.extend(v[start..end].iter().map(|&b| u8::from(b))),
        ArrayData::U8(v) => buf.extend_from_slice(&v[start..end]),
    }
}

/// Writes `value` as a complete protocol-4 pickle.
pub fn write_pickle<W: Write>(w: W, value: &Value) -> io::Result<()> {
    let mut pw = PickleWriter::new(w)?;
    pw.write_value(value)?;
    pw.finish()?;
    Ok(())
}
