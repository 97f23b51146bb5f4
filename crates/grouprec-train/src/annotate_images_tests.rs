//! `grouprec annotate` end to end on tiny photos with a tiny ResNet-50 `relation` model: what
//! is written, that the official reader and the trainer's loader take it, resume, rejections,
//! the run record, and BatchNorm left alone by the full fine-tuning.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::tensor::Distribution;
use grouprec_data::annotation::{Dataset, FrameAnnotation, Split};
use grouprec_data::keypoint_file::KeypointFile;
use grouprec_data::official::OfficialPkl;
use grouprec_infer::CameraChoice;
use grouprec_infer::schema::{ImageResult, ModelInfo};
use grouprec_model::ModelConfig;
use grouprec_model::full::{Backbone, GroupRec};
use grouprec_smpl::{BodyModel, Smpl};

use crate::annotate::{FineTune, FitSettings};
use crate::annotate_images::{
    AnnotateOptions, AnnotateSetup, DATASET, ImageAnnotator, Rejections, RunSummary, run,
};
use crate::config::TrainConfig;

const MODEL: &str = r#"
[model]
model = "relation"
backbone = "resnet50"
scales = [1, 3]
slots = 4
appearance_dim = 32
hidden_dim = 16
"#;

fn model_config() -> ModelConfig {
    let body = MODEL.replace("[model]", "");
    toml::from_str(&body).expect("model config")
}

struct Fixture {
    dir: PathBuf,
    images: Vec<PathBuf>,
    keypoints: KeypointFile,
    frames: Vec<FrameAnnotation>,
}

/// Three photos of the official example (3, 0 and 1 people) and their people as a keypoint
/// file.
fn fixture(tag: &str) -> Fixture {
    let dir = std::env::temp_dir().join(format!("grouprec-annotate-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let root = grouprec_data::fixtures::example_official(&dir, "COCO").expect("fixture");
    let all: Vec<FrameAnnotation> = grouprec_data::fixtures::official_example_frames(&root, "COCO")
        .into_iter()
        .flatten()
        .collect();
    let frames: Vec<FrameAnnotation> =
        all.into_iter().filter(|f| matches!(f.people.len(), 0 | 1 | 3)).collect();
    assert_eq!(frames.iter().map(|f| f.people.len()).collect::<Vec<_>>(), [3, 0, 1]);
    let images: Vec<PathBuf> = frames.iter().map(|f| f.image.clone().expect("image")).collect();
    let mut people = HashMap::new();
    for f in &frames {
        let name = f.image.as_ref().and_then(|p| p.file_name()).unwrap().to_string_lossy();
        if !f.people.is_empty() {
            people.insert(name.into_owned(), f.people.clone());
        }
    }
    let keypoints = KeypointFile { path: dir.join("keypoints.json"), format: "alphapose", people };
    Fixture { dir, images, keypoints, frames }
}

fn settings(fine_tune: FineTune) -> FitSettings {
    FitSettings {
        first_iterations: 1,
        later_iterations: 1,
        max_iterations: 3,
        fine_tune,
        ..FitSettings::default()
    }
}

fn options(out: &Path, reject: Rejections) -> AnnotateOptions {
    AnnotateOptions {
        output: out.to_owned(),
        split: Split::Train,
        camera: CameraChoice::Diagonal,
        read: grouprec_image::ReadOptions::default(),
        review_sheets: true,
        sheet_max_side: Some(256),
        reject,
        weights: "random".into(),
    }
}

fn info() -> ModelInfo {
    ModelInfo {
        kind: "relation".into(),
        weights: None,
        body_model: Some("surrogate".into()),
        relation: "chunks of 4".into(),
        gumbel_noise: "off".into(),
    }
}

/// `layer1.0.bn1`'s running mean of the backbone.
fn running_mean(model: &GroupRec) -> Vec<f32> {
    match &model.backbone {
        Some(Backbone::Resnet(r)) => {
            r.bn1.running_mean.value_sync().into_data().iter::<f32>().collect::<Vec<f32>>()
        }
        _ => panic!("a ResNet backbone"),
    }
}

struct Models {
    model: GroupRec,
    smpl: Smpl,
    body: Smpl,
    plain: Device,
    ad: Device,
}

fn models() -> Models {
    let plain = grouprec_device::flex();
    let ad = plain.clone().autodiff();
    let _run = crate::e2e_tests::run_lock();
    let model = GroupRec::new(&model_config(), &ad).expect("model");
    let surrogate = BodyModel::surrogate();
    Models {
        model,
        smpl: Smpl::new(&surrogate, &ad),
        body: Smpl::new(&surrogate, &plain),
        plain,
        ad,
    }
}

fn annotator<'a>(m: &'a Models, fine_tune: FineTune) -> ImageAnnotator<'a> {
    ImageAnnotator::new(AnnotateSetup {
        model: &m.model,
        smpl: &m.smpl,
        body: &m.body,
        plain: m.plain.clone(),
        device: m.ad.clone(),
        settings: settings(fine_tune),
        model_info: info(),
    })
    .expect("annotator")
}

