//! Weight import/export in the official PyTorch format — the crate's only IO.
//!
//! Import is **strict**: every parameter of the model must be found with the right shape, and
//! the only file keys allowed to stay unused are [`IGNORED_KEYS`] (and any
//! `*.num_batches_tracked`). Files are found by the one checkpoint resolver of `grouprec-io`
//! (bare state dicts, `model` / `state_dict` / `model_state_dict` wrappers, `module.` and other
//! prefixes, zip / legacy / safetensors, fp16), whose key check explains a mismatch before
//! any data is read. Export writes safetensors with the official key names and
//! PyTorch layouts (Linear `(out, in)`, LayerNorm `weight`/`bias`), so the official model
//! loads it, and burn's native burnpack record.
//!
//! Both the head alone ([`RelationHead`]: `relation_head` checkpoints, head-only files) and
//! the full models ([`GroupRec`]: `backbone.*` + the head's keys, e.g. a `relation` or
//! `relation_joint` checkpoint) go through the same [`KEY_TABLE`]. A "missing" error of a full
//! model names the keys as the official checkpoint spells them.

use std::path::{Path, PathBuf};

use burn::store::{
    ApplyResult, BurnToPyTorchAdapter, BurnpackStore, KeyRemapper, ModuleSnapshot, ModuleStore,
    SafetensorsStore,
};

use grouprec_backbone::load_pretrained_backbone;
use grouprec_io::{CheckpointError, CheckpointSpec, Expected};
use grouprec_store::{
    StoreSettings, WeightSource, apply_source, official_norm_name, with_batchnorm_counters,
};

use crate::full::GroupRec;
use crate::head::RelationHead;

/// Official checkpoint keys that carry no network weights (the unused SMPL buffers the
/// official code leaves in every checkpoint).
pub const IGNORED_KEYS: [&str; 3] = ["smpl.pose", "smpl.shape", "smpl.name"];

/// Suffix of BatchNorm counters, which burn does not have.
pub const IGNORED_SUFFIX: &str = ".num_batches_tracked";

/// Where a [`KEY_TABLE`] rule applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scope {
    /// Every head file, alone or inside a full model.
    Head,
    /// Full models ([`GroupRec`]) only: applied after the head rules on import, before them on
    /// export.
    FullModel,
}

/// Official key ↔ burn path, one `(scope, official regex, burn replacement, burn regex,
/// official replacement)` per line — all key remapping of this crate, plus the generated
/// per-module rules of [`hyper_rules`]. Everything not listed is identical on both sides
/// (the backbone's own paths are its official keys, see `grouprec-backbone`).
const KEY_TABLE: [(Scope, &str, &str, &str, &str); 7] = [
    // nn.Sequential(LayerNorm, Linear): index 0 is the LayerNorm → field `norm`.
    (
        Scope::Head,
        r"^(project|project1|head|shape_head|cam_head)\.0\.",
        "${1}.norm.",
        r"^(project|project1|head|shape_head|cam_head)\.norm\.",
        "${1}.0.",
    ),
    // … index 1 is the Linear → field `fc`.
    (
        Scope::Head,
        r"^(project|project1|head|shape_head|cam_head)\.1\.",
        "${1}.fc.",
        r"^(project|project1|head|shape_head|cam_head)\.fc\.",
        "${1}.1.",
    ),
    // CamelCase `init_MLP` → snake_case field.
    (Scope::Head, r"\.init_MLP\.", ".init_mlp.", r"\.init_mlp\.", ".init_MLP."),
    // CamelCase `MLP_distribution` → snake_case field.
    (
        Scope::Head,
        r"\.MLP_distribution\.",
        ".mlp_distribution.",
        r"\.mlp_distribution\.",
        ".MLP_distribution.",
    ),
    // CamelCase `MLP_factor` → snake_case field.
    (Scope::Head, r"\.MLP_factor\.", ".mlp_factor.", r"\.mlp_factor\.", ".MLP_factor."),
    // Full model: the head's official keys sit at the top level of the state dict, its burn
    // paths under the `head.` field …
    (Scope::FullModel, r"^", "head.", r"^head\.", ""),
    // … except the backbone's `backbone.*`, the same on both sides (its enum variant is
    // skipped). On export the rule is the identity.
    (Scope::FullModel, r"^head\.backbone\.", "backbone.", r"^backbone\.", "backbone."),
];

