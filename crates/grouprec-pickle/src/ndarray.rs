//! numpy arrays rebuilt as typed Rust vectors: element types, byte-order handling, and
//! conversion to row-major `f64` / `f32` / `i64`.

use crate::PickleError;

/// The numpy element types this crate rebuilds.
///
/// Object (`'O'`), string (`'S'`, `'U'`), void/structured (`'V'`), complex, datetime and
/// subarray dtypes are refused while decoding, with an error naming the numpy type string.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dtype {
    /// `bool` (`'b1'`).
    Bool,
    /// `int8` (`'i1'`).
    I8,
    /// `int16` (`'i2'`).
    I16,
    /// `int32` (`'i4'`).
    I32,
    /// `int64` (`'i8'`).
    I64,
    /// `uint8` (`'u1'`).
    U8,
    /// `uint16` (`'u2'`).
    U16,
    /// `uint32` (`'u4'`).
    U32,
    /// `uint64` (`'u8'`).
    U64,
    /// `float16` (`'f2'`); stored widened to `f32` (exactly) in [`ArrayData::F32`].
    F16,
    /// `float32` (`'f4'`).
    F32,
    /// `float64` (`'f8'`).
    F64,
}

impl Dtype {
    /// Parses numpy's short type string (`"f8"`, `"u4"`, `"b1"`), as found in the arguments of
    /// a pickled `numpy.dtype(...)` call.
    pub fn from_typestr(typestr: &str) -> Option<Self> {
        Some(match typestr {
            "b1" => Self::Bool,
            "i1" => Self::I8,
            "i2" => Self::I16,
            "i4" => Self::I32,
            "i8" => Self::I64,
            "u1" => Self::U8,
            "u2" => Self::U16,
            "u4" => Self::U32,
            "u8" => Self::U64,
            "f2" => Self::F16,
            "f4" => Self::F32,
            "f8" => Self::F64,
            _ => return None,
        })
    }

    /// Bytes per element in the pickle.
    pub fn itemsize(self) -> usize {
        match self {
            Self::Bool | Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 | Self::F16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    /// numpy's name for the type (`"float64"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Bool => "bool",
            Self::I8 => "int8",
            Self::I16 => "int16",
            Self::I32 => "int32",
            Self::I64 => "int64",
            Self::U8 => "uint8",
            Self::U16 => "uint16",
            Self::U32 => "uint32",
            Self::U64 => "uint64",
            Self::F16 => "float16",
            Self::F32 => "float32",
            Self::F64 => "float64",
        }
    }

    /// Whether this is a floating-point type.
    pub fn is_float(self) -> bool {
        matches!(self, Self::F16 | Self::F32 | Self::F64)
    }

    /// Decodes `bytes` (a whole number of elements, `big_endian` or little-endian) into the
    /// storage vector for this type.
    pub(crate) fn decode(self, bytes: &[u8], big_endian: bool) -> ArrayData {
        match self {
            Self::Bool => ArrayData::Bool(bytes.iter().map(|&b| b != 0).collect()),
            Self::I8 => ArrayData::I8(bytes.iter().map(|&b| b as i8).collect()),
            Self::U8 => ArrayData::U8(bytes.to_vec()),
            Self::I16 => ArrayData::I16(decode_items(bytes, big_endian, i16::from_le_bytes)),
            Self::U16 => ArrayData::U16(decode_items(bytes, big_endian, u16::from_le_bytes)),
            Self::I32 => ArrayData::I32(decode_items(bytes, big_endian, i32::from_le_bytes)),
            Self::U32 => ArrayData::U32(decode_items(bytes, big_endian, u32::from_le_bytes)),
            Self::I64 => ArrayData::I64(decode_items(bytes, big_endian, i64::from_le_bytes)),
            Self::U64 => ArrayData::U64(decode_items(bytes, big_endian, u64::from_le_bytes)),
            Self::F16 => ArrayData::F32(decode_items(bytes, big_endian, |b| {
                f16_to_f32(u16::from_le_bytes(b))
            })),
            Self::F32 => ArrayData::F32(decode_items(bytes, big_endian, f32::from_le_bytes)),
            Self::F64 => ArrayData::F64(decode_items(bytes, big_endian, f64::from_le_bytes)),
        }
    }

    /// Bytes per element once decoded (`float16` widens to 4).
    pub(crate) fn storage_size(self) -> usize {
        match self {
            Self::Bool => std::mem::size_of::<bool>(),
            Self::F16 => 4,
            other => other.itemsize(),
        }
    }
}