fn result(path: &Path) -> ImageResult {
    serde_json::from_slice(&std::fs::read(path).expect("json")).expect("schema")
}

fn annotation(out: &Path) -> Vec<FrameAnnotation> {
    let pkl = OfficialPkl::open_dir(DATASET, out, Split::Train).expect("annot/train.pkl");
    (0..pkl.len()).map(|i| pkl.frame(i).expect("frame")).collect()
}

#[test]
fn photos_are_annotated_into_files_the_readers_and_the_trainer_take() {
    let fx = fixture("run");
    let m = models();
    let a = annotator(&m, FineTune::Full);
    let out = fx.dir.join("out");
    let before = running_mean(&m.model);
    let summary =
        run(&a, &fx.images, &fx.keypoints, &options(&out, Rejections::default()), &mut |_| {})
            .expect("run");
    assert_eq!(
        summary,
        RunSummary {
            annotated: 3,
            resumed: 0,
            without_keypoints: vec![fx.images[1].clone()],
            people_written: 4,
            people_rejected: 0,
            annotation: out.join("annot/train.pkl"),
        }
    );
    // BatchNorm ran on its running statistics: the pretrained model's are untouched.
    assert_eq!(running_mean(&m.model), before);

    let stems = ["0_0", "0_1", "1_0"];
    let frames = annotation(&out);
    assert_eq!(frames.len(), 3);
    for ((stem, frame), given) in stems.iter().zip(&frames).zip(&fx.frames) {
        for f in [format!("labels/{stem}.pkl"), format!("review/{stem}.png")] {
            assert!(out.join(&f).is_file(), "{f} missing");
        }
        let r = result(&out.join(format!("{stem}.json")));
        let fit = r.fit.as_ref().expect("fit record");
        assert_eq!(fit.fine_tune, "full");
        assert_eq!(r.people.len(), given.people.len());
        assert_eq!(frame.people.len(), given.people.len());
        // The image path resolves to the photo.
        assert_eq!(
            std::fs::canonicalize(frame.image.as_ref().expect("img")).expect("exists"),
            std::fs::canonicalize(given.image.as_ref().expect("img")).expect("exists")
        );
        for ((p, written), g) in r.people.iter().zip(&frame.people).zip(&given.people) {
            let smpl = written.smpl.as_ref().expect("smpl");
            let json = p.smpl.as_ref().expect("json smpl");
            for (a, b) in smpl.pose.iter().zip(&json.pose) {
                assert!((a - f64::from(*b)).abs() < 1e-6, "pose {a} vs {b}");
            }
            let t = smpl.translation.expect("trans");
            for (a, b) in t.iter().zip(p.translation) {
                assert!((a - f64::from(b)).abs() < 1e-6, "trans {a} vs {b}");
            }
            // The 2D labels are the keypoints given; the box and its crop window too.
            assert_eq!(written.keypoints_2d, g.keypoints_2d);
            assert_eq!(written.bbox, g.bbox);
            assert_eq!(written.crop.map(|c| c.scale), g.crop.map(|c| c.scale));
            assert!(p.fit.expect("person fit").reprojection_px.is_some_and(f64::is_finite));
            // The projection in the JSON is the pinhole projection of its joints.
            let cam = r.camera.camera();
            let j = p.joints_3d[0];
            let u = cam.focal * f64::from(j[0]) / f64::from(j[2]) + cam.principal_point[0];
            assert!((u - f64::from(p.keypoints_2d[0][0])).abs() < 1e-3);
        }
    }

    // The trainer opens the output folder as a dataset (end to end: crops from its images).
    let text = format!(
        "[run]\nmode = \"end_to_end\"\nbatch_size = 2\n{MODEL}\n[data]\nsource = \"datasets\"\n\
         [data.train]\nslots = 4\nworkers = 0\n[[data.train.datasets]]\nname = \"{DATASET}\"\n\
         format = \"official_pkl\"\nroot = \"{}\"\nsplit = \"train\"\n",
        out.display()
    );
    let c = TrainConfig::from_toml(&text, Path::new("annotated.toml")).expect("config");
    let body = crate::trainer::body_model(&c).expect("body");
    let d = crate::trainer::TrainData::from_config(&c, &body, &m.plain).expect("loader");
    assert_eq!(d.train.len(), 2, "one sample per image with people");
    let (_, mut batches) = d.train.batches(None, 2, crate::trainer::padding(&c));
    let batch = batches.next().expect("a batch").expect("collate");
    assert!(batch.crops.is_some());
    assert_eq!(batch.num_people(), 4);

    // A rerun resumes: nothing is fitted again, the files stay.
    let json = std::fs::read(out.join("0_0.json")).expect("json");
    let again =
        run(&a, &fx.images, &fx.keypoints, &options(&out, Rejections::default()), &mut |_| {})
            .expect("resume");
    assert_eq!((again.annotated, again.resumed), (0, 3));
    assert_eq!(std::fs::read(out.join("0_0.json")).expect("json"), json);

    // Rejections rewrite the annotation without refitting.
    let reject = Rejections {
        file: Some(fx.dir.join("reject.json")),
        by_image: BTreeMap::from([("0_0.png".to_owned(), BTreeSet::from([0]))]),
    };
    let r = run(&a, &fx.images, &fx.keypoints, &options(&out, reject.clone()), &mut |_| {})
        .expect("reject");
    assert_eq!((r.annotated, r.people_rejected, r.people_written), (0, 1, 3));
    let rejected = annotation(&out);
    assert_eq!(rejected[0].people.len(), 2);
    assert_eq!(rejected[0].people[0].smpl, frames[0].people[1].smpl);
    assert_eq!(rejected[0].people[1].smpl, frames[0].people[2].smpl);

    // Bad rejections and another run's folder: one line naming the file.
    let mut out_of_range = reject.clone();
    out_of_range.by_image.insert("1_0".into(), BTreeSet::from([1]));
    let unknown = Rejections {
        by_image: BTreeMap::from([("nobody.png".to_owned(), BTreeSet::from([0]))]),
        ..reject.clone()
    };
    for (bad, want) in [(out_of_range, "person 1 rejected"), (unknown, "none of the images")] {
        let e = run(&a, &fx.images, &fx.keypoints, &options(&out, bad), &mut |_| {})
            .expect_err(want)
            .to_string();
        assert!(e.contains("reject.json") && e.contains(want), "{e}");
    }
    let other = annotator(&m, FineTune::Head);
    let e =
        run(&other, &fx.images, &fx.keypoints, &options(&out, Rejections::default()), &mut |_| {})
            .expect_err("other settings")
            .to_string();
    assert!(e.contains("annotate.json") && e.contains("other fit settings"), "{e}");
    let _ = std::fs::remove_dir_all(&fx.dir);
}

