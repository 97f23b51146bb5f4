//! The YOLOX person detector (`grouprec-detect`): official key layout and size of ByteTrack's
//! YOLOX-X, the `yolox_golden` rows, the letterbox against the golden, strict import errors,
//! and size / class / preprocessing inference from checkpoints.

use std::collections::BTreeMap;
use std::time::Instant;

use burn::prelude::*;
use grouprec_detect::{
    CheckpointFormat, DetectError, Detector, DetectorKind, DetectorOptions, YoloxConfig,
    config_from_shapes,
};
use grouprec_image::letterbox::{Preprocessing, letterbox};
use grouprec_image::read_rgb;
use grouprec_parity::formula::{ManifestEntry, formula_state_dict, read_manifest};
use grouprec_parity::{Golden, YOLOX_MANIFEST};
use grouprec_store::{KeyMismatch, WeightSource, WeightsError, trainable_parameter_count};
use grouprec_tests::{assert_keys_match_manifest, fixture};

fn flex() -> Device {
    grouprec_device::flex()
}

#[test]
fn yolox_x_paths_are_the_official_keys_and_the_size_is_upstream() {
    let model = YoloxConfig::yolox_x().init(&flex());
    let ours: BTreeMap<String, Vec<usize>> = model.state_dict_shapes().into_iter().collect();
    let entries = read_manifest(&fixture(YOLOX_MANIFEST)).unwrap();
    assert_keys_match_manifest(&ours, &entries, YOLOX_MANIFEST);
    // The reference's 99,096,484 counts every state-dict element: parameters, running
    // statistics and the 146 BatchNorm counters.
    assert_eq!(model.state_dict_len(), 99_096_484);
    assert_eq!(entries.iter().filter(|e| e.dtype == "int64").count(), 146);
    assert_eq!(trainable_parameter_count(&model), 98_995_378);
    assert_eq!(model.num_classes(), 1);
    // The manifest alone determines the architecture.
    let shapes: BTreeMap<_, _> = entries.iter().map(|e| (e.key.clone(), e.shape.clone())).collect();
    assert_eq!(config_from_shapes(&shapes).unwrap(), YoloxConfig::yolox_x());
    // The export is the official state dict (counters included) that ByteTrack loads strictly.
    let exported = grouprec_tests::entries_of(&model.export_safetensors().unwrap());
    grouprec_tests::assert_export_matches_manifest(&exported, &entries, YOLOX_MANIFEST);
}

