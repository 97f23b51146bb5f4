//! The reconstruction pipeline against the model itself (random weights; the pipeline must
//! hand the model what the official loader would and read back what it returns), and the
//! exports read back.
#![allow(clippy::unwrap_used)]

use burn::prelude::*;
use grouprec_image::crops::{Rgb, RgbImage, cliff_crop, spin_crop};
use grouprec_model::full::{Appearance, GroupRecInput};
use grouprec_model::{GroupRec, GumbelNoise, ModelKind};
use grouprec_smpl::{BodyModel, Smpl};

use crate::camera::{CameraChoice, ImageCamera};
use crate::export::{joints_npz, smplx_npz};
use crate::reconstruct::{ImageJob, PersonBox, Reconstructor};

fn photo() -> RgbImage {
    RgbImage::from_fn(640, 480, |x, y| {
        Rgb([(x % 251) as u8, (y % 241) as u8, ((x * y) % 239) as u8])
    })
}

/// `n` boxes in a row across the image (the last ones partly outside it).
fn boxes(n: usize) -> Vec<PersonBox> {
    (0..n)
        .map(|i| {
            let x = 20.0 + 70.0 * i as f64;
            PersonBox {
                bbox: [x, 100.0 + 5.0 * i as f64, x + 60.0, 300.0],
                score: 1.0 - 0.01 * i as f64,
            }
        })
        .collect()
}

fn flex() -> Device {
    grouprec_device::flex()
}

/// The input the official loader builds for `boxes`, one sample of 8 slots (of all of them
/// when there are more: the whole-crowd mode's one sample per image).
fn official_input(
    img: &RgbImage,
    boxes: &[PersonBox],
    camera: ImageCamera,
    kind: ModelKind,
    device: &Device,
) -> GroupRecInput {
    let n = boxes.len().max(8);
    let crops: Vec<_> = boxes
        .iter()
        .map(|b| match kind {
            ModelKind::RelationJoint => spin_crop(img, b.bbox).unwrap(),
            _ => cliff_crop(img, b.bbox).unwrap(),
        })
        .collect();
    let (rows, cols) = (crops[0].rows, crops[0].cols);
    let mut data = vec![0.0f32; n * 3 * rows * cols];
    let (mut valid, mut center, mut scale) =
        (vec![0.0f32; n], vec![0.0f32; 2 * n], vec![0.0f32; n]);
    let (mut h, mut w, mut f) = (vec![0.0f32; n], vec![0.0f32; n], vec![1.0f32; n]);
    for (i, c) in crops.iter().enumerate() {
        data[i * 3 * rows * cols..(i + 1) * 3 * rows * cols].copy_from_slice(&c.data);
        valid[i] = 1.0;
        center[2 * i] = c.center[0] as f32;
        center[2 * i + 1] = c.center[1] as f32;
        scale[i] = c.scale as f32;
        h[i] = img.height() as f32;
        w[i] = img.width() as f32;
        f[i] = camera.focal as f32;
    }
    let t = |v: Vec<f32>| Tensor::<1>::from_floats(v.as_slice(), device).reshape([1, n]);
    GroupRecInput {
        appearance: Appearance::Crops(
            Tensor::<1>::from_floats(data.as_slice(), device).reshape([1, n, 3, rows, cols]),
        ),
        slots: grouprec_model::Slots {
            valid: t(valid),
            center: Tensor::<1>::from_floats(center.as_slice(), device).reshape([1, n, 2]),
            scale: t(scale),
            img_h: t(h),
            img_w: t(w),
            focal: t(f),
        },
    }
}

fn reconstructor<'a>(
    model: &'a GroupRec,
    smpl: &'a Smpl,
    samples_per_forward: usize,
) -> Reconstructor<'a> {
    Reconstructor {
        model,
        smpl,
        device: flex(),
        samples_per_forward,
        noise_seed: None,
        progress: None,
    }
}

