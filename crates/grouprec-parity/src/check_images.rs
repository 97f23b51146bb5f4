//! `image_decode_golden`: what OpenCV's `cv2.imread(file, cv2.IMREAD_COLOR)` (the official
//! code's reader) decodes for each image file beside the golden, against the project's reader
//! ([`grouprec_image::read_rgb`]). One row per key `decoded.<file name>`: the file of
//! that name in the golden's own folder is decoded, so any folder laid out this way is checked.

use std::path::Path;

use burn::prelude::*;
use grouprec_image::read_rgb;

use crate::{Golden, ParityError, ParityRow, relative_l2};

/// Tolerance (relative L2 error) of every decoded image: zero — JPEG goes through
/// libjpeg-turbo's decoder as in OpenCV, the other formats are lossless.
pub const IMAGE_TOLERANCE: f64 = 0.0;

/// Prefix of the golden's keys; the rest is the file name.
const PREFIX: &str = "decoded.";

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    _device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let mut rows = Vec::new();
    for key in golden.keys() {
        let Some(file) = key.strip_prefix(PREFIX) else { continue };
        let reference = golden.get(key)?;
        // A file that cannot be decoded, or decodes to another size, is a failing row (+∞),
        // not the end of the run.
        let error = match read_rgb(&dir.join(file)) {
            Ok(img) if reference.shape == [img.height() as usize, img.width() as usize, 3] => {
                let ours: Vec<f32> = img.as_raw().iter().map(|&v| f32::from(v)).collect();
                relative_l2(&ours, &reference.data)
            }
            _ => f64::INFINITY,
        };
        rows.push(ParityRow {
            golden: golden.name.clone(),
            key: key.to_owned(),
            error,
            tolerance: IMAGE_TOLERANCE,
        });
    }
    if rows.is_empty() {
        return Err(ParityError::Golden {
            file: golden.name.clone(),
            reason: format!("no `{PREFIX}<file name>` key"),
        });
    }
    Ok(rows)
}
