//! The protocol runner: frames of predictions and ground truth → [`Report`].
//!
//! Per frame: non-finite predictions are reported and left out of the association (they stay
//! in F1's predicted joints and RP's count); the rest are associated with the ground-truth
//! people ([`Association`]); every ground-truth person gets one value per
//! per-person metric (its matched prediction's error, or the miss penalty), and every frame one
//! value per per-frame metric (F1, PCOD, the GigaCrowd scores). Per-person values are then
//! aggregated per column ([`Aggregation`]): for the official mean of batch means, the
//! column's samples are taken in test order and cut into batches of `batch_size`, so the
//! numbers do not depend on how the model was batched, and a sequence column is what its own
//! test pkl would have given. Per-frame values are averaged over the frames that define them
//! ([`crate::report::choices`] names every choice in the report).

use std::collections::BTreeSet;

use grouprec_data::annotation::JointLayout;
use grouprec_data::jta::{JTA_HEIGHT, JTA_WIDTH, on_screen};
use grouprec_smpl::joints::{HALPE_TO_JTA_14, HALPE_TO_LSP, JTA_22_TO_JTA_14, halpe};

use crate::frame::{EvalFrame, GtPerson, PredPerson};
use crate::metrics::{
    self, COCO_SIGMAS, Greedy2dInput, JointDetectionInput, JointErrorInput, OksInput, OksVariant,
    PanopticInput, PckInput, PcodInput, PerPerson, PpdsInput, PveAlignment, PveInput, Root,
    TypedJoint,
};
use crate::protocol::{
    Aggregation, Association, F1GroundTruth, FewMatches, GtFrame, MetricKind, PRED_TORSO,
    PcodDepth, ProtocolConfig, jta14_map, lsp_map, torso_map,
};
use crate::report::{Column, Counts, MetricValue, NonFiniteEntry, Report, RunInfo};
use crate::{AnnotatedPoses, EvalError, Poses};

mod associate;
mod crowd;
mod values;

use associate::*;
use crowd::*;
use values::*;

/// Per-person metric values of one ground-truth person.
#[derive(Debug, Clone, Default)]
pub(super) struct PersonValues {
    pub(super) sample: usize,
    /// `(metric, value)`; NaN = left out (non-finite prediction).
    pub(super) mm: Vec<(MetricKind, f64)>,
    /// 3DPCK `(correct, counted)`; `None` = left out.
    pub(super) pck: Option<(usize, usize)>,
}

/// Per-frame values of one frame (`None` = undefined for this frame).
#[derive(Debug, Clone, Default)]
pub(super) struct FrameValues {
    pub(super) f1: Option<[f64; 3]>,
    pub(super) pcod: Option<f64>,
    pub(super) pa_ppds: Option<f64>,
    pub(super) ppds: Option<f64>,
    pub(super) oks: Option<f64>,
    pub(super) pcod_gigacrowd: Option<f64>,
    pub(super) rp: Option<f64>,
    pub(super) ss: Option<f64>,
    pub(super) score: Option<f64>,
}

#[derive(Debug, Default)]
pub(super) struct FrameResult {
    pub(super) people: Vec<PersonValues>,
    pub(super) values: FrameValues,
}

/// `(prediction, gt)` pairs, misses and false positives of one frame.
#[derive(Debug, Default)]
pub(super) struct Pairing {
    pub(super) pairs: Vec<(usize, usize)>,
    pub(super) misses: Vec<usize>,
    pub(super) false_positives: usize,
    pub(super) shared: usize,
    /// GT people whose (GT-box) prediction was non-finite: left out, not missed.
    pub(super) excluded: Vec<usize>,
    /// Predictions left out of the GigaCrowd metrics (made from the box of a person without
    /// keypoints).
    pub(super) unscored: usize,
}

pub(super) fn input_error(frame: &EvalFrame, reason: impl Into<String>) -> EvalError {
    EvalError::Input { frame: frame.key.to_string(), reason: reason.into() }
}

pub(super) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(super) fn mean_of(points: &[[f64; 3]], idx: &[usize]) -> [f64; 3] {
    let n = idx.len().max(1) as f64;
    idx.iter().fold([0.0; 3], |acc, &k| std::array::from_fn(|c| acc[c] + points[k][c] / n))
}

