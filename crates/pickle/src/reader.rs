//! The unpickling machine: a stack machine over data-only objects.
//!
//! Objects live in an arena (`nodes`) and the stack, memo and containers hold small
//! [`Item`]s that refer to them, so memo references share instead of copying (a memo
//! entry costs 16 bytes whatever it names) and containers filled after being memoized
//! (`EMPTY_LIST, MEMOIZE, MARK, ..., APPENDS`, Python's usual order) are seen filled by
//! every reference. After `STOP` the reachable graph is turned into a [`Value`] tree:
//! an object referenced once is moved, one referenced several times is cloned, and the
//! clones are charged to the limits so a small pickle of shared references cannot
//! expand into a huge tree.

use std::collections::HashMap;
use std::io::Read;

use super::codec::{
    decode_long, decode_raw_unicode_escape, decode_string_literal, latin1_from_utf8, utf8_to_latin1,
};
use super::error::PickleError;
use super::input::{Input, LineError};
use super::keys::dedupe_keys;
use super::numpy::{self, Dtype, Order};
use super::opcodes::{self as op, name};
use super::value::{NdArray, Value};
use super::Limits;

/// Longest text line accepted for names and numbers (GLOBAL, INT, GET, ...).
const MAX_NAME_LINE: usize = 4096;

/// Payloads of unknown-length streams are read in growing steps starting here, so a
/// length field cannot make us allocate more than twice the data actually present.
const READ_STEP: usize = 1 << 20;

/// BINUNICODE payloads from this size on are tried as latin-1 first (see
/// `Machine::text_node`); short strings (names, keys) go straight to UTF-8.
const LATIN1_MIN: usize = 4096;

/// Longest integer accepted by LONG1/LONG4, in bytes; anything longer cannot fit i64
/// (longer encodings with only sign bytes are not produced by Python).
const MAX_LONG_BYTES: u64 = 64;

/// Copies made for objects referenced more than once may total at most the input read
/// plus this many bytes (and objects), whatever the limits: legitimate pickles share
/// small things (dict keys, dtypes), while a small pickle of nested shared references
/// ("billion laughs") would otherwise expand exponentially.
const CLONE_SLACK_BYTES: u64 = 64 << 20;
const CLONE_SLACK_ELEMENTS: u64 = 1 << 20;

/// A stack / memo / container slot: small scalars inline, everything else in the arena.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Item {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Node(u32),
}

/// The whitelisted globals. Nothing else can be named by a pickle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Global {
    /// `numpy.core.multiarray._reconstruct` / `numpy._core.multiarray._reconstruct`.
    Reconstruct,
    /// `numpy.core.multiarray.scalar` (numpy scalars such as `np.float64(1.5)`).
    Scalar,
    /// `numpy.ndarray` (only as the first argument of `_reconstruct`).
    NdArray,
    /// `numpy.dtype`.
    Dtype,
    /// `numpy.core.numeric._frombuffer` (protocol-5 arrays).
    FromBuffer,
    /// `_codecs.encode` (protocol-2 `bytes`).
    CodecsEncode,
    /// `collections.OrderedDict`.
    OrderedDict,
    /// `collections.defaultdict`.
    DefaultDict,
    /// `builtins.bytearray`.
    ByteArray,
    /// A builtin type name, only usable as a `defaultdict` factory.
    Builtin(&'static str),
}

impl Global {
    fn resolve(module: &str, name: &str) -> Option<Global> {
        Some(match (module, name) {
            ("numpy.core.multiarray" | "numpy._core.multiarray", "_reconstruct") => {
                Global::Reconstruct
            }
            ("numpy.core.multiarray" | "numpy._core.multiarray", "scalar") => Global::Scalar,
            ("numpy", "ndarray") => Global::NdArray,
            ("numpy", "dtype") => Global::Dtype,
            ("numpy.core.numeric" | "numpy._core.numeric", "_frombuffer") => Global::FromBuffer,
            ("_codecs", "encode") => Global::CodecsEncode,
            ("collections", "OrderedDict") => Global::OrderedDict,
            ("collections", "defaultdict") => Global::DefaultDict,
            // Python 3 writes `__builtin__` for protocols < 3 (fix_imports).
            ("builtins" | "__builtin__", "bytearray") => Global::ByteArray,
            // Python 2 names Python 3 writes for int and str (_compat_pickle).
            ("__builtin__", "long") => Global::Builtin("int"),
            ("__builtin__", "unicode") => Global::Builtin("str"),
            ("builtins" | "__builtin__", n) => Global::Builtin(match n {
                "list" => "list",
                "dict" => "dict",
                "tuple" => "tuple",
                "set" => "set",
                "frozenset" => "frozenset",
                "int" => "int",
                "float" => "float",
                "str" => "str",
                "bytes" => "bytes",
                "bool" => "bool",
                _ => return None,
            }),
            _ => return None,
        })
    }

    fn qualname(self) -> String {
        match self {
            Global::Reconstruct => "numpy.core.multiarray._reconstruct".into(),
            Global::Scalar => "numpy.core.multiarray.scalar".into(),
            Global::NdArray => "numpy.ndarray".into(),
            Global::Dtype => "numpy.dtype".into(),
            Global::FromBuffer => "numpy.core.numeric._frombuffer".into(),
            Global::CodecsEncode => "_codecs.encode".into(),
            Global::OrderedDict => "collections.OrderedDict".into(),
            Global::DefaultDict => "collections.defaultdict".into(),
            Global::ByteArray => "builtins.bytearray".into(),
            Global::Builtin(n) => format!("builtins.{n}"),
        }
    }
}

/// An arena object.
#[derive(Debug)]
enum Node {
    Str(String),
    /// `bytes` or `bytearray`.
    Bytes(Vec<u8>),
    /// A Python 2 `str` (BINSTRING & co): raw bytes that read as a latin-1 `str`
    /// (as `pickle.load(..., encoding='latin1')`), or as array data.
    Latin1(Vec<u8>),
    List(Vec<Item>),
    Tuple(Vec<Item>),
    Dict(Vec<(Item, Item)>),
    Array(NdArray),
    Global(Global),
    Dtype(Dtype),
    /// `_reconstruct(ndarray, ...)` waiting for its BUILD.
    PendingArray,
    /// Bytes that became array data (moved, not copied).
    Consumed,
    /// Being converted (seeing it again means a cycle).
    Busy,
    /// Converted (the value was moved out, or sits in the clone cache).
    Done,
}

impl Node {
    fn type_name(&self) -> &'static str {
        match self {
            Node::Str(_) => "str",
            Node::Bytes(_) => "bytes",
            Node::Latin1(_) => "str (Python 2)",
            Node::List(_) => "list",
            Node::Tuple(_) => "tuple",
            Node::Dict(_) => "dict",
            Node::Array(_) => "numpy.ndarray",
            Node::Global(_) => "global",
            Node::Dtype(_) => "numpy.dtype",
            Node::PendingArray => "numpy.ndarray (before BUILD)",
            Node::Consumed => {
                "bytes already moved into another array (a buffer larger than 64 bytes that two \
                 arrays share through the pickle memo is not supported)"
            }
            Node::Busy | Node::Done => "object",
        }
    }
}

/// Memory an object of the pickle costs besides its payload, as charged to the byte budget
/// (measured: a 20 MB pickle of 10⁷ empty lists took 1.5 GB, about 150 bytes per object).
const OBJECT_OVERHEAD_BYTES: u64 = 160;

/// Memory a value pushed on the unpickling stack costs (its slot there, in its container and
/// in the converted value), charged to the byte budget: a file of small ints is held to the
/// same bound as one of arrays.
const SLOT_BYTES: u64 = 48;