#[test]
fn full_fine_tuning_moves_the_backbone_and_leaves_batchnorm_alone() {
    let fx = fixture("modes");
    let m = models();
    let images = &fx.images[..1];
    let mut poses = Vec::new();
    for mode in [FineTune::Full, FineTune::Head] {
        let out = fx.dir.join(format!("out-{mode}"));
        run(
            &annotator(&m, mode),
            images,
            &fx.keypoints,
            &options(&out, Rejections::default()),
            &mut |_| {},
        )
        .expect("run");
        poses.push(annotation(&out)[0].people[0].smpl.clone().expect("smpl").pose);
    }
    // Same prediction at the first pass; the full mode's later passes see an updated backbone.
    assert_ne!(poses[0], poses[1], "the backbone did not move in the full mode");

    // The tuned model itself: parameters moved, BatchNorm statistics as pretrained.
    let targets = fit_targets(&m, &fx);
    let a =
        crate::annotate::Annotator::new(&m.model, &m.smpl, m.ad.clone(), settings(FineTune::Full));
    let before = running_mean(&m.model);
    let (_, tuned) = a.fit_image_tuned(&targets, &mut |_| {}).expect("fit");
    // (burn's clones share their running statistics: a fit on batch statistics would move
    // the pretrained model's too.)
    assert_eq!(running_mean(&tuned), before, "BatchNorm statistics moved");
    assert_eq!(running_mean(&m.model), before, "the pretrained statistics moved");
    assert_ne!(conv1(&tuned), conv1(&m.model), "the first convolution did not move");

    // The check can fail: a pass with the layers' training flags on (BatchNorm on batch
    // statistics) moves them.
    let flagged = m.model.clone();
    if let Some(backbone) = &flagged.backbone {
        let crops = Tensor::<4>::random([2, 3, 224, 224], Distribution::Normal(0.0, 1.0), &m.ad);
        let _ = backbone.forward(crops);
    }
    assert_ne!(running_mean(&flagged), before, "a training-mode pass left the statistics");
    let _ = std::fs::remove_dir_all(&fx.dir);
}

/// The fit batches of the fixture's first image, as `annotate` builds them.
fn fit_targets(m: &Models, fx: &Fixture) -> Vec<crate::annotate::FitBatch> {
    let a = annotator(m, FineTune::Full);
    let image = grouprec_image::read_rgb(&fx.images[0]).expect("image");
    let job = crate::annotate_images::AnnotateJob {
        path: &fx.images[0],
        image: &image,
        people: &fx.frames[0].people,
        camera: CameraChoice::Diagonal.resolve(image.width(), image.height()).expect("camera"),
        camera_source: "diagonal",
        keypoints: Path::new("keypoints.json"),
    };
    a.annotate(&job, &mut |_| {}).expect("annotate").targets
}

fn conv1(model: &GroupRec) -> Vec<f32> {
    match &model.backbone {
        Some(Backbone::Resnet(r)) => r.conv1.weight.val().into_data().iter::<f32>().collect(),
        _ => panic!("a ResNet backbone"),
    }
}
