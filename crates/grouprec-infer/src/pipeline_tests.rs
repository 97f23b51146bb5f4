//! The pipeline end to end on synthetic photos with random weights and given boxes: the files
//! it writes, the failures it reports (each naming its image once), the crowd beyond the slots.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grouprec_image::{Rgb, RgbImage};
use grouprec_model::ModelKind;

use crate::pipeline::{ResultFiles, list_images, unique_stems};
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
    for name in ["crowd_smpl.npz", "crowd_overlay.png", "crowd_side.png", "crowd_top.png"] {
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
    let found = detector.detect_tiled_with(&image, &tiles, &mut |_, _| {}).unwrap();
    let expected = found.boxes;
    assert_eq!(detector.detect_tiled(&image, &tiles).unwrap(), expected);
    let output = pipeline.run_image(&photo).unwrap();
    // 160 × 64 in 64 × 64 slices at 0.2 overlap: x = 0, 52 and 96 (pulled back inside)
    let counts = crate::schema::TileCounts {
        slices: 3,
        full_image_pass: true,
        boxes_before_merge: found.before_merge,
    };
    assert_eq!(output.result.detector.tiles, Some(counts));
    assert!(
        found.before_merge > expected.len(),
        "{} merged into {}",
        found.before_merge,
        expected.len()
    );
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

/// The run tells its progress: every slice batch of a tiled detection, then every backbone
/// pass, each count rising to its total.
#[test]
fn a_run_tells_its_slices_and_people() {
    use std::cell::RefCell;
    use std::rc::Rc;

    use grouprec_detect::DetectorOptions;
    use grouprec_detect::tiles::{SliceSize, TileOptions};

    use crate::Progress;

    let dir = scratch("progress");
    let photo = dir.join("wide.png");
    write_photo(&photo, 200, 64);
    let spec = grouprec_io::CheckpointSpec::new(tiny_detector_file(&dir));
    let tiles = TileOptions { slice: SliceSize::Auto, batch: 2, ..TileOptions::default() };
    let source = BoxSource::Detector {
        spec,
        options: DetectorOptions { preprocessing: None, input_hw: Some([64, 64]) },
        tiles: Some(tiles),
    };
    let mut options = PipelineOptions::new(ModelKind::RelationJoint, ModelWeights::Random, source);
    options.samples_per_forward = 1;
    let mut pipeline = Pipeline::load(options, &grouprec_device::flex()).unwrap();
    let heard = Rc::new(RefCell::new(Vec::new()));
    let sink = Rc::clone(&heard);
    pipeline.set_progress(move |p| sink.borrow_mut().push(p));
    let output = pipeline.run_image(&photo).unwrap();
    let heard = heard.borrow();
    // 200 × 64 in 64 × 64 slices at 0.2 overlap: 4 columns, one row, 2 slices per pass
    let slices: Vec<Progress> =
        heard.iter().copied().filter(|p| matches!(p, Progress::Slices { .. })).collect();
    assert_eq!(
        slices,
        [Progress::Slices { done: 2, total: 4 }, Progress::Slices { done: 4, total: 4 }]
    );
    let people = output.reconstruction.people.len();
    assert!(people > 8, "the random detector finds a crowd: {people}");
    let passes: Vec<(usize, usize)> = heard
        .iter()
        .filter_map(|p| match *p {
            Progress::People { done, total } => Some((done, total)),
            Progress::Slices { .. } => None,
        })
        .collect();
    // one sample of 8 per forward pass
    let expected: Vec<(usize, usize)> =
        (1..=people.div_ceil(8)).map(|k| ((8 * k).min(people), people)).collect();
    assert_eq!(passes, expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The PNG bytes of a header declaring `width × height` RGB8 pixels and an empty data chunk:
/// what [`grouprec_image::stored_dimensions`] reads.
fn png_header(width: u32, height: u32) -> Vec<u8> {
    let chunk = |kind: &[u8], data: &[u8]| {
        let body: Vec<u8> = kind.iter().chain(data).copied().collect();
        let mut crc = 0xffff_ffffu32;
        for &b in &body {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
            }
        }
        let mut out = (data.len() as u32).to_be_bytes().to_vec();
        out.extend(body);
        out.extend((!crc).to_be_bytes());
        out
    };
    let mut ihdr = width.to_be_bytes().to_vec();
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(b"IDAT", &[]));
    png.extend(chunk(b"IEND", &[]));
    png
}

/// Batches close at `batch_images` or when their decoded bytes would pass the bound: a
/// gigapixel frame is alone, small photos go four at a time around it.
#[test]
fn a_gigapixel_frame_is_a_batch_of_its_own() {
    use crate::pipeline::{BATCH_IMAGE_BYTES, image_batches};

    let dir = scratch("batches");
    let mut images = Vec::new();
    for (i, (w, h)) in
        [(640, 480), (640, 480), (26_753, 15_052), (640, 480), (9000, 9000), (9000, 1000)]
            .into_iter()
            .enumerate()
    {
        let path = dir.join(format!("{i}.png"));
        std::fs::write(&path, png_header(w, h)).unwrap();
        images.push(path);
    }
    images.push(dir.join("missing.png"));
    assert_eq!(grouprec_image::stored_dimensions(&images[2]), Some((26_753, 15_052)));
    assert_eq!(grouprec_image::stored_dimensions(&images[6]), None);
    // 9000 × 9000 × 3 = 243 MB fits the 256 MiB bound with a 640 × 480 photo, not with
    // 9000 × 1000 beside it; the unreadable header counts 0 bytes (its decoding will fail)
    const { assert!(3 * (9000 * 9000 + 640 * 480) < BATCH_IMAGE_BYTES) };
    const { assert!(3 * 9000 * 10_000 > BATCH_IMAGE_BYTES) };
    assert_eq!(image_batches(&images, 4), [0..2, 2..3, 3..5, 5..7]);
    assert_eq!(image_batches(&images, 1), (0..7).map(|i| i..i + 1).collect::<Vec<_>>());
    assert!(image_batches(&[], 4).is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Pictures of a photo over `picture_max_side` are drawn on the photo downscaled with the
/// camera scaled alike: the meshes cover where they cover at full size, scaled; the JSON,
/// npz and meshes are the same whatever the pictures' size.
#[test]
fn pictures_of_a_large_photo_are_downscaled_where_the_people_are() {
    let dir = scratch("picture-side");
    let photo = dir.join("wide.png");
    write_photo(&photo, 800, 320);
    let boxes: Vec<[f64; 4]> =
        (0..3).map(|i| [60.0 + 250.0 * i as f64, 30.0, 110.0, 270.0]).collect();
    let options = PipelineOptions::new(
        ModelKind::Relation,
        ModelWeights::Random,
        given(&[("wide.png", &boxes)]),
    );
    let pipeline = Pipeline::load(options, &grouprec_device::flex()).unwrap();
    let mut output = pipeline.run_image(&photo).unwrap();
    let surrogate = grouprec_smpl::BodyModel::surrogate();
    // Random weights put the bodies anywhere (burn's initialisation is not seeded), often out
    // of the photo: each mesh is moved into its box, 5 m away, so the pictures have people.
    let focal = (800.0f32 * 800.0 + 320.0 * 320.0).sqrt();
    for (i, p) in output.reconstruction.people.iter_mut().enumerate() {
        let (u, v, z) = (115.0 + 250.0 * i as f32, 150.0, 5.0);
        let t = [(u - 400.0) * z / focal, (v - 160.0) * z / focal, z];
        let body = surrogate.data.v_template.chunks_exact(3);
        p.vertices = Some(
            body.map(|q| [q[0] as f32 + t[0], t[1] - q[1] as f32, q[2] as f32 + t[2]]).collect(),
        );
    }
    let faces = surrogate.data.faces.clone();
    let files = |side: Option<u32>| -> BTreeMap<PathBuf, Vec<u8>> {
        let spec = ResultFiles {
            stem: "wide",
            result: &output.result,
            rec: &output.reconstruction,
            image: &output.image,
            faces: &faces,
            pictures: Some(side),
        };
        spec.collect().unwrap().into_iter().collect()
    };
    let (full, small) = (files(None), files(Some(200)));
    // the pipeline's default (4096) leaves this photo at its size
    let default: BTreeMap<PathBuf, Vec<u8>> =
        pipeline.output_files(&output, "wide").unwrap().into_iter().collect();
    assert_eq!(default, full);
    assert_eq!(full.keys().collect::<Vec<_>>(), small.keys().collect::<Vec<_>>());
    for (name, bytes) in &full {
        if !name.to_string_lossy().ends_with(".png") {
            assert_eq!(&small[name], bytes, "{}", name.display());
        }
    }
    let png = |files: &BTreeMap<PathBuf, Vec<u8>>, name: &str| {
        image::load_from_memory(&files[&PathBuf::from(name)]).unwrap().to_rgb8()
    };
    let photo_px = grouprec_image::read_rgb(&photo).unwrap();
    let (overlay_full, overlay_small) =
        (png(&full, "wide_overlay.png"), png(&small, "wide_overlay.png"));
    assert_eq!(overlay_full.dimensions(), (800, 320));
    assert_eq!(overlay_small.dimensions(), (200, 80));
    assert_eq!(png(&small, "wide_side.png").dimensions(), (200, 80));
    assert_eq!(png(&small, "wide_top.png").dimensions(), (200, 80));
    // the mesh mask at full size, reduced to 4 × 4 blocks, against the small mask
    let background = image::imageops::thumbnail(&photo_px, 200, 80);
    let (mut both, mut either) = (0, 0);
    for y in 0..80 {
        for x in 0..200 {
            let small_mesh = overlay_small.get_pixel(x, y) != background.get_pixel(x, y);
            let block = (0..16).filter(|k| {
                let (px, py) = (4 * x + k % 4, 4 * y + k / 4);
                overlay_full.get_pixel(px, py) != photo_px.get_pixel(px, py)
            });
            let full_mesh = block.count() >= 8;
            both += usize::from(small_mesh && full_mesh);
            either += usize::from(small_mesh || full_mesh);
        }
    }
    assert!(either > 200, "the meshes cover part of the photo: {either} blocks");
    let iou = both as f64 / either as f64;
    assert!(iou > 0.8, "downscaled overlay vs full-size overlay: IoU {iou:.3}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_training_checkpoint_gives_its_architecture() {
    use crate::pipeline::{read_model_config, trained_model_config};
    let dir = scratch("trained-config");
    std::fs::create_dir_all(&dir).unwrap();
    let weights = dir.join("model.safetensors");
    std::fs::write(&weights, b"not read here").unwrap();
    // Neither a lone weights file nor a folder without its config is a training checkpoint.
    assert!(trained_model_config(&weights).unwrap().is_none());
    assert!(trained_model_config(&dir).unwrap().is_none());
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        "[run]\nname = \"x\"\n\n[model]\nmodel = \"relation\"\nbackbone = \"resnet18\"\nfeature_dim = 512\nappearance_dim = 32\n",
    )
    .unwrap();
    for path in [&dir, &weights] {
        let c = trained_model_config(path).unwrap().expect("a training checkpoint");
        assert_eq!(c.model, ModelKind::Relation);
        assert_eq!(c.backbone, Some(grouprec_model::BackboneKind::Resnet18));
        assert_eq!((c.feature_dim, c.appearance_dim), (512, 32));
    }
    // A file of another name beside a config is not one.
    assert!(trained_model_config(&dir.join("other.pkl")).unwrap().is_none());
    // Bad configs are one error naming the file.
    std::fs::write(&config, "[model]\nmodel = \"nope\"\n").unwrap();
    let e = trained_model_config(&dir).unwrap_err().to_string();
    assert!(e.contains("config.toml") && e.contains("[model]"), "{e}");
    std::fs::write(&config, "[run]\n").unwrap();
    let e = read_model_config(&config).unwrap_err().to_string();
    assert!(e.contains("config.toml") && e.contains("no [model] section"), "{e}");
    std::fs::write(&config, "[model\n").unwrap();
    assert!(read_model_config(&config).unwrap_err().to_string().contains("config.toml"));
    let _ = std::fs::remove_dir_all(&dir);
}
