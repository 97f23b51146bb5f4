//! Official checkpoints into burn modules and back: every strict import and every official-key
//! export of the model crates goes through here — burn-store with the project's strictness on
//! top, no model of its own.
//!
//! Modules whose paths already *are* the official keys minus a prefix (the backbones, YOLOX)
//! need only the prefix handling of [`remapping`]; modules with renamed fields pass their own
//! key table to [`apply_source`]. Strictness is ours, not burn-store's: the stores are opened
//! with `allow_partial(true)` / `validate(false)` so that every problem comes back in the
//! [`ApplyResult`] and is reported at once, by official key.
#![warn(missing_docs)]

use std::fmt;
use std::path::Path;

use burn::module::Module;
use burn::store::{
    ApplyError, ApplyResult, BurnToPyTorchAdapter, BurnpackStore, FloatCastAdapter, KeyRemapper,
    ModuleAdapter, ModuleSnapshot, ModuleStore, PyTorchToBurnAdapter, PytorchStore,
    SafetensorsStore,
};
use burn::tensor::DType;
use grouprec_io::{CheckpointError, CheckpointSpec, Expected, Resolved};

/// Key suffixes a checkpoint may carry that have no counterpart in the model: BatchNorm's
/// int64 batch counter (burn's BatchNorm keeps none; it plays no role at inference).
pub const IGNORED_KEY_SUFFIXES: &[&str] = &["num_batches_tracked"];

/// Tag given to every key outside the prefix so it can never collide with a model path.
const OUTSIDE: &str = "__outside_prefix__.";

/// Key remapping, official key → burn module path, applied in order (burn-store's
/// `KeyRemapper` runs every rule on every key). One `(regex, replacement)` per line.
///
/// No rule is needed for the structure itself: `Vec<Option<_>>` keeps the `None` slots'
/// indices (`transition2.2`, `fuse_layers.2.0`), tuples are named `0`, `1` like
/// `Sequential`, enum variant names are skipped, and BN `weight`/`bias` ↔ `gamma`/`beta` is
/// the `PyTorchToBurnAdapter`'s job. burn-store's contiguous index renumbering (on by default
/// for `PytorchStore`) is switched off, as it would turn `transition2.2` into `transition2.0`.
fn remapping(prefix: &str) -> Vec<(String, String)> {
    if prefix.is_empty() {
        return Vec::new();
    }
    vec![
        // 1. Tag every key as lying outside the module …
        ("^".to_owned(), OUTSIDE.to_owned()),
        // 2. … then strip tag and prefix from the module's own keys (`backbone.conv1.weight`
        //    → `conv1.weight`). Tagged leftovers are reported as unused and then ignored.
        (format!("^{}{}", regex_escape(OUTSIDE), regex_escape(prefix)), String::new()),
    ]
}

use grouprec_io::checkpoint::regex_escape;

/// Where weights come from. All sources hold PyTorch-layout tensors under official keys.
#[derive(Debug, Clone)]
pub enum WeightSource {
    /// A checkpoint file found by the one resolver ([`grouprec_io::resolve`]): its container,
    /// where its state dict sits, and the key renaming (`module.` and other prefixes).
    Checkpoint(Box<Resolved>),
    /// An in-memory safetensors container (exports read back, parity formula weights).
    SafetensorsBytes(Vec<u8>),
}

impl WeightSource {
    /// Resolves `spec` (see [`grouprec_io::checkpoint`]).
    pub fn resolve(spec: &CheckpointSpec) -> Result<Self, WeightsError> {
        Ok(Self::Checkpoint(Box::new(grouprec_io::resolve(spec)?)))
    }

    /// Where the weights come from, for messages.
    pub fn name(&self) -> String {
        match self {
            Self::Checkpoint(r) => r.path.display().to_string(),
            Self::SafetensorsBytes(_) => "in-memory safetensors".to_owned(),
        }
    }

