//! The pickle writer: the bytes CPython 3's `pickle.Pickler(file, protocol=2)` writes for a
//! value tree, opcode for opcode — memo numbering (`BINPUT`/`BINGET` exactly where CPython puts
//! them, or none at all as with the pickler's `fast = True`), integer and tuple opcodes chosen
//! by size, `SETITEMS`/`APPENDS` batches of 1,000 as the C `_pickle` module cuts them, `bytes`
//! spelled `_codecs.encode(text, 'latin1')` as Python 3 does at protocol 2.
//!
//! CPython memoizes by object identity. The tree says which values are one Python object with
//! [`Py::Shared`]; a global (`module.name`) is one object wherever it appears, as in Python.
//! The layout of numpy arrays and dtypes is in [`Numpy`]; persistent ids (the storages of
//! `torch.save`) are [`Py::PersistentId`].
//!
//! ```
//! use grouprec_pickle::write::{Memo, Py, to_bytes};
//! // pickle.dumps({'a': [1, 2.5]}, protocol=2)
//! let value = Py::Dict(vec![(Py::str("a"), Py::List(vec![Py::Int(1), Py::Float(2.5)]))]);
//! let bytes = to_bytes(&value, Memo::Python)?;
//! assert_eq!(bytes, b"\x80\x02}q\x00X\x01\x00\x00\x00aq\x01]q\x02(K\x01G@\x04\x00\x00\x00\x00\x00\x00es.");
//! # Ok::<(), grouprec_pickle::write::WriteError>(())
//! ```

use std::collections::HashMap;
use std::sync::Arc;

use crate::opcodes as op;

/// A Python value to pickle.
#[derive(Debug, Clone, PartialEq)]
pub enum Py {
    /// `None`.
    None,
    /// `True` / `False`.
    Bool(bool),
    /// `int`.
    Int(i64),
    /// An `int` beyond 64 bits (`torch.save`'s magic number).
    BigInt(i128),
    /// `float`.
    Float(f64),
    /// `str`.
    Str(String),
    /// `bytes`.
    Bytes(Vec<u8>),
    /// `list`.
    List(Vec<Py>),
    /// `tuple`.
    Tuple(Vec<Py>),
    /// `dict`, pairs in insertion order.
    Dict(Vec<(Py, Py)>),
    /// A module-level name (class or function): `module.name`.
    Global {
        /// Module, as the pickle spells it (`__builtin__`, not `builtins`, at protocol 2).
        module: String,
        /// Name inside the module.
        name: String,
    },
    /// An object rebuilt from `__reduce__`'s value.
    Reduce(Box<Reduce>),
    /// An object the pickle refers to by persistent id (`Pickler.persistent_id`'s value).
    PersistentId(Box<Py>),
    /// One Python object that may appear several times: with [`Memo::Python`] the first
    /// occurrence is written and memoized, later ones are `BINGET`s of it.
    Shared(Arc<Py>),
}

impl Py {
    /// A `str`.
    pub fn str(s: &str) -> Self {
        Self::Str(s.to_owned())
    }

    /// The global `module.name`.
    pub fn global(module: &str, name: &str) -> Self {
        Self::Global { module: module.to_owned(), name: name.to_owned() }
    }

    /// A value several places of the tree refer to as one object.
    pub fn shared(value: Py) -> Self {
        Self::Shared(Arc::new(value))
    }
}

/// What `__reduce__` returned, in the order `Pickler.save_reduce` writes it: the call, then
/// `listitems`, `dictitems` and `state`.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduce {
    /// The callable (`REDUCE`), or the class (`NEWOBJ`, `copyreg.__newobj__`).
    pub callable: Py,
    /// Its arguments (the class itself not included for `NEWOBJ`).
    pub args: Vec<Py>,
    /// `cls.__new__(cls, *args)` (`NEWOBJ`) rather than `callable(*args)` (`REDUCE`).
    pub new_object: bool,
    /// Appended after construction (`APPENDS`).
    pub list_items: Vec<Py>,
    /// Set after construction (`SETITEMS`), e.g. an `OrderedDict`'s items.
    pub dict_items: Vec<(Py, Py)>,
    /// Passed to `__setstate__` (`BUILD`).
    pub state: Option<Py>,
}

