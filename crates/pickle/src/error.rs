//! Errors of the pickle reader. Every variant names the byte offset it refers to, so a
//! user can look at the file with `python -m pickletools` and find the spot.

use std::io;

/// Why a pickle could not be read.
///
/// `offset` is always a byte position in the pickle stream: the start of the opcode at
/// fault, or for [`PickleError::Truncated`] also the position where the input ended.
/// Problems found after `STOP` while assembling the result (cycles, nesting) name the
/// offset of the opcode that created the object concerned.
#[derive(Debug, thiserror::Error)]
pub enum PickleError {
    /// The underlying reader failed.
    #[error("I/O error while reading pickle at byte {offset}: {source}")]
    Io {
        /// Stream position when the read failed.
        offset: u64,
        /// The error of the reader.
        #[source]
        source: io::Error,
    },
    /// The input ended before the pickle did.
    #[error("pickle is truncated: file ends inside {opcode} at byte {offset} (the opcode starts at byte {opcode_offset})")]
    Truncated {
        /// Opcode being read (or `"the pickle (no STOP opcode)"`).
        opcode: &'static str,
        /// Where that opcode starts.
        opcode_offset: u64,
        /// Where the input ended.
        offset: u64,
    },
    /// An opcode this reader does not implement (or refuses on principle).
    #[error("unsupported pickle opcode {name} (0x{code:02x}) at byte {offset}: {reason}")]
    UnsupportedOpcode {
        /// The opcode byte.
        code: u8,
        /// Its name in `pickletools`.
        name: &'static str,
        /// Where it is.
        offset: u64,
        /// Why it is not supported.
        reason: &'static str,
    },
    /// A reference to a Python global outside the data-only whitelist.
    #[error("forbidden global {module}.{name} referenced by {opcode} at byte {offset}: this reader only allows numpy arrays, dtypes and scalars, collections.OrderedDict/defaultdict, _codecs.encode and builtin type names")]
    ForbiddenGlobal {
        /// Module part.
        module: String,
        /// Attribute part.
        name: String,
        /// The opcode (`GLOBAL`, `STACK_GLOBAL`, `INST`).
        opcode: &'static str,
        /// Where it is.
        offset: u64,
    },
    /// A call (`REDUCE`, `NEWOBJ`, ...) of something that is whitelisted as a name but
    /// not as a constructor, or with arguments outside the data-only subset.
    #[error("forbidden call at byte {offset}: {opcode} applies {callable} {detail}")]
    ForbiddenCall {
        /// The opcode.
        opcode: &'static str,
        /// What it tried to call.
        callable: String,
        /// What was wrong with it.
        detail: String,
        /// Where it is.
        offset: u64,
    },
    /// A [`Limits`](super::Limits) bound would be exceeded.
    #[error("pickle limit exceeded at byte {offset} ({opcode}): {what} would be {value}, the limit is {limit}")]
    LimitExceeded {
        /// Which quantity.
        what: &'static str,
        /// The value it would reach (or the length claimed).
        value: u64,
        /// The bound.
        limit: u64,
        /// The opcode (or phase) at fault.
        opcode: &'static str,
        /// Where it is.
        offset: u64,
    },
    /// Well-formed opcodes that do not make a valid object (BUILD on a list, array bytes
    /// that disagree with the shape, an unknown dtype, a missing memo key, ...).
    #[error("malformed pickle at byte {offset} ({opcode}): {message}")]
    Malformed {
        /// The opcode (or phase) at fault.
        opcode: &'static str,
        /// Where it is.
        offset: u64,
        /// What is wrong.
        message: String,
    },
}

impl PickleError {
    /// The byte offset the error refers to (for `Truncated`, where the input ended).
    pub fn offset(&self) -> u64 {
        match self {
            PickleError::Io { offset, .. }
            | PickleError::Truncated { offset, .. }
            | PickleError::UnsupportedOpcode { offset, .. }
            | PickleError::ForbiddenGlobal { offset, .. }
            | PickleError::ForbiddenCall { offset, .. }
            | PickleError::LimitExceeded { offset, .. }
            | PickleError::Malformed { offset, .. } => *offset,
        }
    }
}
