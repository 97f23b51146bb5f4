//! Evaluation protocols: which joints, which root, which association between predictions and
//! ground truth, which aggregation — one serde [`ProtocolConfig`], with the presets of the
//! paper's three benchmarks and of the synthetic split ([`Preset`]).
//!
//! The schema, with the defaults of every optional key (a config names a `preset` and may
//! override any key; unknown keys are errors naming the key):
//!
//! ```toml
//! [protocol]
//! preset = "panoptic_official"   # panoptic_official | panoptic_lsp14 | jta | gigacrowd | synthetic
//! # Every key below overrides the preset (all are required without a preset, except those
//! # with a default):
//! name = "panoptic_official"     # printed in the report
//! description = ""               # default ""
//! table = "panoptic"             # report layout: panoptic | jta | gigacrowd | synthetic
//! gt_joints = "h36m17"           # layout of the ground-truth `joints_3d` (grouprec_data JointLayout)
//! gt_frame = "body"              # default "body": GT joints without translation (+ gt cam_t = absolute);
//!                                # "camera": GT joints already absolute (joint datasets, JTA)
//! association = "gt_boxes"       # default: gt_boxes | greedy_2d | argmin_3d | oks_greedy
//! iou_threshold = 0.05           # default; greedy_2d only
//! miss_penalty_mm = 150.0        # default; error of a ground-truth person without a match
//! aggregation = "mean_of_batch_means"  # default; or "per_person_mean"
//! batch_size = 32                # default; samples per batch for mean_of_batch_means (unshuffled)
//! metrics = ["mpjpe_h36m"]       # mpjpe_h36m | mpjpe_lsp | pa_mpjpe_lsp | pve | pck | f1 | pcod
//!                                # | pa_ppds | ppds | oks | pcod_gigacrowd | rp | ss | score
//! pck_threshold_m = 0.15         # default
//! f1_thresholds_m = [0.4, 0.8, 1.2]    # default
//! official = true                # default false: whether the numbers are the benchmark's own
//! notes = []                     # default []: printed under the table
//! f1_ground_truth = "jta_eval"   # default: JTA-22 evaluation joints + 2D on-screen test (official);
//!                                # "gt_joints": the gt_joints layout's 14 JTA joints, conf > 0
//! compat_grouprec_bounds = false # default: LoCO's on-screen test; true: GroupRec jta()'s
//!                                # (and only the frames with predictions)
//! pcod_depth = "hvip"            # default: GT hvip3d z (GigaCrowd doc §1.3); "torso": torso z
//! few_matches = "zero"           # default: frames with < 2 matches score 0 in the pairwise
//!                                # metrics (reproduction); "exclude": they leave their means
//! pa_fit = "rms_ratio"           # default: trimesh's RMS-spread scale (reproduction);
//!                                # "least_squares": Umeyama
//! [[protocol.sequences]]         # default []: per-sequence columns (substring of the sequence name)
//! label = "Haggling"
//! contains = "haggling"
//! ```

use grouprec_data::annotation::JointLayout;
use grouprec_smpl::joints::{HALPE_TO_JTA_14, HALPE_TO_LSP, JTA_22_TO_JTA_14};
use serde::{Deserialize, Serialize};

use crate::EvalError;
use crate::metrics::JTA_THRESHOLDS_M;

/// The named protocols.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// GroupRec's own Panoptic test (the official `eval_utils.py`; the protocol of the published Panoptic numbers):
    /// `MPJPE_H36M_instance` on the hybrid H36M-17 joints of the predicted vertices, GT boxes,
    /// mean of the means of unshuffled batches of 32, per sequence.
    PanopticOfficial,
    /// Panoptic from the native readers: coco19 ground truth has no spine/jaw/head joints, so
    /// the hybrid H36M-17 set cannot be built; LSP-14 MPJPE (hip-midpoint root; Panoptic's nose
    /// stands in for the LSP head top, as in CRMH's preprocessing) instead.
    PanopticLsp14,
    /// JTA (paper Table 2): 3DPCK@150 mm pooled over LSP-14 joints (hip-midpoint root) and
    /// joint-detection F1 at 0.4 / 0.8 / 1.2 m on absolute camera-frame joints.
    Jta,
    /// GigaCrowd (paper Table 1): PA-PPDS, OKS, PCOD, RP — a local reproduction; the official
    /// evaluator is not public.
    Gigacrowd,
    /// The embedded synthetic crowds: MPJPE / PA-MPJPE on LSP-14 and PVE.
    Synthetic,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Self; 5] =
        [Self::PanopticOfficial, Self::PanopticLsp14, Self::Jta, Self::Gigacrowd, Self::Synthetic];

    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::PanopticOfficial => "panoptic_official",
            Self::PanopticLsp14 => "panoptic_lsp14",
            Self::Jta => "jta",
            Self::Gigacrowd => "gigacrowd",
            Self::Synthetic => "synthetic",
        }
    }
}