/// Absolute GT joints (x, y, z) of a person.
pub(super) fn gt_absolute(p: &GtPerson, frame: GtFrame) -> Vec<[f64; 3]> {
    let t = match frame {
        GtFrame::Body => p.cam_t,
        GtFrame::Camera => [0.0; 3],
    };
    p.joints.iter().map(|j| add([j[0], j[1], j[2]], t)).collect()
}

pub(super) fn pred_absolute(p: &PredPerson) -> Vec<[f64; 3]> {
    p.joints.iter().map(|j| add(*j, p.cam_t)).collect()
}

pub(super) fn annotated(p: &GtPerson) -> AnnotatedPoses {
    let xyz = p.joints.iter().map(|j| [j[0], j[1], j[2]]).collect();
    let conf = p.joints.iter().map(|j| j[3]).collect();
    AnnotatedPoses::new(Poses::new(p.joints.len(), xyz), conf)
}

pub(super) fn evaluate_frame(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
    counts: &mut Counts,
    non_finite: &mut Vec<NonFiniteEntry>,
) -> Result<FrameResult, EvalError> {
    check_frame(frame, protocol)?;
    let finite: Vec<bool> = frame.pred.iter().map(PredPerson::is_finite).collect();
    for (k, p) in frame.pred.iter().enumerate().filter(|(k, _)| !finite[*k]) {
        non_finite.push(NonFiniteEntry {
            frame: frame.key.clone(),
            prediction: k,
            gt_index: p.gt_index,
            sample: p.gt_index.and_then(|g| frame.gt.get(g)).map(|g| g.sample),
        });
    }
    let crowd = wants_crowd(protocol);
    let unscored: Vec<bool> = frame
        .pred
        .iter()
        .map(|p| crowd && p.gt_index.is_some_and(|g| !scored_by_crowd_metrics(&frame.gt[g])))
        .collect();
    let mut pairing = associate(frame, protocol, &finite, &unscored)?;
    pairing.unscored = unscored.iter().filter(|u| **u).count();
    counts.frames += 1;
    counts.frames_without_people += usize::from(frame.gt.is_empty());
    counts.gt_people += frame.gt.len();
    counts.predictions += frame.pred.len();
    counts.non_finite_predictions += finite.iter().filter(|f| !**f).count();
    counts.matched += pairing.pairs.len();
    counts.unmatched_gt += pairing.misses.len();
    counts.false_positives += pairing.false_positives;
    counts.shared_predictions += pairing.shared;
    if crowd {
        counts.gt_without_keypoints +=
            frame.gt.iter().filter(|p| !scored_by_crowd_metrics(p)).count();
        counts.unscored_predictions += pairing.unscored;
    }
    counts.ground_truth_only += frame.gt.iter().filter(|p| p.ground_truth_only).count();
    let mut people = Vec::with_capacity(frame.gt.len());
    for g in 0..frame.gt.len() {
        if pairing.excluded.contains(&g) {
            // Left out (non-finite prediction): NaN marks it for the aggregates' counts.
            let mm = protocol
                .metrics
                .iter()
                .filter(|m| m.is_per_person() && **m != MetricKind::Pck)
                .map(|&m| (m, f64::NAN))
                .collect();
            people.push(PersonValues { sample: frame.gt[g].sample, mm, pck: None });
            continue;
        }
        let pred = pairing.pairs.iter().find(|(_, gg)| *gg == g).map(|&(p, _)| &frame.pred[p]);
        people.push(person_values(frame, protocol, g, pred, counts)?);
    }
    let values = frame_values(frame, protocol, &pairing, counts)?;
    Ok(FrameResult { people, values })
}

/// Batches of a column: its people grouped by sample, samples in test order, cut into
/// `batch_size` samples (or one batch for the per-person mean, which ignores batching).
pub(super) fn batches_of<'a>(
    people: &[&'a PersonValues],
    protocol: &ProtocolConfig,
) -> Vec<Vec<&'a PersonValues>> {
    let mut sorted: Vec<&PersonValues> = people.to_vec();
    sorted.sort_by_key(|p| p.sample); // stable: keeps frame order within a sample
    let samples: Vec<usize> =
        sorted.iter().map(|p| p.sample).collect::<BTreeSet<_>>().into_iter().collect();
    let size = match protocol.aggregation {
        Aggregation::MeanOfBatchMeans => protocol.batch_size,
        Aggregation::PerPersonMean => samples.len().max(1),
    };
    samples
        .chunks(size.max(1))
        .map(|chunk| {
            let (lo, hi) = (chunk[0], chunk[chunk.len() - 1]);
            sorted.iter().filter(|p| p.sample >= lo && p.sample <= hi).copied().collect()
        })
        .collect()
}

