//! Tiled detection: the slice grid, the three `sahi` merges on hand-made boxes, bad options,
//! and `Detector::detect_tiled` against its definition on a small random model (the `sahi`
//! golden itself is checked by `grouprec-parity`).
#![allow(clippy::unwrap_used)]

use grouprec_image::{PersonBox, Rgb, RgbImage};

use crate::tiles::*;
use crate::{DetectError, Detector, YoloxConfig};

fn pb(bbox: [f64; 4], score: f64) -> PersonBox {
    PersonBox { bbox, score }
}

fn spec(kind: MergeKind, metric: MatchMetric, threshold: f64) -> MergeSpec {
    MergeSpec { kind, metric, threshold }
}

fn corners(s: &SliceBox) -> [usize; 4] {
    [s.x1, s.y1, s.x2, s.y2]
}

// ---- slices ------------------------------------------------------------------------------

#[test]
fn slices_step_by_the_truncated_overlap_and_pull_the_last_ones_inside() {
    // overlap int(0.2 · 512) = 102, step 410; the third column and the second row would cross
    // the edge and are moved back to end on it (1001 − 512 = 489, 777 − 512 = 265).
    let s = slice_boxes(777, 1001, SliceSpec::square(512, 0.2)).unwrap();
    let got: Vec<[usize; 4]> = s.iter().map(corners).collect();
    assert_eq!(
        got,
        [
            [0, 0, 512, 512],
            [410, 0, 922, 512],
            [489, 0, 1001, 512],
            [0, 265, 512, 777],
            [410, 265, 922, 777],
            [489, 265, 1001, 777],
        ]
    );
    // one pixel wider than a slice: the second column starts at 1, not at 410
    let s = slice_boxes(512, 513, SliceSpec::square(512, 0.2)).unwrap();
    assert_eq!(s.iter().map(corners).collect::<Vec<_>>(), [[0, 0, 512, 512], [1, 0, 513, 512]]);
    // smaller than a slice: the image itself
    let s = slice_boxes(50, 100, SliceSpec::square(512, 0.2)).unwrap();
    assert_eq!(s.iter().map(corners).collect::<Vec<_>>(), [[0, 0, 100, 50]]);
    // rectangular slices, the axes apart: overlap int(0.1 · 64) = 6 rows, int(0.5 · 30) = 15
    // columns
    let rect = SliceSpec { slice_h: 64, slice_w: 30, overlap_h: 0.1, overlap_w: 0.5 };
    let s = slice_boxes(100, 50, rect).unwrap();
    assert_eq!(
        s.iter().map(corners).collect::<Vec<_>>(),
        [
            [0, 0, 30, 64],
            [15, 0, 45, 64],
            [20, 0, 50, 64],
            [0, 36, 30, 100],
            [15, 36, 45, 100],
            [20, 36, 50, 100]
        ]
    );
    assert!(slice_boxes(0, 100, SliceSpec::square(512, 0.2)).unwrap().is_empty());
}

#[test]
fn slices_cover_every_pixel_and_stay_inside_odd_sized_images() {
    let specs = [
        SliceSpec::square(512, 0.2),
        SliceSpec::square(64, 0.0),
        SliceSpec::square(100, 0.75),
        SliceSpec { slice_h: 77, slice_w: 33, overlap_h: 0.3, overlap_w: 0.1 },
        SliceSpec::square(1, 0.0),
    ];
    for (h, w) in [(777, 1001), (1001, 777), (512, 513), (513, 512), (100, 50), (50, 100), (1, 7)] {
        for spec in specs {
            let slices = slice_boxes(h, w, spec).unwrap();
            let mut covered = vec![false; h * w];
            for s in &slices {
                assert!(s.x1 < s.x2 && s.x2 <= w && s.y1 < s.y2 && s.y2 <= h, "{h}x{w} {s:?}");
                // full size unless the image is smaller than a slice in that direction
                assert_eq!((s.height(), s.width()), (spec.slice_h.min(h), spec.slice_w.min(w)));
                for y in s.y1..s.y2 {
                    covered[y * w + s.x1..y * w + s.x2].fill(true);
                }
            }
            let holes = covered.iter().filter(|c| !**c).count();
            assert_eq!(holes, 0, "{h}x{w} with {spec:?}: {holes} pixels in no slice");
            // sahi's order: rows top to bottom, each left to right
            assert!(slices.windows(2).all(|p| (p[0].y1, p[0].x1) < (p[1].y1, p[1].x1)));
        }
    }
}