fn host2(t: Tensor<2>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn smpl_people_are_what_the_model_predicts_chunked_in_detection_order() {
    let device = flex();
    let model = GroupRec::official(ModelKind::Relation, &device);
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let img = photo();
    let camera = CameraChoice::Diagonal.resolve(640, 480).unwrap();
    let given = boxes(10);
    let r = reconstructor(&model, &smpl, 1);
    let rec = r.reconstruct(&[ImageJob { image: &img, boxes: &given, camera }]).unwrap().remove(0);
    // More people than slots: everyone comes back, 8 in sample 0, 2 in sample 1, in order.
    assert_eq!((rec.people.len(), rec.samples, rec.skipped.len()), (10, 2, 0));
    for (i, p) in rec.people.iter().enumerate() {
        assert_eq!((p.group.sample, p.group.slot), (i / 8, i % 8));
        assert_eq!(p.bbox, given[i].bbox);
    }
    // Each sample is exactly the official input; outputs are the model's own.
    for (s, people) in [(0usize, 0..8), (1, 8..10)] {
        let input =
            official_input(&img, &given[people.clone()], camera, ModelKind::Relation, &device);
        let pred = model.predict(&input, GumbelNoise::Off, &smpl).unwrap();
        let cam_t = host2(pred.pred_cam_t);
        let pose = host2(pred.pred_pose);
        let kp: Vec<f32> = pred.pred_keypoints_2d.into_data().iter::<f32>().collect();
        let centers: Vec<f32> = input.slots.center.into_data().iter::<f32>().collect();
        for (k, i) in people.enumerate() {
            let p = &rec.people[i];
            assert_eq!(p.group.sample, s);
            for a in 0..3 {
                assert!(close(p.translation[a], cam_t[3 * k + a], 1e-5), "person {i} translation");
            }
            assert!(
                p.pose
                    .as_ref()
                    .unwrap()
                    .iter()
                    .zip(&pose[72 * k..72 * k + 72])
                    .all(|(a, b)| close(*a, *b, 1e-5))
            );
            // The JSON keypoints are the pinhole projection of the 3D joints …
            for (j, kp2) in p.keypoints_2d.iter().enumerate() {
                assert_eq!(*kp2, camera.project(p.joints_3d[j]));
                // … and agree with the official projection (relative to the crop centre / 256).
                for a in 0..2 {
                    let official = kp[(k * 26 + j) * 2 + a] * 256.0 + centers[2 * k + a];
                    assert!(
                        (kp2[a] - official).abs() < 0.05,
                        "person {i} joint {j}: {kp2:?} vs {official}"
                    );
                }
            }
            // Mesh and joints are placed at the translation.
            let v = p.vertices.as_ref().unwrap();
            assert_eq!(v.len(), smpl.num_vertices());
        }
    }
    // The npz holds the same parameters.
    let npz = smplx_npz(&rec).unwrap();
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(npz)).unwrap();
    let mut names: Vec<String> = archive.file_names().map(|n| n.unwrap().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["betas.npy", "body_pose.npy", "global_orient.npy", "transl.npy"]);
    let read = |archive: &mut zip::ZipArchive<std::io::Cursor<Vec<u8>>>, name: &str| {
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut archive.by_name(name).unwrap(), &mut bytes).unwrap();
        let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
        (npy.shape().to_vec(), npy.into_vec::<f32>().unwrap())
    };
    let (shape, transl) = read(&mut archive, "transl.npy");
    assert_eq!(shape, [10, 3]);
    assert_eq!(&transl[27..30], &rec.people[9].translation);
    let (shape, body) = read(&mut archive, "body_pose.npy");
    assert_eq!(shape, [10, 69]);
    assert_eq!(&body[..69], &rec.people[0].pose.as_ref().unwrap()[3..]);
}

