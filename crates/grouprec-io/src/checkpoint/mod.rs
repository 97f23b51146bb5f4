//! The one checkpoint resolver: where a file's state dict sits and what its keys are called.
//!
//! People share weights in many wrappings. [`resolve`] finds the state dict in each of them,
//! reading keys, shapes and dtypes only (no tensor data, no code executed):
//!
//! | file | found as |
//! |---|---|
//! | safetensors | the file's tensors |
//! | `torch.save(model.state_dict())` (bare state dict) | the root dict, whose values are tensors |
//! | `torch.save({'model': sd, 'optimizer': …})` (official trainer, YOLOX, ByteTrack) | `model` |
//! | `{'state_dict': sd, 'epoch': 3}` (Lightning, mmcv) | `state_dict` |
//! | `{'model_state_dict': sd, …}` (PyTorch tutorials) | `model_state_dict` |
//! | any other dict (`{'ema': sd}`) | [`CheckpointSpec::key`] names it |
//!
//! — each in the zip or the legacy container, at any float precision. Then the keys are
//! renamed: a uniform `module.` prefix (`nn.DataParallel` / DDP) is stripped automatically,
//! [`CheckpointSpec::strip_prefix`] / [`CheckpointSpec::add_prefix`] handle other wrappers
//! (e.g. a bare torchvision ResNet-50 loaded into `backbone.*`). The model crates turn a
//! [`Resolved`] into a burn-store import ([`Resolved::rename_rules`] go in front of their own
//! key tables) after [`Resolved::check_keys`] has compared the keys with what the model needs,
//! so a mismatch is explained (closest keys, likely cause) before any data is read.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use pytorch_reader::{DType, FileFormat, PickleValue, PytorchReader};
use serde::{Deserialize, Serialize};

mod diagnosis;

pub use diagnosis::{Expected, KeyCheck, Mismatch, WrongShape};

/// Dictionaries that hold the state dict in the wrappers people use, tried in this order when
/// [`CheckpointSpec::key`] is not given.
pub const STATE_DICT_KEYS: [&str; 3] = ["model", "state_dict", "model_state_dict"];

/// The prefix `nn.DataParallel` and `DistributedDataParallel` put on every key.
pub const DATA_PARALLEL_PREFIX: &str = "module.";

/// The weights file inside a training checkpoint directory (what `grouprec-train` writes and
/// every command that takes a checkpoint directory reads).
pub const CHECKPOINT_WEIGHTS: &str = "model.safetensors";

/// The weights file `path` names: `path` itself, or a training checkpoint directory's
/// [`CHECKPOINT_WEIGHTS`].
pub fn weights_file(path: &Path) -> PathBuf {
    if path.is_dir() { path.join(CHECKPOINT_WEIGHTS) } else { path.to_owned() }
}

/// A checkpoint and how to read it: the `[model.init]` table of a training config, and what
/// the `--key` / `--strip-prefix` / `--add-prefix` options of the commands build.
///
/// ```toml
/// [model.init]
/// path = "weights/relation_joint.pkl"
/// key = "ema"              # optional: the dict holding the state dict
/// strip_prefix = "net."    # optional: removed from every key that has it
/// add_prefix = "backbone." # optional: put in front of every key
/// into = "backbone"        # optional: load only this part of the model
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointSpec {
    /// The file.
    pub path: PathBuf,
    /// Top-level dictionary holding the state dict; `None` = look in [`STATE_DICT_KEYS`],
    /// then take the root itself when its values are tensors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
    /// Removed from the front of every key that has it (at least one must). Without it a
    /// prefix [`DATA_PARALLEL_PREFIX`] shared by every key is removed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strip_prefix: Option<String>,
    /// Put in front of every key (after stripping).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub add_prefix: Option<String>,
    /// Only this named part of the model is loaded (e.g. `backbone`: ImageNet weights or a
    /// full checkpoint's backbone, its classifier dropped); the rest keeps its initial values.
    /// `None` = the whole model, strictly. The resolver records it; the model crates act on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub into: Option<String>,
}

impl CheckpointSpec {
    /// The file with every option at its default.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into(), ..Self::default() }
    }
}