    /// The resolver's one-line account of the file (container, location, renaming); empty for
    /// in-memory bytes.
    pub fn describe(&self) -> String {
        match self {
            Self::Checkpoint(r) => r.describe(),
            Self::SafetensorsBytes(_) => String::new(),
        }
    }
}

/// burn-store settings of a module's import.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoreSettings {
    /// Enum variant names are not part of the keys (the backbone enum of a full model).
    pub skip_enum_variants: bool,
    /// burn-store's contiguous index renumbering; off where `None` slots keep their indices
    /// (`transition2.2`).
    pub contiguous_indices: bool,
}

impl StoreSettings {
    /// The backbones', YOLOX's and the full models' settings.
    pub const OFFICIAL: Self = Self { skip_enum_variants: true, contiguous_indices: false };
}

/// Applies `source` to `model` (partially: the verdict is the caller's), the resolver's key
/// renaming first, then `rules` (official key → burn path), PyTorch layouts converted by
/// burn-store's adapter and every float tensor cast to the model's float type (its device's:
/// f32 unless the device was set to half precision, `grouprec_device::device_in`) —
/// burn-store otherwise keeps a file's precision, and an fp16 checkpoint would leave an f32
/// model computing partly in half precision (or an f32 file an f16 model in mixed types).
/// A [`WeightSource::Checkpoint`] is first checked for NaN/inf.
pub fn apply_source<M: Module>(
    model: &mut M,
    source: WeightSource,
    rules: &[(String, String)],
    settings: StoreSettings,
) -> Result<ApplyResult, WeightsError> {
    let (name, renaming) = match &source {
        WeightSource::Checkpoint(r) => {
            r.check_finite()?;
            (source.name(), r.rename_rules())
        }
        WeightSource::SafetensorsBytes(_) => (source.name(), Vec::new()),
    };
    let remapper = KeyRemapper::from_patterns(
        renaming.into_iter().chain(rules.iter().cloned()).collect::<Vec<_>>(),
    )
    .map_err(|e| WeightsError::Store(format!("{name}: key rules: {e}")))?;
    let store_error = |e: &dyn fmt::Display| WeightsError::Store(format!("{name}: {e}"));
    let float = model_float_dtype(model);
    match source {
        WeightSource::Checkpoint(r) if r.container.is_torch() => {
            let mut store = PytorchStore::from_file(&r.path)
                .skip_enum_variants(settings.skip_enum_variants)
                .map_indices_contiguous(settings.contiguous_indices)
                .allow_partial(true)
                .validate(false)
                .remap(remapper);
            if let Some(key) = r.top_level_key() {
                store = store.with_top_level_key(key);
            }
            // `PytorchStore::apply_to` fixes its adapter to PyTorchToBurnAdapter alone, so the
            // renamed tensors are applied here with the f32 cast chained after it.
            let tensors =
                store.get_all_tensors().map_err(|e| store_error(&e))?.values().cloned().collect();
            Ok(model.apply(
                tensors,
                None,
                Some(Box::new(import_adapter(float))),
                settings.skip_enum_variants,
            ))
        }
        WeightSource::Checkpoint(r) => {
            let store = SafetensorsStore::from_file(&r.path);
            apply_safetensors(model, store, remapper, settings, float).map_err(|e| store_error(&e))
        }
        WeightSource::SafetensorsBytes(bytes) => {
            let store = SafetensorsStore::from_bytes(Some(bytes));
            apply_safetensors(model, store, remapper, settings, float).map_err(|e| store_error(&e))
        }
    }
}

/// PyTorch layouts → burn's, then every float tensor to `float` (the model's precision).
fn import_adapter(float: DType) -> impl ModuleAdapter {
    PyTorchToBurnAdapter.chain(FloatCastAdapter::to(float))
}

/// The float type of `model`'s device (f32 for a model without parameters).
fn model_float_dtype<M: Module>(model: &M) -> DType {
    model.devices().first().map_or(DType::F32, |d| d.settings().float_dtype.into())
}