#[test]
fn bad_slicing_and_merging_options_are_one_clear_error() {
    let tiles = |e: DetectError| match e {
        DetectError::Tiles(text) => text,
        other => panic!("{other}"),
    };
    let zero = slice_boxes(100, 100, SliceSpec { slice_h: 0, ..SliceSpec::square(64, 0.2) });
    assert!(tiles(zero.unwrap_err()).contains("at least 1 pixel"));
    for ratio in [1.0, 1.5, -0.1, f64::NAN, f64::INFINITY] {
        let text = tiles(slice_boxes(100, 100, SliceSpec::square(64, ratio)).unwrap_err());
        assert!(text.contains("less than 1"), "{ratio}: {text}");
        let wide = SliceSpec { overlap_w: ratio, ..SliceSpec::square(64, 0.2) };
        assert!(tiles(slice_boxes(100, 100, wide).unwrap_err()).contains("overlap width"));
    }
    // the largest ratio below 1 still steps
    let s = slice_boxes(10, 20, SliceSpec::square(10, 1.0 - f64::EPSILON / 2.0)).unwrap();
    assert_eq!(
        s.iter().map(corners).collect::<Vec<_>>(),
        (0..11).map(|x| [x, 0, x + 10, 10]).collect::<Vec<_>>()
    );
    let boxes = [pb([0.0, 0.0, 1.0, 1.0], 0.5)];
    for threshold in [-0.1, 1.5, f64::NAN] {
        let bad = spec(MergeKind::GreedyNmm, MatchMetric::Ios, threshold);
        assert!(tiles(merge(&boxes, &bad).unwrap_err()).contains("between 0 and 1"));
    }
    let nan = [pb([0.0, f64::NAN, 1.0, 1.0], 0.5)];
    assert!(tiles(merge(&nan, &MergeSpec::default()).unwrap_err()).contains("box 0"));
    let options = TileOptions { batch: 0, ..TileOptions::default() };
    assert!(tiles(options.validate([64, 64]).unwrap_err()).contains("batch of 0"));
    let options = TileOptions { overlap_h: 1.0, ..TileOptions::default() };
    assert!(tiles(options.validate([64, 64]).unwrap_err()).contains("overlap height"));
    assert!("0".parse::<SliceSize>().is_err());
    assert!("64x0".parse::<SliceSize>().is_err());
    assert!("big".parse::<SliceSize>().unwrap_err().contains("expected auto"));
    assert!("nmx".parse::<MergeKind>().unwrap_err().contains("greedynmm, nmm or nms"));
    assert!("iox".parse::<MatchMetric>().unwrap_err().contains("ios or iou"));
}

#[test]
fn merge_names_parse_back_in_any_case() {
    for kind in [MergeKind::GreedyNmm, MergeKind::Nmm, MergeKind::Nms] {
        assert_eq!(kind.name().parse::<MergeKind>().unwrap(), kind);
        assert_eq!(kind.name().to_uppercase().parse::<MergeKind>().unwrap(), kind);
    }
    for metric in [MatchMetric::Ios, MatchMetric::Iou] {
        assert_eq!(metric.name().to_uppercase().parse::<MatchMetric>().unwrap(), metric);
    }
}