pub use crate::relation::hyper_module_name;

/// The hyper modules live in one `Vec` field, so `past_encoder.interaction_hyperK.` (official)
/// ↔ `past_encoder.interaction_hyper.{K-1}.` (burn); one rule pair per module.
fn hyper_rules(count: usize) -> Vec<(String, String, String, String)> {
    (0..count)
        .map(|i| {
            let name = hyper_module_name(i);
            (
                format!(r"^past_encoder\.{name}\."),
                format!("past_encoder.interaction_hyper.{i}."),
                format!(r"^past_encoder\.interaction_hyper\.{i}\."),
                format!("past_encoder.{name}."),
            )
        })
        .collect()
}

/// The rules of `scope` in table order, import or export direction.
fn table_rules(scope: Scope, import: bool) -> impl Iterator<Item = (String, String)> {
    KEY_TABLE.iter().filter(move |row| row.0 == scope).map(move |&(_, a, b, c, d)| {
        if import { (a.to_owned(), b.to_owned()) } else { (c.to_owned(), d.to_owned()) }
    })
}

fn head_rules(hyper_modules: usize, import: bool) -> Vec<(String, String)> {
    let mut rules: Vec<(String, String)> = table_rules(Scope::Head, import).collect();
    for (a, b, c, d) in hyper_rules(hyper_modules) {
        rules.push(if import { (a, b) } else { (c, d) });
    }
    rules
}

fn remapper(model: &RelationHead, import: bool) -> Result<KeyRemapper, WeightsError> {
    let rules = head_rules(model.past_encoder.interaction_hyper.len(), import);
    KeyRemapper::from_patterns(rules).map_err(|e| WeightsError::Store(e.to_string()))
}

/// Prefix of the backbone's keys in a full model's state dict.
const BACKBONE_PREFIX: &str = grouprec_backbone::OFFICIAL_PREFIX;

/// The rules of a full model: official key ↔ burn path, in application order.
fn full_rules(model: &GroupRec, import: bool) -> Vec<(String, String)> {
    let head = head_rules(model.head.past_encoder.interaction_hyper.len(), import);
    let full = table_rules(Scope::FullModel, import);
    if import { head.into_iter().chain(full).collect() } else { full.chain(head).collect() }
}

/// The remapper of a full model: official key ↔ burn path.
fn full_remapper(model: &GroupRec, import: bool) -> Result<KeyRemapper, WeightsError> {
    KeyRemapper::from_patterns(full_rules(model, import))
        .map_err(|e| WeightsError::Store(e.to_string()))
}

/// Why weights could not be imported or exported.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The checkpoint could not be resolved, holds NaN/inf, or its keys do not fit (closest
    /// keys and likely cause in the message).
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A backbone-only import failed.
    #[error(transparent)]
    Backbone(#[from] grouprec_store::WeightsError),
    /// The file could not be read or written, or is not in the expected format.
    #[error("{path}: {reason}")]
    File {
        /// File concerned.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Internal store error.
    #[error("weight store: {0}")]
    Store(String),
    /// Model parameters absent from the file (burn paths).
    #[error("missing keys: {}", .0.join(", "))]
    Missing(Vec<String>),
    /// Parameters whose shape (or dtype) differs.
    #[error("mismatched tensors: {}", .0.join("; "))]
    Mismatch(Vec<String>),
    /// File keys that match no parameter and are not in the ignore list (as the file spells
    /// them).
    #[error("unexpected keys: {}", .0.join(", "))]
    Unexpected(Vec<String>),
    /// The architecture to read into is invalid.
    #[error("model config: {0}")]
    Config(String),
    /// A full model's file (`backbone.*` keys) that does not import as the full model.
    #[error(
        "the file holds a full model ({backbone_keys} backbone.* keys) that does not import as \
         the full {model} model: {source}"
    )]
    NotFull {
        /// `backbone.*` keys of the file.
        backbone_keys: usize,
        /// The architecture tried.
        model: crate::ModelKind,
        /// Why the full import failed.
        source: Box<WeightsError>,
    },
}

impl WeightsError {
    /// A configuration error (e.g. `ModelConfigError`) as a weights error.
    pub fn config(e: impl std::fmt::Display) -> Self {
        Self::Config(e.to_string())
    }
}

