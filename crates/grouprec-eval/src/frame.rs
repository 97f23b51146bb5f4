//! The runner's host input: one [`EvalFrame`] per image, with its ground-truth people and its
//! predictions, in metres (3D) and full-image pixels (2D). The model side
//! ([`crate::Evaluator::add_batch`]) builds these from batches; tests and external
//! predictions can build them directly.

use grouprec_data::annotation::{FrameAnnotation, JointLayout, PersonAnnotation};
use serde::{Deserialize, Serialize};

/// Which image a frame is.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct FrameKey {
    /// Dataset name.
    pub dataset: String,
    /// Sequence name (per-sequence columns match on it).
    pub sequence: String,
    /// Frame id.
    pub frame: String,
}

impl std::fmt::Display for FrameKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}/{}", self.dataset, self.sequence, self.frame)
    }
}

/// A person's JTA-22 evaluation skeleton (the official test pkl's `JTA_joints_3d` /
/// `JTA_joints_2d`, or the native reader's rows): what the JTA F1 compares, whatever layout
/// `joints` has.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalSkeleton {
    /// 22 camera-frame joints `(x, y, z, conf)`, metres; conf > 0 = annotated.
    pub joints_3d: Vec<[f64; 4]>,
    /// The same joints' 2D positions in full-image pixels (the on-screen test reads them).
    pub keypoints_2d: Vec<[f64; 2]>,
}

impl EvalSkeleton {
    /// The skeleton of an annotated person, when it has JTA-22 evaluation joints (and their
    /// 2D positions).
    pub fn of(person: &PersonAnnotation) -> Option<Self> {
        let (j, k) = (person.eval_joints_3d.as_ref()?, person.eval_keypoints_2d.as_ref()?);
        (j.layout == JointLayout::Jta22 && k.layout == JointLayout::Jta22).then(|| Self {
            joints_3d: j.points.clone(),
            keypoints_2d: k.points.iter().map(|q| [q[0], q[1]]).collect(),
        })
    }
}

/// One ground-truth person.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GtPerson {
    /// Index of the group sample (≤ N-person chunk) this person was batched in, in test order;
    /// [`crate::Aggregation::MeanOfBatchMeans`] forms batches of consecutive samples.
    pub sample: usize,
    /// 3D joints `(x, y, z, conf)` in the protocol's `gt_joints` layout, metres.
    pub joints: Vec<[f64; 4]>,
    /// Camera translation; absolute joints are `joints + cam_t` in the body frame
    /// ([`crate::GtFrame::Body`]).
    pub cam_t: [f64; 3],
    /// Mesh without translation, when SMPL ground truth exists (PVE).
    pub vertices: Option<Vec<[f64; 3]>>,
    /// Halpe-26 keypoints `(x, y, conf)` in full-image pixels (2D association, OKS).
    pub keypoints_2d: Vec<[f64; 3]>,
    /// Box `[x1, y1, x2, y2]`, pixels (OKS area).
    pub bbox: [f64; 4],
    /// Camera-frame torso centre when the annotation has one (GigaCrowd `torso_center`);
    /// `None` = the mean of the layout's shoulders and hips (absolute).
    pub torso: Option<[f64; 3]>,
    /// The JTA-22 evaluation skeleton, when known ([`crate::F1GroundTruth::JtaEval`]).
    pub eval_joints: Option<EvalSkeleton>,
    /// GigaCrowd's `hvip3d` (camera frame, metres): the depth [`crate::PcodDepth::Hvip`] reads.
    pub hvip_3d: Option<[f64; 3]>,
    /// The frame's ground plane `n·X + d = 0` as `[nx, ny, nz, d]` (camera frame, GigaCrowd):
    /// without `hvip3d`, [`crate::PcodDepth::Hvip`] takes the torso centre's orthogonal
    /// projection onto it, the ground point as the reproduction defines it.
    pub ground_plane: Option<[f64; 4]>,
    /// No sample was built for this person (nothing of its box is in the image,
    /// [`FrameAnnotation::ground_truth_only`]): it has no prediction of its own.
    pub ground_truth_only: bool,
}

