//! `yolox_golden`: ByteTrack's YOLOX-X (1 class, BatchNorm eps 1e-3) on formula weights for
//! **every** key of `yolox_x_keys.json`, imported through the path a real checkpoint takes,
//! with the official letterbox of `crop_source.png`, the official `postprocess` on the
//! golden's synthetic predictions and the demo's person filter.
//!
//! Each stage runs on the golden's own input (the network on `input.preproc`, the NMS on
//! `nms.prediction`), so a failure points at one stage. Input size, anchor count, class count
//! and ratio come from the file; every key of the file must be checked or consumed, or the
//! check fails naming it.

use std::collections::BTreeMap;
use std::path::Path;

use burn::prelude::*;
use grouprec_detect::postprocess::{DEMO_CONF_THRESHOLD, DEMO_NMS_THRESHOLD};
use grouprec_detect::{Yolox, config_from_shapes, decode, person_filter, postprocess};
use grouprec_image::letterbox::{Preprocessing, letterbox};
use grouprec_image::read_rgb;
use grouprec_store::WeightSource;

use crate::formula::{formula_state_dict, read_manifest};
use crate::{Golden, GoldenTensor, ParityError, ParityRow, relative_l2, side_file};

/// Key manifest of ByteTrack's YOLOX-X (a JSON object `key → {shape, dtype}`).
pub const YOLOX_MANIFEST: &str = "yolox_x_keys.json";
/// Tolerance (relative L2) of the letterboxed input.
pub const YOLOX_PREPROC_TOLERANCE: f64 = 1e-3;
/// Tolerance (relative L2) of the network outputs on formula weights.
pub const YOLOX_NETWORK_TOLERANCE: f64 = 1e-3;
/// Tolerance (relative L2) of the NMS rows and the filtered boxes / scores (row counts must
/// match exactly: a different count is a shape mismatch, an infinite error).
pub const YOLOX_NMS_TOLERANCE: f64 = 1e-5;
/// Tolerance of the letterbox ratio (one `f64` division, stored as `f32`).
const RATIO_TOLERANCE: f64 = 1e-6;

fn golden_error(golden: &Golden, reason: impl std::fmt::Display) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: reason.to_string() }
}

/// The YOLOX of `yolox_x_keys.json` (found in `dir`, else the reference dir) with formula
/// weights for every key, architecture inferred from the manifest's shapes and imported
/// strictly as a full checkpoint (counters included, then ignored).
pub fn yolox_formula_model(dir: &Path, device: &Device) -> Result<Yolox, ParityError> {
    let entries = read_manifest(&side_file(dir, YOLOX_MANIFEST)?)?;
    let bad = |reason: String| ParityError::Golden { file: YOLOX_MANIFEST.into(), reason };
    let shapes: BTreeMap<String, Vec<usize>> =
        entries.iter().map(|e| (e.key.clone(), e.shape.clone())).collect();
    let config = config_from_shapes(&shapes).map_err(bad)?;
    let mut model = config.init(device);
    let report = model
        .import(WeightSource::SafetensorsBytes(formula_state_dict(&entries)?))
        .map_err(|e| bad(e.to_string()))?;
    let floats = entries.iter().filter(|e| e.dtype == "float32").count();
    if report.applied != floats || report.applied + report.ignored != entries.len() {
        return Err(bad(format!(
            "{} tensors applied and {} ignored of {} keys ({floats} float)",
            report.applied,
            report.ignored,
            entries.len()
        )));
    }
    Ok(model)
}

