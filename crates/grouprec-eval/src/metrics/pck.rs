//! PCK / 3DPCK: the share of joints closer than a threshold (150 mm), in percent.

use grouprec_smpl::joints::HALPE_TO_LSP;

use super::{PerPerson, Root};
use crate::{AnnotatedPoses, Poses};

/// The official threshold, 0.15 m (150 mm).
pub const PCK_THRESHOLD_M: f64 = 0.15;

/// Predictions and ground truth for PCK.
#[derive(Debug, Clone, Copy)]
pub struct PckInput<'a> {
    /// Predicted joints, metres.
    pub pred: &'a Poses,
    /// Ground-truth joints with confidence, in the same order as `pred`.
    pub gt: &'a AnnotatedPoses,
    /// The evaluated subset of both (e.g. Halpe-26 → LSP-14).
    pub joints: &'a [usize],
    /// Alignment, in the subset's order.
    pub root: Root,
    /// A joint is correct when its error is strictly below this, metres.
    pub threshold_m: f64,
}

impl<'a> PckInput<'a> {
    /// The official JTA set-up (the official `loss_func.py` / `eval_utils.py`): Halpe-26 inputs, LSP-14 joints aligned at
    /// the hip midpoint, 150 mm.
    pub fn official(pred_halpe: &'a Poses, gt_halpe: &'a AnnotatedPoses) -> Self {
        Self {
            pred: pred_halpe,
            gt: gt_halpe,
            joints: &HALPE_TO_LSP,
            root: Root::LSP_PELVIS,
            threshold_m: PCK_THRESHOLD_M,
        }
    }

    /// Per person: the aligned subset's squared errors and confidences.
    fn squared_errors(&self) -> (Vec<Vec<(f64, f64)>>, Vec<bool>) {
        assert_eq!(self.pred.len(), self.gt.len(), "pck: predictions and people differ");
        let (pred, gt) = (self.pred.select(self.joints), self.gt.select(self.joints));
        let finite: Vec<bool> =
            (0..pred.len()).map(|i| pred.is_finite(i) && gt.is_finite(i)).collect();
        let errors = (0..pred.len())
            .map(|i| {
                let (p, g) = (pred.person(i), gt.poses.person(i));
                let (rp, rg) = (self.root.point(p), self.root.point(g));
                p.iter()
                    .zip(g)
                    .zip(gt.person_conf(i))
                    .map(|((a, b), &c)| {
                        let sq = (0..3).map(|k| ((a[k] - rp[k]) - (b[k] - rg[k])).powi(2)).sum();
                        (sq, c)
                    })
                    .collect()
            })
            .collect();
        (errors, finite)
    }
}

/// The pooled PCK of one batch.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PooledPck {
    /// `100 · correct / counted`; `None` when no joint was counted (the official code gives NaN).
    pub percent: Option<f64>,
    /// Joints with error below the threshold.
    pub correct: usize,
    /// Joints with confidence exactly 1 among the finite people.
    pub counted: usize,
    /// People left out because their inputs were not finite.
    pub non_finite: Vec<usize>,
}

impl PooledPck {
    /// Adds `joints` visible ground-truth joints of unmatched (missed) people as wrong — the
    /// MuPoTS-style "all" 3DPCK recommended for detection-based protocols
    /// (`self` alone is the "matched-only" variant).
    pub fn with_missed_joints(mut self, joints: usize) -> Self {
        self.counted += joints;
        self.percent =
            (self.counted > 0).then(|| 100.0 * self.correct as f64 / self.counted as f64);
        self
    }
}

/// The official `PCK` (`PCK.forward`): every joint with confidence **exactly 1** of every
/// (finite) person is pooled; its plain Euclidean root-relative error is compared with the
/// threshold; the result is the pooled share in percent. Pool several batches by summing
/// `correct` and `counted`, or average the per-batch `percent` for the official test value.
///
/// # Panics
/// If the inputs differ in people, or a subset index is out of range.
pub fn pck_pooled(input: &PckInput<'_>) -> PooledPck {
    let (errors, finite) = input.squared_errors();
    let mut out = PooledPck::default();
    for (i, person) in errors.iter().enumerate() {
        if !finite[i] {
            out.non_finite.push(i);
            continue;
        }
        for (sq, _) in person.iter().filter(|(_, c)| *c == 1.0) {
            out.counted += 1;
            out.correct += usize::from(sq.sqrt() < input.threshold_m);
        }
    }
    out.percent = (out.counted > 0).then(|| 100.0 * out.correct as f64 / out.counted as f64);
    out
}

/// The official `PCK_instance` (`PCK.forward_instance`): per person, the share in percent of
/// joints with `sqrt(‖p − g‖² · c) < threshold` over **all** joints of the subset — so a joint
/// with confidence 0 has error 0 and counts as **correct** (an official quirk, kept).
///
/// # Panics
/// As [`pck_pooled`].
pub fn pck_instance(input: &PckInput<'_>) -> PerPerson {
    let (errors, finite) = input.squared_errors();
    PerPerson::collect(
        errors.len(),
        |i| finite[i],
        |i| {
            let person = &errors[i];
            if person.is_empty() {
                return f64::NAN;
            }
            let correct =
                person.iter().filter(|(sq, c)| (sq * c).sqrt() < input.threshold_m).count();
            100.0 * correct as f64 / person.len() as f64
        },
    )
}
