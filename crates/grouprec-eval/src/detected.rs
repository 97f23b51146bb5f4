//! Evaluation on people found in the images instead of the annotation's boxes: the
//! `[detector]` section of an evaluation config — the YOLOX detector over each whole image or
//! over its SAHI slices (the paper's crowd setting), or a detections file — and each frame's
//! reconstruction (`grouprec_infer::Reconstructor`, the path of `grouprec infer`) as
//! predictions without a ground-truth box, which the protocol's association pairs with the
//! ground truth. The ground truth still comes from the dataset's samples; the model never
//! sees them.
//!
//! ```toml
//! [detector]                 # one of weights / boxes
//! weights = "weights/bytetrack_x_mot17.pth.tar"   # YOLOX checkpoint (as infer --detector-weights)
//! input_hw = [800, 1440]     # detector input (default: the official demo's 800×1440)
//! preprocessing = "auto"     # auto (by checkpoint family) | legacy | raw
//! tiles = "auto"             # SAHI slices: "auto" (= input_hw), a side (512) or "HxW";
//!                            # absent: each image letterboxed whole, as the official demo
//! tile_overlap = 0.2         # SAHI's defaults from here on
//! tile_merge = "greedynmm"   # greedynmm | nmm | nms
//! tile_metric = "ios"        # ios | iou
//! tile_threshold = 0.5
//! full_image_pass = true     # SAHI's perform_standard_pred
//! tile_batch = 4             # slices per forward pass
//! # boxes = "detections.json"  # instead of weights: COCO results, as infer --boxes
//! # min_score = 0.0
//! ```
//!
//! The camera of a frame is the one its samples are built with: focal = the frame's `fx`,
//! else its first person's focal, else the image diagonal; principal point at the image
//! centre. With detected boxes equal to the annotation's, in the annotation's order, every
//! prediction is the ground-truth-box run's (a test holds the two reports equal).

use std::path::PathBuf;

use burn::prelude::*;
use grouprec_data::annotation::{Dataset, FrameAnnotation};
use grouprec_detect::DetectorOptions;
use grouprec_detect::tiles::{
    DEFAULT_TILE_BATCH, MatchMetric, MergeKind, MergeSpec, SAHI_MATCH_THRESHOLD, SAHI_OVERLAP,
    SliceSize, TileOptions,
};
use grouprec_image::decode::{ReadOptions, read_rgb_with};
use grouprec_infer::{
    BoxFinder, BoxSource, CameraChoice, FoundBoxes, ImageCamera, ImageJob, InferError, Person,
    Reconstructor,
};
use grouprec_io::CheckpointSpec;
use grouprec_model::{GroupRec, HeadKind};
use grouprec_smpl::Smpl;
use grouprec_smpl::joints::RELATION_JOINT_HALPE_SLOTS;
use serde::Deserialize;

use crate::frame::{FrameKey, PredPerson};
use crate::protocol::{Association, ProtocolConfig};
use crate::{EvalError, Evaluator};

/// A slice size as TOML writes it: `"auto"`, `512` or `"640x800"`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum TilesValue {
    /// A square side in pixels.
    Side(usize),
    /// `auto`, a side or `HxW`.
    Text(String),
}

/// The detector's preprocessing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreprocessingChoice {
    /// By the checkpoint's family (1 class: ByteTrack's legacy; 80: COCO raw BGR).
    #[default]
    Auto,
    /// RGB / 255, ImageNet mean / std.
    Legacy,
    /// BGR 0–255.
    Raw,
}

/// The `[detector]` section (module docs); strict.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorSection {
    /// YOLOX checkpoint.
    #[serde(default)]
    pub weights: Option<PathBuf>,
    /// A detections file instead of the detector.
    #[serde(default)]
    pub boxes: Option<PathBuf>,
    /// Boxes of `boxes` with a lower score are dropped.
    #[serde(default)]
    pub min_score: Option<f64>,
    /// Detector input `[H, W]`.
    #[serde(default)]
    pub input_hw: Option<[usize; 2]>,
    /// Preprocessing.
    #[serde(default)]
    pub preprocessing: PreprocessingChoice,
    /// SAHI slices; `None` = whole images.
    #[serde(default)]
    pub tiles: Option<TilesValue>,
    /// Overlap ratio of neighbouring slices.
    #[serde(default)]
    pub tile_overlap: Option<f64>,
    /// `greedynmm` | `nmm` | `nms`.
    #[serde(default)]
    pub tile_merge: Option<String>,
    /// `ios` | `iou`.
    #[serde(default)]
    pub tile_metric: Option<String>,
    /// Match threshold of the merge.
    #[serde(default)]
    pub tile_threshold: Option<f64>,
    /// Also detect on the whole image.
    #[serde(default)]
    pub full_image_pass: Option<bool>,
    /// Slices per forward pass.
    #[serde(default)]
    pub tile_batch: Option<usize>,
}