impl GtPerson {
    /// Takes the evaluation-only ground truth of `person` (its annotation in `frame`): the
    /// JTA-22 evaluation skeleton, `hvip3d`, the frame's ground plane, and the torso centre
    /// when this person has none.
    pub fn annotate(&mut self, frame: &FrameAnnotation, person: &PersonAnnotation) {
        self.eval_joints = EvalSkeleton::of(person);
        self.hvip_3d = person.hvip_3d;
        self.ground_plane = frame.ground_plane;
        if self.torso.is_none() {
            self.torso = person.torso_center;
        }
    }

    /// A person of `frame`'s [`FrameAnnotation::ground_truth_only`] as ground truth: its 3D
    /// joints (which must be in `layout`, the protocol's ground-truth layout; a person without
    /// them gets zero joints with conf 0), keypoints as Halpe-26, box and the evaluation-only
    /// ground truth of [`Self::annotate`]. Errors name what does not fit.
    pub fn from_annotation(
        frame: &FrameAnnotation,
        person: &PersonAnnotation,
        layout: JointLayout,
        sample: usize,
    ) -> Result<Self, String> {
        let joints = match &person.joints_3d {
            Some(j) if j.layout == layout && j.points.len() == layout.len() => j.points.clone(),
            Some(j) => {
                return Err(format!(
                    "ground-truth-only person {} has {} 3D joints ({} rows), the protocol \
                     reads {layout}",
                    person.id,
                    j.layout,
                    j.points.len()
                ));
            }
            None => vec![[0.0; 4]; layout.len()],
        };
        let mut out = Self {
            sample,
            joints,
            keypoints_2d: person
                .keypoints_2d
                .as_ref()
                .map_or_else(|| vec![[0.0; 3]; 26], grouprec_data::joints::to_halpe26),
            bbox: person.bbox.unwrap_or([0.0; 4]),
            ground_truth_only: true,
            ..Default::default()
        };
        out.annotate(frame, person);
        Ok(out)
    }

    /// Whether the person has 2D keypoints (a COCO-17 keypoint with conf > 0): GigaCrowd's
    /// `keypoints: null` people have none and are left out of OKS.
    pub fn has_keypoints(&self) -> bool {
        self.keypoints_2d.iter().take(17).any(|k| k[2] > 0.0)
    }
}

/// One predicted person.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PredPerson {
    /// The ground-truth person (index into [`EvalFrame::gt`]) whose box this prediction was
    /// made from; `None` for detections. [`crate::Association::GtBoxes`] pairs on it.
    pub gt_index: Option<usize>,
    /// Halpe-26 joints without translation (`pred_joints`), metres.
    pub joints: Vec<[f64; 3]>,
    /// Camera translation (`pred_cam_t`).
    pub cam_t: [f64; 3],
    /// The hybrid H36M-17 joints of the predicted mesh, without translation (Panoptic).
    pub h36m: Option<Vec<[f64; 3]>>,
    /// Mesh without translation (PVE).
    pub vertices: Option<Vec<[f64; 3]>>,
    /// Projected Halpe-26 keypoints, full-image pixels.
    pub keypoints_2d: Option<Vec<[f64; 2]>>,
}

impl PredPerson {
    /// Whether every value the metrics may read is finite.
    pub fn is_finite(&self) -> bool {
        let pts = |v: &[[f64; 3]]| v.iter().flatten().all(|x| x.is_finite());
        pts(&self.joints)
            && self.cam_t.iter().all(|x| x.is_finite())
            && self.h36m.as_deref().is_none_or(pts)
            && self.vertices.as_deref().is_none_or(pts)
            && self.keypoints_2d.as_ref().is_none_or(|k| k.iter().flatten().all(|x| x.is_finite()))
    }
}

impl FrameKey {
    /// The key of an annotated frame.
    pub fn of(frame: &FrameAnnotation) -> Self {
        Self {
            dataset: frame.dataset.clone(),
            sequence: frame.sequence.clone(),
            frame: frame.frame.clone(),
        }
    }
}

/// One image: its ground-truth people and every prediction.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvalFrame {
    /// Which image.
    pub key: FrameKey,
    /// Ground-truth people (may be empty).
    pub gt: Vec<GtPerson>,
    /// Predictions (may be empty).
    pub pred: Vec<PredPerson>,
}
