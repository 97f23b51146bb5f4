//! Checks of a frame and the association of its predictions with its ground-truth people.

use super::*;

pub(super) fn check_frame(frame: &EvalFrame, protocol: &ProtocolConfig) -> Result<(), EvalError> {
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
pub(super) fn oks_of(pred: &PredPerson, gt: &GtPerson, variant: OksVariant) -> Option<f64> {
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
pub(super) fn associate(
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
