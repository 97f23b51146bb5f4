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

/// Per-person metric values of one ground-truth person.
#[derive(Debug, Clone, Default)]
struct PersonValues {
    sample: usize,
    /// `(metric, value)`; NaN = left out (non-finite prediction).
    mm: Vec<(MetricKind, f64)>,
    /// 3DPCK `(correct, counted)`; `None` = left out.
    pck: Option<(usize, usize)>,
}

/// Per-frame values of one frame (`None` = undefined for this frame).
#[derive(Debug, Clone, Default)]
struct FrameValues {
    f1: Option<[f64; 3]>,
    pcod: Option<f64>,
    pa_ppds: Option<f64>,
    ppds: Option<f64>,
    oks: Option<f64>,
    pcod_gigacrowd: Option<f64>,
    rp: Option<f64>,
    ss: Option<f64>,
    score: Option<f64>,
}

#[derive(Debug, Default)]
struct FrameResult {
    people: Vec<PersonValues>,
    values: FrameValues,
}

/// `(prediction, gt)` pairs, misses and false positives of one frame.
#[derive(Debug, Default)]
struct Pairing {
    pairs: Vec<(usize, usize)>,
    misses: Vec<usize>,
    false_positives: usize,
    shared: usize,
    /// GT people whose (GT-box) prediction was non-finite: left out, not missed.
    excluded: Vec<usize>,
    /// Predictions left out of the GigaCrowd metrics (made from the box of a person without
    /// keypoints).
    unscored: usize,
}

fn input_error(frame: &EvalFrame, reason: impl Into<String>) -> EvalError {
    EvalError::Input { frame: frame.key.to_string(), reason: reason.into() }
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn mean_of(points: &[[f64; 3]], idx: &[usize]) -> [f64; 3] {
    let n = idx.len().max(1) as f64;
    idx.iter().fold([0.0; 3], |acc, &k| std::array::from_fn(|c| acc[c] + points[k][c] / n))
}

/// Absolute GT joints (x, y, z) of a person.
fn gt_absolute(p: &GtPerson, frame: GtFrame) -> Vec<[f64; 3]> {
    let t = match frame {
        GtFrame::Body => p.cam_t,
        GtFrame::Camera => [0.0; 3],
    };
    p.joints.iter().map(|j| add([j[0], j[1], j[2]], t)).collect()
}

/// The GigaCrowd metrics: their G is the people with keypoints ([`scored_by_crowd_metrics`]).
const CROWD: [MetricKind; 7] = [
    MetricKind::PaPpds,
    MetricKind::Ppds,
    MetricKind::Oks,
    MetricKind::PcodGigacrowd,
    MetricKind::Rp,
    MetricKind::Ss,
    MetricKind::Score,
];

fn wants_crowd(protocol: &ProtocolConfig) -> bool {
    CROWD.iter().any(|m| protocol.metrics.contains(m))
}

/// Whether a GT person is part of the GigaCrowd metrics: a person without keypoints can
/// never be OKS-associated, so keeping it in G would cap every metric at `(G − G₀)/G` for a
/// perfect prediction; it is left out of G of all of them (OKS, PPDS, PA-PPDS, SS, PCOD, RP)
/// alike, and a prediction made from its box leaves P with it.
fn scored_by_crowd_metrics(p: &GtPerson) -> bool {
    p.has_keypoints()
}

/// The GT torso centre: `torso_center`, else the mean of the layout's shoulders and hips when
/// all four are annotated. A 2D-only person's joints are zeros with conf 0: averaging them
/// would put its torso at the camera centre, so it has none.
fn gt_torso(p: &GtPerson, protocol: &ProtocolConfig) -> Option<[f64; 3]> {
    if p.torso.is_some() {
        return p.torso;
    }
    let idx = torso_map(protocol.gt_joints)?;
    idx.iter()
        .all(|&k| p.joints.get(k).is_some_and(|j| j[3] > 0.0))
        .then(|| mean_of(&gt_absolute(p, protocol.gt_frame), &idx))
}

/// `point` moved orthogonally onto the plane `n·X + d = 0` (`None` for a zero normal).
fn onto_plane(point: [f64; 3], plane: [f64; 4]) -> Option<[f64; 3]> {
    let n = [plane[0], plane[1], plane[2]];
    let nn: f64 = n.iter().map(|v| v * v).sum();
    (nn > 0.0).then(|| {
        let k = (n[0] * point[0] + n[1] * point[1] + n[2] * point[2] + plane[3]) / nn;
        std::array::from_fn(|c| point[c] - k * n[c])
    })
}

/// Where a GT person's GigaCrowd PCOD depth comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Depth {
    /// `hvip3d` z, or the torso z under [`PcodDepth::Torso`].
    Given(f64),
    /// The torso centre projected onto the ground plane (no `hvip3d`).
    Projected(f64),
    /// Nothing to take it from.
    Missing,
}