fn apply_safetensors<M: Module>(
    model: &mut M,
    store: SafetensorsStore,
    remapper: KeyRemapper,
    settings: StoreSettings,
    float: DType,
) -> Result<ApplyResult, burn::store::SafetensorsStoreError> {
    let mut store = store
        .with_from_adapter(import_adapter(float))
        .skip_enum_variants(settings.skip_enum_variants)
        .map_indices_contiguous(settings.contiguous_indices)
        .allow_partial(true)
        .validate(false)
        .remap(remapper);
    model.load_from(&mut store)
}

/// What a successful import did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ImportReport {
    /// Model tensors loaded.
    pub applied: usize,
    /// Keys ignored because they lie outside the prefix (the rest of a full-model dict).
    pub outside_prefix: usize,
    /// Keys ignored by [`IGNORED_KEY_SUFFIXES`].
    pub ignored: usize,
    /// Keys dropped by [`load_weights_dropping`] (e.g. an ImageNet classifier), sorted.
    pub dropped: Vec<String>,
    /// The resolver's account of the file ([`WeightSource::describe`]).
    pub source: String,
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.source.is_empty() {
            write!(f, "{}: ", self.source)?;
        }
        write!(f, "{} tensors applied", self.applied)?;
        if self.ignored > 0 {
            write!(f, ", {} BatchNorm counters ignored", self.ignored)?;
        }
        if self.outside_prefix > 0 {
            write!(f, ", {} keys outside the prefix skipped", self.outside_prefix)?;
        }
        if !self.dropped.is_empty() {
            write!(f, ", dropped: {}", self.dropped.join(", "))?;
        }
        Ok(())
    }
}

/// A key whose tensor has the wrong shape (PyTorch layout on both sides).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShapeMismatch {
    /// Official key.
    pub key: String,
    /// Shape the model needs.
    pub expected: Vec<usize>,
    /// Shape in the checkpoint.
    pub found: Vec<usize>,
}

/// Everything that did not match, by official key.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct KeyMismatch {
    /// Model tensors with no key in the checkpoint.
    pub missing: Vec<String>,
    /// Keys present with the wrong shape.
    pub wrong_shape: Vec<ShapeMismatch>,
    /// Checkpoint keys (inside the prefix) that the model does not have.
    pub unexpected: Vec<String>,
    /// Other per-tensor failures (dtype, decoding), as burn-store words them.
    pub other: Vec<String>,
}

impl KeyMismatch {
    fn is_empty(&self) -> bool {
        self.missing.is_empty()
            && self.wrong_shape.is_empty()
            && self.unexpected.is_empty()
            && self.other.is_empty()
    }
}

impl fmt::Display for KeyMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if !self.missing.is_empty() {
            parts.push(format!("missing keys: {}", self.missing.join(", ")));
        }
        if !self.wrong_shape.is_empty() {
            let s: Vec<String> = self
                .wrong_shape
                .iter()
                .map(|m| format!("{} (model {:?}, checkpoint {:?})", m.key, m.expected, m.found))
                .collect();
            parts.push(format!("wrong shapes: {}", s.join(", ")));
        }
        if !self.unexpected.is_empty() {
            parts.push(format!("unexpected keys: {}", self.unexpected.join(", ")));
        }
        if !self.other.is_empty() {
            parts.push(format!("other errors: {}", self.other.join("; ")));
        }
        write!(f, "{}", parts.join("; "))
    }
}

/// Why weights could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The checkpoint could not be resolved, holds NaN/inf, or its keys do not fit (with the
    /// closest keys and the likely cause).
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The source could not be opened or parsed.
    #[error("cannot read weights: {0}")]
    Store(String),
    /// Keys or shapes do not match the model.
    #[error("weights do not match the model: {0}")]
    Mismatch(Box<KeyMismatch>),
}

