use super::*;
use crate::annotation::{CropWindow, Intrinsics, Joints3d, Keypoints2d};

/// A fake body model: person `k`'s joint `j` is a fixed grid point, shifted by betas[0].
#[derive(Debug)]
struct GridBody;

fn grid_joint(j: usize, shift: f64) -> [f64; 3] {
    [(j % 5) as f64 * 0.1 - 0.2 + shift, (j / 5) as f64 * 0.15 - 0.4, ((j * 7) % 5) as f64 * 0.05]
}

impl SmplJoints for GridBody {
    fn halpe_joints(
        &self,
        people: &[&SmplParams],
    ) -> Result<Vec<[[f64; 3]; NUM_KEYPOINTS]>, DataError> {
        Ok(people.iter().map(|p| std::array::from_fn(|j| grid_joint(j, p.betas[0]))).collect())
    }
}

const F: f64 = 1000.0;
const W: u32 = 1920;
const H: u32 = 1080;

/// A person whose 2D keypoints are the exact projection of its joints moved by `t`.
fn projected_person(id: &str, t: [f64; 3], shift: f64, joints: &[[f64; 3]]) -> PersonAnnotation {
    let (cx, cy) = (f64::from(W) / 2.0, f64::from(H) / 2.0);
    let points = joints
        .iter()
        .map(|p| {
            let z = p[2] + t[2];
            [F * (p[0] + t[0]) / z + cx, F * (p[1] + t[1]) / z + cy, 1.0]
        })
        .collect();
    let mut betas = vec![0.0; 10];
    betas[0] = shift;
    PersonAnnotation {
        id: id.to_owned(),
        bbox: Some([800.0, 300.0, 1000.0, 700.0]),
        keypoints_2d: Some(Keypoints2d { layout: JointLayout::Halpe26, points }),
        smpl: Some(SmplParams { pose: vec![0.1; 72], betas, translation: None }),
        focal: Some(F),
        crop: Some(CropWindow { center: [900.0, 500.0], scale: 2.2 }),
        feature: Some(vec![0.5; 4]),
        ..Default::default()
    }
}

fn frame(people: Vec<PersonAnnotation>) -> FrameAnnotation {
    FrameAnnotation {
        dataset: "COCO".into(),
        sequence: "0".into(),
        frame: "12".into(),
        width: W,
        height: H,
        people,
        ..Default::default()
    }
}

#[test]
fn smpl_branch_recovers_a_known_translation_and_normalises_keypoints() {
    let t = [0.3, -0.2, 5.0];
    let joints: Vec<[f64; 3]> = (0..26).map(|j| grid_joint(j, 0.0)).collect();
    let mut p = projected_person("a", t, 0.0, &joints);
    // Down-weighted joints do not change an exact fit.
    if let Some(kp) = &mut p.keypoints_2d {
        kp.points[3][2] = 0.25;
    }
    let f = frame(vec![p.clone()]);
    let samples = build_samples(&f, &SampleOptions::default(), Some(&GridBody)).expect("samples");
    assert_eq!(samples.len(), 1);
    let s = &samples[0];
    assert_eq!((s.img_w, s.img_h, s.joints_layout), (1920.0, 1080.0, JointLayout::Halpe26));
    let q = &s.people[0];
    for (a, b) in q.cam_t.iter().zip(t) {
        assert!((f64::from(*a) - b).abs() < 1e-4, "{:?} vs {t:?}", q.cam_t);
    }
    assert!(q.has_smpl && q.has_3d);
    assert_eq!(
        q.joints_3d[7],
        [joints[7][0] as f32, joints[7][1] as f32, joints[7][2] as f32, 1.0]
    );
    let kp = &p.keypoints_2d.as_ref().expect("kp").points;
    assert_eq!(q.keypoints_2d[3][0], ((kp[3][0] - 900.0) / 256.0) as f32);
    assert_eq!(q.keypoints_2d[3][1], ((kp[3][1] - 500.0) / 256.0) as f32);
    assert_eq!(q.keypoints_2d[3][2], 0.25);
    assert_eq!((q.center, q.scale, q.focal), ([900.0, 500.0], 2.2, 1000.0));
    assert_eq!(q.pose, vec![0.1f32; 72]);
    assert_eq!(q.feature, vec![0.5; 4]);
}

#[test]
fn a_failed_fit_gives_zero_translation() {
    // All confidences zero: the normal equations are singular.
    let joints: Vec<[f64; 3]> = (0..26).map(|j| grid_joint(j, 0.0)).collect();
    let mut p = projected_person("a", [0.0, 0.0, 4.0], 0.0, &joints);
    if let Some(kp) = &mut p.keypoints_2d {
        kp.points.iter_mut().for_each(|r| r[2] = 0.0);
    }
    let s = build_chunk(&frame(vec![p]), &SampleOptions::default(), Some(&GridBody), 0)
        .expect("sample");
    assert_eq!(s.people[0].cam_t, [0.0; 3]);
}

