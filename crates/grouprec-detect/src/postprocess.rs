//! Host-side post-processing: `yolox/utils/boxes.py::postprocess` (corners, best class,
//! confidence threshold, `torchvision.ops.batched_nms`) and the official demo's person filter
//! (`Predictor.predict` in GroupRec's `yolox/yolox.py`).
//!
//! Everything is `f32` like the PyTorch tensors; Python thresholds become `f32` where PyTorch
//! compares a float32 tensor with a Python scalar (it casts the scalar to the tensor's dtype),
//! and stay `f64` where torchvision's C++ NMS compares a `float` IoU with a `double`.
//!
//! **Why not burn-vision's `nms`.** burn-vision 0.22.1 has a single-class NMS with the same
//! `f32` IoU formula, strict `IoU > threshold` and a stable descending sort, so per class it
//! would reproduce torchvision (its threshold is `f32`, which agrees with torchvision's
//! `double` comparison whenever the threshold rounds down to `f32`, as 0.7 does; read from its
//! source, not run). It is not used because depending on it turns on every default feature of
//! `image` (its `image = "0.25"` dependency keeps them) for the whole workspace — all fifteen
//! formats, AVIF through `ravif` / `rav1e` included — where the project builds `image` with
//! the formats it chooses, and because its NMS is only reachable as a tensor op, so this
//! host-side step would send a few thousand boxes to a device and back, for the dozen lines of
//! [`nms`] below.

use crate::DetectError;

/// `conf_thre` of ByteTrack's YOLOX-X experiment (`test_conf`) and of the official demo.
pub const DEMO_CONF_THRESHOLD: f32 = 0.001;
/// `nmsthre` of ByteTrack's experiment and of the official demo.
pub const DEMO_NMS_THRESHOLD: f64 = 0.7;
/// The demo filter's confident tier: scores `≥` this come first.
pub const DEMO_HIGH_SCORE: f32 = 0.46;
/// The demo filter's second tier: scores in `[this, DEMO_HIGH_SCORE]` follow.
pub const DEMO_LOW_SCORE: f32 = 0.23;

/// One row of `postprocess`'s output: `(x1, y1, x2, y2, obj, cls_conf, cls)` in network-input
/// pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Left.
    pub x1: f32,
    /// Top.
    pub y1: f32,
    /// Right.
    pub x2: f32,
    /// Bottom.
    pub y2: f32,
    /// Objectness (after sigmoid).
    pub obj: f32,
    /// Confidence of the best class (after sigmoid).
    pub cls_conf: f32,
    /// Best class (the first on ties, as `torch.max`).
    pub cls: usize,
}

impl Detection {
    /// `obj · cls_conf`, the score NMS and the demo filter use.
    pub fn score(&self) -> f32 {
        self.obj * self.cls_conf
    }

    /// The official row layout, class as a float.
    pub fn to_row(&self) -> [f32; 7] {
        [self.x1, self.y1, self.x2, self.y2, self.obj, self.cls_conf, self.cls as f32]
    }

    fn corners(&self) -> [f32; 4] {
        [self.x1, self.y1, self.x2, self.y2]
    }
}

/// `postprocess(prediction, num_classes, conf_thre, nms_thre)` for one image.
///
/// Corners from `cx, cy, w, h`; best class and its confidence; rows with
/// `obj · cls_conf ≥ conf_thre` kept; [`batched_nms`] with `nms_thre`; output in NMS keep
/// order (descending score). Rows whose class scores hold a NaN are dropped (`torch.max`
/// returns the NaN, and the threshold test fails on it).
///
/// # Shapes
/// - `prediction`: `A` decoded rows of `5 + num_classes` values (`cx, cy, w, h, obj, cls…`),
///   row-major, as [`crate::Yolox::forward`] returns for one image
///
/// # Errors
/// [`DetectError::Prediction`] when `num_classes` is 0 or the length is not a multiple of
/// `5 + num_classes`.
pub fn postprocess(
    prediction: &[f32],
    num_classes: usize,
    conf_thre: f32,
    nms_thre: f64,
) -> Result<Vec<Detection>, DetectError> {
    let width = 5 + num_classes;
    if num_classes == 0 || !prediction.len().is_multiple_of(width) {
        return Err(DetectError::Prediction(format!(
            "{} values are not rows of 5 + {num_classes} classes",
            prediction.len()
        )));
    }
    let mut candidates = Vec::new();
    for row in prediction.chunks_exact(width) {
        let classes = &row[5..];
        if classes.iter().any(|v| v.is_nan()) {
            continue;
        }
        let (mut cls, mut cls_conf) = (0, classes[0]);
        for (c, &v) in classes.iter().enumerate().skip(1) {
            if v > cls_conf {
                (cls, cls_conf) = (c, v);
            }
        }
        let (cx, cy, w, h) = (row[0], row[1], row[2], row[3]);
        let det = Detection {
            x1: cx - w / 2.0,
            y1: cy - h / 2.0,
            x2: cx + w / 2.0,
            y2: cy + h / 2.0,
            obj: row[4],
            cls_conf,
            cls,
        };
        if det.score() >= conf_thre {
            candidates.push(det);
        }
    }
    let keep = batched_nms(&candidates, nms_thre);
    Ok(keep.into_iter().map(|i| candidates[i]).collect())
}