impl Reduce {
    /// `callable(*args)`.
    pub fn call(callable: Py, args: Vec<Py>) -> Self {
        Self {
            callable,
            args,
            new_object: false,
            list_items: Vec::new(),
            dict_items: Vec::new(),
            state: None,
        }
    }

    /// `class.__new__(class, *args)`.
    pub fn new_object(class: Py, args: Vec<Py>) -> Self {
        Self { new_object: true, ..Self::call(class, args) }
    }

    /// With `BUILD` state.
    #[must_use]
    pub fn with_state(mut self, state: Py) -> Self {
        self.state = Some(state);
        self
    }

    /// With items set after construction.
    #[must_use]
    pub fn with_dict_items(mut self, items: Vec<(Py, Py)>) -> Self {
        self.dict_items = items;
        self
    }

    /// As a value.
    pub fn into_py(self) -> Py {
        Py::Reduce(Box::new(self))
    }
}

/// Whether objects are memoized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Memo {
    /// As CPython's default pickler: every `str`, `bytes`, non-empty tuple, list, dict, global
    /// and reduced object gets a `BINPUT` (`LONG_BINPUT` from index 256), and a
    /// [`Py::Shared`] value or a global met again is a `BINGET` of it.
    Python,
    /// As CPython's pickler with `fast = True`: no memo; a shared value is written again in
    /// full each time.
    Off,
}

/// Why a value cannot be pickled at protocol 2.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// Protocol 2 prefixes a string with a 32-bit length (CPython raises `struct.error`).
    #[error("a {what} of {len} bytes exceeds the 4 GiB protocol 2 allows")]
    TooLong {
        /// `str` or `bytes`.
        what: &'static str,
        /// Its length in UTF-8 bytes.
        len: usize,
    },
}

/// Pickles `value` at protocol 2: `PROTO 2`, the value, `STOP`.
pub fn to_bytes(value: &Py, memo: Memo) -> Result<Vec<u8>, WriteError> {
    let mut pickler = Pickler::new(memo);
    pickler.dump(value)?;
    Ok(pickler.out)
}

/// `BATCHSIZE` of `_pickle.c` (`Pickler._BATCHSIZE`): items per `SETITEMS` / `APPENDS`.
const BATCH: usize = 1000;

/// What identifies one Python object across the tree.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Identity {
    Shared(usize),
    Global(String, String),
    /// The `'latin1'` literal of `Pickler.save_bytes`: one object in every call.
    Latin1,
}

/// A pickler writing one or more pickles into one buffer with one memo, as one CPython
/// `Pickler` object does over successive `dump` calls.
#[derive(Debug)]
pub struct Pickler {
    out: Vec<u8>,
    memo: Option<HashMap<Identity, u32>>,
    /// Memo entries so far (CPython's `len(self.memo)`), named or not.
    next: u32,
}

impl Pickler {
    /// An empty pickler.
    pub fn new(memo: Memo) -> Self {
        let memo = match memo {
            Memo::Python => Some(HashMap::new()),
            Memo::Off => None,
        };
        Self { out: Vec::new(), memo, next: 0 }
    }

    /// Appends one pickle of `value` (`PROTO 2` … `STOP`).
    pub fn dump(&mut self, value: &Py) -> Result<(), WriteError> {
        self.out.extend_from_slice(&[op::PROTO, 2]);
        self.save(value)?;
        self.out.push(op::STOP);
        Ok(())
    }

    /// The bytes written so far.
    pub fn into_bytes(self) -> Vec<u8> {
        self.out
    }

