//! `sahi_golden`: the `sahi` package's slice grid (`get_slice_bboxes`) and its three
//! postprocesses (`GreedyNMMPostprocess`, `NMMPostprocess`, `NMSPostprocess`, class-agnostic)
//! against `grouprec_detect::tiles`.
//!
//! Every value is exact: slice corners are integers, and a merged box is the union of input
//! boxes (each coordinate one of theirs) with the highest of their scores, so nothing is
//! computed that could round. A different count is a shape mismatch, an infinite error. Every
//! key of the file must be checked or consumed, or the check fails naming it.

use std::path::Path;

use burn::prelude::*;
use grouprec_detect::tiles::{MatchMetric, MergeKind, MergeSpec, SliceSpec, merge, slice_boxes};
use grouprec_image::PersonBox;

use crate::{Golden, GoldenTensor, ParityError, ParityRow, relative_l2};

/// Tolerance (relative L2) of the slice corners and of the merged boxes and scores: 0, both
/// are exact.
pub const SAHI_TOLERANCE: f64 = 0.0;

/// The golden's detection rows `x1, y1, x2, y2, score` (a flat `(n, 5)` tensor) as boxes.
pub fn golden_boxes(rows: &[f32]) -> Vec<PersonBox> {
    rows.chunks_exact(5)
        .map(|r| PersonBox {
            bbox: [r[0], r[1], r[2], r[3]].map(f64::from),
            score: f64::from(r[4]),
        })
        .collect()
}

fn golden_error(golden: &Golden, reason: impl std::fmt::Display) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: reason.to_string() }
}

/// A row for `n` host rows of `width` values.
fn row(
    golden: &Golden,
    key: &str,
    ours: &[f32],
    [n, width]: [usize; 2],
    reference: &GoldenTensor,
) -> ParityRow {
    let error = if [n, width] == reference.shape.as_slice() && ours.len() == n * width {
        relative_l2(ours, &reference.data)
    } else {
        f64::INFINITY
    };
    ParityRow { golden: golden.name.clone(), key: key.to_owned(), error, tolerance: SAHI_TOLERANCE }
}

