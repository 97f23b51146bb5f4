//! Object keypoint similarity (COCO `computeOks`, CrowdPose, and the GigaCrowd variant).

/// COCO-17 per-keypoint sigmas (nose, L/R eye, L/R ear, L/R shoulder, L/R elbow, L/R wrist,
/// L/R hip, L/R knee, L/R ankle), as in `pycocotools.cocoeval`.
pub const COCO_SIGMAS: [f64; 17] = [
    0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072, 0.062, 0.062, 0.107, 0.107,
    0.087, 0.087, 0.089, 0.089,
];

/// CrowdPose-14 sigmas (L/R shoulder, L/R elbow, L/R wrist, L/R hip, L/R knee, L/R ankle, head,
/// neck), as in `crowdposetools.cocoeval`.
pub const CROWDPOSE_SIGMAS: [f64; 14] = [
    0.079, 0.079, 0.072, 0.072, 0.062, 0.062, 0.107, 0.107, 0.087, 0.087, 0.089, 0.089, 0.079,
    0.079,
];

/// Halpe-26 → COCO-17: the first 17 Halpe joints are the COCO keypoints in COCO order.
pub const HALPE_TO_COCO_17: [usize; 17] =
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16];

/// Which OKS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OksVariant {
    /// `pycocotools` `computeOks`: mean of `exp(−e_k)` over the ground-truth joints with
    /// visibility > 0, `e_k = d_k² / (2σ_k)² / (area + ε) / 2`; without a labelled joint the
    /// distance is to the ground-truth box enlarged to 3× (`x − w … x + 2w`) over all joints.
    CocoEval,
    /// The public GigaCrowd reproduction's reported OKS (unofficial): **all** joints count (no visibility mask) and the area is floored at ε before the `+ ε`.
    AllJoints,
    /// The GigaCrowd reproduction's association OKS: as [`Self::AllJoints`] but the area is
    /// only floored at ε (no `+ ε`); the reproduction adds ε in the reported value alone.
    AllJointsMatch,
}

/// One prediction against one ground truth, in pixels.
#[derive(Debug, Clone, Copy)]
pub struct OksInput<'a> {
    /// Predicted keypoints.
    pub pred: &'a [[f64; 2]],
    /// Ground-truth keypoints.
    pub gt: &'a [[f64; 2]],
    /// Ground-truth visibility; > 0 is labelled ([`OksVariant::CocoEval`] only).
    pub visibility: &'a [f64],
    /// Ground-truth object area, px².
    pub area: f64,
    /// Ground-truth box `(x, y, w, h)`, needed by [`OksVariant::CocoEval`] when no joint is
    /// labelled.
    pub gt_box: Option<[f64; 4]>,
    /// Per-keypoint sigmas ([`COCO_SIGMAS`], [`CROWDPOSE_SIGMAS`]).
    pub sigmas: &'a [f64],
}

/// OKS in [0, 1]. `None` when it is undefined: no keypoint at all, or a [`OksVariant::CocoEval`]
/// ground truth without a labelled joint and without a box. A non-finite prediction gives NaN
/// — reject or report it before averaging.
///
/// # Panics
/// If the keypoint, visibility and sigma counts differ.
pub fn oks(input: &OksInput<'_>, variant: OksVariant) -> Option<f64> {
    let OksInput { pred, gt, visibility, area, gt_box, sigmas } = *input;
    let k = sigmas.len();
    assert!(
        pred.len() == k && gt.len() == k && visibility.len() == k,
        "oks: keypoint, visibility and sigma counts differ"
    );
    if k == 0 {
        return None;
    }
    let eps = f64::EPSILON; // numpy's np.spacing(1)
    let e = |d2: f64, s: f64, denom: f64| d2 / (2.0 * s).powi(2) / denom / 2.0;
    match variant {
        OksVariant::AllJoints | OksVariant::AllJointsMatch => {
            let floor = area.max(eps);
            let denom = if variant == OksVariant::AllJoints { floor + eps } else { floor };
            let sum: f64 = (0..k)
                .map(|i| {
                    let d2 = (pred[i][0] - gt[i][0]).powi(2) + (pred[i][1] - gt[i][1]).powi(2);
                    (-e(d2, sigmas[i], denom)).exp()
                })
                .sum();
            Some(sum / k as f64)
        }
        OksVariant::CocoEval => {
            let denom = area + eps;
            let labelled: Vec<usize> = (0..k).filter(|&i| visibility[i] > 0.0).collect();
            if labelled.is_empty() {
                let [x, y, w, h] = gt_box?;
                let (x0, x1, y0, y1) = (x - w, x + 2.0 * w, y - h, y + 2.0 * h);
                let sum: f64 = pred
                    .iter()
                    .zip(sigmas)
                    .map(|(p, &s)| {
                        let dx = (x0 - p[0]).max(0.0) + (p[0] - x1).max(0.0);
                        let dy = (y0 - p[1]).max(0.0) + (p[1] - y1).max(0.0);
                        (-e(dx * dx + dy * dy, s, denom)).exp()
                    })
                    .sum();
                return Some(sum / k as f64);
            }
            let sum: f64 = labelled
                .iter()
                .map(|&i| {
                    let d2 = (pred[i][0] - gt[i][0]).powi(2) + (pred[i][1] - gt[i][1]).powi(2);
                    (-e(d2, sigmas[i], denom)).exp()
                })
                .sum();
            Some(sum / labelled.len() as f64)
        }
    }
}
