//! The three official model types, a serde-friendly configuration that selects one, and the
//! paper's presets with their reference parameter counts (counted analytically from the official
//! module constructors; BatchNorm running statistics excluded).
//!
//! | [`ModelKind`] | input | backbone ([`BackboneKind`]) | head ([`HeadKind`]) |
//! |---|---|---|---|
//! | `relation_head` | features `(B, N, 2048)` | none | SMPL |
//! | `relation` | crops `(B, N, 3, 256, 192)` | HRNet-W48-C | SMPL |
//! | `relation_joint` | crops `(B, N, 3, 224, 224)` | ResNet-50 | 14 joints |
//!
//! The backbones come from the `grouprec-backbone` crate: burn modules for HRNet-W48-C
//! (classification trunk, no classifier) and ResNet-50 (no fc) whose parameter paths are the
//! official keys below the `backbone.` prefix, each mapping normalised crops `[n, 3, H, W]` to
//! features `[n, 2048]`. A full model ([`crate::GroupRec`], built from a [`ModelConfig`]) is
//! that backbone on the valid crops, the features scattered into `[B, N, 2048]` (zeros for
//! padding), then [`crate::RelationHead::predict`] (SMPL kind) or
//! [`crate::RelationHead::predict_joints`] (joint kind) on a head built from
//! [`ModelConfig::relation_head`].

use grouprec_geometry::{BboxInfoMode, Rot6dConvention};
use serde::{Deserialize, Serialize};

use crate::config::{HeadKind, RelationHeadConfig, RelationMode};

/// ResNet-50 without fc (counted by the official constructors).
pub const RESNET50_PARAMS: usize = 23_508_032;
/// HRNet-W48-C without its classifier (counted by the official constructors).
pub const HRNET_W48_PARAMS: usize = 75_420_864;
/// The `smpl.pose` (72) + `smpl.shape` (10) buffers the official SMPL-kind models register
/// as parameters; they carry no weights and are not part of our heads.
pub const OFFICIAL_SMPL_BUFFER_PARAMS: usize = 82;

/// Which official model class (the config's `model:` name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// `model/relation_head.py`: precomputed 2048-d features in, SMPL out.
    #[default]
    RelationHead,
    /// `model/relation.py`: HRNet-W48-C on 256×192 CLIFF crops, SMPL out.
    Relation,
    /// `model/relation_joint.py`: ResNet-50 on 224×224 SPIN crops, 14 joints out.
    RelationJoint,
}

impl ModelKind {
    /// Every kind, in the order of the table above.
    pub const ALL: [Self; 3] = [Self::RelationHead, Self::Relation, Self::RelationJoint];

    /// The official name (`relation_head`, `relation`, `relation_joint`).
    pub fn name(self) -> &'static str {
        match self {
            Self::RelationHead => "relation_head",
            Self::Relation => "relation",
            Self::RelationJoint => "relation_joint",
        }
    }

    /// The backbone the official class puts in front of the head.
    pub fn official_backbone(self) -> Option<BackboneKind> {
        match self {
            Self::RelationHead => None,
            Self::Relation => Some(BackboneKind::HrnetW48),
            Self::RelationJoint => Some(BackboneKind::Resnet50),
        }
    }

    /// What the heads regress.
    pub fn head_kind(self) -> HeadKind {
        match self {
            Self::RelationHead | Self::Relation => HeadKind::Smpl,
            Self::RelationJoint => HeadKind::Joints,
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ModelKind {
    type Err = ModelConfigError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| ModelConfigError::UnknownName { what: "model", name: s.to_owned() })
    }
}

/// The image backbones of the full models (implemented in `grouprec-backbone`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackboneKind {
    /// HRNet-W48-C, classification variant without classifier (`cls_hrnet.py`), used by `relation`.
    HrnetW48,
    /// ResNet-50 with 7×7 average pooling, no fc (SPIN's `resnet.py`), used by `relation_joint`
    /// and by every row of the paper's Table 5.
    Resnet50,
    /// ResNet-18 with a global average pool, no fc, on SPIN's crop window at 64×64: not an
    /// official backbone — a departure for training from pixels on a CPU (1/28 of
    /// ResNet-50's multiply-adds at 224), 512-d features.
    Resnet18,
}

