//! The evaluation run from config text: strict parsing of the shipped configs, a backbone
//! model on crops cut from a dataset's images, the head on a dataset's features with weights
//! from a file, and what a run without the pieces it needs says.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use grouprec_io::CheckpointSpec;
use grouprec_model::{RelationHeadConfig, RelationMode};

use crate::run::{EvalConfig, EvalEvent, EvalRun};

fn configs() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/eval")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-eval-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_shipped_configs_parse_strictly() {
    for name in [
        "synthetic",
        "panoptic",
        "jta",
        "gigacrowd",
        "gigacrowd_whole_crowd",
        "gigacrowd_tiled",
        "demo",
    ] {
        EvalConfig::from_file(&configs().join(format!("{name}.toml"))).unwrap();
    }
    // the tiled GigaCrowd config detects with SAHI's defaults over detector-sized slices
    let tiled = EvalConfig::from_file(&configs().join("gigacrowd_tiled.toml")).unwrap();
    let section = tiled.detector.as_ref().unwrap();
    assert_eq!(
        section.tile_options().unwrap(),
        Some(grouprec_detect::tiles::TileOptions {
            slice: grouprec_detect::tiles::SliceSize::Auto,
            ..Default::default()
        })
    );
    assert_eq!(section.input_hw(), [800, 1440]);
    assert!(EvalConfig::from_file(&configs().join("gigacrowd.toml")).unwrap().detector.is_none());
    // the two GigaCrowd configs differ in the relation mode (and the output) only
    let mode = |name: &str| EvalConfig::from_file(&configs().join(name)).unwrap().model.relation;
    assert_eq!(mode("gigacrowd.toml"), RelationMode::Chunks);
    assert_eq!(mode("gigacrowd_whole_crowd.toml"), RelationMode::Neighbourhoods);
    let synthetic = std::fs::read_to_string(configs().join("synthetic.toml")).unwrap();
    let err = EvalConfig::from_toml(&format!("{synthetic}\nbogus = 1\n")).unwrap_err();
    assert!(err.to_string().contains("bogus"), "{err}");
    let err = EvalConfig::from_toml(
        &synthetic.replace("preset = \"synthetic\"", "preset = \"synthetic\"\nbatch_sise = 3"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("[protocol]") && err.to_string().contains("batch_sise"));
    // errors of a file name the file once
    let dir = scratch("files");
    let empty = dir.join("empty.toml");
    std::fs::write(&empty, "\n").unwrap();
    let err = EvalConfig::from_file(&empty).unwrap_err().to_string();
    assert_eq!(err, format!("{}: the config file is empty", empty.display()));
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, format!("{synthetic}\nbogus = 1\n")).unwrap();
    let err = EvalConfig::from_file(&bad).unwrap_err().to_string();
    assert!(err.starts_with(&format!("parsing {}: ", bad.display())), "{err}");
    assert_eq!(err.matches("bad.toml").count(), 1, "{err}");
    // the default output and the surrogate
    let c = EvalConfig::from_toml(&synthetic).unwrap();
    assert_eq!(c.body_model_spec(), grouprec_smpl::load::BodyModelSpec::default());
    assert!(c.real_datasets().is_empty());
    // a synthetic split needs its maker
    let err = EvalRun::from_config(c).run(&grouprec_device::flex(), &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("synthetic split maker"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn official_dataset_config(root: &std::path::Path, model: &str) -> String {
    format!(
        "batch_size = 4\n[model]\n{model}\n\
         [data]\nsource = \"dataset\"\n[data.dataset]\nname = \"COCO\"\n\
         format = \"official_pkl\"\nroot = \"{}\"\nsplit = \"test\"\n\
         [protocol]\npreset = \"synthetic\"\n",
        root.display()
    )
}

#[test]
fn a_backbone_model_runs_on_crops_cut_from_the_images() {
    // The full model (ResNet-50 + head, random weights) sees SPIN crops through the loader,
    // every person is scored.
    let dir = scratch("crops");
    let root = grouprec_data::fixtures::example_official(&dir, "COCO").unwrap();
    let model = "model = \"relation\"\nbackbone = \"resnet50\"\nscales = [1, 3]\nslots = 4\n\
                 appearance_dim = 32\nhidden_dim = 16";
    let config = EvalConfig::from_toml(&official_dataset_config(&root, model)).unwrap();
    assert_eq!(config.real_datasets(), ["COCO"]);
    let mut events = Vec::new();
    let report = EvalRun::from_config(config)
        .run(&grouprec_device::flex(), &mut |e| events.push(format!("{e:?}")))
        .unwrap();
    // 3 + 0 + 10 + 1 people in the fixture's four frames
    assert_eq!((report.counts.gt_people, report.counts.matched), (14, 14));
    assert!(report.value("mpjpe_lsp").is_some_and(f64::is_finite));
    assert!(report.to_markdown().contains("RANDOM INITIALISATION"));
    assert_eq!(events.first().map(String::as_str), Some("RandomWeights"), "{events:?}");
    assert!(events.last().is_some_and(|e| e.starts_with("Batch")), "{events:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_head_on_a_datasets_features_reads_its_weights_and_is_repeatable() {
    let dir = scratch("features");
    let root = grouprec_data::fixtures::example_official(&dir, "COCO").unwrap();
    let device = grouprec_device::flex();
    let weights = dir.join("head.safetensors");
    RelationHeadConfig::official().init(&device).save_safetensors(&weights).unwrap();
    let text = official_dataset_config(&root, "model = \"relation_head\"");
    let run = |weights: Option<CheckpointSpec>| {
        let mut run = EvalRun::from_config(EvalConfig::from_toml(&text).unwrap());
        run.weights = weights;
        run.device_label = "flex".into();
        let mut read = None;
        let report = run
            .run(&device, &mut |e| {
                if let EvalEvent::WeightsRead { file, report, head_only } = e {
                    read = Some((file.to_owned(), report.applied, head_only));
                }
            })
            .unwrap();
        (report, read)
    };
    let (a, read) = run(Some(CheckpointSpec::new(&weights)));
    assert_eq!(read, Some((weights.clone(), 216, false)));
    assert_eq!(a.run.weights.as_deref(), Some(weights.display().to_string().as_str()));
    assert_eq!(a.run.device, "flex");
    assert_eq!((a.counts.gt_people, a.counts.matched), (14, 14));
    let (b, _) = run(Some(CheckpointSpec::new(&weights)));
    assert_eq!(a.to_markdown(), b.to_markdown(), "same weights, same report");
    // A missing file is named, a directory means its model.safetensors.
    let mut missing = EvalRun::from_config(EvalConfig::from_toml(&text).unwrap());
    missing.weights = Some(CheckpointSpec::new(&dir));
    let err = missing.run(&device, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("model.safetensors") && err.contains("no such file"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A GigaCrowd scene `scene` of two 320 × 240 frames with 5 and 3 people (COCO-17 keypoints,
/// `hvip3d`, torso centres), a camera and a ground plane, and its images. Returns the root.
fn gigacrowd_scene(dir: &std::path::Path) -> PathBuf {
    use grouprec_data::annotation::{FrameAnnotation, JointLayout, Keypoints2d, PersonAnnotation};
    let root = dir.join("GigaCrowd");
    let person = |k: usize, f: usize| {
        let x = 12.0 + 58.0 * k as f64 + 9.0 * f as f64;
        let z = 18.0 + 2.0 * k as f64 + f as f64;
        PersonAnnotation {
            id: k.to_string(),
            bbox: Some([x, 50.0 + 3.0 * k as f64, x + 44.0, 210.0]),
            keypoints_2d: Some(Keypoints2d {
                layout: JointLayout::Coco17,
                points: (0..17)
                    .map(|j| [x + 6.0 + 2.0 * j as f64, 60.0 + 8.0 * j as f64, 1.0])
                    .collect(),
            }),
            hvip: Some([x + 22.0, 210.0]),
            hvip_3d: Some([0.5 * k as f64 - 1.0, 1.5, z]),
            torso_center: Some([0.5 * k as f64 - 1.0, 0.7, z]),
            ..Default::default()
        }
    };
    let frames: Vec<FrameAnnotation> = [5, 3]
        .into_iter()
        .enumerate()
        .map(|(f, n)| FrameAnnotation {
            frame: format!("scene_{f:06}.png"),
            width: 320,
            height: 240,
            people: (0..n).map(|k| person(k, f)).collect(),
            ..Default::default()
        })
        .collect();
    let camera = [400.0, 0.0, 160.0, 0.0, 400.0, 120.0, 0.0, 0.0, 1.0];
    grouprec_data::fixtures::write_gigacrowd(
        &root,
        "scene",
        &frames,
        Some(camera),
        Some([0.0, -1.0, 0.0, 1.5]),
    )
    .unwrap();
    for f in &frames {
        grouprec_data::fixtures::write_png(&root.join("images/scene").join(&f.frame), 320, 240)
            .unwrap();
    }
    root
}

/// The GigaCrowd evaluation config of a small ResNet-50 model on `root`, plus `extra`.
fn gigacrowd_config(root: &std::path::Path, model: &str, extra: &str) -> String {
    format!(
        "batch_size = 2\n[model]\nmodel = \"{model}\"\nbackbone = \"resnet50\"\n\
         scales = [1, 3]\nslots = 4\nappearance_dim = 32\nhidden_dim = 16\n\
         [data]\nsource = \"dataset\"\n[data.dataset]\nname = \"GigaCrowd\"\n\
         format = \"gigacrowd\"\nroot = \"{}\"\nsplit = \"test\"\ncrop = \"spin\"\n\
         [protocol]\npreset = \"gigacrowd\"\n{extra}",
        root.display()
    )
}

fn gigacrowd_report(
    text: &str,
    weights: &std::path::Path,
    events: &mut Vec<String>,
) -> crate::Report {
    let mut run = EvalRun::from_config(EvalConfig::from_toml(text).unwrap());
    run.weights = Some(CheckpointSpec::new(weights));
    run.run(&grouprec_device::flex(), &mut |e| events.push(format!("{e:?}"))).unwrap()
}

#[test]
fn detected_boxes_equal_to_the_annotation_reproduce_the_ground_truth_box_run() {
    // Boxes given in a detections file, equal to the annotation's and in its order, go
    // through the detection path (grouprec_infer's reconstruction, the OKS-greedy association
    // of predictions without a GT box) and must give every number of the GT-box run.
    let dir = scratch("detected-equal");
    let root = gigacrowd_scene(&dir);
    let device = grouprec_device::flex();
    let ds = grouprec_data::config::open_dataset(&match EvalConfig::from_toml(&gigacrowd_config(
        &root, "relation", "",
    ))
    .unwrap()
    .data
    {
        crate::run::DataSection::Dataset { dataset } => dataset,
        other => panic!("{other:?}"),
    })
    .unwrap();
    let frames: Vec<_> = (0..ds.len()).map(|i| ds.frame(i).unwrap()).collect();
    let detections = dir.join("detections.json");
    grouprec_data::fixtures::write_detections(&detections, &root.join("images/scene"), &frames)
        .unwrap();
    for model in ["relation", "relation_joint"] {
        let plain = gigacrowd_config(&root, model, "");
        let weights = dir.join(format!("{model}.safetensors"));
        let config = EvalConfig::from_toml(&plain).unwrap().model;
        grouprec_model::GroupRec::new(&config, &device)
            .unwrap()
            .save_safetensors(&weights)
            .unwrap();
        let (mut a_events, mut b_events) = (Vec::new(), Vec::new());
        let a = gigacrowd_report(&plain, &weights, &mut a_events);
        let given = format!("[detector]\nboxes = \"{}\"\n", detections.display());
        let b = gigacrowd_report(&gigacrowd_config(&root, model, &given), &weights, &mut b_events);
        assert_eq!((a.counts.gt_people, a.counts.predictions), (8, 8), "{model}");
        assert_eq!(a.counts, b.counts, "{model}");
        let (va, vb) = (&a.columns[0].values, &b.columns[0].values);
        assert_eq!(va.len(), vb.len());
        for (x, y) in va.iter().zip(vb) {
            assert_eq!((&x.key, x.count), (&y.key, y.count), "{model}");
            let key = &x.key;
            let (x, y) = (x.value.unwrap(), y.value.unwrap());
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "{model} {key}: {x} vs {y}");
        }
        assert!(a.counts.matched > 0, "{model}: the association paired people: {:?}", a.counts);
        // report.md says which boxes were used
        assert_eq!(a.run.boxes, None);
        assert!(a.to_markdown().contains("- boxes: the annotation's ground-truth boxes"));
        let line = b.run.boxes.clone().unwrap();
        assert!(
            line.starts_with(&format!("given in {} (min score 0)", detections.display()))
                && line.ends_with("2 frames: 8 boxes, 8 people reconstructed"),
            "{line}"
        );
        assert!(b.to_markdown().contains(&format!("- boxes: {line}")));
        assert_eq!(b_events.iter().filter(|e| e.starts_with("Frame")).count(), 3, "{b_events:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tiled_detection_finds_the_people_of_each_frame_and_the_report_says_so() {
    // An untrained YOLOX-S as the official code builds it (prior-probability biases: it finds
    // no one) over 64 px slices: every ground-truth person is missed, every slice counted.
    let dir = scratch("detected-tiles");
    let root = gigacrowd_scene(&dir);
    let device = grouprec_device::flex();
    let mut yolox = grouprec_detect::YoloxSize::S.config(1).init(&device);
    yolox.head.initialize_biases(0.01);
    let detector = dir.join("yolox_s.safetensors");
    std::fs::write(&detector, yolox.export_safetensors().unwrap()).unwrap();
    let weights = dir.join("relation.safetensors");
    let model = EvalConfig::from_toml(&gigacrowd_config(&root, "relation", "")).unwrap().model;
    grouprec_model::GroupRec::new(&model, &device).unwrap().save_safetensors(&weights).unwrap();
    let section = format!(
        "[detector]\nweights = \"{}\"\ninput_hw = [64, 64]\ntiles = 64\ntile_batch = 8\n",
        detector.display()
    );
    let mut events = Vec::new();
    let r = gigacrowd_report(&gigacrowd_config(&root, "relation", &section), &weights, &mut events);
    assert_eq!((r.counts.gt_people, r.counts.predictions, r.counts.matched), (8, 0, 0));
    assert_eq!(r.counts.unmatched_gt, 8);
    // 320 × 240 in 64 px slices with overlap 0.2 (SAHI): 6 columns × 5 rows, per frame
    let line = r.run.boxes.clone().unwrap();
    assert!(line.starts_with(&format!("detected by {}", detector.display())), "{line}");
    assert!(line.contains("SAHI tiles 64x64, overlap 0.2, greedynmm ios 0.5"), "{line}");
    assert!(
        line.ends_with(
            "2 frames: 0 boxes, 60 slices, 0 boxes before the merge, 0 people reconstructed"
        ),
        "{line}"
    );
    assert!(events.iter().any(|e| e.starts_with("DetectorRead")), "{events:?}");
    assert!(events.iter().any(|e| e == "Slices { done: 30, total: 30 }"), "{events:?}");
    assert_eq!(events.last().map(String::as_str), Some("Frame { done: 2, total: 2 }"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_detector_section_is_refused_where_it_cannot_work() {
    let dir = scratch("detected-refused");
    let root = gigacrowd_scene(&dir);
    let err = |model: &str, extra: &str| {
        EvalConfig::from_toml(&gigacrowd_config(&root, model, extra)).unwrap_err().to_string()
    };
    let weights = "[detector]\nweights = \"y.pth\"\n";
    let cases = [
        ("relation", "[detector]\n", "give weights (a YOLOX checkpoint) or boxes"),
        ("relation", "[detector]\nweights = \"y.pth\"\nboxes = \"d.json\"\n", "give one"),
        ("relation", "[detector]\nboxes = \"d.json\"\ntiles = \"auto\"\n", "boxes replaces"),
        (
            "relation",
            "[detector]\nweights = \"y.pth\"\ntile_overlap = 0.3\n",
            "tile_overlap without tiles",
        ),
        (
            "relation",
            "[detector]\nweights = \"y.pth\"\ntiles = \"auto\"\ntile_merge = \"nmx\"\n",
            "tile_merge \"nmx\": expected greedynmm, nmm or nms",
        ),
        (
            "relation",
            "[detector]\nweights = \"y.pth\"\ntiles = 0\n",
            "tiles 0: a slice is at least 1 pixel",
        ),
        ("relation", "[detector]\nweights = \"y.pth\"\ninput_hw = [100, 64]\n", "multiples of 32"),
        ("relation", "[detector]\nweights = \"y.pth\"\nbogus = 1\n", "bogus"),
        (
            "relation",
            "[detector]\nweights = \"y.pth\"\nmin_score = 0.3\n",
            "min_score filters a detections file",
        ),
    ];
    for (model, extra, expected) in cases {
        let e = err(model, extra);
        assert!(e.contains(expected), "{extra}: {e}");
    }
    // the protocol must pair predictions itself; the model must read images
    let gt_boxes = format!("association = \"gt_boxes\"\n{weights}");
    let e = err("relation", &gt_boxes);
    assert!(e.contains("association = \"gt_boxes\"") && e.contains("oks_greedy"), "{e}");
    let text = gigacrowd_config(&root, "relation", weights)
        .replace("backbone = \"resnet50\"\n", "")
        .replace("model = \"relation\"", "model = \"relation_head\"");
    let e = EvalConfig::from_toml(&text).unwrap_err().to_string();
    assert!(e.contains("model relation_head reads backbone features"), "{e}");
    let synthetic = std::fs::read_to_string(configs().join("synthetic.toml")).unwrap();
    let e = EvalConfig::from_toml(&format!("{synthetic}\n{weights}")).unwrap_err().to_string();
    assert!(e.contains("synthetic splits have no images"), "{e}");
    // a missing detector file is named when the run reads it
    let config = EvalConfig::from_toml(&gigacrowd_config(&root, "relation", weights)).unwrap();
    let e = EvalRun::from_config(config).run(&grouprec_device::flex(), &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("y.pth"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