/// The container of a checkpoint file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Container {
    /// `.safetensors`.
    Safetensors,
    /// `torch.save`, zip archive (PyTorch ≥ 1.6 default).
    TorchZip,
    /// `torch.save(..., _use_new_zipfile_serialization=False)`.
    TorchLegacy,
    /// `torch.save` of PyTorch < 0.1.10 (tar) or a plain pickle.
    TorchOther,
}

impl Container {
    /// Whether burn-store reads it with its PyTorch store.
    pub fn is_torch(self) -> bool {
        !matches!(self, Self::Safetensors)
    }

    fn name(self) -> &'static str {
        match self {
            Self::Safetensors => "safetensors",
            Self::TorchZip => "torch zip",
            Self::TorchLegacy => "torch legacy",
            Self::TorchOther => "torch (tar/pickle)",
        }
    }
}

/// Where the state dict was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// The file's tensors themselves (safetensors, bare state dict).
    Root,
    /// Under a top-level key found in [`STATE_DICT_KEYS`].
    Found(String),
    /// Under the top-level key the caller named.
    Named(String),
}

impl Location {
    /// The top-level key to read, if any.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Root => None,
            Self::Found(k) | Self::Named(k) => Some(k),
        }
    }
}

/// A prefix removed from the file's keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stripped {
    /// The prefix.
    pub prefix: String,
    /// `true` when it was the uniform [`DATA_PARALLEL_PREFIX`], found without being asked.
    pub automatic: bool,
    /// Keys that had it.
    pub keys: usize,
}

/// One tensor of the state dict, as the file declares it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorInfo {
    /// Shape.
    pub shape: Vec<usize>,
    /// Element type, safetensors spelling (`F32`, `F16`, `BF16`, `I64`, …).
    pub dtype: String,
    /// The key as the file spells it (before renaming).
    pub file_key: String,
}

/// A checkpoint whose state dict has been found and whose keys have been renamed.
#[derive(Debug, Clone)]
pub struct Resolved {
    /// The file.
    pub path: PathBuf,
    /// Its container.
    pub container: Container,
    /// Where the state dict sits.
    pub location: Location,
    /// Prefix removed, if any.
    pub stripped: Option<Stripped>,
    /// Prefix added, if any.
    pub added: Option<String>,
    /// Every tensor, by its key after renaming.
    pub tensors: BTreeMap<String, TensorInfo>,
}

/// Why a checkpoint could not be resolved or does not fit.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file cannot be read or is not a checkpoint.
    #[error("{}: {reason}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The file is a checkpoint but holds no state dict where one was looked for.
    #[error("{}: {reason}", path.display())]
    NoStateDict {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// The keys do not match what the model needs.
    #[error("{}: {mismatch}", path.display())]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs, with hints.
        mismatch: Box<Mismatch>,
    },
    /// A tensor holds NaN or infinity.
    #[error("{}: tensor `{key}` holds {count} non-finite values (NaN or ±inf)", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The tensor (key after renaming).
        key: String,
        /// How many elements.
        count: usize,
    },
}

fn file_error(path: &Path, reason: impl fmt::Display) -> CheckpointError {
    CheckpointError::File { path: path.to_owned(), reason: reason.to_string() }
}

