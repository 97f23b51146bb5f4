//! The pipeline end to end on synthetic photos with random weights and given boxes: the files
//! it writes, the failures it reports (each naming its image once), the crowd beyond the slots.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grouprec_image::{Rgb, RgbImage};
use grouprec_model::ModelKind;

use crate::pipeline::{list_images, unique_stems};
use crate::schema::SCHEMA_VERSION;
use crate::{BoxSource, ImageResult, ModelWeights, PersonBox, Pipeline, PipelineOptions};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-pipeline-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write_photo(path: &Path, w: u32, h: u32) {
    let img = RgbImage::from_fn(w, h, |x, y| {
        Rgb([(x % 200) as u8 + 30, (y % 180) as u8 + 40, ((x + y) % 97) as u8])
    });
    img.save(path).unwrap();
}

/// Boxes `[x, y, w, h]` of one file as a detections file gives them: corners, sorted by score
/// (the later, higher).
fn given(entries: &[(&str, &[[f64; 4]])]) -> BoxSource {
    let mut by_name = BTreeMap::new();
    for (name, boxes) in entries {
        let mut people: Vec<PersonBox> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| PersonBox {
                bbox: [b[0], b[1], b[0] + b[2], b[1] + b[3]],
                score: 0.5 + 0.01 * i as f64,
            })
            .collect();
        people.sort_by(|a, b| b.score.total_cmp(&a.score));
        by_name.insert((*name).to_owned(), people);
    }
    BoxSource::Given { origin: "boxes.json".into(), min_score: 0.0, by_name }
}