    /// Writes `value` and returns its memo index, if it got one.
    fn save(&mut self, value: &Py) -> Result<Option<u32>, WriteError> {
        match value {
            Py::None => self.out.push(op::NONE),
            Py::Bool(b) => self.out.push(if *b { op::NEWTRUE } else { op::NEWFALSE }),
            Py::Int(i) => self.int(i128::from(*i)),
            Py::BigInt(i) => self.int(*i),
            Py::Float(x) => {
                self.out.push(op::BINFLOAT);
                self.out.extend_from_slice(&x.to_be_bytes());
            }
            Py::Str(s) => {
                self.str(s)?;
                return Ok(self.memoize(None));
            }
            Py::Bytes(bytes) => return self.bytes(bytes),
            Py::List(items) => {
                self.out.push(op::EMPTY_LIST);
                let index = self.memoize(None);
                self.list_items(items)?;
                return Ok(index);
            }
            Py::Tuple(items) => return self.tuple(items),
            Py::Dict(pairs) => {
                self.out.push(op::EMPTY_DICT);
                let index = self.memoize(None);
                self.dict_items(pairs)?;
                return Ok(index);
            }
            Py::Global { module, name } => {
                let identity = Identity::Global(module.clone(), name.clone());
                if let Some(index) = self.recall(&identity) {
                    return Ok(Some(index));
                }
                self.out.push(op::GLOBAL);
                for part in [module, name] {
                    self.out.extend_from_slice(part.as_bytes());
                    self.out.push(b'\n');
                }
                return Ok(self.memoize(Some(identity)));
            }
            Py::Reduce(reduce) => return self.reduce(reduce),
            Py::PersistentId(pid) => {
                self.save(pid)?;
                self.out.push(op::BINPERSID);
            }
            Py::Shared(value) => {
                let identity = Identity::Shared(Arc::as_ptr(value) as usize);
                if let Some(index) = self.recall(&identity) {
                    return Ok(Some(index));
                }
                let index = self.save(value)?;
                if let (Some(index), Some(memo)) = (index, self.memo.as_mut()) {
                    memo.insert(identity, index);
                }
                return Ok(index);
            }
        }
        Ok(None)
    }

    /// A `BINGET` of `identity` when it is memoized.
    fn recall(&mut self, identity: &Identity) -> Option<u32> {
        let index = *self.memo.as_ref()?.get(identity)?;
        if let Ok(small) = u8::try_from(index) {
            self.out.extend_from_slice(&[op::BINGET, small]);
        } else {
            self.out.push(op::LONG_BINGET);
            self.out.extend_from_slice(&index.to_le_bytes());
        }
        Some(index)
    }

    /// `Pickler.memoize`: the object just written gets the next index.
    fn memoize(&mut self, identity: Option<Identity>) -> Option<u32> {
        let memo = self.memo.as_mut()?;
        let index = self.next;
        self.next += 1;
        if let Some(identity) = identity {
            memo.insert(identity, index);
        }
        if let Ok(small) = u8::try_from(index) {
            self.out.extend_from_slice(&[op::BINPUT, small]);
        } else {
            self.out.push(op::LONG_BINPUT);
            self.out.extend_from_slice(&index.to_le_bytes());
        }
        Some(index)
    }

    /// `Pickler.save_long` at protocol 2.
    fn int(&mut self, i: i128) {
        if let Ok(small) = u8::try_from(i) {
            self.out.extend_from_slice(&[op::BININT1, small]);
        } else if let Ok(small) = u16::try_from(i) {
            self.out.push(op::BININT2);
            self.out.extend_from_slice(&small.to_le_bytes());
        } else if let Ok(small) = i32::try_from(i) {
            self.out.push(op::BININT);
            self.out.extend_from_slice(&small.to_le_bytes());
        } else {
            // `encode_long`: the shortest little-endian two's complement.
            let bytes = i.to_le_bytes();
            let mut len = bytes.len();
            while len > 1 {
                let (top, below) = (bytes[len - 1], bytes[len - 2]);
                let redundant =
                    (top == 0 && below & 0x80 == 0) || (top == 0xff && below & 0x80 != 0);
                if !redundant {
                    break;
                }
                len -= 1;
            }
            self.out.extend_from_slice(&[op::LONG1, len as u8]);
            self.out.extend_from_slice(&bytes[..len]);
        }
    }

    /// `BINUNICODE` (UTF-8), not memoized here.
    fn str(&mut self, s: &str) -> Result<(), WriteError> {
        let len = u32::try_from(s.len())
            .map_err(|_| WriteError::TooLong { what: "str", len: s.len() })?;
        self.out.push(op::BINUNICODE);
        self.out.extend_from_slice(&len.to_le_bytes());
        self.out.extend_from_slice(s.as_bytes());
        Ok(())
    }

