//! A data-only reader and writer for Python pickles holding numpy arrays (D4MORL).
//!
//! Python's `pickle` is a small stack language that can call any importable function,
//! so a pickle must never be "executed". This module reads the subset that plain data
//! uses and nothing else:
//!
//! - protocols 0–5 (protocol 0/1 text opcodes for ints, floats, strings and the memo
//!   are understood; their object-instantiation opcodes `INST`/`OBJ` are refused),
//!   with or without protocol-4 framing;
//! - `None`, `bool`, `int` (up to 64 bits), `float`, `str`, `bytes`, `bytearray`,
//!   `list`, `tuple`, `dict`, `collections.OrderedDict`, `collections.defaultdict`;
//! - numpy arrays pickled through `numpy.core.multiarray._reconstruct` (protocols 0–4,
//!   and 5 for non-contiguous arrays) or `numpy.core.numeric._frombuffer` (protocol 5,
//!   in-band buffers), under both the numpy 1.x (`numpy.core`) and 2.x
//!   (`numpy._core`) module names; C and Fortran order; byte orders `<`, `>`, `|`, `=`;
//!   dtypes float64/32/16, int64/32/16/8, uint64/32/16/8 and bool (see [`ArrayData`]
//!   for how they map); numpy scalars (`np.float64(1.5)`).
//!
//! Every other global, every call (`REDUCE`, `NEWOBJ`, ...) of something outside this
//! whitelist, persistent ids, extension codes and out-of-band buffers are refused with
//! an error naming the opcode and its byte offset. [`Limits`] bound nesting depth, memo
//! size, container lengths, total bytes and total objects, and every length field is
//! checked before anything is allocated, so a hostile file can neither run code nor
//! make the reader allocate without bound.
//!
//! Reading: [`read_pickle_file`] (what D4MORL loading uses) or [`read_pickle`] for any
//! reader. Writing: [`PickleWriter`] (streams a top-level list element by element) or
//! [`write_pickle`]. Timing: [`mod@bench`].
//!
//! ```
//! use diffmorl_pickle::{read_pickle, write_pickle, ArrayData, Limits, NdArray, Value};
//! let traj = Value::Dict(vec![(
//!     Value::Str("terminals".into()),
//!     Value::Array(NdArray::new(vec![2], ArrayData::Bool(vec![false, true])).unwrap()),
//! )]);
//! let mut bytes = Vec::new();
//! write_pickle(&mut bytes, &Value::List(vec![traj.clone()]))?;
//! let back = read_pickle(bytes.as_slice(), &Limits::for_input_len(bytes.len() as u64))?;
//! assert_eq!(back, Value::List(vec![traj]));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod bench;
mod codec;
mod error;
mod input;
mod keys;
mod numpy;
mod opcodes;
mod reader;
mod value;
mod writer;

use std::fs::File;
use std::io::Read;
use std::path::Path;

pub use error::PickleError;
pub use value::{ArrayData, NdArray, Value};
pub use writer::{write_pickle, PickleWriter};

/// Read buffer for files: large enough that per-call overhead vanishes next to the
/// array copies, small enough not to matter in memory.
const FILE_BUFFER: usize = 1 << 20;

/// Read buffer for arbitrary readers.
const STREAM_BUFFER: usize = 64 << 10;

/// Bounds on what a pickle may make the reader do.
///
/// The defaults suit a stream of unknown length; [`Limits::for_input_len`] tightens
/// them for input of known size (as [`read_pickle_file`] does), so that no length field
/// can claim more than the file holds. Whatever the limits, payloads of unknown-length
/// streams are read in growing steps (a lying length field costs at most twice the data
/// really present), and copies made for objects the pickle references more than once
/// may total at most the input size plus 64 MiB and 2^20 objects, so a small pickle of
/// nested shared references cannot expand exponentially.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Limits {
    /// Deepest nesting of containers in the result, and of MARKs while reading. The
    /// result is assembled recursively: values much above 10 000 need a thread with a
    /// larger stack than the default 2 MiB.
    pub max_depth: usize,
    /// Most memo entries.
    pub max_memo: usize,
    /// Longest list, tuple or dict, and the deepest the unpickling stack may grow.
    pub max_container_len: usize,
    /// Most bytes of strings, bytes and array data, counting copies made for objects
    /// the pickle references more than once, plus a fixed cost per object (160 bytes) and
    /// per value on the unpickling stack (48 bytes), so that memory stays within this bound
    /// for a file of tiny objects too.
    pub max_total_bytes: u64,
    /// Most objects created, counting copies made for shared references.
    pub max_total_elements: u64,
    /// Length of the input, when known: every length field must fit in what is left.
    pub input_len: Option<u64>,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            // Real data pickles nest a handful of levels (D4MORL: 3). The bound also
            // keeps the recursive conversion far from the thread's stack size.
            max_depth: 256,
            max_memo: 1 << 28,
            max_container_len: 1 << 28,
            max_total_bytes: 1 << 36,
            max_total_elements: 1 << 32,
            input_len: None,
        }
    }
}

impl Limits {
    /// Limits for an input of `len` bytes: lengths must fit in the input; the bytes and
    /// fixed per-object costs charged may total twice the input plus 64 MiB, and the
    /// objects twice the input's bytes plus 2^20 (the slack covers legitimately shared
    /// small objects such as dict keys). Twice, not once: a data pickle's arrays take about
    /// the file's size, and its many small objects (a D4MORL file of 50 000 trajectories
    /// holds about a million: dicts, keys, shapes, dtypes) are charged 160 bytes each on
    /// top, more than any fixed slack (such a file was refused with the input's size
    /// plus 64 MiB), while a file of tiny objects still cannot make the result use more
    /// than about twice its size.
    pub fn for_input_len(len: u64) -> Self {
        let d = Limits::default();
        Limits {
            max_memo: d.max_memo.min(usize::try_from(len).unwrap_or(usize::MAX)),
            max_total_bytes: len.saturating_mul(2).saturating_add(64 << 20),
            // Each object needs at least one opcode byte, and one container slot at most
            // one more; the slack covers shared references.
            max_total_elements: len.saturating_mul(2).saturating_add(1 << 20),
            input_len: Some(len),
            ..d
        }
    }
}

/// Reads one pickle from `reader`, stopping after its STOP opcode (trailing bytes are
/// left unread, as Python's `pickle.load` does).
pub fn read_pickle<R: Read>(reader: R, limits: &Limits) -> Result<Value, PickleError> {
    let mut input = input::Input::new(reader, STREAM_BUFFER);
    reader::unpickle(&mut input, limits)
}

/// Reads a pickle file, buffered, with [`Limits::for_input_len`] of its size (default
/// limits for a pipe or other non-regular file, whose size is unknown).
pub fn read_pickle_file(path: &Path) -> Result<Value, PickleError> {
    let io_err = |source| PickleError::Io { offset: 0, source };
    let file = File::open(path).map_err(io_err)?;
    let meta = file.metadata().map_err(io_err)?;
    let limits = if meta.is_file() {
        Limits::for_input_len(meta.len())
    } else {
        Limits::default()
    };
    let mut input = input::Input::new(file, FILE_BUFFER);
    reader::unpickle(&mut input, &limits)
}