/// The Python float a ratio was written as: the shortest decimal of its `f32` (`0.2`), so
/// `int(ratio · slice)` is computed on the same `f64` as `sahi` computed it.
fn python_ratio(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

/// `greedynmm_ios_0.5` → the postprocess it names.
fn merge_spec(name: &str) -> Option<MergeSpec> {
    let mut parts = name.splitn(3, '_');
    let kind = match parts.next()? {
        "greedynmm" => MergeKind::GreedyNmm,
        "nmm" => MergeKind::Nmm,
        "nms" => MergeKind::Nms,
        _ => return None,
    };
    let metric = match parts.next()? {
        "ios" => MatchMetric::Ios,
        "iou" => MatchMetric::Iou,
        _ => return None,
    };
    let threshold = parts.next()?.parse().ok()?;
    Some(MergeSpec { kind, metric, threshold })
}

pub(crate) fn check(
    golden: &Golden,
    _dir: &Path,
    _device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let mut rows = Vec::new();
    let mut inputs: Vec<String> = Vec::new();

    let slice_cases: Vec<String> = golden
        .keys()
        .filter_map(|k| k.strip_prefix("slices.")?.strip_suffix(".config").map(str::to_owned))
        .collect();
    for case in slice_cases {
        let config_key = format!("slices.{case}.config");
        let &[h, w, slice_h, slice_w, overlap_h, overlap_w] =
            golden.get(&config_key)?.data.as_slice()
        else {
            return Err(golden_error(golden, format!("`{config_key}` is not 6 values")));
        };
        let spec = SliceSpec {
            slice_h: slice_h as usize,
            slice_w: slice_w as usize,
            overlap_h: python_ratio(overlap_h),
            overlap_w: python_ratio(overlap_w),
        };
        let slices =
            slice_boxes(h as usize, w as usize, spec).map_err(|e| golden_error(golden, e))?;
        let flat: Vec<f32> =
            slices.iter().flat_map(|s| [s.x1, s.y1, s.x2, s.y2].map(|v| v as f32)).collect();
        let key = format!("slices.{case}.boxes");
        rows.push(row(golden, &key, &flat, [slices.len(), 4], golden.get(&key)?));
        inputs.push(config_key);
    }

    let merge_cases: Vec<String> = golden
        .keys()
        .filter_map(|k| k.strip_prefix("merge.")?.strip_suffix(".input").map(str::to_owned))
        .collect();
    for case in merge_cases {
        let input_key = format!("merge.{case}.input");
        let input = golden.get(&input_key)?;
        if input.shape.len() != 2 || input.shape[1] != 5 {
            return Err(golden_error(golden, format!("`{input_key}` is {:?}", input.shape)));
        }
        let boxes = golden_boxes(&input.data);
        let prefix = format!("merge.{case}.");
        let outputs: Vec<String> = golden
            .keys()
            .filter(|k| k.starts_with(&prefix) && *k != input_key)
            .map(str::to_owned)
            .collect();
        for key in outputs {
            let name = &key[prefix.len()..];
            let spec = merge_spec(name)
                .ok_or_else(|| golden_error(golden, format!("`{key}`: unknown postprocess")))?;
            let mut merged = merge(&boxes, &spec).map_err(|e| golden_error(golden, e))?;
            // The golden's order: score descending, then x1 (sahi's own is not the contract).
            merged
                .sort_by(|a, b| b.score.total_cmp(&a.score).then(a.bbox[0].total_cmp(&b.bbox[0])));
            let flat: Vec<f32> = merged
                .iter()
                .flat_map(|p| [p.bbox[0], p.bbox[1], p.bbox[2], p.bbox[3], p.score])
                .map(|v| v as f32)
                .collect();
            rows.push(row(golden, &key, &flat, [merged.len(), 5], golden.get(&key)?));
        }
        inputs.push(input_key);
    }

    let missed: Vec<&str> = golden
        .keys()
        .filter(|k| !inputs.iter().any(|i| i == k) && !rows.iter().any(|r| r.key == *k))
        .collect();
    if !missed.is_empty() {
        return Err(golden_error(golden, format!("keys not checked: {missed:?}")));
    }
    if rows.is_empty() {
        return Err(golden_error(golden, "no slice or merge case"));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn postprocess_names_and_ratios_read_as_sahi_wrote_them() {
        assert_eq!(
            merge_spec("nmm_ios_0.5"),
            Some(MergeSpec { kind: MergeKind::Nmm, metric: MatchMetric::Ios, threshold: 0.5 })
        );
        assert_eq!(
            merge_spec("nms_iou_0.25"),
            Some(MergeSpec { kind: MergeKind::Nms, metric: MatchMetric::Iou, threshold: 0.25 })
        );
        assert_eq!(merge_spec("lsnms_iou_0.5"), None);
        assert_eq!(merge_spec("nms_giou_0.5"), None);
        assert_eq!(python_ratio(0.2), 0.2);
        assert_eq!(python_ratio(0.3), 0.3);
        assert_ne!(f64::from(0.3f32), 0.3);
    }

    /// The committed golden: every slice grid and every merge exact.
    #[test]
    fn the_sahi_golden_holds_exactly() {
        let path = crate::workspace_reference_dir().join("sahi_golden.safetensors");
        let golden = Golden::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let rows =
            check(&golden, Path::new("."), &Device::flex()).unwrap_or_else(|e| panic!("{e}"));
        let keys: Vec<&str> = rows.iter().map(|r| r.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "slices.0.boxes",
                "slices.1.boxes",
                "slices.2.boxes",
                "slices.3.boxes",
                "slices.4.boxes",
                "merge.crowd.greedynmm_ios_0.5",
                "merge.crowd.nmm_ios_0.5",
                "merge.crowd.nms_iou_0.5",
                "merge.sparse.greedynmm_ios_0.5",
                "merge.sparse.nmm_ios_0.5",
                "merge.sparse.nms_iou_0.5",
            ]
        );
        for r in &rows {
            assert_eq!((r.error, r.tolerance), (0.0, 0.0), "{r:?}");
        }
    }
}
