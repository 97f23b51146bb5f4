use super::*;
use crate::annotation::Dataset;
use crate::fixtures::{f32_array, f64_array, to_pickle};
use grouprec_pickle::write::Py;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-official-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn arr(shape: &[usize], f: impl Fn(usize) -> f64) -> Py {
    let n = shape.iter().product();
    let values: Vec<f64> = (0..n).map(f).collect();
    f64_array(shape, &values)
}

/// A person dict as the official files hold it.
fn person(extra: Vec<(&str, Py)>) -> Py {
    let mut d = vec![
        (Py::str("halpe_joints_2d"), arr(&[26, 3], |i| if i % 3 == 2 { 0.5 } else { i as f64 })),
        (Py::str("pose"), arr(&[72], |i| i as f64 * 0.01)),
        (Py::str("betas"), arr(&[10], |i| -(i as f64))),
        (
            Py::str("intri"),
            arr(&[3, 3], |i| [1000.0, 0.0, 960.0, 0.0, 1001.0, 540.0, 0.0, 0.0, 1.0][i]),
        ),
        (
            Py::str("bbox"),
            Py::List(vec![Py::Float(10.0), Py::Float(20.0), Py::Int(110), Py::Int(220)]),
        ),
        (
            Py::str("gt_box_cliff_features_hr48"),
            f32_array(&[2048], &(0..2048).map(|i| i as f32).collect::<Vec<_>>()),
        ),
        (Py::str("gt_center"), arr(&[2], |i| [60.0, 120.0][i])),
        (Py::str("gt_patch_scale"), Py::Float(1.1)),
    ];
    for (k, v) in extra {
        d.push((Py::str(k), v));
    }
    Py::Dict(d)
}

fn frame(people: Vec<(Py, Py)>) -> Py {
    let mut d = vec![
        (Py::str("img_path"), Py::str("images/seq0/000001.jpg")),
        (Py::str("h_w"), Py::Tuple(vec![Py::Int(1080), Py::Int(1920)])),
    ];
    d.extend(people);
    Py::Dict(d)
}

fn open(dir: &Path, name: &str, value: &Py) -> Result<OfficialPkl, DataError> {
    let file = dir.join("annot/test.pkl");
    std::fs::create_dir_all(dir.join("annot")).expect("annot dir");
    std::fs::write(&file, to_pickle(value).expect("pickles")).expect("write pkl");
    OfficialPkl::open_dir(name, dir, Split::Test)
}

#[test]
fn smpl_dataset_fields_decode_to_frame_annotations() {
    let dir = scratch("smpl");
    let value = Py::List(vec![
        Py::List(vec![
            frame(vec![(Py::Int(0), person(vec![])), (Py::str("p1"), person(vec![]))]),
            frame(vec![]),
        ]),
        Py::List(vec![]),
        Py::List(vec![frame(vec![(Py::Int(7), person(vec![]))])]),
    ]);
    let ds = open(&dir, "COCO", &value).expect("opens");
    assert_eq!(ds.len(), 3);
    assert_eq!(ds.split(), Split::Test);
    let f = ds.frame(0).expect("frame 0");
    assert_eq!((f.width, f.height), (1920, 1080));
    assert_eq!(f.image.as_deref(), Some(dir.join("images/seq0/000001.jpg").as_path()));
    assert_eq!((f.sequence.as_str(), f.frame.as_str()), ("0", "0"));
    assert_eq!(f.people.len(), 2);
    assert_eq!(f.people[0].id, "0");
    assert_eq!(f.people[1].id, "p1");
    let p = &f.people[0];
    let kp = p.keypoints_2d.as_ref().expect("keypoints");
    assert_eq!(kp.layout, JointLayout::Halpe26);
    assert_eq!(kp.points[1], [3.0, 4.0, 0.5]);
    let smpl = p.smpl.as_ref().expect("smpl");
    assert_eq!(smpl.pose[71], 71.0 * 0.01);
    assert_eq!(smpl.betas[9], -9.0);
    assert_eq!(p.focal, Some(1000.0));
    assert_eq!(f.intrinsics, Some(Intrinsics { fx: 1000.0, fy: 1001.0, cx: 960.0, cy: 540.0 }));
    assert_eq!(p.bbox, Some([10.0, 20.0, 110.0, 220.0]));
    assert_eq!(p.crop, Some(CropWindow { center: [60.0, 120.0], scale: 1.1 }));
    assert_eq!(p.feature.as_ref().map(|f| (f.len(), f[2047])), Some((2048, 2047.0)));
    assert!(p.joints_3d.is_none(), "SMPL datasets read no 3D key");
    // The empty frame is kept (the sample builder skips it); the empty sequence adds nothing.
    assert!(ds.frame(1).expect("frame 1").people.is_empty());
    assert_eq!(ds.frame(2).expect("frame 2").sequence, "2");
    assert!(ds.frame(3).is_err());
}