pub(crate) fn is_ignored(key: &str) -> bool {
    IGNORED_KEYS.contains(&key) || key.ends_with(IGNORED_SUFFIX)
}

/// What a successful strict import did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ImportReport {
    /// Number of model tensors set from the file (every parameter of the model).
    pub applied: usize,
    /// File keys left unused because they are allowed to be ([`IGNORED_KEYS`],
    /// `*.num_batches_tracked`, a backbone-only load's classifier), sorted.
    pub ignored: Vec<String>,
    /// The checkpoint resolver's account of the file: container, where the state dict was,
    /// prefixes stripped or added, precisions converted (empty for burnpack records).
    pub source: String,
}

impl std::fmt::Display for ImportReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if !self.source.is_empty() {
            write!(f, "{}; ", self.source)?;
        }
        write!(f, "{} tensors applied", self.applied)?;
        let counters = self.ignored.iter().filter(|k| k.ends_with(IGNORED_SUFFIX)).count();
        let named: Vec<&str> = self
            .ignored
            .iter()
            .filter(|k| !k.ends_with(IGNORED_SUFFIX))
            .map(String::as_str)
            .collect();
        if counters > 0 {
            write!(f, ", {counters} BatchNorm counters ignored")?;
        }
        if !named.is_empty() {
            write!(f, ", ignored: {}", named.join(", "))?;
        }
        Ok(())
    }
}

/// How [`RelationHead::import`] / [`GroupRec::import`] read a file, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightFormat {
    /// A checkpoint with the official keys, read through the checkpoint resolver (container
    /// from the content: torch zip or legacy — `.pkl`, `.pth`, `.pt`, `.tar`, `.ckpt`, `.bin`
    /// are only names — or safetensors).
    Checkpoint,
    /// burn's native burnpack record (`.bpk`), burn paths and layouts.
    Burnpack,
}

impl WeightFormat {
    /// The format of `path`, from its extension.
    pub fn detect(path: &Path) -> Result<Self, WeightsError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("bpk") => Ok(Self::Burnpack),
            _ => Ok(Self::Checkpoint),
        }
    }
}

/// The head's key rules (official → burn) as burn-store patterns.
fn import_rules(model: &RelationHead) -> Vec<(String, String)> {
    head_rules(model.past_encoder.interaction_hyper.len(), true)
}

/// Store settings of the head alone (it has no enum and no `None` slots; these are the
/// stores' defaults, kept as they were before the resolver).
const HEAD_STORE: StoreSettings =
    StoreSettings { skip_enum_variants: false, contiguous_indices: true };

/// Turns an [`ApplyResult`] into the strict verdict. `file_names` maps the unused keys (seen
/// after the import remap, i.e. as burn paths) back to the file's own spelling.
fn strict(
    result: ApplyResult,
    file_names: Option<&KeyRemapper>,
) -> Result<ImportReport, WeightsError> {
    if !result.errors.is_empty() {
        return Err(WeightsError::Mismatch(
            result.errors.iter().map(ToString::to_string).collect(),
        ));
    }
    if !result.missing.is_empty() {
        return Err(WeightsError::Missing(result.missing.into_iter().map(|(k, _)| k).collect()));
    }
    let respell = |key: String| match file_names {
        Some(remapper) => remapper
            .to_regex_pairs()
            .iter()
            .fold(key, |k, (re, to)| re.replace_all(&k, to.as_str()).into_owned()),
        None => key,
    };
    let (mut ignored, unexpected): (Vec<String>, Vec<String>) =
        result.unused.into_iter().map(respell).partition(|k| is_ignored(k));
    if !unexpected.is_empty() {
        return Err(WeightsError::Unexpected(unexpected));
    }
    ignored.sort();
    Ok(ImportReport { applied: result.applied.len(), ignored, source: String::new() })
}

fn file_error(path: &Path, e: impl std::fmt::Display) -> WeightsError {
    WeightsError::File { path: path.to_owned(), reason: e.to_string() }
}

impl RelationHead {
    /// Imports weights strictly from any [`WeightFormat`] (chosen by extension) and reports
    /// what was applied and ignored. Returns a new head; `self` only supplies the architecture.
    pub fn import(&self, path: &Path) -> Result<(Self, ImportReport), WeightsError> {
        self.import_checkpoint(&CheckpointSpec::new(path))
    }

