//! Issue 18: the JTA, GigaCrowd and Panoptic protocols where they used to depart from their
//! definitions, on hand-made frames whose expected values are worked out in the comments.

use grouprec_data::annotation::JointLayout;
use grouprec_smpl::joints::{HALPE_TO_JTA_14, JTA_22_TO_JTA_14};

use crate::protocol::{F1GroundTruth, FewMatches, MetricKind, PaFit, PcodDepth, Preset};
use crate::{
    Association, EvalFrame, EvalSkeleton, FrameKey, GtPerson, PredPerson, ProtocolConfig, Report,
    RunInfo, evaluate,
};

fn close(a: Option<f64>, b: f64, tol: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= tol)
}

fn run(frames: &[EvalFrame], protocol: &ProtocolConfig) -> Report {
    evaluate(frames, protocol, RunInfo::default()).expect("evaluate")
}

fn key(frame: &str) -> FrameKey {
    FrameKey { dataset: "t".into(), sequence: "s".into(), frame: frame.into() }
}

/// JTA-22 joint `k` at `(0.1·k, 0, 5)` m with 2D position `(500, 500)` unless `at` says
/// otherwise.
fn skeleton(at: &[(usize, [f64; 2])]) -> EvalSkeleton {
    let mut kp = vec![[500.0, 500.0]; 22];
    for &(k, p) in at {
        kp[k] = p;
    }
    EvalSkeleton {
        joints_3d: (0..22).map(|k| [0.1 * k as f64, 0.0, 5.0, 1.0]).collect(),
        keypoints_2d: kp,
    }
}

/// A Halpe-26 prediction whose 14 JTA joints are the skeleton's, camera frame.
fn jta_oracle(e: &EvalSkeleton, gt_index: Option<usize>) -> PredPerson {
    let mut joints = vec![[0.0; 3]; 26];
    for (&h, &j) in HALPE_TO_JTA_14.iter().zip(&JTA_22_TO_JTA_14) {
        let q = e.joints_3d[j];
        joints[h] = [q[0], q[1], q[2]];
    }
    PredPerson { gt_index, joints, cam_t: [0.0; 3], ..Default::default() }
}

fn jta_gt(e: EvalSkeleton) -> GtPerson {
    // Halpe-26 ground truth as the pkl carries it; F1 must not read it.
    GtPerson { joints: vec![[9.0, 9.0, 9.0, 1.0]; 26], eval_joints: Some(e), ..Default::default() }
}

fn jta_protocol() -> ProtocolConfig {
    ProtocolConfig {
        gt_joints: JointLayout::Halpe26,
        metrics: vec![MetricKind::F1],
        ..ProtocolConfig::preset(Preset::Jta)
    }
}

