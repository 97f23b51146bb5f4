//! Slicing-aided hyper inference (SAHI, Akyon et al. 2022, the `sahi` package): the photo cut
//! into overlapping slices that the detector sees one by one at a larger scale, and the
//! detections of every slice (and of the whole photo) merged back into one set. The paper
//! detects the people of gigapixel crowd photos this way; [`crate::Detector::detect_tiled`]
//! runs it around the official per-image detection.
//!
//! | `sahi` | here |
//! |---|---|
//! | `slicing.get_slice_bboxes(…, auto_slice_resolution=False)` | [`slice_boxes`] |
//! | `postprocess.combine.greedy_nmm` / `nmm` / `nms` (the dense numpy backend) | [`match_clusters`] |
//! | `GreedyNMMPostprocess` / `NMMPostprocess` / `NMSPostprocess` (`class_agnostic=True`) | [`merge`] |
//! | `postprocess.utils.has_match`, `get_merged_bbox`, `get_merged_score` | [`merge`] |
//! | `predict.get_sliced_prediction` (slices, `perform_standard_pred`, postprocess) | [`TileOptions`], [`crate::Detector::detect_tiled`] |
//!
//! **Precision.** `sahi` puts the predictions into a `float32` array to decide the clusters
//! (the score order and the overlap matrix, compared `≥ threshold` in `float32`) and then merges
//! each cluster on the Python floats, re-checking every member against the growing merged box
//! with a strict `> threshold` in `float64`. Both are reproduced: [`PersonBox`] holds the
//! `f64`s, the clusters are decided on their `f32` casts. A member that passes the first test
//! but not the second (an overlap of exactly the threshold, say) is suppressed without being
//! merged — `sahi`'s behaviour, reproduced, not fixed.
//!
//! **Order.** `sahi` sorts by score (descending), then `x1`, `y1`, `x2`, `y2` (ascending), the
//! remaining ties in input order. Here the remaining ties are broken by the `f64` values of the
//! same keys before the input order, and NMM's chained members are appended in that order
//! instead of by input index; the result then depends on the set of boxes alone, never on the
//! order they are given in. On boxes whose values are `f32` (every detection) this is `sahi`'s
//! result whenever `sahi`'s own does not depend on the input order.
//!
//! **Coordinates** are not clipped: `sahi`'s model adapters clip each slice's boxes at 0 and
//! drop the empty ones, while the official demo keeps a box that leaves the image as the
//! network predicts it, and so does the tiled path (the per-slice detection is the demo's).

use grouprec_image::PersonBox;

use crate::DetectError;

/// `sahi`'s default slice side (`slice_height`, `slice_width` of its CLI and examples).
pub const SAHI_SLICE: usize = 512;
/// `sahi`'s default overlap ratio of adjacent slices, both axes.
pub const SAHI_OVERLAP: f64 = 0.2;
/// `sahi`'s default `postprocess_match_threshold`.
pub const SAHI_MATCH_THRESHOLD: f64 = 0.5;
/// Slices per network forward pass by default (the memory bound of [`TileOptions::batch`]).
pub const DEFAULT_TILE_BATCH: usize = 4;

/// How an image is cut: slice size in pixels and the overlap of neighbours as a fraction of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceSpec {
    /// Slice height in pixels (> 0).
    pub slice_h: usize,
    /// Slice width in pixels (> 0).
    pub slice_w: usize,
    /// Vertical overlap of adjacent slices as a fraction of `slice_h`, in `[0, 1)`.
    pub overlap_h: f64,
    /// Horizontal overlap as a fraction of `slice_w`, in `[0, 1)`.
    pub overlap_w: f64,
}

impl SliceSpec {
    /// Square slices of `side` pixels with `overlap` on both axes.
    pub fn square(side: usize, overlap: f64) -> Self {
        Self { slice_h: side, slice_w: side, overlap_h: overlap, overlap_w: overlap }
    }

