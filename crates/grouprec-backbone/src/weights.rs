//! Strict import of official (PyTorch-layout) weights into the backbones via burn-store.
//!
//! The module paths already *are* the official keys minus the prefix (see the crate docs), so
//! the only remapping is the prefix handling in [`remapping`]. Strictness is ours, not
//! burn-store's: the stores are opened with `allow_partial(true)` / `validate(false)` so that
//! every problem comes back in the [`ApplyResult`] and is reported at once, by official key.

use std::fmt;
use std::path::PathBuf;

use burn::module::Module;
use burn::store::{
    ApplyError, ApplyResult, BurnToPyTorchAdapter, ModuleSnapshot, PyTorchToBurnAdapter,
    PytorchStore, SafetensorsStore,
};

/// Prefix of the backbone's keys in a full official `relation` / `relation_joint` state dict.
pub const OFFICIAL_PREFIX: &str = "backbone.";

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
        // 1. Tag every key as lying outside the backbone …
        ("^".to_owned(), OUTSIDE.to_owned()),
        // 2. … then strip tag and prefix from the backbone's own keys (`backbone.conv1.weight`
        //    → `conv1.weight`). Tagged leftovers are reported as unused and then ignored.
        (format!("^{}{}", regex_escape(OUTSIDE), regex_escape(prefix)), String::new()),
    ]
}

/// Escapes regex metacharacters (the prefix is literal text, e.g. `backbone.`).
fn regex_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len() * 2);
    for c in s.chars() {
        if "\\.+*?()|[]{}^$".contains(c) {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

/// Where weights come from. All sources hold PyTorch-layout tensors under official keys.
#[derive(Debug, Clone)]
pub enum WeightSource {
    /// A `.safetensors` file.
    SafetensorsFile(PathBuf),
    /// An in-memory safetensors container.
    SafetensorsBytes(Vec<u8>),
    /// A PyTorch checkpoint (`torch.save`, zip or legacy format).
    Pytorch {
        /// The file.
        path: PathBuf,
        /// Dictionary holding the state dict, e.g. `model` for the official trainer's
        /// `{'model': …, 'optimizer': …}`; `None` when the file is the state dict itself.
        top_level_key: Option<String>,
    },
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
    /// The source could not be opened or parsed.
    #[error("cannot read weights: {0}")]
    Store(String),
    /// Keys or shapes do not match the model.
    #[error("weights do not match the model: {0}")]
    Mismatch(Box<KeyMismatch>),
}

/// Loads `source` into `model`, strictly.
///
/// `prefix` is the part of the keys to strip (e.g. [`OFFICIAL_PREFIX`] for a full official
/// checkpoint, `""` for a backbone-only file). Keys outside a non-empty prefix are ignored;
/// inside it, every model tensor must be present with the right shape and every key must be
/// used, except those ending in [`IGNORED_KEY_SUFFIXES`].
pub fn load_weights<M: Module>(
    model: &mut M,
    source: WeightSource,
    prefix: &str,
) -> Result<ImportReport, WeightsError> {
    let rules = remapping(prefix);
    let result = match source {
        WeightSource::SafetensorsFile(path) => {
            apply_safetensors(model, SafetensorsStore::from_file(path), &rules)?
        }
        WeightSource::SafetensorsBytes(bytes) => {
            apply_safetensors(model, SafetensorsStore::from_bytes(Some(bytes)), &rules)?
        }
        WeightSource::Pytorch { path, top_level_key } => {
            let mut store = PytorchStore::from_file(path)
                .skip_enum_variants(true)
                .map_indices_contiguous(false)
                .allow_partial(true)
                .validate(false);
            if let Some(key) = top_level_key {
                store = store.with_top_level_key(key);
            }
            for (from, to) in &rules {
                store = store.with_key_remapping(from, to.clone());
            }
            // PytorchStore always applies PyTorchToBurnAdapter.
            model.load_from(&mut store).map_err(|e| WeightsError::Store(e.to_string()))?
        }
    };
    check(result, prefix)
}

fn apply_safetensors<M: Module>(
    model: &mut M,
    store: SafetensorsStore,
    rules: &[(String, String)],
) -> Result<ApplyResult, WeightsError> {
    let mut store = store
        .with_from_adapter(PyTorchToBurnAdapter)
        .skip_enum_variants(true)
        .map_indices_contiguous(false)
        .allow_partial(true)
        .validate(false);
    for (from, to) in rules {
        store = store.with_key_remapping(from, to.clone());
    }
    model.load_from(&mut store).map_err(|e| WeightsError::Store(e.to_string()))
}

/// Official name of a burn module path: BN `gamma`/`beta` back to `weight`/`bias` (only
/// BatchNorm has those names in these models), prefix restored.
fn official_key(prefix: &str, path: &str) -> String {
    let path = if let Some(p) = path.strip_suffix(".gamma") {
        format!("{p}.weight")
    } else if let Some(p) = path.strip_suffix(".beta") {
        format!("{p}.bias")
    } else {
        path.to_owned()
    };
    format!("{prefix}{path}")
}

fn check(result: ApplyResult, prefix: &str) -> Result<ImportReport, WeightsError> {
    let mut report = ImportReport { applied: result.applied.len(), ..Default::default() };
    let mut mismatch = KeyMismatch {
        missing: result.missing.iter().map(|(path, _)| official_key(prefix, path)).collect(),
        ..Default::default()
    };
    for key in &result.unused {
        if !prefix.is_empty() && key.starts_with(OUTSIDE) {
            report.outside_prefix += 1;
        } else if IGNORED_KEY_SUFFIXES.iter().any(|s| key.ends_with(s)) {
            report.ignored += 1;
        } else {
            mismatch.unexpected.push(format!("{prefix}{key}"));
        }
    }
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
/// `weight`/`bias`, PyTorch shapes (no `num_batches_tracked`). [`load_weights`] reads it back.
pub fn export_safetensors<M: Module>(model: &M, prefix: &str) -> Result<Vec<u8>, WeightsError> {
    let mut store = SafetensorsStore::from_bytes(None)
        .with_to_adapter(BurnToPyTorchAdapter)
        .skip_enum_variants(true);
    if !prefix.is_empty() {
        store = store.with_key_remapping("^", prefix.to_owned());
    }
    let store_error = |e: burn::store::SafetensorsStoreError| WeightsError::Store(e.to_string());
    model.save_into(&mut store).map_err(store_error)?;
    store.get_bytes().map_err(store_error)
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
