//! Worked examples of the published metric definitions (F1, PCOD, OKS, PPDS, RP, MPJPE) and the analytic edge cases.

use grouprec_smpl::joints::{H36M_17, HALPE_26, HALPE_TO_H36M, HALPE_TO_LSP, LSP_14};

use super::*;
use crate::{AnnotatedPoses, Poses};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// A deterministic skeleton of `j` joints spread over about a metre.
fn skeleton(j: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    (0..j).map(|_| [next(), next() * 1.6, next() * 0.4 + 3.0]).collect()
}

fn rotation(angle: f64) -> [[f64; 3]; 3] {
    // About the axis (1, 2, 2)/3.
    let (x, y, z) = (1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0);
    let (c, s) = (angle.cos(), angle.sin());
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

fn transform(p: &[[f64; 3]], scale: f64, r: [[f64; 3]; 3], t: [f64; 3]) -> Vec<[f64; 3]> {
    p.iter()
        .map(|q| {
            std::array::from_fn(|i| scale * (0..3).map(|k| r[i][k] * q[k]).sum::<f64>() + t[i])
        })
        .collect()
}

fn offset(p: &[[f64; 3]], d: [f64; 3]) -> Vec<[f64; 3]> {
    p.iter().map(|q| std::array::from_fn(|i| q[i] + d[i])).collect()
}

// ---- §1.0 shared primitives ----------------------------------------------------------------

#[test]
fn procrustes_scale_rotation_translation_invariance() {
    // §1.0 / §5.6: S1 = 2·R₀·S2 + c ⇒ PA error 0.
    let gt = skeleton(14, 7);
    let pred = transform(&gt, 2.0, rotation(0.9), [0.3, -1.0, 2.0]);
    let (p, g) = (Poses::new(14, pred), AnnotatedPoses::all_visible(Poses::new(14, gt)));
    let input = JointErrorInput { pred: &p, gt: &g, root: Root::LSP_PELVIS };
    assert!(pa_mpjpe(&input).values[0] < 1e-9);
    assert!(mpjpe(&input).values[0] > 100.0);
}

#[test]
fn masked_mean_divides_by_all_joints() {
    // §1.1 BEV worked example: 14 joints, 12 visible with 50 mm error, 2 invisible with any
    // error ⇒ (12 × 50) / 14 = 42.857 mm.
    let gt = skeleton(14, 3);
    let mut pred = offset(&gt, [0.0, 0.05, 0.0]);
    pred[12] = [9.0, 9.0, 9.0];
    pred[13] = [-4.0, 2.0, 0.0];
    let mut conf = vec![1.0; 14];
    conf[12] = 0.0;
    conf[13] = 0.0;
    let (p, g) = (Poses::new(14, pred), AnnotatedPoses::new(Poses::new(14, gt), conf));
    let e = mpjpe(&JointErrorInput { pred: &p, gt: &g, root: Root::None });
    assert!(close(e.values[0], 600.0 / 14.0, 1e-9), "{e:?}");
    assert!(close(e.values[0], 42.857, 1e-3));
    // The same frame with one extra unmatched GT punished at 150 mm: [42.857, 150] ⇒ 96.43.
    let frame = PerPerson { values: vec![e.values[0], 150.0], non_finite: vec![] };
    let mean = per_person_mean(&[frame]).value.unwrap_or(f64::NAN);
    assert!(close(mean, 96.43, 5e-3), "{mean}");
}

#[test]
fn perfect_prediction_and_known_offset() {
    let gt = skeleton(26, 11);
    let (g, p0) =
        (AnnotatedPoses::all_visible(Poses::new(26, gt.clone())), Poses::new(26, gt.clone()));
    let input = LspInput { pred_halpe: &p0, gt_halpe: &g };
    assert_eq!(mpjpe_lsp(&input).values, vec![0.0]);
    assert!(pa_mpjpe_lsp(&input).values[0] < 1e-9);
    let pck = PckInput::official(&p0, &g);
    assert_eq!(pck_pooled(&pck).percent, Some(100.0));
    assert_eq!(pck_instance(&pck).values, vec![100.0]);
    // A rigid translation vanishes after root alignment ...
    let shifted = Poses::new(26, offset(&gt, [1.0, -2.0, 0.5]));
    assert!(mpjpe_lsp(&LspInput { pred_halpe: &shifted, gt_halpe: &g }).values[0] < 1e-9);
    // ... but one joint moved by 0.14 m costs 140/14 mm, and stays inside the PCK threshold.
    let mut moved = gt.clone();
    moved[HALPE_TO_LSP[0]][1] += 0.14;
    let moved = Poses::new(26, moved);
    let e = mpjpe_lsp(&LspInput { pred_halpe: &moved, gt_halpe: &g });
    assert!(close(e.values[0], 10.0, 1e-9), "{e:?}");
    assert_eq!(pck_pooled(&PckInput::official(&moved, &g)).percent, Some(100.0));
    // 0.16 m is outside: 13 of 14 joints correct.
    let mut far = gt;
    far[HALPE_TO_LSP[0]][1] += 0.16;
    let far = Poses::new(26, far);
    let pooled = pck_pooled(&PckInput::official(&far, &g));
    assert_eq!((pooled.correct, pooled.counted), (13, 14));
    // A missed person with 12 visible joints: 13 of 26 in the "all" variant.
    assert_eq!(pooled.clone().with_missed_joints(12).percent, Some(50.0));
    assert!(close(pck_instance(&PckInput::official(&far, &g)).values[0], 1300.0 / 14.0, 1e-9));
}

#[test]
fn pck_conf_zero_joints_pooled_out_but_correct_per_instance() {
    let gt = skeleton(26, 5);
    let mut pred = gt.clone();
    pred[HALPE_TO_LSP[5]][0] += 1.0; // far off, but unlabelled
    let mut conf = vec![1.0; 26];
    conf[HALPE_TO_LSP[5]] = 0.0;
    let (p, g) = (Poses::new(26, pred), AnnotatedPoses::new(Poses::new(26, gt), conf));
    let input = PckInput::official(&p, &g);
    let pooled = pck_pooled(&input);
    assert_eq!((pooled.correct, pooled.counted, pooled.percent), (13, 13, Some(100.0)));
    assert_eq!(pck_instance(&input).values, vec![100.0]);
    // Confidence 0.5 is neither pooled (≠ 1) nor fully weighed per instance.
    let mut conf = vec![1.0; 26];
    conf[HALPE_TO_LSP[5]] = 0.5;
    let g = AnnotatedPoses::new(g.poses.clone(), conf);
    assert_eq!(pck_pooled(&PckInput::official(&p, &g)).counted, 13);
}

#[test]
fn no_people_and_one_person() {
    let (p, g) = (Poses::new(26, vec![]), AnnotatedPoses::all_visible(Poses::new(26, vec![])));
    let input = LspInput { pred_halpe: &p, gt_halpe: &g };
    assert!(mpjpe_lsp(&input).values.is_empty());
    assert_eq!(mpjpe_lsp(&input).mean(), None);
    assert_eq!(pck_pooled(&PckInput::official(&p, &g)).percent, None);
    assert_eq!(mean_of_batch_means(&[mpjpe_lsp(&input)]).value, None);
    let one = Poses::new(26, skeleton(26, 1));
    let g1 = AnnotatedPoses::all_visible(Poses::new(26, skeleton(26, 2)));
    let e = mpjpe_lsp(&LspInput { pred_halpe: &one, gt_halpe: &g1 });
    assert_eq!(e.values.len(), 1);
    assert_eq!(e.mean(), Some(e.values[0]));
}

#[test]
fn nan_prediction_is_reported() {
    let gt = skeleton(26, 9);
    let mut pred = gt.clone();
    pred.extend(gt.iter().copied());
    pred[26 + HALPE_TO_LSP[0]][1] = f64::NAN;
    let mut gts = gt.clone();
    gts.extend(gt);
    let (p, g) = (Poses::new(26, pred), AnnotatedPoses::all_visible(Poses::new(26, gts)));
    let e = mpjpe_lsp(&LspInput { pred_halpe: &p, gt_halpe: &g });
    assert_eq!(e.non_finite, vec![1]);
    assert!(e.values[1].is_nan());
    assert_eq!(e.mean(), Some(0.0));
    let pooled = pck_pooled(&PckInput::official(&p, &g));
    assert_eq!((pooled.non_finite.clone(), pooled.counted), (vec![1], 14));
    assert_eq!(pck_instance(&PckInput::official(&p, &g)).non_finite, vec![1]);
    let v = pve(&PveInput { pred: &p, gt: &g.poses, alignment: PveAlignment::None });
    assert_eq!(v.non_finite, vec![1]);
    let agg = mean_of_batch_means(&[e]);
    assert_eq!((agg.value, agg.non_finite, agg.persons), (Some(0.0), 1, 1));
}

#[test]
fn pve_alignments() {
    let gt = skeleton(50, 4);
    let pred = offset(&gt, [0.01, 0.0, 0.0]);
    let (p, g) = (Poses::new(50, pred), Poses::new(50, gt));
    let abs = pve(&PveInput { pred: &p, gt: &g, alignment: PveAlignment::None });
    assert!(close(abs.values[0], 10.0, 1e-9));
    let cen = pve(&PveInput { pred: &p, gt: &g, alignment: PveAlignment::Centroid });
    assert!(cen.values[0] < 1e-9);
    let roots = PveAlignment::Roots { pred: &[[0.01, 0.0, 0.0]], gt: &[[0.0; 3]] };
    assert!(pve(&PveInput { pred: &p, gt: &g, alignment: roots }).values[0] < 1e-9);
}

#[test]
fn mirrored_skeleton_is_caught() {
    // §1.0 caveat: GroupRec's `halpe2h36m` puts the RIGHT hip at H36M index 1. A ground truth in
    // the opposite lateral convention (CRMH's `J24_TO_H36M`, left hip at 1) is a mirrored
    // skeleton: the error is large, and swapping left/right slots by name removes it.
    assert_eq!(H36M_17[1], "right_hip");
    assert_eq!(HALPE_26[HALPE_TO_H36M[1]], "right_hip");
    let mirror: Vec<usize> = H36M_17
        .iter()
        .map(|name| {
            let other = if let Some(s) = name.strip_prefix("left_") {
                format!("right_{s}")
            } else if let Some(s) = name.strip_prefix("right_") {
                format!("left_{s}")
            } else {
                (*name).to_owned()
            };
            H36M_17.iter().position(|n| *n == other).unwrap_or(usize::MAX)
        })
        .collect();
    assert!(mirror.iter().all(|&k| k < 17));
    let pred = Poses::new(17, skeleton(17, 21));
    let gt = AnnotatedPoses::all_visible(pred.clone());
    let mirrored = AnnotatedPoses::all_visible(pred.select(&mirror));
    let same = mpjpe_h36m(&PanopticInput { pred_h36m: &pred, gt_h36m: &gt });
    let wrong = mpjpe_h36m(&PanopticInput { pred_h36m: &pred, gt_h36m: &mirrored });
    let fixed = AnnotatedPoses::all_visible(mirrored.poses.select(&mirror));
    let back = mpjpe_h36m(&PanopticInput { pred_h36m: &pred, gt_h36m: &fixed });
    assert_eq!(same.values, vec![0.0]);
    assert!(wrong.values[0] > 100.0, "{wrong:?}");
    assert_eq!(back.values, vec![0.0]);
    // Same check on the LSP names.
    assert_eq!(LSP_14[2], "right_hip");
    assert_eq!(HALPE_26[HALPE_TO_LSP[2]], "right_hip");
}

// ---- §1.2 JTA F1 ---------------------------------------------------------------------------

fn tj(t: usize, x: f64, y: f64, z: f64) -> TypedJoint {
    TypedJoint { joint_type: t, xyz: [x, y, z] }
}

fn detect(gt: &[TypedJoint], pred: &[TypedJoint], th: f64) -> JointDetection {
    joint_detection(&JointDetectionInput { gt, pred, threshold_m: th })
}

fn counts(d: &JointDetection) -> (usize, usize, usize) {
    (d.counts.true_positives, d.counts.false_negatives, d.counts.false_positives)
}

#[test]
fn jta_f1_worked_example() {
    let gt = [tj(0, 0.0, 0.0, 10.0), tj(0, 1.0, 0.0, 10.0), tj(1, 0.0, 1.0, 10.0)];
    let pred = [tj(0, 0.1, 0.0, 10.0), tj(1, 0.0, 1.5, 10.0), tj(0, 5.0, 5.0, 5.0)];
    let d = detect(&gt, &pred, 0.4);
    assert_eq!(counts(&d), (1, 2, 2));
    for s in [d.scores.precision, d.scores.recall, d.scores.f1] {
        assert!(close(s, 1.0 / 3.0, 1e-12));
    }
    for th in [0.8, 1.2] {
        // At 1.2 m GT1's only candidate P0 is taken by GT0.
        let d = detect(&gt, &pred, th);
        assert_eq!(counts(&d), (2, 1, 1), "th {th}");
        for s in [d.scores.precision, d.scores.recall, d.scores.f1] {
            assert!(close(s, 2.0 / 3.0, 1e-12));
        }
    }
    let f = jta_f1(&[(&gt[..], &pred[..])]).unwrap_or_else(|| unreachable!());
    assert!(close(f.f1[0], 100.0 / 3.0, 1e-9) && close(f.f1[2], 200.0 / 3.0, 1e-9));
}

#[test]
fn jta_f1_no_second_chance_and_ties() {
    let gt = [tj(0, 0.0, 0.0, 0.0), tj(0, 0.0, 0.8, 0.0)];
    let pred = [tj(0, 0.0, 0.3, 0.0), tj(0, 0.0, 1.5, 0.0)];
    let d = detect(&gt, &pred, 0.8);
    assert_eq!(counts(&d), (1, 1, 1));
    assert!(close(d.scores.f1, 0.5, 1e-12));
    let gt = [tj(0, 0.0, 0.0, 0.0)];
    let pred = [tj(0, 0.5, 0.0, 0.0), tj(0, -0.5, 0.0, 0.0)];
    let d = detect(&gt, &pred, 0.8);
    assert_eq!(counts(&d), (1, 0, 1));
    assert_eq!((d.scores.precision, d.scores.recall), (0.5, 1.0));
    assert!(close(d.scores.f1, 2.0 / 3.0, 1e-12));
}

#[test]
fn jta_f1_empty_sets_missing_detections_and_nan() {
    let gt = [tj(0, 0.0, 0.0, 0.0), tj(1, 1.0, 0.0, 0.0)];
    let both_empty = detect(&[], &[], 0.4);
    assert_eq!(both_empty.scores, DetectionScores { precision: 1.0, recall: 1.0, f1: 1.0 });
    let no_pred = detect(&gt, &[], 0.4);
    assert_eq!((counts(&no_pred), no_pred.scores), ((0, 2, 0), DetectionScores::default()));
    let no_gt = detect(&[], &gt, 0.4);
    assert_eq!((counts(&no_gt), no_gt.scores), ((0, 0, 2), DetectionScores::default()));
    // One GT unmatched (missed person), one prediction of the wrong type (false positive).
    let pred = [tj(0, 0.1, 0.0, 0.0), tj(2, 1.0, 0.0, 0.0)];
    let d = detect(&gt, &pred, 0.4);
    assert_eq!(counts(&d), (1, 1, 1));
    // A NaN prediction never matches and is counted.
    let pred = [tj(0, f64::NAN, 0.0, 0.0), tj(1, 1.0, 0.0, 0.0)];
    let d = detect(&gt, &pred, 0.4);
    assert_eq!((counts(&d), d.non_finite_predictions), ((1, 1, 1), 1));
    assert!(jta_f1(&[]).is_none());
    let f = jta_f1(&[(&[][..], &[][..]), (&gt[..], &[][..])]).unwrap_or_else(|| unreachable!());
    assert_eq!((f.f1, f.frames), ([50.0; 3], 2));
    let skel = TypedJoint::skeleton(&[[0.0; 3], [1.0; 3], [2.0; 3]], Some(&[true, false, true]));
    assert_eq!(skel.iter().map(|j| j.joint_type).collect::<Vec<_>>(), vec![0, 2]);
}

// ---- §1.3 GigaCrowd and PCOD ---------------------------------------------------------------

fn pcod(gt: &[f64], pred: &[f64]) -> Option<f64> {
    pcod_official(&PcodInput { gt_depths: gt, pred_depths: pred }).and_then(|p| p.fraction())
}

#[test]
fn pcod_worked_examples() {
    assert_eq!(pcod(&[2.0, 3.0, 3.1], &[2.2, 2.9, 2.8]), Some(1.0));
    let two_thirds = pcod(&[2.0, 3.0, 3.1], &[2.2, 2.9, 2.4]).unwrap_or(f64::NAN);
    assert!(close(two_thirds, 2.0 / 3.0, 1e-12));
    assert_eq!(pcod(&[2.0, 2.5], &[2.0, 2.0]), Some(0.0));
    // Fewer than two people: no relation, not counted (the official code divides by zero).
    assert_eq!(pcod_official(&PcodInput { gt_depths: &[2.0], pred_depths: &[2.0] }), None);
    assert_eq!(pcod_official(&PcodInput { gt_depths: &[], pred_depths: &[] }), None);
    let p = pcod_official(&PcodInput { gt_depths: &[2.0, 3.0], pred_depths: &[2.0, 3.0] });
    assert_eq!(p.and_then(|p| p.percent()), Some(100.0));
    // A NaN depth drops its pairs and is counted.
    let p = pcod_official(&PcodInput {
        gt_depths: &[2.0, 3.0, 4.0],
        pred_depths: &[2.0, f64::NAN, 4.0],
    });
    assert_eq!(p, Some(Pcod { correct: 1, pairs: 1, non_finite: 2 }));
}

#[test]
fn pcod_gigacrowd_ties_are_wrong_and_match_rate_scales() {
    let input = PcodInput { gt_depths: &[2.0, 3.0, 3.0], pred_depths: &[2.0, 2.5, 2.6] };
    // Pairs: (0,1) ok, (0,2) ok, (1,2) GT tie ⇒ wrong; the official form calls it "equal".
    let v = pcod_gigacrowd(&input, 3).unwrap_or(f64::NAN);
    assert!(close(v, 2.0 / 3.0, 1e-12));
    assert!(close(pcod_gigacrowd(&input, 6).unwrap_or(f64::NAN), 1.0 / 3.0, 1e-12));
    assert_eq!(pcod_official(&input).and_then(|p| p.fraction()), Some(1.0));
    assert_eq!(pcod_gigacrowd(&PcodInput { gt_depths: &[1.0], pred_depths: &[1.0] }, 4), None);
}

fn coco_pair(offset_px: &[f64; 17]) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let gt: Vec<[f64; 2]> = (0..17).map(|k| [100.0 + 10.0 * k as f64, 200.0]).collect();
    let pred = gt.iter().zip(offset_px).map(|(g, d)| [g[0] + d, g[1]]).collect();
    (pred, gt)
}

