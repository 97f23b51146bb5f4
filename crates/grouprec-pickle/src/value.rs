//! The decoded value tree and its accessors.

use crate::{Dtype, NdArray, SparseMatrix};

/// A decoded pickle: plain Python data plus the few object types the allow-list rebuilds.
///
/// Python objects shared through the memo (the same list referenced twice) become
/// independent copies here; the decoder bounds the total size of such copies (see
/// [`DecodeOptions`](crate::DecodeOptions)).
///
/// Mapping from Python:
///
/// | Python | `Value` |
/// |---|---|
/// | `None`, `bool`, `float` | [`None`](Self::None), [`Bool`](Self::Bool), [`Float`](Self::Float) |
/// | `int` / `long` | [`Int`](Self::Int) (values outside `i64` are a decode error) |
/// | `str`, `unicode`, Python 2 `str` read as latin-1 | [`Str`](Self::Str) |
/// | `bytes`, `bytearray` | [`Bytes`](Self::Bytes) |
/// | `list`, `tuple` | [`List`](Self::List), [`Tuple`](Self::Tuple) |
/// | `dict`, `collections.OrderedDict` | [`Dict`](Self::Dict), in pickle order |
/// | `set`, `frozenset` | [`Set`](Self::Set), in pickle order |
/// | `numpy.ndarray` | [`Array`](Self::Array) |
/// | numpy scalar (`np.float32(1.5)`) | [`Scalar`](Self::Scalar) |
/// | `numpy.dtype` object | [`Dtype`](Self::Dtype) |
/// | `scipy.sparse.csc_matrix` / `csr_matrix` | [`Sparse`](Self::Sparse) |
/// | `chumpy.ch.Ch` | [`Chumpy`](Self::Chumpy) |
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// `True` / `False`.
    Bool(bool),
    /// An integer that fits in `i64`.
    Int(i64),
    /// A float.
    Float(f64),
    /// Text.
    Str(String),
    /// Binary data.
    Bytes(Vec<u8>),
    /// A list.
    List(Vec<Value>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A dict as `(key, value)` pairs in insertion order. Setting a `str`, `bytes`, `int`,
    /// `bool` or `None` key twice keeps one pair with the last value, as Python does.
    Dict(Vec<(Value, Value)>),
    /// A set or frozenset, elements in pickle order.
    Set(Vec<Value>),
    /// A numpy array.
    Array(NdArray),
    /// A numpy scalar, as a 0-d array (`shape` is empty, one element).
    Scalar(NdArray),
    /// A pickled `numpy.dtype` object.
    Dtype(Dtype),
    /// A scipy CSC or CSR matrix.
    Sparse(Box<SparseMatrix>),
    /// A `chumpy.ch.Ch`: the array in its `x` state entry (the rest of its state, chumpy's
    /// dependency bookkeeping, is dropped).
    Chumpy(NdArray),
}

impl Value {
    /// The pairs of a dict.
    pub fn as_dict(&self) -> Option<&[(Value, Value)]> {
        match self {
            Self::Dict(pairs) => Some(pairs),
            _ => None,
        }
    }