fn read_result(path: &Path) -> ImageResult {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_folder_with_an_unreadable_image_reports_it_once_and_writes_the_others() {
    let dir = scratch("folder");
    let photos = dir.join("photos");
    std::fs::create_dir_all(&photos).unwrap();
    write_photo(&photos.join("a.png"), 320, 240);
    write_photo(&photos.join("b.jpg"), 300, 200);
    std::fs::write(photos.join("broken.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    std::fs::write(photos.join("notes.txt"), b"not an image").unwrap();
    let boxes = given(&[
        ("a.png", &[[20.0, 30.0, 60.0, 150.0], [150.0, 40.0, 70.0, 160.0]]),
        ("broken.png", &[[0.0, 0.0, 10.0, 10.0]]),
    ]);
    let mut options = PipelineOptions::new(ModelKind::RelationJoint, ModelWeights::Random, boxes);
    options.samples_per_forward = 2;
    let pipeline = Pipeline::load(options, &grouprec_device::flex()).unwrap();
    assert!(pipeline.loaded().is_empty(), "random weights and given boxes read no file");
    let list = list_images(std::slice::from_ref(&photos)).unwrap();
    assert_eq!(list.images.len(), 3);
    let out = dir.join("out");
    let mut heard = Vec::new();
    let summary = pipeline
        .run(&list.images, &out, 2, |path, outcome| {
            heard.push((file_name(path), outcome.map_err(ToString::to_string)));
        })
        .unwrap();
    assert_eq!((summary.written, summary.people, summary.failed.len()), (2, 2, 1), "{heard:?}");
    assert_eq!(heard.len(), 3);
    let (path, err) = &summary.failed[0];
    assert!(path.ends_with("broken.png"));
    let text = err.to_string();
    assert_eq!(text.matches("broken.png").count(), 1, "the image once: {text}");
    assert!(text.contains("cannot decode"), "{text}");
    // a.png: two people, sorted by score (the second box scores higher).
    let ra = read_result(&out.join("a.json"));
    assert_eq!(ra.schema_version, SCHEMA_VERSION);
    assert_eq!((ra.image.width, ra.image.height), (320, 240));
    assert_eq!(ra.people.len(), 2);
    assert_eq!(ra.people[0].bbox, [150.0, 40.0, 220.0, 200.0]);
    assert!(ra.people.iter().all(|p| p.smpl.is_none() && p.joints_3d.len() == 14));
    assert_eq!(ra.joint_names.len(), 14);
    assert_eq!((ra.detector.source.as_str(), ra.model.weights.as_deref()), ("boxes", None));
    assert!((ra.camera.focal - 400.0).abs() < 1e-9, "diagonal of 320×240");
    for p in &ra.people {
        for (kp, j) in p.keypoints_2d.iter().zip(&p.joints_3d) {
            assert_eq!(*kp, ra.camera.camera().project(*j));
        }
    }
    assert!(out.join("a_joints.npz").is_file() && out.join("a_skeleton.png").is_file());
    // b.jpg: no boxes → an empty result, not an error.
    assert!(read_result(&out.join("b.json")).people.is_empty());
    assert!(!out.join("broken.json").exists());
    // Nothing half-written is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn file_name(path: &Path) -> String {
    crate::pipeline::file_name(path)
}

#[test]
fn smpl_outputs_hold_every_person_of_a_crowd_larger_than_the_slots() {
    let dir = scratch("smpl");
    let photo = dir.join("crowd.png");
    write_photo(&photo, 640, 360);
    let boxes: Vec<[f64; 4]> =
        (0..9).map(|i| [10.0 + 68.0 * i as f64, 60.0 + 4.0 * i as f64, 56.0, 200.0]).collect();
    let options = PipelineOptions::new(
        ModelKind::Relation,
        ModelWeights::Random,
        given(&[("crowd.png", &boxes)]),
    );
    let pipeline = Pipeline::load(options, &grouprec_device::flex()).unwrap();
    let output = pipeline.run_image(&photo).unwrap();
    assert_eq!(output.reconstruction.people.len(), 9);
    let out = dir.join("out");
    pipeline.write_outputs(&output, &out, "crowd").unwrap();
    let r = read_result(&out.join("crowd.json"));
    assert_eq!(r, output.result);
    assert_eq!(r.people.len(), 9);
    assert_eq!(r.people[8].group.sample, 1, "the ninth person is in the second sample");
    assert!(r.model.body_model.as_deref().is_some_and(|b| b.contains("surrogate")));
    assert_eq!(r.model.gumbel_noise, "off");
    assert_eq!(r.model.relation, "chunks of 8 in detection order (official)");
    for (i, p) in r.people.iter().enumerate() {
        let smpl = p.smpl.as_ref().unwrap();
        assert_eq!((smpl.pose.len(), smpl.betas.len(), p.joints_3d.len()), (72, 10, 26));
        // The OBJ is the camera-frame mesh: its vertices average near the translation.
        let obj = std::fs::read_to_string(out.join(format!("crowd/person_{i:03}.obj"))).unwrap();
        let v: Vec<[f32; 3]> = obj
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let c: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                [c[0], c[1], c[2]]
            })
            .collect();
        assert_eq!(v.len(), grouprec_smpl::BodyModel::surrogate().data.num_vertices);
        assert!(obj.lines().any(|l| l.starts_with("f ")));
        let mean_z = v.iter().map(|p| p[2]).sum::<f32>() / v.len() as f32;
        assert!(
            (mean_z - p.translation[2]).abs() < 1.0,
            "person {i}: {mean_z} vs {:?}",
            p.translation
        );
    }
    let glb = std::fs::read(out.join("crowd.glb")).unwrap();
    let gltf = gltf::Gltf::from_slice(&glb).unwrap();
    assert_eq!(gltf.meshes().count(), 9);
    assert_eq!(gltf.nodes().filter(|n| n.mesh().is_some()).count(), 9);
    for name in ["crowd_smpl.npz", "crowd_overlay.png", "crowd_side.png"] {
        assert!(out.join(name).is_file(), "{name}");
    }
    let overlay = image::open(out.join("crowd_overlay.png")).unwrap();
    assert_eq!((overlay.width(), overlay.height()), (640, 360));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn loading_refuses_what_would_fail_every_image() {
    let device = grouprec_device::flex();
    let boxes = || given(&[]);
    let head = PipelineOptions::new(ModelKind::RelationHead, ModelWeights::Random, boxes());
    let err = Pipeline::load(head, &device).unwrap_err().to_string();
    assert!(err.contains("image backbone"), "{err}");
    let dir = scratch("load");
    let missing = ModelWeights::Checkpoint(grouprec_io::CheckpointSpec::new(dir.join("w.pkl")));
    let err = Pipeline::load(PipelineOptions::new(ModelKind::Relation, missing, boxes()), &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("w.pkl") && err.contains("no such file"), "{err}");
    // A training checkpoint directory without its weights file is named by that file.
    let empty = ModelWeights::Checkpoint(grouprec_io::CheckpointSpec::new(&dir));
    let err = Pipeline::load(PipelineOptions::new(ModelKind::Relation, empty, boxes()), &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("model.safetensors"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn stems_stay_unique_and_folders_list_images_only() {
    let stems =
        unique_stems(&[PathBuf::from("a/x.jpg"), PathBuf::from("b/x.png"), PathBuf::from("y.png")]);
    assert_eq!(stems, ["x", "x_1", "y"]);
    let dir = scratch("list");
    for f in ["b.PNG", "a.jpg", "c.txt"] {
        std::fs::write(dir.join(f), b"").unwrap();
    }
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let found = list_images(&[dir.clone(), empty.clone()]).unwrap();
    assert_eq!(found.images, [dir.join("a.jpg"), dir.join("b.PNG")]);
    assert_eq!(found.empty_folders, [empty]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A one-class YOLOX of Nano's multipliers (random weights) written as official-key
/// safetensors.
fn tiny_detector_file(dir: &Path) -> PathBuf {
    let config =
        grouprec_detect::YoloxConfig { depth: 0.33, width: 0.25, num_classes: 1, depthwise: false };
    let path = dir.join("yolox_tiny.safetensors");
    let model = config.init(&grouprec_device::flex());
    std::fs::write(&path, model.export_safetensors().unwrap()).unwrap();
    path
}

#[test]
fn tiled_detection_is_what_the_pipeline_reconstructs() {
    use grouprec_detect::tiles::{SliceSize, TileOptions};
    use grouprec_detect::{Detector, DetectorOptions};

    let device = grouprec_device::flex();
    let dir = scratch("tiles");
    let photo = dir.join("wide.png");
    write_photo(&photo, 160, 64);
    let spec = grouprec_io::CheckpointSpec::new(tiny_detector_file(&dir));
    let detector_options = DetectorOptions { preprocessing: None, input_hw: Some([64, 64]) };
    let tiles = TileOptions { slice: SliceSize::Auto, ..TileOptions::default() };
    let source = |tiles| BoxSource::Detector {
        spec: spec.clone(),
        options: detector_options,
        tiles: Some(tiles),
    };
    let options =
        PipelineOptions::new(ModelKind::RelationJoint, ModelWeights::Random, source(tiles));
    let pipeline = Pipeline::load(options, &device).unwrap();
    let line = &pipeline.loaded()[0];
    let described =
        "; SAHI tiles auto = 64x64, overlap 0.2, greedynmm ios 0.5, with the full-image pass";
    assert!(line.ends_with(described), "{line}");
    let (detector, _) = Detector::from_spec(&spec, detector_options, &device).unwrap();
    let image = grouprec_image::read_rgb(&photo).unwrap();
    let expected = detector.detect_tiled(&image, &tiles).unwrap();
    let output = pipeline.run_image(&photo).unwrap();
    // every tiled box is a person, in detection order, or (degenerate) a skipped box
    let r = &output.result;
    assert!(!r.people.is_empty(), "the random detector finds someone");
    let skipped: Vec<[f64; 4]> = r.skipped.iter().map(|s| s.bbox).collect();
    let kept: Vec<[f64; 4]> =
        expected.iter().map(|p| p.bbox).filter(|b| !skipped.contains(b)).collect();
    assert_eq!(r.people.iter().map(|p| p.bbox).collect::<Vec<_>>(), kept);
    assert_eq!(r.people.len() + skipped.len(), expected.len());
    assert!(output.result.detector.source.contains("SAHI tiles auto = 64x64"));
    // options that would fail every image fail the load
    let bad = PipelineOptions::new(
        ModelKind::RelationJoint,
        ModelWeights::Random,
        source(TileOptions { overlap_h: 1.0, ..tiles }),
    );
    let err = Pipeline::load(bad, &device).unwrap_err().to_string();
    assert!(err.contains("tiled detection: overlap height ratio 1"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