    /// Imports a checkpoint found by the resolver (`spec`: file, state-dict key, prefixes)
    /// strictly: the keys are checked against the head's official keys first (closest keys and
    /// the likely cause on a mismatch), tensors with NaN/inf are refused.
    pub fn import_checkpoint(
        &self,
        spec: &CheckpointSpec,
    ) -> Result<(Self, ImportReport), WeightsError> {
        if WeightFormat::detect(&spec.path)? == WeightFormat::Burnpack {
            return self.import_burnpack(&spec.path);
        }
        let resolved = grouprec_io::resolve(spec)?;
        let shapes = self.official_shapes()?;
        resolved.check_keys(&Expected { shapes: &shapes, ignorable: &is_ignored, scope: None })?;
        let source = WeightSource::Checkpoint(Box::new(resolved));
        let describe = source.describe();
        let respell = remapper(self, false)?;
        let mut model = self.clone();
        let result = apply_source(&mut model, source, &import_rules(self), HEAD_STORE)?;
        let mut report = strict(result, Some(&respell))?;
        report.source = describe;
        Ok((model, report))
    }

    /// Loads an official checkpoint (`torch.save({'model': state_dict, …})`, or any layout the
    /// resolver finds) — e.g. `relation_head_checkpoint.pkl`. Returns a new head; `self` only
    /// supplies the architecture.
    pub fn load_checkpoint(&self, path: &Path) -> Result<Self, WeightsError> {
        self.import_checkpoint(&CheckpointSpec::new(path)).map(|(m, _)| m)
    }

    /// Loads a PyTorch state dict under `top_level_key` (`None`: found by the resolver).
    pub fn load_pytorch(
        &self,
        path: &Path,
        top_level_key: Option<&str>,
    ) -> Result<Self, WeightsError> {
        self.import_pytorch(path, top_level_key).map(|(m, _)| m)
    }

    /// [`Self::load_pytorch`] with its report.
    pub fn import_pytorch(
        &self,
        path: &Path,
        top_level_key: Option<&str>,
    ) -> Result<(Self, ImportReport), WeightsError> {
        let spec =
            CheckpointSpec { key: top_level_key.map(str::to_owned), ..CheckpointSpec::new(path) };
        self.import_checkpoint(&spec)
    }

    /// Loads safetensors with the official key names and PyTorch layouts.
    pub fn load_safetensors(&self, path: &Path) -> Result<Self, WeightsError> {
        self.import_safetensors(path).map(|(m, _)| m)
    }

    /// [`Self::load_safetensors`] with its report.
    pub fn import_safetensors(&self, path: &Path) -> Result<(Self, ImportReport), WeightsError> {
        self.import_checkpoint(&CheckpointSpec::new(path))
    }

    /// The official keys and PyTorch-layout shapes of every tensor the head loads, sorted.
    pub fn official_shapes(&self) -> Result<Vec<(String, Vec<usize>)>, WeightsError> {
        Ok(shapes_under(self, &remapper(self, false)?))
    }

    /// Writes safetensors with the official key names and PyTorch layouts, atomically
    /// (burn-store writes a sibling temporary file and renames it).
    pub fn save_safetensors(&self, path: &Path) -> Result<(), WeightsError> {
        let mut store = SafetensorsStore::from_file(path)
            .with_to_adapter(BurnToPyTorchAdapter)
            .remap(remapper(self, false)?)
            .metadata("format", "pt")
            .overwrite(true);
        self.save_into(&mut store).map_err(|e| file_error(path, e))
    }

    /// Writes burn's native burnpack record (burn paths, burn layouts).
    pub fn save_burnpack(&self, path: &Path) -> Result<(), WeightsError> {
        let mut store = BurnpackStore::from_file(path).overwrite(true);
        self.save_into(&mut store).map_err(|e| file_error(path, e))
    }

    /// Loads a burnpack record written by [`Self::save_burnpack`], strictly.
    pub fn load_burnpack(&self, path: &Path) -> Result<Self, WeightsError> {
        self.import_burnpack(path).map(|(m, _)| m)
    }

    /// [`Self::load_burnpack`] with its report.
    pub fn import_burnpack(&self, path: &Path) -> Result<(Self, ImportReport), WeightsError> {
        let mut store = BurnpackStore::from_file(path).validate(false).allow_partial(true);
        self.apply(path, &mut store, false)
    }

