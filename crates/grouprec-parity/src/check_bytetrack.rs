//! `bytetrack_golden`: ByteTrack's own `BYTETracker` over a synthetic 60-frame sequence
//! against `grouprec_track::ByteTracker`, frame by frame.
//!
//! One row per frame: the online targets `track_id, x, y, w, h, score` in the tracker's order.
//! The ids must be the reference's exactly — a different id, count or order is an infinite
//! error — and the Kalman boxes and scores within [`BYTETRACK_TOLERANCE`] (ours in `f64` as
//! numpy computes, the golden stored in `f32`). The settings are read from `config.*`; every
//! key of the file must be checked or consumed.

use std::path::Path;

use burn::prelude::*;
use grouprec_track::{ByteTracker, Detection, TrackerConfig};

use crate::{Golden, ParityError, ParityRow, relative_l2};

/// Tolerance (relative L2 per frame) of the boxes and scores; ids are exact.
pub const BYTETRACK_TOLERANCE: f64 = 1e-6;

/// The golden's detection rows `x1, y1, x2, y2, score` (a flat `(n, 5)` tensor) as the
/// tracker's input.
pub fn golden_detections(rows: &[f32]) -> Vec<Detection> {
    rows.chunks_exact(5)
        .map(|r| Detection {
            tlbr: [r[0], r[1], r[2], r[3]].map(f64::from),
            score: f64::from(r[4]),
        })
        .collect()
}

fn golden_error(golden: &Golden, reason: impl std::fmt::Display) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: reason.to_string() }
}

/// The Python float a setting was written as: the shortest decimal of its `f32` (`0.8`).
fn python_float(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

fn scalar(golden: &Golden, key: &str) -> Result<f64, ParityError> {
    match golden.get(key)?.data.as_slice() {
        [v] => Ok(python_float(*v)),
        other => {
            Err(golden_error(golden, format!("`{key}` is {} values, expected 1", other.len())))
        }
    }
}

/// The tracker settings of `config.*`.
fn config(golden: &Golden) -> Result<(TrackerConfig, usize), ParityError> {
    let config = TrackerConfig {
        track_thresh: scalar(golden, "config.track_thresh")?,
        track_buffer: scalar(golden, "config.track_buffer")? as usize,
        match_thresh: scalar(golden, "config.match_thresh")?,
        mot20: false,
        frame_rate: scalar(golden, "config.frame_rate")?,
    };
    // Detections are in image pixels with img_size = the image size: ByteTrack's scale is 1.
    let hw = &golden.get("config.image_hw")?.data;
    if hw.len() != 2 || hw.iter().any(|v| *v <= 0.0) {
        return Err(golden_error(golden, format!("`config.image_hw` is {hw:?}")));
    }
    Ok((config, scalar(golden, "config.frames")? as usize))
}

pub(crate) fn check(
    golden: &Golden,
    _dir: &Path,
    _device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let (settings, frames) = config(golden)?;
    let mut tracker = ByteTracker::new(settings);
    let mut rows = Vec::new();
    let mut consumed: Vec<String> = [
        "config.track_thresh",
        "config.track_buffer",
        "config.match_thresh",
        "config.frame_rate",
        "config.frames",
        "config.image_hw",
    ]
    .map(str::to_owned)
    .to_vec();
    for t in 0..frames {
        let det_key = format!("frame{t}.detections");
        let dets = golden.get(&det_key)?;
        if dets.shape.len() != 2 || (dets.shape[1] != 5 && dets.shape[0] > 0) {
            return Err(golden_error(golden, format!("`{det_key}` is {:?}", dets.shape)));
        }
        let detections = golden_detections(&dets.data);
        let online = tracker.update(&detections);
        let key = format!("frame{t}.tracks");
        let reference = golden.get(&key)?;
        let ours: Vec<f32> = online
            .iter()
            .flat_map(|b| {
                [b.id as f64, b.tlwh[0], b.tlwh[1], b.tlwh[2], b.tlwh[3], b.score].map(|v| v as f32)
            })
            .collect();
        let ids = |rows: &[f32]| rows.chunks_exact(6).map(|r| r[0]).collect::<Vec<_>>();
        let error = if reference.shape.as_slice() == [online.len(), 6]
            && ids(&ours) == ids(&reference.data)
        {
            relative_l2(&ours, &reference.data)
        } else {
            f64::INFINITY
        };
        rows.push(ParityRow {
            golden: golden.name.clone(),
            key,
            error,
            tolerance: BYTETRACK_TOLERANCE,
        });
        consumed.push(det_key);
    }
    let missed: Vec<&str> = golden
        .keys()
        .filter(|k| !consumed.iter().any(|c| c == k) && !rows.iter().any(|r| r.key == *k))
        .collect();
    if !missed.is_empty() {
        return Err(golden_error(golden, format!("keys not checked: {missed:?}")));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed golden: every frame's ids exact and boxes within the tolerance.
    #[test]
    fn the_bytetrack_golden_holds_frame_by_frame() {
        let path = crate::workspace_reference_dir().join("bytetrack_golden.safetensors");
        let golden = Golden::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let rows =
            check(&golden, Path::new("."), &Device::flex()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rows.len(), 60);
        let failing: Vec<_> = rows.iter().filter(|r| !r.pass()).collect();
        assert!(failing.is_empty(), "{failing:?}");
        assert_eq!(python_float(0.8), 0.8);
    }
}
