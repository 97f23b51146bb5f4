//! The runner's host input: one [`EvalFrame`] per image, with its ground-truth people and its
//! predictions, in metres (3D) and full-image pixels (2D). The model side
//! ([`crate::Evaluator::add_batch`]) builds these from batches; tests and external
//! predictions can build them directly.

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

/// One ground-truth person.
#[derive(Debug, Clone, PartialEq)]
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
}

/// One predicted person.
#[derive(Debug, Clone, PartialEq)]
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