/// Loads `source` into `model`, strictly.
///
/// `prefix` is the part of the keys to strip (e.g. `backbone.` for the backbone of a full official
/// checkpoint, `""` for a backbone-only file). Keys outside a non-empty prefix are ignored;
/// inside it, every model tensor must be present with the right shape and every key must be
/// used, except those ending in [`IGNORED_KEY_SUFFIXES`]. A checkpoint file's keys are
/// compared with the model's before any data is read, so a mismatch comes with the closest
/// keys and its likely cause.
pub fn load_weights<M: Module>(
    model: &mut M,
    source: WeightSource,
    prefix: &str,
) -> Result<ImportReport, WeightsError> {
    load(model, source, prefix, &[])
}

/// [`load_weights`] that also drops the keys starting with `prefix` + one of `drop` (e.g. an
/// ImageNet classifier in front of which a backbone stops) and reports them in
/// [`ImportReport::dropped`].
pub fn load_weights_dropping<M: Module>(
    model: &mut M,
    source: WeightSource,
    prefix: &str,
    drop: &[&str],
) -> Result<ImportReport, WeightsError> {
    let drop: Vec<String> = drop.iter().map(|c| format!("{prefix}{c}")).collect();
    load(model, source, prefix, &drop)
}

fn load<M: Module>(
    model: &mut M,
    source: WeightSource,
    prefix: &str,
    drop: &[String],
) -> Result<ImportReport, WeightsError> {
    let dropped = |k: &str| drop.iter().any(|d| k.starts_with(d.as_str()));
    if let WeightSource::Checkpoint(resolved) = &source {
        let shapes = state_dict_shapes(model, prefix);
        let ignorable = |k: &str| IGNORED_KEY_SUFFIXES.iter().any(|s| k.ends_with(s)) || dropped(k);
        let scope = (!prefix.is_empty()).then_some(prefix);
        resolved.check_keys(&Expected { shapes: &shapes, ignorable: &ignorable, scope })?;
    }
    let describe = source.describe();
    let result = apply_source(model, source, &remapping(prefix), StoreSettings::OFFICIAL)?;
    let mut report = check(result, prefix, &dropped)?;
    report.source = describe;
    Ok(report)
}

/// A burn module path as PyTorch names it: BatchNorm's and LayerNorm's `gamma` / `beta` are
/// `weight` / `bias` there (burn-store's adapters translate them on import and export; error
/// messages, which speak of the file's keys, need the same spelling). No other parameter of
/// these models is called `gamma` or `beta`.
pub fn official_norm_name(path: &str) -> String {
    if let Some(p) = path.strip_suffix(".gamma") {
        format!("{p}.weight")
    } else if let Some(p) = path.strip_suffix(".beta") {
        format!("{p}.bias")
    } else {
        path.to_owned()
    }
}

/// Official name of a burn module path with `prefix` restored ([`official_norm_name`]).
fn official_key(prefix: &str, path: &str) -> String {
    let path = official_norm_name(path);
    format!("{prefix}{path}")
}

fn check(
    result: ApplyResult,
    prefix: &str,
    dropped: &dyn Fn(&str) -> bool,
) -> Result<ImportReport, WeightsError> {
    let mut report = ImportReport { applied: result.applied.len(), ..Default::default() };
    let mut mismatch = KeyMismatch {
        missing: result.missing.iter().map(|(path, _)| official_key(prefix, path)).collect(),
        ..Default::default()
    };
    for key in &result.unused {
        let official = format!("{prefix}{key}");
        if !prefix.is_empty() && key.starts_with(OUTSIDE) {
            report.outside_prefix += 1;
        } else if IGNORED_KEY_SUFFIXES.iter().any(|s| key.ends_with(s)) {
            report.ignored += 1;
        } else if dropped(&official) {
            report.dropped.push(official);
        } else {
            mismatch.unexpected.push(official);
        }
    }
    report.dropped.sort();
    for error in &result.errors {
        match error {
            ApplyError::ShapeMismatch { path, expected, found } => {
                mismatch.wrong_shape.push(ShapeMismatch {
                    key: official_key(prefix, path),
                    expected: expected.to_vec(),
                    found: found.to_vec(),
                })
            }
            other => mismatch.other.push(other.to_string()),
        }
    }
    if mismatch.is_empty() { Ok(report) } else { Err(WeightsError::Mismatch(Box::new(mismatch))) }
}

