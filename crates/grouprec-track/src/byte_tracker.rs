//! ByteTrack's `BYTETracker` (`yolox/tracker/byte_tracker.py`, `basetrack.py`,
//! `matching.py`): per frame, the Kalman prediction of every track, a first association of the
//! confident detections (score > `track_thresh`) with the tracked and lost tracks (IoU fused
//! with the score, cost limit `match_thresh`), a second of the low-score ones (0.1 < score <
//! `track_thresh`) with the tracks still unmatched (plain IoU, limit 0.5), the unconfirmed
//! tracks (one frame old) against the leftover confident detections (limit 0.7), birth of a
//! track from a detection above `track_thresh + 0.1`, loss, removal after `track_buffer`
//! frames lost, and the removal of duplicates between tracked and lost tracks.
//!
//! Python's lists of shared track objects are lists of track ids here, over one store of
//! tracks; every list keeps the order ByteTrack's does, so the online targets come out in its
//! order. Two quirks of the original are kept because its ids depend on them: a lost track
//! removed this frame stays in the lost list until the next frame (ByteTrack subtracts the
//! removed list *before* extending it), where it can still be found again; and an id once
//! removed is dropped from the lost list whenever it returns there.

use std::collections::{BTreeMap, HashSet};

use crate::assignment::linear_assignment;
use crate::kalman::{self, Covariance, Mean, Measurement};

/// The tracker's settings; the defaults are the demo's (`track_thresh` 0.5, `track_buffer`
/// 30, `match_thresh` 0.8, not MOT20, 30 fps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Detections above it are confident (first association, birth above it + 0.1).
    pub track_thresh: f64,
    /// Frames (at 30 fps) a lost track is kept.
    pub track_buffer: usize,
    /// Cost limit of the first association (1 − IoU · score).
    pub match_thresh: f64,
    /// MOT20 mode: no score fusion in the first and unconfirmed associations.
    pub mot20: bool,
    /// Frame rate of the clip; the buffer scales with it.
    pub frame_rate: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            track_thresh: 0.5,
            track_buffer: 30,
            match_thresh: 0.8,
            mot20: false,
            frame_rate: 30.0,
        }
    }
}

impl TrackerConfig {
    /// `int(frame_rate / 30 · track_buffer)`: frames a lost track is kept.
    pub fn max_time_lost(&self) -> u64 {
        (self.frame_rate / 30.0 * self.track_buffer as f64) as u64
    }
}

/// One detection: `[x1, y1, x2, y2]` in image pixels and its score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Corners.
    pub tlbr: [f64; 4],
    /// Score (`obj · cls` for YOLOX).
    pub score: f64,
}

/// A track's state (`TrackState`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackState {
    /// Matched this frame (or just born).
    Tracked,
    /// Not matched; kept for `max_time_lost` frames.
    Lost,
    /// Dropped.
    Removed,
}

/// A track as the tracker holds it (`STrack`).
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Id, counted from 1 per tracker.
    pub id: u64,
    /// State.
    pub state: TrackState,
    /// Confirmed: matched on a second frame (or born on the first frame).
    pub is_activated: bool,
    /// Kalman mean `(x, y, a, h, vx, vy, va, vh)`.
    pub mean: Mean,
    /// Kalman covariance.
    pub covariance: Covariance,
    /// Score of the last detection matched.
    pub score: f64,
    /// Frames matched in a row since (re)activation.
    pub tracklet_len: u64,
    /// Last frame it was matched on (`end_frame`).
    pub frame_id: u64,
    /// Frame it was born on.
    pub start_frame: u64,
}

impl Track {
    /// The Kalman state as `[x, y, w, h]` (top-left corner, size).
    pub fn tlwh(&self) -> [f64; 4] {
        let (x, y, a, h) = (self.mean[0], self.mean[1], self.mean[2], self.mean[3]);
        let w = a * h;
        [x - w / 2.0, y - h / 2.0, w, h]
    }

    /// The Kalman state as `[x1, y1, x2, y2]`.
    pub fn tlbr(&self) -> [f64; 4] {
        let [x, y, w, h] = self.tlwh();
        [x, y, x + w, y + h]
    }
}