/// Splits `bytes` into `N`-byte items, reverses each when big-endian, and decodes it as
/// little-endian with `f`. A trailing partial item (never present: callers check the length)
/// is ignored.
fn decode_items<const N: usize, T>(
    bytes: &[u8],
    big_endian: bool,
    f: impl Fn([u8; N]) -> T,
) -> Vec<T> {
    bytes
        .chunks_exact(N)
        .map(|chunk| {
            let mut item = [0u8; N];
            item.copy_from_slice(chunk);
            if big_endian {
                item.reverse();
            }
            f(item)
        })
        .collect()
}

/// IEEE-754 half to single precision; exact (every half is a single).
pub(crate) fn f16_to_f32(half: u16) -> f32 {
    let sign = if half & 0x8000 != 0 { -1.0f32 } else { 1.0 };
    let sign_bit = u32::from(half & 0x8000) << 16;
    let exponent = u32::from((half >> 10) & 0x1f);
    let mantissa = u32::from(half & 0x3ff);
    match exponent {
        // Zero and subnormals: mantissa * 2^-24, exact in f32.
        0 => sign * (mantissa as f32) * (1.0 / 16_777_216.0),
        // Infinities and NaNs (payload kept).
        0x1f => f32::from_bits(sign_bit | 0x7f80_0000 | (mantissa << 13)),
        // Normal numbers: rebias the exponent from 15 to 127.
        _ => f32::from_bits(sign_bit | ((exponent + 112) << 23) | (mantissa << 13)),
    }
}

/// Element storage of an [`NdArray`], in the array's memory order (see
/// [`NdArray::fortran_order`]).
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    /// `bool`.
    Bool(Vec<bool>),
    /// `int8`.
    I8(Vec<i8>),
    /// `int16`.
    I16(Vec<i16>),
    /// `int32`.
    I32(Vec<i32>),
    /// `int64`.
    I64(Vec<i64>),
    /// `uint8`.
    U8(Vec<u8>),
    /// `uint16`.
    U16(Vec<u16>),
    /// `uint32`.
    U32(Vec<u32>),
    /// `uint64`.
    U64(Vec<u64>),
    /// `float32`, and `float16` widened.
    F32(Vec<f32>),
    /// `float64`.
    F64(Vec<f64>),
}