/// The model's weights as an official-layout safetensors container: `prefix` + path, BN
/// `weight`/`bias`, PyTorch shapes, and a zero `num_batches_tracked` (int64 scalar) per
/// BatchNorm as `state_dict()` has them, so PyTorch's strict `load_state_dict` accepts it.
/// [`load_weights`] reads it back.
pub fn export_safetensors<M: Module>(model: &M, prefix: &str) -> Result<Vec<u8>, WeightsError> {
    let mut store = SafetensorsStore::from_bytes(None)
        .with_to_adapter(BurnToPyTorchAdapter)
        .skip_enum_variants(true);
    if !prefix.is_empty() {
        store = store.with_key_remapping("^", prefix.to_owned());
    }
    let store_error = |e: burn::store::SafetensorsStoreError| WeightsError::Store(e.to_string());
    model.save_into(&mut store).map_err(store_error)?;
    with_batchnorm_counters(&store.get_bytes().map_err(store_error)?)
}

/// Adds a zero int64 scalar `<bn>.num_batches_tracked` beside every `<bn>.running_var` of a
/// safetensors container (burn's BatchNorm keeps no counter; PyTorch's state dict has one per
/// BatchNorm), keeping the container's metadata.
pub fn with_batchnorm_counters(bytes: &[u8]) -> Result<Vec<u8>, WeightsError> {
    use safetensors::tensor::TensorView;
    let bad = |e: safetensors::SafeTensorError| WeightsError::Store(format!("export: {e}"));
    let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes).map_err(bad)?;
    let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(bad)?;
    let zero = 0i64.to_le_bytes();
    let mut views: Vec<(String, TensorView<'_>)> = tensors.tensors();
    let counters: Vec<String> = views
        .iter()
        .filter_map(|(k, _)| k.strip_suffix(".running_var"))
        .map(|bn| format!("{bn}.num_batches_tracked"))
        .filter(|k| tensors.tensor(k).is_err())
        .collect();
    for key in counters {
        views
            .push((key, TensorView::new(safetensors::Dtype::I64, Vec::new(), &zero).map_err(bad)?));
    }
    safetensors::serialize(views, metadata.metadata().clone()).map_err(bad)
}

/// The model's state-dict entries as an official checkpoint names them: `prefix` + path, BN
/// `weight`/`bias`, PyTorch layout shapes; BatchNorm counters are not included.
pub fn state_dict_shapes<M: Module>(model: &M, prefix: &str) -> Vec<(String, Vec<usize>)> {
    model
        .collect(None, Some(Box::new(BurnToPyTorchAdapter)), true)
        .into_iter()
        .map(|t| (format!("{prefix}{}", t.name), t.shape.to_vec()))
        .collect()
}

/// One tensor of a weight file as it declares it: key, shape, element type (safetensors
/// spelling: `F32`, `F16`, `I64`, …).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorEntry {
    /// The key (a burnpack's burn path, a checkpoint's key after renaming).
    pub key: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Element type.
    pub dtype: String,
}

/// The tensors a burnpack record (`.bpk`) holds, sorted by burn path. Errors do not name the
/// file: the caller knows it.
pub fn burnpack_entries(path: &Path) -> Result<Vec<TensorEntry>, WeightsError> {
    let mut store = BurnpackStore::from_file(path).auto_extension(false);
    let tensors = store.get_all_tensors().map_err(|e| WeightsError::Store(e.to_string()))?;
    Ok(tensors
        .iter()
        .map(|(key, t)| TensorEntry {
            key: key.clone(),
            shape: t.shape.to_vec(),
            dtype: format!("{:?}", t.dtype).to_ascii_uppercase(),
        })
        .collect())
}