fn coco_oks(offset_px: &[f64; 17], visibility: &[f64; 17], variant: OksVariant) -> Option<f64> {
    let (pred, gt) = coco_pair(offset_px);
    let input = OksInput {
        pred: &pred,
        gt: &gt,
        visibility,
        area: 10_000.0,
        gt_box: None,
        sigmas: &COCO_SIGMAS,
    };
    oks(&input, variant)
}

#[test]
fn oks_worked_examples() {
    let vis = [2.0; 17];
    // Area 10 000 px², all 17 joints off by 5 px: e_k = 25 / (2σ_k)² / 10 000 / 2, OKS =
    // mean exp(−e_k) = 0.871154952 (the doc rounds it to 0.87115, 4.95e-6 below).
    let v = coco_oks(&[5.0; 17], &vis, OksVariant::CocoEval).unwrap_or(f64::NAN);
    assert!(close(v, 0.871_154_952, 1e-9), "{v}");
    let all = coco_oks(&[5.0; 17], &vis, OksVariant::AllJoints).unwrap_or(f64::NAN);
    assert!(close(all, v, 1e-12));
    // Only the nose off by 2 px ⇒ e = 4 / 0.052² / 10 000 / 2 = 0.0739644970, exp(−e) =
    // 0.9287046650, OKS = (16 + exp(−e))/17 = 0.9958061568 (the doc's 0.07396, 0.92870 and
    // 0.99581 are these rounded).
    let mut d = [0.0; 17];
    d[0] = 2.0;
    let v = coco_oks(&d, &vis, OksVariant::CocoEval).unwrap_or(f64::NAN);
    let e = 4.0 / (2.0 * 0.026f64).powi(2) / 10_000.0 / 2.0;
    assert!(close(e, 0.073_964_497_0, 1e-9) && close((-e).exp(), 0.928_704_665_0, 1e-9), "{e}");
    assert!(close(v, 0.995_806_156_8, 1e-9), "{v}");
    // A wrong but unlabelled joint is ignored by COCO, counted by the GigaCrowd variant.
    let mut masked = vis;
    masked[0] = 0.0;
    d[0] = 50.0;
    assert_eq!(coco_oks(&d, &masked, OksVariant::CocoEval), Some(1.0));
    assert!(coco_oks(&d, &masked, OksVariant::AllJoints).unwrap_or(1.0) < 1.0);
    // No labelled joint: COCO measures to the 3× box (inside ⇒ 1), undefined without a box.
    assert_eq!(coco_oks(&d, &[0.0; 17], OksVariant::CocoEval), None);
    let (pred, gt) = coco_pair(&d);
    let boxed = OksInput {
        pred: &pred,
        gt: &gt,
        visibility: &[0.0; 17],
        area: 10_000.0,
        gt_box: Some([90.0, 150.0, 200.0, 100.0]),
        sigmas: &COCO_SIGMAS,
    };
    assert_eq!(oks(&boxed, OksVariant::CocoEval), Some(1.0));
    assert_eq!(HALPE_TO_COCO_17.map(|k| HALPE_26[k])[5], "left_shoulder");
    assert_eq!(CROWDPOSE_SIGMAS.len(), 14);
}