    /// Checks the sizes and ratios: one error naming what is wrong.
    ///
    /// # Errors
    /// [`DetectError::Tiles`] for a zero slice side, or an overlap ratio that is negative, not
    /// finite or `≥ 1` (`sahi` refuses `≥ 1` too; a negative one would leave gaps between
    /// slices).
    pub fn validate(&self) -> Result<(), DetectError> {
        if self.slice_h == 0 || self.slice_w == 0 {
            return Err(DetectError::Tiles(format!(
                "slice size {}x{}: height and width must be at least 1 pixel",
                self.slice_h, self.slice_w
            )));
        }
        check_overlap(self.overlap_h, "overlap height")?;
        check_overlap(self.overlap_w, "overlap width")?;
        Ok(())
    }
}

fn check_overlap(ratio: f64, what: &str) -> Result<(), DetectError> {
    if !(0.0..1.0).contains(&ratio) {
        return Err(DetectError::Tiles(format!(
            "{what} ratio {ratio}: must be at least 0 and less than 1"
        )));
    }
    Ok(())
}

/// `int(ratio · slice)`: Python's truncation of the `f64` product (below `slice` for every
/// ratio below 1: the product never rounds up to it).
fn overlap_px(ratio: f64, slice: usize) -> usize {
    (ratio * slice as f64) as usize
}

/// One slice of an image: the pixels `x1..x2` × `y1..y2` (half-open, `x1 < x2 ≤ W`,
/// `y1 < y2 ≤ H`), as `sahi`'s `[xmin, ymin, xmax, ymax]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SliceBox {
    /// First column.
    pub x1: usize,
    /// First row.
    pub y1: usize,
    /// One past the last column.
    pub x2: usize,
    /// One past the last row.
    pub y2: usize,
}

impl SliceBox {
    /// Columns.
    pub fn width(&self) -> usize {
        self.x2 - self.x1
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.y2 - self.y1
    }
}

/// `sahi`'s `get_slice_bboxes(height, width, slice_h, slice_w, auto_slice_resolution=False,
/// overlap_h, overlap_w)`.
///
/// The overlap in pixels is `int(ratio · slice)` per axis and the step `slice − overlap`.
/// Rows from the top, in each row slices from the left; a slice that would cross the right or
/// bottom edge is pulled back inside, `x1 = max(0, W − slice_w)` (and `y1` alike), so the
/// last column and row overlap their neighbours more and every slice has the full size unless
/// the image is smaller than a slice in that direction — then the slice is the whole extent
/// (a photo smaller than a slice is one slice, the photo itself). An image of zero pixels has
/// no slice.
///
/// # Shapes
/// - output: the slices in `sahi`'s order (row-major), each inside `width × height`; together
///   they cover every pixel
///
/// # Errors
/// [`DetectError::Tiles`] when `spec` is invalid ([`SliceSpec::validate`]).
pub fn slice_boxes(
    height: usize,
    width: usize,
    spec: SliceSpec,
) -> Result<Vec<SliceBox>, DetectError> {
    spec.validate()?;
    let SliceSpec { slice_h, slice_w, overlap_h, overlap_w } = spec;
    let (y_overlap, x_overlap) = (overlap_px(overlap_h, slice_h), overlap_px(overlap_w, slice_w));
    let mut out = Vec::new();
    let (mut y1, mut y2) = (0, 0);
    // sahi's loop: `y1` is moved back inside by the first slice of the last row, which then
    // holds for the rest of that row.
    while y2 < height {
        let (mut x1, mut x2) = (0, 0);
        y2 = y1 + slice_h;
        while x2 < width {
            x2 = x1 + slice_w;
            if y2 > height || x2 > width {
                x2 = x2.min(width);
                y2 = y2.min(height);
                x1 = x2.saturating_sub(slice_w);
                y1 = y2.saturating_sub(slice_h);
            }
            out.push(SliceBox { x1, y1, x2, y2 });
            // Below zero only past the last slice (an image narrower than the overlap), where
            // sahi's negative value is never used.
            x1 = x2.saturating_sub(x_overlap);
        }
        y1 = y2.saturating_sub(y_overlap);
    }
    Ok(out)
}

/// `sahi`'s `postprocess_type`: what happens to boxes that match.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MergeKind {
    /// `GREEDYNMM` (`sahi`'s default): in score order, each box not yet taken takes every
    /// later box that matches it; a taken box takes nothing.
    #[default]
    GreedyNmm,
    /// `NMM`: as greedy, but a taken box's own matches join its cluster too (clusters chain);
    /// a box only takes boxes of lower score, or the same box again.
    Nmm,
    /// `NMS`: each box not yet suppressed is kept and suppresses the later ones that match it;
    /// nothing is merged.
    Nms,
}

