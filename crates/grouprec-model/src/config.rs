//! Hyper-parameters of the relation head and the paper's Table 5 ablation presets.

use grouprec_geometry::{BboxInfoMode, Rot6dConvention};

/// Why a configuration cannot run on a given input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// A hyper module's group size exceeds the number of agent slots.
    #[error("hyper scale K = {k} exceeds the number of agent slots N = {slots}")]
    ScaleTooLarge {
        /// The offending top-K.
        k: usize,
        /// Padded slot count N of the input.
        slots: usize,
    },
    /// A hyper scale of 0 selects no node at all.
    #[error("hyper scale K = 0 is meaningless")]
    ZeroScale,
    /// The injected Gumbel noise does not fit the graph modules.
    #[error("Gumbel noise: {0}")]
    Noise(String),
    /// An input tensor has the wrong shape.
    #[error("input: {0}")]
    Input(String),
    /// A head of one kind was asked for the outputs of the other (e.g. SMPL parameters from
    /// the `relation_joint` head).
    #[error("this is a {found:?} head; the call needs a {expected:?} head")]
    WrongHeadKind {
        /// Kind the call needs.
        expected: HeadKind,
        /// Kind of the head it was called on.
        found: HeadKind,
    },
}

/// Which people reason with whom (`[model] relation`).
///
/// | mode | a sample is | each person's graph | for ≤ `slots` people |
/// |---|---|---|---|
/// | [`Chunks`](Self::Chunks) (official) | `slots` people in detection order | its chunk, padded to `slots` | the official output |
/// | [`Neighbourhoods`](Self::Neighbourhoods) | a whole image, any number of people | its `slots` nearest people (box centres in body heights, depth by box size), padded to `slots` | the official output |
///
/// In the neighbourhood mode the graph modules are computed only on the edges that reach each
/// person (`relation::sparse`), so memory and time grow linearly with the crowd.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum RelationMode {
    /// Official: the input's `N` slots are one graph (the loader cut the crowd into chunks).
    #[default]
    Chunks,
    /// Whole crowd: every person reasons over its own neighbourhood of `slots` people.
    Neighbourhoods,
}

impl RelationMode {
    /// Config name (`chunks`, `neighbourhoods`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Chunks => "chunks",
            Self::Neighbourhoods => "neighbourhoods",
        }
    }

    /// Whether a sample is a whole image rather than a chunk of `slots` people.
    pub fn whole_frames(self) -> bool {
        self == Self::Neighbourhoods
    }
}

impl std::fmt::Display for RelationMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RelationMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "chunks" => Ok(Self::Chunks),
            "neighbourhoods" | "neighborhoods" => Ok(Self::Neighbourhoods),
            other => Err(format!("unknown relation mode {other:?} (chunks | neighbourhoods)")),
        }
    }
}

/// What the heads after the relational reasoning regress (official model classes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeadKind {
    /// `relation_head` / `relation`: `head` → 24 × 6D rotations (144), `shape_head` → 10 betas,
    /// `cam_head` → crop camera; decoded through SMPL.
    #[default]
    Smpl,
    /// `relation_joint`: `head` → 14 × 3D joints (42) written into Halpe slots 5..18,
    /// `cam_head` → crop camera; no `shape_head`, no SMPL.
    Joints,
}

impl HeadKind {
    /// Output width of the `head` layer: 144 (SMPL) or 42 (joints).
    pub fn head_dim(self) -> usize {
        match self {
            Self::Smpl => NUM_JOINTS * 6,
            Self::Joints => NUM_REGRESSED_JOINTS * 3,
        }
    }

    /// Whether a `shape_head` exists.
    pub fn has_shape_head(self) -> bool {
        self == Self::Smpl
    }
}

/// Configuration of [`RelationHead`](crate::head::RelationHead) (official `relation_head.__init__`).
///
/// The head input is always `1024 (p) + 1024 (relation) + 3 (bbox_info) = 2051`, as in the
/// paper's ablations (their parameter counts only match with fixed head sizes). The relation
/// feature has four 256-d slots `[V, G0, G_K1, G_K2]`; a configuration with fewer graph modules
/// leaves the remaining slots zero, one with more adds every extra hyper output onto the last
/// slot (the released code never runs such a configuration; this is our reconstruction).
#[derive(Debug, Clone, PartialEq)]
pub struct RelationHeadConfig {
    /// Backbone feature width `m` (2048).
    pub feature_dim: usize,
    /// Graph node width (`hidden_dim`, 256).
    pub hidden_dim: usize,
    /// Width of `p = project1(q)` (1024).
    pub appearance_dim: usize,
    /// Top-K group sizes of the hyper modules, in call order (`interaction_hyper`,
    /// `interaction_hyper2`, …). Empty = no hyper module. Default `[3, 5]`.
    pub hyper_scales: Vec<usize>,
    /// Whether the dense pairwise module `MS_HGNN_oridinary` (the paper's scale "1") exists.
    pub pairwise: bool,
    /// Ablation "Individual": no graph module at all, relation feature `[v, 0, 0, 0]`.
    /// Overrides `pairwise` and `hyper_scales`.
    pub individual: bool,
    /// How `head`'s 6D output is read as a rotation (PyTorch3D rows for the released weights).
    pub rot6d: Rot6dConvention,
    /// How the box descriptor is normalised (CLIFF constants for the released weights).
    pub bbox_info: BboxInfoMode,
    /// Gumbel-softmax temperature τ (0.5).
    pub tau: f64,
    /// LayerNorm epsilon of every projection and head (1e-5).
    pub layer_norm_eps: f64,
    /// SMPL parameters (`relation_head`, `relation`) or 14 joints (`relation_joint`).
    pub head_kind: HeadKind,
    /// Chunks (official) or whole-crowd neighbourhoods.
    pub relation: RelationMode,
    /// Graph slots: the padded chunk size of [`RelationMode::Chunks`] (checked against the
    /// input's `N`), the neighbourhood size k of [`RelationMode::Neighbourhoods`] (8).
    pub slots: usize,
}