#[test]
fn oks_association_floors_the_area_and_the_reported_value_adds_eps() {
    // A zero-area box: the association divides by max(0, ε) = ε, the reported OKS by ε + ε.
    // Only the nose (σ = 0.026) is off, by d with d² = (2σ)²·2ε, so e = d²/(2σ)²/denom/2 is
    // 1 for the association and 1/2 reported: OKS = (16 + e⁻¹)/17 and (16 + e^−½)/17.
    let eps = f64::EPSILON;
    let d = ((2.0f64 * 0.026).powi(2) * 2.0 * eps).sqrt();
    let gt = [[0.0, 0.0]; 17];
    let mut pred = gt;
    pred[0][0] = d;
    let input = OksInput {
        pred: &pred,
        gt: &gt,
        visibility: &[0.0; 17],
        area: 0.0,
        gt_box: None,
        sigmas: &COCO_SIGMAS,
    };
    let matching = oks(&input, OksVariant::AllJointsMatch).unwrap_or(f64::NAN);
    let reported = oks(&input, OksVariant::AllJoints).unwrap_or(f64::NAN);
    assert!(close(matching, (16.0 + (-1.0f64).exp()) / 17.0, 1e-9), "{matching}");
    assert!(close(reported, (16.0 + (-0.5f64).exp()) / 17.0, 1e-9), "{reported}");
}