/// How predictions are paired with ground-truth people in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Association {
    /// Each prediction was made from a ground-truth box and names it
    /// ([`crate::PredPerson::gt_index`]); the official code's set-up. A ground truth without
    /// a prediction is a miss.
    #[default]
    GtBoxes,
    /// BEV's greedy 2D matcher on the Halpe-26 keypoints (IoU ≥ `iou_threshold`); unmatched
    /// ground truth costs `miss_penalty_mm`.
    #[serde(rename = "greedy_2d")]
    Greedy2d,
    /// CRMH's per-GT arg-min over root-relative 3D poses (one prediction may serve several
    /// people; each reuse is counted as a mismatch, not penalised).
    #[serde(rename = "argmin_3d")]
    Argmin3d,
    /// GigaCrowd's OKS-greedy association (COCO-17 keypoints, all joints counted).
    OksGreedy,
}

/// How per-person values become one test value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregation {
    /// The official `calcul_testloss`: the mean over batches of `batch_size` samples (in test
    /// order, unshuffled) of each batch's mean, so a short last batch weighs as much as a full
    /// one.
    #[default]
    MeanOfBatchMeans,
    /// The plain mean over people (CRMH / BEV).
    PerPersonMean,
}

/// Whether the ground-truth joints carry the camera translation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GtFrame {
    /// Body frame (no translation), as the official SMPL datasets store them; absolute joints
    /// are `joints + cam_t`.
    #[default]
    Body,
    /// Already in the camera frame (joint datasets such as JTA).
    Camera,
}

/// One metric of a protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricKind {
    /// Panoptic `MPJPE_H36M_instance`: hybrid H36M-17 from the predicted vertices, joint-0
    /// root, mm. Needs `gt_joints = "h36m17"` and mesh predictions.
    MpjpeH36m,
    /// `MPJPE` on LSP-14 (hip-midpoint root), mm.
    MpjpeLsp,
    /// `PA_MPJPE` on LSP-14, mm.
    PaMpjpeLsp,
    /// Vertex error on pelvis-aligned meshes (Halpe hip midpoint), mm. Needs mesh predictions
    /// and SMPL ground truth.
    Pve,
    /// 3DPCK: LSP-14 joints with GT confidence 1 pooled, root-relative error < threshold, %;
    /// the visible joints of missed people count as wrong.
    Pck,
    /// JTA joint-detection F1 at the three thresholds, absolute joints, mean over frames, %.
    F1,
    /// GroupRec's PCOD (pairwise depth order of matched people, 0.3 m equal band), mean over
    /// frames, %; a frame with fewer than two matched people follows [`FewMatches`] (0 by
    /// default, not counted under `exclude`).
    Pcod,
    /// GigaCrowd PA-PPDS (unofficial reproduction), %.
    PaPpds,
    /// GigaCrowd PPDS (unofficial reproduction), %.
    Ppds,
    /// GigaCrowd OKS (COCO-17, all joints, mean over the matched pairs × match rate, so a
    /// single match scores; unofficial reproduction), %.
    Oks,
    /// GigaCrowd PCOD (sign agreement × match rate; unofficial reproduction), %.
    PcodGigacrowd,
    /// GigaCrowd redundancy penalty `clip(P/G − 1.02, 0, 1)` (a fraction; lower is better).
    Rp,
    /// GigaCrowd scale score SS of the PA-PPDS fit (`a` if `a ≤ 1`, else `1/(a + 1e-9)`), %.
    Ss,
    /// GigaCrowd Score `0.3·PA-PPDS + 0.2·SS + 0.1·PCOD + 0.4·OKS − 0.5·RP` per frame, %.
    Score,
}

