//! The only crate that decodes images and annotation files: crops, readers and batching for GroupRec.
//!
//! For now it holds only the [`crops`] module: decoding an image file into an RGB8 buffer
//! ([`crops::read_rgb`]) and the two person crops of the official implementation, cut from that
//! `u8` buffer directly (the whole image is never converted to `f32`):
//!
//! | official code | model | here |
//! |---|---|---|
//! | `utils/cliff_module.py` crop (256×192, ×1.1 box rescale, `cv2.resize` INTER_LINEAR) | `relation` | [`crops::cliff_crop`] |
//! | `utils/imutils.crop` (224×224 square, INTER_CUBIC, pixel noise, clip to [0, 255]) | `relation_joint` | [`crops::spin_crop`] |
//!
//! Both are pure functions of the image and a box `[x1, y1, x2, y2]` and return a normalized
//! CHW [`crops::Crop`]; [`crops::crops_to_tensor`] stacks crops into a `[N, 3, H, W]` tensor on
//! a device.
//!
//! - [`annotation`]: what every reader produces ([`annotation::FrameAnnotation`]) and the
//!   [`annotation::Dataset`] trait.
//! - [`sample`]: official per-person ground truth ([`sample::GroupSample`]) and the padded
//!   `(B, N)` [`sample::Batch`] the trainer and `eval` consume.
#![warn(missing_docs)]

pub mod annotation;
pub mod crops;
pub mod sample;

use std::path::PathBuf;

/// What can go wrong while decoding inputs or cutting crops.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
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