#[test]
fn yolox_golden_rows_pass() {
    let dir = grouprec_tests::scratch("yolox", "golden");
    std::fs::copy(fixture("yolox_golden.safetensors"), dir.join("yolox_golden.safetensors"))
        .unwrap();
    let start = Instant::now();
    let report = grouprec_parity::run(&dir, &flex()).unwrap();
    println!("flex, {:.1} s:\n{report}", start.elapsed().as_secs_f64());
    let expected = [
        ("input.preproc", 1e-3),
        ("input.ratio", 1e-6),
        ("fpn.0", 1e-3),
        ("fpn.1", 1e-3),
        ("fpn.2", 1e-3),
        ("outputs", 1e-3),
        ("nms.detections", 1e-5),
        ("demo.boxes", 1e-5),
        ("demo.scores", 1e-5),
    ];
    for (key, tolerance) in expected {
        let row = report.rows.iter().find(|r| r.key == key);
        assert!(row.is_some_and(|r| r.pass() && r.tolerance == tolerance), "{key}: {row:?}");
    }
    assert_eq!(report.rows.len(), expected.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The letterbox reproduces OpenCV's 8-bit resize: the golden's pixels are integers, and
/// ours match them (far inside the 1e-3 tolerance).
#[test]
fn letterbox_matches_the_golden_pixels() {
    let golden = Golden::open(&fixture("yolox_golden.safetensors")).unwrap();
    let reference = golden.get("input.preproc").unwrap();
    let &[1, 3, h, w] = reference.shape.as_slice() else { panic!("{:?}", reference.shape) };
    let img = read_rgb(&fixture("crop_source.png")).unwrap();
    let lb = letterbox(&img, [h, w], Preprocessing::Legacy).unwrap();
    assert_eq!(lb.resized_hw, [240, 320]);
    let std = [0.229f32, 0.224, 0.225];
    let plane = h * w;
    let grey = |v: f32, c: usize| f64::from(v) * f64::from(std[c]) * 255.0;
    let mut differing = 0;
    for (i, (&a, &b)) in lb.data.iter().zip(&reference.data).enumerate() {
        let levels = (grey(a, i / plane) - grey(b, i / plane)).abs();
        assert!(levels < 1.01, "value {i}: ours {a}, golden {b}");
        differing += usize::from(levels > 0.01);
    }
    let err = grouprec_parity::relative_l2(&lb.data, &reference.data);
    println!(
        "letterbox: {differing} of {} values differ by a grey level, rel. L2 {err:.2e}",
        lb.data.len()
    );
    assert!(err < 1e-6, "{err}");
    assert_eq!(differing, 0);
    let raw = letterbox(&img, [h, w], Preprocessing::Raw).unwrap();
    // Raw is BGR 0–255: its channel 2 is legacy's channel 0, un-normalised.
    let back = grey(lb.data[5], 0) + 0.485 * 255.0;
    assert!((f64::from(raw.data[2 * plane + 5]) - back).abs() < 1e-3);
    assert_eq!(raw.data[plane - 1], 114.0);
}

/// Formula-weight entries of `config`'s state dict, BatchNorm counters included, as a real
/// checkpoint lists them.
fn entries_of(config: &YoloxConfig) -> Vec<ManifestEntry> {
    let model = config.init(&flex());
    let mut entries: Vec<ManifestEntry> = model
        .state_dict_shapes()
        .into_iter()
        .map(|(key, shape)| ManifestEntry { key, shape, dtype: "float32".into() })
        .collect();
    let counters: Vec<ManifestEntry> = entries
        .iter()
        .filter_map(|e| e.key.strip_suffix("running_var"))
        .map(|bn| ManifestEntry {
            key: format!("{bn}num_batches_tracked"),
            shape: vec![],
            dtype: "int64".into(),
        })
        .collect();
    entries.extend(counters);
    entries
}

fn import(config: &YoloxConfig, entries: &[ManifestEntry]) -> Result<usize, DetectError> {
    let mut model = config.init(&flex());
    let bytes = formula_state_dict(entries).unwrap();
    model.import(WeightSource::SafetensorsBytes(bytes)).map(|r| r.applied)
}

fn mismatch(result: Result<usize, DetectError>) -> (KeyMismatch, String) {
    match result {
        Err(e @ DetectError::Weights { .. }) => {
            let text = e.to_string();
            let DetectError::Weights { source: WeightsError::Mismatch(m), .. } = e else {
                panic!("expected a key mismatch, got {text}")
            };
            (*m, text)
        }
        other => panic!("expected a key mismatch, got {other:?}"),
    }
}

#[test]
fn import_is_strict_and_names_keys() {
    let config = YoloxConfig::yolox_s();
    let entries = entries_of(&config);
    let floats = entries.iter().filter(|e| e.dtype == "float32").count();
    assert_eq!(import(&config, &entries).unwrap(), floats);

    let key = "backbone.C3_n3.m.0.conv2.bn.running_mean";
    let fewer: Vec<_> = entries.iter().filter(|e| e.key != key).cloned().collect();
    let (m, text) = mismatch(import(&config, &fewer));
    assert_eq!(m.missing, vec![key.to_owned()], "{m}");
    assert!(m.unexpected.is_empty() && m.wrong_shape.is_empty(), "{m}");
    assert!(text.contains(key) && text.contains("in-memory"), "{text}");

    let mut bad = entries.clone();
    let pred = bad.iter_mut().find(|e| e.key == "head.cls_preds.1.weight").unwrap();
    pred.shape = vec![80, 128, 1, 1];
    let (m, text) = mismatch(import(&config, &bad));
    assert_eq!(m.wrong_shape.len(), 1, "{m}");
    assert_eq!(m.wrong_shape[0].key, "head.cls_preds.1.weight");
    assert_eq!(
        (m.wrong_shape[0].expected.clone(), m.wrong_shape[0].found.clone()),
        (vec![1, 128, 1, 1], vec![80, 128, 1, 1])
    );
    assert!(text.contains("head.cls_preds.1.weight"), "{text}");

    let mut extra = entries.clone();
    extra.push(ManifestEntry {
        key: "head.extra_preds.0.bias".into(),
        shape: vec![4],
        dtype: "float32".into(),
    });
    let (m, _) = mismatch(import(&config, &extra));
    assert_eq!(m.unexpected, vec!["head.extra_preds.0.bias".to_owned()]);
}

#[test]
fn detector_infers_size_classes_and_preprocessing_from_checkpoints() {
    let dir = grouprec_tests::scratch("yolox", "checkpoints");
    let config = YoloxConfig::yolox_s().with_num_classes(80);
    let path = dir.join("yolox_s_coco.bin");
    std::fs::write(&path, formula_state_dict(&entries_of(&config)).unwrap()).unwrap();
    let (detector, import) =
        Detector::from_checkpoint(&path, DetectorOptions::default(), &flex()).unwrap();
    assert_eq!(import.config, config);
    assert_eq!(import.config.size_name(), Some("S"));
    assert_eq!((import.kind, detector.preprocessing), (DetectorKind::Coco, Preprocessing::Raw));
    assert_eq!(import.format, CheckpointFormat::Safetensors, "format from content, not name");
    let counters = entries_of(&config).iter().filter(|e| e.dtype == "int64").count();
    assert_eq!(import.weights.ignored, counters);
    assert_eq!(detector.input_hw, grouprec_detect::DEMO_INPUT_HW);

    let options =
        DetectorOptions { preprocessing: Some(Preprocessing::Legacy), input_hw: Some([64, 96]) };
    let (detector, import) = Detector::from_checkpoint(&path, options, &flex()).unwrap();
    assert!(import.preprocessing_overridden);
    assert_eq!((detector.preprocessing, detector.input_hw), (Preprocessing::Legacy, [64, 96]));
    let img = read_rgb(&fixture("crop_source.png")).unwrap();
    for person in detector.detect(&img).unwrap() {
        assert!(person.score >= 0.23 && person.score <= 1.0, "{person:?}");
    }
    let bad = DetectorOptions { input_hw: Some([64, 100]), ..options };
    let err = Detector::from_checkpoint(&path, bad, &flex()).unwrap_err();
    assert!(matches!(err, DetectError::InputSize { hw: [64, 100], .. }), "{err}");

    // A PyTorch trainer checkpoint (`{'model': …}`) of another network: read, then refused
    // by name.
    let pth = fixture("relation_head_checkpoint.pkl");
    let err = Detector::from_checkpoint(&pth, DetectorOptions::default(), &flex()).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, DetectError::Architecture { .. }), "{text}");
    assert!(
        text.contains("relation_head_checkpoint.pkl") && text.contains("backbone.backbone.stem"),
        "{text}"
    );
    let checkpoint = grouprec_detect::Checkpoint::open(&pth).unwrap();
    assert_eq!(
        checkpoint.format,
        CheckpointFormat::Pytorch { top_level_key: Some("model".into()) }
    );

    // Not a checkpoint at all.
    let junk = dir.join("junk.pth");
    std::fs::write(&junk, b"hello, world").unwrap();
    let err = Detector::from_checkpoint(&junk, DetectorOptions::default(), &flex()).unwrap_err();
    assert!(
        matches!(err, DetectError::Checkpoint { .. }) && err.to_string().contains("junk.pth"),
        "{err}"
    );
    let missing = dir.join("missing.safetensors");
    let err = Detector::from_checkpoint(&missing, DetectorOptions::default(), &flex()).unwrap_err();
    assert!(err.to_string().contains("missing.safetensors"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