fn section_error(reason: impl std::fmt::Display) -> EvalError {
    EvalError::Config(format!("[detector]: {reason}"))
}

impl DetectorSection {
    /// The tiled detection asked for, checked against the detector input size; `None`
    /// without `tiles`. Tile keys without `tiles`, and `tiles` with `boxes`, are errors.
    pub fn tile_options(&self) -> Result<Option<TileOptions>, EvalError> {
        let tile_keys = [
            ("tile_overlap", self.tile_overlap.is_some()),
            ("tile_merge", self.tile_merge.is_some()),
            ("tile_metric", self.tile_metric.is_some()),
            ("tile_threshold", self.tile_threshold.is_some()),
            ("full_image_pass", self.full_image_pass.is_some()),
            ("tile_batch", self.tile_batch.is_some()),
        ];
        let Some(tiles) = &self.tiles else {
            return match tile_keys.iter().find(|(_, set)| *set) {
                Some((key, _)) => Err(section_error(format!("{key} without tiles"))),
                None => Ok(None),
            };
        };
        let slice = match tiles {
            TilesValue::Side(side) => side.to_string().parse::<SliceSize>(),
            TilesValue::Text(text) => text.parse::<SliceSize>(),
        }
        .map_err(|e| section_error(format!("tiles {e}")))?;
        let kind = match &self.tile_merge {
            Some(k) => {
                k.parse::<MergeKind>().map_err(|e| section_error(format!("tile_merge {e}")))?
            }
            None => MergeKind::default(),
        };
        let metric = match &self.tile_metric {
            Some(m) => {
                m.parse::<MatchMetric>().map_err(|e| section_error(format!("tile_metric {e}")))?
            }
            None => MatchMetric::default(),
        };
        let overlap = self.tile_overlap.unwrap_or(SAHI_OVERLAP);
        let options = TileOptions {
            slice,
            overlap_h: overlap,
            overlap_w: overlap,
            merge: MergeSpec {
                kind,
                metric,
                threshold: self.tile_threshold.unwrap_or(SAHI_MATCH_THRESHOLD),
            },
            full_image_pass: self.full_image_pass.unwrap_or(true),
            batch: self.tile_batch.unwrap_or(DEFAULT_TILE_BATCH),
        };
        options.validate(self.input_hw()).map_err(section_error)?;
        Ok(Some(options))
    }

    /// The detector's overrides of what its checkpoint implies.
    pub fn detector_options(&self) -> DetectorOptions {
        DetectorOptions {
            preprocessing: match self.preprocessing {
                PreprocessingChoice::Auto => None,
                PreprocessingChoice::Legacy => Some(grouprec_detect::Preprocessing::Legacy),
                PreprocessingChoice::Raw => Some(grouprec_detect::Preprocessing::Raw),
            },
            input_hw: Some(self.input_hw()),
        }
    }

    /// The detector input `[H, W]`: `input_hw`, else the official demo's.
    pub fn input_hw(&self) -> [usize; 2] {
        self.input_hw.unwrap_or(grouprec_detect::DEMO_INPUT_HW)
    }

