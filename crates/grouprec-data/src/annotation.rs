//! What every reader produces: one [`FrameAnnotation`] per image, in one set of units
//! (pixels for 2D, metres in the camera frame for 3D), whatever the file format was.
//!
//! Readers implement [`Dataset`]; everything downstream (GT construction, batching, statistics,
//! evaluation) sees only these types.

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::DataError;

/// The joint order of a keypoint or joint array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointLayout {
    /// Halpe-26 (`grouprec_smpl::joints::HALPE_26`); its first 17 joints are COCO-17.
    Halpe26,
    /// COCO-17 keypoints (COCO, CrowdPose's first 12 body joints are mapped into it).
    Coco17,
    /// CrowdPose-14 keypoints, in CrowdPose order.
    CrowdPose14,
    /// CMU Panoptic `coco19` (neck, nose, body centre, …; the toolbox's `joints19`).
    PanopticCoco19,
    /// H36M-17 (`grouprec_smpl::joints::H36M_17`); the official Panoptic GT is the *hybrid*
    /// H36M-17 that the official `MPJPE_H36M` metric reads.
    H36m17,
    /// LSP-14 (`grouprec_smpl::joints::LSP_14`).
    Lsp14,
    /// JTA-22 (`grouprec_smpl::joints::JTA_22`).
    Jta22,
    /// SMPL-24 kinematic joints.
    Smpl24,
    /// BEV's 14 Panoptic evaluation joints: LSP-14 with the head top replaced by the pelvis
    /// (`[R-ankle, R-knee, R-hip, L-hip, L-knee, L-ankle, R-wrist, R-elbow, R-shoulder,
    /// L-shoulder, L-elbow, L-wrist, neck, pelvis]`, as BEV's Panoptic evaluation orders them).
    Bev14,
}

impl JointLayout {
    /// Number of joints.
    pub fn len(self) -> usize {
        match self {
            Self::Halpe26 => 26,
            Self::Coco17 => 17,
            Self::CrowdPose14 => 14,
            Self::PanopticCoco19 => 19,
            Self::H36m17 => 17,
            Self::Lsp14 => 14,
            Self::Jta22 => 22,
            Self::Smpl24 => 24,
            Self::Bev14 => 14,
        }
    }

    /// Never true (every layout has joints); present for clippy's `len_without_is_empty`.
    pub fn is_empty(self) -> bool {
        false
    }
}

impl fmt::Display for JointLayout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Self::Halpe26 => "halpe26",
            Self::Coco17 => "coco17",
            Self::CrowdPose14 => "crowdpose14",
            Self::PanopticCoco19 => "panoptic_coco19",
            Self::H36m17 => "h36m17",
            Self::Lsp14 => "lsp14",
            Self::Jta22 => "jta22",
            Self::Smpl24 => "smpl24",
            Self::Bev14 => "bev14",
        };
        f.write_str(s)
    }
}

/// 2D keypoints in full-image pixels: `(x, y, confidence)` per joint; confidence 0 = not
/// annotated or not visible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Keypoints2d {
    /// Joint order.
    pub layout: JointLayout,
    /// `layout.len()` rows of `[x, y, conf]`.
    pub points: Vec<[f64; 3]>,
}

/// 3D joints in metres in the camera frame: `(x, y, z, confidence)` per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joints3d {
    /// Joint order.
    pub layout: JointLayout,
    /// `layout.len()` rows of `[x, y, z, conf]`.
    pub points: Vec<[f64; 4]>,
}

/// SMPL parameters of one person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmplParams {
    /// Axis-angle pose, 72 values (global orientation first).
    pub pose: Vec<f64>,
    /// Shape coefficients (10).
    pub betas: Vec<f64>,
    /// Camera-frame translation, when the annotation has one.
    pub translation: Option<[f64; 3]>,
}

pub use grouprec_geometry::Intrinsics;

/// A crop window as the official code stores it: centre in pixels and scale = box side / 200.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CropWindow {
    /// `(cx, cy)` in full-image pixels.
    pub center: [f64; 2],
    /// Box side / 200.
    pub scale: f64,
}

