//! Checkpoints: what a file holds (format, keys and shapes), which model it is (size, classes,
//! family → preprocessing), strict import and official-key export.
//!
//! Files are found by the one checkpoint resolver ([`grouprec_io::resolve`]: safetensors, torch
//! zip / legacy, the trainers' `{'model': …}` dict, bare state dicts, `module.` prefixes, a
//! named key). Import goes through [`grouprec_store::load_weights`] with an empty prefix: the module
//! paths are the official keys (`backbone.backbone.stem.conv.conv.weight`, `head.cls_preds.0.bias`),
//! BatchNorm `weight`/`bias` are burn's `gamma`/`beta` (translated by burn-store's PyTorch
//! adapters), and every problem is reported at once by official key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use grouprec_io::{CheckpointSpec, Resolved};
use grouprec_store::{
    WeightSource, burnpack_entries, export_safetensors, load_burnpack, load_weights, save_burnpack,
    state_dict_shapes,
};

use crate::{DetectError, Preprocessing, Yolox, YoloxConfig, YoloxSize};

/// Key whose output channels give the width (`int(64 · width)`).
pub const STEM_KEY: &str = "backbone.backbone.stem.conv.conv.weight";
/// Key whose output channels give the class count.
pub const CLASSES_KEY: &str = "head.cls_preds.0.weight";

/// Who trained a checkpoint, as far as the file tells: it decides the preprocessing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectorKind {
    /// ByteTrack's person detectors (one class): `legacy` preprocessing (RGB, `/255`,
    /// ImageNet mean / std), the official GroupRec demo's detector.
    ByteTrack,
    /// Megvii's COCO models (80 classes, person = 0) from YOLOX ≥ 0.2: raw BGR 0–255.
    Coco,
    /// Any other class count: treated like Megvii's current code (raw BGR), class 0 = person.
    Other {
        /// Classes of the head.
        num_classes: usize,
    },
}

impl DetectorKind {
    /// The family of a head with `num_classes` classes.
    pub fn from_num_classes(num_classes: usize) -> Self {
        match num_classes {
            1 => Self::ByteTrack,
            80 => Self::Coco,
            n => Self::Other { num_classes: n },
        }
    }

    /// The preprocessing this family was trained with.
    pub fn preprocessing(self) -> Preprocessing {
        match self {
            Self::ByteTrack => Preprocessing::Legacy,
            Self::Coco | Self::Other { .. } => Preprocessing::Raw,
        }
    }
}

/// The on-disk container of a checkpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CheckpointFormat {
    /// `.safetensors` with official keys.
    Safetensors,
    /// `torch.save` (zip or legacy pickle); `top_level_key` is the dictionary holding the
    /// state dict (`Some("model")` for trainer checkpoints, `None` for a bare state dict).
    Pytorch {
        /// See above.
        top_level_key: Option<String>,
    },
    /// burn's native burnpack record (`.bpk`), burn paths and layouts.
    Burnpack,
}

/// A checkpoint's keys and PyTorch shapes, read without loading tensor data.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The file.
    pub path: PathBuf,
    /// Its container.
    pub format: CheckpointFormat,
    /// Official key → PyTorch shape, every tensor of the state dict (after renaming).
    pub shapes: BTreeMap<String, Vec<usize>>,
    /// What the resolver found: container, location, prefixes.
    pub resolved: Resolved,
}

impl Checkpoint {
    /// Reads the keys and shapes of a checkpoint in any layout the resolver finds (format from
    /// the content, not the extension).
    pub fn open(path: &Path) -> Result<Self, DetectError> {
        Self::open_spec(&CheckpointSpec::new(path))
    }

    /// [`Self::open`] with the layout options (`key`, prefixes) of `spec`.
    pub fn open_spec(spec: &CheckpointSpec) -> Result<Self, DetectError> {
        let resolved = grouprec_io::resolve(spec).map_err(|e| DetectError::Checkpoint {
            path: spec.path.clone(),
            reason: strip_path(&e.to_string(), &spec.path),
        })?;
        let format = if resolved.container.is_torch() {
            CheckpointFormat::Pytorch { top_level_key: resolved.top_level_key().map(str::to_owned) }
        } else {
            CheckpointFormat::Safetensors
        };
        Ok(Self { path: resolved.path.clone(), format, shapes: resolved.shapes(), resolved })
    }