fn pcod_depth(p: &GtPerson, torso: Option<[f64; 3]>, protocol: &ProtocolConfig) -> Depth {
    match protocol.pcod_depth {
        PcodDepth::Torso => torso.map_or(Depth::Missing, |t| Depth::Given(t[2])),
        PcodDepth::Hvip => match (p.hvip_3d, torso, p.ground_plane) {
            (Some(h), _, _) => Depth::Given(h[2]),
            (None, Some(t), Some(plane)) => {
                onto_plane(t, plane).map_or(Depth::Missing, |q| Depth::Projected(q[2]))
            }
            _ => Depth::Missing,
        },
    }
}

fn pred_absolute(p: &PredPerson) -> Vec<[f64; 3]> {
    p.joints.iter().map(|j| add(*j, p.cam_t)).collect()
}

fn annotated(p: &GtPerson) -> AnnotatedPoses {
    let xyz = p.joints.iter().map(|j| [j[0], j[1], j[2]]).collect();
    let conf = p.joints.iter().map(|j| j[3]).collect();
    AnnotatedPoses::new(Poses::new(p.joints.len(), xyz), conf)
}

fn check_frame(frame: &EvalFrame, protocol: &ProtocolConfig) -> Result<(), EvalError> {
    let j = protocol.gt_joints.len();
    for (g, p) in frame.gt.iter().enumerate() {
        if p.joints.len() != j {
            return Err(input_error(
                frame,
                format!(
                    "GT person {g} has {} joints, {} has {j}",
                    p.joints.len(),
                    protocol.gt_joints
                ),
            ));
        }
        if !p.joints.iter().flatten().chain(&p.cam_t).all(|x| x.is_finite()) {
            return Err(input_error(frame, format!("GT person {g} has a non-finite joint")));
        }
        if let Some(e) = &p.eval_joints {
            if e.joints_3d.len() != 22 || e.keypoints_2d.len() != 22 {
                return Err(input_error(
                    frame,
                    format!(
                        "GT person {g}: the JTA evaluation skeleton has {} 3D and {} 2D joints, \
                         JTA-22 expected",
                        e.joints_3d.len(),
                        e.keypoints_2d.len()
                    ),
                ));
            }
            if !e
                .joints_3d
                .iter()
                .flatten()
                .chain(e.keypoints_2d.iter().flatten())
                .all(|x| x.is_finite())
            {
                return Err(input_error(
                    frame,
                    format!("GT person {g} has a non-finite evaluation joint"),
                ));
            }
        }
        if p.hvip_3d.is_some_and(|h| !h.iter().all(|x| x.is_finite())) {
            return Err(input_error(frame, format!("GT person {g} has a non-finite hvip3d")));
        }
        if p.torso.is_some_and(|t| !t.iter().all(|x| x.is_finite())) {
            return Err(input_error(frame, format!("GT person {g} has a non-finite torso centre")));
        }
        if p.ground_plane.is_some_and(|q| !q.iter().all(|x| x.is_finite())) {
            return Err(input_error(frame, format!("GT person {g} has a non-finite ground plane")));
        }
    }
    for (k, p) in frame.pred.iter().enumerate() {
        if p.joints.len() != 26 {
            return Err(input_error(
                frame,
                format!("prediction {k} has {} joints, Halpe-26 expected", p.joints.len()),
            ));
        }
        if let Some(g) = p.gt_index
            && g >= frame.gt.len()
        {
            return Err(input_error(
                frame,
                format!("prediction {k} names GT person {g} of {}", frame.gt.len()),
            ));
        }
    }
    Ok(())
}

