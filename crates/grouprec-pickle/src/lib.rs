//! Decodes pickles into plain data without ever executing code: only allow-listed globals are
//! rebuilt, into typed arrays.
//!
//! Python's `pickle` format is a small stack machine whose programs may import and call any
//! Python callable, so loading an untrusted pickle in Python runs arbitrary code. This crate
//! implements the machine itself (protocols 0 to 5) and resolves every global a pickle
//! names through an [`AllowList`]: a global outside it (`os.system`, `builtins.eval`, …) is a
//! [`PickleError::ForbiddenGlobal`] naming it, and the allowed ones are rebuilt by fixed Rust
//! recipes ([`GlobalKind`]) into a [`Value`] tree:
//!
//! - numpy arrays (`numpy.core.multiarray._reconstruct` / `numpy._core…` + BUILD, or
//!   `_frombuffer` at protocol 5) → [`NdArray`] with typed storage ([`ArrayData`]), any byte
//!   order, C or Fortran order; numpy scalars → [`Value::Scalar`];
//! - `scipy.sparse` CSC/CSR matrices → [`SparseMatrix`] (densify with
//!   [`SparseMatrix::to_dense_row_major`]);
//! - `chumpy.ch.Ch` → [`Value::Chumpy`] (its `x` array);
//! - plus sets, `OrderedDict`, bytes written the Python 2 / protocol-2 way.
//!
//! [`write`] is the other direction: the bytes CPython's pickler writes at protocol 2 for a
//! value tree (numpy arrays, reduced objects, persistent ids, CPython's memo), for the
//! project's `torch.save` and its test fixtures.
//!
//! It reads the official `SMPL_NEUTRAL.pkl` (a Python 2 protocol-2 pickle normally loaded
//! with `encoding='latin1'`: Python 2 `str` values become [`Value::Str`] read as latin-1) and
//! dataset annotation pickles.
//!
//! # Bounds
//!
//! Malformed input is an error, never a panic: reads are bounds-checked (truncation reports
//! the opcode and byte offset), a length prefix larger than the remaining input is refused
//! before allocating, and memo, stack and MARK misuse are errors. The machine and the graph
//! analysis are iterative; the value tree's nesting is capped
//! ([`DecodeOptions::max_depth`]). Allocations that sharing could amplify (the same memoized
//! string decoded into many arrays, the same list copied into many places of the tree) are
//! charged to a budget of [`DecodeOptions::budget_base`] plus
//! [`DecodeOptions::budget_per_input_byte`] times the input size, so a small file cannot
//! allocate gigabytes; everything else is linear in the input size.
//!
//! # Not supported (each is a clear error)
//!
//! Object, string, structured, complex and datetime numpy arrays; integers beyond 64 bits;
//! reference cycles (a list containing itself); persistent ids and extension codes (used by
//! `torch.save` and `copyreg` registries); protocol-5 out-of-band buffers; text with lone
//! surrogates.
//!
//! ```
//! // pickle.dumps({'a': [1, 2.5]}, protocol=2)
//! let bytes = b"\x80\x02}q\x00X\x01\x00\x00\x00aq\x01]q\x02(K\x01G@\x04\x00\x00\x00\x00\x00\x00es.";
//! let value = grouprec_pickle::from_bytes(bytes)?;
//! let list = value.get("a").and_then(|v| v.as_list()).expect("a list");
//! assert_eq!(list[0].as_i64(), Some(1));
//! assert_eq!(list[1].as_f64(), Some(2.5));
//! # Ok::<(), grouprec_pickle::PickleError>(())
//! ```
#![warn(missing_docs)]

mod allow;
mod convert;
mod error;
mod machine;
mod ndarray;
mod node;
mod opcodes;
mod sparse;
mod text;
mod value;
pub mod write;

use std::path::Path;

pub use allow::{AllowList, AllowedGlobal, DEFAULT_ALLOW_LIST, GlobalKind};
pub use error::PickleError;
pub use ndarray::{ArrayData, Dtype, NdArray};
pub use sparse::{MAX_DENSE_ELEMENTS, SparseFormat, SparseMatrix};
pub use value::Value;

/// Limits and the allow-list for one decode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodeOptions {
    /// Globals the pickle may name.
    pub allow_list: AllowList,
    /// Deepest nesting of the value tree (a value inside a list inside a dict is depth 2).
    /// Pickles Python writes rarely exceed a few dozen levels.
    pub max_depth: usize,
    /// Fixed part of the allocation budget, in bytes.
    pub budget_base: u64,
    /// Part of the allocation budget proportional to the input size.
    pub budget_per_input_byte: u64,
}

impl DecodeOptions {
    /// Default [`max_depth`](Self::max_depth).
    pub const DEFAULT_MAX_DEPTH: usize = 256;
    /// Default [`budget_base`](Self::budget_base): 128 MiB.
    pub const DEFAULT_BUDGET_BASE: u64 = 128 << 20;
    /// Default [`budget_per_input_byte`](Self::budget_per_input_byte). Decoding the 40 MB
    /// synthetic SMPL file charges 79 MB (its array text turned into bytes, then into
    /// arrays), about 2× its size, so 8× leaves ample room.
    pub const DEFAULT_BUDGET_PER_INPUT_BYTE: u64 = 8;

    /// The allocation budget for an input of `input_len` bytes.
    pub fn budget_for(&self, input_len: usize) -> u64 {
        self.budget_base.saturating_add(self.budget_per_input_byte.saturating_mul(input_len as u64))
    }
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            allow_list: AllowList::default(),
            max_depth: Self::DEFAULT_MAX_DEPTH,
            budget_base: Self::DEFAULT_BUDGET_BASE,
            budget_per_input_byte: Self::DEFAULT_BUDGET_PER_INPUT_BYTE,
        }
    }
}

/// Decodes a pickle with the default allow-list and limits.
pub fn from_bytes(bytes: &[u8]) -> Result<Value, PickleError> {
    from_bytes_with_options(bytes, &DecodeOptions::default())
}

/// Decodes a pickle accepting only the globals in `allow_list` (default limits).
pub fn from_bytes_with(bytes: &[u8], allow_list: &AllowList) -> Result<Value, PickleError> {
    decode(bytes, allow_list, &DecodeOptions::default())
}

/// Decodes a pickle with explicit options.
pub fn from_bytes_with_options(
    bytes: &[u8],
    options: &DecodeOptions,
) -> Result<Value, PickleError> {
    decode(bytes, &options.allow_list, options)
}

/// Reads and decodes a pickle file; errors name the file.
pub fn from_file(path: &Path) -> Result<Value, PickleError> {
    from_file_with_options(path, &DecodeOptions::default())
}

/// [`from_file`] with explicit options.
pub fn from_file_with_options(path: &Path, options: &DecodeOptions) -> Result<Value, PickleError> {
    let bytes =
        std::fs::read(path).map_err(|error| PickleError::Io { path: path.to_owned(), error })?;
    from_bytes_with_options(&bytes, options)
        .map_err(|error| PickleError::InFile { path: path.to_owned(), error: Box::new(error) })
}

/// `options` supplies the limits; `allow_list` overrides its allow-list (so that
/// [`from_bytes_with`] need not clone one).
fn decode(
    bytes: &[u8],
    allow_list: &AllowList,
    options: &DecodeOptions,
) -> Result<Value, PickleError> {
    let budget = machine::Budget::new(options.budget_for(bytes.len()));
    let decoded = machine::Machine::new(bytes, allow_list, budget).run()?;
    convert::to_value(decoded, options.max_depth)
}