/// Writes `model` as burn's native burnpack record (burn paths and layouts), atomically.
pub fn save_burnpack<M: Module>(model: &M, path: &Path) -> Result<(), WeightsError> {
    let mut store = BurnpackStore::from_file(path).auto_extension(false).overwrite(true);
    model.save_into(&mut store).map_err(|e| WeightsError::Store(e.to_string()))
}

/// Loads a burnpack record written by [`save_burnpack`] into `model`, strictly: every model
/// tensor with its shape, every record tensor used.
pub fn load_burnpack<M: Module>(model: &mut M, path: &Path) -> Result<ImportReport, WeightsError> {
    let mut store =
        BurnpackStore::from_file(path).auto_extension(false).validate(false).allow_partial(true);
    let result = model.load_from(&mut store).map_err(|e| WeightsError::Store(e.to_string()))?;
    let mut report = check(result, "", &|_| false)?;
    report.source = "burnpack record".to_owned();
    Ok(report)
}

/// The formats weights are written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightFileFormat {
    /// burn's native burnpack record (`.bpk`): burn paths and layouts, the fastest to load.
    Burnpack,
    /// Safetensors with the official keys and PyTorch layouts (PyTorch's strict
    /// `load_state_dict` takes it).
    Safetensors,
}

impl WeightFileFormat {
    /// Both formats.
    pub const ALL: [Self; 2] = [Self::Burnpack, Self::Safetensors];

    /// The file extension (`bpk`, `safetensors`).
    pub fn extension(self) -> &'static str {
        match self {
            Self::Burnpack => "bpk",
            Self::Safetensors => "safetensors",
        }
    }

    /// The format a file name's extension names, if it names one.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Self::ALL.into_iter().find(|f| f.extension() == ext)
    }
}

impl fmt::Display for WeightFileFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.extension())
    }
}

impl std::str::FromStr for WeightFileFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "bpk" | "burnpack" => Ok(Self::Burnpack),
            "safetensors" => Ok(Self::Safetensors),
            _ => Err(format!("unknown weight format {s:?} (bpk, safetensors)")),
        }
    }
}

/// A weight file's tensors as it declares them, read without tensor data: a checkpoint found
/// by the resolver (official keys after renaming), or a burnpack record (burn paths).
#[derive(Debug, Clone)]
pub enum WeightFile {
    /// A checkpoint in any layout the resolver finds.
    Checkpoint(Box<Resolved>),
    /// A burnpack record (`.bpk`, chosen by extension as the importers choose it).
    Burnpack {
        /// The file.
        path: std::path::PathBuf,
        /// Its tensors, sorted by burn path.
        entries: Vec<TensorEntry>,
    },
}

impl WeightFile {
    /// Lists the tensors of `spec`'s file.
    pub fn open(spec: &CheckpointSpec) -> Result<Self, WeightsError> {
        if WeightFileFormat::from_path(&spec.path) == Some(WeightFileFormat::Burnpack) {
            let entries = burnpack_entries(&spec.path).map_err(|e| {
                WeightsError::Store(format!("{}: {}", spec.path.display(), store_reason(&e)))
            })?;
            return Ok(Self::Burnpack { path: spec.path.clone(), entries });
        }
        Ok(Self::Checkpoint(Box::new(grouprec_io::resolve(spec)?)))
    }

    /// Every tensor, sorted by key.
    pub fn entries(&self) -> Vec<TensorEntry> {
        match self {
            Self::Checkpoint(r) => r
                .tensors
                .iter()
                .map(|(key, t)| TensorEntry {
                    key: key.clone(),
                    shape: t.shape.clone(),
                    dtype: t.dtype.clone(),
                })
                .collect(),
            Self::Burnpack { entries, .. } => entries.clone(),
        }
    }