#[test]
fn pa_ppds_rms_ratio_and_least_squares_on_the_doc_example() {
    // PPDS sees pairwise distances only, which the similarity scales by a; with d_gt = (1, 2,
    // √5) and d_pred = (1.2, 1, √2.44) for pairs (01, 02, 12):
    // RMS ratio a = √(Σ‖Q − Q̄‖² / Σ‖P − P̄‖²) = √((10/3)/(122/75)) = √(125/61) = 1.4314958,
    // a·√2.44 = √5 ⇒ PA-PPDS = ((2 − 1.2a) + (1 − (2 − a)/2) + 1)/3 = 0.6659843, SS = 1/(a+1e-9).
    let q = [[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 0.0, 12.0]];
    let p = [[0.0, 0.0, 10.0], [1.2, 0.0, 10.0], [0.0, 0.0, 11.0]];
    let input = PpdsInput { gt_torso: &q, pred_torso: &p, num_gt: 3 };
    let a = (125.0f64 / 61.0).sqrt();
    let rms = pa_ppds_fit(&input, PaFit::RmsRatio).unwrap_or_else(|| unreachable!());
    assert!(close(rms.scale, a, 1e-12) && close(rms.scale_score, 1.0 / (a + 1e-9), 1e-12));
    assert!(close(rms.pa_ppds, (4.0 - 1.2 * a - (2.0 - a) / 2.0) / 3.0, 1e-12), "{rms:?}");
    assert_eq!(pa_ppds(&input), Some(rms));
    // Least squares: a = tr(RK)/Σ‖P − P̄‖² = (σ₁ + σ₂)/(122/75) with σ = (1.7181658,
    // 0.4656128) the singular values of K ⇒ a = 1.3424868 ⇒ PA-PPDS 0.6660267.
    let ls = pa_ppds_fit(&input, PaFit::LeastSquares).unwrap_or_else(|| unreachable!());
    assert!(close(ls.scale, 1.342_486_8, 1e-7) && close(ls.pa_ppds, 0.666_026_7, 1e-7), "{ls:?}");
    // The least-squares scale is never above the RMS ratio (Cauchy–Schwarz).
    assert!(ls.scale < rms.scale);
}