impl MergeKind {
    /// `sahi`'s name (`GREEDYNMM`, `NMM`, `NMS`), lower case.
    pub fn name(self) -> &'static str {
        match self {
            Self::GreedyNmm => "greedynmm",
            Self::Nmm => "nmm",
            Self::Nms => "nms",
        }
    }
}

impl std::str::FromStr for MergeKind {
    type Err = String;

    /// [`Self::name`], in any case.
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::GreedyNmm, Self::Nmm, Self::Nms]
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("{s:?}: expected greedynmm, nmm or nms"))
    }
}

/// `sahi`'s `postprocess_match_metric`: how the overlap of two boxes is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MatchMetric {
    /// `IOS` (`sahi`'s default): intersection over the smaller box's area, 1 for a box inside
    /// another — a person cut by a slice edge matches the whole person.
    #[default]
    Ios,
    /// `IOU`: intersection over union.
    Iou,
}

impl MatchMetric {
    /// `sahi`'s name (`IOS`, `IOU`), lower case.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ios => "ios",
            Self::Iou => "iou",
        }
    }
}

impl std::str::FromStr for MatchMetric {
    type Err = String;

    /// [`Self::name`], in any case.
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::Ios, Self::Iou]
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("{s:?}: expected ios or iou"))
    }
}

/// `sahi`'s postprocess: kind, metric and threshold, class-agnostic (every box is a person).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergeSpec {
    /// What matching boxes become.
    pub kind: MergeKind,
    /// How matching is measured.
    pub metric: MatchMetric,
    /// Boxes match when the metric is `≥` this (clustering; merging re-checks `>`), in
    /// `[0, 1]`.
    pub threshold: f64,
}

impl Default for MergeSpec {
    /// `sahi`'s `get_sliced_prediction` defaults: `GREEDYNMM`, `IOS`, 0.5.
    fn default() -> Self {
        Self {
            kind: MergeKind::GreedyNmm,
            metric: MatchMetric::Ios,
            threshold: SAHI_MATCH_THRESHOLD,
        }
    }
}

impl MergeSpec {
    /// Checks the threshold.
    ///
    /// # Errors
    /// [`DetectError::Tiles`] when it is not a number in `[0, 1]` (both metrics lie in it).
    pub fn validate(&self) -> Result<(), DetectError> {
        if !(0.0..=1.0).contains(&self.threshold) {
            return Err(DetectError::Tiles(format!(
                "match threshold {}: must be between 0 and 1",
                self.threshold
            )));
        }
        Ok(())
    }
}

/// One cluster of [`match_clusters`]: `sahi`'s `keep_to_merge_list` entry, indices into the
/// input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cluster {
    /// The box that stays (the highest in the order of the module docs).
    pub keeper: usize,
    /// The boxes merged into it (NMM, greedy NMM) or suppressed by it (NMS), in the order they
    /// are merged.
    pub members: Vec<usize>,
}

/// A box as `sahi`'s `float32` prediction array holds it.
#[derive(Debug, Clone, Copy)]
struct Row32 {
    b: [f32; 4],
    s: f32,
}

impl Row32 {
    fn of(p: &PersonBox) -> Self {
        Self { b: p.bbox.map(|v| v as f32), s: p.score as f32 }
    }

    fn area(&self) -> f32 {
        (self.b[2] - self.b[0]) * (self.b[3] - self.b[1])
    }
}

/// The numpy backend's pairwise metric in `float32` (0 where the denominator is not positive).
fn metric32(a: &Row32, b: &Row32, metric: MatchMetric) -> f32 {
    let w = (a.b[2].min(b.b[2]) - a.b[0].max(b.b[0])).max(0.0);
    let h = (a.b[3].min(b.b[3]) - a.b[1].max(b.b[1])).max(0.0);
    let inter = w * h;
    let (area_a, area_b) = (a.area(), b.area());
    let denominator = match metric {
        MatchMetric::Iou => area_a + area_b - inter,
        MatchMetric::Ios => area_a.min(area_b),
    };
    if denominator > 0.0 { inter / denominator } else { 0.0 }
}