#[test]
fn slice_sizes_parse_and_auto_is_the_detector_input() {
    assert_eq!("auto".parse::<SliceSize>().unwrap(), SliceSize::Auto);
    assert_eq!("640".parse::<SliceSize>().unwrap(), SliceSize::Fixed([640, 640]));
    assert_eq!("640x800".parse::<SliceSize>().unwrap(), SliceSize::Fixed([640, 800]));
    let auto = TileOptions { slice: SliceSize::Auto, ..TileOptions::default() };
    assert_eq!(
        auto.slice_spec([800, 1440]),
        SliceSpec { slice_h: 800, slice_w: 1440, overlap_h: 0.2, overlap_w: 0.2 }
    );
    let defaults = TileOptions::default();
    assert_eq!(defaults.slice_spec([800, 1440]), SliceSpec::square(512, 0.2));
    assert_eq!(defaults.merge, spec(MergeKind::GreedyNmm, MatchMetric::Ios, 0.5));
    assert!(defaults.full_image_pass);
    assert_eq!(
        auto.describe([800, 1440]),
        "SAHI tiles auto = 800x1440, overlap 0.2, greedynmm ios 0.5, with the full-image pass"
    );
}

// ---- merging -----------------------------------------------------------------------------

/// A person at x 380..560 cut by the edge between the slices 0..512 and 410..922: each slice
/// sees the part inside it, the full image sees the whole person (at a lower score, smaller).
#[test]
fn a_person_cut_by_a_slice_edge_is_merged_back_into_one_box() {
    let left = pb([380.0, 100.0, 512.0, 400.0], 0.9);
    let right = pb([410.0, 100.0, 560.0, 400.0], 0.8);
    let whole = pb([380.0, 100.0, 560.0, 400.0], 0.7);
    let elsewhere = pb([2000.0, 100.0, 2100.0, 400.0], 0.6);
    let merged = merge(&[right, elsewhere, whole, left], &MergeSpec::default()).unwrap();
    assert_eq!(merged, [pb([380.0, 100.0, 560.0, 400.0], 0.9), elsewhere]);
    // IoU-based NMS keeps the best partial box and the whole one apart from it ...
    let nms = spec(MergeKind::Nms, MatchMetric::Iou, 0.5);
    let kept = merge(&[right, elsewhere, whole, left], &nms).unwrap();
    // IoU(left, whole) = 132/180 = 0.73 suppresses the whole box; IoU(left, right) =
    // 102/180 = 0.57 the right part: only the left part of the person remains
    assert_eq!(kept, [left, elsewhere]);
}

/// A—B and B—C overlap by 40 % of a box (IoS 0.4), A and C not at all.
#[test]
fn nms_greedy_nmm_and_nmm_differ_on_a_chain() {
    let a = pb([0.0, 0.0, 100.0, 100.0], 0.9);
    let b = pb([60.0, 0.0, 160.0, 100.0], 0.8);
    let c = pb([120.0, 0.0, 220.0, 100.0], 0.7);
    let boxes = [c, a, b];
    let run = |kind| {
        let s = spec(kind, MatchMetric::Ios, 0.3);
        (match_clusters(&boxes, &s).unwrap(), merge(&boxes, &s).unwrap())
    };
    let cluster = |keeper, members: &[usize]| Cluster { keeper, members: members.to_vec() };
    // NMS: A suppresses B; C is kept, for only a kept box suppresses
    let (clusters, out) = run(MergeKind::Nms);
    assert_eq!(clusters, [cluster(1, &[2]), cluster(0, &[])]);
    assert_eq!(out, [a, c]);
    // greedy NMM: A takes B; C does not match A and stays alone
    let (clusters, out) = run(MergeKind::GreedyNmm);
    assert_eq!(clusters, [cluster(1, &[2]), cluster(0, &[])]);
    assert_eq!(out, [pb([0.0, 0.0, 160.0, 100.0], 0.9), c]);
    // NMM: B, taken by A, hands C to A's cluster; C still matches the merged A ∪ B (IoS 0.4)
    let (clusters, out) = run(MergeKind::Nmm);
    assert_eq!(clusters, [cluster(1, &[2, 0])]);
    assert_eq!(out, [pb([0.0, 0.0, 220.0, 100.0], 0.9)]);
}

