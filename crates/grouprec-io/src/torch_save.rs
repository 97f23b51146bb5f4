//! `torch.save` written natively: the zip format PyTorch ≥ 1.6 writes by default and the legacy
//! format of `_use_new_zipfile_serialization=False`, for state dicts and the dictionaries that
//! wrap them (`{'model': sd, 'epoch': 3}`).
//!
//! Used to export weights PyTorch loads with `torch.load(..., weights_only=True)` and, in the
//! tests, to write every checkpoint layout people share without Python at test time. Only what
//! a checkpoint holds is supported: dictionaries (plain and `OrderedDict`), contiguous
//! little-endian tensors, ints, floats, strings, booleans and `None`.
//!
//! What PyTorch writes, and this module too (pickle protocol 2, through
//! [`grouprec_pickle::write`] without a memo):
//! * a tensor is `torch._utils._rebuild_tensor_v2(storage, offset, size, stride,
//!   requires_grad, OrderedDict())` whose storage is a persistent id
//!   `('storage', torch.FloatStorage, key, 'cpu', numel)` (zip) or
//!   `('storage', torch.FloatStorage, key, 'cpu', numel, None)` (legacy);
//! * zip: `archive/data.pkl`, `archive/byteorder`, `archive/data/<key>` (stored, 64-byte
//!   aligned as PyTorch aligns them), `archive/version`;
//! * legacy: five pickles back to back (magic number, protocol version 1001, `sys_info`, the
//!   object, the sorted storage keys), then per storage its element count as int64 and its bytes.

use std::io::{Cursor, Write};
use std::path::Path;

use grouprec_pickle::write::{self as pickle, Memo, Py, Reduce};

use crate::atomic::{AtomicWriteError, write_atomic};

/// Element type of a tensor, with the storage class PyTorch names it by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `torch.float32`.
    F32,
    /// `torch.float64`.
    F64,
    /// `torch.float16`.
    F16,
    /// `torch.bfloat16`.
    BF16,
    /// `torch.int64` (BatchNorm's `num_batches_tracked`).
    I64,
    /// `torch.int32`.
    I32,
    /// `torch.uint8`.
    U8,
    /// `torch.bool`.
    Bool,
}

impl Dtype {
    /// Bytes per element.
    pub const fn size(self) -> usize {
        match self {
            Self::F64 | Self::I64 => 8,
            Self::F32 | Self::I32 => 4,
            Self::F16 | Self::BF16 => 2,
            Self::U8 | Self::Bool => 1,
        }
    }

    /// The legacy storage class `torch.<name>` the pickle refers to.
    const fn storage_class(self) -> &'static str {
        match self {
            Self::F32 => "FloatStorage",
            Self::F64 => "DoubleStorage",
            Self::F16 => "HalfStorage",
            Self::BF16 => "BFloat16Storage",
            Self::I64 => "LongStorage",
            Self::I32 => "IntStorage",
            Self::U8 => "ByteStorage",
            Self::Bool => "BoolStorage",
        }
    }
}

/// A contiguous tensor: row-major little-endian bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Element type.
    pub dtype: Dtype,
    /// Shape (`[]` for a scalar such as `num_batches_tracked`).
    pub shape: Vec<usize>,
    /// `shape.iter().product() * dtype.size()` bytes.
    pub data: Vec<u8>,
}

