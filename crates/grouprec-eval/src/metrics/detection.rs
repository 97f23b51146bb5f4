//! JTA's joint-detection F1 (LoCO `joint_det_metrics`, reused by GroupRec's `f1_score`;
//! the detection-based protocols' definition and the official evaluation code).

/// The JTA thresholds, metres.
pub const JTA_THRESHOLDS_M: [f64; 3] = [0.4, 0.8, 1.2];

/// One joint of a frame: its type (index in the 14 JTA evaluation joints) and camera-frame
/// position in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TypedJoint {
    /// Joint type; only joints of the same type can match.
    pub joint_type: usize,
    /// Position, metres.
    pub xyz: [f64; 3],
}

impl TypedJoint {
    /// The joints of one skeleton, typed by their index; `keep[k] = false` drops joint `k`
    /// (e.g. an off-screen ground-truth joint).
    ///
    /// # Panics
    /// If `keep` is given with another length than `joints`.
    pub fn skeleton(joints: &[[f64; 3]], keep: Option<&[bool]>) -> Vec<Self> {
        if let Some(keep) = keep {
            assert_eq!(keep.len(), joints.len(), "typed joints: keep mask length");
        }
        joints
            .iter()
            .enumerate()
            .filter(|(k, _)| keep.is_none_or(|m| m[*k]))
            .map(|(k, &xyz)| Self { joint_type: k, xyz })
            .collect()
    }

    fn distance(&self, other: &Self) -> f64 {
        (0..3).map(|c| (self.xyz[c] - other.xyz[c]).powi(2)).sum::<f64>().sqrt()
    }
}

/// One frame's ground-truth and predicted joints at one threshold.
#[derive(Debug, Clone, Copy)]
pub struct JointDetectionInput<'a> {
    /// Ground-truth joints of every person of the frame.
    pub gt: &'a [TypedJoint],
    /// Predicted joints of every person of the frame.
    pub pred: &'a [TypedJoint],
    /// A pair can match when its distance is at most this, metres.
    pub threshold_m: f64,
}

/// Matching counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DetectionCounts {
    /// Ground-truth joints with a surviving match.
    pub true_positives: usize,
    /// Ground-truth joints without one.
    pub false_negatives: usize,
    /// Predicted joints without one.
    pub false_positives: usize,
}

/// Precision, recall and F1 as fractions in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DetectionScores {
    /// `TP / (TP + FP)`.
    pub precision: f64,
    /// `TP / (TP + FN)`.
    pub recall: f64,
    /// `2TP / (2TP + FN + FP)`.
    pub f1: f64,
}

/// The result for one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointDetection {
    /// Matching counts.
    pub counts: DetectionCounts,
    /// Scores, with LoCO's special cases for empty sets.
    pub scores: DetectionScores,
    /// Predicted joints with a non-finite coordinate: they never match (so they are false
    /// positives) and are counted here so they can be reported.
    pub non_finite_predictions: usize,
}

/// LoCO's joint matching for one frame:
/// 1. distance matrix with rows = ground truth, columns = predictions; an entry is valid when
///    the types agree and the 3D distance is at most the threshold;
/// 2. row pass: each row keeps only its minimum valid entry (the first one on ties);
/// 3. column pass on the result: each column keeps only its minimum (the first on ties);
/// 4. TP = rows with a surviving entry, FN = #GT − TP, FP = #pred − TP.
///
/// Not an optimal assignment: a ground truth whose nearest prediction is taken by a closer one
/// gets no second chance. Empty sets: both empty ⇒ precision = recall = F1 = 1; no prediction
/// or no ground truth ⇒ all 0.
pub fn joint_detection(input: &JointDetectionInput<'_>) -> JointDetection {
    let JointDetectionInput { gt, pred, threshold_m } = *input;
    let non_finite_predictions =
        pred.iter().filter(|p| !p.xyz.iter().all(|x| x.is_finite())).count();
    // Row pass: each ground truth keeps its nearest valid prediction.
    let row_best: Vec<Option<(usize, f64)>> = gt
        .iter()
        .map(|g| {
            let mut best: Option<(usize, f64)> = None;
            for (j, p) in pred.iter().enumerate() {
                if p.joint_type != g.joint_type {
                    continue;
                }
                let d = g.distance(p);
                // NaN fails both comparisons, so a non-finite prediction is never valid.
                if d <= threshold_m && best.is_none_or(|(_, b)| d < b) {
                    best = Some((j, d));
                }
            }
            best
        })
        .collect();
    // Column pass: each prediction keeps the nearest of the rows that kept it.
    let mut col_best: Vec<Option<(usize, f64)>> = vec![None; pred.len()];
    for (i, best) in row_best.iter().enumerate() {
        if let Some((j, d)) = *best
            && col_best[j].is_none_or(|(_, b)| d < b)
        {
            col_best[j] = Some((i, d));
        }
    }
    let tp = col_best.iter().flatten().count();
    let counts = DetectionCounts {
        true_positives: tp,
        false_negatives: gt.len() - tp,
        false_positives: pred.len() - tp,
    };
    let scores = match (gt.is_empty(), pred.is_empty()) {
        (true, true) => DetectionScores { precision: 1.0, recall: 1.0, f1: 1.0 },
        (true, false) | (false, true) => DetectionScores::default(),
        (false, false) => {
            let (tp, fn_, fp) =
                (tp as f64, counts.false_negatives as f64, counts.false_positives as f64);
            DetectionScores {
                precision: tp / (tp + fp),
                recall: tp / (tp + fn_),
                f1: 2.0 * tp / (2.0 * tp + fn_ + fp),
            }
        }
    };
    JointDetection { counts, scores, non_finite_predictions }
}

/// JTA's dataset values: per-frame scores at 0.4, 0.8 and 1.2 m, averaged over frames, in
/// percent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JtaF1 {
    /// The thresholds, metres ([`JTA_THRESHOLDS_M`]).
    pub thresholds_m: [f64; 3],
    /// Mean per-frame precision, percent, per threshold.
    pub precision: [f64; 3],
    /// Mean per-frame recall, percent, per threshold.
    pub recall: [f64; 3],
    /// Mean per-frame F1, percent, per threshold.
    pub f1: [f64; 3],
    /// Frames averaged.
    pub frames: usize,
    /// Non-finite predicted joints over all frames (they count as false positives).
    pub non_finite_predictions: usize,
}

/// [`joint_detection`] on every frame `(ground truth, predictions)` at the three JTA
/// thresholds, averaged over frames × 100 (LoCO `eval.py`); `None` without frames.
pub fn jta_f1(frames: &[(&[TypedJoint], &[TypedJoint])]) -> Option<JtaF1> {
    if frames.is_empty() {
        return None;
    }
    let mut out = JtaF1 {
        thresholds_m: JTA_THRESHOLDS_M,
        precision: [0.0; 3],
        recall: [0.0; 3],
        f1: [0.0; 3],
        frames: frames.len(),
        non_finite_predictions: 0,
    };
    let scale = 100.0 / frames.len() as f64;
    for &(gt, pred) in frames {
        for (t, &threshold_m) in JTA_THRESHOLDS_M.iter().enumerate() {
            let r = joint_detection(&JointDetectionInput { gt, pred, threshold_m });
            out.precision[t] += r.scores.precision * scale;
            out.recall[t] += r.scores.recall * scale;
            out.f1[t] += r.scores.f1 * scale;
            if t == 0 {
                out.non_finite_predictions += r.non_finite_predictions;
            }
        }
    }
    Some(out)
}
