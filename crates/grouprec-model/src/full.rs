//! The three official model types as one burn module: [`GroupRec`] = optional image backbone
//! (`backbone.*`, from `grouprec-backbone`) + [`RelationHead`] (the head's official keys at the
//! top level), with strict import / export of full official checkpoints in
//! [`crate::weights`].
//!
//! The backbone runs on the **valid** crops only and its features are scattered into a zero
//! `[B, N, 2048]` tensor. The official goldens confirm this: their `zero.hook.project1` rows of
//! padding slots are exactly `project1(0)`, i.e. padding slots carry zero features (as in the
//! feature-input `relation_head`), and `zero.backbone_features` holds the valid people only.

use burn::prelude::*;
use burn::tensor::IndexingUpdateOp;
use grouprec_backbone::{Hrnet, HrnetConfig, Resnet, ResnetConfig};

use crate::config::ConfigError;
use crate::head::RelationHead;
use crate::input::{RelationHeadInput, Slots, gather_rows, valid_rows};
use crate::model::{BackboneKind, ModelConfig, ModelConfigError, ModelKind};
use crate::output::{JointHeadOutput, JointPrediction, Prediction, RelationHeadOutput};
use crate::relation::gumbel::GumbelNoise;

/// An image backbone of a full model (keys `backbone.*`; the variant name is not part of
/// the keys).
#[derive(Module, Debug)]
// HRNet's struct is larger than ResNet's, but burn's `Module` is not implemented for `Box`.
#[allow(clippy::large_enum_variant)]
pub enum Backbone {
    /// HRNet-W48-C without classifier (`relation`).
    Hrnet(Hrnet),
    /// ResNet-50 without fc, `AvgPool2d(7, 7)` (`relation_joint`, Table 5).
    Resnet(Resnet),
    /// ResNet-18 without fc, global average pool (not official: CPU training from pixels).
    Resnet18(Resnet),
}

impl Backbone {
    /// Builds `kind` with random weights.
    pub fn new(kind: BackboneKind, device: &Device) -> Self {
        match kind {
            BackboneKind::HrnetW48 => Self::Hrnet(HrnetConfig::w48().init(device)),
            BackboneKind::Resnet50 => {
                Self::Resnet(ResnetConfig::resnet50_relation_joint().init(device))
            }
            BackboneKind::Resnet18 => Self::Resnet18(ResnetConfig::resnet18().init(device)),
        }
    }

    /// Which backbone this is.
    pub fn kind(&self) -> BackboneKind {
        match self {
            Self::Hrnet(_) => BackboneKind::HrnetW48,
            Self::Resnet(_) => BackboneKind::Resnet50,
            Self::Resnet18(_) => BackboneKind::Resnet18,
        }
    }

    /// Trainable parameters, counted from the module (BN running statistics excluded, as in
    /// the reference counts of [`crate::model`]).
    pub fn trainable_params(&self) -> usize {
        grouprec_store::trainable_parameter_count(self)
    }

    /// # Shapes
    /// - `x`: normalised crops `[n, 3, H, W]` → features `[n, 2048]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        match self {
            Self::Hrnet(m) => m.forward(x),
            Self::Resnet(m) | Self::Resnet18(m) => m.forward(x),
        }
    }
}

/// What a full model looks at: crops (`relation`, `relation_joint`) or precomputed features
/// (`relation_head`).
#[derive(Debug, Clone)]
pub enum Appearance {
    /// Normalised RGB crops `[B, N, 3, H, W]` (padding slots may hold anything; they are
    /// never run through the backbone).
    Crops(Tensor<5>),
    /// Backbone features `q`, `[B, N, 2048]`.
    Features(Tensor<3>),
}

/// Input of [`GroupRec`]: the appearance and the slots it fills.
#[derive(Debug, Clone)]
pub struct GroupRecInput {
    /// Crops or features.
    pub appearance: Appearance,
    /// Which slots hold people, and their cameras.
    pub slots: Slots,
}

impl GroupRecInput {
    /// `[B, N]`.
    pub fn batch_slots(&self) -> [usize; 2] {
        match &self.appearance {
            Appearance::Crops(c) => {
                let [b, n, ..] = c.dims();
                [b, n]
            }
            Appearance::Features(f) => {
                let [b, n, _] = f.dims();
                [b, n]
            }
        }
    }

    /// The head input with `features` `[B, N, 2048]` in place of the appearance.
    pub fn with_features(&self, features: Tensor<3>) -> RelationHeadInput {
        RelationHeadInput { features, slots: self.slots.clone() }
    }
}

/// Everything a full forward pass produces before decoding.
#[derive(Debug, Clone)]
pub struct GroupRecForward {
    /// Backbone features of the valid people, `[n, 2048]` (golden `backbone_features`); the
    /// given features' valid rows for `relation_head`.
    pub backbone_features: Tensor<2>,
    /// The head input built from them (padding slots hold zero features).
    pub head_input: RelationHeadInput,
}

/// A full official GroupRec model ([`ModelKind`]): backbone (none for `relation_head`) and
/// relation head, parameter paths `backbone.*` and `head.*` (the official keys are
/// `backbone.*` and the head's keys at the top level; [`crate::weights`] maps them).
#[derive(Module, Debug)]
pub struct GroupRec {
    /// The image backbone; `None` for `relation_head`.
    pub backbone: Option<Backbone>,
    /// The relation head (SMPL kind for `relation_head` / `relation`, joint kind for
    /// `relation_joint`).
    pub head: RelationHead,
    /// The configuration this model was built with.
    #[module(skip)]
    pub config: ModelConfig,
}

