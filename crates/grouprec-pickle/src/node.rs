//! The machine's object graph: every Python object the pickle creates is one [`Node`] in an
//! arena, and the stack, the memo and containers hold arena indices.
//!
//! Indices give Python's reference semantics for free: a memo GET pushes the same object, so
//! when BUILD later fills an object (numpy's `_reconstruct` placeholder, a scipy matrix), every
//! reference sees the filled object, and nothing is copied until the final conversion to
//! [`Value`](crate::Value)s.

use std::borrow::Cow;
use std::collections::HashMap;

use crate::allow::GlobalKind;
use crate::ndarray::{Dtype, NdArray};
use crate::text;

/// Index of a node in the arena.
pub(crate) type Id = usize;

/// One Python object.
#[derive(Debug, Clone)]
pub(crate) enum Node {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    /// Text from a unicode opcode.
    Str(String),
    /// A Python 2 `str` (STRING, BINSTRING, SHORT_BINSTRING): raw bytes that read as latin-1
    /// text (Python 3's `encoding='latin1'`), but serve directly as array data.
    Latin1(Vec<u8>),
    /// `bytes` / `bytearray`.
    Bytes(Vec<u8>),
    /// `_codecs.encode(text, 'latin1')` of the text node it names, computed only when used
    /// (array data is decoded straight from the text, and the call itself costs nothing).
    EncodedStr(Id),
    List(Vec<Id>),
    Tuple(Vec<Id>),
    Dict(Box<DictNode>),
    Set(Vec<Id>),
    /// An allow-listed global, with its `module.name` for messages.
    Global {
        kind: GlobalKind,
        name: Box<str>,
    },
    /// A `numpy.dtype` object.
    Dtype(DtypeNode),
    Array(Box<NdArray>),
    /// A numpy scalar: a 0-d array.
    Scalar(Box<NdArray>),
    /// `_reconstruct(ndarray, ...)` before the BUILD that gives it its state.
    PendingArray,
    /// An instance of an allow-listed class (scipy matrix, chumpy `Ch`) and the state its
    /// BUILD gave it, turned into a value at the end.
    Object {
        kind: GlobalKind,
        state: Option<Id>,
    },
    /// Moved out during the final conversion.
    Taken,
}

/// A `numpy.dtype`: the element type (or the numpy type string it does not support, kept
/// for the error message if an array uses it) and the byte order its BUILD set.
#[derive(Debug, Clone)]
pub(crate) struct DtypeNode {
    pub(crate) elem: Result<Dtype, Box<str>>,
    pub(crate) big_endian: bool,
}

impl DtypeNode {
    pub(crate) fn parse(typestr: &str) -> Self {
        Self { elem: Dtype::from_typestr(typestr).ok_or_else(|| typestr.into()), big_endian: false }
    }
}

/// A dict: pairs in insertion order, plus an index over the keys that can repeat (see
/// [`KeyRef`]) so that setting a key twice replaces its value, as in Python.
#[derive(Debug, Clone, Default)]
pub(crate) struct DictNode {
    pub(crate) entries: Vec<(Id, Id)>,
    /// Hash of a key's [`KeyRef`] → position in `entries`.
    pub(crate) index: HashMap<u64, usize>,
}

/// Longest key payload that is deduplicated; longer keys (never seen in real data) are
/// appended as they come, which bounds the hashing work per SETITEM.
const MAX_INDEXED_KEY: usize = 256;

/// The content of a dict key, normalized like Python's `==` for the key types that occur
/// (`1`, `True` and `1.0` are the same key; a Python 2 `str` equals the same text).
#[derive(Debug, PartialEq, Eq, Hash)]
pub(crate) enum KeyRef<'a> {
    None,
    Int(i64),
    Text(Cow<'a, str>),
    Bytes(&'a [u8]),
}

impl<'a> KeyRef<'a> {
    /// The key content of `arena[id]`, if it is a (short) hashable primitive.
    pub(crate) fn of(arena: &'a [Node], id: Id) -> Option<Self> {
        Some(match arena.get(id)? {
            Node::None => Self::None,
            Node::Bool(b) => Self::Int(i64::from(*b)),
            Node::Int(i) => Self::Int(*i),
            Node::Float(f) if f.fract() == 0.0 && f.abs() < 9.2e18 => Self::Int(*f as i64),
            Node::Str(s) if s.len() <= MAX_INDEXED_KEY => Self::Text(Cow::Borrowed(s)),
            Node::Latin1(b) if b.len() <= MAX_INDEXED_KEY => {
                Self::Text(Cow::Owned(text::latin1_to_string(b)))
            }
            Node::Bytes(b) if b.len() <= MAX_INDEXED_KEY => Self::Bytes(b),
            _ => return None,
        })
    }
}

impl Node {
    /// What the node is, for error messages.
    pub(crate) fn describe(&self) -> String {
        match self {
            Self::None => "None".to_owned(),
            Self::Bool(_) => "bool".to_owned(),
            Self::Int(_) => "int".to_owned(),
            Self::Float(_) => "float".to_owned(),
            Self::Str(_) | Self::Latin1(_) => "str".to_owned(),
            Self::Bytes(_) | Self::EncodedStr(_) => "bytes".to_owned(),
            Self::List(_) => "list".to_owned(),
            Self::Tuple(_) => "tuple".to_owned(),
            Self::Dict(_) => "dict".to_owned(),
            Self::Set(_) => "set".to_owned(),
            Self::Global { name, .. } => format!("global {name}"),
            Self::Dtype(_) => "numpy dtype".to_owned(),
            Self::Array(a) => a.type_name(),
            Self::Scalar(_) => "numpy scalar".to_owned(),
            Self::PendingArray => "numpy array without state".to_owned(),
            Self::Object { kind, .. } => format!("{} object", kind.describe()),
            Self::Taken => "consumed value".to_owned(),
        }
    }

    /// Calls `f` on every node this one refers to, with multiplicity.
    pub(crate) fn for_each_child(&self, mut f: impl FnMut(Id)) {
        match self {
            Self::List(items) | Self::Tuple(items) | Self::Set(items) => {
                items.iter().for_each(|&c| f(c))
            }
            Self::Dict(dict) => {
                for &(k, v) in &dict.entries {
                    f(k);
                    f(v);
                }
            }
            Self::EncodedStr(src) => f(*src),
            Self::Object { state: Some(state), .. } => f(*state),
            _ => {}
        }
    }
}

/// Text of a `str` node (unicode or Python 2 latin-1).
pub(crate) fn text_of(arena: &[Node], id: Id) -> Option<Cow<'_, str>> {
    match arena.get(id)? {
        Node::Str(s) => Some(Cow::Borrowed(s)),
        Node::Latin1(b) => Some(Cow::Owned(text::latin1_to_string(b))),
        _ => None,
    }
}

/// Value of an `int` or `bool` node.
pub(crate) fn int_of(arena: &[Node], id: Id) -> Option<i64> {
    match arena.get(id)? {
        Node::Int(i) => Some(*i),
        Node::Bool(b) => Some(i64::from(*b)),
        _ => None,
    }
}

/// Description of `arena[id]` for error messages.
pub(crate) fn describe(arena: &[Node], id: Id) -> String {
    arena.get(id).map_or_else(|| "nothing".to_owned(), Node::describe)
}