/// Finds the state dict of `spec.path` and renames its keys (see the module docs).
pub fn resolve(spec: &CheckpointSpec) -> Result<Resolved, CheckpointError> {
    let path = spec.path.as_path();
    let meta = std::fs::metadata(path).map_err(|e| file_error(path, e))?;
    if meta.is_dir() {
        return Err(file_error(path, "is a directory, not a checkpoint file"));
    }
    if meta.len() == 0 {
        return Err(file_error(path, "empty file"));
    }
    let (container, location, raw) = if is_safetensors(path, meta.len())? {
        if let Some(key) = &spec.key {
            return Err(CheckpointError::NoStateDict {
                path: path.to_owned(),
                reason: format!(
                    "a safetensors file has no dictionaries: `key = {key:?}` does not apply"
                ),
            });
        }
        (Container::Safetensors, Location::Root, safetensors_tensors(path, meta.len())?)
    } else {
        let structure = PytorchReader::read_pickle_data(path, None).map_err(|e| {
            file_error(
                path,
                format!(
                    "neither a safetensors file nor a readable torch.save file ({e}); \
                     burn records (.bpk) are read by extension"
                ),
            )
        })?;
        let location = locate(path, &structure, spec.key.as_deref())?;
        let reader = match location.key() {
            None => PytorchReader::new(path),
            Some(k) => PytorchReader::with_top_level_key(path, k),
        }
        .map_err(|e| file_error(path, e))?;
        let container = match reader.metadata().format_type {
            FileFormat::Zip => Container::TorchZip,
            FileFormat::Legacy => Container::TorchLegacy,
            FileFormat::Tar | FileFormat::Pickle => Container::TorchOther,
        };
        let raw = reader
            .tensors()
            .iter()
            .map(|(k, t)| (k.clone(), (t.shape().to_vec(), dtype_name(t.dtype()).to_owned())))
            .collect();
        (container, location, raw)
    };
    if raw.is_empty() {
        return Err(CheckpointError::NoStateDict {
            path: path.to_owned(),
            reason: format!("no tensors {}", describe_location(&location)),
        });
    }
    let (tensors, stripped, added) = rename(path, raw, spec)?;
    Ok(Resolved { path: path.to_owned(), container, location, stripped, added, tensors })
}

fn describe_location(location: &Location) -> String {
    match location {
        Location::Root => "in the file".to_owned(),
        Location::Found(k) | Location::Named(k) => format!("under `{k}`"),
    }
}

/// Safetensors spelling of a torch dtype.
fn dtype_name(d: DType) -> &'static str {
    match d {
        DType::F64 => "F64",
        DType::F32 => "F32",
        DType::F16 => "F16",
        DType::BF16 => "BF16",
        DType::I64 => "I64",
        DType::I32 => "I32",
        DType::I16 => "I16",
        DType::I8 => "I8",
        DType::U64 => "U64",
        DType::U32 => "U32",
        DType::U16 => "U16",
        DType::U8 => "U8",
        DType::Bool => "BOOL",
    }
}

/// Safetensors starts with a little-endian u64 header length followed by a JSON object.
fn is_safetensors(path: &Path, len: u64) -> Result<bool, CheckpointError> {
    let mut head = [0u8; 9];
    if len < 9 {
        return Ok(false);
    }
    File::open(path).and_then(|mut f| f.read_exact(&mut head)).map_err(|e| file_error(path, e))?;
    let n = u64::from_le_bytes([
        head[0], head[1], head[2], head[3], head[4], head[5], head[6], head[7],
    ]);
    Ok(head[8] == b'{' && n >= 2 && n <= len - 8)
}

/// Largest safetensors header accepted (the format's own reader caps it at 100 MB).
const MAX_SAFETENSORS_HEADER: u64 = 100_000_000;

#[derive(Deserialize)]
struct HeaderEntry {
    dtype: String,
    shape: Vec<usize>,
    data_offsets: (u64, u64),
}

/// Keys, shapes and dtypes of a safetensors file from its header, every offset checked against
/// the file's size (data is not read).
fn safetensors_tensors(
    path: &Path,
    len: u64,
) -> Result<HashMap<String, (Vec<usize>, String)>, CheckpointError> {
    let (entries, _) = safetensors_header(path, len)?;
    Ok(entries.into_iter().map(|(k, e)| (k, (e.shape, e.dtype))).collect())
}

