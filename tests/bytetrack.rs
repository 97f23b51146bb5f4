//! Tracking (`grouprec_track`): the `bytetrack_golden` rows through `grouprec parity`'s entry
//! point, and what the golden's sequence shows through the public tracker.

use grouprec_parity::{BYTETRACK_TOLERANCE, Golden, golden_detections};
use grouprec_tests::fixture;
use grouprec_track::{ByteTracker, TrackerConfig};

#[test]
fn bytetrack_golden_rows_pass_frame_by_frame() {
    let dir = grouprec_tests::scratch("bytetrack", "golden");
    std::fs::copy(
        fixture("bytetrack_golden.safetensors"),
        dir.join("bytetrack_golden.safetensors"),
    )
    .unwrap();
    let report = grouprec_parity::run(&dir, &grouprec_device::flex()).unwrap();
    println!("{report}");
    assert_eq!(report.rows.len(), 60);
    for (t, row) in report.rows.iter().enumerate() {
        assert_eq!(row.key, format!("frame{t}.tracks"));
        assert!(row.pass() && row.tolerance == BYTETRACK_TOLERANCE, "{row:?}");
    }
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The golden's sequence through the tracker with the demo's defaults (the golden's own
/// settings): the ids ByteTrack gave, with ids 11 and 13 spent on tracks that never got
/// confirmed, and every reference box within a pixel of ours.
#[test]
fn the_demo_defaults_give_the_references_ids() {
    let golden = Golden::open(&fixture("bytetrack_golden.safetensors")).unwrap();
    let mut tracker = ByteTracker::new(TrackerConfig::default());
    let mut ids = std::collections::BTreeSet::new();
    for t in 0..60 {
        let dets = golden_detections(&golden.get(&format!("frame{t}.detections")).unwrap().data);
        let reference = &golden.get(&format!("frame{t}.tracks")).unwrap().data;
        let ours = tracker.update(&dets);
        assert_eq!(ours.len() * 6, reference.len(), "frame {t}");
        for (b, r) in ours.iter().zip(reference.chunks_exact(6)) {
            assert_eq!(b.id, r[0] as u64, "frame {t}");
            for (x, y) in b.tlwh.iter().zip(&r[1..5]) {
                assert!((x - f64::from(*y)).abs() < 1e-3, "frame {t}: {:?} vs {r:?}", b.tlwh);
            }
            ids.insert(b.id);
        }
    }
    assert_eq!(ids.into_iter().collect::<Vec<_>>(), [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 14, 15]);
}