#[test]
fn frames_are_chunked_in_order_and_empty_frames_give_nothing() {
    let joints: Vec<[f64; 3]> = (0..26).map(|j| grid_joint(j, 0.0)).collect();
    let people: Vec<_> = (0..19)
        .map(|i| projected_person(&i.to_string(), [0.0, 0.0, 5.0], i as f64, &joints))
        .collect();
    let samples =
        build_samples(&frame(people), &SampleOptions::default(), Some(&GridBody)).expect("samples");
    assert_eq!(samples.iter().map(|s| s.people.len()).collect::<Vec<_>>(), [8, 8, 3]);
    assert_eq!(samples.iter().map(|s| s.source.chunk).collect::<Vec<_>>(), [0, 1, 2]);
    // Person 9 is the second of chunk 1; its joints carry its own betas[0] shift.
    assert_eq!(samples[1].people[1].joints_3d[0][0], (grid_joint(0, 9.0)[0]) as f32);
    assert!(
        build_samples(&frame(vec![]), &SampleOptions::default(), None).expect("empty").is_empty()
    );
    assert_eq!(num_chunks(16, 8), 2);
    assert_eq!(num_chunks(0, 8), 0);
    let batch = crate::sample::collate(&samples, 8).expect("collate");
    assert_eq!(batch.num_people(), 19);
}

#[test]
fn whole_frames_give_one_sample_with_every_person_in_order() {
    let joints: Vec<[f64; 3]> = (0..26).map(|j| grid_joint(j, 0.0)).collect();
    let people: Vec<_> = (0..19)
        .map(|i| projected_person(&i.to_string(), [0.0, 0.0, 5.0], i as f64, &joints))
        .collect();
    let whole = SampleOptions { whole_frames: true, ..Default::default() };
    let samples = build_samples(&frame(people.clone()), &whole, Some(&GridBody)).expect("samples");
    assert_eq!(samples.len(), 1);
    let s = &samples[0];
    assert_eq!((s.people.len(), s.source.chunk, s.source.first), (19, 0, 0));
    for (k, p) in s.people.iter().enumerate() {
        assert_eq!(p.joints_3d[0][0], grid_joint(0, k as f64)[0] as f32, "person {k}");
    }
    // the chunks record where they start in the frame
    let chunks = build_samples(&frame(people.clone()), &SampleOptions::default(), Some(&GridBody))
        .expect("chunks");
    assert_eq!(chunks.iter().map(|s| s.source.first).collect::<Vec<_>>(), [0, 8, 16]);
    assert_eq!((whole.num_samples(0), whole.num_samples(1), whole.num_samples(300)), (0, 1, 1));
    assert!(build_samples(&frame(vec![]), &whole, None).expect("empty").is_empty());
    let one = build_samples(&frame(people[..1].to_vec()), &whole, Some(&GridBody)).expect("one");
    assert_eq!(one.len(), 1);
    assert_eq!(one[0].people.len(), 1);
    assert!(build_chunk(&frame(people), &whole, Some(&GridBody), 1).is_err());
}

#[test]
fn joint_branch_takes_the_dataset_joints_and_zeros_the_smpl_fields() {
    let mut p = projected_person("0", [0.0, 0.0, 5.0], 0.0, &vec![[0.0, 0.0, 0.0]; 26]);
    p.joints_3d = Some(Joints3d {
        layout: JointLayout::H36m17,
        points: (0..17).map(|j| [j as f64, 1.0, 2.0, 1.0]).collect(),
    });
    let f = frame(vec![p.clone()]);
    let opts = SampleOptions { branch: GtBranch::Joints, ..Default::default() };
    let s = build_chunk(&f, &opts, None, 0).expect("joint sample");
    assert_eq!(s.joints_layout, JointLayout::H36m17);
    let q = &s.people[0];
    assert_eq!(q.joints_3d.len(), 17);
    assert_eq!(q.joints_3d[16], [16.0, 1.0, 2.0, 1.0]);
    assert!(!q.has_smpl && q.has_3d);
    assert_eq!(
        (q.pose.iter().sum::<f32>(), q.betas.iter().sum::<f32>(), q.cam_t),
        (0.0, 0.0, [0.0; 3])
    );
    // Auto picks the same branch for a frame with joints and no SMPL.
    p.smpl = None;
    let auto = SampleOptions { branch: GtBranch::Auto, ..Default::default() };
    let s = build_chunk(&frame(vec![p]), &auto, None, 0).expect("auto joint sample");
    assert_eq!(s.joints_layout, JointLayout::H36m17);
    // The joint branch with a person lacking joints is an error naming the person.
    let mut bare = projected_person("bare", [0.0, 0.0, 5.0], 0.0, &vec![[0.0; 3]; 26]);
    bare.smpl = None;
    let err = build_chunk(&frame(vec![bare]), &opts, None, 0).expect_err("no joints").to_string();
    assert!(err.contains("COCO 0 frame 12 person bare"), "{err}");
}

