//! Per-person and per-frame metric values of one associated frame.

use super::*;

/// The per-person values of ground-truth person `g` matched to prediction `pred` (or missed).
pub(super) fn person_values(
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
pub(super) fn f1_ground_truth(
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
pub(super) fn jta_on_screen(x: f64, y: f64, compat_grouprec_bounds: bool) -> bool {
    if compat_grouprec_bounds {
        let y_off = y < 0.0 || y > f64::from(JTA_HEIGHT);
        let bound = f64::from(JTA_WIDTH | u32::from(y_off));
        !(x < 0.0 || x > bound)
    } else {
        on_screen(x, y)
    }
}

pub(super) fn frame_values(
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
    if few && g_count > 0 && protocol.metrics.iter().any(|m| m.is_pairwise()) {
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