    /// `Pickler.save_bytes` below protocol 3: `bytes()` when empty, else
    /// `_codecs.encode(<the bytes as latin-1 text>, 'latin1')`.
    fn bytes(&mut self, bytes: &[u8]) -> Result<Option<u32>, WriteError> {
        if bytes.is_empty() {
            self.save(&Py::global("__builtin__", "bytes"))?;
            self.out.push(op::EMPTY_TUPLE);
        } else {
            self.save(&Py::global("_codecs", "encode"))?;
            let text: String = bytes.iter().map(|&b| char::from(b)).collect();
            self.str(&text).map_err(|_| WriteError::TooLong { what: "bytes", len: bytes.len() })?;
            self.memoize(None);
            if self.recall(&Identity::Latin1).is_none() {
                self.str("latin1")?;
                self.memoize(Some(Identity::Latin1));
            }
            self.out.push(op::TUPLE2);
            self.memoize(None);
        }
        self.out.push(op::REDUCE);
        Ok(self.memoize(None))
    }

    /// `Pickler.save_tuple`: `EMPTY_TUPLE` (never memoized), `TUPLE1`–`TUPLE3`, or
    /// `MARK` … `TUPLE`.
    fn tuple(&mut self, items: &[Py]) -> Result<Option<u32>, WriteError> {
        if items.is_empty() {
            self.out.push(op::EMPTY_TUPLE);
            return Ok(None);
        }
        let short = [op::TUPLE1, op::TUPLE2, op::TUPLE3].get(items.len() - 1).copied();
        if short.is_none() {
            self.out.push(op::MARK);
        }
        for item in items {
            self.save(item)?;
        }
        self.out.push(short.unwrap_or(op::TUPLE));
        Ok(self.memoize(None))
    }

    /// `batch_list_exact` of C's `_pickle` (a `list`): one item is `APPEND`, more go in
    /// `MARK`…`APPENDS` batches of 1,000, the last one however short.
    fn list_items(&mut self, items: &[Py]) -> Result<(), WriteError> {
        if let [one] = items {
            self.save(one)?;
            self.out.push(op::APPEND);
            return Ok(());
        }
        for batch in items.chunks(BATCH) {
            self.out.push(op::MARK);
            for item in batch {
                self.save(item)?;
            }
            self.out.push(op::APPENDS);
        }
        Ok(())
    }

    /// `batch_dict_exact` of C's `_pickle` (a `dict`): one pair is `SETITEM`, more go in
    /// `MARK`…`SETITEMS` batches of 1,000, and a full last batch is followed by an empty one.
    fn dict_items(&mut self, pairs: &[(Py, Py)]) -> Result<(), WriteError> {
        if let [(key, value)] = pairs {
            self.save(key)?;
            self.save(value)?;
            self.out.push(op::SETITEM);
            return Ok(());
        }
        if pairs.is_empty() {
            return Ok(());
        }
        let mut batches = pairs.chunks(BATCH).collect::<Vec<_>>();
        if pairs.len().is_multiple_of(BATCH) {
            batches.push(&[]);
        }
        for batch in batches {
            self.out.push(op::MARK);
            for (key, value) in batch {
                self.save(key)?;
                self.save(value)?;
            }
            self.out.push(op::SETITEMS);
        }
        Ok(())
    }

    /// `batch_list` / `batch_dict` over an iterator (a reduced object's `listitems` and
    /// `dictitems`): batches of 1,000, a last batch of one item is `APPEND` / `SETITEM`.
    fn iterated_items(&mut self, items: &[Py], pairs: &[(Py, Py)]) -> Result<(), WriteError> {
        for batch in items.chunks(BATCH) {
            if let [one] = batch {
                self.save(one)?;
                self.out.push(op::APPEND);
            } else {
                self.out.push(op::MARK);
                for item in batch {
                    self.save(item)?;
                }
                self.out.push(op::APPENDS);
            }
        }
        for batch in pairs.chunks(BATCH) {
            if let [(key, value)] = batch {
                self.save(key)?;
                self.save(value)?;
                self.out.push(op::SETITEM);
            } else {
                self.out.push(op::MARK);
                for (key, value) in batch {
                    self.save(key)?;
                    self.save(value)?;
                }
                self.out.push(op::SETITEMS);
            }
        }
        Ok(())
    }