    /// Applies `store` to a copy of `self` and judges the result strictly; `official` files
    /// get their unused keys reported with the official names.
    fn apply<S: ModuleStore>(
        &self,
        path: &Path,
        store: &mut S,
        official: bool,
    ) -> Result<(Self, ImportReport), WeightsError> {
        let respell = if official { Some(remapper(self, false)?) } else { None };
        let mut model = self.clone();
        let result = model.load_from(store).map_err(|e| file_error(path, e))?;
        let report = strict(result, respell.as_ref())?;
        Ok((model, report))
    }
}

/// Official key names of a head's parameters, as [`RelationHead::save_safetensors`] writes
/// them (sorted).
pub fn official_keys(model: &RelationHead) -> Result<Vec<String>, WeightsError> {
    let mut store = SafetensorsStore::from_bytes(None)
        .with_to_adapter(BurnToPyTorchAdapter)
        .remap(remapper(model, false)?);
    model.save_into(&mut store).map_err(|e| WeightsError::Store(e.to_string()))?;
    let bytes = store.get_bytes().map_err(|e| WeightsError::Store(e.to_string()))?;
    let mut keys: Vec<String> = SafetensorsStore::from_bytes(Some(bytes))
        .keys()
        .map_err(|e| WeightsError::Store(e.to_string()))?;
    keys.sort();
    Ok(keys)
}

/// burn-store settings shared by every full-model store: the backbone's enum variant is not
/// part of the keys, and `transition2.2` must keep its index (see `grouprec-backbone`).
macro_rules! full_store {
    ($store:expr) => {
        $store.skip_enum_variants(true).map_indices_contiguous(false)
    };
}

/// Every tensor of `model` as `export` (burn path → official key) names it, with its PyTorch
/// shape, sorted by key; no data is serialised.
fn shapes_under<M: ModuleSnapshot>(model: &M, export: &KeyRemapper) -> Vec<(String, Vec<usize>)> {
    let pairs = export.to_regex_pairs();
    let mut out: Vec<(String, Vec<usize>)> = model
        .collect(None, Some(Box::new(BurnToPyTorchAdapter)), true)
        .into_iter()
        .map(|t| {
            let key = pairs
                .iter()
                .fold(t.name.clone(), |k, (re, to)| re.replace_all(&k, to.as_str()).into_owned());
            (key, t.shape.to_vec())
        })
        .collect();
    out.sort();
    out
}

/// A burn path in a "missing" report, spelled as the official checkpoint spells it.
fn official_spelling(remapper: &KeyRemapper, path: &str) -> String {
    remapper
        .to_regex_pairs()
        .iter()
        .fold(official_norm_name(path), |k, (re, to)| re.replace_all(&k, to.as_str()).into_owned())
}

impl GroupRec {
    /// Imports a full official checkpoint strictly, the format chosen by extension
    /// ([`WeightFormat`]): every parameter of backbone and head must be found with the right
    /// shape; only [`IGNORED_KEYS`] and `*.num_batches_tracked` may stay unused. Errors name
    /// the keys as the file spells them. Returns a new model; `self` only supplies the
    /// architecture.
    pub fn import(&self, path: &Path) -> Result<(Self, ImportReport), WeightsError> {
        self.import_checkpoint(&CheckpointSpec::new(path))
    }

    /// Imports a checkpoint found by the resolver (`spec`: file, state-dict key, prefixes)
    /// strictly as [`Self::import`], the keys checked against the model's official keys before
    /// any data is read.
    pub fn import_checkpoint(
        &self,
        spec: &CheckpointSpec,
    ) -> Result<(Self, ImportReport), WeightsError> {
        let path = spec.path.as_path();
        if WeightFormat::detect(path)? == WeightFormat::Burnpack {
            let mut store = BurnpackStore::from_file(path).validate(false).allow_partial(true);
            let mut model = self.clone();
            let result = model.load_from(&mut store).map_err(|e| file_error(path, e))?;
            return Ok((model, strict(result, None)?));
        }
        let resolved = grouprec_io::resolve(spec)?;
        let shapes = self.official_shapes()?;
        resolved.check_keys(&Expected { shapes: &shapes, ignorable: &is_ignored, scope: None })?;
        self.import_source(WeightSource::Checkpoint(Box::new(resolved)))
    }