/// A row for host values of `shape`.
fn host_row(
    golden: &Golden,
    key: &str,
    ours: &[f32],
    shape: &[usize],
    reference: &GoldenTensor,
    tolerance: f64,
) -> ParityRow {
    let error = if shape == reference.shape.as_slice() {
        relative_l2(ours, &reference.data)
    } else {
        f64::INFINITY
    };
    ParityRow { golden: golden.name.clone(), key: key.to_owned(), error, tolerance }
}

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let mut rows = Vec::new();

    // Letterbox, at the input size the golden was made at.
    let preproc = golden.get("input.preproc")?;
    let &[1, 3, h, w] = preproc.shape.as_slice() else {
        return Err(golden_error(golden, format!("`input.preproc` is {:?}", preproc.shape)));
    };
    let img = read_rgb(&side_file(dir, "crop_source.png")?).map_err(|e| golden_error(golden, e))?;
    let lb = letterbox(&img, [h, w], Preprocessing::Legacy).map_err(|e| golden_error(golden, e))?;
    rows.push(host_row(
        golden,
        "input.preproc",
        &lb.data,
        &[1, 3, h, w],
        preproc,
        YOLOX_PREPROC_TOLERANCE,
    ));
    let ratio = [lb.ratio as f32];
    rows.push(host_row(
        golden,
        "input.ratio",
        &ratio,
        &[1],
        golden.get("input.ratio")?,
        RATIO_TOLERANCE,
    ));

    // Network on the golden's input.
    let model = yolox_formula_model(dir, device)?;
    let fpn = model.forward_fpn(golden.tensor::<4>("input.preproc", device)?);
    let sizes = fpn.each_ref().map(|f| {
        let [_, _, h, w] = f.dims();
        [h, w]
    });
    for (i, f) in fpn.iter().enumerate() {
        let key = format!("fpn.{i}");
        let row = ParityRow::compare(
            golden.name.as_str(),
            key.as_str(),
            f.clone(),
            golden.get(&key)?,
            YOLOX_NETWORK_TOLERANCE,
        );
        rows.push(row);
    }
    let outputs = decode(model.head.forward_raw(fpn), sizes);
    rows.push(ParityRow::compare(
        golden.name.as_str(),
        "outputs",
        outputs,
        golden.get("outputs")?,
        YOLOX_NETWORK_TOLERANCE,
    ));

    // Postprocess on the golden's synthetic predictions (one image).
    let prediction = golden.get("nms.prediction")?;
    let &[1, _, width] = prediction.shape.as_slice() else {
        return Err(golden_error(golden, format!("`nms.prediction` is {:?}", prediction.shape)));
    };
    let num_classes = width.checked_sub(5).filter(|&c| c > 0).ok_or_else(|| {
        golden_error(golden, format!("`nms.prediction` rows of {width} values hold no class"))
    })?;
    let dets = postprocess(&prediction.data, num_classes, DEMO_CONF_THRESHOLD, DEMO_NMS_THRESHOLD)
        .map_err(|e| golden_error(golden, e))?;
    let flat: Vec<f32> = dets.iter().flat_map(|d| d.to_row()).collect();
    let reference = golden.get("nms.detections")?;
    rows.push(host_row(
        golden,
        "nms.detections",
        &flat,
        &[dets.len(), 7],
        reference,
        YOLOX_NMS_TOLERANCE,
    ));

    // The demo's filter with the golden's ratio.
    let demo_ratio = golden.get("demo.ratio")?;
    let &[ratio] = demo_ratio.data.as_slice() else {
        return Err(golden_error(golden, "`demo.ratio` is not one value"));
    };
    let (boxes, scores) = person_filter(&dets, f64::from(ratio));
    let flat: Vec<f32> = boxes.iter().flatten().copied().collect();
    let n = scores.len();
    rows.push(host_row(
        golden,
        "demo.boxes",
        &flat,
        &[n, 4],
        golden.get("demo.boxes")?,
        YOLOX_NMS_TOLERANCE,
    ));
    rows.push(host_row(
        golden,
        "demo.scores",
        &scores,
        &[n],
        golden.get("demo.scores")?,
        YOLOX_NMS_TOLERANCE,
    ));

    let inputs = ["nms.prediction", "demo.ratio"];
    let missed: Vec<&str> = golden
        .keys()
        .filter(|k| !inputs.contains(k) && !rows.iter().any(|r| r.key == *k))
        .collect();
    if !missed.is_empty() {
        return Err(golden_error(golden, format!("keys not checked: {missed:?}")));
    }
    Ok(rows)
}