#[test]
fn an_overlap_of_exactly_the_threshold_is_suppressed_without_being_merged() {
    // IoS 50/100 = 0.5: clustered (≥ 0.5) but not merged (sahi's merge re-checks > 0.5)
    let a = pb([0.0, 0.0, 100.0, 10.0], 0.9);
    let b = pb([50.0, 0.0, 150.0, 10.0], 0.8);
    assert_eq!(merge(&[a, b], &MergeSpec::default()).unwrap(), [a]);
    // just above, it merges
    let b = pb([49.0, 0.0, 149.0, 10.0], 0.8);
    assert_eq!(merge(&[a, b], &MergeSpec::default()).unwrap(), [pb([0.0, 0.0, 149.0, 10.0], 0.9)]);
}

#[test]
fn equal_scores_break_ties_by_the_box_and_nmm_merges_only_lower_scores() {
    let left = pb([0.0, 0.0, 100.0, 100.0], 0.8);
    let right = pb([10.0, 0.0, 110.0, 100.0], 0.8);
    let greedy = MergeSpec::default();
    for boxes in [[left, right], [right, left]] {
        // the smaller x1 leads whatever the input order
        let clusters = match_clusters(&boxes, &greedy).unwrap();
        assert_eq!(boxes[clusters[0].keeper], left);
        assert_eq!(merge(&boxes, &greedy).unwrap(), [pb([0.0, 0.0, 110.0, 100.0], 0.8)]);
        // NMM: neither dominates the other (same score, different boxes)
        let nmm = spec(MergeKind::Nmm, MatchMetric::Ios, 0.5);
        assert_eq!(merge(&boxes, &nmm).unwrap(), [left, right]);
        // ... but a duplicate is the same box again
        assert_eq!(merge(&[boxes[0], boxes[0]], &nmm).unwrap(), [boxes[0]]);
    }
}

/// A small deterministic generator (xorshift64*) for the crowd below.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// People in clumps, each seen several times (shifted, cut, rescored), scores on a coarse grid
/// so that many tie, and some exact duplicates.
fn crowd(rng: &mut Rng) -> Vec<PersonBox> {
    let mut out = Vec::new();
    for _ in 0..40 {
        let (x, y) = (rng.below(1500) as f64, rng.below(900) as f64);
        let (w, h) = (20.0 + rng.below(60) as f64, 60.0 + rng.below(150) as f64);
        for _ in 0..1 + rng.below(5) {
            let dx = rng.below(30) as f64 - 15.0;
            let cut = rng.below(3) as f64 * w / 4.0;
            let score = 0.25 + 0.05 * rng.below(15) as f64;
            out.push(pb([x + dx + cut, y, x + dx + w, y + h], score));
        }
    }
    let dups: Vec<PersonBox> = out.iter().step_by(7).copied().collect();
    out.extend(dups);
    out
}

#[test]
fn merging_does_not_depend_on_the_input_order() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let boxes = crowd(&mut rng);
    let specs = [
        MergeSpec::default(),
        spec(MergeKind::Nmm, MatchMetric::Ios, 0.5),
        spec(MergeKind::Nms, MatchMetric::Iou, 0.5),
        spec(MergeKind::GreedyNmm, MatchMetric::Iou, 0.3),
        spec(MergeKind::Nmm, MatchMetric::Iou, 0.2),
        spec(MergeKind::Nms, MatchMetric::Ios, 0.0),
    ];
    for s in specs {
        let reference = merge(&boxes, &s).unwrap();
        // the crowd merges into fewer boxes, in descending score
        assert!(reference.len() < boxes.len() && !reference.is_empty(), "{s:?}");
        assert!(reference.windows(2).all(|p| p[0].score >= p[1].score), "{s:?}");
        let mut shuffled = boxes.clone();
        for _ in 0..20 {
            for i in (1..shuffled.len()).rev() {
                shuffled.swap(i, rng.below(i as u64 + 1) as usize);
            }
            assert_eq!(merge(&shuffled, &s).unwrap(), reference, "{s:?}");
        }
    }
    // a threshold of 0 matches every pair, disjoint ones included: NMS keeps the best box only
    let all = merge(&boxes, &spec(MergeKind::Nms, MatchMetric::Ios, 0.0)).unwrap();
    assert_eq!(all.len(), 1);
    assert_eq!(all[0].score, boxes.iter().map(|b| b.score).fold(0.0, f64::max));
}