/// Array buffers up to this many bytes are copied rather than moved (see `take_raw`).
const SMALL_BUFFER: usize = 64;

/// The memo: dense for the sequential keys every real pickler uses, sparse otherwise,
/// so a huge key cannot force a huge allocation.
#[derive(Default)]
struct Memo {
    dense: Vec<Item>,
    sparse: HashMap<u64, Item>,
}

impl Memo {
    fn len(&self) -> usize {
        self.dense.len() + self.sparse.len()
    }

    fn get(&self, key: u64) -> Option<Item> {
        usize::try_from(key)
            .ok()
            .and_then(|k| self.dense.get(k).copied())
            .or_else(|| self.sparse.get(&key).copied())
    }

    /// Stores `item`; false if that would add an entry beyond `max`.
    fn put(&mut self, key: u64, item: Item, max: usize) -> bool {
        let dense_len = self.dense.len() as u64;
        if key < dense_len {
            if let Some(slot) = usize::try_from(key)
                .ok()
                .and_then(|k| self.dense.get_mut(k))
            {
                *slot = item;
            }
            return true;
        }
        let exists = self.sparse.contains_key(&key);
        if !exists && self.len() >= max {
            return false;
        }
        if key == dense_len {
            self.sparse.remove(&key);
            self.dense.push(item);
        } else {
            self.sparse.insert(key, item);
        }
        true
    }
}

type Result<T> = std::result::Result<T, PickleError>;

struct Machine<'l> {
    limits: &'l Limits,
    stack: Vec<Item>,
    marks: Vec<usize>,
    memo: Memo,
    nodes: Vec<Node>,
    /// Offset of the opcode that created each node (for messages after STOP).
    node_off: Vec<u64>,
    /// How many container slots (and the root) refer to each node.
    refs: Vec<u32>,
    /// Converted values of nodes referenced more than once, until their last use.
    cache: HashMap<u32, Value>,
    bytes_used: u64,
    elements_used: u64,
    /// Bytes of input read up to STOP (bounds the copies of shared objects).
    input_read: u64,
    clone_bytes: u64,
    clone_elements: u64,
    /// Current opcode and its offset, for error messages.
    op: u8,
    off: u64,
}

/// Reads one pickle (up to and including STOP) from `input`.
pub(crate) fn unpickle<R: Read>(input: &mut Input<R>, limits: &Limits) -> Result<Value> {
    let mut m = Machine {
        limits,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: Memo::default(),
        nodes: Vec::new(),
        node_off: Vec::new(),
        refs: Vec::new(),
        cache: HashMap::new(),
        bytes_used: 0,
        elements_used: 0,
        input_read: 0,
        clone_bytes: 0,
        clone_elements: 0,
        op: op::STOP,
        off: 0,
    };
    let root = m.run(input)?;
    m.input_read = input.offset();
    // The parse-time state is no longer needed; free it before building the tree.
    m.stack = Vec::new();
    m.memo = Memo::default();
    m.adopt(root);
    m.convert(root, 0)
}