/// The all-joints OKS of `pred` against `gt` (`None` without keypoints on either side):
/// [`OksVariant::AllJointsMatch`] for the association, [`OksVariant::AllJoints`] reported.
fn oks_of(pred: &PredPerson, gt: &GtPerson, variant: OksVariant) -> Option<f64> {
    if !gt.has_keypoints() {
        return None;
    }
    let kp = pred.keypoints_2d.as_ref()?;
    let p: Vec<[f64; 2]> = kp.iter().take(17).copied().collect();
    let g: Vec<[f64; 2]> = gt.keypoints_2d.iter().take(17).map(|k| [k[0], k[1]]).collect();
    if p.len() != 17 || g.len() != 17 {
        return None;
    }
    let vis: Vec<f64> = gt.keypoints_2d.iter().take(17).map(|k| k[2]).collect();
    let area = ((gt.bbox[2] - gt.bbox[0]) * (gt.bbox[3] - gt.bbox[1])).abs();
    metrics::oks(
        &OksInput { pred: &p, gt: &g, visibility: &vis, area, gt_box: None, sigmas: &COCO_SIGMAS },
        variant,
    )
}

/// Pairs predictions with GT people; `unscored` predictions (made from the box of a person
/// the GigaCrowd metrics leave out) take no part in the OKS association.
fn associate(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
    finite: &[bool],
    unscored: &[bool],
) -> Result<Pairing, EvalError> {
    let mut out = Pairing::default();
    let live: Vec<usize> = (0..frame.pred.len()).filter(|&k| finite[k]).collect();
    match protocol.association {
        Association::GtBoxes => {
            let mut seen = vec![false; frame.gt.len()];
            for (k, p) in frame.pred.iter().enumerate() {
                let Some(g) = p.gt_index else {
                    out.false_positives += usize::from(finite[k]);
                    continue;
                };
                if seen[g] {
                    return Err(input_error(frame, format!("two predictions name GT person {g}")));
                }
                seen[g] = true;
                if finite[k] {
                    out.pairs.push((k, g));
                } else {
                    out.excluded.push(g);
                }
            }
            out.misses = (0..frame.gt.len()).filter(|&g| !seen[g]).collect();
        }
        Association::Greedy2d => {
            let mut kps = Vec::with_capacity(live.len());
            for &k in &live {
                let kp = frame.pred[k].keypoints_2d.clone().ok_or_else(|| {
                    input_error(frame, format!("greedy_2d: prediction {k} has no 2D keypoints"))
                })?;
                kps.push(kp);
            }
            let gt: Vec<Vec<[f64; 2]>> = frame
                .gt
                .iter()
                .map(|p| p.keypoints_2d.iter().map(|k| [k[0], k[1]]).collect())
                .collect();
            let valid: Vec<Vec<bool>> = frame
                .gt
                .iter()
                .map(|p| p.keypoints_2d.iter().map(|k| k[2] > 0.0).collect())
                .collect();
            if kps.iter().chain(&gt).any(|k| k.len() != 26) {
                return Err(input_error(frame, "greedy_2d: keypoints must be Halpe-26"));
            }
            let m = metrics::match_greedy_2d(&Greedy2dInput {
                pred: &kps,
                gt: &gt,
                gt_valid: &valid,
                iou_threshold: protocol.iou_threshold,
            });
            out.pairs = m.matches.iter().map(|&(p, g)| (live[p], g)).collect();
            out.misses = m.misses;
            out.false_positives = m.false_positives.len();
        }
        Association::Argmin3d => {
            // Validated: the layout has LSP-14 joints.
            let map = lsp_map(protocol.gt_joints).unwrap_or_default();
            let pred = Poses::from_people(
                &live
                    .iter()
                    .map(|&k| HALPE_TO_LSP.iter().map(|&j| frame.pred[k].joints[j]).collect())
                    .collect::<Vec<Vec<_>>>(),
            );
            let pred = if live.is_empty() { Poses::new(14, vec![]) } else { pred };
            let gt_people: Vec<AnnotatedPoses> =
                frame.gt.iter().map(|p| annotated(p).select(&map)).collect();
            let gt = AnnotatedPoses::new(
                Poses::new(14, gt_people.iter().flat_map(|a| a.poses.person(0).to_vec()).collect()),
                gt_people.iter().flat_map(|a| a.conf.clone()).collect(),
            );
            let m = metrics::match_argmin_3d(&pred, &gt, Root::LSP_PELVIS);
            let mut used = BTreeSet::new();
            for (g, a) in m.assignment.iter().enumerate() {
                match a {
                    Some(p) => {
                        out.pairs.push((live[*p], g));
                        used.insert(*p);
                    }
                    None => out.misses.push(g),
                }
            }
            out.shared = m.mismatches;
            out.false_positives = live.len() - used.len();
        }
        Association::OksGreedy => {
            let live: Vec<usize> = live.into_iter().filter(|&k| !unscored[k]).collect();
            let mut matrix = Vec::with_capacity(frame.gt.len());
            for g in &frame.gt {
                let mut row = Vec::with_capacity(live.len());
                for &k in &live {
                    if frame.pred[k].keypoints_2d.is_none() {
                        return Err(input_error(
                            frame,
                            format!("oks_greedy: prediction {k} has no 2D keypoints"),
                        ));
                    }
                    // A GT without keypoints has no OKS: it is never associated.
                    row.push(
                        oks_of(&frame.pred[k], g, OksVariant::AllJointsMatch).unwrap_or(f64::NAN),
                    );
                }
                matrix.push(row);
            }
            let m = metrics::match_oks_greedy(&matrix, live.len());
            out.pairs = m.matches.iter().map(|&(p, g)| (live[p], g)).collect();
            out.misses = m.misses;
            out.false_positives = m.false_positives.len();
        }
    }
    Ok(out)
}

