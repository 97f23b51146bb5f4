//! End to end on the native formats: the data crate's fixture writers put tiny Panoptic, JTA
//! and GigaCrowd datasets on disk, its readers decode them, and the runner produces the three
//! paper layouts from oracle predictions (the ground truth re-expressed as Halpe-26
//! predictions), so every number is analytic.

use grouprec_data::annotation::{Dataset, FrameAnnotation, JointLayout, Split};
use grouprec_data::fixtures;
use grouprec_data::gigacrowd::{GigaCrowd, GigaCrowdOptions};
use grouprec_data::jta::{Jta, JtaOptions};
use grouprec_data::panoptic::{Panoptic, PanopticOptions};
use grouprec_smpl::joints::{HALPE_TO_JTA_14, HALPE_TO_LSP, JTA_22_TO_JTA_14};

use crate::protocol::{Preset, ProtocolConfig, lsp_map};
use crate::{EvalFrame, FrameKey, GtPerson, PredPerson, Report, RunInfo, evaluate};

fn temp(name: &str) -> std::path::PathBuf {
    let d =
        std::env::temp_dir().join(format!("grouprec-eval-native-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn frames(ds: &dyn Dataset) -> Vec<FrameAnnotation> {
    (0..ds.len()).map(|i| ds.frame(i).expect("frame")).collect()
}

/// GT people of a frame in the layout the reader gave (camera frame), one sample per frame.
fn gt_people(f: &FrameAnnotation, sample: usize) -> Vec<GtPerson> {
    f.people
        .iter()
        .map(|p| {
            let joints = p.joints_3d.as_ref().map_or_else(Vec::new, |j| j.points.clone());
            let mut kp = vec![[0.0; 3]; 26];
            if let Some(k) = &p.keypoints_2d
                && k.layout == JointLayout::Coco17
            {
                kp[..17].copy_from_slice(&k.points);
            }
            let mut g = GtPerson {
                sample,
                joints,
                keypoints_2d: kp,
                bbox: p.bbox.unwrap_or([0.0; 4]),
                ..Default::default()
            };
            g.annotate(f, p);
            g
        })
        .collect()
}

/// A Halpe-26 prediction whose `map_halpe[k]` joint is the GT's `map_gt[k]` joint.
fn oracle(gt: &GtPerson, map_halpe: &[usize], map_gt: &[usize], index: usize) -> PredPerson {
    let mut joints = vec![[0.0; 3]; 26];
    for (&h, &g) in map_halpe.iter().zip(map_gt) {
        let q = gt.joints[g];
        joints[h] = [q[0], q[1], q[2]];
    }
    PredPerson {
        gt_index: Some(index),
        joints,
        cam_t: [0.0; 3],
        h36m: None,
        vertices: None,
        keypoints_2d: Some(gt.keypoints_2d.iter().map(|k| [k[0], k[1]]).collect()),
    }
}

fn key(f: &FrameAnnotation) -> FrameKey {
    FrameKey { dataset: f.dataset.clone(), sequence: f.sequence.clone(), frame: f.frame.clone() }
}

fn run(frames: &[EvalFrame], protocol: &ProtocolConfig) -> Report {
    evaluate(frames, protocol, RunInfo { dataset: "fixture".into(), ..Default::default() })
        .expect("evaluate")
}

#[test]
fn native_panoptic_fixture_gives_the_panoptic_table() {
    let root = fixtures::example_panoptic(&temp("panoptic")).expect("fixture");
    let ds = Panoptic::open(&PanopticOptions {
        name: "Panoptic".into(),
        root: root.clone(),
        split: Split::Test,
        sequences: Some(vec!["160422_haggling1".into()]),
        cameras: None,
        joints: JointLayout::PanopticCoco19,
        visibility: Default::default(),
    })
    .expect("open");
    let protocol = ProtocolConfig::preset(Preset::PanopticLsp14);
    let lsp = lsp_map(JointLayout::PanopticCoco19).expect("lsp");
    let mut eval_frames = Vec::new();
    for (s, f) in frames(&ds).iter().enumerate() {
        let gt = gt_people(f, s);
        let mut pred: Vec<PredPerson> =
            gt.iter().enumerate().map(|(i, g)| oracle(g, &HALPE_TO_LSP, &lsp, i)).collect();
        // One LSP joint (a wrist, not a hip) of every first person 14 cm off ⇒ 10 mm each.
        if let Some(p) = pred.first_mut() {
            p.joints[HALPE_TO_LSP[6]][0] += 0.14;
        }
        eval_frames.push(EvalFrame { key: key(f), gt, pred });
    }
    let r = run(&eval_frames, &protocol);
    assert!(r.counts.frames >= 3 && r.counts.frames_without_people >= 1, "{:?}", r.counts);
    let haggling = r.columns.iter().find(|c| c.label == "Haggling").expect("column");
    let people = haggling.people as f64;
    let firsts = eval_frames.iter().filter(|f| !f.gt.is_empty()).count() as f64;
    // Masked joints of the first person (conf 0) hide its offset only if the wrist is masked:
    // the fixture's low-confidence wrist is the LEFT one, the offset is on the right wrist.
    let expected = 10.0 * firsts / people;
    assert!(haggling.values[0].value.is_some_and(|v| (v - expected).abs() < 1e-6), "{r:?}");
    assert_eq!(r.columns.iter().find(|c| c.label == "Pizza").and_then(|c| c.values[0].value), None);
    let md = r.to_markdown();
    assert!(md.contains("| metric | Haggling | Mafia | Ultimatum | Pizza | Mean |"), "{md}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn native_jta_fixture_gives_the_jta_table() {
    let root = fixtures::example_jta(&temp("jta")).expect("fixture");
    let ds = Jta::open(&JtaOptions {
        name: "JTA".into(),
        root: root.clone(),
        split: Split::Test,
        sequences: None,
        frame_step: None,
        protocol: None,
    })
    .expect("open");
    let protocol = ProtocolConfig::preset(Preset::Jta);
    let all = frames(&ds);
    assert!(!all.is_empty());
    let visible = |g: &GtPerson| JTA_22_TO_JTA_14.iter().filter(|&&k| g.joints[k][3] > 0.0).count();
    let mut eval_frames = Vec::new();
    let mut expected_f1 = Vec::new();
    for (s, f) in all.iter().enumerate() {
        let gt = gt_people(f, s);
        // Every person predicted exactly, except the last one of each frame (missed).
        let kept = gt.len().saturating_sub(1);
        let pred: Vec<PredPerson> = gt[..kept]
            .iter()
            .enumerate()
            .map(|(i, g)| oracle(g, &HALPE_TO_JTA_14, &JTA_22_TO_JTA_14, i))
            .collect();
        // TP: the kept people's on-screen joints; FP: their off-screen ones (predicted, but
        // dropped from the GT); FN: the missed person's on-screen joints.
        let tp: usize = gt[..kept].iter().map(visible).sum();
        let fp = 14 * kept - tp;
        let fn_: usize = gt[kept..].iter().map(visible).sum();
        expected_f1.push(match (tp + fn_, kept) {
            (0, 0) => 100.0,
            (0, _) | (_, 0) => 0.0,
            _ => 100.0 * 2.0 * tp as f64 / (2 * tp + fn_ + fp) as f64,
        });
        eval_frames.push(EvalFrame { key: key(f), gt, pred });
    }
    let r = run(&eval_frames, &protocol);
    let f1 = expected_f1.iter().sum::<f64>() / expected_f1.len() as f64;
    // The fixture's people stand 1 m apart: below that no joint can match another person's.
    for t in ["f1@0.4", "f1@0.8"] {
        assert!(r.value(t).is_some_and(|v| (v - f1).abs() < 1e-9), "{t}: {:?} vs {f1}", r.value(t));
    }
    // At 1.2 m a kept person's extra (off-screen) joint may pair with a missed one's.
    assert!(r.value("f1@1.2") >= r.value("f1@0.8"));
    assert!(r.value("pck").is_some_and(|v| v > 0.0 && v < 100.0), "{:?}", r.value("pck"));
    let md = r.to_markdown();
    assert!(md.contains("| set | 3DPCK (%)↑ | F1@0.4 (%)↑ | F1@0.8 (%)↑ | F1@1.2 (%)↑ |"), "{md}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn native_gigacrowd_fixture_gives_the_gigacrowd_table() {
    let root = fixtures::example_gigacrowd(&temp("gigacrowd")).expect("fixture");
    let ds = GigaCrowd::open(&GigaCrowdOptions {
        name: "GigaCrowd".into(),
        root: root.clone(),
        split: Split::Test,
        scenes: None,
    })
    .expect("open");
    let protocol = ProtocolConfig::preset(Preset::Gigacrowd);
    let mut eval_frames = Vec::new();
    for (s, f) in frames(&ds).iter().enumerate() {
        // People without keypoints or torso centre carry no GigaCrowd ground truth here.
        let gt: Vec<GtPerson> = gt_people(f, s)
            .into_iter()
            .zip(&f.people)
            .filter(|(_, p)| p.keypoints_2d.is_some() && p.torso_center.is_some())
            .map(|(mut g, _)| {
                g.joints = vec![[0.0; 4]; 26];
                g
            })
            .collect();
        // Oracle: the torso as the translation of an all-zero skeleton, the GT keypoints.
        let pred: Vec<PredPerson> = gt
            .iter()
            .enumerate()
            .map(|(i, g)| PredPerson {
                gt_index: Some(i),
                joints: vec![[0.0; 3]; 26],
                cam_t: g.torso.unwrap_or([0.0; 3]),
                h36m: None,
                vertices: None,
                keypoints_2d: Some(g.keypoints_2d.iter().map(|k| [k[0], k[1]]).collect()),
            })
            .collect();
        eval_frames.push(EvalFrame { key: key(f), gt, pred });
    }
    // The fixture's two people of image 0 have identical keypoints: OKS-greedy gives both
    // the same prediction and drops the second GT (no second-best retry) ⇒ one match in each
    // image, so by default (few_matches = zero) the pairwise metrics are 0 in both; OKS is
    // the mean over the one match × M/G: image 0 1 × 1/2, image 1 1 × 1/1 ⇒ 75 %; Score =
    // 0.4·OKS − 0.5·RP (RP 0: P = G) ⇒ (20 + 40)/2 = 30 %.
    let r = run(&eval_frames, &protocol);
    assert_eq!((r.counts.matched, r.counts.unmatched_gt, r.counts.false_positives), (2, 1, 1));
    for k in ["pa_ppds", "pcod_gigacrowd", "ss"] {
        assert_eq!(r.value(k), Some(0.0), "{k}");
    }
    assert!(r.value("oks").is_some_and(|v| (v - 75.0).abs() < 1e-9), "{r:?}");
    assert!(r.value("score").is_some_and(|v| (v - 30.0).abs() < 1e-9), "{r:?}");
    assert_eq!(r.value("rp"), Some(0.0));
    // Excluding those frames from the pairwise metrics: OKS image 0 = 1 × 1/2, image 1 = 1
    // ⇒ 75 %; PA-PPDS and PCOD n/a (no frame with two matches).
    let exclude = ProtocolConfig { few_matches: crate::FewMatches::Exclude, ..protocol.clone() };
    let e = run(&eval_frames, &exclude);
    assert!(e.value("oks").is_some_and(|v| (v - 75.0).abs() < 1e-9), "{e:?}");
    assert_eq!((e.value("pa_ppds"), e.value("pcod_gigacrowd")), (None, None));
    // With GT boxes: image 0 has both people exactly (PA-PPDS, OKS 100; PCOD 100 on the hvip
    // depths 30 < 31 against the predicted torsos 30 < 31), image 1 one person ⇒ 0 in the
    // pairwise metrics ⇒ 50 each; its one match scores OKS 100 ⇒ 100.
    let gt_boxes = ProtocolConfig { association: crate::Association::GtBoxes, ..protocol.clone() };
    let b = run(&eval_frames, &gt_boxes);
    for k in ["pa_ppds", "pcod_gigacrowd"] {
        assert!(b.value(k).is_some_and(|v| (v - 50.0).abs() < 1e-9), "{k}: {b:?}");
    }
    assert!(b.value("oks").is_some_and(|v| (v - 100.0).abs() < 1e-9), "{b:?}");
    let md = r.to_markdown();
    assert!(
        md.contains("| set | PA-PPDS (%)↑ | OKS (%)↑ | PCOD (%)↑ | RP↓ | SS (%)↑ | Score (%)↑ |"),
        "{md}"
    );
    assert!(md.contains("official evaluator not public"), "{md}");
    // The report names its choices.
    for c in ["pa_fit = rms_ratio", "pcod_depth = hvip", "few_matches = zero", "+ ε"] {
        assert!(md.contains(c), "{c}: {md}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The official pkl and the native reader give identical F1 on the same frames:
/// both read the JTA-22 evaluation skeleton and apply the same 2D on-screen test.
#[test]
fn native_and_pkl_jta_give_identical_f1() {
    use grouprec_data::annotation::Joints3d;
    use grouprec_data::official::{OfficialJoints, OfficialOptions, OfficialPkl};
    let dir = temp("jta-pkl");
    let root = fixtures::example_jta(&dir).expect("fixture");
    let native = Jta::open(&JtaOptions {
        name: "JTA".into(),
        root: root.clone(),
        split: Split::Test,
        sequences: None,
        frame_step: None,
        protocol: None,
    })
    .expect("open");
    let native_frames = frames(&native);
    // The same frames as the official test pkl stores them: Halpe-26 `halpe_joints_3d` (the
    // JTA joints copied into their Halpe slots, so that the layout path would agree on
    // positions) beside `JTA_joints_3d` / `JTA_joints_2d`.
    let pkl_frames: Vec<FrameAnnotation> = native_frames
        .iter()
        .map(|f| {
            let mut f = f.clone();
            for p in &mut f.people {
                let jta = p.joints_3d.clone().expect("3D");
                let mut halpe = vec![[0.0; 4]; 26];
                for (&h, &j) in HALPE_TO_JTA_14.iter().zip(&JTA_22_TO_JTA_14) {
                    halpe[h] = [jta.points[j][0], jta.points[j][1], jta.points[j][2], 1.0];
                }
                p.joints_3d = Some(Joints3d { layout: JointLayout::Halpe26, points: halpe });
            }
            f
        })
        .collect();
    let file = dir.join("JTA/annot/test.pkl");
    fixtures::write_official_pkl(&file, &dir.join("JTA"), &[pkl_frames]).expect("pkl");
    let pkl = OfficialPkl::open(&OfficialOptions {
        name: "JTA".into(),
        split: Split::Test,
        file,
        image_root: dir.join("JTA"),
        joints: OfficialJoints::Auto,
    })
    .expect("read pkl");
    let pkl_frames = frames(&pkl);
    assert_eq!(pkl_frames.len(), native_frames.len());
    // Predictions from the native frames for both: every person exactly but the last of each
    // frame (missed).
    let build = |fs: &[FrameAnnotation]| -> Vec<EvalFrame> {
        fs.iter()
            .zip(&native_frames)
            .enumerate()
            .map(|(s, (f, n))| {
                let gt = gt_people(f, s);
                let truth = gt_people(n, s);
                let kept = truth.len().saturating_sub(1);
                let pred = truth[..kept]
                    .iter()
                    .enumerate()
                    .map(|(i, g)| oracle(g, &HALPE_TO_JTA_14, &JTA_22_TO_JTA_14, i))
                    .collect();
                EvalFrame { key: key(f), gt, pred }
            })
            .collect()
    };
    let jta = ProtocolConfig::preset(Preset::Jta);
    let from_native = run(&build(&native_frames), &jta);
    let halpe = ProtocolConfig { gt_joints: JointLayout::Halpe26, ..jta.clone() };
    let from_pkl = run(&build(&pkl_frames), &halpe);
    // By hand: per sequence, 90 LoCO frames (10 … 900), 88 of them without people (both sets
    // empty ⇒ 100 %). Frame 10: person 1 predicted, person 2 missed; GT joints = 13 of person 1
    // (head top at x2d −5 off screen) + 14 of person 2 ⇒ at 0.4 and 0.8 m TP 13, FP 1 (its
    // head top), FN 14 ⇒ 26/41; at 1.2 m that head top reaches person 2's (1 m away) ⇒ TP 14,
    // FP 0, FN 13 ⇒ 28/41. Frame 20: TP 14, FN 14, FP 0 ⇒ 2/3 at every threshold (person 2's
    // joints, 1 m from person 1's predictions, lose the column pass to person 1's own).
    let expect = |f10: f64| (88.0 * 100.0 + 100.0 * f10 + 100.0 * 2.0 / 3.0) / 90.0;
    for (t, f10) in [("f1@0.4", 26.0 / 41.0), ("f1@0.8", 26.0 / 41.0), ("f1@1.2", 28.0 / 41.0)] {
        let (a, b) = (from_native.value(t), from_pkl.value(t));
        assert_eq!(a, b, "{t}: native {a:?}, pkl {b:?}");
        assert!(a.is_some_and(|v| (v - expect(f10)).abs() < 1e-9), "{t}: {a:?}");
    }
    // The old pkl path — Halpe joints with conf |x + y + z| > 0, no 2D test — keeps the
    // off-screen head top: frame 10 becomes TP 14, FN 14 ⇒ 2/3 at 0.4 m.
    let layout = ProtocolConfig { f1_ground_truth: crate::F1GroundTruth::GtJoints, ..halpe };
    let old = run(&build(&pkl_frames), &layout).value("f1@0.4");
    assert!(old.is_some_and(|v| (v - expect(2.0 / 3.0)).abs() < 1e-9), "{old:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An evaluator over oracle frames of `ds` (every person the reader gives a sample for,
/// predicted exactly) with the dataset's annotations attached.
fn evaluate_with_annotations(
    ds: &dyn Dataset,
    protocol: &ProtocolConfig,
    maps: (&[usize], &[usize]),
) -> Report {
    let body = grouprec_smpl::BodyModel::surrogate();
    let device = grouprec_device::flex();
    let mut ev = crate::Evaluator::new(protocol.clone(), &body, &device).expect("evaluator");
    for (s, f) in frames(ds).iter().enumerate() {
        let gt = gt_people(f, s);
        let pred = gt.iter().enumerate().map(|(i, g)| oracle(g, maps.0, maps.1, i)).collect();
        if !gt.is_empty() {
            ev.add_frame(EvalFrame { key: key(f), gt, pred });
        }
        ev.add_annotation(f);
    }
    ev.finish(RunInfo::default()).expect("evaluate")
}

/// CRMH keeps a confident body that projects outside the image: no crop, so no prediction,
/// but still ground truth — a miss under GT boxes.
#[test]
fn native_panoptic_body_outside_the_image_is_a_miss() {
    use grouprec_data::fixtures::{
        PanopticCameraEntry, panoptic_skeleton, write_panoptic_calibration, write_panoptic_scene,
    };
    use grouprec_data::panoptic::Camera;
    let root = temp("panoptic-outside");
    let seq = "160422_haggling1";
    let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let k = [1000.0, 0.0, 960.0, 0.0, 1000.0, 540.0, 0.0, 0.0, 1.0];
    let cam =
        Camera { k, dist: [0.0; 5], r: identity, t: [0.0, 0.0, 300.0], resolution: [1920, 1080] };
    let entry = PanopticCameraEntry { name: "00_16".into(), kind: "hd".into(), camera: cam };
    write_panoptic_calibration(&root.join(seq).join(format!("calibration_{seq}.json")), &[entry])
        .expect("calibration");
    // Body 0 300 cm to the right (partly in the image), body 1 400 cm (every joint at
    // u ≥ 2200 > 1920: its clamped box is empty).
    write_panoptic_scene(
        &root.join(seq).join("hdPose3d_stage1_coco19/body3DScene_00000001.json"),
        &[(0, panoptic_skeleton(300.0, 0.9)), (1, panoptic_skeleton(400.0, 0.9))],
    )
    .expect("scene");
    let ds = Panoptic::open(&PanopticOptions {
        name: "Panoptic".into(),
        root: root.clone(),
        split: Split::Test,
        sequences: Some(vec![seq.into()]),
        cameras: Some(vec!["00_16".into()]),
        joints: JointLayout::PanopticCoco19,
        visibility: Default::default(),
    })
    .expect("open");
    let lsp = lsp_map(JointLayout::PanopticCoco19).expect("lsp");
    let r = evaluate_with_annotations(
        &ds,
        &ProtocolConfig::preset(Preset::PanopticLsp14),
        (&HALPE_TO_LSP, &lsp),
    );
    // Body 0 exact (0 mm), body 1 missed (150 mm), one batch ⇒ 75 mm.
    assert!(r.value("mpjpe_lsp").is_some_and(|v| (v - 75.0).abs() < 1e-9), "{r:?}");
    assert_eq!((r.counts.gt_people, r.counts.unmatched_gt), (2, 1));
    assert_eq!(r.counts.ground_truth_only, 1);
    let _ = std::fs::remove_dir_all(&root);
}

/// A JTA person of LoCO's split with nothing on screen is never predicted (LoCO detects
/// people in the image): a frame of only such people has nothing to find and nothing found.
#[test]
fn native_jta_people_with_nothing_on_screen_get_no_prediction() {
    let dir = temp("jta-offscreen");
    // seq_256 frame 10: one person, every joint at x2d = 2000 (off screen, not occluded).
    let rows: Vec<grouprec_data::jta::JtaRow> = (0..22)
        .map(|j| {
            let jf = f64::from(j);
            [10.0, 1.0, jf, 2000.0 + jf, 300.0, 1.0, 0.1 * jf, 12.0, 0.0, 0.0]
        })
        .collect();
    fixtures::write_jta_json(&dir.join("annotations/test/seq_256.json"), &rows).expect("rows");
    let ds = Jta::open(&JtaOptions {
        name: "JTA".into(),
        root: dir.clone(),
        split: Split::Test,
        sequences: None,
        frame_step: None,
        protocol: None,
    })
    .expect("open");
    let r = evaluate_with_annotations(
        &ds,
        &ProtocolConfig::preset(Preset::Jta),
        (&HALPE_TO_JTA_14, &JTA_22_TO_JTA_14),
    );
    // LoCO's 90 test frames, every one with both sets empty ⇒ 100 %.
    for t in ["f1@0.4", "f1@0.8", "f1@1.2"] {
        assert!(r.value(t).is_some_and(|v| (v - 100.0).abs() < 1e-9), "{t}: {:?}", r.value(t));
    }
    assert_eq!((r.counts.frames, r.counts.gt_people, r.counts.predictions), (90, 1, 0));
    assert_eq!(r.counts.ground_truth_only, 1);
    let _ = std::fs::remove_dir_all(&dir);
}