#[test]
fn merging_nothing_or_one_box_returns_it() {
    for kind in [MergeKind::GreedyNmm, MergeKind::Nmm, MergeKind::Nms] {
        let s = spec(kind, MatchMetric::Ios, 0.5);
        assert!(merge(&[], &s).unwrap().is_empty());
        let one = [pb([-5.0, 2.0, 30.0, 40.0], 0.3)];
        assert_eq!(merge(&one, &s).unwrap(), one);
    }
}

// ---- the detector ------------------------------------------------------------------------

fn tiny_detector() -> Detector {
    let config = YoloxConfig { depth: 0.33, width: 0.25, num_classes: 1, depthwise: false };
    let mut det = Detector::random(&config, &grouprec_device::flex());
    det.input_hw = [64, 64];
    det
}

/// Stripes and a gradient, so the random network answers differently per slice.
fn picture(width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        Rgb([(x * 7 % 256) as u8, (y * 5 % 256) as u8, ((x / 9 + y / 13) % 2 * 200) as u8])
    })
}

fn crop(img: &RgbImage, s: &SliceBox) -> RgbImage {
    RgbImage::from_fn(s.width() as u32, s.height() as u32, |x, y| {
        *img.get_pixel(x + s.x1 as u32, y + s.y1 as u32)
    })
}

#[test]
fn detect_tiled_is_detect_on_every_slice_then_the_merge() {
    let det = tiny_detector();
    let img = picture(150, 100);
    let options = TileOptions {
        slice: SliceSize::Fixed([64, 64]),
        overlap_h: 0.25,
        overlap_w: 0.25,
        batch: 3,
        ..TileOptions::default()
    };
    let slices = slice_boxes(100, 150, options.slice_spec(det.input_hw)).unwrap();
    assert_eq!(slices.len(), 6);
    // one slice at a time through `detect`, shifted back, then the full image
    let mut found = Vec::new();
    for s in &slices {
        for p in det.detect(&crop(&img, s)).unwrap() {
            let [x1, y1, x2, y2] = p.bbox;
            let (dx, dy) = (s.x1 as f64, s.y1 as f64);
            found.push(pb([x1 + dx, y1 + dy, x2 + dx, y2 + dy], p.score));
        }
    }
    let slices_only = found.clone();
    found.extend(det.detect(&img).unwrap());
    assert!(found.len() > slices.len(), "the random detector finds boxes: {}", found.len());
    let tiled = det.detect_tiled(&img, &options).unwrap();
    assert_eq!(tiled, merge(&found, &options.merge).unwrap());
    assert!(tiled.len() < found.len());
    let no_full = TileOptions { full_image_pass: false, ..options };
    assert_eq!(
        det.detect_tiled(&img, &no_full).unwrap(),
        merge(&slices_only, &no_full.merge).unwrap()
    );
    // batching slices does not change their detections
    let one_by_one = TileOptions { batch: 1, ..options };
    assert_eq!(det.detect_tiled(&img, &one_by_one).unwrap(), tiled);
}

#[test]
fn detect_tiled_on_an_image_of_one_slice_merges_detect() {
    let det = tiny_detector();
    let img = picture(60, 40);
    let auto = TileOptions { slice: SliceSize::Auto, ..TileOptions::default() };
    // the 60x40 photo fits the 64x64 input: one slice, so no full-image pass either
    let plain = det.detect(&img).unwrap();
    assert_eq!(det.detect_tiled(&img, &auto).unwrap(), merge(&plain, &auto.merge).unwrap());
    let empty = RgbImage::new(0, 0);
    assert!(matches!(det.detect_tiled(&empty, &auto), Err(DetectError::Letterbox(_))));
    let bad = TileOptions { overlap_w: -0.5, ..auto };
    assert!(matches!(det.detect_tiled(&img, &bad), Err(DetectError::Tiles(_))));
}