impl BackboneKind {
    /// Config name (`hrnet_w48`, `resnet50`).
    pub fn name(self) -> &'static str {
        match self {
            Self::HrnetW48 => "hrnet_w48",
            Self::Resnet50 => "resnet50",
            Self::Resnet18 => "resnet18",
        }
    }

    /// Crop size `[H, W]` the backbone is run on: 256×192 (CLIFF), 224×224 (SPIN) or 64×64
    /// (SPIN's window, ResNet-18).
    pub fn input_hw(self) -> [usize; 2] {
        match self {
            Self::HrnetW48 => [256, 192],
            Self::Resnet50 => [224, 224],
            Self::Resnet18 => [64, 64],
        }
    }

    /// Width of the pooled feature `q` (2048 for the official ones, 512 for ResNet-18).
    pub fn feature_dim(self) -> usize {
        match self {
            Self::HrnetW48 | Self::Resnet50 => 2048,
            Self::Resnet18 => 512,
        }
    }

    /// Reference parameter count, from the official constructors (BN running statistics excluded).
    pub fn spec_num_params(self) -> usize {
        match self {
            Self::HrnetW48 => HRNET_W48_PARAMS,
            Self::Resnet50 => RESNET50_PARAMS,
            // torchvision's resnet18 (11,689,512) without its fc (512 × 1000 + 1000).
            Self::Resnet18 => 11_176_512,
        }
    }
}

/// Why a [`ModelConfig`] is invalid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ModelConfigError {
    /// A name that is not one of the known ones.
    #[error("unknown {what} {name:?}")]
    UnknownName {
        /// What was being named (`model`, `preset`).
        what: &'static str,
        /// The name given.
        name: String,
    },
    /// A scale of 0, or one listed twice.
    #[error("scales {0:?}: every scale must be ≥ 1 and listed once")]
    BadScales(Vec<usize>),
    /// A top-K group larger than the slot count.
    #[error("scale {k} exceeds the {slots} agent slots")]
    ScaleTooLarge {
        /// The offending group size.
        k: usize,
        /// Slot count N.
        slots: usize,
    },
    /// A zero layer width.
    #[error("feature_dim, appearance_dim and hidden_dim must be ≥ 1")]
    ZeroWidth,
    /// A backbone's feature width differs from `feature_dim`.
    #[error("the {backbone} backbone gives {expected}-d features, but feature_dim = {got}")]
    FeatureDim {
        /// Backbone name.
        backbone: &'static str,
        /// Its feature width.
        expected: usize,
        /// The configured width.
        got: usize,
    },
    /// `slots = 0`.
    #[error("slots must be ≥ 1")]
    NoSlots,
    /// `individual = true` together with graph scales.
    #[error("individual = true has no graph modules, but scales = {0:?} (give scales = [])")]
    IndividualWithScales(Vec<usize>),
    /// A backbone given for the feature-input model, or one that the model's input cannot use.
    #[error("model {model} takes {}, not a {backbone} backbone", if *.model == ModelKind::RelationHead { "precomputed features" } else { "its official backbone" })]
    Backbone {
        /// The model kind.
        model: ModelKind,
        /// The backbone named.
        backbone: &'static str,
    },
}

/// Mirror of [`Rot6dConvention`] for serde (`rows_pytorch3d`, `columns_spin`).
#[derive(Serialize, Deserialize)]
#[serde(remote = "Rot6dConvention", rename_all = "snake_case")]
enum Rot6dDef {
    RowsPytorch3d,
    ColumnsSpin,
}

/// Mirror of [`BboxInfoMode`] for serde (`cliff`, `plain`).
#[derive(Serialize, Deserialize)]
#[serde(remote = "BboxInfoMode", rename_all = "snake_case")]
enum BboxInfoDef {
    Cliff,
    Plain,
}

