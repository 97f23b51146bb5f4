//! The per-image result file `<stem>.json`: a documented, versioned schema other tools (and
//! other Rust code, through these structs) can rely on.
//!
//! Units and frames: pixels for `bbox` and `keypoints_2d` (origin at the top-left corner of
//! the stored image, x right, y down); metres in the **camera frame** for `translation` and
//! `joints_3d` (origin at the camera centre, x right, y down, z forward — the official demo's
//! frame, in which `keypoints_2d` are exactly the pinhole projection of `joints_3d` with
//! `camera`). SMPL `pose` is 24 × 3 axis-angle (root first, SMPL's joint order) and `betas`
//! the 10 shape coefficients; the mesh is `SMPL(pose, betas) + translation`.
//!
//! Versioning: `schema_version` changes whenever a field changes meaning or is removed;
//! fields may be added without a change (readers should ignore unknown fields; these structs
//! do, so a newer file still loads).

use serde::{Deserialize, Serialize};

use crate::camera::ImageCamera;

/// Version of the layout below.
///
/// - 1: the first layout.
/// - 2: `people[].track_id` (frames of a clip run with `--track`).
/// - 3: `fit` and `people[].fit` (results of `grouprec annotate`).
pub const SCHEMA_VERSION: u32 = 3;

/// One image's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageResult {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// The photo.
    pub image: ImageInfo,
    /// Camera used to place people (focal, principal point) and how it was chosen.
    pub camera: CameraInfo,
    /// Network, weights and body model.
    pub model: ModelInfo,
    /// Where the boxes came from.
    pub detector: DetectorInfo,
    /// Names of the rows of every person's `keypoints_2d` / `joints_3d`.
    pub joint_names: Vec<String>,
    /// The people, in detection order (the order the model grouped them in).
    pub people: Vec<PersonResult>,
    /// Boxes that were given but could not be reconstructed (degenerate), with the reason.
    pub skipped: Vec<SkippedBox>,
    /// How `grouprec annotate` fitted the people to their 2D keypoints; absent in `infer`'s
    /// results.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<ImageFitInfo>,
}

/// An annotated image's fit (`grouprec annotate`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageFitInfo {
    /// What was fine-tuned: `full` (the network) or `head` (the relation head on the
    /// pretrained backbone's features).
    pub fine_tune: String,
    /// Forward passes over all fit batches.
    pub iterations: usize,
    /// Mean over people of the fitted reprojection error, px (`null` without a keypoint of
    /// positive confidence).
    pub reprojection_px: Option<f64>,
    /// The same for the network's own prediction (the first forward pass).
    pub initial_reprojection_px: Option<f64>,
    /// Per fit batch (people of one image are fitted together, at most 50 at a time).
    pub batches: Vec<FitBatchInfo>,
}

/// One fit batch of an annotated image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitBatchInfo {
    /// People in the batch.
    pub people: usize,
    /// Forward passes run.
    pub iterations: usize,
    /// The objective at the first forward pass.
    pub initial_loss: f64,
    /// The objective at the last one (whose prediction is the result).
    pub final_loss: f64,
    /// True when the iteration cap ended the fit before the loss settled.
    pub capped: bool,
}

/// One annotated person's fit (`grouprec annotate`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PersonFitInfo {
    /// Mean distance between the fitted projection and the keypoints of positive confidence,
    /// px (`null` without one).
    pub reprojection_px: Option<f64>,
    /// The same for the network's own prediction.
    pub initial_reprojection_px: Option<f64>,
    /// The fit batch the person was fitted in ([`ImageFitInfo::batches`]).
    pub batch: usize,
}

/// The photo a result belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageInfo {
    /// Path as given on the command line.
    pub path: String,
    /// Width in pixels (after decoding).
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// The camera of an image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// `diagonal` (CLIFF: focal = image diagonal), `jta` (the official demo's fixed camera),
    /// `focal` (given) or `intrinsics` (given).
    pub source: String,
    /// Focal length in pixels.
    pub focal: f64,
    /// Principal point `(cx, cy)` in pixels.
    pub principal_point: [f64; 2],
}

impl CameraInfo {
    /// The camera as the projection type.
    pub fn camera(&self) -> ImageCamera {
        ImageCamera { focal: self.focal, principal_point: self.principal_point }
    }
}

/// What reconstructed the people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Official model type (`relation`, `relation_joint`, …).
    pub kind: String,
    /// Weights file, or `null` for random weights.
    pub weights: Option<String>,
    /// Body model file, or `surrogate (licence-free; not SMPL)`; `null` for the joint model.
    pub body_model: Option<String>,
    /// How people were grouped for relational reasoning, e.g. `chunks of 8 in detection
    /// order (official)`.
    pub relation: String,
    /// `off` (deterministic, the default) or the seed of the sampled Gumbel noise.
    pub gumbel_noise: String,
}

/// Where the boxes came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectorInfo {
    /// `yolox` (with the weights in `weights`) or `boxes` (a detections file in `weights`).
    pub source: String,
    /// Weights or detections file.
    pub weights: Option<String>,
    /// Minimum score kept.
    pub min_score: f64,
    /// The image's slicing-aided detection (`--tiles`); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tiles: Option<TileCounts>,
}

/// What the tiled detection of one image did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TileCounts {
    /// Slices the image was cut into.
    pub slices: usize,
    /// Whether the whole image was detected too.
    pub full_image_pass: bool,
    /// Boxes of all slices and the full-image pass before the merge (`people` holds the
    /// merged ones).
    pub boxes_before_merge: usize,
}

impl From<&grouprec_detect::TiledDetection> for TileCounts {
    fn from(found: &grouprec_detect::TiledDetection) -> Self {
        Self {
            slices: found.slices,
            full_image_pass: found.full_image_pass,
            boxes_before_merge: found.before_merge,
        }
    }
}

/// One person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonResult {
    /// Position in `people` (0-based; `person_NNN.obj` uses it).
    pub index: usize,
    /// Box `(x1, y1, x2, y2)` in pixels.
    pub bbox: [f64; 4],
    /// Detector score (1 for boxes given without one).
    pub score: f64,
    /// Group sample and slot the person was reasoned in (people of one sample interact).
    pub group: GroupSlot,
    /// SMPL parameters; `null` for the joint-regression model.
    pub smpl: Option<SmplParams>,
    /// Camera-frame translation of the body (metres): the model's `pred_cam_t`.
    pub translation: [f32; 3],
    /// 2D keypoints (pixels), rows named by `joint_names`.
    pub keypoints_2d: Vec<[f32; 2]>,
    /// 3D joints in the camera frame (metres), rows named by `joint_names`.
    pub joints_3d: Vec<[f32; 3]>,
    /// Track id through the clip (`infer --track`); absent for photos and for people on no
    /// confirmed track.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_id: Option<u64>,
    /// The fit (`grouprec annotate`); absent in `infer`'s results.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<PersonFitInfo>,
}

/// Group sample and slot of a person.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroupSlot {
    /// Sample index within the image.
    pub sample: usize,
    /// Slot within the sample.
    pub slot: usize,
}

/// SMPL parameters of one person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmplParams {
    /// 72 axis-angle values (24 joints × 3, root first).
    pub pose: Vec<f32>,
    /// 10 shape coefficients.
    pub betas: Vec<f32>,
}

/// A given box that was not reconstructed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedBox {
    /// Box as given.
    pub bbox: [f64; 4],
    /// Why.
    pub reason: String,
}
