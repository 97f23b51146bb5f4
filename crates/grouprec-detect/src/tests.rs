//! Fixture-free checks: block semantics, decoding, post-processing on hand-made boxes, config
//! inference and the export → import round trip on small models (the official-size ones and
//! the goldens are in `tests/yolox.rs`).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

use burn::prelude::*;
use burn::tensor::Distribution;

use crate::blocks::{SppBottleneck, space_to_depth, upsample2};
use crate::postprocess::{DEMO_HIGH_SCORE, DEMO_LOW_SCORE};
use crate::*;

fn flex() -> Device {
    grouprec_device::flex()
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

/// The smallest official-style model: Nano's multipliers without depthwise convs.
fn tiny() -> YoloxConfig {
    YoloxConfig { depth: 0.33, width: 0.25, num_classes: 2, depthwise: false }
}

#[test]
fn space_to_depth_is_the_official_focus_order() {
    let d = flex();
    let x = Tensor::<1>::from_floats(
        (0..2 * 4 * 6).map(|v| v as f32).collect::<Vec<_>>().as_slice(),
        &d,
    )
    .reshape([1, 2, 4, 6]);
    let y = values(space_to_depth(x.clone()));
    let x = values(x);
    let at = |c: usize, r: usize, col: usize| x[c * 24 + r * 6 + col];
    // cat(x[::2, ::2], x[1::2, ::2], x[::2, 1::2], x[1::2, 1::2]) along channels.
    let mut expect = Vec::new();
    for (dr, dc) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
        for c in 0..2 {
            for r in (dr..4).step_by(2) {
                for col in (dc..6).step_by(2) {
                    expect.push(at(c, r, col));
                }
            }
        }
    }
    assert_eq!(y, expect);
}

#[test]
fn upsample_repeats_each_pixel() {
    let d = flex();
    let x = Tensor::<1>::from_floats([1.0, 2.0, 3.0, 4.0], &d).reshape([1, 1, 2, 2]);
    let y = values(upsample2(x));
    assert_eq!(y, [1., 1., 2., 2., 1., 1., 2., 2., 3., 3., 4., 4., 3., 3., 4., 4.].to_vec());
}

/// SiLU outputs can be negative, so the SPP pools must pad with −inf, not 0.
#[test]
fn spp_pools_ignore_padding() {
    let d = flex();
    let spp = SppBottleneck::new([2, 2], &d);
    let x = Tensor::<1>::from_floats([-3.0, -2.0, -1.0, -4.0], &d).reshape([1, 1, 2, 2]);
    for pool in &spp.m {
        assert_eq!(values(pool.forward(x.clone())), [-1.0; 4].to_vec());
    }
}

#[test]
fn config_rounding_is_upstream() {
    let depths: Vec<(usize, usize)> = [
        YoloxConfig::yolox_s(),
        YoloxConfig::yolox_m(),
        YoloxConfig::yolox_l(),
        YoloxConfig::yolox_x(),
    ]
    .iter()
    .map(|c| (c.base_depth(), c.base_channels()))
    .collect();
    assert_eq!(depths, [(1, 32), (2, 48), (3, 64), (4, 80)]);
    assert_eq!(YoloxConfig::yolox_x().channels(256), 320);
    assert_eq!(YoloxConfig::yolox_x().size_name(), Some("X"));
    assert_eq!(tiny().size_name(), None);
    assert_eq!(YoloxConfig::yolox_s().with_num_classes(80).num_classes, 80);
}

#[test]
fn forward_shapes_and_decoding() {
    let d = flex();
    d.seed(1);
    let model = tiny().init(&d);
    let x = Tensor::<4>::random([2, 3, 64, 96], Distribution::Normal(0.0, 1.0), &d);
    let fpn = model.forward_fpn(x.clone());
    let dims: Vec<[usize; 4]> = fpn.iter().map(|f| f.dims()).collect();
    assert_eq!(dims, [[2, 64, 8, 12], [2, 128, 4, 6], [2, 256, 2, 3]]);
    let out = model.forward(x.clone());
    assert_eq!(out.dims(), [2, 8 * 12 + 4 * 6 + 2 * 3, 7]);

    let raw = values(model.head.forward_raw(fpn));
    let out = values(out);
    // Anchor (level 1, y = 2, x = 5) of image 1: grid (5, 2), stride 16.
    let a = 8 * 12 + 2 * 6 + 5;
    let row = |v: &[f32]| v[(126 + a) * 7..(126 + a + 1) * 7].to_vec();
    let (r, o) = (row(&raw), row(&out));
    let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * b.abs().max(1.0);
    assert!(close(o[0], (r[0] + 5.0) * 16.0) && close(o[1], (r[1] + 2.0) * 16.0), "{o:?} {r:?}");
    assert!(close(o[2], r[2].exp() * 16.0) && close(o[3], r[3].exp() * 16.0));
    assert_eq!(&o[4..], &r[4..]);
    assert!(o[4..].iter().all(|&p| (0.0..=1.0).contains(&p)));
}