pub(super) fn metric_label(m: MetricKind) -> (&'static str, &'static str, &'static str, bool) {
    // (key, label, unit, lower is better)
    match m {
        MetricKind::MpjpeH36m => ("mpjpe_h36m", "MPJPE", "mm", true),
        MetricKind::MpjpeLsp => ("mpjpe_lsp", "MPJPE", "mm", true),
        MetricKind::PaMpjpeLsp => ("pa_mpjpe_lsp", "PA-MPJPE", "mm", true),
        MetricKind::Pve => ("pve", "PVE", "mm", true),
        MetricKind::Pck => ("pck", "3DPCK", "%", false),
        MetricKind::F1 => ("f1", "F1", "%", false),
        MetricKind::Pcod => ("pcod", "PCOD", "%", false),
        MetricKind::PaPpds => ("pa_ppds", "PA-PPDS", "%", false),
        MetricKind::Ppds => ("ppds", "PPDS", "%", false),
        MetricKind::Oks => ("oks", "OKS", "%", false),
        MetricKind::PcodGigacrowd => ("pcod_gigacrowd", "PCOD", "%", false),
        MetricKind::Rp => ("rp", "RP", "", true),
        MetricKind::Ss => ("ss", "SS", "%", false),
        MetricKind::Score => ("score", "Score", "%", false),
    }
}

pub(super) fn frame_mean(values: impl Iterator<Item = Option<f64>>) -> (Option<f64>, usize) {
    let (sum, n) = values.flatten().fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    ((n > 0).then(|| sum / n as f64), n)
}

pub(super) fn column(label: &str, results: &[&FrameResult], protocol: &ProtocolConfig) -> Column {
    let people: Vec<&PersonValues> = results.iter().flat_map(|r| r.people.iter()).collect();
    let batches = batches_of(&people, protocol);
    let mut values = Vec::new();
    for &m in &protocol.metrics {
        let (key, name, unit, lower) = metric_label(m);
        let value = |key: String, label: String, value: Option<f64>, count: usize| MetricValue {
            key,
            label,
            unit: unit.to_owned(),
            value,
            count,
            lower_is_better: lower,
        };
        match m {
            MetricKind::Pck => {
                let per_batch: Vec<(usize, usize)> = batches
                    .iter()
                    .map(|b| {
                        b.iter().filter_map(|p| p.pck).fold((0, 0), |(c, n), (a, b)| (c + a, n + b))
                    })
                    .collect();
                let (v, n) = frame_mean(
                    per_batch.iter().map(|&(c, n)| (n > 0).then(|| 100.0 * c as f64 / n as f64)),
                );
                let joints: usize = per_batch.iter().map(|b| b.1).sum();
                let _ = n;
                values.push(value(key.into(), name.into(), v, joints));
            }
            m if m.is_per_person() => {
                let per_batch: Vec<PerPerson> = batches
                    .iter()
                    .map(|b| {
                        let vals: Vec<f64> = b
                            .iter()
                            .filter_map(|p| p.mm.iter().find(|(k, _)| *k == m).map(|(_, v)| *v))
                            .collect();
                        let non_finite = vals
                            .iter()
                            .enumerate()
                            .filter(|(_, v)| !v.is_finite())
                            .map(|(i, _)| i)
                            .collect();
                        PerPerson { values: vals, non_finite }
                    })
                    .collect();
                let agg = match protocol.aggregation {
                    Aggregation::MeanOfBatchMeans => metrics::mean_of_batch_means(&per_batch),
                    Aggregation::PerPersonMean => metrics::per_person_mean(&per_batch),
                };
                values.push(value(key.into(), name.into(), agg.value, agg.persons));
            }
            MetricKind::F1 => {
                for (t, th) in protocol.f1_thresholds_m.iter().enumerate() {
                    let (v, n) = frame_mean(results.iter().map(|r| r.values.f1.map(|f| f[t])));
                    values.push(value(format!("f1@{th}"), format!("F1@{th}"), v, n));
                }
            }
            _ => {
                let pick = |r: &FrameResult| match m {
                    MetricKind::Pcod => r.values.pcod,
                    MetricKind::PaPpds => r.values.pa_ppds,
                    MetricKind::Ppds => r.values.ppds,
                    MetricKind::Oks => r.values.oks,
                    MetricKind::PcodGigacrowd => r.values.pcod_gigacrowd,
                    MetricKind::Rp => r.values.rp,
                    MetricKind::Ss => r.values.ss,
                    MetricKind::Score => r.values.score,
                    _ => None,
                };
                let (v, n) = frame_mean(results.iter().map(|r| pick(r)));
                values.push(value(key.into(), name.into(), v, n));
            }
        }
    }
    Column { label: label.to_owned(), frames: results.len(), people: people.len(), values }
}