/// The per-person values of ground-truth person `g` matched to prediction `pred` (or missed).
fn person_values(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
    g: usize,
    pred: Option<&PredPerson>,
    counts: &mut Counts,
) -> Result<PersonValues, EvalError> {
    let gt = &frame.gt[g];
    let mut out = PersonValues { sample: gt.sample, ..Default::default() };
    let lsp = lsp_map(protocol.gt_joints);
    for &m in &protocol.metrics {
        if !m.is_per_person() {
            continue;
        }
        let Some(p) = pred else {
            // A miss: the penalty for errors, every visible joint wrong for 3DPCK.
            if m == MetricKind::Pck {
                let map = lsp.clone().unwrap_or_default();
                let visible = map.iter().filter(|&&k| gt.joints[k][3] == 1.0).count();
                out.pck = Some((0, visible));
            } else {
                out.mm.push((m, protocol.miss_penalty_mm));
            }
            continue;
        };
        let single = |pts: Vec<[f64; 3]>| Poses::new(pts.len(), pts);
        match m {
            MetricKind::MpjpeH36m => {
                let h36m = p.h36m.clone().ok_or_else(|| {
                    input_error(frame, "mpjpe_h36m needs the predicted mesh (hybrid H36M joints)")
                })?;
                if h36m.len() != 17 {
                    return Err(input_error(frame, "hybrid H36M joints must be 17"));
                }
                let v = metrics::mpjpe_h36m(&PanopticInput {
                    pred_h36m: &single(h36m),
                    gt_h36m: &annotated(gt),
                });
                out.mm.push((m, v.values[0]));
            }
            MetricKind::MpjpeLsp | MetricKind::PaMpjpeLsp => {
                let map = lsp.clone().unwrap_or_default();
                let pred = single(p.joints.clone()).select(&HALPE_TO_LSP);
                let gt = annotated(gt).select(&map);
                let input = JointErrorInput { pred: &pred, gt: &gt, root: Root::LSP_PELVIS };
                let v = if m == MetricKind::MpjpeLsp {
                    metrics::mpjpe(&input)
                } else {
                    metrics::pa_mpjpe(&input)
                };
                out.mm.push((m, v.values[0]));
            }
            MetricKind::Pve => {
                let pv = p.vertices.clone().ok_or_else(|| {
                    input_error(frame, "pve needs the predicted mesh (relation_joint has none)")
                })?;
                let Some(gv) = gt.vertices.clone() else {
                    counts.without_gt_mesh += 1;
                    continue;
                };
                if pv.len() != gv.len() {
                    return Err(input_error(
                        frame,
                        format!("meshes differ: {} predicted vertices, {} GT", pv.len(), gv.len()),
                    ));
                }
                let hips = [halpe::LEFT_HIP, halpe::RIGHT_HIP];
                let pred_root = [mean_of(&p.joints, &hips)];
                let gt_joints: Vec<[f64; 3]> =
                    gt.joints.iter().map(|j| [j[0], j[1], j[2]]).collect();
                let gt_root = [mean_of(&gt_joints, &hips)];
                let halpe_body = protocol.gt_joints
                    == grouprec_data::annotation::JointLayout::Halpe26
                    && protocol.gt_frame == GtFrame::Body;
                let alignment = if halpe_body {
                    PveAlignment::Roots { pred: &pred_root, gt: &gt_root }
                } else {
                    PveAlignment::Centroid
                };
                let v = metrics::pve(&PveInput { pred: &single(pv), gt: &single(gv), alignment });
                out.mm.push((m, v.values[0]));
            }
            MetricKind::Pck => {
                let map = lsp.clone().unwrap_or_default();
                let pred = single(p.joints.clone()).select(&HALPE_TO_LSP);
                let gt = annotated(gt).select(&map);
                let ids: Vec<usize> = (0..14).collect();
                let r = metrics::pck_pooled(&PckInput {
                    pred: &pred,
                    gt: &gt,
                    joints: &ids,
                    root: Root::LSP_PELVIS,
                    threshold_m: protocol.pck_threshold_m,
                });
                out.pck = r.non_finite.is_empty().then_some((r.correct, r.counted));
            }
            _ => {}
        }
    }
    Ok(out)
}