#[test]
fn export_import_round_trip_and_shape_inference() {
    let d = flex();
    d.seed(2);
    let a = tiny().init(&d);
    let bytes = a.export_safetensors().unwrap();
    let mut b = tiny().init(&d);
    let x = Tensor::<4>::random([1, 3, 64, 64], Distribution::Normal(0.0, 1.0), &d);
    assert_ne!(values(a.forward(x.clone())), values(b.forward(x.clone())));
    let report = b.import(grouprec_store::WeightSource::SafetensorsBytes(bytes)).unwrap();
    assert_eq!(report.applied, a.state_dict_shapes().len());
    assert_eq!(values(a.forward(x.clone())), values(b.forward(x)));

    let shapes: BTreeMap<String, Vec<usize>> = a.state_dict_shapes().into_iter().collect();
    assert_eq!(config_from_shapes(&shapes).unwrap(), tiny());
    for config in [YoloxConfig::yolox_s().with_num_classes(80), YoloxConfig::yolox_m()] {
        let shapes: BTreeMap<_, _> = config.init(&d).state_dict_shapes().into_iter().collect();
        assert_eq!(config_from_shapes(&shapes).unwrap(), config);
    }
    let dw = YoloxConfig { depthwise: true, ..tiny() };
    let model = dw.init(&d);
    let shapes: BTreeMap<_, _> = model.state_dict_shapes().into_iter().collect();
    assert!(shapes.contains_key("backbone.backbone.dark2.0.dconv.conv.weight"));
    assert!(shapes.contains_key("head.cls_convs.0.1.pconv.bn.running_mean"));
    assert_eq!(config_from_shapes(&shapes).unwrap(), dw);
    assert_eq!(model.forward(Tensor::zeros([1, 3, 32, 32], &d)).dims(), [1, 21, 7]);

    let mut broken = shapes.clone();
    broken.remove(STEM_KEY);
    assert!(config_from_shapes(&broken).unwrap_err().contains(STEM_KEY));
}

#[test]
fn kinds_choose_preprocessing() {
    assert_eq!(DetectorKind::from_num_classes(1), DetectorKind::ByteTrack);
    assert_eq!(DetectorKind::ByteTrack.preprocessing(), Preprocessing::Legacy);
    assert_eq!(DetectorKind::from_num_classes(80).preprocessing(), Preprocessing::Raw);
    assert_eq!(DetectorKind::from_num_classes(3), DetectorKind::Other { num_classes: 3 });
}

#[test]
fn detector_checks_its_input() {
    let d = flex();
    assert!(check_input_hw([800, 1440]).is_ok());
    for hw in [[0, 32], [800, 1441], [48, 64]] {
        let err = check_input_hw(hw).unwrap_err();
        assert!(err.to_string().contains("multiples of 32"), "{err}");
    }
    let mut det = Detector::random(&tiny(), &d);
    det.input_hw = [64, 64];
    let empty = grouprec_image::RgbImage::new(0, 0);
    assert!(matches!(det.detect(&empty), Err(DetectError::Letterbox(_))));
    let img = grouprec_image::RgbImage::from_pixel(50, 30, grouprec_image::Rgb([90, 20, 200]));
    let (dets, ratio) = det.predict(&img).unwrap();
    assert_eq!(ratio, 64.0 / 50.0);
    assert!(dets.windows(2).all(|w| w[0].score() >= w[1].score()), "NMS order");
    for p in det.detect(&img).unwrap() {
        assert!(p.score >= f64::from(DEMO_LOW_SCORE) && p.bbox[2] >= p.bbox[0]);
    }
    det.input_hw = [30, 64];
    assert!(matches!(det.detect(&img), Err(DetectError::InputSize { .. })));
}

// ---- post-processing on hand-made rows --------------------------------------------------