impl MetricKind {
    /// Whether the metric is a per-person value aggregated by [`Aggregation`] (the others are
    /// per-frame values averaged over frames).
    pub fn is_per_person(self) -> bool {
        matches!(self, Self::MpjpeH36m | Self::MpjpeLsp | Self::PaMpjpeLsp | Self::Pve | Self::Pck)
    }

    /// The GigaCrowd metrics (the public reproduction's): one G for all of them, the people
    /// with keypoints (a person without can never be OKS-associated).
    pub fn is_gigacrowd(self) -> bool {
        matches!(
            self,
            Self::PaPpds
                | Self::Ppds
                | Self::Oks
                | Self::PcodGigacrowd
                | Self::Rp
                | Self::Ss
                | Self::Score
        )
    }

    /// Whether the metric compares pairs of matched people, so that a frame with fewer than
    /// two matches has no value of it ([`FewMatches`]).
    pub fn is_pairwise(self) -> bool {
        matches!(
            self,
            Self::Pcod | Self::PaPpds | Self::Ppds | Self::PcodGigacrowd | Self::Ss | Self::Score
        )
    }

    /// Whether the prediction must carry meshes.
    pub fn needs_vertices(self) -> bool {
        matches!(self, Self::MpjpeH36m | Self::Pve)
    }
}

/// The report's table layout (paper tables).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableLayout {
    /// Paper Table 3: one row per metric, one column per sequence and the mean.
    Panoptic,
    /// Paper Table 2: 3DPCK, F1@0.4, F1@0.8, F1@1.2.
    Jta,
    /// Paper Table 1: PA-PPDS, OKS, PCOD, RP (and the reproduction's SS and Score).
    Gigacrowd,
    /// MPJPE, PA-MPJPE, PVE.
    Synthetic,
}

/// A report column made of the frames whose sequence name contains `contains`
/// (case-insensitive).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceGroup {
    /// Column label (e.g. `Haggling`).
    pub label: String,
    /// Substring of the sequence name (e.g. `haggling`).
    pub contains: String,
}

/// Which ground truth the JTA F1 compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum F1GroundTruth {
    /// The official `jta()` / LoCO: the 14 `JTA_useful` joints of each person's JTA-22
    /// evaluation skeleton ([`crate::GtPerson::eval_joints`]: the pkl's `JTA_joints_3d` /
    /// `JTA_joints_2d`, or the native reader's rows), kept when their **2D** position is on
    /// screen. Without an evaluation skeleton, JTA-22 `gt_joints` are used as they are (the
    /// native reader's conf is that same test); other layouts are an error.
    #[default]
    JtaEval,
    /// The `gt_joints` layout's 14 JTA joints with conf > 0 (e.g. Halpe-26 `halpe_joints_3d`:
    /// Halpe head / neck for JTA head top / neck). Not the benchmark's definition.
    GtJoints,
}

/// Which ground-truth depth the GigaCrowd PCOD orders people by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PcodDepth {
    /// The z of the GT `hvip3d` (the torso centre projected onto the ground plane), as the
    /// public reproduction compares; a person without `hvip3d` takes that projection of its
    /// torso centre onto the frame's ground plane itself, and one with neither is left out of
    /// PCOD (counted in the report).
    #[default]
    Hvip,
    /// The z of the GT torso centre (`torso_center`, else the layout's shoulders and hips when
    /// all four are annotated).
    Torso,
}

/// What a frame with fewer than two matched people scores in the pairwise per-frame metrics
/// (PCOD, PPDS, PA-PPDS, SS). OKS is not pairwise: it is the mean over the matches there are
/// × M/G either way (0 only without a match), and RP is computed as usual.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FewMatches {
    /// 0 for the pairwise metrics (the public reproduction), and Score from those zeros.
    #[default]
    Zero,
    /// Undefined for the pairwise metrics (PCOD, PPDS, PA-PPDS, SS, Score), so the frame
    /// leaves their means; OKS is computed as usual.
    Exclude,
}

pub use crate::metrics::PaFit;

fn default_iou() -> f64 {
    0.05
}
fn default_miss_penalty() -> f64 {
    150.0
}
fn default_batch_size() -> usize {
    32
}
fn default_pck_threshold() -> f64 {
    crate::metrics::PCK_THRESHOLD_M
}
fn default_f1_thresholds() -> [f64; 3] {
    JTA_THRESHOLDS_M
}