/// The 14 typed F1 ground-truth joints of every GT person of a frame (absolute, camera frame).
fn f1_ground_truth(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
) -> Result<Vec<TypedJoint>, EvalError> {
    let mut out = Vec::new();
    for (g, p) in frame.gt.iter().enumerate() {
        let layout_joints = |out: &mut Vec<TypedJoint>| {
            let abs = gt_absolute(p, protocol.gt_frame);
            let map = jta14_map(protocol.gt_joints).unwrap_or_default();
            out.extend(
                map.into_iter()
                    .enumerate()
                    .filter(|&(_, k)| p.joints[k][3] > 0.0)
                    .map(|(t, k)| TypedJoint { joint_type: t, xyz: abs[k] }),
            );
        };
        match (protocol.f1_ground_truth, &p.eval_joints) {
            (F1GroundTruth::GtJoints, _) => layout_joints(&mut out),
            (F1GroundTruth::JtaEval, Some(e)) => {
                for (t, &k) in JTA_22_TO_JTA_14.iter().enumerate() {
                    let [x, y] = e.keypoints_2d[k];
                    let q = e.joints_3d[k];
                    if q[3] > 0.0 && jta_on_screen(x, y, protocol.compat_grouprec_bounds) {
                        out.push(TypedJoint { joint_type: t, xyz: [q[0], q[1], q[2]] });
                    }
                }
            }
            // The native JTA reader's conf is LoCO's on-screen test already.
            (F1GroundTruth::JtaEval, None)
                if protocol.gt_joints == JointLayout::Jta22 && !protocol.compat_grouprec_bounds =>
            {
                layout_joints(&mut out)
            }
            (F1GroundTruth::JtaEval, None) => {
                return Err(input_error(
                    frame,
                    format!(
                        "F1 (f1_ground_truth = jta_eval) needs the JTA-22 evaluation joints of GT \
                         person {g} (JTA_joints_3d / JTA_joints_2d): attach the frames' \
                         annotations (Evaluator::add_annotations){}",
                        if protocol.gt_joints == JointLayout::Jta22 {
                            " — compat_grouprec_bounds needs their 2D positions"
                        } else {
                            ", or set f1_ground_truth = \"gt_joints\" (not the benchmark's joints)"
                        }
                    ),
                ));
            }
        }
    }
    Ok(out)
}

/// Whether a JTA joint at pixel `(x, y)` is kept by the F1 ground truth: LoCO's
/// `0 ≤ int(x) ≤ 1920 and 0 ≤ int(y) ≤ 1080`, or GroupRec's `jta()` as it runs —
/// `(x < 0) | (x > 1920 | (y < 0) | (y > 1080))` drops a joint only when `x < 0` or
/// `x > 1920 | bool` (1920, or 1921 when y is off screen).
fn jta_on_screen(x: f64, y: f64, compat_grouprec_bounds: bool) -> bool {
    if compat_grouprec_bounds {
        let y_off = y < 0.0 || y > f64::from(JTA_HEIGHT);
        let bound = f64::from(JTA_WIDTH | u32::from(y_off));
        !(x < 0.0 || x > bound)
    } else {
        on_screen(x, y)
    }
}