fn safetensors_header(
    path: &Path,
    len: u64,
) -> Result<(BTreeMap<String, HeaderEntry>, u64), CheckpointError> {
    let bad = |reason: String| file_error(path, format!("safetensors header: {reason}"));
    let mut f = File::open(path).map_err(|e| file_error(path, e))?;
    let mut n = [0u8; 8];
    f.read_exact(&mut n).map_err(|e| file_error(path, e))?;
    let n = u64::from_le_bytes(n);
    if n > MAX_SAFETENSORS_HEADER || n > len - 8 {
        return Err(bad(format!("declares {n} bytes, the file has {}", len - 8)));
    }
    let mut header = vec![0u8; n as usize];
    f.read_exact(&mut header).map_err(|e| file_error(path, e))?;
    let mut raw: BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(&header).map_err(|e| bad(e.to_string()))?;
    raw.remove("__metadata__");
    let data_len = len - 8 - n;
    let mut entries = BTreeMap::new();
    for (key, value) in raw {
        let e: HeaderEntry =
            serde_json::from_value(value).map_err(|e| bad(format!("`{key}`: {e}")))?;
        let size =
            dtype_size(&e.dtype).ok_or_else(|| bad(format!("`{key}`: dtype {}", e.dtype)))?;
        let bytes = e
            .shape
            .iter()
            .try_fold(size as u64, |acc, &d| acc.checked_mul(d as u64))
            .ok_or_else(|| bad(format!("`{key}`: shape {:?} overflows", e.shape)))?;
        let (start, end) = e.data_offsets;
        if start > end || end > data_len || end - start != bytes {
            return Err(bad(format!(
                "`{key}`: offsets {start}..{end} for {bytes} bytes of {:?} {:?} in {data_len} data bytes",
                e.dtype, e.shape
            )));
        }
        entries.insert(key, e);
    }
    Ok((entries, 8 + n))
}

fn dtype_size(dtype: &str) -> Option<usize> {
    Some(match dtype {
        "F64" | "I64" | "U64" => 8,
        "F32" | "I32" | "U32" => 4,
        "F16" | "BF16" | "I16" | "U16" => 2,
        "I8" | "U8" | "BOOL" | "F8_E4M3" | "F8_E5M2" => 1,
        _ => return None,
    })
}

fn holds_tensors(value: &PickleValue) -> bool {
    match value {
        PickleValue::Unsupported(t) => t == "torch.Tensor",
        PickleValue::Dict(d) => d.values().any(holds_tensors),
        PickleValue::List(l) => l.iter().any(holds_tensors),
        _ => false,
    }
}

fn kind_of(value: &PickleValue) -> String {
    match value {
        PickleValue::None => "None".into(),
        PickleValue::Bool(_) => "bool".into(),
        PickleValue::Int(_) => "int".into(),
        PickleValue::Float(_) => "float".into(),
        PickleValue::String(_) => "str".into(),
        PickleValue::List(_) => "list".into(),
        PickleValue::Dict(d) if holds_tensors(value) => {
            format!("dict of {} entries with tensors", d.len())
        }
        PickleValue::Dict(d) => format!("dict of {} entries", d.len()),
        PickleValue::Bytes(_) => "bytes".into(),
        PickleValue::Unsupported(t) => t.clone(),
    }
}

/// Where the state dict is: the named key, a known wrapper key, or the root.
fn locate(path: &Path, root: &PickleValue, key: Option<&str>) -> Result<Location, CheckpointError> {
    let none = |reason: String| CheckpointError::NoStateDict { path: path.to_owned(), reason };
    let PickleValue::Dict(dict) = root else {
        return Err(none(format!(
            "the file holds a {}, not a dictionary of tensors",
            kind_of(root)
        )));
    };
    let listing = || {
        let mut keys: Vec<String> =
            dict.iter().map(|(k, v)| format!("{k} ({})", kind_of(v))).collect();
        keys.sort();
        keys.truncate(12);
        keys.join(", ")
    };
    if let Some(key) = key {
        return match dict.get(key) {
            Some(v @ PickleValue::Dict(_)) if holds_tensors(v) => {
                Ok(Location::Named(key.to_owned()))
            }
            Some(v) => Err(none(format!("`{key}` holds a {}, not a state dict", kind_of(v)))),
            None => Err(none(format!("no top-level key `{key}`; the file has: {}", listing()))),
        };
    }
    for k in STATE_DICT_KEYS {
        if let Some(v @ PickleValue::Dict(_)) = dict.get(k)
            && holds_tensors(v)
        {
            return Ok(Location::Found(k.to_owned()));
        }
    }
    if dict.values().any(|v| matches!(v, PickleValue::Unsupported(t) if t == "torch.Tensor")) {
        return Ok(Location::Root);
    }
    Err(none(format!(
        "no state dict: none of {} holds tensors and the root's values are not tensors; \
         top-level keys: {}. Name the dictionary with `--key K` (config: `key = \"K\"`)",
        STATE_DICT_KEYS.map(|k| format!("`{k}`")).join(", "),
        listing()
    )))
}