impl ArrayData {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            Self::Bool(v) => v.len(),
            Self::I8(v) => v.len(),
            Self::I16(v) => v.len(),
            Self::I32(v) => v.len(),
            Self::I64(v) => v.len(),
            Self::U8(v) => v.len(),
            Self::U16(v) => v.len(),
            Self::U32(v) => v.len(),
            Self::U64(v) => v.len(),
            Self::F32(v) => v.len(),
            Self::F64(v) => v.len(),
        }
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether this storage variant is the one [`Dtype`] `dtype` decodes into.
    pub fn matches(&self, dtype: Dtype) -> bool {
        matches!(
            (self, dtype),
            (Self::Bool(_), Dtype::Bool)
                | (Self::I8(_), Dtype::I8)
                | (Self::I16(_), Dtype::I16)
                | (Self::I32(_), Dtype::I32)
                | (Self::I64(_), Dtype::I64)
                | (Self::U8(_), Dtype::U8)
                | (Self::U16(_), Dtype::U16)
                | (Self::U32(_), Dtype::U32)
                | (Self::U64(_), Dtype::U64)
                | (Self::F32(_), Dtype::F32 | Dtype::F16)
                | (Self::F64(_), Dtype::F64)
        )
    }

    /// Every element as `f64`, in storage order (`int64`/`uint64` beyond 2^53 round).
    fn to_f64(&self) -> Vec<f64> {
        match self {
            Self::Bool(v) => v.iter().map(|&x| f64::from(u8::from(x))).collect(),
            Self::I8(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::I16(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::I32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::I64(v) => v.iter().map(|&x| x as f64).collect(),
            Self::U8(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::U16(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::U32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::U64(v) => v.iter().map(|&x| x as f64).collect(),
            Self::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::F64(v) => v.clone(),
        }
    }

    /// Every element as `f32`, in storage order (rounding to nearest).
    fn to_f32(&self) -> Vec<f32> {
        match self {
            Self::F32(v) => v.clone(),
            Self::F64(v) => v.iter().map(|&x| x as f32).collect(),
            other => other.to_f64().into_iter().map(|x| x as f32).collect(),
        }
    }

    /// Every element as `i64`, in storage order; `None` for floats and for `uint64` values
    /// above `i64::MAX`.
    fn to_i64(&self) -> Option<Vec<i64>> {
        Some(match self {
            Self::Bool(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::I8(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::I16(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::I32(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::I64(v) => v.clone(),
            Self::U8(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::U16(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::U32(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Self::U64(v) => v.iter().map(|&x| i64::try_from(x).ok()).collect::<Option<_>>()?,
            Self::F32(_) | Self::F64(_) => return None,
        })
    }
}

/// A numpy array: element type, shape, memory order and typed elements.
///
/// Arrays decoded from a pickle always satisfy `data.len() == shape.iter().product()` and
/// `data.matches(dtype)`; since the fields are public, the conversions re-check this and
/// return [`PickleError::Malformed`] for a hand-assembled inconsistent array instead of
/// panicking.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// Element type as pickled (byte order is consumed while decoding: `data` is native).
    pub dtype: Dtype,
    /// Dimensions; empty for a 0-d array or numpy scalar.
    pub shape: Vec<usize>,
    /// `true` when `data` is in column-major (Fortran) order, as numpy pickles
    /// Fortran-contiguous arrays; the `to_*_row_major` conversions undo it.
    pub fortran_order: bool,
    /// The elements in memory order.
    pub data: ArrayData,
}

impl NdArray {
    /// Decodes an array from its raw pickled bytes, checking that their number is exactly
    /// `product(shape) * itemsize`.
    pub(crate) fn from_raw(
        dtype: Dtype,
        big_endian: bool,
        shape: Vec<usize>,
        fortran_order: bool,
        bytes: &[u8],
    ) -> Result<Self, String> {
        let count = element_count(&shape)
            .ok_or_else(|| format!("array shape {} overflows", format_shape(&shape)))?;
        let expected = count.checked_mul(dtype.itemsize());
        if expected != Some(bytes.len()) {
            return Err(format!(
                "array of shape {} and dtype {} needs {} bytes of data, the pickle gives {}",
                format_shape(&shape),
                dtype.name(),
                expected.map_or_else(|| "more than 2^64".to_owned(), |n| n.to_string()),
                bytes.len()
            ));
        }
        let data = dtype.decode(bytes, big_endian);
        Ok(Self { dtype, shape, fortran_order, data })
    }

    /// Number of elements (the product of the shape; 1 for a 0-d array).
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Dimensions.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of dimensions.
    pub fn ndim(&self) -> usize {
        self.shape.len()
    }

    /// `"ndarray float64 (6890, 3)"`, for error messages.
    pub fn type_name(&self) -> String {
        format!("ndarray {} {}", self.dtype.name(), format_shape(&self.shape))
    }

    /// The elements as a slice when they are `float64` and already row-major (no copy).
    pub fn as_f64_row_major(&self) -> Option<&[f64]> {
        match &self.data {
            ArrayData::F64(v) if !self.needs_reorder() => Some(v),
            _ => None,
        }
    }

    /// Every element as `f64`, row-major (C order) whatever the memory order. Integers
    /// convert exactly up to 2^53, `bool` gives 0/1.
    pub fn to_f64_vec_row_major(&self) -> Result<Vec<f64>, PickleError> {
        self.check()?;
        Ok(self.row_major(self.data.to_f64()))
    }

    /// Every element as `f32`, row-major (C order), rounding `float64` to nearest.
    pub fn to_f32_vec_row_major(&self) -> Result<Vec<f32>, PickleError> {
        self.check()?;
        Ok(self.row_major(self.data.to_f32()))
    }

    /// Every element as `i64`, row-major. Only integer and `bool` arrays convert; a float
    /// array or a `uint64` element above `i64::MAX` is a [`PickleError::TypeMismatch`].
    pub fn to_i64_vec_row_major(&self) -> Result<Vec<i64>, PickleError> {
        self.check()?;
        let values = self.data.to_i64().ok_or_else(|| PickleError::TypeMismatch {
            expected: "an integer array with values in the i64 range",
            found: self.type_name(),
        })?;
        Ok(self.row_major(values))
    }

    /// Verifies the invariants the decoder guarantees (see the type documentation).
    pub fn check(&self) -> Result<(), PickleError> {
        if !self.data.matches(self.dtype) {
            return Err(PickleError::Malformed(format!(
                "{} holds elements of another type",
                self.type_name()
            )));
        }
        if element_count(&self.shape) != Some(self.data.len()) {
            return Err(PickleError::Malformed(format!(
                "{} holds {} elements",
                self.type_name(),
                self.data.len()
            )));
        }
        Ok(())
    }

    fn needs_reorder(&self) -> bool {
        self.fortran_order && self.shape.iter().filter(|&&d| d > 1).count() > 1
    }

    fn row_major<T: Copy>(&self, values: Vec<T>) -> Vec<T> {
        if self.needs_reorder() { fortran_to_row_major(&values, &self.shape) } else { values }
    }
}

/// Product of the dimensions, `None` on overflow.
pub(crate) fn element_count(shape: &[usize]) -> Option<usize> {
    shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d))
}

/// Python's tuple spelling of a shape: `()`, `(3,)`, `(2, 3)`.
pub(crate) fn format_shape(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_owned(),
        [d] => format!("({d},)"),
        _ => {
            let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
            format!("({})", dims.join(", "))
        }
    }
}

/// Reorders column-major `src` of `shape` into row-major order.
///
/// Callers guarantee `src.len() == product(shape)`, so the running offset stays in bounds.
fn fortran_to_row_major<T: Copy>(src: &[T], shape: &[usize]) -> Vec<T> {
    let count = src.len();
    if count == 0 || shape.is_empty() {
        return src.to_vec();
    }
    // Column-major strides in elements: axis 0 is contiguous.
    let mut strides = Vec::with_capacity(shape.len());
    let mut stride = 1usize;
    for &dim in shape {
        strides.push(stride);
        stride *= dim;
    }
    let last = shape.len() - 1;
    let mut index = vec![0usize; shape.len()];
    let mut offset = 0usize;
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(src[offset]);
        // Advance the row-major odometer (last axis fastest), tracking the source offset.
        let mut axis = last;
        loop {
            index[axis] += 1;
            offset += strides[axis];
            if index[axis] < shape[axis] {
                break;
            }
            offset -= strides[axis] * shape[axis];
            index[axis] = 0;
            if axis == 0 {
                break;
            }
            axis -= 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn half_precision_conversion_is_exact() {
        assert_eq!(f16_to_f32(0x0000), 0.0);
        assert!(f16_to_f32(0x8000).is_sign_negative());
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert_eq!(f16_to_f32(0x03ff), 1023.0 * 2f32.powi(-24));
        assert_eq!(f16_to_f32(0x3555), 0.333_251_95);
        assert_eq!(f16_to_f32(0x7c00), f32::INFINITY);
        assert_eq!(f16_to_f32(0xfc00), f32::NEG_INFINITY);
        assert!(f16_to_f32(0x7e00).is_nan());
    }

    #[test]
    fn fortran_order_is_transposed_for_every_rank() {
        // numpy: np.arange(6).reshape(2, 3, order='F') has memory [0..6) and rows
        // [[0, 2, 4], [1, 3, 5]].
        assert_eq!(fortran_to_row_major(&[0, 1, 2, 3, 4, 5], &[2, 3]), vec![0, 2, 4, 1, 3, 5]);
        // np.arange(24).reshape(2, 3, 4, order='F').ravel() (row-major read-out).
        let src: Vec<i32> = (0..24).collect();
        let expected = vec![
            0, 6, 12, 18, 2, 8, 14, 20, 4, 10, 16, 22, 1, 7, 13, 19, 3, 9, 15, 21, 5, 11, 17, 23,
        ];
        assert_eq!(fortran_to_row_major(&src, &[2, 3, 4]), expected);
        assert_eq!(fortran_to_row_major(&[1, 2, 3], &[3]), vec![1, 2, 3]);
        assert_eq!(fortran_to_row_major::<i32>(&[], &[0, 3]), Vec::<i32>::new());
    }

    #[test]
    fn byte_count_must_match_shape() {
        let err = NdArray::from_raw(Dtype::F64, false, vec![2], false, &[0; 15]).unwrap_err();
        assert!(err.contains("needs 16 bytes"), "{err}");
        let err =
            NdArray::from_raw(Dtype::F64, false, vec![usize::MAX, 2], false, &[]).unwrap_err();
        assert!(err.contains("overflows"), "{err}");
        let a = NdArray::from_raw(Dtype::I16, true, vec![2], false, &[0, 1, 1, 0]).unwrap();
        assert_eq!(a.data, ArrayData::I16(vec![1, 256]));
    }

    #[test]
    fn conversions_check_hand_built_arrays() {
        let bad = NdArray {
            dtype: Dtype::F64,
            shape: vec![2, 2],
            fortran_order: true,
            data: ArrayData::F64(vec![1.0]),
        };
        assert!(matches!(bad.to_f64_vec_row_major(), Err(PickleError::Malformed(_))));
        let wrong_type = NdArray { data: ArrayData::I8(vec![1; 4]), ..bad.clone() };
        assert!(wrong_type.to_f32_vec_row_major().is_err());
        let floats = NdArray { data: ArrayData::F64(vec![1.0; 4]), ..bad };
        assert!(matches!(floats.to_i64_vec_row_major(), Err(PickleError::TypeMismatch { .. })));
        let big = NdArray {
            dtype: Dtype::U64,
            shape: vec![1],
            fortran_order: false,
            data: ArrayData::U64(vec![u64::MAX]),
        };
        assert!(big.to_i64_vec_row_major().is_err());
        assert_eq!(big.to_f64_vec_row_major().unwrap(), vec![u64::MAX as f64]);
    }

    #[test]
    fn shapes_print_like_python_tuples() {
        assert_eq!(format_shape(&[]), "()");
        assert_eq!(format_shape(&[3]), "(3,)");
        assert_eq!(format_shape(&[6890, 3]), "(6890, 3)");
    }
}