/// A decoded row `cx, cy, w, h, obj, cls…` from corners.
fn row(b: [f32; 4], obj: f32, cls: &[f32]) -> Vec<f32> {
    let mut r = vec![(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0, b[2] - b[0], b[3] - b[1], obj];
    r.extend_from_slice(cls);
    r
}

fn det(b: [f32; 4], score: f32, cls: usize) -> Detection {
    Detection { x1: b[0], y1: b[1], x2: b[2], y2: b[3], obj: 1.0, cls_conf: score, cls }
}

#[test]
fn postprocess_converts_thresholds_and_picks_the_first_best_class() {
    let pred: Vec<f32> = [
        row([0.0, 0.0, 10.0, 10.0], 0.9, &[0.5, 0.5]), // tie → class 0
        row([100.0, 0.0, 110.0, 10.0], 0.9, &[0.1, 0.8]),
        row([200.0, 0.0, 210.0, 10.0], 0.001, &[0.5, 0.1]), // 0.0005 < conf
    ]
    .concat();
    let dets = postprocess(&pred, 2, 0.001, 0.7).unwrap();
    assert_eq!(dets.len(), 2);
    assert_eq!((dets[0].cls, dets[0].x1, dets[0].y2), (1, 100.0, 10.0));
    assert_eq!((dets[1].cls, dets[1].cls_conf), (0, 0.5));
    assert_eq!(dets[0].to_row(), [100.0, 0.0, 110.0, 10.0, 0.9, 0.8, 1.0]);
    assert!(postprocess(&pred, 2, 0.99, 0.7).unwrap().is_empty(), "all below conf");
    assert!(postprocess(&[], 1, 0.001, 0.7).unwrap().is_empty(), "empty input");
    assert!(postprocess(&pred[..8], 2, 0.001, 0.7).is_err());
    assert!(postprocess(&pred, 0, 0.001, 0.7).is_err());
    let nan = row([0.0, 0.0, 1.0, 1.0], 0.9, &[f32::NAN, 0.9]);
    assert!(postprocess(&nan, 2, 0.001, 0.7).unwrap().is_empty());
}

#[test]
fn nms_suppresses_only_strictly_above_the_threshold() {
    // Two 10×10 boxes sharing 5×10 px: IoU = 50 / 150 = 1/3 exactly in f32 arithmetic.
    let a = [0.0, 0.0, 10.0, 10.0];
    let b = [5.0, 0.0, 15.0, 10.0];
    let iou = 50.0f32 / (100.0 + 100.0 - 50.0);
    assert_eq!(nms(&[a, b], &[0.9, 0.8], f64::from(iou)), [0, 1], "IoU == thr is kept");
    assert_eq!(nms(&[a, b], &[0.9, 0.8], f64::from(iou) - 1e-9), [0]);
    // A box of half the area inside another: IoU exactly 0.5.
    let c = [0.0, 0.0, 10.0, 5.0];
    assert_eq!(nms(&[c, a], &[0.7, 0.8], 0.5), [1, 0]);
    assert_eq!(nms(&[c, a], &[0.7, 0.8], 0.49), [1]);
    assert!(nms(&[], &[], 0.7).is_empty());
}

#[test]
fn nms_keeps_input_order_on_ties_and_chains_correctly() {
    let a = [0.0, 0.0, 10.0, 10.0];
    let b = [1.0, 0.0, 11.0, 10.0]; // IoU(a, b) = 90/110
    let c = [2.0, 0.0, 12.0, 10.0]; // IoU(a, c) = 80/120, IoU(b, c) = 90/110
    // Equal scores: stable order. b is suppressed by a, so c (IoU with a only 0.67) survives.
    assert_eq!(nms(&[a, b, c], &[0.5, 0.5, 0.5], 0.7), [0, 2]);
    assert_eq!(nms(&[b, a, c], &[0.5, 0.5, 0.5], 0.7), [0]);
}

#[test]
fn batched_nms_keeps_classes_apart_and_orders_by_score() {
    let a = [0.0, 0.0, 10.0, 10.0];
    let dets = [det(a, 0.6, 1), det(a, 0.9, 0), det(a, 0.8, 0), det(a, 0.7, 1)];
    // Same box four times: one survivor per class (its best), highest score first.
    assert_eq!(batched_nms(&dets, 0.7), [1, 3]);
    assert!(batched_nms(&[], 0.7).is_empty());
}

#[test]
fn person_filter_tiers_boundaries_and_ratio() {
    let b = [10.0, 20.0, 30.0, 40.0];
    let dets = [
        det(b, 0.9, 0),
        det(b, 0.3, 0),
        det(b, DEMO_HIGH_SCORE, 0), // in both tiers, as the official comparisons are
        det(b, 0.95, 1),            // not a person
        det(b, 0.5, 0),
        det(b, DEMO_LOW_SCORE, 0),
        det(b, 0.2, 0),
    ];
    let (boxes, scores) = person_filter(&dets, 0.5);
    assert_eq!(scores, [0.9, DEMO_HIGH_SCORE, 0.5, 0.3, DEMO_HIGH_SCORE, DEMO_LOW_SCORE]);
    assert!(boxes.iter().all(|bx| *bx == [20.0, 40.0, 60.0, 80.0]));
    let (boxes, scores) = person_filter(&[], 1.0);
    assert!(boxes.is_empty() && scores.is_empty());
}

#[test]
fn burnpack_records_read_back_as_the_same_detector_and_sizes_are_checked() {
    let d = flex();
    d.seed(3);
    let dir = std::env::temp_dir().join(format!("grouprec-detect-bpk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = YoloxSize::S.config(80);
    let a = config.init(&d);
    let bpk = dir.join("yolox_s.bpk");
    a.save_burnpack(&bpk).unwrap();
    let (b, read) = Yolox::read(&grouprec_io::CheckpointSpec::new(&bpk), &d).unwrap();
    assert_eq!((read.format, read.config), (CheckpointFormat::Burnpack, config));
    assert_eq!(read.weights.applied, a.state_dict_shapes().len());
    let x = Tensor::<4>::random([1, 3, 64, 64], Distribution::Normal(0.0, 1.0), &d);
    assert_eq!(values(a.forward(x.clone())), values(b.forward(x)));
    // The detector takes the record as it takes a checkpoint: family from the classes.
    let (det, import) = Detector::from_checkpoint(&bpk, DetectorOptions::default(), &d).unwrap();
    assert_eq!((det.preprocessing, import.kind), (Preprocessing::Raw, DetectorKind::Coco));
    assert!(import.describe(&det).contains("80 classes"), "{}", import.describe(&det));
    // Another size is refused naming the file and both sizes.
    let err = Yolox::read_sized(&grouprec_io::CheckpointSpec::new(&bpk), YoloxSize::X, &d)
        .unwrap_err()
        .to_string();
    assert!(err.contains("yolox_s.bpk") && err.contains("not yolox_x"), "{err}");
    assert_eq!(YoloxSize::of(&config), Some(YoloxSize::S));
    assert_eq!(YoloxSize::of(&tiny()), None);
    assert_eq!("yolox_x".parse::<YoloxSize>(), Ok(YoloxSize::X));
    assert_eq!("M".parse::<YoloxSize>(), Ok(YoloxSize::M));
    assert!("yolox_q".parse::<YoloxSize>().unwrap_err().contains("yolox_s"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `initialize_biases(0.01)`: every class and objectness bias is `−ln 99`, the rest of the
/// model untouched, and the untrained detector's scores fall from ≈ 0.25 to ≈ 1e-4: it finds
/// no one on a photo where burn's default init finds many.
#[test]
fn the_official_prior_bias_init_leaves_an_untrained_detector_finding_no_one() {
    let d = flex();
    let config = YoloxConfig { num_classes: 1, ..tiny() };
    let mut det = Detector::random(&config, &d);
    det.input_hw = [64, 96];
    let img = grouprec_image::RgbImage::from_fn(96, 64, |x, y| {
        grouprec_image::Rgb([(x * 7 % 256) as u8, (y * 5 % 256) as u8, 90])
    });
    let before = det.detect(&img).unwrap();
    assert!(before.len() > 3, "burn's default init: {} boxes", before.len());
    let reg_bias = values(det.model.head.reg_preds[0].bias.as_ref().unwrap().val());
    det.model.head.initialize_biases(0.01);
    let prior = -(99.0f64.ln()) as f32;
    for conv in det.model.head.cls_preds.iter().chain(&det.model.head.obj_preds) {
        let b = values(conv.bias.as_ref().unwrap().val());
        assert!(b.iter().all(|&v| v == prior), "{b:?}");
    }
    assert_eq!(values(det.model.head.reg_preds[0].bias.as_ref().unwrap().val()), reg_bias);
    assert!(det.detect(&img).unwrap().is_empty());
    let (dets, _) = det.predict(&img).unwrap();
    assert!(dets.is_empty());
}
