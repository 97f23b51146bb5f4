//! The allow-list: the only Python globals a pickle may name, each mapped to a rebuild recipe
//! written in this crate.
//!
//! A pickle names callables by `module.name` (GLOBAL, STACK_GLOBAL, INST) and then calls them
//! (REDUCE, NEWOBJ, OBJ, BUILD). Python imports and runs whatever is named, which is why
//! unpickling untrusted data executes code. Here a name resolves only through an [`AllowList`]
//! to a [`GlobalKind`], and each kind is a small, fixed piece of Rust that rebuilds plain data.
//! A custom list can drop entries or give another spelling to an existing kind, but can never
//! make the reader run anything new.

/// What an allow-listed global is, i.e. which built-in recipe rebuilds calls to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GlobalKind {
    /// `numpy.core.multiarray._reconstruct(ndarray, shape, typecode)`: an empty array that the
    /// following BUILD fills from `ndarray.__setstate__`'s state tuple.
    NdarrayReconstruct,
    /// The `numpy.ndarray` class, only meaningful as the first argument of
    /// [`NdarrayReconstruct`](Self::NdarrayReconstruct).
    NdarrayClass,
    /// `numpy.dtype(typestr, align, copy)`, completed by BUILD with the byte order.
    Dtype,
    /// `numpy.core.multiarray.scalar(dtype, raw_bytes)`: a numpy scalar (`np.float64(1.5)`).
    Scalar,
    /// `numpy.core.numeric._frombuffer(buffer, dtype, shape, order)`: how numpy pickles
    /// arrays with protocol 5.
    FromBuffer,
    /// `_codecs.encode(text, 'latin1')`: how Python 3 writes `bytes` at protocols 0 to 2.
    CodecsEncode,
    /// `bytes()` / `bytes(list_of_ints)`: Python 3 writes an empty `bytes` this way at
    /// protocol 2 (numpy does, for arrays with no elements).
    Bytes,
    /// `bytearray(text, 'latin-1')` or `bytearray(bytes)`.
    ByteArray,
    /// `set(iterable)`.
    Set,
    /// `frozenset(iterable)`.
    FrozenSet,
    /// `collections.OrderedDict()`; its items follow as SETITEMS.
    OrderedDict,
    /// A `scipy.sparse` compressed-sparse-column matrix (instantiated by NEWOBJ or
    /// `copy_reg._reconstructor`, filled by BUILD with its `__dict__`).
    SparseCsc,
    /// A `scipy.sparse` compressed-sparse-row matrix, like [`SparseCsc`](Self::SparseCsc).
    SparseCsr,
    /// `chumpy.ch.Ch`; its array is the `x` entry of the state dict given to BUILD.
    ChumpyCh,
    /// `copy_reg._reconstructor(cls, base, state)`: how Python 2 protocols 0 and 1 pickle
    /// instances of new-style classes. Accepted only when `cls` is itself an allow-listed class
    /// and `base` is `object`.
    Reconstructor,
    /// `object`, only meaningful as the `base` argument of
    /// [`Reconstructor`](Self::Reconstructor).
    Object,
}

impl GlobalKind {
    /// A readable name of what the kind rebuilds, for messages (`"scipy csc_matrix"`).
    pub fn describe(self) -> &'static str {
        match self {
            Self::NdarrayReconstruct => "numpy _reconstruct",
            Self::NdarrayClass => "numpy.ndarray",
            Self::Dtype => "numpy.dtype",
            Self::Scalar => "numpy scalar",
            Self::FromBuffer => "numpy _frombuffer",
            Self::CodecsEncode => "_codecs.encode",
            Self::Bytes => "bytes",
            Self::ByteArray => "bytearray",
            Self::Set => "set",
            Self::FrozenSet => "frozenset",
            Self::OrderedDict => "collections.OrderedDict",
            Self::SparseCsc => "scipy csc_matrix",
            Self::SparseCsr => "scipy csr_matrix",
            Self::ChumpyCh => "chumpy.ch.Ch",
            Self::Reconstructor => "copy_reg._reconstructor",
            Self::Object => "object",
        }
    }
}

/// One allow-list entry: a global's spelling in pickles and the recipe it resolves to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AllowedGlobal {
    /// Module, as written in pickles (`"numpy.core.multiarray"`).
    pub module: &'static str,
    /// Attribute within the module (`"_reconstruct"`).
    pub name: &'static str,
    /// The recipe.
    pub kind: GlobalKind,
}