fn frame_values(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
    pairing: &Pairing,
    counts: &mut Counts,
) -> Result<FrameValues, EvalError> {
    let mut out = FrameValues::default();
    let g_count = frame.gt.len();
    // Pairs with distinct GT people (argmin may reuse a prediction, never a GT).
    let pairs = &pairing.pairs;
    let few = pairs.len() < 2;
    let zero = protocol.few_matches == FewMatches::Zero;
    let wants = |m: MetricKind| protocol.metrics.contains(&m);
    let pairwise = [
        MetricKind::Pcod,
        MetricKind::PaPpds,
        MetricKind::Ppds,
        MetricKind::PcodGigacrowd,
        MetricKind::Ss,
        MetricKind::Score,
    ];
    if few && g_count > 0 && pairwise.iter().any(|&m| wants(m)) {
        counts.frames_few_matches += 1;
    }
    // GroupRec's `jta()` iterates over the frames of its predictions: with its test, a frame
    // without a prediction is not scored at all.
    if wants(MetricKind::F1) && !(protocol.compat_grouprec_bounds && frame.pred.is_empty()) {
        let gt = f1_ground_truth(frame, protocol)?;
        // Every prediction, finite or not: a non-finite joint never matches, so it is a false
        // positive, as in the official code.
        let pred: Vec<TypedJoint> = frame
            .pred
            .iter()
            .flat_map(|p| {
                let abs = pred_absolute(p);
                HALPE_TO_JTA_14
                    .iter()
                    .enumerate()
                    .map(move |(t, &k)| TypedJoint { joint_type: t, xyz: abs[k] })
            })
            .collect();
        out.f1 = Some(protocol.f1_thresholds_m.map(|threshold_m| {
            100.0
                * metrics::joint_detection(&JointDetectionInput {
                    gt: &gt,
                    pred: &pred,
                    threshold_m,
                })
                .scores
                .f1
        }));
    }
    // A frame with fewer than two matches: 0, or undefined (`None`).
    let degenerate = || if zero { Some(0.0) } else { None };
    let lsp_root_z = |pts: &[[f64; 3]], map: &[usize]| (pts[map[2]][2] + pts[map[3]][2]) / 2.0;
    if wants(MetricKind::Pcod) && g_count > 0 {
        out.pcod = if few {
            degenerate()
        } else {
            let map = lsp_map(protocol.gt_joints).unwrap_or_default();
            let gt_z: Vec<f64> = pairs
                .iter()
                .map(|&(_, g)| lsp_root_z(&gt_absolute(&frame.gt[g], protocol.gt_frame), &map))
                .collect();
            let pred_z: Vec<f64> = pairs
                .iter()
                .map(|&(p, _)| lsp_root_z(&pred_absolute(&frame.pred[p]), &HALPE_TO_LSP))
                .collect();
            metrics::pcod_official(&PcodInput { gt_depths: &gt_z, pred_depths: &pred_z })
                .and_then(|p| p.percent())
        };
    }
    if wants_crowd(protocol) {
        crowd_values(frame, protocol, pairing, counts, &mut out);
    }
    if wants(MetricKind::Score)
        && let (Some(pa), Some(ss), Some(pcod), Some(oks), Some(rp)) =
            (out.pa_ppds, out.ss, out.pcod_gigacrowd, out.oks, out.rp)
    {
        out.score = Some(
            100.0 * metrics::gigacrowd_score(pa / 100.0, ss / 100.0, pcod / 100.0, oks / 100.0, rp),
        );
    }
    Ok(out)
}

