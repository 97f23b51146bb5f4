//! Tiled detection (`grouprec_detect::tiles`): the `sahi_golden` rows through
//! `grouprec parity`'s entry point, and the golden's own inputs through the public functions.

use grouprec_detect::tiles::{MergeSpec, SliceSpec, merge, slice_boxes};
use grouprec_parity::{Golden, SAHI_TOLERANCE, golden_boxes};
use grouprec_tests::fixture;

#[test]
fn sahi_golden_rows_pass_exactly() {
    let dir = grouprec_tests::scratch("sahi", "golden");
    std::fs::copy(fixture("sahi_golden.safetensors"), dir.join("sahi_golden.safetensors")).unwrap();
    let report = grouprec_parity::run(&dir, &grouprec_device::flex()).unwrap();
    println!("{report}");
    let mut expected: Vec<String> = (0..5).map(|i| format!("slices.{i}.boxes")).collect();
    for case in ["crowd", "sparse"] {
        for merge in ["greedynmm_ios_0.5", "nmm_ios_0.5", "nms_iou_0.5"] {
            expected.push(format!("merge.{case}.{merge}"));
        }
    }
    assert_eq!(SAHI_TOLERANCE, 0.0);
    for key in &expected {
        let row = report.rows.iter().find(|r| &r.key == key);
        assert!(row.is_some_and(|r| r.pass() && r.error == 0.0), "{key}: {row:?}");
    }
    assert_eq!(report.rows.len(), expected.len());
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The golden's gigapixel-sized grid (26753 × 15052 in 1024² slices, overlap 0.25) covers the
/// image, and the crowd merge keeps fewer boxes than it was given, the best one first.
#[test]
fn the_golden_inputs_through_the_public_functions() {
    let golden = Golden::open(&fixture("sahi_golden.safetensors")).unwrap();
    let config = &golden.get("slices.1.config").unwrap().data;
    assert_eq!(config[..4], [15052.0, 26753.0, 1024.0, 1024.0]);
    let slices = slice_boxes(15052, 26753, SliceSpec::square(1024, 0.25)).unwrap();
    assert_eq!(slices.len(), 700);
    let last = slices.last().unwrap();
    assert_eq!([last.x1, last.y1, last.x2, last.y2], [25729, 14028, 26753, 15052]);
    let input = golden.get("merge.crowd.input").unwrap();
    let boxes = golden_boxes(&input.data);
    let merged = merge(&boxes, &MergeSpec::default()).unwrap();
    assert_eq!((boxes.len(), merged.len()), (109, 58));
    let best = boxes.iter().map(|b| b.score).fold(0.0, f64::max);
    assert_eq!(merged[0].score, best);
}