/// `torchvision.ops.batched_nms(boxes, obj·cls_conf, cls, iou_threshold)`: [`nms`] within each
/// class, classes never suppressing each other; kept indices in descending score order, ties
/// in input order.
///
/// torchvision runs small inputs through one NMS on class-offset boxes and large ones per class
/// (`_batched_nms_vanilla`); the two agree except for the rounding of the offset coordinates,
/// which this per-class form avoids. Its keep order (stable descending scores) is that of the
/// offset path, the one the official demo takes for up to 5000 CUDA boxes.
pub fn batched_nms(dets: &[Detection], iou_threshold: f64) -> Vec<usize> {
    let mut classes: Vec<usize> = dets.iter().map(|d| d.cls).collect();
    classes.sort_unstable();
    classes.dedup();
    let mut keep = Vec::new();
    for c in classes {
        let members: Vec<usize> = (0..dets.len()).filter(|&i| dets[i].cls == c).collect();
        let boxes: Vec<[f32; 4]> = members.iter().map(|&i| dets[i].corners()).collect();
        let scores: Vec<f32> = members.iter().map(|&i| dets[i].score()).collect();
        keep.extend(nms(&boxes, &scores, iou_threshold).into_iter().map(|k| members[k]));
    }
    keep.sort_by(|&a, &b| descending(dets[a].score(), dets[b].score()).then(a.cmp(&b)));
    keep
}

/// torchvision's CPU `nms` kernel: boxes by stable descending score; each kept box suppresses
/// the later ones whose IoU with it is `> iou_threshold`. Returns kept indices in keep order.
///
/// IoU as the kernel computes it in `f32`: `inter / (area_i + area_j − inter)` with
/// `inter = max(0, xx2 − xx1) · max(0, yy2 − yy1)`, compared with the `f64` threshold.
///
/// # Shapes
/// - `boxes`: `(x1, y1, x2, y2)` per box; `scores`: one per box (extra entries of the longer
///   slice are ignored)
pub fn nms(boxes: &[[f32; 4]], scores: &[f32], iou_threshold: f64) -> Vec<usize> {
    let n = boxes.len().min(scores.len());
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| descending(scores[a], scores[b]));
    let area = |b: &[f32; 4]| (b[2] - b[0]) * (b[3] - b[1]);
    let areas: Vec<f32> = boxes[..n].iter().map(area).collect();
    let mut suppressed = vec![false; n];
    let mut keep = Vec::new();
    for (pos, &i) in order.iter().enumerate() {
        if suppressed[i] {
            continue;
        }
        keep.push(i);
        let bi = boxes[i];
        for &j in &order[pos + 1..] {
            if suppressed[j] {
                continue;
            }
            let bj = boxes[j];
            let w = (bi[2].min(bj[2]) - bi[0].max(bj[0])).max(0.0);
            let h = (bi[3].min(bj[3]) - bi[1].max(bj[1])).max(0.0);
            let inter = w * h;
            let iou = inter / (areas[i] + areas[j] - inter);
            if f64::from(iou) > iou_threshold {
                suppressed[j] = true;
            }
        }
    }
    keep
}

/// Descending order of `f32` scores, NaN first (as a descending `torch.sort` puts it).
fn descending(a: f32, b: f32) -> std::cmp::Ordering {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => std::cmp::Ordering::Equal,
        (true, false) => std::cmp::Ordering::Less,
        (false, true) => std::cmp::Ordering::Greater,
        (false, false) => b.partial_cmp(&a).unwrap_or(std::cmp::Ordering::Equal),
    }
}

/// The official demo's person filter on [`postprocess`] output, with `ratio` the letterbox
/// ratio: class 0 only; score `obj · cls_conf`; first every row with score
/// `≥` [`DEMO_HIGH_SCORE`], then every row with [`DEMO_LOW_SCORE`] `≤` score `≤`
/// [`DEMO_HIGH_SCORE`], each tier in input (NMS) order; boxes divided by `ratio`.
///
/// Both official comparisons are inclusive at 0.46, so a score of exactly `0.46f32` is
/// returned twice, once in each tier — reproduced, not fixed.
///
/// # Shapes
/// - output: boxes `(x1, y1, x2, y2)` in original-image pixels and their scores, same length
pub fn person_filter(dets: &[Detection], ratio: f64) -> (Vec<[f32; 4]>, Vec<f32>) {
    let people: Vec<&Detection> = dets.iter().filter(|d| d.cls == 0).collect();
    let high = people.iter().filter(|d| d.score() >= DEMO_HIGH_SCORE);
    let low = people.iter().filter(|d| (DEMO_LOW_SCORE..=DEMO_HIGH_SCORE).contains(&d.score()));
    let r = ratio as f32;
    high.chain(low).map(|d| (d.corners().map(|v| v / r), d.score())).unzip()
}
