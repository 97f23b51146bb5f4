//! The runner on injected predictions whose numbers are analytic, and on model-shaped
//! batches (the model side of `Evaluator`).

use grouprec_data::annotation::JointLayout;
use grouprec_smpl::joints::{HALPE_TO_H36M, HALPE_TO_LSP};

use crate::protocol::{Aggregation, Association, MetricKind, Preset, ProtocolConfig};
use crate::{EvalFrame, FrameKey, GtPerson, PredPerson, Report, RunInfo, evaluate};

fn close(a: Option<f64>, b: f64, tol: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= tol)
}

/// A deterministic Halpe-26 skeleton about a metre tall, body frame.
fn skeleton(seed: u64) -> Vec<[f64; 3]> {
    let mut s = seed.wrapping_add(1);
    let mut next = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    (0..26).map(|_| [next() * 0.6, next() * 1.6, next() * 0.3]).collect()
}

fn key(sequence: &str, frame: &str) -> FrameKey {
    FrameKey { dataset: "t".into(), sequence: sequence.into(), frame: frame.into() }
}

/// Keypoints of a skeleton seen at depth `z` with focal 1000 around `(cx, cy)`, pixels.
fn project(j: &[[f64; 3]], t: [f64; 3]) -> Vec<[f64; 2]> {
    j.iter()
        .map(|p| {
            let z = p[2] + t[2];
            [1000.0 * (p[0] + t[0]) / z + 960.0, 1000.0 * (p[1] + t[1]) / z + 540.0]
        })
        .collect()
}

fn gt_person(sample: usize, joints: &[[f64; 3]], cam_t: [f64; 3]) -> GtPerson {
    let kp = project(joints, cam_t);
    let (x0, x1) = kp.iter().fold((f64::MAX, f64::MIN), |a, k| (a.0.min(k[0]), a.1.max(k[0])));
    let (y0, y1) = kp.iter().fold((f64::MAX, f64::MIN), |a, k| (a.0.min(k[1]), a.1.max(k[1])));
    GtPerson {
        sample,
        joints: joints.iter().map(|p| [p[0], p[1], p[2], 1.0]).collect(),
        cam_t,
        vertices: Some(joints.to_vec()),
        keypoints_2d: kp.iter().map(|k| [k[0], k[1], 1.0]).collect(),
        bbox: [x0, y0, x1, y1],
        torso: None,
        ..Default::default()
    }
}

fn pred_person(gt_index: Option<usize>, joints: &[[f64; 3]], cam_t: [f64; 3]) -> PredPerson {
    PredPerson {
        gt_index,
        joints: joints.to_vec(),
        cam_t,
        h36m: Some(HALPE_TO_H36M.iter().map(|&k| joints[k]).collect()),
        vertices: Some(joints.to_vec()),
        keypoints_2d: Some(project(joints, cam_t)),
    }
}

fn shifted(j: &[[f64; 3]], d: [f64; 3]) -> Vec<[f64; 3]> {
    j.iter().map(|p| [p[0] + d[0], p[1] + d[1], p[2] + d[2]]).collect()
}

fn run(frames: &[EvalFrame], protocol: &ProtocolConfig) -> Report {
    evaluate(frames, protocol, RunInfo::default()).expect("evaluate")
}