type Renamed = (BTreeMap<String, TensorInfo>, Option<Stripped>, Option<String>);

fn rename(
    path: &Path,
    raw: HashMap<String, (Vec<usize>, String)>,
    spec: &CheckpointSpec,
) -> Result<Renamed, CheckpointError> {
    let stripped = match &spec.strip_prefix {
        Some(p) if !p.is_empty() => {
            let keys = raw.keys().filter(|k| k.starts_with(p.as_str())).count();
            if keys == 0 {
                let mut first: Vec<&String> = raw.keys().collect();
                first.sort();
                first.truncate(3);
                return Err(file_error(
                    path,
                    format!("strip prefix `{p}`: no key starts with it (keys look like {first:?})"),
                ));
            }
            Some(Stripped { prefix: p.clone(), automatic: false, keys })
        }
        _ if raw.keys().all(|k| k.starts_with(DATA_PARALLEL_PREFIX)) => Some(Stripped {
            prefix: DATA_PARALLEL_PREFIX.to_owned(),
            automatic: true,
            keys: raw.len(),
        }),
        _ => None,
    };
    let added = spec.add_prefix.clone().filter(|p| !p.is_empty());
    let mut tensors = BTreeMap::new();
    for (file_key, (shape, dtype)) in raw {
        let mut key = file_key.clone();
        if let Some(s) = &stripped
            && let Some(rest) = key.strip_prefix(s.prefix.as_str())
        {
            key = rest.to_owned();
        }
        if let Some(a) = &added {
            key = format!("{a}{key}");
        }
        if let Some(other) = tensors.insert(key.clone(), TensorInfo { shape, dtype, file_key }) {
            return Err(file_error(
                path,
                format!(
                    "renaming gives two tensors the key `{key}` (one was `{}`)",
                    other.file_key
                ),
            ));
        }
    }
    Ok((tensors, stripped, added))
}