#[test]
fn ppds_and_rp_worked_examples() {
    let q = [[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 0.0, 12.0]];
    let p = [[0.0, 0.0, 10.0], [1.2, 0.0, 10.0], [0.0, 0.0, 11.0]];
    let v = ppds(&PpdsInput { gt_torso: &q, pred_torso: &p, num_gt: 3 });
    assert!(close(v, 0.66619, 5e-6), "{v}");
    let v4 = ppds(&PpdsInput { gt_torso: &q, pred_torso: &p, num_gt: 4 });
    assert!(close(v4, 0.49964, 5e-6), "{v4}");
    assert_eq!(ppds(&PpdsInput { gt_torso: &q[..1], pred_torso: &p[..1], num_gt: 3 }), 0.0);
    // PA-PPDS undoes a similarity: a scaled, rotated, shifted copy scores 1 with SS = 1/2.
    let moved = transform(&q, 2.0, rotation(0.4), [1.0, 2.0, 3.0]);
    let pa = pa_ppds(&PpdsInput { gt_torso: &q, pred_torso: &moved, num_gt: 3 });
    let pa = pa.unwrap_or_else(|| unreachable!());
    assert!(close(pa.pa_ppds, 1.0, 1e-9) && close(pa.scale, 0.5, 1e-9));
    assert!(close(pa.scale_score, 0.5, 1e-9));
    let shrunk = transform(&q, 0.5, rotation(0.0), [0.0; 3]);
    let pa = pa_ppds(&PpdsInput { gt_torso: &q, pred_torso: &shrunk, num_gt: 3 });
    assert!(close(pa.map_or(0.0, |p| p.scale_score), 1.0 / (2.0 + 1e-9), 1e-12));
    assert!(pa_ppds(&PpdsInput { gt_torso: &q[..1], pred_torso: &p[..1], num_gt: 1 }).is_none());
    assert!(close(redundancy_penalty(120, 100), 0.18, 1e-12));
    assert_eq!(redundancy_penalty(100, 100), 0.0);
    assert_eq!(redundancy_penalty(500, 100), 1.0);
    assert_eq!((redundancy_penalty(0, 0), redundancy_penalty(3, 0)), (0.0, 1.0));
}