impl GroupRec {
    /// Builds the model of `config` with random weights.
    pub fn new(config: &ModelConfig, device: &Device) -> Result<Self, ModelConfigError> {
        let head = config.relation_head()?.init(device);
        let backbone = config.backbone()?.map(|kind| Backbone::new(kind, device));
        Ok(Self { backbone, head, config: config.clone() })
    }

    /// The official model `kind` (scales (1, 3, 5), N = 8) with random weights.
    pub fn official(kind: ModelKind, device: &Device) -> Self {
        // The official configurations are valid by construction.
        Self::new(&ModelConfig::official(kind), device)
            .unwrap_or_else(|e| unreachable!("official config invalid: {e}"))
    }

    /// The model class.
    pub fn kind(&self) -> ModelKind {
        self.config.model
    }

    /// Runs the backbone on the valid crops and builds the head input.
    ///
    /// Errors when the appearance does not fit the model (crops for `relation_head`,
    /// features for a backbone model, wrong crop size or feature width).
    pub fn prepare(&self, input: &GroupRecInput) -> Result<GroupRecForward, ConfigError> {
        let [b, n] = input.batch_slots();
        let valid = input.slots.valid.clone().into_data().iter::<f32>().collect::<Vec<_>>();
        if valid.len() != b * n {
            return Err(ConfigError::Input(format!(
                "valid is {:?}, expected [{b}, {n}]",
                input.slots.valid.dims()
            )));
        }
        let rows = valid_rows(&valid);
        let dim = self.head.config.feature_dim;
        let device = input.slots.valid.device();
        match (&self.backbone, &input.appearance) {
            (Some(backbone), Appearance::Crops(crops)) => {
                let [_, _, c, h, w] = crops.dims();
                let hw = backbone.kind().input_hw();
                if c != 3 || [h, w] != hw {
                    return Err(ConfigError::Input(format!(
                        "crops are [{b}, {n}, {c}, {h}, {w}], the {} backbone takes [B, N, 3, {}, {}]",
                        backbone.kind().name(),
                        hw[0],
                        hw[1]
                    )));
                }
                let flat = crops.clone().reshape([b * n, c, h, w]);
                let feats = if rows.is_empty() {
                    Tensor::zeros([0, dim], &device)
                } else {
                    backbone.forward(gather_rows(flat, &rows))
                };
                let mut all = Tensor::<2>::zeros([b * n, dim], &device);
                if !rows.is_empty() {
                    let idx: Vec<i32> = rows.iter().map(|&r| r as i32).collect();
                    let idx = Tensor::<1, Int>::from_ints(idx.as_slice(), &device);
                    all = all.select_assign(0, idx, feats.clone(), IndexingUpdateOp::Add);
                }
                Ok(GroupRecForward {
                    backbone_features: feats,
                    head_input: input.with_features(all.reshape([b, n, dim])),
                })
            }
            (None, Appearance::Features(features)) => {
                let flat = features.clone().reshape([b * n, dim]);
                Ok(GroupRecForward {
                    backbone_features: gather_rows(flat, &rows),
                    head_input: input.with_features(features.clone()),
                })
            }
            (Some(_), Appearance::Features(_)) => {
                Err(ConfigError::Input(format!("model {} takes crops, not features", self.kind())))
            }
            (None, Appearance::Crops(_)) => {
                Err(ConfigError::Input(format!("model {} takes features, not crops", self.kind())))
            }
        }
    }

    /// The SMPL-kind network outputs (`relation_head`, `relation`) with the prepared input.
    pub fn forward(
        &self,
        input: &GroupRecInput,
        noise: GumbelNoise<'_>,
        trace: bool,
    ) -> Result<(RelationHeadOutput, GroupRecForward), ConfigError> {
        let prepared = self.prepare(input)?;
        let raw = self.head.forward(&prepared.head_input, noise, trace)?;
        Ok((raw, prepared))
    }

    /// The joint-kind network outputs (`relation_joint`) with the prepared input.
    pub fn forward_joints(
        &self,
        input: &GroupRecInput,
        noise: GumbelNoise<'_>,
        trace: bool,
    ) -> Result<(JointHeadOutput, GroupRecForward), ConfigError> {
        let prepared = self.prepare(input)?;
        let raw = self.head.forward_joints(&prepared.head_input, noise, trace)?;
        Ok((raw, prepared))
    }

    /// The whole SMPL-kind model: crops (or features) → decoded prediction.
    pub fn predict(
        &self,
        input: &GroupRecInput,
        noise: GumbelNoise<'_>,
        smpl: &grouprec_smpl::Smpl,
    ) -> Result<Prediction, ConfigError> {
        let prepared = self.prepare(input)?;
        self.head.predict(&prepared.head_input, noise, smpl)
    }

    /// The whole `relation_joint` model: crops → decoded joints.
    pub fn predict_joints(
        &self,
        input: &GroupRecInput,
        noise: GumbelNoise<'_>,
    ) -> Result<JointPrediction, ConfigError> {
        let prepared = self.prepare(input)?;
        self.head.predict_joints(&prepared.head_input, noise)
    }

    /// Trainable parameters of the backbone (BN running statistics excluded; 0 without one).
    pub fn backbone_params(&self) -> usize {
        self.backbone.as_ref().map_or(0, Backbone::trainable_params)
    }

    /// Parameters of the head.
    pub fn head_params(&self) -> usize {
        self.head.num_params()
    }
}