/// `has_match` of two boxes on the Python floats: the metric `> threshold` (NaN, from two
/// empty boxes, never matches).
fn has_match(a: &[f64; 4], b: &[f64; 4], metric: MatchMetric, threshold: f64) -> bool {
    let area = |v: &[f64; 4]| (v[2] - v[0]) * (v[3] - v[1]);
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let value = match metric {
        MatchMetric::Iou => inter / (area(a) + area(b) - inter),
        MatchMetric::Ios => inter / area(a).min(area(b)),
    };
    value > threshold
}

fn check_boxes(boxes: &[PersonBox]) -> Result<(), DetectError> {
    match boxes.iter().position(|p| !p.score.is_finite() || p.bbox.iter().any(|v| !v.is_finite())) {
        Some(i) => Err(DetectError::Tiles(format!(
            "box {i} ({:?}, score {}) is not finite",
            boxes[i].bbox, boxes[i].score
        ))),
        None => Ok(()),
    }
}

/// The input indices in the order the algorithms visit them (module docs: `sahi`'s on the
/// `f32` values, then the `f64` values, then the input order).
fn visit_order(boxes: &[PersonBox], rows: &[Row32]) -> Vec<usize> {
    use std::cmp::Ordering;
    // Finite values only (checked), so partial_cmp decides every pair; −0 equals 0 as in numpy.
    let cmp32 = |a: f32, b: f32| a.partial_cmp(&b).unwrap_or(Ordering::Equal);
    let cmp64 = |a: f64, b: f64| a.partial_cmp(&b).unwrap_or(Ordering::Equal);
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by(|&i, &j| {
        let (a, b) = (&rows[i], &rows[j]);
        let (p, q) = (&boxes[i], &boxes[j]);
        cmp32(b.s, a.s)
            .then_with(|| (0..4).fold(Ordering::Equal, |o, k| o.then(cmp32(a.b[k], b.b[k]))))
            .then_with(|| cmp64(q.score, p.score))
            .then_with(|| (0..4).fold(Ordering::Equal, |o, k| o.then(cmp64(p.bbox[k], q.bbox[k]))))
    });
    order
}

/// `sahi`'s `greedy_nmm`, `nmm` or `nms` (`spec.kind`) on `boxes`: which box keeps which.
///
/// Boxes are visited in the order of the module docs; two boxes match when their `f32` metric
/// is `≥ spec.threshold`. Greedy NMM: a box not yet taken becomes a keeper and takes every
/// later untaken box that matches it. NMM: a box not yet taken becomes a keeper; every box, kept
/// or taken, hands the later untaken boxes it matches and dominates (a lower `f32` score, or
/// the same `f32` score and box) to its keeper, so clusters chain. NMS: a box not yet
/// suppressed is kept and suppresses every later one that matches it. Clusters come in visit
/// order of their keepers; for NMS each holds what its keeper suppressed.
///
/// # Errors
/// [`DetectError::Tiles`] for an invalid `spec` or a box or score that is not finite.
pub fn match_clusters(boxes: &[PersonBox], spec: &MergeSpec) -> Result<Vec<Cluster>, DetectError> {
    spec.validate()?;
    check_boxes(boxes)?;
    let rows: Vec<Row32> = boxes.iter().map(Row32::of).collect();
    let order = visit_order(boxes, &rows);
    // Visit positions from here on: row `order[r]` is the r-th visited.
    let ranked: Vec<Row32> = order.iter().map(|&i| rows[i]).collect();
    let n = ranked.len();
    let threshold = spec.threshold as f32;
    let matches = |i: usize, j: usize| metric32(&ranked[i], &ranked[j], spec.metric) >= threshold;
    let mut clusters: Vec<(usize, Vec<usize>)> = Vec::new();
    match spec.kind {
        MergeKind::GreedyNmm | MergeKind::Nms => {
            let mut taken = vec![false; n];
            for i in 0..n {
                if taken[i] {
                    continue;
                }
                let members: Vec<usize> =
                    (i + 1..n).filter(|&j| !taken[j] && matches(i, j)).collect();
                for &j in &members {
                    taken[j] = true;
                }
                clusters.push((i, members));
            }
        }
        MergeKind::Nmm => {
            // Later boxes only: an earlier one has been visited, so it is a keeper or taken.
            // Of the later ones a box dominates those of lower score and its own duplicates
            // (an equal score sorts the smaller box first, which it does not dominate).
            let dominates = |i: usize, j: usize| {
                let (a, b) = (&ranked[i], &ranked[j]);
                b.s < a.s || (b.s == a.s && b.b == a.b)
            };
            let mut keeper_of: Vec<Option<usize>> = vec![None; n];
            for i in 0..n {
                let cluster = match keeper_of[i] {
                    Some(c) => c,
                    None => {
                        clusters.push((i, Vec::new()));
                        keeper_of[i] = Some(clusters.len() - 1);
                        clusters.len() - 1
                    }
                };
                for (j, keeper) in keeper_of.iter_mut().enumerate().skip(i + 1) {
                    if keeper.is_none() && dominates(i, j) && matches(i, j) {
                        *keeper = Some(cluster);
                        clusters[cluster].1.push(j);
                    }
                }
            }
        }
    }
    Ok(clusters
        .into_iter()
        .map(|(k, members)| Cluster {
            keeper: order[k],
            members: members.into_iter().map(|m| order[m]).collect(),
        })
        .collect())
}

