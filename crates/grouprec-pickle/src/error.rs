//! The one error type of the crate: every way a pickle can be refused, with the byte offset and
//! opcode where the machine stopped.

use std::path::PathBuf;

/// Why a pickle was refused, or why a decoded value could not be converted.
///
/// Errors raised while the pickle machine runs carry the byte `offset` of the opcode that
/// failed and its name (`"REDUCE"`, `"BINUNICODE"`, …), so a report points at the exact spot
/// in the file (compare with `python -m pickletools`). Messages embed every detail, so printing
/// an error with `{}` is enough; none of the variants chains a `source`.
#[derive(Debug, thiserror::Error)]
pub enum PickleError {
    /// The input ends inside an opcode or its argument.
    #[error(
        "pickle truncated: {opcode} at byte {offset} needs {needed} more byte(s), \
         only {available} left"
    )]
    Truncated {
        /// Offset of the opcode whose argument is cut off.
        offset: usize,
        /// Name of that opcode.
        opcode: &'static str,
        /// Bytes the argument needs (for a length prefix: the length it announces).
        needed: u64,
        /// Bytes left in the input after the point where they are needed.
        available: usize,
    },
    /// The input ends (or stops parsing) before a STOP opcode.
    #[error("pickle ends at byte {offset} without a STOP opcode")]
    MissingStop {
        /// Length of the input.
        offset: usize,
    },
    /// A byte that is no pickle opcode of protocols 0 to 5.
    #[error("unknown opcode 0x{opcode:02x} at byte {offset}")]
    UnknownOpcode {
        /// The byte.
        opcode: u8,
        /// Its offset.
        offset: usize,
    },
    /// A GLOBAL, STACK_GLOBAL or INST names something outside the allow-list.
    #[error(
        "global `{module}.{name}` at byte {offset} is not allow-listed; refusing to load it \
         (pickles can name any Python callable, so only known data types are rebuilt)"
    )]
    ForbiddenGlobal {
        /// Module part, as written in the pickle.
        module: String,
        /// Attribute part, as written in the pickle.
        name: String,
        /// Offset of the opcode.
        offset: usize,
    },
    /// An opcode this reader refuses by design (persistent ids, extension codes, out-of-band
    /// buffers) or an operation on something it does not know how to rebuild (REDUCE on a
    /// value that is not an allow-listed callable, BUILD on a plain list, …).
    #[error("{opcode} at byte {offset} is not supported: {reason}")]
    Unsupported {
        /// Name of the opcode.
        opcode: &'static str,
        /// Its offset.
        offset: usize,
        /// What exactly was refused.
        reason: String,
    },
    /// An opcode needs more values than there are above the most recent MARK.
    #[error(
        "stack underflow: {opcode} at byte {offset} needs {needed} value(s) above the last MARK, \
         found {found}"
    )]
    StackUnderflow {
        /// Name of the opcode.
        opcode: &'static str,
        /// Its offset.
        offset: usize,
        /// Values it pops.
        needed: usize,
        /// Values available above the last MARK (or in the whole stack when there is none).
        found: usize,
    },
    /// An opcode that collects items up to a MARK found no MARK.
    #[error("{opcode} at byte {offset} needs a MARK on the stack, but there is none")]
    MissingMark {
        /// Name of the opcode.
        opcode: &'static str,
        /// Its offset.
        offset: usize,
    },
    /// GET / BINGET / LONG_BINGET of a memo slot that was never stored.
    #[error("{opcode} at byte {offset} reads memo entry {index}, which was never stored")]
    MemoMissing {
        /// Name of the opcode.
        opcode: &'static str,
        /// Its offset.
        offset: usize,
        /// The slot asked for.
        index: u64,
    },
    /// An opcode whose argument or operands are malformed (bad UTF-8, an unquoted STRING, a
    /// dtype that is not a dtype, an array whose byte count does not match its shape, …).
    #[error("invalid {opcode} at byte {offset}: {reason}")]
    Invalid {
        /// Name of the opcode.
        opcode: &'static str,
        /// Its offset.
        offset: usize,
        /// What is wrong.
        reason: String,
    },
    /// Decoding would allocate more than the budget allows (see
    /// [`DecodeOptions`](crate::DecodeOptions)): the pickle reuses large values suspiciously
    /// often (a "billion laughs" file).
    #[error(
        "decoding needs more than the allocation budget of {limit} bytes: the pickle shares \
         values suspiciously often"
    )]
    BudgetExceeded {
        /// The budget, in bytes.
        limit: u64,
    },
    /// The value tree nests deeper than the configured limit.
    #[error("the pickled value nests deeper than the limit of {limit} levels")]
    TooDeep {
        /// The limit.
        limit: usize,
    },
    /// The pickled object graph contains a cycle (a list containing itself, …), which a tree
    /// of plain values cannot represent.
    #[error("the pickle contains a reference cycle ({what}), which plain values cannot represent")]
    Cycle {
        /// The kind of value on the cycle.
        what: String,
    },
    /// The machine ran, but what it built is not a valid object: a scipy matrix without its
    /// state, a chumpy object without an `x` array, an inconsistent sparse matrix or array, ….
    #[error("malformed pickled data: {0}")]
    Malformed(String),
    /// A conversion asked of a decoded value does not apply to it.
    #[error("type mismatch: expected {expected}, found {found}")]
    TypeMismatch {
        /// What the conversion needs.
        expected: &'static str,
        /// What the value is (see [`Value::type_name`](crate::Value::type_name)).
        found: String,
    },
    /// The file could not be read.
    #[error("cannot read pickle file {}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        error: std::io::Error,
    },
    /// Decoding the contents of a file failed.
    #[error("pickle file {}: {error}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// Why decoding failed.
        error: Box<PickleError>,
    },
}