/// Escapes regex metacharacters: prefixes are literal text.
pub fn regex_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len() * 2);
    for c in s.chars() {
        if "\\.+*?()|[]{}^$".contains(c) {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

impl Resolved {
    /// The top-level key burn-store reads the state dict from (`None`: the root).
    pub fn top_level_key(&self) -> Option<&str> {
        self.location.key()
    }

    /// Regex rules (burn-store `KeyRemapper` patterns, applied in order to every key) that
    /// turn the file's keys into [`Self::tensors`]' keys; a model's own key table goes after.
    pub fn rename_rules(&self) -> Vec<(String, String)> {
        let mut rules = Vec::new();
        if let Some(s) = &self.stripped {
            rules.push((format!("^{}", regex_escape(&s.prefix)), String::new()));
        }
        if let Some(a) = &self.added {
            rules.push(("^".to_owned(), a.clone()));
        }
        rules
    }

    /// Key → PyTorch shape of every tensor (renamed keys).
    pub fn shapes(&self) -> BTreeMap<String, Vec<usize>> {
        self.tensors.iter().map(|(k, t)| (k.clone(), t.shape.clone())).collect()
    }

    /// One line for the import report: container, where the state dict was, renaming, and
    /// precisions other than f32 (which the import converts).
    pub fn describe(&self) -> String {
        let mut parts = vec![self.container.name().to_owned()];
        parts.push(match &self.location {
            Location::Root if self.container.is_torch() => "bare state dict".to_owned(),
            Location::Root => format!("{} tensors", self.tensors.len()),
            Location::Found(k) => format!("state dict under `{k}`"),
            Location::Named(k) => format!("state dict under `{k}` (as asked)"),
        });
        if let Some(s) = &self.stripped {
            let how = if s.automatic { "DataParallel prefix" } else { "prefix" };
            parts.push(format!("{how} `{}` stripped from {} keys", s.prefix, s.keys));
        }
        if let Some(a) = &self.added {
            parts.push(format!("prefix `{a}` added"));
        }
        let mut precisions: BTreeMap<&str, usize> = BTreeMap::new();
        for t in self.tensors.values() {
            if t.dtype != "F32" && t.dtype != "I64" {
                *precisions.entry(t.dtype.as_str()).or_default() += 1;
            }
        }
        for (dtype, n) in precisions {
            parts.push(format!("{n} {dtype} tensors converted to f32"));
        }
        parts.join(", ")
    }

    /// Reads every floating-point tensor and refuses the first that holds NaN or ±inf.
    pub fn check_finite(&self) -> Result<(), CheckpointError> {
        let float = |dtype: &str| matches!(dtype, "F64" | "F32" | "F16" | "BF16");
        self.read_tensors(float, |key, info, bytes| {
            let count = count_non_finite(&info.dtype, bytes);
            if count > 0 {
                let key = key.to_owned();
                return Err(CheckpointError::NonFinite { path: self.path.clone(), key, count });
            }
            Ok(())
        })
    }

    /// Reads the tensors whose dtype `wanted` accepts, in file-key order, and hands each to
    /// `visit` with its key after renaming: contiguous row-major little-endian bytes, as
    /// [`TensorInfo::shape`] and [`TensorInfo::dtype`] describe them.
    pub fn read_tensors(
        &self,
        wanted: impl Fn(&str) -> bool,
        mut visit: impl FnMut(&str, &TensorInfo, &[u8]) -> Result<(), CheckpointError>,
    ) -> Result<(), CheckpointError> {
        let by_file_key: HashMap<&str, (&str, &TensorInfo)> =
            self.tensors.iter().map(|(k, t)| (t.file_key.as_str(), (k.as_str(), t))).collect();
        let mut file_keys: Vec<&str> = by_file_key.keys().copied().collect();
        file_keys.sort_unstable();
        let wanted_keys = file_keys.into_iter().filter(|k| wanted(&by_file_key[k].1.dtype));
        if self.container == Container::Safetensors {
            let len = std::fs::metadata(&self.path).map_err(|e| file_error(&self.path, e))?.len();
            let (entries, data_start) = safetensors_header(&self.path, len)?;
            let mut f = File::open(&self.path).map_err(|e| file_error(&self.path, e))?;
            for file_key in wanted_keys {
                let Some(e) = entries.get(file_key) else { continue };
                let mut bytes = vec![0u8; (e.data_offsets.1 - e.data_offsets.0) as usize];
                f.seek(SeekFrom::Start(data_start + e.data_offsets.0))
                    .and_then(|_| f.read_exact(&mut bytes))
                    .map_err(|e| file_error(&self.path, e))?;
                let (key, info) = by_file_key[file_key];
                visit(key, info, &bytes)?;
            }
        } else {
            let reader = match self.top_level_key() {
                None => PytorchReader::new(&self.path),
                Some(k) => PytorchReader::with_top_level_key(&self.path, k),
            }
            .map_err(|e| file_error(&self.path, e))?;
            for file_key in wanted_keys {
                let Some(t) = reader.tensors().get(file_key) else { continue };
                let bytes =
                    t.read().map_err(|e| file_error(&self.path, format!("`{file_key}`: {e}")))?;
                let (key, info) = by_file_key[file_key];
                visit(key, info, &bytes)?;
            }
        }
        Ok(())
    }
}

/// Non-finite elements of little-endian float bytes (other dtypes have none).
pub fn count_non_finite(dtype: &str, bytes: &[u8]) -> usize {
    match dtype {
        "F32" => bytes
            .chunks_exact(4)
            .filter(|c| !f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
            .count(),
        "F64" => bytes
            .chunks_exact(8)
            .filter(|c| {
                let b: [u8; 8] = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                !f64::from_le_bytes(b).is_finite()
            })
            .count(),
        // Half precision: exponent bits all ones ⇒ inf or NaN.
        "F16" => bytes
            .chunks_exact(2)
            .filter(|c| u16::from_le_bytes([c[0], c[1]]) & 0x7c00 == 0x7c00)
            .count(),
        "BF16" => bytes
            .chunks_exact(2)
            .filter(|c| u16::from_le_bytes([c[0], c[1]]) & 0x7f80 == 0x7f80)
            .count(),
        _ => 0,
    }
}