/// `sahi`'s `GreedyNMMPostprocess`, `NMMPostprocess` or `NMSPostprocess` (class-agnostic) of
/// `boxes`: the kept boxes, each cluster merged.
///
/// For NMS the keepers as they are. For the merging kinds each cluster of [`match_clusters`]
/// starts from its keeper and takes its members in order, each only if it still matches the
/// box merged so far (`has_match` on the `f64`s, `>` the threshold — a member that fails is
/// dropped, as `sahi` drops it); the merged box is the union (`get_merged_bbox`: least
/// `x1`, `y1`, greatest `x2`, `y2`) and the score the highest (`get_merged_score`).
///
/// # Shapes
/// - output: one box per cluster, in visit order of the keepers (descending score)
///
/// # Errors
/// As [`match_clusters`].
pub fn merge(boxes: &[PersonBox], spec: &MergeSpec) -> Result<Vec<PersonBox>, DetectError> {
    let clusters = match_clusters(boxes, spec)?;
    Ok(clusters
        .into_iter()
        .map(|cluster| {
            let mut merged = boxes[cluster.keeper];
            if spec.kind == MergeKind::Nms {
                return merged;
            }
            for m in cluster.members {
                let other = &boxes[m];
                if has_match(&merged.bbox, &other.bbox, spec.metric, spec.threshold) {
                    let (a, b) = (merged.bbox, other.bbox);
                    merged.bbox = [a[0].min(b[0]), a[1].min(b[1]), a[2].max(b[2]), a[3].max(b[3])];
                    merged.score = merged.score.max(other.score);
                }
            }
            merged
        })
        .collect())
}

/// The slice size of tiled detection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SliceSize {
    /// The detector's own input size, `(H, W)` of [`crate::Detector::input_hw`]: every full
    /// slice fills the network input exactly, so the letterbox scale is 1 — the detector sees
    /// the photo's own pixels, never shrunk and never blown up. A photo no larger than the
    /// input is one slice, the photo itself, detected as without tiles (and then merged, as
    /// `sahi` merges every result of more than one box). (`sahi`'s `get_auto_slice_params`
    /// chooses from the pixel count alone, without the network input: a 4000×3000 photo gets
    /// 1500×1000 slices, which an 800×1440 input shrinks by 0.53.)
    Auto,
    /// Slices of `(H, W)` pixels.
    Fixed([usize; 2]),
}

impl Default for SliceSize {
    /// `sahi`'s 512×512.
    fn default() -> Self {
        Self::Fixed([SAHI_SLICE, SAHI_SLICE])
    }
}

