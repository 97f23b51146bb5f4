//! Person boxes in, track ids out: ByteTrack's multi-object tracker, exact to the reference
//! implementation (its Kalman filter, IoU with the `+ 1` pixel convention, `lap.lapjv`'s
//! cost-limited assignment, the two-stage association) — no images, models or body types.
//!
//! | ByteTrack (`ifzhang/ByteTrack`, `yolox/tracker`) | here |
//! |---|---|
//! | `kalman_filter.py::KalmanFilter` (`initiate`, `predict` / `multi_predict`, `project`, `update`) | [`kalman`] |
//! | `matching.py::linear_assignment` (`lap.lapjv(extend_cost=True, cost_limit)`) | [`assignment::linear_assignment`] |
//! | `cython_bbox.bbox_overlaps`, `matching.py::iou_distance`, `fuse_score` | [`iou_plus_one`] |
//! | `byte_tracker.py::BYTETracker.update`, `STrack`, `joint_stracks`, `sub_stracks`, `remove_duplicate_stracks` | [`ByteTracker`], [`Track`] |
//!
//! Checked frame by frame against ByteTrack's own output by the `bytetrack_golden` rows of
//! `grouprec parity`. [`smooth`] filters what is predicted along a track (One-Euro, for
//! scalars and rotations).
#![warn(missing_docs)]

pub mod assignment;
mod byte_tracker;
pub mod kalman;
pub mod smooth;

pub use byte_tracker::{
    ByteTracker, Detection, Track, TrackState, TrackedBox, TrackerConfig, iou_plus_one,
};