/// The GigaCrowd per-frame metrics of one frame. One rule for all of them: a GT person lacking
/// the ground truth a metric reads is left out of that metric's G and M (keypoints: every
/// metric; torso: PPDS, PA-PPDS, SS; depth: PCOD), so a perfect prediction scores 100 % on the
/// people that can be scored; each exclusion is counted.
fn crowd_values(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
    pairing: &Pairing,
    counts: &mut Counts,
    out: &mut FrameValues,
) {
    let wants = |m: MetricKind| protocol.metrics.contains(&m);
    let zero = protocol.few_matches == FewMatches::Zero;
    // A frame with fewer than two matches: 0, or undefined (`None`).
    let degenerate = || if zero { Some(0.0) } else { None };
    let scored: Vec<bool> = frame.gt.iter().map(scored_by_crowd_metrics).collect();
    let g_kp = scored.iter().filter(|s| **s).count();
    let pairs: Vec<(usize, usize)> =
        pairing.pairs.iter().copied().filter(|&(_, g)| scored[g]).collect();
    let torso: Vec<Option<[f64; 3]>> = frame.gt.iter().map(|p| gt_torso(p, protocol)).collect();
    let pred_torso = |p: usize| mean_of(&pred_absolute(&frame.pred[p]), &PRED_TORSO);
    let torso_metrics = [MetricKind::PaPpds, MetricKind::Ppds, MetricKind::Ss];
    if torso_metrics.iter().any(|&m| wants(m)) {
        counts.gt_without_torso +=
            (0..frame.gt.len()).filter(|&g| scored[g] && torso[g].is_none()).count();
        let g_torso = (0..frame.gt.len()).filter(|&g| scored[g] && torso[g].is_some()).count();
        let (gt_t, pred_t): (Vec<[f64; 3]>, Vec<[f64; 3]>) =
            pairs.iter().filter_map(|&(p, g)| torso[g].map(|t| (t, pred_torso(p)))).unzip();
        let few = gt_t.len() < 2;
        let input = PpdsInput { gt_torso: &gt_t, pred_torso: &pred_t, num_gt: g_torso };
        if g_torso > 0 && wants(MetricKind::Ppds) {
            out.ppds = if few { degenerate() } else { Some(100.0 * metrics::ppds(&input)) };
        }
        if g_torso > 0 && (wants(MetricKind::PaPpds) || wants(MetricKind::Ss)) {
            let pa = if few { None } else { metrics::pa_ppds_fit(&input, protocol.pa_fit) };
            out.pa_ppds = pa.map(|p| 100.0 * p.pa_ppds).or_else(degenerate);
            out.ss = pa.map(|p| 100.0 * p.scale_score).or_else(degenerate);
        }
    }
    if wants(MetricKind::Oks) && g_kp > 0 {
        // The mean over the matched pairs × M/G: a single match scores, only M = 0 is 0.
        let values: Vec<f64> = pairs
            .iter()
            .filter_map(|&(p, g)| oks_of(&frame.pred[p], &frame.gt[g], OksVariant::AllJoints))
            .collect();
        let mean =
            if values.is_empty() { 0.0 } else { values.iter().sum::<f64>() / values.len() as f64 };
        out.oks = Some(100.0 * mean * values.len() as f64 / g_kp as f64);
    }
    if wants(MetricKind::PcodGigacrowd) {
        let depth: Vec<Depth> =
            (0..frame.gt.len()).map(|g| pcod_depth(&frame.gt[g], torso[g], protocol)).collect();
        for g in (0..frame.gt.len()).filter(|&g| scored[g]) {
            match depth[g] {
                Depth::Given(_) => {}
                Depth::Projected(_) => counts.gt_depth_from_ground_plane += 1,
                Depth::Missing => counts.gt_without_depth += 1,
            }
        }
        let g_depth =
            (0..frame.gt.len()).filter(|&g| scored[g] && depth[g] != Depth::Missing).count();
        let (gz, pz): (Vec<f64>, Vec<f64>) = pairs
            .iter()
            .filter_map(|&(p, g)| match depth[g] {
                Depth::Given(z) | Depth::Projected(z) => Some((z, pred_torso(p)[2])),
                Depth::Missing => None,
            })
            .unzip();
        if g_depth > 0 {
            out.pcod_gigacrowd = if gz.len() < 2 {
                degenerate()
            } else {
                metrics::pcod_gigacrowd(&PcodInput { gt_depths: &gz, pred_depths: &pz }, g_depth)
                    .map(|f| 100.0 * f)
            };
        }
    }
    if wants(MetricKind::Rp) || wants(MetricKind::Score) {
        // Every prediction, finite or not, is in P, but those made from the box of a person
        // left out of G.
        out.rp = Some(metrics::redundancy_penalty(frame.pred.len() - pairing.unscored, g_kp));
    }
}

fn evaluate_frame(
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
fn batches_of<'a>(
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

fn metric_label(m: MetricKind) -> (&'static str, &'static str, &'static str, bool) {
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

fn frame_mean(values: impl Iterator<Item = Option<f64>>) -> (Option<f64>, usize) {
    let (sum, n) = values.flatten().fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    ((n > 0).then(|| sum / n as f64), n)
}

fn column(label: &str, results: &[&FrameResult], protocol: &ProtocolConfig) -> Column {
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
