//! What can go wrong reading an image or cutting a crop.

use std::path::PathBuf;

/// Errors of this crate; each names the file, the box or the crop it is about.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// An image file could not be decoded (unknown format, truncated or corrupt data, or over
    /// the decoder memory limit).
    #[error("{path}: cannot decode image: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: image::ImageError,
    },
    /// A box that does not define a crop: non-finite coordinates, zero or negative width or
    /// height, coordinates too large, or a crop window that rounds to zero pixels.
    #[error("degenerate box [{x1}, {y1}, {x2}, {y2}]: {reason}", x1 = bbox[0], y1 = bbox[1], x2 = bbox[2], y2 = bbox[3])]
    DegenerateBox {
        /// The box `[x1, y1, x2, y2]`.
        bbox: [f64; 4],
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A crop geometry (centre / scale) that does not define a crop: non-finite values, too
    /// large, or a window that rounds to zero pixels.
    #[error("degenerate crop (centre [{cx}, {cy}], scale {scale}): {reason}", cx = center[0], cy = center[1])]
    DegenerateCrop {
        /// Crop centre `(cx, cy)`.
        center: [f64; 2],
        /// Crop scale.
        scale: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// Crops that cannot be stacked into one batch tensor.
    #[error("cannot batch crops: {0}")]
    Batch(String),
}