    /// How the file was read: container, where the state dict was, renaming.
    pub fn describe(&self) -> String {
        match self {
            Self::Checkpoint(r) => r.describe(),
            Self::Burnpack { entries, .. } => {
                format!("burnpack record, {} tensors (burn paths and layouts)", entries.len())
            }
        }
    }

    /// Whether the file holds exactly `model`'s tensors, before any data is read: a checkpoint
    /// against `official` (official key, PyTorch shape; keys `ignorable` says may stay unused),
    /// a burnpack record against the model's burn paths and shapes. `Ok`: tensors matched;
    /// `Err`: a one-line account of the difference.
    pub fn fits<M: Module>(
        &self,
        model: &M,
        official: &[(String, Vec<usize>)],
        ignorable: &dyn Fn(&str) -> bool,
    ) -> Result<usize, String> {
        match self {
            Self::Checkpoint(r) => {
                let expected = Expected { shapes: official, ignorable, scope: None };
                match r.check_keys(&expected) {
                    Ok(check) => Ok(check.matched),
                    Err(CheckpointError::Mismatch { mismatch, .. }) => Err(format!(
                        "{} of {} keys missing, {} unexpected, {} with other shapes{}",
                        mismatch.missing.len(),
                        mismatch.expected,
                        mismatch.unexpected.len(),
                        mismatch.wrong_shape.len(),
                        mismatch.cause.as_ref().map_or(String::new(), |c| format!(" ({c})"))
                    )),
                    Err(e) => Err(e.to_string()),
                }
            }
            Self::Burnpack { entries, .. } => {
                let wanted: std::collections::BTreeMap<String, Vec<usize>> = model
                    .collect(None, None, false)
                    .into_iter()
                    .map(|t| (t.name.clone(), t.shape.to_vec()))
                    .collect();
                let found: std::collections::BTreeMap<&str, &[usize]> =
                    entries.iter().map(|e| (e.key.as_str(), e.shape.as_slice())).collect();
                let missing = wanted.keys().filter(|k| !found.contains_key(k.as_str())).count();
                let unexpected = found.keys().filter(|k| !wanted.contains_key(**k)).count();
                let shapes = wanted
                    .iter()
                    .filter(|(k, s)| found.get(k.as_str()).is_some_and(|f| *f != s.as_slice()))
                    .count();
                if missing + unexpected + shapes == 0 {
                    Ok(wanted.len())
                } else {
                    Err(format!(
                        "{missing} of {} tensors missing, {unexpected} unexpected, {shapes} with \
                         other shapes",
                        wanted.len()
                    ))
                }
            }
        }
    }
}

/// A store error's reason without its `cannot read weights:` preamble (the caller names the
/// file and the situation).
fn store_reason(e: &WeightsError) -> String {
    match e {
        WeightsError::Store(reason) => reason.clone(),
        other => other.to_string(),
    }
}

/// Trainable parameters (conv/linear weights and biases, BN γ/β; not the running statistics),
/// the count the spec's §11 uses.
pub fn trainable_parameter_count<M: Module>(model: &M) -> usize {
    model
        .collect(None, None, true)
        .into_iter()
        .filter(|t| !t.name.ends_with("running_mean") && !t.name.ends_with("running_var"))
        .map(|t| t.shape.num_elements())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefix_rules() {
        assert!(remapping("").is_empty());
        assert_eq!(regex_escape("backbone."), "backbone\\.");
        assert_eq!(official_key("backbone.", "layer1.0.bn1.gamma"), "backbone.layer1.0.bn1.weight");
        assert_eq!(official_key("", "bn1.beta"), "bn1.bias");
        assert_eq!(official_key("x.", "conv1.weight"), "x.conv1.weight");
    }
}