/// Item 1: F1 compares the JTA evaluation skeleton, kept by the 2D on-screen test (LoCO's by
/// default, GroupRec's as it runs with `compat_grouprec_bounds`).
#[test]
fn fidelity_jta_f1_reads_the_evaluation_skeleton_with_the_2d_test() {
    // JTA_useful = [0, 2, 4, 5, 6, 8, 9, 10, 16, …] = types 0, 1, 2, 3, 4, … Off-default 2D:
    //   joint 0 (type 0) at (−0.5, 500):  LoCO int(−0.5) = 0 → kept;   GroupRec x < 0 → dropped
    //   joint 2 (type 1) at (1920.5, 500): LoCO int = 1920 → kept;     GroupRec x > 1920 → dropped
    //   joint 4 (type 2) at (1920.5, 1085): LoCO y off → dropped;      GroupRec x ≤ 1921 → kept
    //   joint 5 (type 3) at (100, −50):    LoCO y off → dropped;       GroupRec kept (no y test)
    //   joint 6 (type 4) at (1921.5, 1085): LoCO int = 1921 → dropped; GroupRec x > 1921 → dropped
    let e = skeleton(&[
        (0, [-0.5, 500.0]),
        (2, [1920.5, 500.0]),
        (4, [1920.5, 1085.0]),
        (5, [100.0, -50.0]),
        (6, [1921.5, 1085.0]),
    ]);
    // The prediction is exact except types 0 and 1, which are 10 m away (never match).
    let mut pred = jta_oracle(&e, Some(0));
    pred.joints[HALPE_TO_JTA_14[0]][0] += 10.0;
    pred.joints[HALPE_TO_JTA_14[1]][0] += 10.0;
    let frame = EvalFrame { key: key("0"), gt: vec![jta_gt(e)], pred: vec![pred] };
    // LoCO: GT = 14 − {types 2, 3, 4} = 11 joints; TP = 11 − {types 0, 1} = 9, FN 2, FP 5
    // ⇒ F1 = 2·9 / (18 + 2 + 5) = 18/25 = 72 % at every threshold.
    let r = run(std::slice::from_ref(&frame), &jta_protocol());
    for t in ["f1@0.4", "f1@0.8", "f1@1.2"] {
        assert!(close(r.value(t), 72.0, 1e-9), "{t}: {:?}", r.value(t));
    }
    assert!(r.to_markdown().contains("LoCO's 0 ≤ int(x) ≤ 1920"), "{}", r.to_markdown());
    // GroupRec as it runs: GT = 14 − {types 0, 1, 4} = 11; TP 11, FN 0, FP 3 (types 0, 1, 4)
    // ⇒ F1 = 22/25 = 88 %.
    let compat = ProtocolConfig { compat_grouprec_bounds: true, ..jta_protocol() };
    let r = run(std::slice::from_ref(&frame), &compat);
    assert!(close(r.value("f1@0.8"), 88.0, 1e-9), "{:?}", r.value("f1@0.8"));
    assert!(r.choices.iter().any(|c| c.contains("compat_grouprec_bounds = true")));
    // Halpe-26 ground truth without an evaluation skeleton is an error naming the frame …
    let mut bare = frame.clone();
    bare.gt[0].eval_joints = None;
    let err = evaluate(&[bare.clone()], &jta_protocol(), RunInfo::default()).expect_err("no eval");
    assert!(err.to_string().contains("t/s/0") && err.to_string().contains("JTA_joints_3d"));
    // … unless the layout's joints are asked for: all 14 Halpe joints at (9, 9, 9), conf 1,
    // nowhere near a prediction ⇒ TP 0 ⇒ F1 0.
    let layout = ProtocolConfig { f1_ground_truth: F1GroundTruth::GtJoints, ..jta_protocol() };
    assert_eq!(run(&[bare], &layout).value("f1@1.2"), Some(0.0));
}

/// Item 2: a non-finite prediction stays in the predicted set: its joints are false positives
/// in F1, and it is one of RP's P.
#[test]
fn fidelity_non_finite_predictions_count_in_f1_and_rp() {
    let e = skeleton(&[]);
    let mut bad = jta_oracle(&e, None);
    bad.cam_t = [f64::NAN; 3];
    let frame = EvalFrame {
        key: key("0"),
        gt: vec![jta_gt(e.clone())],
        pred: vec![jta_oracle(&e, Some(0)), bad],
    };
    // GT 14 on screen; the exact prediction gives TP 14, the NaN one 14 FP
    // ⇒ F1 = 28 / (28 + 0 + 14) = 2/3.
    let r = run(std::slice::from_ref(&frame), &jta_protocol());
    assert!(close(r.value("f1@0.4"), 200.0 / 3.0, 1e-9), "{:?}", r.value("f1@0.4"));
    assert_eq!((r.counts.non_finite_predictions, r.non_finite.len()), (1, 1));
    // RP with P = 2 (the NaN one included), G = 1: clip(2/1 − 1.02, 0, 1) = 0.98 (the GT
    // person needs keypoints to be one of RP's G).
    let rp = ProtocolConfig { metrics: vec![MetricKind::Rp], ..jta_protocol() };
    let mut frame = frame;
    frame.gt[0].keypoints_2d = vec![[500.0, 500.0, 1.0]; 26];
    assert!(close(run(&[frame], &rp).value("rp"), 0.98, 1e-12));
}