impl Default for RelationHeadConfig {
    fn default() -> Self {
        Self {
            feature_dim: 2048,
            hidden_dim: 256,
            appearance_dim: 1024,
            hyper_scales: vec![3, 5],
            pairwise: true,
            individual: false,
            rot6d: Rot6dConvention::RowsPytorch3d,
            bbox_info: BboxInfoMode::Cliff,
            tau: 0.5,
            layer_norm_eps: 1e-5,
            head_kind: HeadKind::Smpl,
            relation: RelationMode::Chunks,
            slots: 8,
        }
    }
}

/// Edge types of the pairwise module.
pub const PAIRWISE_EDGE_TYPES: usize = 6;
/// Edge types of each hyper module.
pub const HYPER_EDGE_TYPES: usize = 10;
/// Number of 256-d slots of the relation feature: `[V, G0, G3, G5]`.
pub const RELATION_SLOTS: usize = 4;
/// SMPL joints (24 rotations of 6 numbers).
pub const NUM_JOINTS: usize = 24;
/// SMPL shape coefficients.
pub const NUM_BETAS: usize = 10;
/// Joints regressed directly by the `relation_joint` head (written, in order, into Halpe
/// slots 5..18).
pub const NUM_REGRESSED_JOINTS: usize = grouprec_smpl::joints::RELATION_JOINT_HALPE_SLOTS.end
    - grouprec_smpl::joints::RELATION_JOINT_HALPE_SLOTS.start;

impl RelationHeadConfig {
    /// Same configuration with other hyper scales.
    pub fn with_hyper_scales(mut self, scales: Vec<usize>) -> Self {
        self.hyper_scales = scales;
        self
    }

    /// Same configuration with the pairwise module on or off.
    pub fn with_pairwise(mut self, on: bool) -> Self {
        self.pairwise = on;
        self
    }

    /// Same configuration with the "Individual" ablation on or off.
    pub fn with_individual(mut self, on: bool) -> Self {
        self.individual = on;
        self
    }

    /// Same configuration with another 6D convention.
    pub fn with_rot6d(mut self, convention: Rot6dConvention) -> Self {
        self.rot6d = convention;
        self
    }

    /// Same configuration with another box-descriptor normalisation.
    pub fn with_bbox_info(mut self, mode: BboxInfoMode) -> Self {
        self.bbox_info = mode;
        self
    }

    /// Same configuration with another relation mode and slot count.
    pub fn with_relation(mut self, mode: RelationMode, slots: usize) -> Self {
        self.relation = mode;
        self.slots = slots;
        self
    }

    /// Same configuration with another head kind.
    pub fn with_head_kind(mut self, kind: HeadKind) -> Self {
        self.head_kind = kind;
        self
    }

    /// The head of the official `relation_joint` model (JTA): the (1,3,5) relational reasoning
    /// with the 42-output joint head and no `shape_head` (`model/relation_joint.py`).
    pub fn relation_joint() -> Self {
        Self::default().with_head_kind(HeadKind::Joints)
    }

    /// The code default = the paper's hypergraph-(1,3,5).
    pub fn official() -> Self {
        Self::default()
    }

    /// Table 5 "Individual": projections and heads only.
    pub fn individual() -> Self {
        Self::default().with_individual(true).with_pairwise(false).with_hyper_scales(vec![])
    }

    /// Table 5 "hypergraph-(1)": the pairwise module only.
    pub fn pairwise_only() -> Self {
        Self::default().with_hyper_scales(vec![])
    }

    /// Table 5 "hypergraph-(1,3)".
    pub fn scales_1_3() -> Self {
        Self::default().with_hyper_scales(vec![3])
    }

    /// Table 5 "hypergraph-(1,3,5)" (the released default).
    pub fn scales_1_3_5() -> Self {
        Self::default()
    }

    /// Table 5 "hypergraph-(1,2,3,5)".
    pub fn scales_1_2_3_5() -> Self {
        Self::default().with_hyper_scales(vec![2, 3, 5])
    }

    /// Table 5 "hypergraph-(1,3,5,11)".
    pub fn scales_1_3_5_11() -> Self {
        Self::default().with_hyper_scales(vec![3, 5, 11])
    }

    /// Whether the pairwise module is built.
    pub fn has_pairwise(&self) -> bool {
        self.pairwise && !self.individual
    }

    /// The hyper scales actually built.
    pub fn active_scales(&self) -> &[usize] {
        if self.individual { &[] } else { &self.hyper_scales }
    }

    /// Checks the configuration against an input with `slots` agent slots (N): every top-K
    /// must satisfy `1 ≤ K ≤ N`.
    pub fn check_slots(&self, slots: usize) -> Result<(), ConfigError> {
        for &k in self.active_scales() {
            if k == 0 {
                return Err(ConfigError::ZeroScale);
            }
            if k > slots {
                return Err(ConfigError::ScaleTooLarge { k, slots });
            }
        }
        Ok(())
    }

    /// Width of the head input `x_c = [p, relation, bbox_info]`.
    pub fn head_input_dim(&self) -> usize {
        self.appearance_dim + RELATION_SLOTS * self.hidden_dim + 3
    }
}