impl Machine<'_> {
    // ---------------------------------------------------------------- errors

    fn malformed(&self, message: impl Into<String>) -> PickleError {
        PickleError::Malformed {
            opcode: name(self.op),
            offset: self.off,
            message: message.into(),
        }
    }

    fn limit(&self, what: &'static str, value: u64, limit: u64) -> PickleError {
        PickleError::LimitExceeded {
            what,
            value,
            limit,
            opcode: name(self.op),
            offset: self.off,
        }
    }

    fn truncated<R: Read>(&self, input: &Input<R>) -> PickleError {
        PickleError::Truncated {
            opcode: name(self.op),
            opcode_offset: self.off,
            offset: input.offset(),
        }
    }

    fn io<R: Read>(&self, e: std::io::Error, input: &Input<R>) -> PickleError {
        PickleError::Io {
            offset: input.offset(),
            source: e,
        }
    }

    fn unsupported(&self, reason: &'static str) -> PickleError {
        PickleError::UnsupportedOpcode {
            code: self.op,
            name: name(self.op),
            offset: self.off,
            reason,
        }
    }

    fn forbidden_call(&self, callable: String, detail: impl Into<String>) -> PickleError {
        PickleError::ForbiddenCall {
            opcode: name(self.op),
            callable,
            detail: detail.into(),
            offset: self.off,
        }
    }

    // ---------------------------------------------------------------- budgets

    fn charge_bytes(&mut self, n: u64) -> Result<()> {
        let total = self.bytes_used.saturating_add(n);
        if total > self.limits.max_total_bytes {
            return Err(self.limit(
                "memory for objects, strings, bytes and array data (for a file: twice its size + 64 MiB)",
                total,
                self.limits.max_total_bytes,
            ));
        }
        self.bytes_used = total;
        Ok(())
    }

    fn charge_elements(&mut self, n: u64) -> Result<()> {
        let total = self.elements_used.saturating_add(n);
        if total > self.limits.max_total_elements {
            return Err(self.limit(
                "total number of objects",
                total,
                self.limits.max_total_elements,
            ));
        }
        self.elements_used = total;
        Ok(())
    }

    fn check_len(&self, what: &'static str, len: usize) -> Result<()> {
        if len > self.limits.max_container_len {
            return Err(self.limit(what, len as u64, self.limits.max_container_len as u64));
        }
        Ok(())
    }

    // ---------------------------------------------------------------- input

    fn fixed<const N: usize, R: Read>(&self, input: &mut Input<R>) -> Result<[u8; N]> {
        match input.array::<N>() {
            Ok(Some(a)) => Ok(a),
            Ok(None) => Err(self.truncated(input)),
            Err(e) => Err(self.io(e, input)),
        }
    }

    fn u8_arg<R: Read>(&self, input: &mut Input<R>) -> Result<u8> {
        Ok(self.fixed::<1, R>(input)?[0])
    }

    fn u32_arg<R: Read>(&self, input: &mut Input<R>) -> Result<u32> {
        Ok(u32::from_le_bytes(self.fixed(input)?))
    }

    fn u64_arg<R: Read>(&self, input: &mut Input<R>) -> Result<u64> {
        Ok(u64::from_le_bytes(self.fixed(input)?))
    }

    fn line<R: Read>(&self, input: &mut Input<R>, max: usize) -> Result<Vec<u8>> {
        match input.line(max) {
            Ok(Ok(l)) => Ok(l),
            Ok(Err(LineError::Eof)) => Err(self.truncated(input)),
            Ok(Err(LineError::TooLong)) => {
                Err(self.limit("length of a text line", max as u64 + 1, max as u64))
            }
            Err(e) => Err(self.io(e, input)),
        }
    }

    fn text_line<R: Read>(&self, input: &mut Input<R>) -> Result<String> {
        let l = self.line(input, MAX_NAME_LINE)?;
        String::from_utf8(l).map_err(|_| self.malformed("text argument is not valid UTF-8"))
    }

    /// Longest length a payload may claim here: what is left of a file of known
    /// length, and what is left of the byte budget.
    fn payload_room<R: Read>(&self, input: &Input<R>, len: u64) -> Result<()> {
        if let Some(total) = self.limits.input_len {
            let remaining = total.saturating_sub(input.offset());
            if len > remaining {
                return Err(self.limit("length field (bytes left in the input)", len, remaining));
            }
        }
        let room = self.limits.max_total_bytes.saturating_sub(self.bytes_used);
        if len > room {
            return Err(self.limit(
                "length field (memory for objects, strings, bytes and array data)",
                self.bytes_used.saturating_add(len),
                self.limits.max_total_bytes,
            ));
        }
        Ok(())
    }

    /// Reads a length-prefixed payload after checking the length against the limits.
    fn payload<R: Read>(&mut self, input: &mut Input<R>, len: u64) -> Result<Vec<u8>> {
        self.payload_room(input, len)?;
        let n = usize::try_from(len)
            .map_err(|_| self.limit("length field (address space)", len, usize::MAX as u64))?;
        self.charge_bytes(len)?;
        if self.limits.input_len.is_some() {
            // The length was checked against what the file holds: allocate it at once.
            let mut v = vec![0u8; n];
            let got = input.read_into(&mut v).map_err(|e| self.io(e, input))?;
            if got < n {
                return Err(self.truncated(input));
            }
            Ok(v)
        } else {
            // Unknown length: grow as data arrives, so a lying length field costs at
            // most twice what the stream really holds.
            let mut v = Vec::new();
            while v.len() < n {
                let done = v.len();
                let next = n.min(done + done.max(READ_STEP));
                v.resize(next, 0);
                let got = input
                    .read_into(&mut v[done..])
                    .map_err(|e| self.io(e, input))?;
                if done + got < next {
                    return Err(self.truncated(input));
                }
            }
            Ok(v)
        }
    }

    /// A str node from UTF-8 payload bytes. Long texts that are pure latin-1 (how
    /// protocol 2 carries array data) are kept as latin-1 bytes: one fast pass, half
    /// the memory, and `_codecs.encode` can then move them instead of copying.
    fn text_node(&mut self, bytes: Vec<u8>) -> Result<Node> {
        if bytes.len() >= LATIN1_MIN {
            if let Some(l) = utf8_to_latin1(&bytes) {
                self.bytes_used = self
                    .bytes_used
                    .saturating_sub((bytes.len() - l.len()) as u64);
                return Ok(Node::Latin1(l));
            }
        }
        self.utf8(bytes).map(Node::Str)
    }

    fn utf8(&self, bytes: Vec<u8>) -> Result<String> {
        String::from_utf8(bytes).map_err(|e| {
            self.malformed(format!(
                "string is not valid UTF-8 (at byte {} of the string)",
                e.utf8_error().valid_up_to()
            ))
        })
    }

    // ---------------------------------------------------------------- stack

    fn floor(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    fn push(&mut self, item: Item) -> Result<()> {
        if self.stack.len() >= self.limits.max_container_len {
            return Err(self.limit(
                "unpickling stack length",
                self.stack.len() as u64 + 1,
                self.limits.max_container_len as u64,
            ));
        }
        // A slot on the stack, in the container it ends up in and in the value it becomes.
        self.charge_bytes(SLOT_BYTES)?;
        self.stack.push(item);
        Ok(())
    }

    fn pop(&mut self) -> Result<Item> {
        if self.stack.len() <= self.floor() {
            return Err(self.malformed("unpickling stack underflow"));
        }
        self.stack
            .pop()
            .ok_or_else(|| self.malformed("unpickling stack underflow"))
    }

    fn top(&self) -> Result<Item> {
        if self.stack.len() <= self.floor() {
            return Err(self.malformed("unpickling stack underflow"));
        }
        self.stack
            .last()
            .copied()
            .ok_or_else(|| self.malformed("unpickling stack underflow"))
    }

    /// Removes everything above the innermost MARK and the mark itself.
    fn pop_mark(&mut self) -> Result<Vec<Item>> {
        let mark = self
            .marks
            .pop()
            .ok_or_else(|| self.malformed("no MARK to pop to"))?;
        if mark > self.stack.len() {
            return Err(self.malformed("MARK above the stack"));
        }
        Ok(self.stack.split_off(mark))
    }

    fn new_node(&mut self, node: Node) -> Result<Item> {
        self.charge_elements(1)?;
        // What an object costs beyond its payload (its node, offset and reference count,
        // its slot in a container and in the memo, the value it becomes, and vector growth),
        // charged to the byte budget so that a file of tiny objects (empty lists) is held to
        // the same bound as one of large arrays.
        self.charge_bytes(OBJECT_OVERHEAD_BYTES)?;
        let id = u32::try_from(self.nodes.len()).map_err(|_| {
            self.limit(
                "number of objects",
                self.nodes.len() as u64,
                u32::MAX as u64,
            )
        })?;
        self.nodes.push(node);
        self.node_off.push(self.off);
        self.refs.push(0);
        Ok(Item::Node(id))
    }

    fn push_node(&mut self, node: Node) -> Result<()> {
        let item = self.new_node(node)?;
        self.push(item)
    }

    /// Records that a container (or the root) refers to `item`.
    fn adopt(&mut self, item: Item) {
        if let Item::Node(id) = item {
            if let Some(r) = self.refs.get_mut(id as usize) {
                *r = r.saturating_add(1);
            }
        }
    }

    fn node(&self, item: Item) -> Option<&Node> {
        match item {
            Item::Node(id) => self.nodes.get(id as usize),
            _ => None,
        }
    }

    fn node_mut(&mut self, item: Item) -> Option<&mut Node> {
        match item {
            Item::Node(id) => self.nodes.get_mut(id as usize),
            _ => None,
        }
    }

    fn describe(&self, item: Item) -> String {
        match item {
            Item::None => "None".into(),
            Item::Bool(_) => "a bool".into(),
            Item::Int(_) => "an int".into(),
            Item::Float(_) => "a float".into(),
            Item::Node(_) => match self.node(item) {
                Some(Node::Global(g)) => g.qualname(),
                Some(n) => format!("a {}", n.type_name()),
                None => "an object".into(),
            },
        }
    }

    // ---------------------------------------------------------------- item views

    fn tuple_items(&self, item: Item, what: &str) -> Result<Vec<Item>> {
        match self.node(item) {
            Some(Node::Tuple(v)) => Ok(v.clone()),
            _ => Err(self.malformed(format!(
                "{what} is {}, expected a tuple",
                self.describe(item)
            ))),
        }
    }

    /// A `str` argument (Python 3 str, or Python 2 str read as latin-1).
    fn str_of(&self, item: Item) -> Option<String> {
        match self.node(item)? {
            Node::Str(s) => Some(s.clone()),
            Node::Latin1(b) => Some(b.iter().map(|&c| char::from(c)).collect()),
            Node::Bytes(b) => std::str::from_utf8(b).ok().map(str::to_owned),
            _ => None,
        }
    }

    /// A truth value as numpy's `__setstate__` takes it (bool or int).
    fn flag(&self, item: Item, what: &str) -> Result<bool> {
        match item {
            Item::Bool(b) => Ok(b),
            Item::Int(i) => Ok(i != 0),
            _ => Err(self.malformed(format!(
                "{what} is {}, expected a bool",
                self.describe(item)
            ))),
        }
    }

    fn global_of(&self, item: Item) -> Option<Global> {
        match self.node(item) {
            Some(Node::Global(g)) => Some(*g),
            _ => None,
        }
    }

    fn shape_of(&self, item: Item) -> Result<Vec<usize>> {
        let dims = match item {
            Item::Int(_) => vec![item],
            _ => match self.node(item) {
                Some(Node::Tuple(v)) | Some(Node::List(v)) => v.clone(),
                _ => {
                    return Err(self.malformed(format!(
                        "array shape is {}, expected a tuple of ints",
                        self.describe(item)
                    )))
                }
            },
        };
        if dims.len() > 64 {
            return Err(self.malformed(format!(
                "array has {} dimensions (numpy allows 64)",
                dims.len()
            )));
        }
        dims.into_iter()
            .map(|d| match d {
                Item::Int(i) => usize::try_from(i).map_err(|_| {
                    self.malformed(format!("array shape has a negative dimension {i}"))
                }),
                _ => Err(self.malformed(format!(
                    "array shape has {} as a dimension, expected an int",
                    self.describe(d)
                ))),
            })
            .collect()
    }

    fn dtype_of(&self, item: Item) -> Result<Dtype> {
        match self.node(item) {
            Some(Node::Dtype(d)) => Ok(*d),
            _ => Err(self.malformed(format!(
                "array dtype is {}, expected a numpy.dtype",
                self.describe(item)
            ))),
        }
    }

    /// True when `item`, taken from an argument or state tuple, is also referred to by
    /// another container (so it must be copied, not moved out). The tuple it comes from
    /// is one reference.
    fn is_shared(&self, item: Item) -> bool {
        matches!(item, Item::Node(id) if self.refs.get(id as usize).copied().unwrap_or(0) > 1)
    }

    fn latin1_encode(&self, s: &str) -> Result<Vec<u8>> {
        latin1_from_utf8(s).ok_or_else(|| {
            self.malformed("str has characters beyond latin-1 where bytes are expected")
        })
    }

    /// Marks a string or bytes node as used up (unless a container refers to it) and
    /// gives back to the byte budget what its payload still held: that memory is freed.
    fn consume(&mut self, item: Item) {
        if self.is_shared(item) {
            return;
        }
        let freed = match self.node_mut(item) {
            Some(n) => match std::mem::replace(n, Node::Consumed) {
                Node::Str(s) => s.len(),
                Node::Bytes(b) | Node::Latin1(b) => b.len(),
                other => {
                    *n = other;
                    0
                }
            },
            None => 0,
        };
        self.bytes_used = self.bytes_used.saturating_sub(freed as u64);
    }

    /// Takes the raw bytes of an array out of their node: moved, not copied, unless a
    /// container also refers to them. New allocations are charged, freed ones refunded,
    /// so the byte budget tracks what is really held.
    fn take_raw(&mut self, item: Item) -> Result<Vec<u8>> {
        // Buffers of at most SMALL_BUFFER bytes are copied and stay readable: CPython keeps
        // one bytes object for b'' and for each single byte, so its pickler memoizes it once
        // and refers back to it for every array with that data (two one-step trajectories'
        // `terminals`, every empty array). Copying those costs nothing worth moving.
        let small = matches!(
            self.node(item),
            Some(Node::Bytes(b)) | Some(Node::Latin1(b)) if b.len() <= SMALL_BUFFER
        );
        let shared = small || self.is_shared(item);
        let raw = match self.node(item) {
            Some(Node::Bytes(b)) | Some(Node::Latin1(b)) if shared => {
                let copy = b.clone();
                self.charge_bytes(copy.len() as u64)?;
                return Ok(copy);
            }
            Some(Node::Bytes(_)) | Some(Node::Latin1(_)) => match self.node_mut(item) {
                Some(Node::Bytes(b)) | Some(Node::Latin1(b)) => std::mem::take(b),
                _ => Vec::new(),
            },
            // A latin-1 str standing for bytes (hand-made protocol-2 pickles).
            Some(Node::Str(s)) => {
                let raw = self.latin1_encode(s)?;
                // Refund the str before charging its replacement (see CodecsEncode).
                self.consume(item);
                self.charge_bytes(raw.len() as u64)?;
                return Ok(raw);
            }
            Some(Node::List(_)) => {
                return Err(self.malformed("array data is a list: object arrays are not supported"))
            }
            _ => {
                return Err(self.malformed(format!(
                    "array data is {}, expected bytes",
                    self.describe(item)
                )))
            }
        };
        self.consume(item);
        Ok(raw)
    }

    // ---------------------------------------------------------------- containers

    fn append(&mut self, target: Item, items: Vec<Item>) -> Result<()> {
        let max = self.limits.max_container_len;
        let len = match self.node(target) {
            Some(Node::List(v)) => v.len(),
            _ => {
                return Err(self.malformed(format!(
                    "cannot append to {}, only to a list",
                    self.describe(target)
                )))
            }
        };
        let new_len = len.saturating_add(items.len());
        if new_len > max {
            return Err(self.limit("list length", new_len as u64, max as u64));
        }
        for &it in &items {
            self.adopt(it);
        }
        if let Some(Node::List(v)) = self.node_mut(target) {
            v.extend(items);
        }
        Ok(())
    }

    fn set_items(&mut self, target: Item, items: Vec<Item>) -> Result<()> {
        if items.len() & 1 == 1 {
            return Err(self.malformed("odd number of items for key/value pairs"));
        }
        let max = self.limits.max_container_len;
        let len = match self.node(target) {
            Some(Node::Dict(v)) => v.len(),
            _ => {
                return Err(self.malformed(format!(
                    "cannot set items on {}, only on a dict",
                    self.describe(target)
                )))
            }
        };
        let new_len = len.saturating_add(items.len() / 2);
        if new_len > max {
            return Err(self.limit("dict length", new_len as u64, max as u64));
        }
        for &it in &items {
            self.adopt(it);
        }
        if let Some(Node::Dict(v)) = self.node_mut(target) {
            v.extend(items.chunks_exact(2).map(|kv| (kv[0], kv[1])));
        }
        Ok(())
    }

    fn new_tuple(&mut self, items: Vec<Item>) -> Result<()> {
        self.check_len("tuple length", items.len())?;
        for &it in &items {
            self.adopt(it);
        }
        self.push_node(Node::Tuple(items))
    }

    fn pop_n(&mut self, n: usize) -> Result<Vec<Item>> {
        if self.stack.len() < self.floor() + n {
            return Err(self.malformed("unpickling stack underflow"));
        }
        Ok(self.stack.split_off(self.stack.len() - n))
    }

    // ---------------------------------------------------------------- globals & calls

    fn global(&mut self, module: String, name: String) -> Result<()> {
        match Global::resolve(&module, &name) {
            Some(g) => self.push_node(Node::Global(g)),
            None => Err(PickleError::ForbiddenGlobal {
                module,
                name,
                opcode: op::name(self.op),
                offset: self.off,
            }),
        }
    }

    /// REDUCE: `callable(*args)` for the whitelisted constructors only.
    fn reduce(&mut self, func: Item, args: Item) -> Result<Item> {
        let g = match self.global_of(func) {
            Some(g) => g,
            None => {
                return Err(
                    self.forbidden_call(self.describe(func), "which is not a whitelisted global")
                )
            }
        };
        let args = self.tuple_items(args, "the argument of REDUCE")?;
        match g {
            Global::Reconstruct => match args.as_slice() {
                [cls, _shape, _typecode] if self.global_of(*cls) == Some(Global::NdArray) => {
                    self.new_node(Node::PendingArray)
                }
                _ => Err(self.forbidden_call(
                    g.qualname(),
                    "to something other than (numpy.ndarray, shape, typecode)",
                )),
            },
            Global::Dtype => {
                let spec = match args.as_slice() {
                    [s, ..] if args.len() <= 3 => self.str_of(*s),
                    _ => None,
                };
                let spec = spec.ok_or_else(|| {
                    self.malformed("numpy.dtype arguments are not (type string, align, copy)")
                })?;
                let d = numpy::parse_dtype(&spec).map_err(|m| self.malformed(m))?;
                self.new_node(Node::Dtype(d))
            }
            Global::FromBuffer => {
                let [buf, dtype, shape, order] = args.as_slice() else {
                    return Err(self.malformed("_frombuffer arguments are not (buffer, dtype, shape, order)"));
                };
                let dtype = self.dtype_of(*dtype)?;
                let shape = self.shape_of(*shape)?;
                let fortran = match self.str_of(*order).as_deref() {
                    Some("C") | Some("A") | Some("K") => false,
                    Some("F") => true,
                    _ => return Err(self.malformed("_frombuffer order is not 'C' or 'F'")),
                };
                let raw = self.take_raw(*buf)?;
                let a = numpy::build_array(dtype, shape, raw, fortran).map_err(|m| self.malformed(m))?;
                self.new_node(Node::Array(a))
            }
            Global::Scalar => {
                let [dtype, data] = args.as_slice() else {
                    return Err(self.malformed("numpy scalar arguments are not (dtype, bytes)"));
                };
                let dtype = self.dtype_of(*dtype)?;
                let raw = self.take_raw(*data)?;
                let a = numpy::build_array(dtype, Vec::new(), raw, false).map_err(|m| self.malformed(m))?;
                use super::value::ArrayData as D;
                Ok(match a.data {
                    D::F64(v) => v.first().map_or(Item::None, |&x| Item::Float(x)),
                    D::F32(v) => v.first().map_or(Item::None, |&x| Item::Float(f64::from(x))),
                    D::Bool(v) => v.first().map_or(Item::None, |&x| Item::Bool(x)),
                    D::I64(v) => v.first().map_or(Item::None, |&x| Item::Int(x)),
                    D::I32(v) => v.first().map_or(Item::None, |&x| Item::Int(i64::from(x))),
                    D::U8(v) => v.first().map_or(Item::None, |&x| Item::Int(i64::from(x))),
                })
            }
            Global::CodecsEncode => {
                let (text, enc) = match args.as_slice() {
                    [t] => (*t, Some("utf-8".to_string())),
                    [t, e] => (*t, self.str_of(*e)),
                    _ => return Err(self.malformed("_codecs.encode arguments are not (str, encoding)")),
                };
                let enc = enc
                    .ok_or_else(|| self.malformed("_codecs.encode encoding is not a str"))?
                    .to_ascii_lowercase();
                let latin1 = matches!(enc.as_str(), "latin1" | "latin-1" | "iso-8859-1" | "iso8859-1");
                if !latin1 && !matches!(enc.as_str(), "utf-8" | "utf8") {
                    return Err(self.forbidden_call(
                        g.qualname(),
                        format!("with encoding {enc:?} (only latin-1 and utf-8)"),
                    ));
                }
                let shared = self.is_shared(text);
                // `fresh`: a new allocation to charge (a moved buffer was charged already).
                let (bytes, fresh) = match self.node(text) {
                    Some(Node::Latin1(_)) if latin1 && !shared => match self.node_mut(text) {
                        Some(Node::Latin1(b)) => (std::mem::take(b), false),
                        _ => (Vec::new(), false),
                    },
                    Some(Node::Latin1(b)) if latin1 => (b.clone(), true),
                    Some(Node::Latin1(b)) => (b.iter().map(|&c| char::from(c)).collect::<String>().into_bytes(), true),
                    Some(Node::Str(s)) if latin1 => (self.latin1_encode(s)?, true),
                    Some(Node::Str(s)) => (s.as_bytes().to_vec(), true),
                    _ => return Err(self.malformed("_codecs.encode argument is not a str")),
                };
                // Protocol-2 array data arrives as such a str: free it now, or the data
                // would be held twice until the end. Refund first, then charge a copy,
                // so one huge array is never counted twice.
                self.consume(text);
                if fresh {
                    self.charge_bytes(bytes.len() as u64)?;
                }
                self.new_node(Node::Bytes(bytes))
            }
            Global::ByteArray => {
                let bytes = match args.as_slice() {
                    [] => Vec::new(),
                    [b] => match self.node(*b) {
                        Some(Node::Bytes(v)) | Some(Node::Latin1(v)) => v.clone(),
                        _ => return Err(self.forbidden_call(g.qualname(), format!("to {}", self.describe(*b)))),
                    },
                    [t, _enc] => match self.node(*t) {
                        Some(Node::Str(s)) => self.latin1_encode(s)?,
                        _ => return Err(self.forbidden_call(g.qualname(), "to a non-str with an encoding")),
                    },
                    _ => return Err(self.forbidden_call(g.qualname(), "with more than two arguments")),
                };
                self.charge_bytes(bytes.len() as u64)?;
                self.new_node(Node::Bytes(bytes))
            }
            Global::OrderedDict => match args.as_slice() {
                [] => self.new_node(Node::Dict(Vec::new())),
                [items] => {
                    // OrderedDict([(k, v), ...]).
                    let pairs = match self.node(*items) {
                        Some(Node::List(v)) | Some(Node::Tuple(v)) => v.clone(),
                        _ => return Err(self.forbidden_call(g.qualname(), format!("to {}", self.describe(*items)))),
                    };
                    let mut flat = Vec::with_capacity(pairs.len() * 2);
                    for p in pairs {
                        match self.node(p) {
                            Some(Node::Tuple(kv)) | Some(Node::List(kv)) if kv.len() == 2 => {
                                flat.extend_from_slice(kv)
                            }
                            _ => return Err(self.malformed("OrderedDict item is not a (key, value) pair")),
                        }
                    }
                    let d = self.new_node(Node::Dict(Vec::new()))?;
                    self.set_items(d, flat)?;
                    Ok(d)
                }
                _ => Err(self.forbidden_call(g.qualname(), "with more than one argument")),
            },
            Global::DefaultDict => match args.as_slice() {
                [] => self.new_node(Node::Dict(Vec::new())),
                [f, ..] if args.len() <= 2 => {
                    let ok_factory = *f == Item::None
                        || matches!(self.global_of(*f), Some(Global::Builtin(_)) | Some(Global::OrderedDict) | Some(Global::DefaultDict));
                    if !ok_factory {
                        return Err(self.forbidden_call(
                            g.qualname(),
                            format!("with factory {} (only builtin types or None)", self.describe(*f)),
                        ));
                    }
                    let d = self.new_node(Node::Dict(Vec::new()))?;
                    if let [_, init] = args.as_slice() {
                        // defaultdict(factory, {initial items})
                        let items: Vec<Item> = match self.node(*init) {
                            Some(Node::Dict(kv)) => kv.iter().flat_map(|&(k, v)| [k, v]).collect(),
                            _ => return Err(self.malformed("defaultdict initial value is not a dict")),
                        };
                        self.set_items(d, items)?;
                    }
                    Ok(d)
                }
                _ => Err(self.forbidden_call(g.qualname(), "with more than two arguments")),
            },
            // `bytes()` is how protocols < 3 write b''; the other empty constructors are
            // as harmless, so they are accepted too.
            Global::Builtin(t) if args.is_empty() => match t {
                "bytes" => self.new_node(Node::Bytes(Vec::new())),
                "str" => self.new_node(Node::Str(String::new())),
                "list" => self.new_node(Node::List(Vec::new())),
                "dict" => self.new_node(Node::Dict(Vec::new())),
                "tuple" => self.new_node(Node::Tuple(Vec::new())),
                "int" => Ok(Item::Int(0)),
                "float" => Ok(Item::Float(0.0)),
                "bool" => Ok(Item::Bool(false)),
                _ => Err(self.forbidden_call(g.qualname(), "(sets have no representation in Value)")),
            },
            Global::NdArray | Global::Builtin(_) => Err(self.forbidden_call(
                g.qualname(),
                "(it may only appear as an argument of numpy._reconstruct or as a defaultdict factory)",
            )),
        }
    }

    /// NEWOBJ / NEWOBJ_EX: `cls.__new__(cls, *args)`, only for the dict-like classes.
    fn new_obj(&mut self, cls: Item) -> Result<Item> {
        match self.global_of(cls) {
            Some(Global::OrderedDict) | Some(Global::DefaultDict) => self.new_node(Node::Dict(Vec::new())),
            _ => Err(self.forbidden_call(
                self.describe(cls),
                "(only collections.OrderedDict and collections.defaultdict can be created with NEWOBJ)",
            )),
        }
    }

    /// BUILD: `__setstate__` of numpy arrays and dtypes; a no-op state for dicts.
    fn build(&mut self, target: Item, state: Item) -> Result<()> {
        match self.node(target) {
            Some(Node::PendingArray) => {
                let items = self.tuple_items(state, "numpy array state")?;
                let (shape, dtype, fortran, raw) = match items.as_slice() {
                    [_, s, d, f, r] | [s, d, f, r] => (*s, *d, *f, *r),
                    _ => {
                        return Err(self.malformed(format!(
                            "numpy array state has {} items, expected (version, shape, dtype, is_fortran, rawdata)",
                            items.len()
                        )))
                    }
                };
                let shape = self.shape_of(shape)?;
                let dtype = self.dtype_of(dtype)?;
                let fortran = self.flag(fortran, "numpy array is_fortran")?;
                let raw = self.take_raw(raw)?;
                let a = numpy::build_array(dtype, shape, raw, fortran)
                    .map_err(|m| self.malformed(m))?;
                if let Some(n) = self.node_mut(target) {
                    *n = Node::Array(a);
                }
                Ok(())
            }
            Some(Node::Dtype(d)) => {
                let mut d = *d;
                let items = self.tuple_items(state, "numpy dtype state")?;
                // (version, byteorder, subarray, names, fields, elsize, alignment, flags[, metadata])
                let (order, rest) = match items.as_slice() {
                    [_, o, sub, names, fields, _, _, _]
                    | [_, o, sub, names, fields, _, _, _, _] => (*o, [*sub, *names, *fields]),
                    _ => {
                        return Err(self.malformed(format!(
                            "numpy dtype state has {} items, expected 8 or 9",
                            items.len()
                        )))
                    }
                };
                if rest.iter().any(|&x| x != Item::None) {
                    return Err(
                        self.malformed("structured or sub-array numpy dtypes are not supported")
                    );
                }
                let o = self
                    .str_of(order)
                    .as_deref()
                    .and_then(Order::from_char)
                    .ok_or_else(|| {
                        self.malformed("numpy dtype byte order is not one of '<', '>', '|', '='")
                    })?;
                d.order = if d.kind.itemsize() == 1 {
                    Order::NotApplicable
                } else {
                    o
                };
                if let Some(n) = self.node_mut(target) {
                    *n = Node::Dtype(d);
                }
                Ok(())
            }
            Some(Node::Dict(_)) => {
                let empty = state == Item::None
                    || matches!(self.node(state), Some(Node::Dict(v)) if v.is_empty());
                if empty {
                    Ok(())
                } else {
                    Err(self.malformed("BUILD with attributes on a dict is not supported"))
                }
            }
            _ => Err(self.malformed(format!(
                "BUILD on {}: only numpy arrays and dtypes have state",
                self.describe(target)
            ))),
        }
    }

    // ---------------------------------------------------------------- main loop

    fn run<R: Read>(&mut self, input: &mut Input<R>) -> Result<Item> {
        loop {
            self.off = input.offset();
            let code = match input.byte() {
                Ok(Some(b)) => b,
                Ok(None) => {
                    return Err(PickleError::Truncated {
                        opcode: "the pickle (no STOP opcode)",
                        opcode_offset: self.off,
                        offset: self.off,
                    })
                }
                Err(e) => return Err(self.io(e, input)),
            };
            self.op = code;
            match code {
                op::STOP => return self.pop(),
                op::PROTO => {
                    let v = self.u8_arg(input)?;
                    if v > 5 {
                        return Err(self.malformed(format!("pickle protocol {v} is newer than 5")));
                    }
                }
                op::FRAME => {
                    // Frames only group opcodes for buffering; our input is buffered
                    // anyway, so the length is just checked.
                    let len = self.u64_arg(input)?;
                    if let Some(total) = self.limits.input_len {
                        let remaining = total.saturating_sub(input.offset());
                        if len > remaining {
                            return Err(self.limit(
                                "frame length (bytes left in the input)",
                                len,
                                remaining,
                            ));
                        }
                    }
                }
                op::MARK => {
                    if self.marks.len() >= self.limits.max_depth {
                        return Err(self.limit(
                            "MARK nesting depth",
                            self.marks.len() as u64 + 1,
                            self.limits.max_depth as u64,
                        ));
                    }
                    self.marks.push(self.stack.len());
                }
                op::POP => {
                    // As CPython: with nothing above the mark, POP discards the mark.
                    if self.stack.len() > self.floor() {
                        self.stack.pop();
                    } else {
                        self.pop_mark()?;
                    }
                }
                op::POP_MARK => {
                    self.pop_mark()?;
                }
                op::DUP => {
                    let t = self.top()?;
                    self.push(t)?;
                }
                // ------------------------------------------------ scalars
                op::NONE => self.push(Item::None)?,
                op::NEWTRUE => self.push(Item::Bool(true))?,
                op::NEWFALSE => self.push(Item::Bool(false))?,
                op::BININT => {
                    let v = i32::from_le_bytes(self.fixed(input)?);
                    self.push(Item::Int(i64::from(v)))?;
                }
                op::BININT1 => {
                    let v = self.u8_arg(input)?;
                    self.push(Item::Int(i64::from(v)))?;
                }
                op::BININT2 => {
                    let v = u16::from_le_bytes(self.fixed(input)?);
                    self.push(Item::Int(i64::from(v)))?;
                }
                op::LONG1 => {
                    let n = u64::from(self.u8_arg(input)?);
                    let v = self.long_bytes(input, n)?;
                    self.push(v)?;
                }
                op::LONG4 => {
                    let n = i32::from_le_bytes(self.fixed(input)?);
                    let n = u64::try_from(n)
                        .map_err(|_| self.malformed("LONG4 has a negative byte count"))?;
                    let v = self.long_bytes(input, n)?;
                    self.push(v)?;
                }
                op::BINFLOAT => {
                    let v = f64::from_be_bytes(self.fixed(input)?);
                    self.push(Item::Float(v))?;
                }
                op::INT => {
                    let l = self.text_line(input)?;
                    let item = match l.as_str() {
                        "00" => Item::Bool(false),
                        "01" => Item::Bool(true),
                        s => Item::Int(s.trim().parse::<i64>().map_err(|_| {
                            self.malformed(format!(
                                "INT argument {s:?} is not an integer that fits 64 bits"
                            ))
                        })?),
                    };
                    self.push(item)?;
                }
                op::LONG => {
                    let l = self.text_line(input)?;
                    let s = l.trim().trim_end_matches('L');
                    let v = s.parse::<i64>().map_err(|_| {
                        self.malformed(format!(
                            "LONG argument {l:?} is not an integer that fits 64 bits"
                        ))
                    })?;
                    self.push(Item::Int(v))?;
                }
                op::FLOAT => {
                    let l = self.text_line(input)?;
                    let v = l.trim().parse::<f64>().map_err(|_| {
                        self.malformed(format!("FLOAT argument {l:?} is not a number"))
                    })?;
                    self.push(Item::Float(v))?;
                }
                // ------------------------------------------------ strings & bytes
                op::BINUNICODE => {
                    let n = u64::from(self.u32_arg(input)?);
                    let b = self.payload(input, n)?;
                    let node = self.text_node(b)?;
                    self.push_node(node)?;
                }
                op::SHORT_BINUNICODE => {
                    let n = u64::from(self.u8_arg(input)?);
                    let b = self.payload(input, n)?;
                    let s = self.utf8(b)?;
                    self.push_node(Node::Str(s))?;
                }
                op::BINUNICODE8 => {
                    let n = self.u64_arg(input)?;
                    let b = self.payload(input, n)?;
                    let node = self.text_node(b)?;
                    self.push_node(node)?;
                }
                op::BINBYTES => {
                    let n = u64::from(self.u32_arg(input)?);
                    let b = self.payload(input, n)?;
                    self.push_node(Node::Bytes(b))?;
                }
                op::SHORT_BINBYTES => {
                    let n = u64::from(self.u8_arg(input)?);
                    let b = self.payload(input, n)?;
                    self.push_node(Node::Bytes(b))?;
                }
                op::BINBYTES8 | op::BYTEARRAY8 => {
                    let n = self.u64_arg(input)?;
                    let b = self.payload(input, n)?;
                    self.push_node(Node::Bytes(b))?;
                }
                op::BINSTRING => {
                    let n = i32::from_le_bytes(self.fixed(input)?);
                    let n = u64::try_from(n)
                        .map_err(|_| self.malformed("BINSTRING has a negative length"))?;
                    let b = self.payload(input, n)?;
                    self.push_node(Node::Latin1(b))?;
                }
                op::SHORT_BINSTRING => {
                    let n = u64::from(self.u8_arg(input)?);
                    let b = self.payload(input, n)?;
                    self.push_node(Node::Latin1(b))?;
                }
                op::STRING => {
                    let max = self.text_payload_max(input);
                    let l = self.line(input, max)?;
                    let b = decode_string_literal(&l).map_err(|m| self.malformed(m))?;
                    self.charge_bytes(b.len() as u64)?;
                    self.push_node(Node::Latin1(b))?;
                }
                op::UNICODE => {
                    let max = self.text_payload_max(input);
                    let l = self.line(input, max)?;
                    let s = decode_raw_unicode_escape(&l).map_err(|m| self.malformed(m))?;
                    self.charge_bytes(s.len() as u64)?;
                    self.push_node(Node::Str(s))?;
                }
                op::READONLY_BUFFER => {
                    // In-band buffers are plain bytes here; read-only changes nothing.
                    self.top()?;
                }
                op::NEXT_BUFFER => {
                    return Err(self.unsupported(
                        "out-of-band buffers (pickle.load(buffers=...)) are not available",
                    ))
                }
                // ------------------------------------------------ containers
                op::EMPTY_LIST => self.push_node(Node::List(Vec::new()))?,
                op::EMPTY_DICT => self.push_node(Node::Dict(Vec::new()))?,
                op::EMPTY_TUPLE => self.push_node(Node::Tuple(Vec::new()))?,
                op::LIST => {
                    let items = self.pop_mark()?;
                    let l = self.new_node(Node::List(Vec::new()))?;
                    self.append(l, items)?;
                    self.push(l)?;
                }
                op::DICT => {
                    let items = self.pop_mark()?;
                    let d = self.new_node(Node::Dict(Vec::new()))?;
                    self.set_items(d, items)?;
                    self.push(d)?;
                }
                op::TUPLE => {
                    let items = self.pop_mark()?;
                    self.new_tuple(items)?;
                }
                op::TUPLE1 | op::TUPLE2 | op::TUPLE3 => {
                    let n = usize::from(code - op::TUPLE1 + 1);
                    let items = self.pop_n(n)?;
                    self.new_tuple(items)?;
                }
                op::APPEND => {
                    let v = self.pop()?;
                    let l = self.top()?;
                    self.append(l, vec![v])?;
                }
                op::APPENDS => {
                    let items = self.pop_mark()?;
                    let l = self.top()?;
                    self.append(l, items)?;
                }
                op::SETITEM => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let d = self.top()?;
                    self.set_items(d, vec![k, v])?;
                }
                op::SETITEMS => {
                    let items = self.pop_mark()?;
                    let d = self.top()?;
                    self.set_items(d, items)?;
                }
                op::EMPTY_SET | op::ADDITEMS | op::FROZENSET => {
                    return Err(self.unsupported("sets have no representation in Value"))
                }
                // ------------------------------------------------ memo
                op::BINGET => {
                    let k = u64::from(self.u8_arg(input)?);
                    self.memo_get(k)?;
                }
                op::LONG_BINGET => {
                    let k = u64::from(self.u32_arg(input)?);
                    self.memo_get(k)?;
                }
                op::GET => {
                    let l = self.text_line(input)?;
                    let k = l
                        .trim()
                        .parse::<u64>()
                        .map_err(|_| self.malformed(format!("GET key {l:?} is not a number")))?;
                    self.memo_get(k)?;
                }
                op::BINPUT => {
                    let k = u64::from(self.u8_arg(input)?);
                    self.memo_put(k)?;
                }
                op::LONG_BINPUT => {
                    let k = u64::from(self.u32_arg(input)?);
                    self.memo_put(k)?;
                }
                op::PUT => {
                    let l = self.text_line(input)?;
                    let k = l
                        .trim()
                        .parse::<u64>()
                        .map_err(|_| self.malformed(format!("PUT key {l:?} is not a number")))?;
                    self.memo_put(k)?;
                }
                op::MEMOIZE => {
                    let k = self.memo.len() as u64;
                    self.memo_put(k)?;
                }
                // ------------------------------------------------ globals & objects
                op::GLOBAL => {
                    let module = self.text_line(input)?;
                    let name = self.text_line(input)?;
                    self.global(module, name)?;
                }
                op::STACK_GLOBAL => {
                    let name_it = self.pop()?;
                    let module_it = self.pop()?;
                    let (Some(Node::Str(module)), Some(Node::Str(name))) =
                        (self.node(module_it), self.node(name_it))
                    else {
                        return Err(self.malformed("STACK_GLOBAL operands are not two str"));
                    };
                    let (module, name) = (module.clone(), name.clone());
                    self.global(module, name)?;
                }
                op::REDUCE => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    let r = self.reduce(func, args)?;
                    self.push(r)?;
                }
                op::BUILD => {
                    let state = self.pop()?;
                    let target = self.top()?;
                    self.build(target, state)?;
                }
                op::NEWOBJ => {
                    let _args = self.pop()?;
                    let cls = self.pop()?;
                    let r = self.new_obj(cls)?;
                    self.push(r)?;
                }
                op::NEWOBJ_EX => {
                    let _kwargs = self.pop()?;
                    let _args = self.pop()?;
                    let cls = self.pop()?;
                    let r = self.new_obj(cls)?;
                    self.push(r)?;
                }
                op::INST => {
                    let module = self.text_line(input)?;
                    let name = self.text_line(input)?;
                    if Global::resolve(&module, &name).is_none() {
                        return Err(PickleError::ForbiddenGlobal {
                            module,
                            name,
                            opcode: "INST",
                            offset: self.off,
                        });
                    }
                    return Err(
                        self.unsupported("protocol-0 object instantiation is not supported")
                    );
                }
                op::OBJ => {
                    return Err(self.unsupported("protocol-1 object instantiation is not supported"))
                }
                op::PERSID | op::BINPERSID => {
                    return Err(
                        self.unsupported("persistent IDs refer to objects outside the pickle")
                    )
                }
                op::EXT1 | op::EXT2 | op::EXT4 => {
                    return Err(self
                        .unsupported("extension codes (copyreg registry) name arbitrary globals"))
                }
                _ => return Err(self.unsupported("not a pickle opcode")),
            }
        }
    }

    /// Longest protocol-0 text payload (STRING/UNICODE) we may read at this point.
    fn text_payload_max<R: Read>(&self, input: &Input<R>) -> usize {
        let mut max = self.limits.max_total_bytes.saturating_sub(self.bytes_used);
        if let Some(total) = self.limits.input_len {
            max = max.min(total.saturating_sub(input.offset()));
        }
        usize::try_from(max).unwrap_or(usize::MAX)
    }

    fn long_bytes<R: Read>(&mut self, input: &mut Input<R>, n: u64) -> Result<Item> {
        if n > MAX_LONG_BYTES {
            return Err(self.limit("integer length in bytes", n, MAX_LONG_BYTES));
        }
        let b = self.payload(input, n)?;
        decode_long(&b)
            .map(Item::Int)
            .ok_or_else(|| self.malformed("integer does not fit in 64 bits"))
    }

    fn memo_get(&mut self, key: u64) -> Result<()> {
        let it = self
            .memo
            .get(key)
            .ok_or_else(|| self.malformed(format!("memo key {key} was never stored")))?;
        self.push(it)
    }

    fn memo_put(&mut self, key: u64) -> Result<()> {
        let it = self.top()?;
        if !self.memo.put(key, it, self.limits.max_memo) {
            return Err(self.limit(
                "memo entries",
                self.memo.len() as u64 + 1,
                self.limits.max_memo as u64,
            ));
        }
        Ok(())
    }

    // ---------------------------------------------------------------- result

    fn convert(&mut self, item: Item, depth: usize) -> Result<Value> {
        Ok(match item {
            Item::None => Value::None,
            Item::Bool(b) => Value::Bool(b),
            Item::Int(i) => Value::Int(i),
            Item::Float(f) => Value::Float(f),
            Item::Node(id) => return self.convert_node(id, depth),
        })
    }

    fn result_error(&self, id: u32, message: impl Into<String>) -> PickleError {
        PickleError::Malformed {
            opcode: "the object created here",
            offset: self.node_off.get(id as usize).copied().unwrap_or(0),
            message: message.into(),
        }
    }

    fn convert_node(&mut self, id: u32, depth: usize) -> Result<Value> {
        let idx = id as usize;
        let off = self.node_off.get(idx).copied().unwrap_or(0);
        if depth >= self.limits.max_depth {
            return Err(PickleError::LimitExceeded {
                what: "nesting depth of containers",
                value: depth as u64 + 1,
                limit: self.limits.max_depth as u64,
                opcode: "the container created here",
                offset: off,
            });
        }
        let remaining = match self.refs.get_mut(idx) {
            Some(r) => {
                *r = r.saturating_sub(1);
                *r
            }
            None => return Err(self.result_error(id, "dangling object reference")),
        };
        let node = match self.nodes.get_mut(idx) {
            Some(n) => std::mem::replace(n, Node::Busy),
            None => return Err(self.result_error(id, "dangling object reference")),
        };
        match node {
            Node::Busy => {
                return Err(
                    self.result_error(id, "recursive structure: a container contains itself")
                )
            }
            Node::Done => {
                if let Some(n) = self.nodes.get_mut(idx) {
                    *n = Node::Done;
                }
                if remaining == 0 {
                    // Last reference: move the cached copy out.
                    return self.cache.remove(&id).ok_or_else(|| {
                        self.result_error(id, "object referenced more often than counted")
                    });
                }
                let size = self.cache.get(&id).map(value_size);
                let Some(size) = size else {
                    return Err(self.result_error(id, "object referenced more often than counted"));
                };
                // Charge before copying, so an over-limit copy is never made.
                self.charge_clone(size, off)?;
                return self.cache.get(&id).cloned().ok_or_else(|| {
                    self.result_error(id, "object referenced more often than counted")
                });
            }
            _ => {}
        }
        let v = match node {
            Node::Str(s) => Value::Str(s),
            Node::Bytes(b) => Value::Bytes(b),
            Node::Latin1(b) => {
                // Bytes ≥ 0x80 take two bytes in UTF-8.
                let extra = b.iter().filter(|&&c| c >= 0x80).count() as u64;
                self.charge_bytes(extra).map_err(|e| relocate(e, off))?;
                Value::Str(b.iter().map(|&c| char::from(c)).collect())
            }
            Node::List(items) => Value::List(self.convert_all(items, depth)?),
            Node::Tuple(items) => Value::Tuple(self.convert_all(items, depth)?),
            Node::Dict(pairs) => {
                let mut out = Vec::with_capacity(pairs.len());
                for (k, v) in pairs {
                    let k = self.convert(k, depth + 1)?;
                    let v = self.convert(v, depth + 1)?;
                    out.push((k, v));
                }
                Value::Dict(dedupe_keys(out).map_err(|m| self.result_error(id, m))?)
            }
            Node::Array(a) => Value::Array(a),
            other => {
                return Err(self.result_error(
                    id,
                    format!("{} cannot be represented as data", other.type_name()),
                ))
            }
        };
        if let Some(n) = self.nodes.get_mut(idx) {
            *n = Node::Done;
        }
        if remaining > 0 {
            self.charge_clone(value_size(&v), off)?;
            self.cache.insert(id, v.clone());
        }
        Ok(v)
    }

    fn convert_all(&mut self, items: Vec<Item>, depth: usize) -> Result<Vec<Value>> {
        let mut out = Vec::with_capacity(items.len());
        for it in items {
            out.push(self.convert(it, depth + 1)?);
        }
        Ok(out)
    }

    /// Charges a copy of `size` = (bytes, objects), made because an object is
    /// referenced more than once.
    fn charge_clone(&mut self, size: (u64, u64), off: u64) -> Result<()> {
        let (bytes, elements) = size;
        self.clone_bytes = self.clone_bytes.saturating_add(bytes);
        self.clone_elements = self.clone_elements.saturating_add(elements);
        let byte_cap = self.input_read.saturating_add(CLONE_SLACK_BYTES);
        let elem_cap = self.input_read.saturating_add(CLONE_SLACK_ELEMENTS);
        if self.clone_bytes > byte_cap {
            return Err(PickleError::LimitExceeded {
                what: "bytes copied for shared references (input size + 64 MiB)",
                value: self.clone_bytes,
                limit: byte_cap,
                opcode: "a shared reference to the object created here",
                offset: off,
            });
        }
        if self.clone_elements > elem_cap {
            return Err(PickleError::LimitExceeded {
                what: "objects copied for shared references (input size + 2^20)",
                value: self.clone_elements,
                limit: elem_cap,
                opcode: "a shared reference to the object created here",
                offset: off,
            });
        }
        self.charge_bytes(bytes).map_err(|e| relocate(e, off))?;
        self.charge_elements(elements).map_err(|e| relocate(e, off))
    }
}

