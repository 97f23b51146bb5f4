//! Person association used by the person-level metrics of detection-based protocols: BEV's
//! greedy 2D matcher, CRMH's per-GT arg-min, and GigaCrowd's OKS-greedy association (datasets
//! doc §1.1 (A), (B) and §1.3).

use super::Root;
use crate::{AnnotatedPoses, Poses};

/// The result of a one-to-one association.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Matching {
    /// `(prediction, ground truth)` pairs, in acceptance order.
    pub matches: Vec<(usize, usize)>,
    /// Predictions left unmatched, ascending.
    pub false_positives: Vec<usize>,
    /// Ground truths left unmatched, ascending.
    pub misses: Vec<usize>,
}

impl Matching {
    fn finish(matches: Vec<(usize, usize)>, num_pred: usize, num_gt: usize) -> Self {
        let false_positives =
            (0..num_pred).filter(|p| !matches.iter().any(|m| m.0 == *p)).collect();
        let misses = (0..num_gt).filter(|g| !matches.iter().any(|m| m.1 == *g)).collect();
        Self { matches, false_positives, misses }
    }
}

/// 2D keypoints of the people of one image, pixels, with the ground-truth validity mask.
#[derive(Debug, Clone, Copy)]
pub struct Greedy2dInput<'a> {
    /// Predicted keypoints, one `Vec` per person (all the same length as the GT's).
    pub pred: &'a [Vec<[f64; 2]>],
    /// Ground-truth keypoints, one `Vec` per person.
    pub gt: &'a [Vec<[f64; 2]>],
    /// Per ground-truth person, which of its keypoints are valid.
    pub gt_valid: &'a [Vec<bool>],
    /// Minimum IoU of the two keypoint-extent boxes (BEV: 0.05).
    pub iou_threshold: f64,
}

/// IoU of the keypoint-extent boxes with the "+1 pixel" area convention of the reference.
fn keypoint_box_iou(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let extent = |p: &[[f64; 2]]| {
        p.iter()
            .fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |e, q| {
                [e[0].min(q[0]), e[1].min(q[1]), e[2].max(q[0]), e[3].max(q[1])]
            })
    };
    let (a, b) = (extent(a), extent(b));
    let iw = (a[2].min(b[2]) - a[0].max(b[0]) + 1.0).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1]) + 1.0).max(0.0);
    let inter = iw * ih;
    let area = |e: [f64; 4]| (e[2] - e[0] + 1.0) * (e[3] - e[1] + 1.0);
    inter / (area(a) + area(b) - inter)
}

/// The 2-norm of an `n × 2` matrix, i.e. its largest singular value — what the reference's
/// `np.linalg.norm(A, 2)` computes for a 2-D array (not the Frobenius norm).
fn spectral_norm(rows: impl Iterator<Item = [f64; 2]>) -> f64 {
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for [x, y] in rows {
        a += x * x;
        b += x * y;
        c += y * y;
    }
    // Largest eigenvalue of the Gram matrix [[a, b], [b, c]].
    let half_trace = (a + c) / 2.0;
    let disc = (((a - c) / 2.0).powi(2) + b * b).sqrt();
    (half_trace + disc).max(0.0).sqrt()
}

