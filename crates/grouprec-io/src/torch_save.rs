//! `torch.save` written natively: the zip format PyTorch ≥ 1.6 writes by default and the legacy
//! format of `_use_new_zipfile_serialization=False`, for state dicts and the dictionaries that
//! wrap them (`{'model': sd, 'epoch': 3}`).
//!
//! Used to export weights PyTorch loads with `torch.load(..., weights_only=True)` and, in the
//! tests, to write every checkpoint layout people share without Python at test time. Only what
//! a checkpoint holds is supported: dictionaries (plain and `OrderedDict`), contiguous
//! little-endian tensors, ints, floats, strings, booleans and `None`.
//!
//! What PyTorch writes, and this module too (pickle protocol 2):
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
    let mut pickler = Pickler { out: Vec::new(), storages: Vec::new(), format };
    pickler.out.extend_from_slice(&[PROTO, 2]);
    pickler.value(value, "")?;
    pickler.out.push(STOP);
    let Pickler { out: object, storages, .. } = pickler;
    match format {
        TorchFormat::Zip => zip_container(&object, &storages),
        TorchFormat::Legacy => Ok(legacy_container(&object, &storages)),
    }
}

// Pickle opcodes (protocol 2) used here.
const PROTO: u8 = 0x80;
const STOP: u8 = b'.';
const MARK: u8 = b'(';
const EMPTY_DICT: u8 = b'}';
const EMPTY_LIST: u8 = b']';
const EMPTY_TUPLE: u8 = b')';
const SETITEMS: u8 = b'u';
const APPENDS: u8 = b'e';
const TUPLE: u8 = b't';
const REDUCE: u8 = b'R';
const GLOBAL: u8 = b'c';
const BINPERSID: u8 = b'Q';
const BINUNICODE: u8 = b'X';
const BININT1: u8 = b'K';
const BININT2: u8 = b'M';
const BININT: u8 = b'J';
const LONG1: u8 = 0x8a;
const BINFLOAT: u8 = b'G';
const NEWTRUE: u8 = 0x88;
const NEWFALSE: u8 = 0x89;
const NONE: u8 = b'N';

/// `torch.serialization.MAGIC_NUMBER` (legacy header).
const LEGACY_MAGIC: u128 = 0x1950a86a20f9469cfc6c;
/// `torch.serialization.PROTOCOL_VERSION`.
const LEGACY_PROTOCOL: i64 = 1001;

struct Pickler<'a> {
    out: Vec<u8>,
    /// Storages in key order (`"0"`, `"1"`, …).
    storages: Vec<&'a Tensor>,
    format: TorchFormat,
}

impl<'a> Pickler<'a> {
    fn value(&mut self, value: &'a Value, key: &str) -> Result<(), TorchSaveError> {
        match value {
            Value::Tensor(t) => self.tensor(t, key)?,
            Value::OrderedDict(items) => {
                self.global("collections", "OrderedDict");
                self.out.extend_from_slice(&[EMPTY_TUPLE, REDUCE]);
                self.items(items, key)?;
            }
            Value::Dict(items) => {
                self.out.push(EMPTY_DICT);
                self.items(items, key)?;
            }
            Value::Int(i) => self.int(*i),
            Value::Float(f) => {
                self.out.push(BINFLOAT);
                self.out.extend_from_slice(&f.to_be_bytes());
            }
            Value::Str(s) => self.str(s),
            Value::Bool(b) => self.out.push(if *b { NEWTRUE } else { NEWFALSE }),
            Value::None => self.out.push(NONE),
        }
        Ok(())
    }

    fn items(&mut self, items: &'a [(String, Value)], prefix: &str) -> Result<(), TorchSaveError> {
        if items.is_empty() {
            return Ok(());
        }
        self.out.push(MARK);
        for (k, v) in items {
            self.str(k);
            let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            self.value(v, &path)?;
        }
        self.out.push(SETITEMS);
        Ok(())
    }