/// Points a limit error raised while assembling the result at the object concerned.
fn relocate(e: PickleError, offset: u64) -> PickleError {
    match e {
        PickleError::LimitExceeded {
            what, value, limit, ..
        } => PickleError::LimitExceeded {
            what,
            value,
            limit,
            opcode: "a shared reference to the object created here",
            offset,
        },
        other => other,
    }
}

/// Payload bytes and number of values in `v` (what a clone allocates, roughly).
fn value_size(v: &Value) -> (u64, u64) {
    match v {
        Value::None | Value::Bool(_) | Value::Int(_) | Value::Float(_) => (0, 1),
        Value::Str(s) => (s.len() as u64, 1),
        Value::Bytes(b) => (b.len() as u64, 1),
        Value::List(items) | Value::Tuple(items) => items.iter().fold((0, 1), |(b, e), x| {
            let (xb, xe) = value_size(x);
            (b.saturating_add(xb), e.saturating_add(xe))
        }),
        Value::Dict(pairs) => pairs.iter().fold((0, 1), |(b, e), (k, x)| {
            let (kb, ke) = value_size(k);
            let (xb, xe) = value_size(x);
            (
                b.saturating_add(kb).saturating_add(xb),
                e.saturating_add(ke).saturating_add(xe),
            )
        }),
        Value::Array(a) => ((a.len() * a.data.itemsize()) as u64, 1),
    }
}