impl Tensor {
    /// An `f32` tensor.
    pub fn f32(shape: Vec<usize>, values: &[f32]) -> Self {
        Self {
            dtype: Dtype::F32,
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// An `int64` tensor.
    pub fn i64(shape: Vec<usize>, values: &[i64]) -> Self {
        Self {
            dtype: Dtype::I64,
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// A value of the object `torch.save` is given.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A tensor.
    Tensor(Tensor),
    /// `collections.OrderedDict` (what `state_dict()` returns), in insertion order.
    OrderedDict(Vec<(String, Value)>),
    /// A plain `dict`, in insertion order.
    Dict(Vec<(String, Value)>),
    /// `int`.
    Int(i64),
    /// `float`.
    Float(f64),
    /// `str`.
    Str(String),
    /// `bool`.
    Bool(bool),
    /// `None`.
    None,
}

/// Which of PyTorch's two containers to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TorchFormat {
    /// The zip archive (PyTorch's default since 1.6).
    Zip,
    /// `_use_new_zipfile_serialization=False`.
    Legacy,
}

/// Why a checkpoint could not be written.
#[derive(Debug, thiserror::Error)]
pub enum TorchSaveError {
    /// A tensor's byte count does not match its shape and dtype.
    #[error("tensor `{key}`: {bytes} bytes for shape {shape:?} of {dtype:?}")]
    BadTensor {
        /// Dotted key of the tensor.
        key: String,
        /// Its shape.
        shape: Vec<usize>,
        /// Its dtype.
        dtype: Dtype,
        /// Bytes given.
        bytes: usize,
    },
    /// The zip container failed.
    #[error("zip container: {0}")]
    Zip(String),
    /// A string too long for the pickle.
    #[error(transparent)]
    Pickle(#[from] pickle::WriteError),
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
}

/// `torch.save(value, path)` in `format`, written atomically.
pub fn save(path: &Path, value: &Value, format: TorchFormat) -> Result<(), TorchSaveError> {
    let bytes = to_bytes(value, format)?;
    write_atomic(path, &bytes)?;
    Ok(())
}

/// The bytes `torch.save(value, f)` writes in `format`.
pub fn to_bytes(value: &Value, format: TorchFormat) -> Result<Vec<u8>, TorchSaveError> {
    let (object, storages) = object_pickle(value, format)?;
    match format {
        TorchFormat::Zip => zip_container(&object, &storages),
        TorchFormat::Legacy => legacy_container(&object, &storages),
    }
}

/// `torch.serialization.MAGIC_NUMBER` (legacy header).
const LEGACY_MAGIC: i128 = 0x1950a86a20f9469cfc6c;
/// `torch.serialization.PROTOCOL_VERSION`.
const LEGACY_PROTOCOL: i64 = 1001;

/// The pickle of the object (`data.pkl` of the zip) and its tensors in storage-key order
/// (`"0"`, `"1"`, …).
pub(crate) fn object_pickle(
    value: &Value,
    format: TorchFormat,
) -> Result<(Vec<u8>, Vec<&Tensor>), TorchSaveError> {
    let mut storages = Vec::new();
    let object = to_py(value, "", format, &mut storages)?;
    Ok((pickle::to_bytes(&object, Memo::Off)?, storages))
}

fn ordered_dict(items: Vec<(Py, Py)>) -> Py {
    Reduce::call(Py::global("collections", "OrderedDict"), vec![]).with_dict_items(items).into_py()
}

fn to_py<'a>(
    value: &'a Value,
    key: &str,
    format: TorchFormat,
    storages: &mut Vec<&'a Tensor>,
) -> Result<Py, TorchSaveError> {
    let mut items = |items: &'a [(String, Value)]| {
        items
            .iter()
            .map(|(k, v)| {
                let path = if key.is_empty() { k.clone() } else { format!("{key}.{k}") };
                Ok((Py::str(k), to_py(v, &path, format, storages)?))
            })
            .collect::<Result<Vec<_>, TorchSaveError>>()
    };
    Ok(match value {
        Value::Tensor(t) => tensor(t, key, format, storages)?,
        Value::OrderedDict(entries) => ordered_dict(items(entries)?),
        Value::Dict(entries) => Py::Dict(items(entries)?),
        Value::Int(i) => Py::Int(*i),
        Value::Float(f) => Py::Float(*f),
        Value::Str(s) => Py::str(s),
        Value::Bool(b) => Py::Bool(*b),
        Value::None => Py::None,
    })
}

/// `torch._utils._rebuild_tensor_v2(storage, 0, size, stride, False, OrderedDict())`, the
/// storage by persistent id.
fn tensor<'a>(
    t: &'a Tensor,
    key: &str,
    format: TorchFormat,
    storages: &mut Vec<&'a Tensor>,
) -> Result<Py, TorchSaveError> {
    let numel = t.numel();
    if numel.checked_mul(t.dtype.size()) != Some(t.data.len()) {
        return Err(TorchSaveError::BadTensor {
            key: key.to_owned(),
            shape: t.shape.clone(),
            dtype: t.dtype,
            bytes: t.data.len(),
        });
    }
    let storage_key = storages.len().to_string();
    storages.push(t);
    let mut pid = vec![
        Py::str("storage"),
        Py::global("torch", t.dtype.storage_class()),
        Py::Str(storage_key),
        Py::str("cpu"),
        Py::Int(numel as i64),
    ];
    if format == TorchFormat::Legacy {
        pid.push(Py::None); // view_metadata
    }
    let mut strides = vec![1usize; t.shape.len()];
    for i in (0..t.shape.len().saturating_sub(1)).rev() {
        strides[i] = strides[i + 1] * t.shape[i + 1];
    }
    let dims = |d: &[usize]| Py::Tuple(d.iter().map(|&n| Py::Int(n as i64)).collect());
    let args = vec![
        Py::PersistentId(Box::new(Py::Tuple(pid))),
        Py::Int(0), // storage offset
        dims(&t.shape),
        dims(&strides),
        Py::Bool(false),      // requires_grad
        ordered_dict(vec![]), // backward hooks
    ];
    Ok(Reduce::call(Py::global("torch._utils", "_rebuild_tensor_v2"), args).into_py())
}

fn zip_container(object: &[u8], storages: &[&Tensor]) -> Result<Vec<u8>, TorchSaveError> {
    use zip::write::SimpleFileOptions;
    let zip_error = |e: zip::result::ZipError| TorchSaveError::Zip(e.to_string());
    let io_error = |e: std::io::Error| TorchSaveError::Zip(e.to_string());
    let stored = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .last_modified_time(zip::DateTime::default());
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    zip.start_file("archive/data.pkl", stored).map_err(zip_error)?;
    zip.write_all(object).map_err(io_error)?;
    zip.start_file("archive/byteorder", stored).map_err(zip_error)?;
    zip.write_all(b"little").map_err(io_error)?;
    for (i, t) in storages.iter().enumerate() {
        // PyTorch aligns every storage record to 64 bytes (mmap-able loads).
        zip.start_file(format!("archive/data/{i}"), stored.with_alignment(64))
            .map_err(zip_error)?;
        zip.write_all(&t.data).map_err(io_error)?;
    }
    zip.start_file("archive/version", stored).map_err(zip_error)?;
    zip.write_all(b"3\n").map_err(io_error)?;
    Ok(zip.finish().map_err(zip_error)?.into_inner())
}

fn legacy_container(object: &[u8], storages: &[&Tensor]) -> Result<Vec<u8>, TorchSaveError> {
    // Five pickles back to back, as `torch.save` dumps them.
    let sys_info = Py::Dict(vec![
        (Py::str("protocol_version"), Py::Int(LEGACY_PROTOCOL)),
        (Py::str("little_endian"), Py::Bool(true)),
        (
            Py::str("type_sizes"),
            Py::Dict(vec![
                (Py::str("short"), Py::Int(2)),
                (Py::str("int"), Py::Int(4)),
                (Py::str("long"), Py::Int(4)),
            ]),
        ),
    ]);
    let mut out = Vec::new();
    for header in [Py::BigInt(LEGACY_MAGIC), Py::Int(LEGACY_PROTOCOL), sys_info] {
        out.extend(pickle::to_bytes(&header, Memo::Off)?);
    }
    out.extend_from_slice(object);
    // Storage keys, sorted as strings as PyTorch sorts them ("10" before "2").
    let mut order: Vec<usize> = (0..storages.len()).collect();
    order.sort_by_key(|i| i.to_string());
    let keys = Py::List(order.iter().map(|i| Py::Str(i.to_string())).collect());
    out.extend(pickle::to_bytes(&keys, Memo::Off)?);
    // Then the storages in that order: element count, then bytes.
    for &i in &order {
        let t = storages[i];
        out.extend_from_slice(&(t.numel() as i64).to_le_bytes());
        out.extend_from_slice(&t.data);
    }
    Ok(out)
}