/// One person of a frame. Every field is optional: each format carries a different subset,
/// and the consumers say which ones they need (with an error naming the missing field).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PersonAnnotation {
    /// The person's id within the file (pkl key, track id, annotation id).
    pub id: String,
    /// Box `[x1, y1, x2, y2]` in pixels (may leave the image).
    pub bbox: Option<[f64; 4]>,
    /// Detector or annotation score (detections JSON).
    pub score: Option<f64>,
    /// 2D keypoints.
    pub keypoints_2d: Option<Keypoints2d>,
    /// 3D joints in the camera frame.
    pub joints_3d: Option<Joints3d>,
    /// SMPL parameters.
    pub smpl: Option<SmplParams>,
    /// Focal length in pixels, when the annotation gives one per person (official `intri`).
    pub focal: Option<f64>,
    /// The official crop window (`gt_center`, `gt_patch_scale`).
    pub crop: Option<CropWindow>,
    /// A precomputed backbone feature (`gt_box_cliff_features_hr48`, or the feature cache).
    pub feature: Option<Vec<f32>>,
    /// GigaCrowd's human visible-in-image point (hvip), pixels.
    pub hvip: Option<[f64; 2]>,
    /// True when the format flags the person as (mostly) occluded.
    pub occluded: bool,
    /// 3D joints of the dataset's own evaluation skeleton when the file stores them beside
    /// [`joints_3d`](Self::joints_3d) (official JTA test pkl: `JTA_joints_3d`, JTA-22).
    #[serde(default)]
    pub eval_joints_3d: Option<Joints3d>,
    /// 2D keypoints of the evaluation skeleton (official JTA test pkl: `JTA_joints_2d`).
    #[serde(default)]
    pub eval_keypoints_2d: Option<Keypoints2d>,
    /// GigaCrowd's hvip in 3D (camera frame, metres, on the ground plane).
    #[serde(default)]
    pub hvip_3d: Option<[f64; 3]>,
    /// GigaCrowd's 3D torso centre (camera frame, metres).
    #[serde(default)]
    pub torso_center: Option<[f64; 3]>,
}

/// One image and its people.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameAnnotation {
    /// Dataset name (as configured).
    pub dataset: String,
    /// Sequence (Panoptic sequence, JTA `seq_*`, pkl sequence index, COCO: "").
    pub sequence: String,
    /// Frame id within the sequence (file stem, frame number, image id).
    pub frame: String,
    /// Image file, already joined with the dataset root; `None` for image-less sources.
    pub image: Option<PathBuf>,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera intrinsics, when known.
    pub intrinsics: Option<Intrinsics>,
    /// Ground plane `n·X + d = 0` as `[nx, ny, nz, d]` in the camera frame (GigaCrowd).
    pub ground_plane: Option<[f64; 4]>,
    /// The people (may be empty).
    pub people: Vec<PersonAnnotation>,
    /// People that are ground truth but that no model can be given: nothing of their box is
    /// in the image (a confident Panoptic body projecting outside it; a JTA person of LoCO's
    /// split with no evaluation joint on screen). No sample is built for them (the sample
    /// builder, the loader and the statistics read [`people`](Self::people) only); the
    /// evaluation scores them as ground truth without a prediction, as a benchmark that
    /// keeps them in its annotation does.
    #[serde(default)]
    pub ground_truth_only: Vec<PersonAnnotation>,
    /// CrowdPose's per-image `crowdIndex` (its API splits easy / medium / hard on it).
    #[serde(default)]
    pub crowd_index: Option<f64>,
}

/// Which split of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Training split.
    Train,
    /// Validation split.
    Val,
    /// Test split.
    Test,
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Train => "train",
            Self::Val => "val",
            Self::Test => "test",
        })
    }
}

/// A dataset split indexed by frame. Readers parse their index files at construction and
/// return frames in a fixed order (the same for every run), so that a seeded shuffle is
/// reproducible.
pub trait Dataset: Send + Sync + fmt::Debug {
    /// The configured name (used in reports and errors).
    fn name(&self) -> &str;
    /// The split this reader serves.
    fn split(&self) -> Split;
    /// Number of frames.
    fn len(&self) -> usize;
    /// True when there are no frames.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Frame `index` (< `len()`); errors name the file, the record and the field.
    fn frame(&self, index: usize) -> Result<FrameAnnotation, DataError>;
}