/// A track the tracker returns for a frame (an "online target").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedBox {
    /// Track id.
    pub id: u64,
    /// The Kalman state's box `[x, y, w, h]` (not the detection's).
    pub tlwh: [f64; 4],
    /// Score of the detection matched last.
    pub score: f64,
    /// Position in this frame's input of the detection the track was matched with.
    pub detection: usize,
}

/// `(x1, y1, x2, y2)` → `(cx, cy, w / h, h)`.
fn xyah(tlbr: [f64; 4]) -> Measurement {
    let (w, h) = (tlbr[2] - tlbr[0], tlbr[3] - tlbr[1]);
    Measurement::new(tlbr[0] + w / 2.0, tlbr[1] + h / 2.0, w / h, h)
}

/// The IoU of `cython_bbox.bbox_overlaps`, with its `+ 1` pixel convention (a box from 0 to
/// 9 is 10 pixels wide); 0 without overlap.
pub fn iou_plus_one(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = a[2].min(b[2]) - a[0].max(b[0]) + 1.0;
    if iw <= 0.0 {
        return 0.0;
    }
    let ih = a[3].min(b[3]) - a[1].max(b[1]) + 1.0;
    if ih <= 0.0 {
        return 0.0;
    }
    let area = |q: [f64; 4]| (q[2] - q[0] + 1.0) * (q[3] - q[1] + 1.0);
    iw * ih / (area(a) + area(b) - iw * ih)
}

/// `iou_distance` (`1 − IoU`), optionally `fuse_score`d (`1 − IoU · score`), row-major
/// tracks × detections.
fn costs(tracks: &[[f64; 4]], dets: &[Detection], fuse: bool) -> Vec<f64> {
    tracks
        .iter()
        .flat_map(|t| {
            dets.iter().map(move |d| {
                let iou = iou_plus_one(*t, d.tlbr);
                if fuse { 1.0 - iou * d.score } else { 1.0 - iou }
            })
        })
        .collect()
}

/// ByteTrack's tracker: [`Self::update`] once per frame, in order.
#[derive(Debug, Clone)]
pub struct ByteTracker {
    config: TrackerConfig,
    frame_id: u64,
    last_id: u64,
    tracks: BTreeMap<u64, Track>,
    tracked: Vec<u64>,
    lost: Vec<u64>,
    /// Every id ByteTrack's `removed_stracks` has held (it only grows).
    removed: HashSet<u64>,
}

/// Appends the ids of `b` not in `a` (`joint_stracks`).
fn joint(mut a: Vec<u64>, b: &[u64]) -> Vec<u64> {
    for id in b {
        if !a.contains(id) {
            a.push(*id);
        }
    }
    a
}