// ---- §1.1 person association ---------------------------------------------------------------

#[test]
fn greedy_2d_match_worked_example() {
    let gt0 = vec![[100.0, 100.0], [120.0, 200.0], [140.0, 300.0]];
    let gt1 = vec![[400.0, 100.0], [420.0, 200.0], [440.0, 300.0]];
    let p0: Vec<[f64; 2]> = gt1.iter().map(|q| [q[0] + 5.0, q[1] + 5.0]).collect();
    let p1 = vec![[102.0, 98.0], [118.0, 201.0], [141.0, 302.0]];
    let p2 = vec![[900.0, 900.0], [910.0, 950.0], [920.0, 990.0]];
    let (pred, gt) = (vec![p0, p1, p2], vec![gt0, gt1]);
    let valid = vec![vec![true; 3]; 2];
    let m = match_greedy_2d(&Greedy2dInput {
        pred: &pred,
        gt: &gt,
        gt_valid: &valid,
        iou_threshold: 0.05,
    });
    let mut pairs = m.matches.clone();
    pairs.sort_unstable();
    assert_eq!(pairs, vec![(0, 1), (1, 0)]);
    assert_eq!((m.false_positives, m.misses), (vec![2], vec![]));
    // No predictions: every GT is a miss. A far prediction alone fails the IoU test.
    let none = match_greedy_2d(&Greedy2dInput {
        pred: &[],
        gt: &gt,
        gt_valid: &valid,
        iou_threshold: 0.05,
    });
    assert_eq!(none.misses, vec![0, 1]);
    let far = match_greedy_2d(&Greedy2dInput {
        pred: &pred[2..],
        gt: &gt,
        gt_valid: &valid,
        iou_threshold: 0.05,
    });
    assert_eq!((far.matches.len(), far.false_positives, far.misses), (0, vec![0], vec![0, 1]));
}