const fn entry(module: &'static str, name: &'static str, kind: GlobalKind) -> AllowedGlobal {
    AllowedGlobal { module, name, kind }
}

/// The default allow-list: everything the SMPL model file and numpy/scipy/chumpy data
/// pickles (Python 2 and 3, numpy 1.x and 2.x, protocols 0 to 5) need, and nothing else.
pub const DEFAULT_ALLOW_LIST: &[AllowedGlobal] = &[
    // numpy arrays at protocols 0-4: `_reconstruct(ndarray, (0,), b'b')` + BUILD. numpy 1.x
    // and Python 2 write `numpy.core`; numpy 2.x renamed the package to `numpy._core`.
    entry("numpy.core.multiarray", "_reconstruct", GlobalKind::NdarrayReconstruct),
    entry("numpy._core.multiarray", "_reconstruct", GlobalKind::NdarrayReconstruct),
    // ...whose first argument is the ndarray class itself.
    entry("numpy", "ndarray", GlobalKind::NdarrayClass),
    // Every array, scalar and dtype object carries its dtype as `numpy.dtype('f8', 0, 1)` +
    // BUILD `(3, '<', None, None, None, -1, -1, 0)`.
    entry("numpy", "dtype", GlobalKind::Dtype),
    // numpy scalars (`np.float32(1.5)` in annotation dicts).
    entry("numpy.core.multiarray", "scalar", GlobalKind::Scalar),
    entry("numpy._core.multiarray", "scalar", GlobalKind::Scalar),
    // numpy arrays at protocol 5 (in-band buffer).
    entry("numpy.core.numeric", "_frombuffer", GlobalKind::FromBuffer),
    entry("numpy._core.numeric", "_frombuffer", GlobalKind::FromBuffer),
    // Python 3 at protocol <= 2 writes bytes (array data) as a latin-1 str plus this call.
    entry("_codecs", "encode", GlobalKind::CodecsEncode),
    // ...and empty bytes (data of a 0-element array) as `bytes()`. Python 3 writes
    // `__builtin__` at protocol <= 2 (fix_imports) and `builtins` above.
    entry("__builtin__", "bytes", GlobalKind::Bytes),
    entry("builtins", "bytes", GlobalKind::Bytes),
    // bytearray at protocols 2 to 4.
    entry("__builtin__", "bytearray", GlobalKind::ByteArray),
    entry("builtins", "bytearray", GlobalKind::ByteArray),
    // Sets below protocol 4 (chumpy's `_dirty_vars` state is one).
    entry("__builtin__", "set", GlobalKind::Set),
    entry("builtins", "set", GlobalKind::Set),
    entry("__builtin__", "frozenset", GlobalKind::FrozenSet),
    entry("builtins", "frozenset", GlobalKind::FrozenSet),
    // Ordered dicts in annotation files.
    entry("collections", "OrderedDict", GlobalKind::OrderedDict),
    // SMPL's `J_regressor` / `J_regressor_prior`. Old scipy (and the SMPL file) names the
    // defining module `scipy.sparse.csc`; scipy >= 1.8 moved it to `scipy.sparse._csc`; the
    // `*_array` classes (scipy >= 1.8) pickle the same state.
    entry("scipy.sparse.csc", "csc_matrix", GlobalKind::SparseCsc),
    entry("scipy.sparse._csc", "csc_matrix", GlobalKind::SparseCsc),
    entry("scipy.sparse._csc", "csc_array", GlobalKind::SparseCsc),
    entry("scipy.sparse.csr", "csr_matrix", GlobalKind::SparseCsr),
    entry("scipy.sparse._csr", "csr_matrix", GlobalKind::SparseCsr),
    entry("scipy.sparse._csr", "csr_array", GlobalKind::SparseCsr),
    // SMPL's `shapedirs`.
    entry("chumpy.ch", "Ch", GlobalKind::ChumpyCh),
    // Python 2 protocols 0/1 instantiate new-style classes (Ch, csc_matrix) through
    // `copy_reg._reconstructor(cls, object, None)`; Python 3 spells the module `copyreg`.
    entry("copy_reg", "_reconstructor", GlobalKind::Reconstructor),
    entry("copyreg", "_reconstructor", GlobalKind::Reconstructor),
    // ...with `object` as the base argument.
    entry("__builtin__", "object", GlobalKind::Object),
    entry("builtins", "object", GlobalKind::Object),
];

