//! Weight files as a whole: a file read strictly as whatever part of a model it holds (the
//! head alone, or backbone and head), written back in either format, and which architectures
//! a file fits — what `grouprec weights convert` and `grouprec weights inspect` run.

use std::path::Path;

use burn::prelude::*;
use grouprec_io::{CheckpointError, CheckpointSpec};
use grouprec_store::{WeightFile, WeightFileFormat};

use crate::full::GroupRec;
use crate::head::RelationHead;
use crate::model::{ModelConfig, ModelKind};
use crate::weights::{ImportReport, WeightsError, is_ignored, official_keys};

/// Weights read from a file: a head-only file, or a full model (backbone + head) for the
/// architectures that have a backbone.
#[derive(Debug)]
pub enum Weights {
    /// The relation head alone.
    Head(Box<RelationHead>),
    /// A full `relation` / `relation_joint` model.
    Full(Box<GroupRec>),
}

impl Weights {
    /// Reads `spec` (any layout the checkpoint resolver finds, or a burnpack) strictly into
    /// `config`'s head, or — when the file holds a full model and `config` has a backbone —
    /// into the full model (`backbone.*` + head keys).
    pub fn read(
        spec: &CheckpointSpec,
        config: &ModelConfig,
        device: &Device,
    ) -> Result<(Self, ImportReport), WeightsError> {
        let head = config.relation_head().map_err(WeightsError::config)?.init(device);
        let head_error = match head.import_checkpoint(spec) {
            Ok((head, report)) => return Ok((Self::Head(Box::new(head)), report)),
            Err(e) => e,
        };
        let unexpected: &[String] = match &head_error {
            WeightsError::Unexpected(keys) => keys,
            WeightsError::Checkpoint(CheckpointError::Mismatch { mismatch, .. }) => {
                &mismatch.unexpected
            }
            _ => &[],
        };
        let backbone_keys = unexpected.iter().filter(|k| k.starts_with("backbone.")).count();
        // Official files name `backbone.*` keys; a full burnpack fails the head import in
        // other ways, so the full model is tried whenever the architecture has a backbone.
        if config.backbone().map_err(WeightsError::config)?.is_some() {
            let full = GroupRec::new(config, device).map_err(WeightsError::config)?;
            match full.import_checkpoint(spec) {
                Ok((model, report)) => return Ok((Self::Full(Box::new(model)), report)),
                Err(full_error) if backbone_keys > 0 => {
                    return Err(WeightsError::NotFull {
                        backbone_keys,
                        model: config.model,
                        source: Box::new(full_error),
                    });
                }
                Err(_) => {}
            }
        } else if backbone_keys > 0 {
            return Err(WeightsError::File {
                path: spec.path.clone(),
                reason: format!(
                    "the file holds a full model ({backbone_keys} backbone.* keys), but {} has no \
                     backbone: read it as relation or relation_joint",
                    config.model
                ),
            });
        }
        Err(head_error)
    }

    /// `head` or `full model`.
    pub fn what(&self) -> &'static str {
        match self {
            Self::Head(_) => "head",
            Self::Full(_) => "full model",
        }
    }

    /// Trainable parameters.
    pub fn num_params(&self) -> usize {
        match self {
            Self::Head(h) => h.num_params(),
            Self::Full(m) => m.num_params(),
        }
    }

    /// Writes the weights as `format` (burnpack: burn paths; safetensors: official keys and
    /// PyTorch layouts), atomically.
    pub fn save(&self, path: &Path, format: WeightFileFormat) -> Result<(), WeightsError> {
        match (self, format) {
            (Self::Head(h), WeightFileFormat::Burnpack) => h.save_burnpack(path),
            (Self::Full(m), WeightFileFormat::Burnpack) => m.save_burnpack(path),
            (Self::Head(h), WeightFileFormat::Safetensors) => h.save_safetensors(path),
            (Self::Full(m), WeightFileFormat::Safetensors) => m.save_safetensors(path),
        }
    }

    /// Tensors [`Self::save`] writes as safetensors: the official keys, and for a full model
    /// the BatchNorm counters the export adds.
    pub fn official_key_count(&self) -> Result<usize, WeightsError> {
        match self {
            Self::Head(h) => Ok(official_keys(h)?.len()),
            Self::Full(m) => {
                let shapes = m.official_shapes()?;
                let counters = shapes.iter().filter(|(k, _)| k.ends_with(".running_var")).count();
                Ok(shapes.len() + counters)
            }
        }
    }
}

/// Which part of an architecture a file was compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The relation head alone.
    Head,
    /// Backbone and head.
    Full,
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Head => "head",
            Self::Full => "full model",
        })
    }
}

/// A file compared with one architecture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fit {
    /// The architecture.
    pub kind: ModelKind,
    /// Head or full model.
    pub part: Part,
    /// `Ok`: tensors matched; `Err`: what differs, in one line.
    pub verdict: Result<usize, String>,
}

/// Compares `file` with the official heads of `kinds` and — when the file has `backbone.*`
/// keys (a checkpoint) or any key under `backbone.` (a record) — their full models, without
/// reading tensor data.
pub fn fits(
    file: &WeightFile,
    kinds: &[ModelKind],
    device: &Device,
) -> Result<Vec<Fit>, WeightsError> {
    let full_file = file.entries().iter().any(|e| e.key.starts_with("backbone."));
    let mut out = Vec::new();
    for &kind in kinds {
        let config = ModelConfig::official(kind);
        let head = config.relation_head().map_err(WeightsError::config)?.init(device);
        let verdict = file.fits(&head, &head.official_shapes()?, &is_ignored);
        out.push(Fit { kind, part: Part::Head, verdict });
        if full_file && kind.official_backbone().is_some() {
            let model = GroupRec::official(kind, device);
            let verdict = file.fits(&model, &model.official_shapes()?, &is_ignored);
            out.push(Fit { kind, part: Part::Full, verdict });
        }
    }
    Ok(out)
}