    fn tensor(&mut self, t: &'a Tensor, key: &str) -> Result<(), TorchSaveError> {
        let numel = t.numel();
        if numel.checked_mul(t.dtype.size()) != Some(t.data.len()) {
            return Err(TorchSaveError::BadTensor {
                key: key.to_owned(),
                shape: t.shape.clone(),
                dtype: t.dtype,
                bytes: t.data.len(),
            });
        }
        let storage_key = self.storages.len().to_string();
        self.storages.push(t);
        self.global("torch._utils", "_rebuild_tensor_v2");
        self.out.push(MARK);
        // The storage, by persistent id.
        self.out.push(MARK);
        self.str("storage");
        self.global("torch", t.dtype.storage_class());
        self.str(&storage_key);
        self.str("cpu");
        self.int(numel as i64);
        if self.format == TorchFormat::Legacy {
            self.out.push(NONE); // view_metadata
        }
        self.out.push(TUPLE);
        self.out.push(BINPERSID);
        self.int(0); // storage offset
        self.tuple(&t.shape);
        let mut strides = vec![1usize; t.shape.len()];
        for i in (0..t.shape.len().saturating_sub(1)).rev() {
            strides[i] = strides[i + 1] * t.shape[i + 1];
        }
        self.tuple(&strides);
        self.out.push(NEWFALSE); // requires_grad
        self.global("collections", "OrderedDict"); // backward hooks
        self.out.extend_from_slice(&[EMPTY_TUPLE, REDUCE]);
        self.out.push(TUPLE);
        self.out.push(REDUCE);
        Ok(())
    }

    fn tuple(&mut self, items: &[usize]) {
        self.out.push(MARK);
        for &i in items {
            self.int(i as i64);
        }
        self.out.push(TUPLE);
    }

    fn global(&mut self, module: &str, name: &str) {
        self.out.push(GLOBAL);
        self.out.extend_from_slice(format!("{module}\n{name}\n").as_bytes());
    }

    fn str(&mut self, s: &str) {
        self.out.push(BINUNICODE);
        self.out.extend_from_slice(&(s.len() as u32).to_le_bytes());
        self.out.extend_from_slice(s.as_bytes());
    }

    fn int(&mut self, i: i64) {
        pickle_int(&mut self.out, i);
    }
}

fn pickle_int(out: &mut Vec<u8>, i: i64) {
    if (0..256).contains(&i) {
        out.extend_from_slice(&[BININT1, i as u8]);
    } else if (0..65536).contains(&i) {
        out.push(BININT2);
        out.extend_from_slice(&(i as u16).to_le_bytes());
    } else if let Ok(v) = i32::try_from(i) {
        out.push(BININT);
        out.extend_from_slice(&v.to_le_bytes());
    } else {
        out.extend_from_slice(&[LONG1, 8]);
        out.extend_from_slice(&i.to_le_bytes());
    }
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

fn legacy_container(object: &[u8], storages: &[&Tensor]) -> Vec<u8> {
    let mut out = Vec::new();
    // 1. magic number (a Python int too wide for BININT: LONG1, little-endian two's complement).
    out.extend_from_slice(&[PROTO, 2, LONG1, 10]);
    out.extend_from_slice(&LEGACY_MAGIC.to_le_bytes()[..10]);
    out.push(STOP);
    // 2. protocol version.
    out.extend_from_slice(&[PROTO, 2]);
    pickle_int(&mut out, LEGACY_PROTOCOL);
    out.push(STOP);
    // 3. sys_info.
    let mut info =
        Pickler { out: vec![PROTO, 2], storages: Vec::new(), format: TorchFormat::Legacy };
    let sizes = Value::Dict(vec![
        ("short".into(), Value::Int(2)),
        ("int".into(), Value::Int(4)),
        ("long".into(), Value::Int(4)),
    ]);
    let sys_info = Value::Dict(vec![
        ("protocol_version".into(), Value::Int(LEGACY_PROTOCOL)),
        ("little_endian".into(), Value::Bool(true)),
        ("type_sizes".into(), sizes),
    ]);
    // Cannot fail: no tensors.
    let _ = info.value(&sys_info, "");
    info.out.push(STOP);
    out.extend_from_slice(&info.out);
    // 4. the object.
    out.extend_from_slice(object);
    // 5. storage keys, sorted as strings as PyTorch sorts them ("10" before "2").
    let mut order: Vec<usize> = (0..storages.len()).collect();
    order.sort_by_key(|i| i.to_string());
    out.extend_from_slice(&[PROTO, 2, EMPTY_LIST]);
    if !order.is_empty() {
        out.push(MARK);
        for i in &order {
            let k = i.to_string();
            out.push(BINUNICODE);
            out.extend_from_slice(&(k.len() as u32).to_le_bytes());
            out.extend_from_slice(k.as_bytes());
        }
        out.push(APPENDS);
    }
    out.push(STOP);
    // 6. the storages in that order: element count, then bytes.
    for &i in &order {
        let t = storages[i];
        out.extend_from_slice(&(t.numel() as i64).to_le_bytes());
        out.extend_from_slice(&t.data);
    }
    out
}