#[test]
fn the_joint_model_gives_its_14_joints_and_bad_boxes_are_skipped() {
    let device = flex();
    let model = GroupRec::official(ModelKind::RelationJoint, &device);
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let img = photo();
    let camera = CameraChoice::Jta.resolve(640, 480).unwrap();
    let mut given = boxes(3);
    given.insert(1, PersonBox { bbox: [50.0, 50.0, 50.0, 90.0], score: 0.9 });
    given.push(PersonBox { bbox: [f64::NAN, 0.0, 10.0, 10.0], score: 0.5 });
    let r = reconstructor(&model, &smpl, 4);
    let rec = r.reconstruct(&[ImageJob { image: &img, boxes: &given, camera }]).unwrap().remove(0);
    assert_eq!(rec.people.len(), 3);
    assert_eq!(rec.skipped.len(), 2);
    assert!(rec.skipped[0].reason.contains("width"), "{:?}", rec.skipped);
    // The skipped box leaves no hole: the people keep consecutive slots.
    assert_eq!(rec.people.iter().map(|p| p.group.slot).collect::<Vec<_>>(), [0, 1, 2]);
    let kept: Vec<PersonBox> = [0, 2, 3].iter().map(|&i| given[i]).collect();
    // JTA's principal point (960, 540) is not this image's centre: the model sees a virtual
    // 1920×1080 image, exactly as the official demo on a JTA frame.
    let mut input = official_input(&img, &kept, camera, ModelKind::RelationJoint, &device);
    input.slots.img_w = input.slots.img_w.clone().clamp(1920.0, 1920.0) * input.slots.valid.clone();
    input.slots.img_h = input.slots.img_h.clone().clamp(1080.0, 1080.0) * input.slots.valid.clone();
    let pred = model.predict_joints(&input, GumbelNoise::Off).unwrap();
    let cam_t = host2(pred.pred_cam_t);
    let joints: Vec<f32> = pred.pred_joints.into_data().iter::<f32>().collect();
    for (k, p) in rec.people.iter().enumerate() {
        assert!(p.pose.is_none() && p.vertices.is_none());
        assert_eq!(p.joints_3d.len(), 14);
        for (j, joint) in p.joints_3d.iter().enumerate() {
            for a in 0..3 {
                let want = joints[(k * 26 + 5 + j) * 3 + a] + cam_t[3 * k + a];
                assert!(close(joint[a], want, 1e-5), "person {k} joint {j}");
            }
        }
    }
    let npz = joints_npz(&rec).unwrap();
    let archive = zip::ZipArchive::new(std::io::Cursor::new(npz)).unwrap();
    assert_eq!(archive.len(), 5);
    assert!(smplx_npz(&rec).is_err(), "the joint model has no SMPL parameters");
}

#[test]
fn an_image_without_people_runs_no_model_and_gives_an_empty_result() {
    let device = flex();
    let model = GroupRec::official(ModelKind::RelationJoint, &device);
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let img = photo();
    let camera = CameraChoice::Diagonal.resolve(640, 480).unwrap();
    let r = reconstructor(&model, &smpl, 4);
    let recs = r.reconstruct(&[ImageJob { image: &img, boxes: &[], camera }]).unwrap();
    assert_eq!(recs.len(), 1);
    assert!(recs[0].people.is_empty() && recs[0].skipped.is_empty());
    assert_eq!(recs[0].samples, 0);
    let npz = joints_npz(&recs[0]).unwrap();
    assert_eq!(zip::ZipArchive::new(std::io::Cursor::new(npz)).unwrap().len(), 5);
}

#[test]
fn a_model_without_backbone_is_refused() {
    let device = flex();
    let model = GroupRec::official(ModelKind::RelationHead, &device);
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let img = photo();
    let camera = CameraChoice::Diagonal.resolve(640, 480).unwrap();
    let r = reconstructor(&model, &smpl, 4);
    let err = r.reconstruct(&[ImageJob { image: &img, boxes: &boxes(2), camera }]).unwrap_err();
    assert!(err.to_string().contains("no image backbone"), "{err}");
}