#[test]
fn joint_datasets_read_their_3d_key_and_derive_conf_from_three_columns() {
    let dir = scratch("joints");
    // Panoptic: 17×4 with a confidence column.
    let h36m = arr(&[17, 4], |i| if i % 4 == 3 { (i / 4 % 2) as f64 } else { 0.1 * i as f64 });
    let value = Py::List(vec![Py::List(vec![frame(vec![(
        Py::Int(0),
        person(vec![("h36m_joints_3d", h36m)]),
    )])])]);
    let ds = open(&dir, "Panoptic", &value).expect("panoptic");
    let j = ds.frame(0).expect("frame").people[0].joints_3d.clone().expect("joints");
    assert_eq!(j.layout, JointLayout::H36m17);
    assert_eq!(j.points[1], [0.4, 0.5, 0.6000000000000001, 1.0]);
    assert_eq!(j.points[2][3], 0.0);
    // JTA: 26×3; a zero row gets conf 0, a row summing to zero but not zero also... gets 0
    // (|x + y + z| > 0 is the official rule), any other row conf 1.
    let halpe = arr(&[26, 3], |i| match i / 3 {
        0 => 0.0,
        1 => [1.0, -1.0, 0.0][i % 3],
        _ => 1.0 + i as f64,
    });
    let jta3d = arr(&[22, 3], |i| i as f64);
    let jta2d = arr(&[22, 3], |i| 2.0 * i as f64);
    let value = Py::List(vec![Py::List(vec![frame(vec![(
        Py::Int(3),
        person(vec![
            ("halpe_joints_3d", halpe),
            ("JTA_joints_3d", jta3d),
            ("JTA_joints_2d", jta2d),
        ]),
    )])])]);
    let ds = open(&dir, "JTA", &value).expect("jta");
    let p = ds.frame(0).expect("frame").people[0].clone();
    let j = p.joints_3d.expect("halpe joints");
    assert_eq!(j.layout, JointLayout::Halpe26);
    assert_eq!(j.points[0][3], 0.0);
    assert_eq!(j.points[1][3], 0.0);
    assert_eq!(j.points[2], [7.0, 8.0, 9.0, 1.0]);
    let e = p.eval_joints_3d.expect("JTA_joints_3d");
    assert_eq!((e.layout, e.points[21]), (JointLayout::Jta22, [63.0, 64.0, 65.0, 1.0]));
    assert_eq!(p.eval_keypoints_2d.expect("JTA_joints_2d").points[1], [6.0, 8.0, 10.0]);
    // A Panoptic_* name is not a joint dataset under the official (exact) rule.
    assert_eq!(OfficialJoints::for_dataset("Panoptic_haggling1"), OfficialJoints::Smpl);
}

#[test]
fn jta_evaluation_joints_have_no_sum_test() {
    // `eval_utils.jta()` keeps every JTA_useful row its 2D test passes: a row summing to zero
    // (1, −1, 0) or all zeros is a joint like any other (conf 1), unlike the training joints'
    // |x + y + z| > 0.
    let dir = scratch("jta-eval-conf");
    let row = |i: usize| match i / 3 {
        0 => [1.0, -1.0, 0.0][i % 3],
        1 => 0.0,
        _ => i as f64,
    };
    let value = Py::List(vec![Py::List(vec![frame(vec![(
        Py::Int(0),
        person(vec![
            ("halpe_joints_3d", arr(&[26, 3], |i| 1.0 + i as f64)),
            ("JTA_joints_3d", arr(&[22, 3], row)),
            ("JTA_joints_2d", arr(&[22, 3], |i| i as f64)),
        ]),
    )])])]);
    let ds = open(&dir, "JTA", &value).expect("jta");
    let e = ds.frame(0).expect("frame").people[0].eval_joints_3d.clone().expect("eval joints");
    assert_eq!((e.points[0], e.points[1][3]), ([1.0, -1.0, 0.0, 1.0], 1.0));
    assert!(e.points.iter().all(|q| q[3] == 1.0));
}

#[test]
fn missing_or_malformed_fields_name_file_record_and_field() {
    let dir = scratch("errors");
    let file = dir.join("annot/test.pkl");
    let check = |value: Py, name: &str, needle: &str| {
        let err = open(&dir, name, &value).expect_err("must fail").to_string();
        assert!(err.contains(&file.display().to_string()), "{err}");
        assert!(err.contains(needle), "{needle:?} not in {err}");
    };
    let mut p = person(vec![]);
    if let Py::Dict(d) = &mut p {
        d.retain(|(k, _)| *k != Py::str("betas"));
    }
    check(
        Py::List(vec![Py::List(vec![frame(vec![(Py::Int(5), p)])])]),
        "COCO",
        "sequence 0 frame 0 person 5: field `betas`: missing",
    );
    check(
        Py::List(vec![Py::List(vec![frame(vec![(Py::Int(0), person(vec![]))])])]),
        "Panoptic",
        "field `h36m_joints_3d`: missing",
    );
    let bad = person(vec![("halpe_joints_3d", arr(&[25, 3], |_| 1.0))]);
    check(
        Py::List(vec![Py::List(vec![frame(vec![(Py::Int(0), bad)])])]),
        "JTA",
        "shape [25, 3], expected [26, 3] or [26, 4]",
    );
    let mut p = person(vec![]);
    if let Py::Dict(d) = &mut p {
        d.retain(|(k, _)| *k != Py::str("pose"));
        d.push((Py::str("pose"), Py::None));
    }
    check(
        Py::List(vec![Py::List(vec![frame(vec![(Py::Int(0), p)])])]),
        "COCO",
        "field `pose`: is None",
    );
    let f = Py::Dict(vec![(Py::str("img_path"), Py::str("x.jpg"))]);
    check(Py::List(vec![Py::List(vec![f])]), "COCO", "sequence 0 frame 0: field `h_w`: missing");
    check(Py::Dict(vec![]), "COCO", "top level");
    assert!(matches!(annotation_path(&dir, Split::Val), Err(DataError::Config(_))));
}