/// A fully resolved protocol (see the module docs for the schema and defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolConfig {
    /// Name printed in the report.
    pub name: String,
    /// One line on what it reproduces.
    #[serde(default)]
    pub description: String,
    /// Report layout.
    pub table: TableLayout,
    /// Layout of the ground-truth `joints_3d`.
    pub gt_joints: JointLayout,
    /// Whether the ground-truth joints include the translation.
    #[serde(default)]
    pub gt_frame: GtFrame,
    /// Prediction ↔ ground-truth association.
    #[serde(default)]
    pub association: Association,
    /// Minimum keypoint-box IoU of [`Association::Greedy2d`].
    #[serde(default = "default_iou")]
    pub iou_threshold: f64,
    /// Error (mm) of a ground-truth person without a match.
    #[serde(default = "default_miss_penalty")]
    pub miss_penalty_mm: f64,
    /// Per-person aggregation.
    #[serde(default)]
    pub aggregation: Aggregation,
    /// Samples per batch of [`Aggregation::MeanOfBatchMeans`].
    #[serde(default = "default_batch_size")]
    pub batch_size: usize,
    /// The metrics, in report order.
    pub metrics: Vec<MetricKind>,
    /// Per-sequence columns (the overall column is always there).
    #[serde(default)]
    pub sequences: Vec<SequenceGroup>,
    /// 3DPCK threshold, metres.
    #[serde(default = "default_pck_threshold")]
    pub pck_threshold_m: f64,
    /// JTA F1 thresholds, metres.
    #[serde(default = "default_f1_thresholds")]
    pub f1_thresholds_m: [f64; 3],
    /// Whether the numbers are the benchmark's own definition (false for local
    /// reproductions).
    #[serde(default)]
    pub official: bool,
    /// Printed under the table.
    #[serde(default)]
    pub notes: Vec<String>,
    /// F1 ground truth.
    #[serde(default)]
    pub f1_ground_truth: F1GroundTruth,
    /// F1 as GroupRec's `jta()` evaluates it: its on-screen test (the y test is defeated by
    /// operator precedence: a joint is dropped only when `x < 0` or `x > 1920`, `x > 1921`
    /// when `y` is off screen), and only the frames it has predictions for (it iterates over
    /// them); default false = LoCO's `0 ≤ int(x) ≤ 1920, 0 ≤ int(y) ≤ 1080` over every test
    /// frame.
    #[serde(default)]
    pub compat_grouprec_bounds: bool,
    /// GigaCrowd PCOD ground-truth depth.
    #[serde(default)]
    pub pcod_depth: PcodDepth,
    /// Frames with fewer than two matched people.
    #[serde(default)]
    pub few_matches: FewMatches,
    /// PA-PPDS scale fit.
    #[serde(default)]
    pub pa_fit: PaFit,
}

/// Halpe-26 → GigaCrowd torso (both shoulders, both hips), in the order shoulder L/R, hip L/R.
const HALPE_TORSO: [usize; 4] = [5, 6, 11, 12];

/// The LSP-14 joints of a ground-truth layout (`None` when the layout lacks some of them).
/// Panoptic coco19 has no head top: its nose stands in, as in CRMH's J24 conversion.
pub fn lsp_map(layout: JointLayout) -> Option<Vec<usize>> {
    match layout {
        JointLayout::Halpe26 => Some(HALPE_TO_LSP.to_vec()),
        JointLayout::Lsp14 => Some((0..14).collect()),
        JointLayout::PanopticCoco19 => Some(vec![14, 13, 12, 6, 7, 8, 11, 10, 9, 3, 4, 5, 0, 1]),
        JointLayout::Jta22 => Some(vec![18, 17, 16, 19, 20, 21, 6, 5, 4, 8, 9, 10, 2, 0]),
        _ => None,
    }
}

/// The 14 JTA evaluation joints of a ground-truth layout, in `Halpe2JTA_useful` order.
pub fn jta14_map(layout: JointLayout) -> Option<Vec<usize>> {
    match layout {
        JointLayout::Halpe26 => Some(HALPE_TO_JTA_14.to_vec()),
        JointLayout::Jta22 => Some(JTA_22_TO_JTA_14.to_vec()),
        // JTA-14 = [head_top, neck, R sho/elb/wri, L sho/elb/wri, R hip/knee/ank, L hip/knee/ank].
        JointLayout::Lsp14 => Some(vec![13, 12, 8, 7, 6, 9, 10, 11, 2, 1, 0, 3, 4, 5]),
        _ => None,
    }
}