impl std::str::FromStr for SliceSize {
    type Err = String;
    /// `auto`, a side (`512`) or `HxW` (`640x800`).
    fn from_str(s: &str) -> Result<Self, String> {
        if s.eq_ignore_ascii_case("auto") {
            return Ok(Self::Auto);
        }
        let parse = |v: &str| match v.trim().parse::<usize>() {
            Ok(0) => Err(format!("{s}: a slice is at least 1 pixel")),
            Ok(v) => Ok(v),
            Err(e) => Err(format!("{s}: expected auto, a size in pixels or HxW ({e})")),
        };
        match s.split_once(['x', 'X']) {
            Some((h, w)) => Ok(Self::Fixed([parse(h)?, parse(w)?])),
            None => {
                let side = parse(s)?;
                Ok(Self::Fixed([side, side]))
            }
        }
    }
}

impl std::fmt::Display for SliceSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Auto => write!(f, "auto"),
            Self::Fixed([h, w]) => write!(f, "{h}x{w}"),
        }
    }
}

/// Everything tiled detection is configured by; the defaults are `sahi`'s
/// `get_sliced_prediction` (512×512 slices, overlap 0.2, `GREEDYNMM` / `IOS` / 0.5, the
/// full-image pass on).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileOptions {
    /// Slice size.
    pub slice: SliceSize,
    /// Overlap of vertically adjacent slices, a fraction of the slice height in `[0, 1)`.
    pub overlap_h: f64,
    /// Overlap of horizontally adjacent slices, a fraction of the slice width in `[0, 1)`.
    pub overlap_w: f64,
    /// How the detections of all passes are merged.
    pub merge: MergeSpec,
    /// `perform_standard_pred`: also detect on the whole photo (letterboxed as without tiles)
    /// and merge those boxes in, so people larger than a slice are found whole. As in `sahi`,
    /// only when there is more than one slice.
    pub full_image_pass: bool,
    /// Most slices per network forward pass (≥ 1): the memory bound.
    pub batch: usize,
}

impl Default for TileOptions {
    fn default() -> Self {
        Self {
            slice: SliceSize::default(),
            overlap_h: SAHI_OVERLAP,
            overlap_w: SAHI_OVERLAP,
            merge: MergeSpec::default(),
            full_image_pass: true,
            batch: DEFAULT_TILE_BATCH,
        }
    }
}

impl TileOptions {
    /// The slicing for a detector of network input `input_hw` (`(H, W)`), [`SliceSize::Auto`]
    /// resolved to it.
    pub fn slice_spec(&self, input_hw: [usize; 2]) -> SliceSpec {
        let [slice_h, slice_w] = match self.slice {
            SliceSize::Auto => input_hw,
            SliceSize::Fixed(hw) => hw,
        };
        SliceSpec { slice_h, slice_w, overlap_h: self.overlap_h, overlap_w: self.overlap_w }
    }

    /// Checks every option for a detector of input `input_hw`: one error naming the first
    /// that is wrong.
    ///
    /// # Errors
    /// [`DetectError::Tiles`]: see [`SliceSpec::validate`], [`MergeSpec::validate`], and a
    /// batch of 0.
    pub fn validate(&self, input_hw: [usize; 2]) -> Result<(), DetectError> {
        self.slice_spec(input_hw).validate()?;
        self.merge.validate()?;
        if self.batch == 0 {
            return Err(DetectError::Tiles("a batch of 0 slices per forward pass".into()));
        }
        Ok(())
    }

    /// One line: slice size, overlap, merge, full-image pass (for run records).
    pub fn describe(&self, input_hw: [usize; 2]) -> String {
        let spec = self.slice_spec(input_hw);
        let slice = match self.slice {
            SliceSize::Auto => format!("auto = {}x{}", spec.slice_h, spec.slice_w),
            SliceSize::Fixed([h, w]) => format!("{h}x{w}"),
        };
        let overlap = if self.overlap_h == self.overlap_w {
            format!("{}", self.overlap_h)
        } else {
            format!("{} / {}", self.overlap_h, self.overlap_w)
        };
        format!(
            "SAHI tiles {slice}, overlap {overlap}, {} {} {}, {}",
            self.merge.kind.name(),
            self.merge.metric.name(),
            self.merge.threshold,
            if self.full_image_pass { "with the full-image pass" } else { "slices only" }
        )
    }
}
