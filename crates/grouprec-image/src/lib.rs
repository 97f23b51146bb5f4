//! Images in, pixels out: the one image reader (what the official code's `cv2.imread` returns),
//! the official person crops and the detector's letterbox — no annotation, model or dataset
//! types, so the detector, the data pipeline and inference share one implementation.
//!
//! - [`decode`]: files and bytes → RGB8 as OpenCV decodes them (libjpeg-turbo for JPEG, EXIF
//!   orientation, alpha dropped, 16-bit scaled), under a decoder memory limit.
//! - [`crops`]: the CLIFF crop (`relation`, 256×192) and the SPIN crop (`relation_joint`,
//!   224×224) of a box, with `cv2.resize`'s float interpolation and the ImageNet normalisation.
//! - [`letterbox`]: YOLOX's `preproc` (OpenCV's 8-bit bilinear resize onto a grey canvas).
#![warn(missing_docs)]

pub mod crops;
pub mod decode;
mod error;
pub mod letterbox;

pub use crops::{
    Crop, CropKind, Rgb, RgbImage, cliff_crop, crops_to_tensor, spin_crop, spin_crop_sized,
};
pub use decode::{
    DECODE_MAX_ALLOC, Orientation, ReadOptions, decode_rgb, read_rgb, read_rgb_with,
    stored_dimensions,
};
pub use error::Error;
pub use letterbox::{Letterboxed, Preprocessing, letterbox};

/// A person box `(x1, y1, x2, y2)` in original-image pixels with its detector score — what
/// the detector finds and the reconstruction crops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonBox {
    /// Corners in pixels (not clipped to the image, as the official demo keeps them).
    pub bbox: [f64; 4],
    /// Detector score (`obj · cls_conf`; 1 for given boxes without one).
    pub score: f64,
}