/// Evaluates `frames` under `protocol`: association, per-person and per-frame metrics, the
/// per-sequence columns and the overall one (last), counts, every non-finite prediction.
///
/// Frames with the same key are evaluated as given (merge chunks of one image first, as
/// [`crate::Evaluator`] does). Errors name the frame when its inputs do not fit the protocol.
pub fn evaluate(
    frames: &[EvalFrame],
    protocol: &ProtocolConfig,
    run: RunInfo,
) -> Result<Report, EvalError> {
    protocol.validate()?;
    let mut counts = Counts::default();
    let mut non_finite = Vec::new();
    let mut results = Vec::with_capacity(frames.len());
    for f in frames {
        results.push(evaluate_frame(f, protocol, &mut counts, &mut non_finite)?);
    }
    counts.samples = results
        .iter()
        .flat_map(|r| r.people.iter().map(|p| p.sample))
        .collect::<BTreeSet<_>>()
        .len();
    let mut columns = Vec::new();
    for group in &protocol.sequences {
        let needle = group.contains.to_ascii_lowercase();
        let members: Vec<&FrameResult> = frames
            .iter()
            .zip(&results)
            .filter(|(f, _)| f.key.sequence.to_ascii_lowercase().contains(&needle))
            .map(|(_, r)| r)
            .collect();
        columns.push(column(&group.label, &members, protocol));
    }
    let all: Vec<&FrameResult> = results.iter().collect();
    let overall = if protocol.sequences.is_empty() { "all" } else { "Mean" };
    columns.push(column(overall, &all, protocol));
    let mut notes = protocol.notes.clone();
    if counts.non_finite_predictions > 0 {
        notes.push(format!(
            "{} non-finite predictions (listed above) were left out of the association and \
             the per-person values; their joints count as false positives in F1 and they \
             count in RP's P",
            counts.non_finite_predictions
        ));
    }
    if counts.without_gt_mesh > 0 {
        notes.push(format!(
            "{} people without SMPL ground truth are not in PVE",
            counts.without_gt_mesh
        ));
    }
    if counts.unmatched_gt > 0 {
        notes.push(format!(
            "{} ground-truth people had no prediction: {} mm each in the errors, their visible \
             joints wrong in 3DPCK",
            counts.unmatched_gt, protocol.miss_penalty_mm
        ));
    }
    if counts.gt_without_keypoints > 0 {
        notes.push(format!(
            "{} ground-truth people without keypoints are left out of every GigaCrowd metric \
             (its M and G; RP's G), and the {} predictions made from their boxes out of the \
             OKS association and RP's P",
            counts.gt_without_keypoints, counts.unscored_predictions
        ));
    }
    if counts.gt_without_torso > 0 {
        notes.push(format!(
            "{} ground-truth people without a torso centre are left out of PPDS, PA-PPDS and \
             SS (their M and G)",
            counts.gt_without_torso
        ));
    }
    if counts.gt_depth_from_ground_plane > 0 {
        notes.push(format!(
            "{} ground-truth people without hvip3d take their PCOD depth from the torso centre \
             projected onto the ground plane",
            counts.gt_depth_from_ground_plane
        ));
    }
    if counts.gt_without_depth > 0 {
        notes.push(format!(
            "{} ground-truth people have no PCOD depth (no hvip3d, and no torso centre and \
             ground plane to project it from) and are left out of PCOD (its M and G); attach \
             the frames' annotations (Evaluator::add_annotations), or set pcod_depth = \
             \"torso\"",
            counts.gt_without_depth
        ));
    }
    if counts.ground_truth_only > 0 {
        notes.push(format!(
            "{} ground-truth people had no sample (nothing of their box in the image) and so \
             no prediction of their own",
            counts.ground_truth_only
        ));
    }
    let choices = crate::report::choices(protocol, &counts);
    Ok(Report { protocol: protocol.clone(), run, counts, columns, non_finite, choices, notes })
}