/// A GigaCrowd person: torso `t` (camera frame), hvip `h`, COCO keypoints around `(x, 100)`.
fn crowd_gt(t: [f64; 3], hvip: Option<[f64; 3]>, x: f64, keypoints: bool) -> GtPerson {
    let conf = if keypoints { 1.0 } else { 0.0 };
    GtPerson {
        joints: vec![[0.0; 4]; 26],
        keypoints_2d: (0..26).map(|k| [x + k as f64, 100.0 + 3.0 * k as f64, conf]).collect(),
        bbox: [x, 100.0, x + 26.0, 180.0],
        torso: Some(t),
        hvip_3d: hvip,
        ..Default::default()
    }
}

/// The oracle of a crowd person: torso at `t` (an all-zero skeleton translated), its keypoints.
fn crowd_pred(g: &GtPerson, gt_index: usize, t: [f64; 3]) -> PredPerson {
    PredPerson {
        gt_index: Some(gt_index),
        joints: vec![[0.0; 3]; 26],
        cam_t: t,
        keypoints_2d: Some(g.keypoints_2d.iter().map(|k| [k[0], k[1]]).collect()),
        ..Default::default()
    }
}

fn giga(metrics: &[MetricKind]) -> ProtocolConfig {
    ProtocolConfig { metrics: metrics.to_vec(), ..ProtocolConfig::preset(Preset::Gigacrowd) }
}

/// Item 3: the GigaCrowd PCOD orders people by the GT hvip3d depth (torso z as an option).
#[test]
fn fidelity_gigacrowd_pcod_compares_hvip_depth() {
    // Torsos at z 10 and 12, but hvips at z 12 and 10 (the ground points reverse the order);
    // the prediction puts its torsos at the GT torsos.
    let a = crowd_gt([0.0, 0.0, 10.0], Some([0.0, 1.0, 12.0]), 100.0, true);
    let b = crowd_gt([1.0, 0.0, 12.0], Some([1.0, 1.0, 10.0]), 400.0, true);
    let pred = vec![crowd_pred(&a, 0, [0.0, 0.0, 10.0]), crowd_pred(&b, 1, [1.0, 0.0, 12.0])];
    let frame = EvalFrame { key: key("0"), gt: vec![a, b], pred };
    // One pair: Δz_gt = 10 − 12 (hvip) = −2, Δz_pred = +2 ⇒ wrong ⇒ 0 %; by torso z: +2 / +2
    // ⇒ 100 %.
    let p = giga(&[MetricKind::PcodGigacrowd]);
    let r = run(std::slice::from_ref(&frame), &p);
    assert_eq!(r.value("pcod_gigacrowd"), Some(0.0));
    assert!(r.choices.iter().any(|c| c.contains("pcod_depth = hvip")));
    let torso = ProtocolConfig { pcod_depth: PcodDepth::Torso, ..p.clone() };
    assert!(close(run(std::slice::from_ref(&frame), &torso).value("pcod_gigacrowd"), 100.0, 1e-9));
    // A person without hvip3d takes its torso centre projected onto the ground plane: b's
    // torso (1, 0, 12) onto z = 9 is at depth 9 ⇒ Δz_gt = 9 − 12 < 0 against Δz_pred = +2
    // ⇒ wrong ⇒ 0 %; onto z = 14 ⇒ Δz_gt = +2 ⇒ 100 %. Counted either way.
    let mut missing = frame;
    missing.gt[1].hvip_3d = None;
    let onto = |d: f64| {
        let mut f = missing.clone();
        f.gt[1].ground_plane = Some([0.0, 0.0, 1.0, -d]);
        run(&[f], &p)
    };
    let (low, high) = (onto(9.0), onto(14.0));
    assert_eq!(low.value("pcod_gigacrowd"), Some(0.0));
    assert!(close(high.value("pcod_gigacrowd"), 100.0, 1e-9), "{high:?}");
    assert_eq!((high.counts.gt_depth_from_ground_plane, high.counts.gt_without_depth), (1, 0));
    assert!(high.choices.iter().any(|c| c.contains("projected orthogonally onto the ground")));
    // Without a ground plane there is no depth: b leaves PCOD's M and G, leaving one person
    // (fewer than two matches ⇒ 0 by default), counted, and the note names the fix.
    let r = run(&[missing], &p);
    assert_eq!((r.value("pcod_gigacrowd"), r.counts.gt_without_depth), (Some(0.0), 1));
    assert!(r.notes.iter().any(|n| n.contains("pcod_depth")), "{:?}", r.notes);
}