#[test]
fn crmh_argmin_lets_two_gts_share_a_prediction() {
    let base = skeleton(17, 31);
    let gt = AnnotatedPoses::all_visible(Poses::from_people(&[
        offset(&base, [0.0, 0.0, 0.0]),
        offset(&base, [0.0, 0.01, 0.0]),
    ]));
    let far: Vec<[f64; 3]> =
        base.iter().enumerate().map(|(k, q)| [q[0] + k as f64, q[1], q[2]]).collect();
    let pred = Poses::from_people(&[far, base.clone()]);
    let m = match_argmin_3d(&pred, &gt, Root::H36M_PELVIS);
    assert_eq!(m.assignment, vec![Some(1), Some(1)]);
    assert_eq!(m.mismatches, 1);
    let empty = match_argmin_3d(&Poses::new(17, vec![]), &gt, Root::H36M_PELVIS);
    assert_eq!((empty.assignment, empty.mismatches), (vec![None, None], 0));
}

#[test]
fn oks_greedy_drops_colliding_gt() {
    // GT0 and GT1 both prefer P0; GT1 is closer, so GT0 is dropped (no second-best retry).
    let oks = vec![vec![0.8, 0.7], vec![0.9, 0.1], vec![0.0, 0.0]];
    let m = match_oks_greedy(&oks, 2);
    assert_eq!(m.matches, vec![(0, 1)]);
    assert_eq!((m.false_positives, m.misses), (vec![1], vec![0, 2]));
}

#[test]
fn degenerate_procrustes_source_is_finite() {
    // All predicted joints at one point: the fit collapses them onto the GT centroid (scale 0),
    // a finite, defined error instead of the official 0/0.
    let gt = skeleton(14, 17);
    let centroid: [f64; 3] = std::array::from_fn(|c| gt.iter().map(|p| p[c]).sum::<f64>() / 14.0);
    let expected = gt
        .iter()
        .map(|p| (0..3).map(|c| (p[c] - centroid[c]).powi(2)).sum::<f64>().sqrt())
        .sum::<f64>()
        / 14.0
        * 1000.0;
    let (p, g) =
        (Poses::new(14, vec![[0.5; 3]; 14]), AnnotatedPoses::all_visible(Poses::new(14, gt)));
    let e = pa_mpjpe(&JointErrorInput { pred: &p, gt: &g, root: Root::None });
    assert!(e.non_finite.is_empty());
    assert!(close(e.values[0], expected, 1e-9), "{e:?} vs {expected}");
}