    /// `Pickler.save_reduce`.
    fn reduce(&mut self, reduce: &Reduce) -> Result<Option<u32>, WriteError> {
        self.save(&reduce.callable)?;
        self.tuple(&reduce.args)?;
        self.out.push(if reduce.new_object { op::NEWOBJ } else { op::REDUCE });
        let index = self.memoize(None);
        self.iterated_items(&reduce.list_items, &reduce.dict_items)?;
        if let Some(state) = &reduce.state {
            self.save(state)?;
            self.out.push(op::BUILD);
        }
        Ok(index)
    }
}

/// How numpy's `dtype.__reduce__` spells its two flags: `('f8', False, True)` (what the
/// numpy that wrote the reference SMPL fixture writes) or `('f8', 0, 1)` (older numpy).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DtypeFlags {
    /// `False, True`.
    Bools,
    /// `0, 1`.
    Ints,
}

/// numpy arrays as numpy pickles them at protocol 2: `numpy.core.multiarray._reconstruct`, then
/// `BUILD` with `(1, shape, dtype, is_fortran, raw bytes)`. The objects numpy reuses
/// across arrays — the `b'b'` argument, the `'<'` byte order, each dtype — are shared, so
/// that with [`Memo::Python`] they are memoized once as in a file numpy wrote.
#[derive(Debug)]
pub struct Numpy {
    flags: DtypeFlags,
    placeholder: Py,
    little_endian: Py,
    dtypes: HashMap<String, Py>,
}

impl Numpy {
    /// A fresh set of numpy's shared objects.
    pub fn new(flags: DtypeFlags) -> Self {
        Self {
            flags,
            placeholder: Py::shared(Py::Bytes(b"b".to_vec())),
            little_endian: Py::shared(Py::str("<")),
            dtypes: HashMap::new(),
        }
    }

    /// `numpy.dtype(typestr)` (`'f8'`, `'u4'`, …; little-endian, or `'|'` for one byte).
    pub fn dtype(&mut self, typestr: &str) -> Py {
        if let Some(dtype) = self.dtypes.get(typestr) {
            return dtype.clone();
        }
        let (no, yes) = match self.flags {
            DtypeFlags::Bools => (Py::Bool(false), Py::Bool(true)),
            DtypeFlags::Ints => (Py::Int(0), Py::Int(1)),
        };
        let single_byte = typestr.ends_with('1');
        let order = if single_byte { Py::str("|") } else { self.little_endian.clone() };
        let state = Py::Tuple(vec![
            Py::Int(3),
            order,
            Py::None,
            Py::None,
            Py::None,
            Py::Int(-1),
            Py::Int(-1),
            Py::Int(0),
        ]);
        let dtype = Reduce::call(Py::global("numpy", "dtype"), vec![Py::str(typestr), no, yes])
            .with_state(state)
            .into_py();
        let dtype = Py::shared(dtype);
        self.dtypes.insert(typestr.to_owned(), dtype.clone());
        dtype
    }

    /// An array of `typestr` elements: `raw` holds them in C order, or in Fortran order when
    /// `fortran` is set, as `ndarray.tobytes('A')` does.
    pub fn array(&mut self, typestr: &str, shape: &[usize], fortran: bool, raw: Vec<u8>) -> Py {
        let reconstruct = Py::global("numpy.core.multiarray", "_reconstruct");
        let args = vec![
            Py::global("numpy", "ndarray"),
            Py::Tuple(vec![Py::Int(0)]),
            self.placeholder.clone(),
        ];
        let dims = shape.iter().map(|&d| Py::Int(d as i64)).collect();
        let state = Py::Tuple(vec![
            Py::Int(1),
            Py::Tuple(dims),
            self.dtype(typestr),
            Py::Bool(fortran),
            Py::Bytes(raw),
        ]);
        Reduce::call(reconstruct, args).with_state(state).into_py()
    }

    /// A C-order `float64` array.
    pub fn f64_array(&mut self, shape: &[usize], values: &[f64]) -> Py {
        self.array("f8", shape, false, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    /// A C-order `float32` array.
    pub fn f32_array(&mut self, shape: &[usize], values: &[f32]) -> Py {
        self.array("f4", shape, false, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
}

#[cfg(test)]
mod tests;