    /// Checks the section alone: one of `weights` / `boxes`, the keys each allows, the tiles.
    pub fn validate(&self) -> Result<(), EvalError> {
        match (&self.weights, &self.boxes) {
            (Some(_), Some(_)) => {
                return Err(section_error(
                    "weights (a detector) and boxes (a detections file instead of one): give one",
                ));
            }
            (None, None) => {
                return Err(section_error(
                    "give weights (a YOLOX checkpoint) or boxes (a detections file)",
                ));
            }
            (None, Some(_)) => {
                if self.tiles.is_some() {
                    return Err(section_error(
                        "tiles slices the images for the detector; boxes replaces the detector",
                    ));
                }
                if self.input_hw.is_some() || self.preprocessing != PreprocessingChoice::Auto {
                    return Err(section_error("input_hw and preprocessing are the detector's"));
                }
            }
            (Some(_), None) => {
                if self.min_score.is_some() {
                    return Err(section_error(
                        "min_score filters a detections file (the detector keeps the demo's)",
                    ));
                }
            }
        }
        grouprec_detect::check_input_hw(self.input_hw()).map_err(section_error)?;
        self.tile_options()?;
        Ok(())
    }

    /// Where the boxes come from, the detections file read.
    pub fn box_source(&self) -> Result<BoxSource, EvalError> {
        self.validate()?;
        Ok(match (&self.weights, &self.boxes) {
            (Some(weights), _) => BoxSource::Detector {
                spec: CheckpointSpec::new(weights),
                options: self.detector_options(),
                tiles: self.tile_options()?,
            },
            (None, Some(file)) => {
                let min_score = self.min_score.unwrap_or(0.0);
                BoxSource::Given {
                    origin: file.display().to_string(),
                    min_score,
                    by_name: grouprec_data::detections::person_boxes_by_file_name(file, min_score)?,
                }
            }
            (None, None) => unreachable!("validated"),
        })
    }
}

/// Checks that a run with `[detector]` can pair what it predicts: the protocol must associate
/// predictions with the ground truth itself, and the model must read images.
pub(crate) fn check_run(
    protocol: &ProtocolConfig,
    model: &grouprec_model::ModelConfig,
) -> Result<(), EvalError> {
    if protocol.association == Association::GtBoxes {
        return Err(section_error(format!(
            "protocol {} pairs each prediction with the ground-truth box it was made from \
             (association = \"gt_boxes\"); predictions from detected boxes need an association \
             that matches them: set [protocol] association = \"greedy_2d\", \"argmin_3d\" or \
             \"oks_greedy\"",
            protocol.name
        )));
    }
    if model.backbone().map_err(|e| EvalError::Config(format!("[model]: {e}")))?.is_none() {
        return Err(section_error(format!(
            "model {} reads backbone features, not images; detected people need a model with a \
             backbone (relation, relation_joint)",
            model.model
        )));
    }
    Ok(())
}

/// What the detection pass did over the split, for the report's boxes line.
#[derive(Debug, Default)]
pub(crate) struct Detected {
    frames: usize,
    boxes: usize,
    reconstructed: usize,
    slices: usize,
    before_merge: usize,
}

/// A frame's camera as its samples take it (module docs).
fn frame_camera(frame: &FrameAnnotation) -> Result<ImageCamera, InferError> {
    let (w, h) = (f64::from(frame.width), f64::from(frame.height));
    let focal = frame
        .intrinsics
        .map(|i| i.fx)
        .or(frame.people.first().and_then(|p| p.focal))
        .unwrap_or_else(|| w.hypot(h));
    CameraChoice::Focal(focal).resolve(frame.width, frame.height)
}

/// A reconstructed person as the evaluation's prediction: body-frame joints and mesh (camera
/// frame less the translation), Halpe-26 rows (the joint model's 14 in their slots, the rest
/// 0 and projected, as `JointPrediction` holds them).
fn prediction(person: &Person, head: HeadKind, camera: &ImageCamera) -> PredPerson {
    let t = person.translation.map(f64::from);
    let body = |p: &[f32; 3]| std::array::from_fn(|c| f64::from(p[c]) - t[c]);
    let (joints, keypoints_2d) = match head {
        HeadKind::Smpl => (
            person.joints_3d.iter().map(body).collect(),
            person.keypoints_2d.iter().map(|k| k.map(f64::from)).collect(),
        ),
        HeadKind::Joints => {
            let zero = camera.project(person.translation).map(f64::from);
            let mut joints = vec![[0.0; 3]; grouprec_data::sample::NUM_KEYPOINTS];
            let mut kp = vec![zero; grouprec_data::sample::NUM_KEYPOINTS];
            for (k, slot) in RELATION_JOINT_HALPE_SLOTS.enumerate() {
                joints[slot] = body(&person.joints_3d[k]);
                kp[slot] = person.keypoints_2d[k].map(f64::from);
            }
            (joints, kp)
        }
    };
    PredPerson {
        gt_index: None,
        joints,
        cam_t: t,
        h36m: None,
        vertices: person.vertices.as_ref().map(|v| v.iter().map(body).collect()),
        keypoints_2d: Some(keypoints_2d),
    }
}

