//! The GroupRec relation head and its decoding into meshes — no losses, no datasets; the only IO is weight import/export in [`weights`].
//!
//! A re-implementation of the official `model/relation_head.py` (GroupRec, ICCV 2023) on burn.
//! Official module → Rust item:
//!
//! | official | Rust |
//! |---|---|
//! | `relation_head` | [`RelationHead`] (built from [`RelationHeadConfig`]) |
//! | `relation_joint` heads (`head` → 42, no `shape_head`) | [`RelationHead`] with [`HeadKind::Joints`] ([`RelationHeadConfig::relation_joint`]) |
//! | `relation_joint.forward` (after the backbone) | [`RelationHead::forward_joints`] → [`JointHeadOutput`], [`decode::decode_joints`] → [`JointPrediction`] |
//! | config `model:` (`relation_head` / `relation` / `relation_joint`) | [`ModelConfig`], [`ModelKind`], [`BackboneKind`] |
//! | `relation_head.forward` (network part) | [`RelationHead::forward`] → [`RelationHeadOutput`] |
//! | `relation_head.forward` (rotations, camera, SMPL, projection) | [`decode::decode`] → [`Prediction`] |
//! | `nn.Sequential(LayerNorm, Linear)` (`project`, `project1`, `head`, `shape_head`, `cam_head`) | [`head::NormLinear`] |
//! | `PastEncoder` | [`relation::PastEncoder`] |
//! | `MS_HGNN_oridinary` / `MS_HGNN_hyper` | [`relation::graph::GraphModule`] with [`relation::graph::Incidence`] `Pairwise` / `TopK(k)` |
//! | `MLP` | [`mlp::Mlp`] |
//! | `gumbel_softmax` / `sample_gumbel` | [`relation::gumbel::gumbel_softmax`], [`GumbelNoise`], [`GumbelRng`] |
//! | forward hooks (`zero.hook.*` goldens) | [`RelationHeadTrace`] |
//! | `relation` / `relation_joint` / `relation_head` (full models, `backbone.*` + head keys) | [`GroupRec`] ([`GroupRecInput`], [`GroupRec::import`], [`GroupRec::save_safetensors`]) |
//! | `torch.load` / `load_state_dict` (strict, any shared layout) | [`RelationHead::import_checkpoint`], [`GroupRec::import_checkpoint`], [`GroupRec::import_backbone_checkpoint`] |
//!
//! The files form layers, each importing only those before it: `config` → `input` → `mlp` →
//! `relation` → `output` → `decode` → `head` → `model` → `full` → `weights` → `convert`,
//! `counts`.
#![warn(missing_docs)]

pub mod config;
pub mod convert;
pub mod counts;
pub mod decode;
pub mod full;
pub mod head;
pub mod input;
pub mod mlp;
pub mod model;
pub mod output;
pub mod relation;
pub mod weights;

pub use config::{ConfigError, HeadKind, RelationHeadConfig, RelationMode};
pub use full::{Appearance, Backbone, GroupRec, GroupRecForward, GroupRecInput};
pub use head::RelationHead;
pub use input::{RelationHeadInput, Slots};
pub use model::{BackboneKind, ModelConfig, ModelConfigError, ModelKind};
pub use output::{
    JointHeadOutput, JointPrediction, Prediction, RelationHeadOutput, RelationHeadTrace,
};
pub use relation::gumbel::{GumbelNoise, GumbelRng};
pub use weights::{ImportReport, WeightFormat, WeightsError};

#[cfg(test)]
mod tests;