    /// Backbone-only start (the official trainer's `pretrain_dir`): the backbone's weights from
    /// `spec` — the `backbone.*` keys of a full checkpoint, or a backbone state dict whose keys
    /// are the backbone's own (torchvision ResNet-50, HRNet-W48-C ImageNet weights), its
    /// classifier `fc.*` / `classifier.*` dropped and reported — strictly for every backbone
    /// tensor; the head keeps its weights.
    pub fn import_backbone_checkpoint(
        &self,
        spec: &CheckpointSpec,
    ) -> Result<(Self, ImportReport), WeightsError> {
        let resolved = grouprec_io::resolve(spec)?;
        let prefix = if resolved.tensors.keys().any(|k| k.starts_with(BACKBONE_PREFIX)) {
            BACKBONE_PREFIX
        } else {
            ""
        };
        let mut model = self.clone();
        let report = load_pretrained_backbone(
            &mut model.backbone,
            WeightSource::Checkpoint(Box::new(resolved)),
            prefix,
        )?;
        let mut ignored = report.dropped.clone();
        ignored.sort();
        let mut source = report.source.clone();
        if report.outside_prefix > 0 {
            source
                .push_str(&format!(", {} keys outside `backbone.` skipped", report.outside_prefix));
        }
        source.push_str(", backbone only");
        Ok((model, ImportReport { applied: report.applied, ignored, source }))
    }

    /// Imports official-key weights from any [`WeightSource`] (a resolved checkpoint file or
    /// safetensors bytes), strictly as [`Self::import`].
    pub fn import_source(
        &self,
        source: WeightSource,
    ) -> Result<(Self, ImportReport), WeightsError> {
        let describe = source.describe();
        let respell = full_remapper(self, false)?;
        let mut model = self.clone();
        let result =
            apply_source(&mut model, source, &full_rules(self, true), StoreSettings::OFFICIAL)?;
        let mut report = match strict(result, Some(&respell)) {
            Err(WeightsError::Missing(keys)) => Err(WeightsError::Missing(
                keys.iter().map(|k| official_spelling(&respell, k)).collect(),
            )),
            other => other,
        }?;
        report.source = describe;
        Ok((model, report))
    }

    /// The whole model as an official-key, PyTorch-layout safetensors container
    /// (`backbone.*` + the head's keys), as the official `model.state_dict()` names them,
    /// BatchNorm counters included (int64 zeros: burn keeps none), so PyTorch's strict
    /// `load_state_dict` accepts it. The official SMPL buffers (`smpl.*`) are left out: the
    /// official loader keeps only the keys its model has, and [`Self::import`] ignores them.
    pub fn to_safetensors_bytes(&self) -> Result<Vec<u8>, WeightsError> {
        let mut store = full_store!(SafetensorsStore::from_bytes(None))
            .with_to_adapter(BurnToPyTorchAdapter)
            .remap(full_remapper(self, false)?)
            .metadata("format", "pt");
        self.save_into(&mut store).map_err(|e| WeightsError::Store(e.to_string()))?;
        let bytes = store.get_bytes().map_err(|e| WeightsError::Store(e.to_string()))?;
        Ok(with_batchnorm_counters(&bytes)?)
    }

    /// Writes [`Self::to_safetensors_bytes`] to `path` atomically.
    pub fn save_safetensors(&self, path: &Path) -> Result<(), WeightsError> {
        let bytes = self.to_safetensors_bytes()?;
        grouprec_io::write_atomic(path, &bytes).map_err(|e| file_error(path, e.source))
    }

    /// Writes burn's native burnpack record (burn paths, burn layouts).
    pub fn save_burnpack(&self, path: &Path) -> Result<(), WeightsError> {
        let mut store = BurnpackStore::from_file(path).overwrite(true);
        self.save_into(&mut store).map_err(|e| file_error(path, e))
    }

    /// The official keys and PyTorch-layout shapes of every tensor [`Self::save_safetensors`]
    /// writes, sorted by key (computed without serialising any data).
    pub fn official_shapes(&self) -> Result<Vec<(String, Vec<usize>)>, WeightsError> {
        Ok(shapes_under(self, &full_remapper(self, false)?))
    }
}