/// Everything the detection pass needs.
pub(crate) struct DetectionPass<'a> {
    pub(crate) finder: &'a BoxFinder,
    pub(crate) model: &'a GroupRec,
    pub(crate) smpl: &'a Smpl,
    pub(crate) device: &'a Device,
    pub(crate) read: ReadOptions,
    pub(crate) samples_per_forward: usize,
    pub(crate) noise_seed: Option<u64>,
}

impl DetectionPass<'_> {
    /// Detects and reconstructs the people of every frame of `dataset` and adds them to
    /// `evaluator` as the frame's predictions; `on_frame(done, total)` before the first frame
    /// and after each, `on_slices(done, total)` within one.
    pub(crate) fn run(
        &self,
        dataset: &dyn Dataset,
        evaluator: &mut Evaluator,
        on_frame: &mut dyn FnMut(usize, usize),
        on_slices: &mut dyn FnMut(usize, usize),
    ) -> Result<Detected, EvalError> {
        let head = self.model.head.config.head_kind;
        let reconstructor = Reconstructor {
            model: self.model,
            smpl: self.smpl,
            device: self.device.clone(),
            samples_per_forward: self.samples_per_forward.max(1),
            noise_seed: self.noise_seed,
            progress: None,
        };
        let mut done = Detected::default();
        let total = dataset.len();
        on_frame(0, total);
        for i in 0..total {
            let frame = dataset.frame(i)?;
            let key = FrameKey::of(&frame);
            let path = frame.image.clone().ok_or_else(|| EvalError::Input {
                frame: key.to_string(),
                reason: "[detector]: the frame has no image to detect people in".into(),
            })?;
            let in_image = |source: InferError| {
                EvalError::Infer(InferError::InImage {
                    path: path.clone(),
                    source: Box::new(source),
                })
            };
            let image = read_rgb_with(&path, &self.read).map_err(InferError::from)?;
            if image.dimensions() != (frame.width, frame.height) {
                return Err(in_image(InferError::Options(format!(
                    "the image is {}×{}, its annotation says {}×{}",
                    image.width(),
                    image.height(),
                    frame.width,
                    frame.height
                ))));
            }
            let FoundBoxes { boxes, tiles } =
                self.finder.find(&image, &path, on_slices).map_err(in_image)?;
            let camera = frame_camera(&frame).map_err(in_image)?;
            let job = ImageJob { image: &image, boxes: &boxes, camera };
            let people = reconstructor
                .reconstruct(std::slice::from_ref(&job))
                .map_err(in_image)?
                .pop()
                .map(|r| r.people)
                .unwrap_or_default();
            done.frames += 1;
            done.boxes += boxes.len();
            done.reconstructed += people.len();
            if let Some(t) = tiles {
                done.slices += t.slices;
                done.before_merge += t.boxes_before_merge;
            }
            let preds = people.iter().map(|p| prediction(p, head, &camera)).collect();
            evaluator.add_predictions(&key, preds)?;
            on_frame(i + 1, total);
        }
        Ok(done)
    }
}

impl Detected {
    /// The report's boxes line.
    pub(crate) fn describe(&self, finder: &BoxFinder) -> String {
        let info = finder.info();
        let origin = info.weights.as_deref().unwrap_or("?");
        let tiles = if self.slices > 0 {
            format!(", {} slices, {} boxes before the merge", self.slices, self.before_merge)
        } else {
            String::new()
        };
        let found = format!(
            "{} frames: {} boxes{tiles}, {} people reconstructed",
            self.frames, self.boxes, self.reconstructed
        );
        if finder.is_detector() {
            format!("detected by {origin} ({}); {found}", info.source)
        } else {
            format!("given in {origin} (min score {}); {found}", info.min_score)
        }
    }
}

/// The boxes line of a run on the annotation's boxes.
pub(crate) const GROUND_TRUTH_BOXES: &str =
    "the annotation's ground-truth boxes (one prediction per annotated person)";