/// A model configuration as a config file writes it (strict: unknown keys are errors).
///
/// ```toml
/// model = "relation_joint"   # relation_head | relation | relation_joint
/// scales = [1, 3, 5]         # paper notation: 1 = the pairwise module, K > 1 = top-K hyper
/// slots = 8                  # agent slots N per group sample (neighbourhood size k)
/// relation = "chunks"        # or "neighbourhoods": whole crowds, each person's k nearest
/// individual = false         # Table 5 "Individual": no graph module
/// rot6d = "rows_pytorch3d"   # or "columns_spin" (2023 code)
/// bbox_info = "cliff"        # or "plain" (paper Eq. 5)
///
/// [model.init]               # training only: weights to start from (fine-tuning)
/// path = "relation_joint.pkl"  # any layout the checkpoint resolver reads
/// into = "backbone"          # optional: ImageNet / full-checkpoint backbone only
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Official model class.
    pub model: ModelKind,
    /// Graph scales in the paper's notation (Table 5): `1` is the dense pairwise module
    /// `MS_HGNN_oridinary`, every other K a top-K hyper module, built in the listed order.
    pub scales: Vec<usize>,
    /// Agent slots N per group sample (8 in every official loader; top-K needs K ≤ N); in
    /// the neighbourhood mode, the neighbourhood size k.
    pub slots: usize,
    /// Official chunks of `slots` people, or whole-crowd neighbourhoods
    /// ([`RelationMode`]); the neighbourhood mode makes a sample a whole image.
    pub relation: RelationMode,
    /// Table 5 "Individual": projections and heads only (`scales` must then be empty).
    pub individual: bool,
    /// How the 6D output is read (SMPL kind only).
    #[serde(with = "Rot6dDef")]
    pub rot6d: Rot6dConvention,
    /// Box-descriptor normalisation.
    #[serde(with = "BboxInfoDef")]
    pub bbox_info: BboxInfoMode,
    /// Backbone in front of the head: `None` = the model's official one
    /// ([`ModelKind::official_backbone`]). Naming the other one is allowed for the SMPL
    /// `relation` model (the paper's Table 5 and the 2023 code ran it on ResNet-50).
    pub backbone: Option<BackboneKind>,
    /// Width of the appearance feature `q` the head reads (2048 = the backbones' pooled
    /// feature; smaller only for feature sources without a backbone, e.g. synthetic crowds).
    pub feature_dim: usize,
    /// Width of the projected appearance (official 1024).
    pub appearance_dim: usize,
    /// Width of the relational embedding (official 256).
    pub hidden_dim: usize,
    /// Weights a training run starts from (`[model.init]`: file, state-dict key, prefixes,
    /// `into = "backbone"` for a backbone-only start), read strictly through the checkpoint
    /// resolver; the optimizer starts fresh. Training only (`--resume` restores a run instead).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init: Option<grouprec_io::CheckpointSpec>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            model: ModelKind::RelationHead,
            scales: vec![1, 3, 5],
            slots: 8,
            relation: RelationMode::Chunks,
            individual: false,
            rot6d: Rot6dConvention::RowsPytorch3d,
            bbox_info: BboxInfoMode::Cliff,
            backbone: None,
            feature_dim: 2048,
            appearance_dim: 1024,
            hidden_dim: 256,
            init: None,
        }
    }
}

impl ModelConfig {
    /// The default configuration of `model` (scales (1,3,5), N = 8, released conventions).
    pub fn official(model: ModelKind) -> Self {
        Self { model, ..Self::default() }
    }

    /// Checks the configuration.
    pub fn validate(&self) -> Result<(), ModelConfigError> {
        if self.slots == 0 {
            return Err(ModelConfigError::NoSlots);
        }
        let mut seen = self.scales.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != self.scales.len() || seen.first() == Some(&0) {
            return Err(ModelConfigError::BadScales(self.scales.clone()));
        }
        if self.individual && !self.scales.is_empty() {
            return Err(ModelConfigError::IndividualWithScales(self.scales.clone()));
        }
        if let Some(&k) = self.scales.iter().find(|&&k| k > self.slots) {
            return Err(ModelConfigError::ScaleTooLarge { k, slots: self.slots });
        }
        if self.feature_dim == 0 || self.appearance_dim == 0 || self.hidden_dim == 0 {
            return Err(ModelConfigError::ZeroWidth);
        }
        if let Some(b) = self.backbone()?
            && b.feature_dim() != self.feature_dim
        {
            return Err(ModelConfigError::FeatureDim {
                backbone: b.name(),
                expected: b.feature_dim(),
                got: self.feature_dim,
            });
        }
        Ok(())
    }

    /// The backbone actually used (`None` for `relation_head`).
    pub fn backbone(&self) -> Result<Option<BackboneKind>, ModelConfigError> {
        let official = self.model.official_backbone();
        match (self.model, self.backbone) {
            (_, None) => Ok(official),
            (ModelKind::Relation, Some(b)) => Ok(Some(b)),
            (_, Some(b)) if Some(b) == official => Ok(Some(b)),
            (model, Some(b)) => Err(ModelConfigError::Backbone { model, backbone: b.name() }),
        }
    }