#[test]
fn runner_perfect_prediction_is_zero_error_and_full_scores() {
    let frames: Vec<EvalFrame> = (0..3)
        .map(|f| {
            let people: Vec<Vec<[f64; 3]>> = (0..2).map(|k| skeleton(f * 10 + k)).collect();
            let t = |k: u64| [k as f64 - 0.5, 0.0, 5.0 + k as f64];
            EvalFrame {
                key: key("s", &f.to_string()),
                gt: (0..2).map(|k| gt_person(f as usize, &people[k], t(k as u64))).collect(),
                pred: (0..2).map(|k| pred_person(Some(k), &people[k], t(k as u64))).collect(),
            }
        })
        .collect();
    let r = run(&frames, &ProtocolConfig::preset(Preset::Synthetic));
    for k in ["mpjpe_lsp", "pa_mpjpe_lsp", "pve"] {
        assert!(close(r.value(k), 0.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    assert_eq!(
        (r.counts.frames, r.counts.samples, r.counts.gt_people, r.counts.matched),
        (3, 3, 6, 6)
    );
    // JTA on Halpe-26 ground truth in the body frame: 3DPCK and every F1 are 100 %.
    let jta = ProtocolConfig {
        gt_joints: JointLayout::Halpe26,
        gt_frame: crate::GtFrame::Body,
        f1_ground_truth: crate::F1GroundTruth::GtJoints,
        ..ProtocolConfig::preset(Preset::Jta)
    };
    let r = run(&frames, &jta);
    for k in ["pck", "f1@0.4", "f1@0.8", "f1@1.2"] {
        assert!(close(r.value(k), 100.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    // GigaCrowd (torso depth: these people have no hvip3d): PA-PPDS, SS, OKS, PCOD and Score
    // 100 %, RP 0.
    let gc = ProtocolConfig {
        pcod_depth: crate::PcodDepth::Torso,
        ..ProtocolConfig::preset(Preset::Gigacrowd)
    };
    let r = run(&frames, &gc);
    for k in ["pa_ppds", "ss", "oks", "pcod_gigacrowd", "score"] {
        assert!(close(r.value(k), 100.0, 1e-9), "{k}: {:?}", r.value(k));
    }
    assert_eq!(r.value("rp"), Some(0.0));
    assert_eq!(r.counts.unmatched_gt, 0);
}

#[test]
fn runner_known_offsets_give_the_analytic_errors() {
    let gt = skeleton(3);
    let mut moved = gt.clone();
    moved[HALPE_TO_LSP[0]][1] += 0.14; // one LSP joint by 14 cm ⇒ 140/14 = 10 mm
    let mut pred = pred_person(Some(0), &moved, [0.0, 0.0, 5.0]);
    // The mesh shifted by 1 cm while its hips stay: PVE (hip-aligned) = 10 mm.
    pred.vertices = Some(shifted(&moved, [0.01, 0.0, 0.0]));
    let mut g = gt_person(0, &gt, [0.0, 0.0, 5.0]);
    g.vertices = Some(moved.clone());
    let frame = EvalFrame { key: key("s", "0"), gt: vec![g], pred: vec![pred] };
    let r = run(&[frame], &ProtocolConfig::preset(Preset::Synthetic));
    assert!(close(r.value("mpjpe_lsp"), 10.0, 1e-9), "{:?}", r.value("mpjpe_lsp"));
    assert!(close(r.value("pve"), 10.0, 1e-9), "{:?}", r.value("pve"));
    // Procrustes spreads the error but cannot raise its RMS: mean ≤ √(0.14² / 14) m.
    let bound = 140.0 / 14f64.sqrt();
    assert!(r.value("pa_mpjpe_lsp").is_some_and(|v| v > 0.0 && v <= bound), "{r:?}");
}

#[test]
fn runner_mean_of_batch_means_rebatches_samples_in_order() {
    // Five samples of one person each with MPJPE 10, 20, 30, 40, 50 mm (one joint moved by
    // 14 × that); batch 2 ⇒ batches [10, 20], [30, 40], [50] ⇒ (15 + 35 + 50) / 3.
    let frames: Vec<EvalFrame> = (0..5)
        .map(|s| {
            let gt = skeleton(100 + s as u64);
            let mut moved = gt.clone();
            moved[HALPE_TO_LSP[6]][0] += 0.014 * 10.0 * (s + 1) as f64;
            EvalFrame {
                key: key("s", &s.to_string()),
                gt: vec![gt_person(s, &gt, [0.0, 0.0, 5.0])],
                pred: vec![pred_person(Some(0), &moved, [0.0, 0.0, 5.0])],
            }
        })
        .collect();
    let base = ProtocolConfig {
        metrics: vec![MetricKind::MpjpeLsp],
        batch_size: 2,
        ..ProtocolConfig::preset(Preset::Synthetic)
    };
    let r = run(&frames, &base);
    assert!(
        close(r.value("mpjpe_lsp"), (15.0 + 35.0 + 50.0) / 3.0, 1e-9),
        "{:?}",
        r.value("mpjpe_lsp")
    );
    let per_person = ProtocolConfig { aggregation: Aggregation::PerPersonMean, ..base };
    assert!(close(run(&frames, &per_person).value("mpjpe_lsp"), 30.0, 1e-9));
}

#[test]
fn runner_panoptic_columns_per_sequence() {
    // Hybrid H36M-17 ground truth; sequence columns batch their own samples.
    let make = |seq: &str, s: usize, err_mm: f64| {
        let j = skeleton(s as u64 + 7);
        let h36m: Vec<[f64; 3]> = HALPE_TO_H36M.iter().map(|&k| j[k]).collect();
        let mut pred_h36m = h36m.clone();
        pred_h36m[3][2] += 17.0 * err_mm / 1000.0; // one of 17 joints ⇒ err_mm
        let mut p = pred_person(Some(0), &j, [0.0, 0.0, 4.0]);
        p.h36m = Some(pred_h36m);
        let mut g = gt_person(s, &j, [0.0, 0.0, 4.0]);
        g.joints = h36m.iter().map(|q| [q[0], q[1], q[2], 1.0]).collect();
        EvalFrame { key: key(seq, &s.to_string()), gt: vec![g], pred: vec![p] }
    };
    let frames = vec![
        make("160422_haggling1", 0, 80.0),
        make("160422_haggling1", 1, 100.0),
        make("160422_mafia2", 2, 110.0),
        make("160422_ultimatum1", 3, 120.0),
    ];
    let r = run(&frames, &ProtocolConfig::preset(Preset::PanopticOfficial));
    let col =
        |label: &str| r.columns.iter().find(|c| c.label == label).and_then(|c| c.values[0].value);
    assert!(close(col("Haggling"), 90.0, 1e-9));
    assert!(close(col("Mafia"), 110.0, 1e-9));
    assert!(close(col("Ultimatum"), 120.0, 1e-9));
    assert_eq!(col("Pizza"), None);
    // All four samples fit one batch of 32: Mean = their mean.
    assert!(close(col("Mean"), 102.5, 1e-9));
    let md = r.to_markdown();
    assert!(md.contains("| metric | Haggling | Mafia | Ultimatum | Pizza | Mean |"), "{md}");
    assert!(md.contains("| MPJPE (mm)↓ | 90.00 | 110.00 | 120.00 | n/a | 102.50 |"), "{md}");
}

/// A BEV-style frame: GT0 predicted with 12 of 14 LSP joints off by 50 mm (hips exact and
/// invisible), GT1 far away and not detected, plus a far false positive.
fn bev_frame() -> EvalFrame {
    let base = skeleton(42);
    let mut gt0 = gt_person(0, &base, [0.0, 0.0, 6.0]);
    for &k in &HALPE_TO_LSP[2..4] {
        gt0.joints[k][3] = 0.0;
    }
    let mut pred0 = base.clone();
    for (l, &k) in HALPE_TO_LSP.iter().enumerate() {
        if l != 2 && l != 3 {
            pred0[k][1] += 0.05;
        }
    }
    let gt1 = gt_person(0, &skeleton(43), [3.0, 0.0, 6.0]);
    let far = pred_person(None, &skeleton(44), [-40.0, -40.0, 6.0]);
    EvalFrame {
        key: key("s", "0"),
        gt: vec![gt0, gt1],
        pred: vec![pred_person(None, &pred0, [0.0, 0.0, 6.0]), far],
    }
}

#[test]
fn runner_missing_detection_costs_the_miss_penalty() {
    let frame = bev_frame();
    let protocol = ProtocolConfig {
        gt_joints: JointLayout::Halpe26,
        association: Association::Greedy2d,
        aggregation: Aggregation::PerPersonMean,
        metrics: vec![MetricKind::MpjpeLsp, MetricKind::Pck],
        ..ProtocolConfig::preset(Preset::Synthetic)
    };
    let r = run(&[frame], &protocol);
    // [42.857, 150] ⇒ 96.43 mm (worked example of CRMH's Panoptic protocol).
    assert!(
        close(r.value("mpjpe_lsp"), (600.0 / 14.0 + 150.0) / 2.0, 1e-9),
        "{:?}",
        r.value("mpjpe_lsp")
    );
    assert!(close(r.value("mpjpe_lsp"), 96.43, 5e-3));
    assert_eq!((r.counts.matched, r.counts.unmatched_gt, r.counts.false_positives), (1, 1, 1));
    // 3DPCK: GT0's 12 visible joints are correct (50 mm), GT1's 14 count as wrong.
    assert!(close(r.value("pck"), 100.0 * 12.0 / 26.0, 1e-9), "{:?}", r.value("pck"));
    assert!(r.to_markdown().contains("unmatched GT 1 (miss penalty 150 mm)"));
    // Under GT boxes, a GT person whose prediction is absent is a miss too.
    let mut f = bev_frame();
    f.pred.truncate(1);
    f.pred[0].gt_index = Some(0);
    let gt_boxes = ProtocolConfig { association: Association::GtBoxes, ..protocol.clone() };
    assert!(close(run(&[f], &gt_boxes).value("mpjpe_lsp"), 96.43, 5e-3));
}

#[test]
fn runner_jta_missed_person_in_f1_and_pck() {
    // Two GT people, only the first predicted (perfectly): per frame TP 14, FN 14, FP 0 ⇒
    // F1 = 28 / 42 at every threshold; 3DPCK 14 of 28.
    let a = skeleton(5);
    let b = skeleton(6);
    let frame = EvalFrame {
        key: key("seq_256", "10"),
        gt: vec![gt_person(0, &a, [0.0, 0.0, 8.0]), gt_person(0, &b, [2.0, 0.0, 8.0])],
        pred: vec![pred_person(Some(0), &a, [0.0, 0.0, 8.0])],
    };
    let jta = ProtocolConfig {
        gt_joints: JointLayout::Halpe26,
        gt_frame: crate::GtFrame::Body,
        f1_ground_truth: crate::F1GroundTruth::GtJoints,
        ..ProtocolConfig::preset(Preset::Jta)
    };
    let r = run(&[frame], &jta);
    for t in ["f1@0.4", "f1@0.8", "f1@1.2"] {
        assert!(close(r.value(t), 200.0 / 3.0, 1e-9), "{t}: {:?}", r.value(t));
    }
    assert!(close(r.value("pck"), 50.0, 1e-9));
    let md = r.to_markdown();
    assert!(md.contains("| set | 3DPCK (%)↑ | F1@0.4 (%)↑ | F1@0.8 (%)↑ | F1@1.2 (%)↑ |"), "{md}");
}

#[test]
fn runner_edge_cases_no_people_one_person_nan() {
    let gc = ProtocolConfig::preset(Preset::Gigacrowd);
    // No people at all: every value n/a (RP of an empty frame is 0), counted.
    let empty = EvalFrame { key: key("s", "0"), ..Default::default() };
    let r = run(std::slice::from_ref(&empty), &gc);
    assert_eq!((r.counts.frames, r.counts.frames_without_people), (1, 1));
    assert_eq!((r.value("pa_ppds"), r.value("oks"), r.value("pcod_gigacrowd")), (None, None, None));
    assert_eq!(r.value("rp"), Some(0.0));
    assert!(r.table_markdown().contains("n/a"));
    let synth = run(std::slice::from_ref(&empty), &ProtocolConfig::preset(Preset::Synthetic));
    assert_eq!(synth.value("mpjpe_lsp"), None);
    // One person (fewer than two matches): 0 in PCOD and PA-PPDS by default, OKS from its one
    // exact match (100); with few_matches = exclude PCOD and PA-PPDS are n/a, OKS still 100.
    // (The person has an hvip3d: PCOD scores only people with a ground-truth depth.)
    let j = skeleton(9);
    let one = EvalFrame {
        key: key("s", "1"),
        gt: vec![GtPerson { hvip_3d: Some([0.0, 1.0, 5.0]), ..gt_person(0, &j, [0.0, 0.0, 5.0]) }],
        pred: vec![pred_person(Some(0), &j, [0.0, 0.0, 5.0])],
    };
    let r = run(std::slice::from_ref(&one), &gc);
    assert_eq!((r.value("pcod_gigacrowd"), r.value("pa_ppds")), (Some(0.0), Some(0.0)));
    assert!(close(r.value("oks"), 100.0, 1e-9), "{:?}", r.value("oks"));
    let exclude = ProtocolConfig { few_matches: crate::FewMatches::Exclude, ..gc.clone() };
    let r = run(std::slice::from_ref(&one), &exclude);
    assert_eq!((r.value("pcod_gigacrowd"), r.value("pa_ppds")), (None, None));
    assert!(close(r.value("oks"), 100.0, 1e-9));
    let official_pcod = ProtocolConfig {
        metrics: vec![MetricKind::Pcod],
        ..ProtocolConfig::preset(Preset::Synthetic)
    };
    assert_eq!(run(std::slice::from_ref(&one), &official_pcod).value("pcod"), Some(0.0));
    let official_exclude =
        ProtocolConfig { few_matches: crate::FewMatches::Exclude, ..official_pcod };
    assert_eq!(run(std::slice::from_ref(&one), &official_exclude).value("pcod"), None);
    // A NaN prediction: reported with its frame, GT person and sample; never averaged in.
    let k = skeleton(10);
    let mut bad = pred_person(Some(1), &k, [1.0, 0.0, 5.0]);
    bad.joints[3][0] = f64::NAN;
    let frame = EvalFrame {
        key: key("s", "2"),
        gt: vec![gt_person(7, &j, [0.0, 0.0, 5.0]), gt_person(7, &k, [1.0, 0.0, 5.0])],
        pred: vec![pred_person(Some(0), &j, [0.0, 0.0, 5.0]), bad],
    };
    let r = run(std::slice::from_ref(&frame), &ProtocolConfig::preset(Preset::Synthetic));
    assert_eq!(r.value("mpjpe_lsp"), Some(0.0));
    assert_eq!(r.counts.non_finite_predictions, 1);
    assert_eq!(r.non_finite.len(), 1);
    let e = &r.non_finite[0];
    assert_eq!(
        (e.frame.frame.as_str(), e.prediction, e.gt_index, e.sample),
        ("2", 1, Some(1), Some(7))
    );
    let overall = r.overall().expect("column");
    assert_eq!(overall.values[0].count, 1);
    let md = r.to_markdown();
    assert!(md.contains("t/s/2 prediction 1 (GT person 1), sample 7"), "{md}");
    // Inputs that do not fit the protocol are errors naming the frame.
    let mut wrong = one.clone();
    wrong.gt[0].joints.pop();
    let err = evaluate(&[wrong], &ProtocolConfig::preset(Preset::Synthetic), RunInfo::default())
        .expect_err("25 joints");
    assert!(err.to_string().contains("t/s/1"), "{err}");
}

#[test]
fn runner_report_round_trips_and_writes_atomically() {
    let j = skeleton(1);
    let frame = EvalFrame {
        key: key("s", "0"),
        gt: vec![gt_person(0, &j, [0.0, 0.0, 5.0])],
        pred: vec![pred_person(Some(0), &j, [0.0, 0.0, 5.0])],
    };
    let r = run(&[frame], &ProtocolConfig::preset(Preset::Synthetic));
    let dir = std::env::temp_dir().join(format!("grouprec-eval-report-{}", std::process::id()));
    r.write(&dir).expect("write");
    let back: Report =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("read"))
            .expect("json");
    assert_eq!((&back.protocol, back.counts, back.columns.len()), (&r.protocol, r.counts, 2 - 1));
    assert!(close(back.value("mpjpe_lsp"), 0.0, 1e-12));
    let md = std::fs::read_to_string(dir.join("report.md")).expect("md");
    assert!(md.contains("| set | MPJPE (mm)↓ | PA-MPJPE (mm)↓ | PVE (mm)↓ |"), "{md}");
    assert!(md.contains("RANDOM INITIALISATION"));
    assert!(!dir.join("report.tmp").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

mod model_side {
    use burn::prelude::*;
    use grouprec_data::annotation::JointLayout;
    use grouprec_data::sample::{
        GroupSample, KEYPOINT_NORM, NUM_BETAS, NUM_KEYPOINTS, POSE_DIM, PersonSample, SampleSource,
        collate,
    };
    use grouprec_model::Prediction;
    use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};

    use grouprec_data::annotation::{FrameAnnotation, Joints3d, Keypoints2d, PersonAnnotation};

    use super::close;
    use crate::protocol::{MetricKind, Preset, ProtocolConfig};
    use crate::{EvalModel, Evaluator, ModelOutput, RunInfo, evaluate_batches};

    /// Chunk `chunk` of a frame cut into chunks of two people (a whole frame: chunk 0).
    fn sample(frame: &str, chunk: usize, joints: &[Vec<[f32; 3]>]) -> GroupSample {
        GroupSample {
            source: SampleSource {
                dataset: "synthetic".into(),
                sequence: "s".into(),
                frame: frame.into(),
                chunk,
                first: chunk * 2,
            },
            image: None,
            img_w: 1920.0,
            img_h: 1080.0,
            joints_layout: JointLayout::Halpe26,
            people: joints
                .iter()
                .map(|j| PersonSample {
                    feature: vec![0.0; 4],
                    bbox: [900.0, 400.0, 1000.0, 700.0],
                    center: [950.0, 550.0],
                    scale: 1.5,
                    focal: 2203.0,
                    // Distinct per person, so that the OKS association is unambiguous.
                    keypoints_2d: j.iter().map(|p| [p[0], p[1], 1.0]).collect(),
                    pose: vec![0.0; POSE_DIM],
                    betas: vec![0.0; NUM_BETAS],
                    joints_3d: j.iter().map(|p| [p[0], p[1], p[2], 1.0]).collect(),
                    cam_t: [0.0, 0.0, 6.0],
                    has_smpl: true,
                    has_3d: true,
                    torso: None,
                })
                .collect(),
        }
    }

    /// The prediction a perfect model would give: the GT joints, the zero-pose mesh, the GT
    /// keypoints; `offset` moves the mesh (not the joints).
    fn oracle(
        batch: &grouprec_data::sample::Batch,
        smpl: &Smpl,
        device: &Device,
        offset: f32,
    ) -> Prediction {
        let n = batch.num_people();
        let joints = batch.gather(&batch.gt_joints, NUM_KEYPOINTS * 4);
        let xyz: Vec<f32> = joints.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        let kp = batch.gather(&batch.gt_keypoints_2d, NUM_KEYPOINTS * 3);
        let kp2: Vec<f32> = kp.chunks_exact(3).flat_map(|p| [p[0], p[1]]).collect();
        let out = smpl.forward(SmplInput {
            betas: Tensor::zeros([n, NUM_BETAS], device),
            pose: Pose::AxisAngle(Tensor::zeros([n, POSE_DIM], device)),
            translation: None,
        });
        Prediction {
            pred_pose: Tensor::zeros([n, POSE_DIM], device),
            pred_shape: Tensor::zeros([n, NUM_BETAS], device),
            pred_cam_t: Tensor::<1>::from_floats(
                batch.gather(&batch.gt_cam_t, 3).as_slice(),
                device,
            )
            .reshape([n, 3]),
            pred_rotmat: Tensor::zeros([n, 24, 3, 3], device),
            pred_verts: out.vertices.add_scalar(offset),
            pred_joints: Tensor::<1>::from_floats(xyz.as_slice(), device).reshape([
                n,
                NUM_KEYPOINTS,
                3,
            ]),
            focal_length: Tensor::ones([n], device),
            pred_keypoints_2d: Tensor::<1>::from_floats(kp2.as_slice(), device).reshape([
                n,
                NUM_KEYPOINTS,
                2,
            ]),
        }
    }

    #[test]
    fn runner_over_batches_merges_chunks_and_scores_an_oracle() {
        let device = grouprec_device::flex();
        let body = BodyModel::surrogate();
        let smpl = Smpl::new(&body, &device);
        let skel = |s: u64| -> Vec<[f32; 3]> {
            super::skeleton(s).iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
        };
        // Frame "a" split over two chunks (and two batches), frame "b" in one.
        let samples = [
            sample("a", 0, &[skel(1), skel(2)]),
            sample("a", 1, &[skel(3)]),
            sample("b", 0, &[skel(4)]),
        ];
        let batches =
            vec![collate(&samples[..1], 3).expect("b0"), collate(&samples[1..], 3).expect("b1")];
        let model = EvalModel { body: &body, smpl: &smpl, device: &device };
        let protocol = ProtocolConfig::preset(Preset::Synthetic);
        let r = evaluate_batches(&protocol, model, RunInfo::default(), &batches, |b| {
            Ok(ModelOutput::Smpl(oracle(b, &smpl, &device, 0.0)))
        })
        .expect("evaluate");
        assert_eq!((r.counts.frames, r.counts.samples, r.counts.gt_people), (2, 3, 4));
        for k in ["mpjpe_lsp", "pa_mpjpe_lsp", "pve"] {
            assert!(close(r.value(k), 0.0, 1e-4), "{k}: {:?}", r.value(k));
        }
        // A mesh 2 cm off along every axis (joints exact): PVE = 20·√3 mm, MPJPE still 0.
        let r = evaluate_batches(&protocol, model, RunInfo::default(), &batches, |b| {
            Ok(oracle(b, &smpl, &device, 0.02).into())
        })
        .expect("evaluate");
        assert!(close(r.value("pve"), 20.0 * 3f64.sqrt(), 1e-2), "{:?}", r.value("pve"));
        assert!(close(r.value("mpjpe_lsp"), 0.0, 1e-4));
        // GigaCrowd through the batches: GT keypoints back in pixels ⇒ OKS 100 % on frame "a"
        // (three people) and on frame "b" (its one person, one match) ⇒ mean 100 %.
        let gc = ProtocolConfig {
            metrics: vec![MetricKind::Oks],
            ..ProtocolConfig::preset(Preset::Gigacrowd)
        };
        let r = evaluate_batches(&gc, model, RunInfo::default(), &batches, |b| {
            Ok(oracle(b, &smpl, &device, 0.0).into())
        })
        .expect("evaluate");
        assert!(close(r.value("oks"), 100.0, 1e-6), "{:?}", r.value("oks"));
        assert_eq!(KEYPOINT_NORM, 256.0);
        // The hybrid Panoptic metric needs GT in H36M-17: a Halpe batch is an error, not a panic.
        let err = evaluate_batches(
            &ProtocolConfig::preset(Preset::PanopticOfficial),
            model,
            RunInfo::default(),
            &batches,
            |b| Ok(oracle(b, &smpl, &device, 0.0).into()),
        )
        .expect_err("layout");
        assert!(err.to_string().contains("joints"), "{err}");
    }

    /// A frame annotation whose people carry JTA-22 evaluation skeletons at the absolute
    /// positions the oracle predicts (Halpe joint + the batches' cam_t (0, 0, 6)), every joint
    /// on screen at (500, 500) but those listed in `off`.
    fn annotated(frame: &str, people: &[Vec<[f32; 3]>], off: &[(usize, usize)]) -> FrameAnnotation {
        use grouprec_smpl::joints::{HALPE_TO_JTA_14, JTA_22_TO_JTA_14};
        let person = |(k, j): (usize, &Vec<[f32; 3]>)| {
            let mut points = vec![[0.0; 4]; 22];
            for (&h, &e) in HALPE_TO_JTA_14.iter().zip(&JTA_22_TO_JTA_14) {
                let q = j[h].map(f64::from);
                points[e] = [q[0], q[1], q[2] + 6.0, 1.0];
            }
            let mut kp = vec![[500.0, 500.0, 1.0]; 22];
            for &(p, e) in off {
                if p == k {
                    kp[e] = [-10.0, 500.0, 1.0];
                }
            }
            PersonAnnotation {
                eval_joints_3d: Some(Joints3d { layout: JointLayout::Jta22, points }),
                eval_keypoints_2d: Some(Keypoints2d { layout: JointLayout::Jta22, points: kp }),
                ..Default::default()
            }
        };
        FrameAnnotation {
            dataset: "synthetic".into(),
            sequence: "s".into(),
            frame: frame.into(),
            people: people.iter().enumerate().map(person).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn runner_over_batches_takes_the_annotations_evaluation_ground_truth() {
        let device = grouprec_device::flex();
        let body = BodyModel::surrogate();
        let smpl = Smpl::new(&body, &device);
        let skel = |s: u64| -> Vec<[f32; 3]> {
            super::skeleton(s).iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
        };
        let (a, b) = ([skel(1), skel(2), skel(3)], [skel(4)]);
        // Frame "a": three people in chunks of two (slots 2), frame "b": one person.
        let samples = [sample("a", 0, &a[..2]), sample("a", 1, &a[2..]), sample("b", 0, &b)];
        let batches =
            vec![collate(&samples[..1], 2).expect("b0"), collate(&samples[1..], 2).expect("b1")];
        let protocol = ProtocolConfig {
            gt_joints: JointLayout::Halpe26,
            metrics: vec![MetricKind::F1],
            ..ProtocolConfig::preset(Preset::Jta)
        };
        let evaluate = |annotations: &[FrameAnnotation]| {
            let mut ev = Evaluator::new(protocol.clone(), &body, &device).expect("evaluator");
            for batch in &batches {
                ev.add_batch(batch, &oracle(batch, &smpl, &device, 0.0).into(), &smpl)?;
            }
            for f in annotations {
                ev.add_annotation(f);
            }
            ev.finish(RunInfo::default())
        };
        // Frame "a": 42 GT joints, all predicted exactly ⇒ 100 %. Frame "b": its head top
        // (JTA joint 0) is off screen ⇒ GT 13, TP 13, FP 1 ⇒ 26/27. Frame "c": annotated, no
        // people, in no batch ⇒ both sets empty ⇒ 100 %. Mean (200 + 2600/27)/3.
        let annotations =
            [annotated("a", &a, &[]), annotated("b", &b, &[(0, 0)]), annotated("c", &[], &[])];
        let r = evaluate(&annotations).expect("evaluate");
        assert_eq!(r.counts.frames, 3);
        let expected = (200.0 + 2600.0 / 27.0) / 3.0;
        for t in ["f1@0.4", "f1@0.8", "f1@1.2"] {
            assert!(close(r.value(t), expected, 1e-9), "{t}: {:?}", r.value(t));
        }
        // Without them the Halpe-26 batches cannot give JTA's F1: an error naming the frame.
        let err = evaluate(&[]).expect_err("no evaluation joints").to_string();
        assert!(err.contains("synthetic/s/a") && err.contains("add_annotations"), "{err}");
        // An annotation with fewer people than the batches, or people no batch holds, too.
        let short = annotated("a", &a[..2], &[]);
        let err = evaluate(&[short]).expect_err("short").to_string();
        assert!(err.contains("synthetic/s/a: GT person 2 is person 2"), "{err}");
        let err = evaluate(&[annotated("d", &b, &[])]).expect_err("no batch").to_string();
        assert!(err.contains("synthetic/s/d: annotated with 1 people"), "{err}");
    }

    #[test]
    fn runner_over_batches_projects_the_torso_for_a_missing_hvip() {
        let device = grouprec_device::flex();
        let body = BodyModel::surrogate();
        let smpl = Smpl::new(&body, &device);
        let skel = |s: u64| -> Vec<[f32; 3]> {
            super::skeleton(s).iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
        };
        let people = [skel(1), skel(2)];
        let batch = collate(&[sample("a", 0, &people)], 2).expect("batch");
        // The oracle's torso: the mean of its Halpe shoulders and hips, + cam_t (0, 0, 6).
        let torso = |j: &[[f32; 3]]| -> [f64; 3] {
            let idx = [5, 6, 11, 12];
            std::array::from_fn(|c| {
                idx.iter().map(|&k| f64::from(j[k][c])).sum::<f64>() / 4.0
                    + if c == 2 { 6.0 } else { 0.0 }
            })
        };
        // GigaCrowd annotations with `hvip3d: null`: the torso centres are the oracle's, the
        // ground plane y = 1.7 (its projection moves y only), so each GT depth is the
        // predicted torso's and every pair is ordered alike ⇒ PCOD 100 %.
        let annotation = FrameAnnotation {
            dataset: "synthetic".into(),
            sequence: "s".into(),
            frame: "a".into(),
            ground_plane: Some([0.0, 1.0, 0.0, -1.7]),
            people: people
                .iter()
                .map(|j| PersonAnnotation { torso_center: Some(torso(j)), ..Default::default() })
                .collect(),
            ..Default::default()
        };
        assert!((torso(&people[0])[2] - torso(&people[1])[2]).abs() > 1e-3);
        let protocol = ProtocolConfig {
            metrics: vec![MetricKind::PcodGigacrowd],
            ..ProtocolConfig::preset(Preset::Gigacrowd)
        };
        let mut ev = Evaluator::new(protocol, &body, &device).expect("evaluator");
        ev.add_batch(&batch, &oracle(&batch, &smpl, &device, 0.0).into(), &smpl).expect("batch");
        ev.add_annotation(&annotation);
        let r = ev.finish(RunInfo::default()).expect("evaluate");
        assert!(close(r.value("pcod_gigacrowd"), 100.0, 1e-9), "{r:?}");
        assert_eq!(r.counts.gt_depth_from_ground_plane, 2);
    }

    #[test]
    fn whole_frame_batches_map_every_person_to_its_annotation() {
        let device = grouprec_device::flex();
        let body = BodyModel::surrogate();
        let smpl = Smpl::new(&body, &device);
        let skel = |s: u64| -> Vec<[f32; 3]> {
            super::skeleton(s).iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
        };
        let a: Vec<Vec<[f32; 3]>> = (1..=11).map(skel).collect();
        let b = [skel(20)];
        // Frame "a" (11 people) whole and frame "b" (1 person) in one batch padded to 11.
        let batch =
            grouprec_data::sample::collate_to_largest(&[sample("a", 0, &a), sample("b", 0, &b)])
                .expect("collate");
        assert_eq!((batch.batch, batch.slots), (2, 11));
        let protocol = ProtocolConfig {
            gt_joints: JointLayout::Halpe26,
            metrics: vec![MetricKind::F1],
            ..ProtocolConfig::preset(Preset::Jta)
        };
        let evaluate = |annotations: &[FrameAnnotation]| {
            let mut ev = Evaluator::new(protocol.clone(), &body, &device).expect("evaluator");
            ev.add_batch(&batch, &oracle(&batch, &smpl, &device, 0.0).into(), &smpl)?;
            for f in annotations {
                ev.add_annotation(f);
            }
            ev.finish(RunInfo::default())
        };
        // Exact predictions, every person's evaluation skeleton its own: 100 % in frame "a";
        // frame "b" as in the chunked test (head top off screen) ⇒ 26/27.
        let r =
            evaluate(&[annotated("a", &a, &[]), annotated("b", &b, &[(0, 0)])]).expect("evaluate");
        let expected = (100.0 + 2600.0 / 27.0) / 2.0;
        assert!(close(r.value("f1@0.4"), expected, 1e-9), "{:?}", r.value("f1@0.4"));
        // An annotation of 10 people cannot hold the 11th person of the whole frame.
        let err = evaluate(&[annotated("a", &a[..10], &[]), annotated("b", &b, &[(0, 0)])])
            .expect_err("short")
            .to_string();
        assert!(err.contains("GT person 10 is person 10"), "{err}");
    }
}