/// A set of allowed globals. [`AllowList::default`] is [`DEFAULT_ALLOW_LIST`].
///
/// Entries map a spelling to one of the fixed [`GlobalKind`] recipes, so a custom list can
/// only narrow what is accepted or add aliases (a relocated scipy module, say).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AllowList {
    entries: Vec<(String, String, GlobalKind)>,
}

impl Default for AllowList {
    fn default() -> Self {
        let entries = DEFAULT_ALLOW_LIST
            .iter()
            .map(|e| (e.module.to_owned(), e.name.to_owned(), e.kind))
            .collect();
        Self { entries }
    }
}

impl AllowList {
    /// A list that allows no global at all: only plain Python data (numbers, strings, bytes,
    /// lists, tuples, dicts, sets at protocol 4+) decodes.
    pub fn empty() -> Self {
        Self { entries: Vec::new() }
    }

    /// Adds (or re-targets) `module.name` as `kind`.
    #[must_use]
    pub fn with(mut self, module: &str, name: &str, kind: GlobalKind) -> Self {
        self = self.without(module, name);
        self.entries.push((module.to_owned(), name.to_owned(), kind));
        self
    }

    /// Removes `module.name` if present.
    #[must_use]
    pub fn without(mut self, module: &str, name: &str) -> Self {
        self.entries.retain(|(m, n, _)| !(m == module && n == name));
        self
    }

    /// Removes every spelling of `kind` (e.g. refuse chumpy objects altogether).
    #[must_use]
    pub fn without_kind(mut self, kind: GlobalKind) -> Self {
        self.entries.retain(|(_, _, k)| *k != kind);
        self
    }

    /// The recipe for `module.name`, if allowed.
    pub fn lookup(&self, module: &str, name: &str) -> Option<GlobalKind> {
        self.entries.iter().find(|(m, n, _)| m == module && n == name).map(|(_, _, k)| *k)
    }

    /// Iterates over the entries as `(module, name, kind)`.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str, GlobalKind)> {
        self.entries.iter().map(|(m, n, k)| (m.as_str(), n.as_str(), *k))
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the list allows nothing.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_list_resolves_both_numpy_spellings_and_nothing_dangerous() {
        let list = AllowList::default();
        assert_eq!(list.len(), DEFAULT_ALLOW_LIST.len());
        for module in ["numpy.core.multiarray", "numpy._core.multiarray"] {
            assert_eq!(list.lookup(module, "_reconstruct"), Some(GlobalKind::NdarrayReconstruct));
            assert_eq!(list.lookup(module, "scalar"), Some(GlobalKind::Scalar));
        }
        for (module, name) in [
            ("os", "system"),
            ("posix", "system"),
            ("builtins", "eval"),
            ("__builtin__", "eval"),
            ("builtins", "getattr"),
            ("subprocess", "Popen"),
            ("copyreg", "__newobj__"),
            ("numpy", "load"),
        ] {
            assert_eq!(list.lookup(module, name), None, "{module}.{name}");
        }
    }

    #[test]
    fn entries_are_unique() {
        for (i, a) in DEFAULT_ALLOW_LIST.iter().enumerate() {
            for b in &DEFAULT_ALLOW_LIST[i + 1..] {
                assert!(!(a.module == b.module && a.name == b.name), "{}.{}", a.module, a.name);
            }
        }
    }

    #[test]
    fn custom_lists_narrow_and_alias() {
        let list = AllowList::default().without_kind(GlobalKind::ChumpyCh);
        assert_eq!(list.lookup("chumpy.ch", "Ch"), None);
        let list = list.with("scipy.sparse._csc_new", "csc_matrix", GlobalKind::SparseCsc);
        assert_eq!(list.lookup("scipy.sparse._csc_new", "csc_matrix"), Some(GlobalKind::SparseCsc));
        let list = list.without("numpy", "dtype");
        assert_eq!(list.lookup("numpy", "dtype"), None);
        assert!(AllowList::empty().is_empty());
        assert_eq!(AllowList::empty().iter().count(), 0);
    }
}