impl ByteTracker {
    /// A tracker before its first frame.
    pub fn new(config: TrackerConfig) -> Self {
        Self {
            config,
            frame_id: 0,
            last_id: 0,
            tracks: BTreeMap::new(),
            tracked: Vec::new(),
            lost: Vec::new(),
            removed: HashSet::new(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Frames seen so far.
    pub fn frame(&self) -> u64 {
        self.frame_id
    }

    /// A track the tracker holds (tracked or lost), by id.
    pub fn track(&self, id: u64) -> Option<&Track> {
        self.tracks.get(&id)
    }

    fn get(&mut self, id: u64) -> &mut Track {
        self.tracks.get_mut(&id).unwrap_or_else(|| unreachable!("track {id} is listed"))
    }

    /// `STrack.update`: a tracked track matched again.
    fn update_track(&mut self, id: u64, det: &Detection) {
        let frame = self.frame_id;
        let t = self.get(id);
        t.frame_id = frame;
        t.tracklet_len += 1;
        if let Some((m, p)) = kalman::update(&t.mean, &t.covariance, &xyah(det.tlbr)) {
            (t.mean, t.covariance) = (m, p);
        }
        t.state = TrackState::Tracked;
        t.is_activated = true;
        t.score = det.score;
    }

    /// `STrack.re_activate`: a lost track found again (its id kept).
    fn reactivate(&mut self, id: u64, det: &Detection) {
        let frame = self.frame_id;
        let t = self.get(id);
        if let Some((m, p)) = kalman::update(&t.mean, &t.covariance, &xyah(det.tlbr)) {
            (t.mean, t.covariance) = (m, p);
        }
        t.tracklet_len = 0;
        t.state = TrackState::Tracked;
        t.is_activated = true;
        t.frame_id = frame;
        t.score = det.score;
    }

    /// Matches `dets` to the tracks `ids` (their current boxes) under `limit`: updates or
    /// re-activates each matched track into `activated` / `refind`; returns the unmatched
    /// track positions and detection positions.
    fn associate(
        &mut self,
        ids: &[u64],
        (dets, index): (&[Detection], &[usize]),
        (limit, fuse): (f64, bool),
        (activated, refind): (&mut Vec<u64>, &mut Vec<u64>),
        matched_with: &mut BTreeMap<u64, usize>,
    ) -> (Vec<usize>, Vec<usize>) {
        let boxes: Vec<[f64; 4]> = ids.iter().map(|id| self.tracks[id].tlbr()).collect();
        let a = linear_assignment(&costs(&boxes, dets, fuse), ids.len(), dets.len(), limit);
        for &(t, d) in &a.matches {
            let id = ids[t];
            matched_with.insert(id, index[d]);
            if self.tracks[&id].state == TrackState::Tracked {
                self.update_track(id, &dets[d]);
                activated.push(id);
            } else {
                self.reactivate(id, &dets[d]);
                refind.push(id);
            }
        }
        (a.unmatched_rows, a.unmatched_cols)
    }

    /// One frame's detections (image pixels, any order: ByteTrack's input order matters only
    /// for ties) → the confirmed tracks of the frame, in ByteTrack's order. A detection whose
    /// box is not finite or has no area is ignored (ByteTrack's Kalman update would fail on
    /// it).
    pub fn update(&mut self, detections: &[Detection]) -> Vec<TrackedBox> {
        self.frame_id += 1;
        let thresh = self.config.track_thresh;
        let fuse = !self.config.mot20;
        let usable = |d: &&Detection| {
            d.tlbr.iter().chain([&d.score]).all(|v| v.is_finite())
                && d.tlbr[2] > d.tlbr[0]
                && d.tlbr[3] > d.tlbr[1]
        };
        let pick = |keep: &dyn Fn(f64) -> bool| -> (Vec<Detection>, Vec<usize>) {
            detections
                .iter()
                .enumerate()
                .filter(|(_, d)| usable(d) && keep(d.score))
                .map(|(i, d)| (*d, i))
                .unzip()
        };
        let (high, high_index) = pick(&|s| s > thresh);
        let (low, low_index) = pick(&|s| s > 0.1 && s < thresh);
        let mut matched_with: BTreeMap<u64, usize> = BTreeMap::new();
        let (mut activated, mut refind, mut lost_now, mut removed_now) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (unconfirmed, confirmed): (Vec<u64>, Vec<u64>) =
            self.tracked.iter().partition(|id| !self.tracks[id].is_activated);

        // First association: confident detections against tracked and lost tracks, after the
        // Kalman prediction (a track that is not tracked predicts without height velocity).
        let pool = joint(confirmed, &self.lost);
        for id in &pool {
            let t = self.get(*id);
            let mut mean = t.mean;
            if t.state != TrackState::Tracked {
                mean[7] = 0.0;
            }
            (t.mean, t.covariance) = kalman::predict(&mean, &t.covariance);
        }
        let (u_track, u_det) = self.associate(
            &pool,
            (&high, &high_index),
            (self.config.match_thresh, fuse),
            (&mut activated, &mut refind),
            &mut matched_with,
        );

        // Second association: low-score detections against the tracks still tracked.
        let remaining: Vec<u64> = u_track
            .iter()
            .map(|&i| pool[i])
            .filter(|id| self.tracks[id].state == TrackState::Tracked)
            .collect();
        let (u_remaining, _) = self.associate(
            &remaining,
            (&low, &low_index),
            (0.5, false),
            (&mut activated, &mut refind),
            &mut matched_with,
        );
        for i in u_remaining {
            let id = remaining[i];
            let t = self.get(id);
            if t.state != TrackState::Lost {
                t.state = TrackState::Lost;
                lost_now.push(id);
            }
        }

        // Unconfirmed tracks (born last frame) against the confident detections left.
        let left: Vec<Detection> = u_det.iter().map(|&i| high[i]).collect();
        let left_index: Vec<usize> = u_det.iter().map(|&i| high_index[i]).collect();
        let (u_unconfirmed, u_left) = self.associate(
            &unconfirmed,
            (&left, &left_index),
            (0.7, fuse),
            (&mut activated, &mut refind),
            &mut matched_with,
        );
        for i in u_unconfirmed {
            let id = unconfirmed[i];
            self.get(id).state = TrackState::Removed;
            removed_now.push(id);
        }

        // Births.
        let det_thresh = thresh + 0.1;
        for i in u_left {
            let det = left[i];
            if det.score < det_thresh {
                continue;
            }
            self.last_id += 1;
            let (mean, covariance) = kalman::initiate(&xyah(det.tlbr));
            let id = self.last_id;
            self.tracks.insert(
                id,
                Track {
                    id,
                    state: TrackState::Tracked,
                    is_activated: self.frame_id == 1,
                    mean,
                    covariance,
                    score: det.score,
                    tracklet_len: 0,
                    frame_id: self.frame_id,
                    start_frame: self.frame_id,
                },
            );
            activated.push(id);
            matched_with.insert(id, left_index[i]);
        }

        // Lost tracks past the buffer are removed.
        let max_lost = self.config.max_time_lost();
        for id in self.lost.clone() {
            let frame = self.frame_id;
            let t = self.get(id);
            if frame - t.frame_id > max_lost {
                t.state = TrackState::Removed;
                removed_now.push(id);
            }
        }

        // The lists, in ByteTrack's order of operations.
        let still: Vec<u64> = self
            .tracked
            .iter()
            .copied()
            .filter(|id| self.tracks[id].state == TrackState::Tracked)
            .collect();
        let tracked = joint(joint(still, &activated), &refind);
        let mut lost: Vec<u64> =
            self.lost.iter().copied().filter(|id| !tracked.contains(id)).collect();
        lost.extend(lost_now);
        lost.retain(|id| !self.removed.contains(id));
        self.removed.extend(removed_now);
        let (tracked, lost) = self.remove_duplicates(tracked, lost);
        self.tracked = tracked;
        self.lost = lost;
        let listed: HashSet<u64> = self.tracked.iter().chain(&self.lost).copied().collect();
        self.tracks.retain(|id, _| listed.contains(id));
        self.tracked
            .iter()
            .map(|id| &self.tracks[id])
            .filter(|t| t.is_activated)
            .filter_map(|t| {
                // Every confirmed tracked track was matched (or born) this frame.
                let detection = *matched_with.get(&t.id)?;
                Some(TrackedBox { id: t.id, tlwh: t.tlwh(), score: t.score, detection })
            })
            .collect()
    }

    /// `remove_duplicate_stracks`: of a tracked and a lost track closer than IoU 0.85, the one
    /// tracked for the shorter time goes (the tracked one on a tie, as ByteTrack's `else`).
    fn remove_duplicates(&self, a: Vec<u64>, b: Vec<u64>) -> (Vec<u64>, Vec<u64>) {
        let (mut drop_a, mut drop_b) = (HashSet::new(), HashSet::new());
        for (p, ia) in a.iter().enumerate() {
            for (q, ib) in b.iter().enumerate() {
                let (ta, tb) = (&self.tracks[ia], &self.tracks[ib]);
                if 1.0 - iou_plus_one(ta.tlbr(), tb.tlbr()) < 0.15 {
                    if ta.frame_id - ta.start_frame > tb.frame_id - tb.start_frame {
                        drop_b.insert(q);
                    } else {
                        drop_a.insert(p);
                    }
                }
            }
        }
        let keep = |v: Vec<u64>, drop: &HashSet<usize>| {
            v.into_iter().enumerate().filter(|(i, _)| !drop.contains(i)).map(|(_, id)| id).collect()
        };
        (keep(a, &drop_a), keep(b, &drop_b))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn det(x: f64, y: f64, score: f64) -> Detection {
        Detection { tlbr: [x, y, x + 40.0, y + 100.0], score }
    }

    #[test]
    fn the_plus_one_iou_of_cython_bbox() {
        // two 10 × 10 pixel boxes (0..9) overlapping in 5 × 10 pixels
        let iou = iou_plus_one([0.0, 0.0, 9.0, 9.0], [5.0, 0.0, 14.0, 9.0]);
        assert!((iou - 50.0 / 150.0).abs() < 1e-15);
        assert_eq!(iou_plus_one([0.0, 0.0, 9.0, 9.0], [10.0, 0.0, 19.0, 9.0]), 0.0);
        assert_eq!(iou_plus_one([0.0, 0.0, 9.0, 9.0], [0.0, 0.0, 9.0, 9.0]), 1.0);
    }

    #[test]
    fn people_keep_their_ids_through_a_crossing_and_a_gap() {
        let mut tracker = ByteTracker::new(TrackerConfig::default());
        let mut ids = Vec::new();
        for t in 0..40 {
            let x = f64::from(t) * 10.0;
            let mut dets = vec![det(100.0 + x, 200.0, 0.9), det(600.0 - x, 205.0, 0.85)];
            if (15..20).contains(&t) {
                dets.truncate(1); // the second person is missed for 5 frames
            }
            let out = tracker.update(&dets);
            for b in &out {
                // each target names the detection it was matched with this frame
                let d = dets[b.detection].tlbr;
                assert!((b.tlwh[0] - d[0]).abs() < 15.0, "frame {t}: {b:?} vs {d:?}");
            }
            if t == 0 {
                // born on the first frame: confirmed at once
                assert_eq!(out.iter().map(|b| b.id).collect::<Vec<_>>(), [1, 2]);
            }
            ids.push(out.iter().map(|b| b.id).collect::<Vec<_>>());
        }
        assert!(ids[16] == [1], "{:?}", ids[16]);
        // found again after the gap, with its old id
        assert!(ids[25].contains(&2) && ids[25].len() == 2, "{:?}", ids[25]);
        assert_eq!(tracker.track(2).map(|t| t.state), Some(TrackState::Tracked));
        // the tracker follows the boxes, not the order of the detections: person 1 stays right
        let right = tracker.track(1).unwrap().tlwh()[0];
        assert!((right - (100.0 + 390.0)).abs() < 5.0, "{right}");
    }

    #[test]
    fn births_need_confidence_and_low_scores_only_extend_tracks() {
        let mut tracker = ByteTracker::new(TrackerConfig::default());
        tracker.update(&[]);
        // frame 2: 0.55 is confident (first association) but below the birth threshold 0.6
        assert!(tracker.update(&[det(0.0, 0.0, 0.55)]).is_empty());
        assert!(tracker.tracks.is_empty());
        // a 0.65 detection is born unconfirmed and confirmed when matched on the next frame
        assert!(tracker.update(&[det(0.0, 0.0, 0.65)]).is_empty());
        let out = tracker.update(&[det(2.0, 0.0, 0.65)]);
        assert_eq!(out.iter().map(|b| b.id).collect::<Vec<_>>(), [1]);
        // a low-score detection (0.3) keeps the track alive through the second association
        let out = tracker.update(&[det(4.0, 0.0, 0.3)]);
        assert_eq!((out.len(), out[0].score), (1, 0.3));
        // a low-score detection alone never starts a track
        let mut fresh = ByteTracker::new(TrackerConfig::default());
        assert!(fresh.update(&[det(0.0, 0.0, 0.3)]).is_empty());
        assert!(fresh.tracks.is_empty());
        // an unconfirmed track that is not matched again is removed, its id spent
        let mut lone = ByteTracker::new(TrackerConfig::default());
        lone.update(&[]);
        lone.update(&[det(0.0, 0.0, 0.9)]);
        lone.update(&[]);
        assert!(lone.tracks.is_empty());
        lone.update(&[det(500.0, 0.0, 0.9)]);
        assert_eq!(lone.tracked, [2]);
    }

    #[test]
    fn a_lost_track_is_removed_after_the_buffer() {
        let config = TrackerConfig { track_buffer: 3, ..TrackerConfig::default() };
        let mut tracker = ByteTracker::new(config);
        tracker.update(&[det(0.0, 0.0, 0.9)]);
        for _ in 0..3 {
            assert!(tracker.update(&[]).is_empty());
            assert_eq!(tracker.lost, [1]);
        }
        // 4 frames since its last match > 3: removed (it lingers one frame, as in ByteTrack)
        tracker.update(&[]);
        assert_eq!(tracker.track(1).map(|t| t.state), Some(TrackState::Removed));
        tracker.update(&[]);
        assert!(tracker.lost.is_empty() && tracker.tracks.is_empty());
        // degenerate boxes are ignored
        assert!(tracker.update(&[Detection { tlbr: [5.0, 5.0, 5.0, 9.0], score: 0.9 }]).is_empty());
        assert!(tracker.tracks.is_empty());
    }
}