    /// The head configuration (validated first).
    pub fn relation_head(&self) -> Result<RelationHeadConfig, ModelConfigError> {
        self.validate()?;
        let hyper: Vec<usize> = self.scales.iter().copied().filter(|&k| k != 1).collect();
        Ok(RelationHeadConfig {
            feature_dim: self.feature_dim,
            appearance_dim: self.appearance_dim,
            hidden_dim: self.hidden_dim,
            ..RelationHeadConfig::default()
        }
        .with_head_kind(self.model.head_kind())
        .with_individual(self.individual)
        .with_pairwise(!self.individual && self.scales.contains(&1))
        .with_hyper_scales(hyper)
        .with_rot6d(self.rot6d)
        .with_bbox_info(self.bbox_info)
        .with_relation(self.relation, self.slots))
    }

    /// The named preset's configuration (see [`presets`]).
    pub fn preset(name: &str) -> Result<Self, ModelConfigError> {
        presets()
            .into_iter()
            .find(|p| p.name == name)
            .map(|p| p.config)
            .ok_or_else(|| ModelConfigError::UnknownName { what: "preset", name: name.to_owned() })
    }
}

/// A named configuration with the reference numbers it must reproduce.
#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    /// Preset name (`individual`, `1`, `1,3`, …, `relation_head`, `relation`, `relation_joint`).
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    /// The configuration.
    pub config: ModelConfig,
    /// Reference head parameters (everything but the backbone), from the official constructors.
    pub spec_head_params: usize,
    /// The reference count of the full model with its backbone, where one is known.
    pub spec_total: Option<(BackboneKind, usize)>,
    /// The paper's Table 5 count in millions (ResNet-50 models), where it gives one.
    pub paper_millions: Option<f64>,
}

/// The paper's Table 5 ablations (all on ResNet-50, head sizes fixed) and the three official
/// model types, with their reference counts (from the official constructors).
pub fn presets() -> Vec<Preset> {
    let table5 = |name, description, scales: Vec<usize>, total: usize, paper: f64| Preset {
        name,
        description,
        config: ModelConfig {
            individual: scales.is_empty(),
            // Top-11 needs at least 11 slots; the paper does not say which N it used.
            slots: scales.iter().copied().max().unwrap_or(8).max(8),
            scales,
            backbone: Some(BackboneKind::Resnet50),
            ..ModelConfig::official(ModelKind::Relation)
        },
        spec_head_params: total - RESNET50_PARAMS,
        spec_total: Some((BackboneKind::Resnet50, total)),
        paper_millions: Some(paper),
    };
    vec![
        table5("individual", "Table 5 Individual (no graph)", vec![], 26_474_188, 26.47),
        table5("1", "Table 5 hypergraph-(1)", vec![1], 27_154_836, 27.15),
        // The paper prints 29.17M; the constructors give 28.17M, so the paper's figure is a typo.
        table5("1,3", "Table 5 hypergraph-(1,3)", vec![1, 3], 28_166_240, 29.17),
        table5("1,3,5", "Table 5 hypergraph-(1,3,5)", vec![1, 3, 5], 29_177_644, 29.18),
        table5("1,2,3,5", "Table 5 hypergraph-(1,2,3,5)", vec![1, 2, 3, 5], 30_189_048, 30.19),
        table5("1,3,5,11", "Table 5 hypergraph-(1,3,5,11)", vec![1, 3, 5, 11], 30_189_048, 30.19),
        Preset {
            name: "relation_head",
            description: "official relation_head (features in)",
            config: ModelConfig::official(ModelKind::RelationHead),
            spec_head_params: 5_669_612,
            spec_total: None,
            paper_millions: None,
        },
        Preset {
            name: "relation",
            description: "official relation (HRNet-W48, as shipped)",
            config: ModelConfig::official(ModelKind::Relation),
            spec_head_params: 5_669_612,
            spec_total: Some((BackboneKind::HrnetW48, 81_090_476)),
            paper_millions: None,
        },
        Preset {
            name: "relation_joint",
            description: "official relation_joint (ResNet-50, JTA)",
            config: ModelConfig::official(ModelKind::RelationJoint),
            spec_head_params: 5_435_686,
            spec_total: Some((BackboneKind::Resnet50, 28_943_718)),
            paper_millions: None,
        },
    ]
}