    /// The value under the `str` key `key` of a dict; `None` for a missing key or a
    /// non-dict. With duplicate keys (impossible in pickles Python writes) the last wins.
    pub fn get(&self, key: &str) -> Option<&Value> {
        self.as_dict()?.iter().rev().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v)
    }

    /// The items of a list or a tuple.
    pub fn as_list(&self) -> Option<&[Value]> {
        match self {
            Self::List(items) | Self::Tuple(items) => Some(items),
            _ => None,
        }
    }

    /// Text.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Self::Str(s) => Some(s),
            _ => None,
        }
    }

    /// Binary data.
    pub fn as_bytes(&self) -> Option<&[u8]> {
        match self {
            Self::Bytes(b) => Some(b),
            _ => None,
        }
    }

    /// A `bool` (Python's `True`/`False`, or a numpy `bool_` scalar).
    pub fn as_bool(&self) -> Option<bool> {
        match self {
            Self::Bool(b) => Some(*b),
            Self::Scalar(a) if a.dtype == Dtype::Bool => {
                Some(a.to_i64_vec_row_major().ok()?.first()? != &0)
            }
            _ => None,
        }
    }

    /// A number as `f64`: a float, an int (rounded beyond 2^53), or a numeric numpy scalar.
    /// `bool` is not a number here.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Self::Float(x) => Some(*x),
            Self::Int(i) => Some(*i as f64),
            Self::Scalar(a) if a.dtype != Dtype::Bool => {
                a.to_f64_vec_row_major().ok()?.first().copied()
            }
            _ => None,
        }
    }

    /// An integer: an int, or an integer numpy scalar within `i64` range. Floats are not
    /// converted.
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Self::Int(i) => Some(*i),
            Self::Scalar(a) if a.dtype != Dtype::Bool => {
                a.to_i64_vec_row_major().ok()?.first().copied()
            }
            _ => None,
        }
    }

    /// The array of an [`Array`](Self::Array), of a [`Chumpy`](Self::Chumpy) object, or of a
    /// numpy [`Scalar`](Self::Scalar) (0-d).
    pub fn as_array(&self) -> Option<&NdArray> {
        match self {
            Self::Array(a) | Self::Chumpy(a) | Self::Scalar(a) => Some(a),
            _ => None,
        }
    }

    /// A scipy sparse matrix.
    pub fn as_sparse(&self) -> Option<&SparseMatrix> {
        match self {
            Self::Sparse(m) => Some(m),
            _ => None,
        }
    }

    /// Whether this is `None`.
    pub fn is_none(&self) -> bool {
        matches!(self, Self::None)
    }

    /// A short description for error messages: `"dict"`, `"list of 3"`,
    /// `"ndarray float64 (6890, 3)"`, `"chumpy Ch ndarray float64 (6890, 3, 10)"`.
    pub fn type_name(&self) -> String {
        match self {
            Self::None => "None".to_owned(),
            Self::Bool(_) => "bool".to_owned(),
            Self::Int(_) => "int".to_owned(),
            Self::Float(_) => "float".to_owned(),
            Self::Str(_) => "str".to_owned(),
            Self::Bytes(b) => format!("bytes of {}", b.len()),
            Self::List(v) => format!("list of {}", v.len()),
            Self::Tuple(v) => format!("tuple of {}", v.len()),
            Self::Dict(_) => "dict".to_owned(),
            Self::Set(_) => "set".to_owned(),
            Self::Array(a) => a.type_name(),
            Self::Scalar(a) => format!("numpy {} scalar", a.dtype.name()),
            Self::Dtype(d) => format!("dtype {}", d.name()),
            Self::Sparse(m) => m.type_name(),
            Self::Chumpy(a) => format!("chumpy Ch {}", a.type_name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ArrayData;

    fn scalar(dtype: Dtype, data: ArrayData) -> Value {
        Value::Scalar(NdArray { dtype, shape: vec![], fortran_order: false, data })
    }

    #[test]
    fn accessors() {
        let dict = Value::Dict(vec![
            (Value::Str("a".into()), Value::Int(1)),
            (Value::Int(2), Value::Str("two".into())),
            (Value::Str("a".into()), Value::Float(1.5)),
        ]);
        assert_eq!(dict.get("a"), Some(&Value::Float(1.5)));
        assert_eq!(dict.get("b"), None);
        assert_eq!(dict.as_dict().map(<[_]>::len), Some(3));
        assert_eq!(Value::Int(3).get("a"), None);
        assert_eq!(Value::Int(3).as_f64(), Some(3.0));
        assert_eq!(Value::Float(3.5).as_i64(), None);
        assert_eq!(Value::Bool(true).as_f64(), None);
        assert_eq!(Value::Tuple(vec![Value::None]).as_list().map(<[_]>::len), Some(1));
        assert!(Value::None.is_none());
        assert_eq!(scalar(Dtype::F32, ArrayData::F32(vec![1.5])).as_f64(), Some(1.5));
        assert_eq!(scalar(Dtype::U8, ArrayData::U8(vec![7])).as_i64(), Some(7));
        assert_eq!(scalar(Dtype::Bool, ArrayData::Bool(vec![true])).as_bool(), Some(true));
        assert_eq!(scalar(Dtype::F64, ArrayData::F64(vec![1.5])).as_i64(), None);
        assert_eq!(
            scalar(Dtype::F64, ArrayData::F64(vec![1.5])).type_name(),
            "numpy float64 scalar"
        );
        assert_eq!(Value::List(vec![]).type_name(), "list of 0");
    }
}