#[test]
fn native_people_get_crops_from_boxes_and_focal_from_the_frame() {
    let p = PersonAnnotation {
        id: "d".into(),
        bbox: Some([100.0, 100.0, 200.0, 400.0]),
        keypoints_2d: Some(Keypoints2d {
            layout: JointLayout::Coco17,
            points: vec![[150.0, 120.0, 1.0]; 17],
        }),
        ..Default::default()
    };
    let mut f = frame(vec![p]);
    f.intrinsics = Some(Intrinsics { fx: 1158.0, fy: 1158.0, cx: 960.0, cy: 540.0 });
    let opts = SampleOptions { branch: GtBranch::Auto, features: false, ..Default::default() };
    let s = build_chunk(&f, &opts, None, 0).expect("2D-only sample");
    let q = &s.people[0];
    // CLIFF window: centre of the box, scale 1.1 · max(100·256/192, 300) / 200.
    assert_eq!((q.center, q.scale), ([150.0, 250.0], (1.1 * 300.0 / 200.0) as f32));
    assert_eq!(q.focal, 1158.0);
    assert!(!q.has_3d && !q.has_smpl && q.feature.is_empty());
    assert_eq!(q.keypoints_2d[0], [0.0, ((120.0 - 250.0) / 256.0) as f32, 1.0]);
    assert_eq!(q.keypoints_2d[20], [(-150.0 / 256.0) as f32, (-250.0 / 256.0) as f32, 0.0]);
    // SPIN window: square, no rescale.
    let spin = SampleOptions { crop: CropStyle::Spin, ..opts };
    assert_eq!(build_chunk(&f, &spin, None, 0).expect("spin").people[0].scale, 1.5);
    // Without intrinsics: the image diagonal.
    f.intrinsics = None;
    let q = build_chunk(&f, &opts, None, 0).expect("diag").people[0].clone();
    assert_eq!(q.focal, (1920.0f64.hypot(1080.0)) as f32);
    // Features requested but absent: an error naming the person.
    let err =
        build_chunk(&f, &SampleOptions { features: true, ..opts }, None, 0).expect_err("feature");
    assert!(err.to_string().contains("person d: no backbone feature"), "{err}");
}

#[test]
fn the_surrogate_smpl_layer_gives_halpe_joints_consistent_with_the_fit() {
    let device = Device::flex();
    let body = SmplHalpe::new(&BodyModel::surrogate(), &device).expect("surrogate has Halpe");
    let params = SmplParams { pose: vec![0.0; 72], betas: vec![0.0; 10], translation: None };
    let joints = body.halpe_joints(&[&params]).expect("joints");
    assert_eq!(joints.len(), 1);
    // Zero pose: the head top is above the ankles (y up in SMPL's frame: larger y).
    assert!(joints[0][17][1] > joints[0][15][1] + 1.0);
    let t = [-0.1, 0.2, 7.0];
    let mut p = projected_person("s", t, 0.0, &joints[0]);
    p.smpl = Some(params);
    let s =
        build_chunk(&frame(vec![p]), &SampleOptions::default(), Some(&body), 0).expect("sample");
    for (a, b) in s.people[0].cam_t.iter().zip(t) {
        assert!((f64::from(*a) - b).abs() < 1e-3, "{:?}", s.people[0].cam_t);
    }
    let no_halpe = BodyModel { halpe: None, ..BodyModel::surrogate() };
    assert!(SmplHalpe::new(&no_halpe, &device).is_err());
}

#[test]
fn annotated_torso_centres_reach_the_samples_and_the_batch() {
    // GigaCrowd's torso_center is what PA-PPDS and its PCOD compare; it must survive
    // create_data and collate (people without one keep None / a zero flag).
    let dir = std::env::temp_dir().join(format!("grouprec-torso-{}", std::process::id()));
    let root = crate::fixtures::example_gigacrowd(&dir).expect("fixture");
    let ds = crate::gigacrowd::GigaCrowd::open(&crate::gigacrowd::GigaCrowdOptions {
        name: "GigaCrowd".into(),
        root,
        split: crate::annotation::Split::Test,
        scenes: None,
    })
    .expect("open");
    let frame = crate::annotation::Dataset::frame(&ds, 0).expect("frame");
    let annotated: Vec<Option<[f64; 3]>> = frame.people.iter().map(|p| p.torso_center).collect();
    assert!(annotated.iter().any(Option::is_some), "fixture without torso centres");
    let opts = SampleOptions { branch: GtBranch::Auto, features: false, ..Default::default() };
    let samples = build_samples(&frame, &opts, None).expect("samples");
    let got: Vec<Option<[f32; 3]>> =
        samples.iter().flat_map(|s| s.people.iter().map(|p| p.torso)).collect();
    let want: Vec<Option<[f32; 3]>> =
        annotated.iter().map(|t| t.map(|t| t.map(|v| v as f32))).collect();
    assert_eq!(got, want);
    let batch = crate::sample::collate(&samples, 8).expect("collate");
    for (k, t) in want.iter().enumerate() {
        let row = &batch.gt_torso[k * 4..k * 4 + 4];
        match t {
            Some(t) => assert_eq!(row, &[t[0], t[1], t[2], 1.0]),
            None => assert_eq!(row, &[0.0; 4]),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