/// The torso joints (L/R shoulder, L/R hip) of a ground-truth layout.
pub fn torso_map(layout: JointLayout) -> Option<[usize; 4]> {
    match layout {
        JointLayout::Halpe26 | JointLayout::Coco17 => Some(HALPE_TORSO),
        JointLayout::H36m17 => Some([11, 14, 4, 1]),
        JointLayout::Lsp14 => Some([9, 8, 3, 2]),
        JointLayout::Jta22 => Some([8, 4, 19, 16]),
        JointLayout::PanopticCoco19 => Some([3, 9, 6, 12]),
        JointLayout::CrowdPose14 => Some([0, 1, 6, 7]),
        JointLayout::Smpl24 => Some([16, 17, 1, 2]),
        // Layouts added later need their torso named here first.
        #[allow(unreachable_patterns)]
        _ => None,
    }
}

/// The prediction's torso joints in Halpe-26 (shoulders and hips; GigaCrowd's evaluator uses
/// SMPL-54 `[16, 17, 45, 46]`, which our heads do not output).
pub const PRED_TORSO: [usize; 4] = HALPE_TORSO;

impl ProtocolConfig {
    /// The preset's configuration.
    pub fn preset(preset: Preset) -> Self {
        let base = Self {
            name: preset.name().to_owned(),
            description: String::new(),
            table: TableLayout::Synthetic,
            gt_joints: JointLayout::Halpe26,
            gt_frame: GtFrame::Body,
            association: Association::GtBoxes,
            iou_threshold: default_iou(),
            miss_penalty_mm: default_miss_penalty(),
            aggregation: Aggregation::MeanOfBatchMeans,
            batch_size: default_batch_size(),
            metrics: Vec::new(),
            sequences: Vec::new(),
            pck_threshold_m: default_pck_threshold(),
            f1_thresholds_m: default_f1_thresholds(),
            official: false,
            notes: Vec::new(),
            f1_ground_truth: F1GroundTruth::JtaEval,
            compat_grouprec_bounds: false,
            pcod_depth: PcodDepth::Hvip,
            few_matches: FewMatches::Zero,
            pa_fit: PaFit::RmsRatio,
        };
        let panoptic_sequences = ["Haggling", "Mafia", "Ultimatum", "Pizza"]
            .map(|s| SequenceGroup { label: s.to_owned(), contains: s.to_ascii_lowercase() })
            .to_vec();
        match preset {
            Preset::PanopticOfficial => Self {
                description: "GroupRec's MPJPE_H36M_instance: hybrid H36M-17 joints of the \
                              predicted vertices, joint-0 root, GT boxes, mean of batch means \
                              (32 unshuffled samples)"
                    .into(),
                table: TableLayout::Panoptic,
                gt_joints: JointLayout::H36m17,
                metrics: vec![MetricKind::MpjpeH36m],
                sequences: panoptic_sequences,
                official: true,
                notes: vec![
                    "The official code evaluates one combined Panoptic set; per-sequence \
                     columns are each sequence batched on its own (as separate test pkls), \
                     Mean is the combined set."
                        .into(),
                ],
                ..base
            },
            Preset::PanopticLsp14 => Self {
                description: "LSP-14 MPJPE (hip-midpoint root) on native Panoptic coco19 \
                              ground truth, GT boxes, mean of batch means"
                    .into(),
                table: TableLayout::Panoptic,
                gt_joints: JointLayout::PanopticCoco19,
                gt_frame: GtFrame::Camera,
                metrics: vec![MetricKind::MpjpeLsp],
                sequences: panoptic_sequences,
                notes: vec![
                    "coco19 has no spine/jaw/head joints, so the official hybrid H36M-17 \
                     metric cannot be computed; Panoptic's nose stands in for the LSP head \
                     top. Not comparable with the paper's Table 3."
                        .into(),
                ],
                ..base
            },
            Preset::Jta => Self {
                description: "3DPCK@150mm pooled over LSP-14 (hip-midpoint root) and LoCO's \
                              joint-detection F1 on absolute joints"
                    .into(),
                table: TableLayout::Jta,
                gt_joints: JointLayout::Jta22,
                gt_frame: GtFrame::Camera,
                metrics: vec![MetricKind::Pck, MetricKind::F1],
                official: true,
                ..base
            },
            Preset::Gigacrowd => Self {
                description: "PA-PPDS / OKS / PCOD / RP after OKS-greedy association".into(),
                table: TableLayout::Gigacrowd,
                gt_joints: JointLayout::Halpe26,
                association: Association::OksGreedy,
                aggregation: Aggregation::PerPersonMean,
                metrics: vec![
                    MetricKind::PaPpds,
                    MetricKind::Oks,
                    MetricKind::PcodGigacrowd,
                    MetricKind::Rp,
                    MetricKind::Ss,
                    MetricKind::Score,
                ],
                notes: vec![
                    "local reproduction, official evaluator not public (GigaCrowd is scored \
                     by its benchmark server); predicted torso = Halpe shoulders and hips."
                        .into(),
                ],
                ..base
            },
            Preset::Synthetic => Self {
                description: "LSP-14 MPJPE / PA-MPJPE and PVE on the embedded synthetic crowds"
                    .into(),
                metrics: vec![MetricKind::MpjpeLsp, MetricKind::PaMpjpeLsp, MetricKind::Pve],
                ..base
            },
        }
    }

