//! Image backbones (HRNet-W48-C, ResNet-50) as burn-nn modules whose parameter paths are the official state-dict keys — no GroupRec head, no IO beyond weight import.
//!
//! * [`Hrnet`] ([`HrnetConfig::w48`]): `cls_hrnet.py` without classifier, 256×192 crops →
//!   2048-d features (`relation`).
//! * [`Resnet`] ([`ResnetConfig::resnet50`], [`ResnetConfig::resnet50_relation_joint`]):
//!   SPIN's ResNet-50 without fc, 224×224 crops → 2048-d (`relation_joint`).
//! * [`OFFICIAL_PREFIX`] / [`load_pretrained_backbone`]: where the weights sit in the official
//!   files (full-model dicts, ImageNet checkpoints with a classifier); the import itself is
//!   `grouprec-store`'s.
//!
//! A module path (`transition2.2.0.0.weight`, `layer1.0.downsample.1.running_var`) is the
//! official key without its prefix; BatchNorm's `weight`/`bias` are burn's `gamma`/`beta`,
//! which burn-store's PyTorch adapters translate. BatchNorm runs on running statistics whenever
//! the device is not an autodiff device, i.e. in every inference use here.
#![warn(missing_docs)]

mod blocks;
mod hrnet;
mod pretrained;
mod resnet;

pub use blocks::{BasicBlock, Bottleneck, ConvBn};
pub use hrnet::{Fuse, HrModule, Hrnet, HrnetConfig, Transition};
pub use pretrained::{CLASSIFIER_PREFIXES, OFFICIAL_PREFIX, load_pretrained_backbone};
pub use resnet::{ResBlock, Resnet, ResnetConfig};

#[cfg(test)]
mod tests;