/// BEV's greedy 2D matcher (`match_2d_greedy`, ported from CRMH):
/// every `(prediction, GT)` pair is scored by the 2-norm of the 2D keypoint difference over the
/// GT's valid joints; the global minimum is taken repeatedly (first pair in prediction-major
/// order on ties) and accepted when neither side is assigned and the keypoint-box IoU is at
/// least the threshold; a pair below the threshold counts one false-positive attempt. The loop
/// ends when every GT is assigned or assignments plus attempts reach the prediction count (or,
/// where the reference would spin forever, when every pair has been tried).
///
/// # Panics
/// If the GT validity masks are not one per GT person.
pub fn match_greedy_2d(input: &Greedy2dInput<'_>) -> Matching {
    let Greedy2dInput { pred, gt, gt_valid, iou_threshold } = *input;
    assert_eq!(gt.len(), gt_valid.len(), "greedy 2D: one validity mask per GT person");
    let mut cost: Vec<(usize, usize, f64)> = Vec::with_capacity(pred.len() * gt.len());
    for (p, pk) in pred.iter().enumerate() {
        for (g, gk) in gt.iter().enumerate() {
            let diff = pk
                .iter()
                .zip(gk)
                .zip(&gt_valid[g])
                .filter(|(_, v)| **v)
                .map(|((a, b), _)| [a[0] - b[0], a[1] - b[1]]);
            cost.push((p, g, spectral_norm(diff)));
        }
    }
    let (mut pred_used, mut gt_used) = (vec![false; pred.len()], vec![false; gt.len()]);
    let (mut matches, mut attempts) = (Vec::new(), 0usize);
    while gt_used.iter().any(|u| !u) && matches.len() + attempts < pred.len() {
        // Global minimum of the untried pairs (NaN costs sort last).
        let Some(k) = (0..cost.len())
            .filter(|&k| cost[k].2 != f64::INFINITY)
            .min_by(|&x, &y| cost[x].2.total_cmp(&cost[y].2).then(x.cmp(&y)))
        else {
            break;
        };
        let (p, g, _) = cost[k];
        cost[k].2 = f64::INFINITY;
        let iou = keypoint_box_iou(&pred[p], &gt[g]);
        if iou < iou_threshold {
            attempts += 1;
        } else if !pred_used[p] && !gt_used[g] {
            pred_used[p] = true;
            gt_used[g] = true;
            matches.push((p, g));
        }
    }
    Matching::finish(matches, pred.len(), gt.len())
}

/// CRMH's association (`PanopticEvalHandler`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ArgminMatching {
    /// For each GT person, the prediction it is evaluated against (`None` without predictions).
    pub assignment: Vec<Option<usize>>,
    /// GTs whose prediction was already taken by an earlier GT (kept, not penalised).
    pub mismatches: usize,
}

/// For each GT person, the prediction whose root-relative 3D pose (flattened) is nearest, over
/// the joints visible (confidence > 0) in **all** GT people of the image. One prediction can
/// serve several GTs; each reuse adds one to [`ArgminMatching::mismatches`].
///
/// # Panics
/// If the two sides differ in joint count.
pub fn match_argmin_3d(pred: &Poses, gt: &AnnotatedPoses, root: Root) -> ArgminMatching {
    assert_eq!(pred.num_points(), gt.poses.num_points(), "argmin 3D: joint counts differ");
    let j = gt.poses.num_points();
    let visible: Vec<bool> =
        (0..j).map(|k| (0..gt.len()).all(|i| gt.person_conf(i)[k] > 0.0)).collect();
    let rel = |p: &[[f64; 3]]| -> Vec<[f64; 3]> {
        let r = root.point(p);
        p.iter().map(|q| [q[0] - r[0], q[1] - r[1], q[2] - r[2]]).collect()
    };
    let mut out = ArgminMatching::default();
    let mut used = vec![false; pred.len()];
    for g in gt.poses.people() {
        let best = pred
            .people()
            .map(|p| {
                rel(p)
                    .iter()
                    .zip(rel(g))
                    .zip(&visible)
                    .filter(|(_, v)| **v)
                    .map(|((a, b), _)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>())
                    .sum::<f64>()
            })
            .enumerate()
            .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
            .map(|(k, _)| k);
        if let Some(k) = best {
            out.mismatches += usize::from(used[k]);
            used[k] = true;
        }
        out.assignment.push(best);
    }
    out
}

/// GigaCrowd's OKS-greedy association (third-party reproduction;
/// unofficial): `oks[g][p]` is the OKS of prediction `p` against GT `g`; each GT takes its best
/// prediction (distance `1 − OKS`), GTs are processed by ascending best distance, and a GT is
/// accepted when its prediction is still free and the distance is below `1 − 1e-6`; a
/// collision drops the GT (no second-best retry). Non-finite OKS values never match.
pub fn match_oks_greedy(oks: &[Vec<f64>], num_pred: usize) -> Matching {
    let mut best: Vec<(usize, usize, f64)> = oks
        .iter()
        .enumerate()
        .filter_map(|(g, row)| {
            row.iter()
                .enumerate()
                .filter(|(_, o)| o.is_finite())
                .map(|(p, o)| (p, 1.0 - o))
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
                .map(|(p, d)| (g, p, d))
        })
        .collect();
    best.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)));
    let mut used = vec![false; num_pred];
    let mut matches = Vec::new();
    for (g, p, d) in best {
        if p < num_pred && !used[p] && d < 1.0 - 1e-6 {
            used[p] = true;
            matches.push((p, g));
        }
    }
    Matching::finish(matches, num_pred, oks.len())
}