    /// The weight source [`Yolox::import`] reads this file through.
    pub fn source(&self) -> WeightSource {
        WeightSource::Checkpoint(Box::new(self.resolved.clone()))
    }

    /// The model the shapes describe, from [`config_from_shapes`].
    pub fn config(&self) -> Result<YoloxConfig, DetectError> {
        config_from_shapes(&self.shapes)
            .map_err(|reason| DetectError::Architecture { path: self.path.clone(), reason })
    }
}

/// Whether a weight file is a YOLOX, without reading tensor data: the architecture its
/// shapes imply and whether every tensor of that model is there with its shape (`Ok`:
/// tensors matched; `Err`: what differs). `Err` outright when the shapes imply no YOLOX.
pub fn fits(
    file: &grouprec_store::WeightFile,
    device: &Device,
) -> Result<(YoloxConfig, Result<usize, String>), String> {
    let shapes: BTreeMap<String, Vec<usize>> =
        file.entries().into_iter().map(|e| (e.key, e.shape)).collect();
    let config = config_from_shapes(&shapes)?;
    let model = config.init(device);
    let ignorable = |k: &str| grouprec_store::IGNORED_KEY_SUFFIXES.iter().any(|s| k.ends_with(s));
    Ok((config, file.fits(&model, &model.state_dict_shapes(), &ignorable)))
}

/// What [`Yolox::read`] found in a file.
#[derive(Debug, Clone)]
pub struct YoloxRead {
    /// The container.
    pub format: CheckpointFormat,
    /// The architecture read from the shapes.
    pub config: YoloxConfig,
    /// The strict import's counts.
    pub weights: grouprec_store::ImportReport,
}

/// The resolver's messages start with the path, which [`DetectError::Checkpoint`] prints too.
fn strip_path(message: &str, path: &Path) -> String {
    let prefix = format!("{}: ", path.display());
    message.strip_prefix(&prefix).unwrap_or(message).to_owned()
}

/// The official multipliers that give `base_depth` bottlenecks (`round(3 · depth)`).
const DEPTHS: [(usize, f64); 4] = [(1, 0.33), (2, 0.67), (3, 1.0), (4, 1.33)];

/// Infers the architecture from a state dict's keys and shapes: width from the stem's output
/// channels (`int(64 · width)`: 32 / 48 / 64 / 80 for S / M / L / X), depth from the number of
/// bottlenecks in `dark2` (1 / 2 / 3 / 4 → 0.33 / 0.67 / 1.0 / 1.33), classes from
/// `cls_preds.0`, depthwise convolutions from `dconv` keys. The strict import then checks every
/// other key against the model built from it.
pub fn config_from_shapes(shapes: &BTreeMap<String, Vec<usize>>) -> Result<YoloxConfig, String> {
    let out_channels = |key: &str| -> Result<usize, String> {
        match shapes.get(key).map(Vec::as_slice) {
            Some([c, ..]) if *c > 0 => Ok(*c),
            Some(s) => Err(format!("`{key}` has shape {s:?}")),
            None => Err(format!("no `{key}`: not a YOLOX state dict")),
        }
    };
    let stem = out_channels(STEM_KEY)?;
    let num_classes = out_channels(CLASSES_KEY)?;
    let blocks = (0..)
        .take_while(|i| {
            shapes.contains_key(&format!("backbone.backbone.dark2.1.m.{i}.conv1.conv.weight"))
        })
        .count();
    let depth =
        DEPTHS.iter().find(|(n, _)| *n == blocks).map(|&(_, d)| d).ok_or_else(|| {
            format!("{blocks} bottlenecks in dark2: no official depth multiplier")
        })?;
    let depthwise = shapes.keys().any(|k| k.contains(".dconv."));
    let width = stem as f64 / 64.0;
    // Official widths are exact in binary except 0.375 / 1.25 / 0.75 … all k/64, so the
    // channel rounding `int(c · width)` gives back exactly the checkpoint's channels.
    Ok(YoloxConfig { depth, width, num_classes, depthwise })
}

impl Yolox {
    /// Loads `source` strictly: every model tensor present with its shape, every key used
    /// (BatchNorm `num_batches_tracked` counters ignored).
    pub fn import(
        &mut self,
        source: WeightSource,
    ) -> Result<grouprec_store::ImportReport, DetectError> {
        let origin = source_name(&source);
        load_weights(self, source, "").map_err(|e| DetectError::Weights { origin, source: e })
    }

