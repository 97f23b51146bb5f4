//! Image backbones (HRNet-W48-C, ResNet-50) as burn-nn modules whose parameter paths are the official state-dict keys — no GroupRec head, no IO beyond weight import.
//!
//! * [`Hrnet`] ([`HrnetConfig::w48`]): `cls_hrnet.py` without classifier, 256×192 crops →
//!   2048-d features (`relation`).
//! * [`Resnet`] ([`ResnetConfig::resnet50`], [`ResnetConfig::resnet50_relation_joint`]):
//!   SPIN's ResNet-50 without fc, 224×224 crops → 2048-d (`relation_joint`).
//! * [`load_weights`]: strict import of official checkpoints (any layout the checkpoint
//!   resolver of `grouprec-io` finds, optionally full-model dicts with a `backbone.` prefix);
//!   [`load_pretrained_backbone`] for ImageNet checkpoints (classifier dropped);
//!   [`apply_source`], the one burn-store import every model crate goes through.
//!
//! A module path (`transition2.2.0.0.weight`, `layer1.0.downsample.1.running_var`) is the
//! official key without its prefix; BatchNorm's `weight`/`bias` are burn's `gamma`/`beta`,
//! which burn-store's PyTorch adapters translate. BatchNorm runs on running statistics whenever
//! the device is not an autodiff device, i.e. in every inference use here.
#![warn(missing_docs)]

mod blocks;
mod hrnet;
mod resnet;
mod weights;

pub use blocks::{BasicBlock, Bottleneck, ConvBn};
pub use hrnet::{Fuse, HrModule, Hrnet, HrnetConfig, Transition};
pub use resnet::{ResBlock, Resnet, ResnetConfig};
pub use weights::{
    CLASSIFIER_PREFIXES, IGNORED_KEY_SUFFIXES, ImportReport, KeyMismatch, OFFICIAL_PREFIX,
    ShapeMismatch, StoreSettings, WeightSource, WeightsError, apply_source, export_safetensors,
    load_pretrained_backbone, load_weights, state_dict_shapes, trainable_parameter_count,
    with_batchnorm_counters,
};

#[cfg(test)]
mod tests;