/// Items 4 and 7: a frame with fewer than two matches scores 0 in every positive metric (or
/// leaves the pairwise means); SS and Score are reported.
#[test]
fn fidelity_few_matches_score_zero_and_ss_score_are_reported() {
    // Frame 0: two people predicted exactly, plus one false positive: PA-PPDS = SS = PCOD =
    // OKS = 100 %, RP = clip(3/2 − 1.02) = 0.48, Score = 0.3 + 0.2 + 0.1 + 0.4 − 0.5·0.48
    // = 0.76. Frame 1: one person predicted exactly: RP 0.
    let a = crowd_gt([0.0, 0.0, 10.0], Some([0.0, 1.0, 10.0]), 100.0, true);
    let b = crowd_gt([1.0, 0.0, 12.0], Some([1.0, 1.0, 12.0]), 400.0, true);
    let mut fp = crowd_pred(&a, 0, [5.0, 0.0, 20.0]);
    fp.gt_index = None;
    let two = EvalFrame {
        key: key("0"),
        pred: vec![crowd_pred(&a, 0, [0.0, 0.0, 10.0]), crowd_pred(&b, 1, [1.0, 0.0, 12.0]), fp],
        gt: vec![a.clone(), b],
    };
    let one =
        EvalFrame { key: key("1"), pred: vec![crowd_pred(&a, 0, [0.0, 0.0, 10.0])], gt: vec![a] };
    let frames = [two, one];
    let mut p = ProtocolConfig::preset(Preset::Gigacrowd);
    p.association = Association::GtBoxes;
    // Zero (default): frame 1 scores 0 in the pairwise metrics ⇒ means (100 + 0)/2 = 50 for
    // PA-PPDS, SS and PCOD; its one exact match scores OKS 1 × 1/1 ⇒ OKS 100; Score (76 +
    // 0.4·100)/2 = 58; RP (0.48 + 0)/2 = 0.24.
    let r = run(&frames, &p);
    for k in ["pa_ppds", "ss", "pcod_gigacrowd"] {
        assert!(close(r.value(k), 50.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    assert!(close(r.value("oks"), 100.0, 1e-9), "{:?}", r.value("oks"));
    assert!(close(r.value("score"), 58.0, 1e-9), "{:?}", r.value("score"));
    assert!(close(r.value("rp"), 0.24, 1e-12), "{:?}", r.value("rp"));
    assert_eq!(r.counts.frames_few_matches, 1);
    let md = r.to_markdown();
    assert!(
        md.contains("| set | PA-PPDS (%)↑ | OKS (%)↑ | PCOD (%)↑ | RP↓ | SS (%)↑ | Score (%)↑ |"),
        "{md}"
    );
    assert!(md.contains("few_matches = zero") && md.contains("pa_fit = rms_ratio"), "{md}");
    assert!(md.contains("mean of the per-frame values"), "{md}");
    // Exclude: frame 1 leaves PA-PPDS, SS, PCOD and Score (100, 100, 100, 76 from frame 0);
    // its OKS is computed (1 × 1/1 = 100) ⇒ OKS mean 100.
    let ex = ProtocolConfig { few_matches: FewMatches::Exclude, ..p };
    let r = run(&frames, &ex);
    for k in ["pa_ppds", "ss", "pcod_gigacrowd", "oks"] {
        assert!(close(r.value(k), 100.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    assert!(close(r.value("score"), 76.0, 1e-9), "{:?}", r.value("score"));
    let count =
        |k: &str| r.overall().and_then(|c| c.values.iter().find(|v| v.key == k)).map(|v| v.count);
    assert_eq!((count("pa_ppds"), count("oks")), (Some(1), Some(2)));
}

/// Item 5: PA-PPDS fits the reproduction's RMS-ratio scale by default.
#[test]
fn fidelity_pa_ppds_scale_fit_is_named_and_changes_the_value() {
    // Datasets doc §1.3's PPDS example, aligned. PPDS only sees pairwise distances and a
    // similarity scales them all by a, so PA-PPDS = mean max(0, 1 − |a·d_pred − d_gt|/d_gt):
    //   d_gt = (1, 2, √5) for pairs (01, 02, 12); d_pred = (1.2, 1, √2.44).
    //   RMS ratio: Σ‖Q − Q̄‖² = 10/3, Σ‖P − P̄‖² = 122/75 ⇒ a = √(250/122) = √(125/61)
    //   = 1.4314958; a·√2.44 = √5 exactly; scores (1 − |1.2a − 1|, 1 − |a − 2|/2, 1)
    //   = (0.2822050, 0.7157479, 1) ⇒ 0.6659843; SS = 1/(a + 1e-9) = 0.6985700.
    let q = [[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 0.0, 12.0]];
    let p = [[0.0, 0.0, 10.0], [1.2, 0.0, 10.0], [0.0, 0.0, 11.0]];
    let frame = EvalFrame {
        key: key("0"),
        gt: q
            .iter()
            .enumerate()
            .map(|(k, &t)| crowd_gt(t, Some(t), 100.0 * k as f64, true))
            .collect(),
        pred: vec![],
    };
    let frame = EvalFrame {
        pred: p.iter().enumerate().map(|(k, &t)| crowd_pred(&frame.gt[k], k, t)).collect(),
        ..frame
    };
    let mut proto = giga(&[MetricKind::PaPpds, MetricKind::Ss]);
    proto.association = Association::GtBoxes;
    let r = run(std::slice::from_ref(&frame), &proto);
    let a = (125.0f64 / 61.0).sqrt();
    let expected = (4.0 - 1.2 * a - (a - 2.0).abs() / 2.0) / 3.0;
    assert!(close(Some(expected), 0.6659843, 1e-7));
    assert!(close(r.value("pa_ppds"), 100.0 * expected, 1e-9), "{:?}", r.value("pa_ppds"));
    assert!(close(r.value("ss"), 100.0 / (a + 1e-9), 1e-9), "{:?}", r.value("ss"));
    // Least squares: a = tr(RK)/Σ‖P − P̄‖² = (σ₁ + σ₂)/(122/75) = 1.3424868 (σ = 1.7181658,
    // 0.4656128, the singular values of K = Σ (P − P̄)(Q − Q̄)ᵀ) ⇒ scores (0.3890158,
    // 0.6712434, 0.9378210) ⇒ 0.6660267.
    let ls = ProtocolConfig { pa_fit: PaFit::LeastSquares, ..proto };
    let r = run(std::slice::from_ref(&frame), &ls);
    assert!(close(r.value("pa_ppds"), 66.60267, 1e-5), "{:?}", r.value("pa_ppds"));
    assert!(r.to_markdown().contains("pa_fit = least_squares"));
}

/// Item 9: people without keypoints are left out of OKS and never OKS-associated.
#[test]
fn fidelity_people_without_keypoints_are_left_out_of_oks() {
    // Two people with keypoints predicted exactly, a third without keypoints whose prediction
    // sits on its (zero-conf) keypoints. OKS-greedy: the third GT has no OKS row ⇒ a miss;
    // its prediction, made from a box the metrics leave out, is not associated.
    let a = crowd_gt([0.0, 0.0, 10.0], Some([0.0, 1.0, 10.0]), 100.0, true);
    let b = crowd_gt([1.0, 0.0, 12.0], Some([1.0, 1.0, 12.0]), 400.0, true);
    let c = crowd_gt([2.0, 0.0, 14.0], Some([2.0, 1.0, 14.0]), 700.0, false);
    let pred = vec![
        crowd_pred(&a, 0, [0.0, 0.0, 10.0]),
        crowd_pred(&b, 1, [1.0, 0.0, 12.0]),
        crowd_pred(&c, 2, [2.0, 0.0, 14.0]),
    ];
    let frame = EvalFrame { key: key("0"), gt: vec![a, b, c], pred };
    let p = giga(&[MetricKind::Oks, MetricKind::PaPpds]);
    let r = run(std::slice::from_ref(&frame), &p);
    assert_eq!((r.counts.matched, r.counts.unmatched_gt, r.counts.gt_without_keypoints), (2, 1, 1));
    assert_eq!((r.counts.unscored_predictions, r.counts.false_positives), (1, 0));
    // OKS: mean 1 over the two matched × 2 matched / 2 people with keypoints = 100 %;
    // PA-PPDS: the person without keypoints is out of its G as well ⇒ 1 × 2/2 = 100 %.
    assert!(close(r.value("oks"), 100.0, 1e-9), "{:?}", r.value("oks"));
    assert!(close(r.value("pa_ppds"), 100.0, 1e-9), "{:?}", r.value("pa_ppds"));
    assert!(r.notes.iter().any(|n| n.contains("without keypoints are left out of every")));
    // GT boxes: all three matched, OKS still over the two with keypoints ⇒ 100 %.
    let boxes = ProtocolConfig { association: Association::GtBoxes, ..p };
    assert!(close(run(&[frame], &boxes).value("oks"), 100.0, 1e-9));
}

// The GigaCrowd G of each metric, its torso and depth sources, OKS at one match, the ε of the
// OKS association, and JTA's compat frames.

/// Ten people 1 m apart, predicted exactly (torso at the GT torso, keypoints copied), hvip
/// depths in the order of the torsos.
fn crowd_row(n: usize) -> EvalFrame {
    let gt: Vec<GtPerson> = (0..n)
        .map(|k| {
            let (x, z) = (k as f64, 10.0 + 0.5 * k as f64);
            crowd_gt([x, 0.0, z], Some([x, 1.0, z]), 100.0 * k as f64, true)
        })
        .collect();
    let pred =
        gt.iter().enumerate().map(|(k, g)| crowd_pred(g, k, g.torso.unwrap_or_default())).collect();
    EvalFrame { key: key("0"), gt, pred }
}

fn all_giga() -> ProtocolConfig {
    giga(&[
        MetricKind::Ppds,
        MetricKind::PaPpds,
        MetricKind::Oks,
        MetricKind::PcodGigacrowd,
        MetricKind::Rp,
        MetricKind::Ss,
        MetricKind::Score,
    ])
}

/// A GigaCrowd person without `torso_center` has no torso: its joints are zeros with conf 0
/// (2D-only), whose mean would be the camera centre.
#[test]
fn crowd_person_without_torso_centre_leaves_the_torso_metrics() {
    let mut frame = crowd_row(10);
    frame.gt[9].torso = None;
    // The other nine keep every pair exact: PPDS = PA-PPDS = SS = 100 on G = M = 9; OKS and
    // PCOD (hvip depths) score all ten; Score 100, RP 0.
    let r = run(std::slice::from_ref(&frame), &all_giga());
    for k in ["ppds", "pa_ppds", "ss", "oks", "pcod_gigacrowd", "score"] {
        assert!(close(r.value(k), 100.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    assert_eq!(r.value("rp"), Some(0.0));
    assert_eq!(r.counts.gt_without_torso, 1);
    assert!(r.notes.iter().any(|n| n.contains("without a torso centre")), "{:?}", r.notes);
    assert!(r.choices.iter().any(|c| c.contains("no fallback to zero joints")));
    // Joints with conf 1 are a torso: the layout's shoulders and hips, absolute.
    let mut joints = frame.clone();
    joints.gt[9].joints = vec![[0.0, 0.0, 0.0, 1.0]; 26];
    for k in [5, 6, 11, 12] {
        joints.gt[9].joints[k] = [9.0, 0.0, 14.5, 1.0];
    }
    let r = run(&[joints], &all_giga());
    assert!(close(r.value("ppds"), 100.0, 1e-9) && r.counts.gt_without_torso == 0, "{r:?}");
}

/// People without keypoints are out of G of every GigaCrowd metric, RP included, and the
/// predictions made from their boxes out of P.
#[test]
fn crowd_people_without_keypoints_leave_every_metric_and_rp() {
    // a, b with keypoints, c, d without, all four predicted from their boxes, and one false
    // positive detection far away. G = 2 (a, b), M = 2, P = 3 (a's, b's, the detection):
    // PA-PPDS = SS = PCOD = OKS = 100, RP = clip(3/2 − 1.02) = 0.48, Score = 1 − 0.24 = 76.
    let mut frame = crowd_row(4);
    for g in &mut frame.gt[2..] {
        g.keypoints_2d.iter_mut().for_each(|k| k[2] = 0.0);
    }
    let mut fp = crowd_pred(&crowd_gt([5.0, 0.0, 20.0], None, 5000.0, true), 0, [5.0, 0.0, 20.0]);
    fp.gt_index = None;
    frame.pred.push(fp);
    let r = run(std::slice::from_ref(&frame), &all_giga());
    for k in ["ppds", "pa_ppds", "ss", "oks", "pcod_gigacrowd"] {
        assert!(close(r.value(k), 100.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    assert!(close(r.value("rp"), 0.48, 1e-12), "{:?}", r.value("rp"));
    assert!(close(r.value("score"), 76.0, 1e-9), "{:?}", r.value("score"));
    assert_eq!((r.counts.gt_without_keypoints, r.counts.unscored_predictions), (2, 2));
    // The same under GT boxes: c's and d's pairs are out of every metric.
    let boxes = ProtocolConfig { association: Association::GtBoxes, ..all_giga() };
    let b = run(&[frame], &boxes);
    assert!(close(b.value("pa_ppds"), 100.0, 1e-9) && close(b.value("rp"), 0.48, 1e-12), "{b:?}");
}

/// OKS is the mean over the matched pairs × M/G whatever `few_matches` says: one exact match
/// of three people scores 1/3.
#[test]
fn crowd_oks_scores_a_single_match() {
    let mut frame = crowd_row(3);
    frame.pred.truncate(1);
    for few in [FewMatches::Zero, FewMatches::Exclude] {
        let p = ProtocolConfig { few_matches: few, ..all_giga() };
        let r = run(std::slice::from_ref(&frame), &p);
        assert!(close(r.value("oks"), 100.0 / 3.0, 1e-9), "{few:?}: {:?}", r.value("oks"));
        // Zero: PA-PPDS = SS = PCOD = 0, RP 0 (P = 1 < G) ⇒ Score = 0.4 · 1/3.
        if few == FewMatches::Zero {
            assert!(close(r.value("score"), 40.0 / 3.0, 1e-9), "{:?}", r.value("score"));
        } else {
            assert_eq!(r.value("score"), None);
        }
    }
    // No match at all: 0.
    frame.pred.clear();
    assert_eq!(run(&[frame], &all_giga()).value("oks"), Some(0.0));
}

/// The OKS association divides by the GT area floored at ε, the reported OKS by that + ε
/// (the reproduction adds ε in the reported value only).
#[test]
fn crowd_oks_association_floors_the_area_and_the_reported_value_adds_eps() {
    // Frame "match": one prediction P with every keypoint at (0, 0) but the nose at (0, d),
    // d² = (2σ)²·2ε (σ = 0.026). GT 1: all keypoints at (0, 0), zero area ⇒ association
    // e = d²/(2σ)²/ε/2 = 1 ⇒ OKS (16 + e⁻¹)/17 = 0.962816; with + ε it would be
    // (16 + e^−½)/17 = 0.976855. GT 2: the nose at (δ, 0), area 10 000, δ² = 0.75·(2σ)²·2·10⁴
    // ⇒ OKS ≈ (16 + e^−0.75)/17 = 0.968963, between the two: floored, GT 2 takes P (GT 1's
    // collision drops it); reported = GT 2's OKS × 1/2.
    let eps = f64::EPSILON;
    let s2 = (2.0f64 * 0.026).powi(2);
    let d = (s2 * 2.0 * eps).sqrt();
    let delta = (0.75 * s2 * 2.0 * 1e4).sqrt();
    let person = |nose: [f64; 2], bbox: [f64; 4]| {
        let mut kp = vec![[0.0, 0.0, 1.0]; 26];
        kp[0] = [nose[0], nose[1], 1.0];
        GtPerson {
            joints: vec![[0.0; 4]; 26],
            keypoints_2d: kp,
            bbox,
            torso: Some([0.0, 0.0, 10.0]),
            hvip_3d: Some([0.0, 1.0, 10.0]),
            ..Default::default()
        }
    };
    let gt1 = person([0.0, 0.0], [0.0, 0.0, 0.0, 0.0]);
    let gt2 = person([delta, 0.0], [0.0, 0.0, 100.0, 100.0]);
    let mut kp = vec![[0.0, 0.0]; 26];
    kp[0] = [0.0, d];
    let pred = PredPerson {
        gt_index: None,
        joints: vec![[0.0; 3]; 26],
        cam_t: [0.0, 0.0, 10.0],
        keypoints_2d: Some(kp),
        ..Default::default()
    };
    let oks_only = giga(&[MetricKind::Oks]);
    let frame =
        EvalFrame { key: key("match"), gt: vec![gt1.clone(), gt2], pred: vec![pred.clone()] };
    let r = run(&[frame], &oks_only);
    let e2 = (delta * delta + d * d) / s2 / (1e4 + eps) / 2.0;
    let gt2_reported = (16.0 + (-e2).exp()) / 17.0;
    assert!(close(Some(gt2_reported), 0.968_963, 1e-6));
    assert!(close(r.value("oks"), 100.0 * gt2_reported / 2.0, 1e-9), "{:?}", r.value("oks"));
    // Frame "reported": GT 1 alone is matched either way; its reported OKS has the + ε.
    let frame = EvalFrame { key: key("reported"), gt: vec![gt1], pred: vec![pred] };
    let r = run(&[frame], &oks_only);
    let reported = (16.0 + (-0.5f64).exp()) / 17.0;
    assert!(close(r.value("oks"), 100.0 * reported, 1e-9), "{:?}", r.value("oks"));
}

/// GroupRec's `jta()` scores only the frames it has predictions for; LoCO every test frame.
#[test]
fn jta_compat_skips_frames_without_predictions() {
    let e = skeleton(&[]);
    let frames = [
        // Predicted exactly ⇒ 100.
        EvalFrame {
            key: key("a"),
            gt: vec![jta_gt(e.clone())],
            pred: vec![jta_oracle(&e, Some(0))],
        },
        // Annotated, nothing predicted ⇒ 0 under LoCO.
        EvalFrame { key: key("b"), gt: vec![jta_gt(e.clone())], pred: vec![] },
        // No people, no predictions ⇒ 100 under LoCO.
        EvalFrame { key: key("c"), ..Default::default() },
    ];
    let loco = run(&frames, &jta_protocol());
    assert!(close(loco.value("f1@0.4"), 200.0 / 3.0, 1e-9), "{:?}", loco.value("f1@0.4"));
    let compat = ProtocolConfig { compat_grouprec_bounds: true, ..jta_protocol() };
    let r = run(&frames, &compat);
    assert!(close(r.value("f1@0.4"), 100.0, 1e-9), "{:?}", r.value("f1@0.4"));
    let count =
        r.overall().and_then(|c| c.values.iter().find(|v| v.key == "f1@0.4")).map(|v| v.count);
    assert_eq!(count, Some(1));
    assert!(r.choices.iter().any(|c| c.contains("frames without a prediction are not scored")));
}