    /// The model's weights as a safetensors container under the official keys (PyTorch
    /// layout, no BatchNorm counters); [`Yolox::import`] reads it back.
    pub fn export_safetensors(&self) -> Result<Vec<u8>, DetectError> {
        export_safetensors(self, "")
            .map_err(|e| DetectError::Weights { origin: "export".into(), source: e })
    }

    /// Writes burn's native burnpack record (burn paths and layouts), atomically;
    /// [`Yolox::read`] reads it back.
    pub fn save_burnpack(&self, path: &Path) -> Result<(), DetectError> {
        save_burnpack(self, path)
            .map_err(|e| DetectError::Weights { origin: path.display().to_string(), source: e })
    }

    /// Builds the model a weight file describes and imports it strictly: a checkpoint in any
    /// layout the resolver finds, or a burnpack record (`.bpk`, whose burn paths are the
    /// official keys but for BatchNorm's `gamma`/`beta`, which the size inference does not
    /// read). Returns the file's container and architecture with the import's counts.
    pub fn read(spec: &CheckpointSpec, device: &Device) -> Result<(Self, YoloxRead), DetectError> {
        let path = spec.path.as_path();
        let is_burnpack = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("bpk"));
        if !is_burnpack {
            let checkpoint = Checkpoint::open_spec(spec)?;
            let config = checkpoint.config()?;
            let (model, weights) = Self::from_checkpoint(&checkpoint, device)?;
            return Ok((model, YoloxRead { format: checkpoint.format, config, weights }));
        }
        let origin = || path.display().to_string();
        let entries = burnpack_entries(path)
            .map_err(|e| DetectError::Weights { origin: origin(), source: e })?;
        let shapes: BTreeMap<String, Vec<usize>> =
            entries.into_iter().map(|e| (e.key, e.shape)).collect();
        let config = config_from_shapes(&shapes)
            .map_err(|reason| DetectError::Architecture { path: path.to_owned(), reason })?;
        let mut model = config.init(device);
        let weights = load_burnpack(&mut model, path)
            .map_err(|e| DetectError::Weights { origin: origin(), source: e })?;
        Ok((model, YoloxRead { format: CheckpointFormat::Burnpack, config, weights }))
    }

    /// [`Self::read`] into a given size: the file's own size must be `size` (any class count).
    pub fn read_sized(
        spec: &CheckpointSpec,
        size: YoloxSize,
        device: &Device,
    ) -> Result<(Self, YoloxRead), DetectError> {
        let (model, read) = Self::read(spec, device)?;
        let wanted = size.config(read.config.num_classes);
        let found = read.config;
        if (found.depth, found.width, found.depthwise)
            != (wanted.depth, wanted.width, wanted.depthwise)
        {
            return Err(DetectError::Size {
                path: spec.path.clone(),
                reason: format!(
                    "the file holds a YOLOX of depth {} / width {}, not {size} ({} / {})",
                    found.depth, found.width, wanted.depth, wanted.width
                ),
            });
        }
        Ok((model, read))
    }

    /// The state-dict entries an official checkpoint of this model has (official key,
    /// PyTorch shape), without BatchNorm counters.
    pub fn state_dict_shapes(&self) -> Vec<(String, Vec<usize>)> {
        state_dict_shapes(self, "")
    }

    /// Elements of the official state dict, counters included: parameters, running
    /// statistics and one `num_batches_tracked` per BatchNorm — the number YOLOX's
    /// `get_model_info`-style counts and the reference quote (99,096,484 for YOLOX-X).
    pub fn state_dict_len(&self) -> usize {
        let entries = self.state_dict_shapes();
        let batch_norms = entries.iter().filter(|(k, _)| k.ends_with(".running_var")).count();
        entries.iter().map(|(_, s)| s.iter().product::<usize>()).sum::<usize>() + batch_norms
    }

    /// Builds the model a checkpoint describes and imports it strictly.
    pub fn from_checkpoint(
        checkpoint: &Checkpoint,
        device: &Device,
    ) -> Result<(Self, grouprec_store::ImportReport), DetectError> {
        let mut model = checkpoint.config()?.init(device);
        let report = model.import(checkpoint.source())?;
        Ok((model, report))
    }
}

fn source_name(source: &WeightSource) -> String {
    source.name()
}