#[test]
fn a_person_with_a_non_finite_value_is_not_finite() {
    use crate::schema::GroupSlot;
    let person = crate::Person {
        bbox: [0.0, 0.0, 1.0, 1.0],
        score: 1.0,
        group: GroupSlot { sample: 0, slot: 0 },
        pose: Some(vec![0.0; 72]),
        betas: Some(vec![0.0; 10]),
        translation: [0.0, 0.0, 5.0],
        joints_3d: vec![[0.0, 0.0, 5.0]; 26],
        keypoints_2d: vec![[1.0, 1.0]; 26],
        vertices: Some(vec![[0.0, 0.0, 5.0]; 4]),
        track_id: None,
    };
    assert!(person.is_finite());
    let mut bad = person.clone();
    bad.betas.as_mut().unwrap()[3] = f32::NAN;
    assert!(!bad.is_finite());
    let mut bad = person.clone();
    bad.vertices.as_mut().unwrap()[2][1] = f32::INFINITY;
    assert!(!bad.is_finite());
    let mut bad = person;
    bad.keypoints_2d[0][0] = f32::NAN;
    assert!(!bad.is_finite());
}

#[test]
fn the_whole_crowd_mode_reasons_over_every_person_of_an_image_in_one_sample() {
    let device = flex();
    let mut config = grouprec_model::ModelConfig::official(ModelKind::RelationJoint);
    config.relation = grouprec_model::RelationMode::Neighbourhoods;
    let model = GroupRec::new(&config, &device).unwrap();
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let img = photo();
    let camera = CameraChoice::Diagonal.resolve(640, 480).unwrap();
    let given = boxes(10);
    // one sample per forward: the backbone runs over the 10 crops in pieces of 8
    let r = reconstructor(&model, &smpl, 1);
    let rec = r.reconstruct(&[ImageJob { image: &img, boxes: &given, camera }]).unwrap().remove(0);
    assert_eq!((rec.people.len(), rec.samples), (10, 1));
    for (i, p) in rec.people.iter().enumerate() {
        assert_eq!((p.group.sample, p.group.slot, p.bbox), (0, i, given[i].bbox));
    }
    // the model over the whole crowd as one [1, 10] input
    let input = official_input(&img, &given, camera, ModelKind::RelationJoint, &device);
    let pred = model.predict_joints(&input, GumbelNoise::Off).unwrap();
    let cam_t = host2(pred.pred_cam_t);
    for (i, p) in rec.people.iter().enumerate() {
        for a in 0..3 {
            assert!(close(p.translation[a], cam_t[3 * i + a], 1e-4), "person {i}: {p:?}");
        }
    }
    // an image without people gives no sample
    let none = r.reconstruct(&[ImageJob { image: &img, boxes: &[], camera }]).unwrap().remove(0);
    assert_eq!((none.people.len(), none.samples), (0, 0));
}

#[test]
fn the_crowd_views_are_framed_on_the_bulk_of_a_crowd_not_on_a_stray_person() {
    use crate::schema::GroupSlot;
    let person = |t: [f32; 3]| crate::Person {
        bbox: [0.0, 0.0, 1.0, 1.0],
        score: 1.0,
        group: GroupSlot { sample: 0, slot: 0 },
        pose: None,
        betas: None,
        translation: t,
        joints_3d: Vec::new(),
        keypoints_2d: Vec::new(),
        vertices: Some(vec![t]),
        track_id: None,
    };
    let mut people: Vec<crate::Person> =
        (0..99).map(|k| person([0.1 * k as f32, 0.0, 10.0 + 0.2 * k as f32])).collect();
    people.push(person([0.0, 0.0, 10_000.0])); // a wrong depth
    let rec = crate::Reconstruction { people, ..Default::default() };
    let points: Vec<[f32; 3]> = crate::scene::fit_points(&rec).collect();
    assert!(points.iter().all(|p| p[2] < 100.0), "the stray person is not framed");
    assert!(points.len() >= 90, "{}", points.len());
    // a small group is framed whole
    let few = crate::Reconstruction { people: rec.people[95..].to_vec(), ..Default::default() };
    assert_eq!(crate::scene::fit_points(&few).count(), 5);
}