    /// Reads a `[protocol]` table: `preset` (optional) plus overriding keys, strictly.
    pub fn from_value(value: serde_json::Value) -> Result<Self, EvalError> {
        let serde_json::Value::Object(mut table) = value else {
            return Err(EvalError::Protocol("the protocol section must be a table".into()));
        };
        let merged = match table.remove("preset") {
            Some(name) => {
                let preset: Preset = serde_json::from_value(name.clone()).map_err(|_| {
                    let known: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
                    EvalError::Protocol(format!(
                        "unknown preset {name}; known: {}",
                        known.join(", ")
                    ))
                })?;
                let mut base = match serde_json::to_value(Self::preset(preset)) {
                    Ok(serde_json::Value::Object(m)) => m,
                    _ => unreachable!("a protocol serialises to a map"),
                };
                base.extend(table);
                base
            }
            None => table,
        };
        let config: Self = serde_json::from_value(serde_json::Value::Object(merged))
            .map_err(|e| EvalError::Protocol(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Checks that the metrics can be computed from the declared ground truth.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |m: String| Err(EvalError::Protocol(format!("protocol {}: {m}", self.name)));
        if self.metrics.is_empty() {
            return bad("no metrics".into());
        }
        if self.batch_size == 0 {
            return bad("batch_size must be ≥ 1".into());
        }
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !positive(self.pck_threshold_m) || !self.f1_thresholds_m.iter().all(|&t| positive(t)) {
            return bad("thresholds must be finite and positive".into());
        }
        if !(self.miss_penalty_mm.is_finite() && self.miss_penalty_mm >= 0.0) {
            return bad("miss_penalty_mm must be finite and ≥ 0".into());
        }
        if !(0.0..=1.0).contains(&self.iou_threshold) {
            return bad("iou_threshold must be in [0, 1]".into());
        }
        let layout = self.gt_joints;
        for m in &self.metrics {
            let ok = match m {
                MetricKind::MpjpeH36m => layout == JointLayout::H36m17,
                MetricKind::MpjpeLsp | MetricKind::PaMpjpeLsp | MetricKind::Pck => {
                    lsp_map(layout).is_some()
                }
                MetricKind::Pcod => lsp_map(layout).is_some(),
                MetricKind::Pve => true,
                MetricKind::PaPpds
                | MetricKind::Ppds
                | MetricKind::Oks
                | MetricKind::PcodGigacrowd
                | MetricKind::Ss
                | MetricKind::Score
                | MetricKind::Rp => torso_map(layout).is_some(),
                MetricKind::F1 => match self.f1_ground_truth {
                    F1GroundTruth::GtJoints => jta14_map(layout).is_some(),
                    // Checked per person: the evaluation skeleton may come from annotations.
                    F1GroundTruth::JtaEval => true,
                },
            };
            if !ok {
                return bad(format!("metric {m:?} cannot be computed from {layout} ground truth"));
            }
        }
        if self.metrics.contains(&MetricKind::Score) {
            let parts = [
                MetricKind::PaPpds,
                MetricKind::Ss,
                MetricKind::PcodGigacrowd,
                MetricKind::Oks,
                MetricKind::Rp,
            ];
            if let Some(m) = parts.iter().find(|m| !self.metrics.contains(m)) {
                return bad(format!("score needs {m:?} among the metrics"));
            }
        }
        if self.association == Association::Argmin3d && lsp_map(layout).is_none() {
            return bad(format!("argmin_3d needs LSP-14 joints, {layout} has none"));
        }
        Ok(())
    }

    /// Whether any metric needs predicted meshes.
    pub fn needs_vertices(&self) -> bool {
        self.metrics.iter().any(|m| m.needs_vertices())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ProtocolConfig, EvalError> {
        let value: serde_json::Value = toml::from_str(text).expect("toml");
        ProtocolConfig::from_value(value)
    }

    #[test]
    fn protocol_presets_validate_and_round_trip() {
        for p in Preset::ALL {
            let c = ProtocolConfig::preset(p);
            c.validate().expect("preset valid");
            let back: ProtocolConfig =
                serde_json::from_value(serde_json::to_value(&c).expect("ser")).expect("de");
            assert_eq!(back, c);
            assert_eq!(parse(&format!("preset = \"{}\"", p.name())).expect("parse"), c);
        }
        let official = ProtocolConfig::preset(Preset::PanopticOfficial);
        assert_eq!(official.batch_size, 32);
        assert_eq!(official.aggregation, Aggregation::MeanOfBatchMeans);
        assert_eq!(official.association, Association::GtBoxes);
        assert_eq!(official.sequences.len(), 4);
    }

    #[test]
    fn protocol_overrides_and_strictness() {
        let c = parse("preset = \"jta\"\nassociation = \"greedy_2d\"\nbatch_size = 8").expect("ok");
        assert_eq!(
            (c.association, c.batch_size, c.table),
            (Association::Greedy2d, 8, TableLayout::Jta)
        );
        let err = parse("preset = \"jta\"\nbatch_sise = 8").expect_err("unknown key");
        assert!(err.to_string().contains("batch_sise"), "{err}");
        let err = parse("preset = \"nope\"").expect_err("unknown preset");
        assert!(err.to_string().contains("panoptic_official"), "{err}");
        // Without a preset, defaults fill the optional keys.
        let c = parse(
            "name = \"x\"\ntable = \"synthetic\"\ngt_joints = \"halpe26\"\nmetrics = [\"mpjpe_lsp\"]",
        )
        .expect("minimal");
        assert_eq!((c.batch_size, c.miss_penalty_mm, c.iou_threshold), (32, 150.0, 0.05));
        assert_eq!(c.f1_thresholds_m, [0.4, 0.8, 1.2]);
        let err =
            parse("preset = \"synthetic\"\ngt_joints = \"coco17\"\nmetrics = [\"mpjpe_lsp\"]")
                .expect_err("no LSP in coco17");
        assert!(err.to_string().contains("MpjpeLsp"), "{err}");
        let err = parse("preset = \"panoptic_official\"\ngt_joints = \"halpe26\"")
            .expect_err("hybrid needs h36m17");
        assert!(err.to_string().contains("h36m17") || err.to_string().contains("halpe26"));
    }

    #[test]
    fn protocol_joint_maps_pick_the_same_names() {
        use grouprec_smpl::joints::{HALPE_26, JTA_22, LSP_14};
        let jta = lsp_map(JointLayout::Jta22).expect("jta");
        for (k, &j) in jta.iter().enumerate() {
            assert_eq!(JTA_22[j], LSP_14[k]);
        }
        let lsp_to_jta = jta14_map(JointLayout::Lsp14).expect("lsp");
        for (k, &j) in lsp_to_jta.iter().enumerate() {
            assert_eq!(LSP_14[j], HALPE_26[HALPE_TO_JTA_14[k]]);
        }
        let torso = torso_map(JointLayout::Jta22).expect("torso");
        let halpe: Vec<&str> = PRED_TORSO.iter().map(|&k| HALPE_26[k]).collect();
        assert_eq!(torso.map(|k| JTA_22[k]).to_vec(), halpe);
    }
}
