//! YOLOX's letterbox preprocessing (`yolox/data/data_augment.py::preproc`): the image resized
//! by `r = min(H/h, W/w)` to `(int(w·r), int(h·r))`, pasted at the top-left of an `H × W`
//! canvas of 114, then normalised as the checkpoint family expects ([`Preprocessing`]).
//!
//! **Resize.** The official code calls `cv2.resize(img, …, INTER_LINEAR)` on the `uint8`
//! image and only then converts to float, so the resized pixels are OpenCV's fixed-point
//! `uint8` result (every value of the golden `input.preproc` is an integer), not the float
//! interpolation of [`crate::crops`]. The source coordinates and tap weights are those of
//! [`crate::crops`] (same `cv::resize` mapping); the arithmetic is OpenCV's 8-bit path:
//! - weights quantised to `saturate_cast<short>(w · 2048)` (round half to even);
//! - horizontal pass in `i32`: `Σ src · α`;
//! - vertical pass as OpenCV's SIMD kernel (`VResizeLinearVec_32s8u`) rounds it:
//!   `((((r0 >> 4) · β0) >> 16) + (((r1 >> 4) · β1) >> 16) + 2) >> 2`, saturated to
//!   `0..=255`. OpenCV's scalar tail (at most the last few values of a row whose `3·w'` is not
//!   a multiple of the vector width) rounds `(r0·β0 + r1·β1 + 2^21) >> 22` instead, which
//!   can differ by one grey level; the golden's rows are all vector-processed.

use std::collections::BTreeMap;

use burn::prelude::*;

use crate::RgbImage;
use crate::crops::{Kernel, taps};

/// Canvas value outside the resized image (both official variants).
pub const PAD_VALUE: u8 = 114;

/// The legacy mean per RGB channel, as the Python floats (`f64`) numpy subtracts from its
/// `f64` canvas (the crops' `f32` constants would be off by ~1e-8).
const LEGACY_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
/// The legacy std per RGB channel (see [`LEGACY_MEAN`]).
const LEGACY_STD: [f64; 3] = [0.229, 0.224, 0.225];

/// OpenCV's `INTER_RESIZE_COEF_BITS`: tap weights are multiples of 2⁻¹¹.
const COEF_SCALE: f32 = 2048.0;

/// How the letterboxed pixels are normalised: the two `preproc` variants of the YOLOX
/// releases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preprocessing {
    /// `legacy=True` (ByteTrack, YOLOX < 0.2): channels reversed to RGB, `/255`, minus the
    /// ImageNet mean, divided by its std (the pad becomes `(114/255 − mean)/std`).
    Legacy,
    /// `legacy=False` (Megvii YOLOX ≥ 0.2, the COCO checkpoints): BGR order as `cv2.imread`
    /// gives it, values 0–255, no normalisation.
    Raw,
}

/// A letterboxed network input.
#[derive(Debug, Clone, PartialEq)]
pub struct Letterboxed {
    /// `(3, H, W)` channel-major values (RGB for [`Preprocessing::Legacy`], BGR for
    /// [`Preprocessing::Raw`]).
    pub data: Vec<f32>,
    /// `(H, W)`.
    pub input_hw: [usize; 2],
    /// `(int(h·r), int(w·r))`: the image's part of the canvas, at the top-left.
    pub resized_hw: [usize; 2],
    /// `r`: network-input pixels per image pixel (boxes are divided by it).
    pub ratio: f64,
}

impl Letterboxed {
    /// The input as a `[1, 3, H, W]` tensor.
    pub fn to_tensor(&self, device: &Device) -> Tensor<4> {
        let [h, w] = self.input_hw;
        Tensor::<1>::from_floats(self.data.as_slice(), device).reshape([1, 3, h, w])
    }
}

/// Why an image cannot be letterboxed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LetterboxError {
    /// The image has no pixels.
    #[error("empty image ({width}x{height})")]
    EmptyImage {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// The network input has no pixels.
    #[error("network input {h}x{w} has no pixels", h = hw[0], w = hw[1])]
    EmptyInput {
        /// `(H, W)`.
        hw: [usize; 2],
    },
    /// The resized image would be zero pixels wide or high (`cv2.resize` refuses it).
    #[error("a {width}x{height} image resizes to {rw}x{rh} pixels for a {h}x{w} input", rw = resized_hw[1], rh = resized_hw[0], h = input_hw[0], w = input_hw[1])]
    TooThin {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// `(int(h·r), int(w·r))`.
        resized_hw: [usize; 2],
        /// `(H, W)`.
        input_hw: [usize; 2],
    },
}

/// The official `preproc(img, input_hw)` of an RGB image (the file's pixels; OpenCV would hold
/// them as BGR, which only changes which output channel is which).
pub fn letterbox(
    img: &RgbImage,
    input_hw: [usize; 2],
    mode: Preprocessing,
) -> Result<Letterboxed, LetterboxError> {
    let (width, height) = img.dimensions();
    if width == 0 || height == 0 {
        return Err(LetterboxError::EmptyImage { width, height });
    }
    let [ih, iw] = input_hw;
    if ih == 0 || iw == 0 {
        return Err(LetterboxError::EmptyInput { hw: input_hw });
    }
    let (h, w) = (f64::from(height), f64::from(width));
    let ratio = (ih as f64 / h).min(iw as f64 / w);
    // `int(...)` truncates; the clamp only guards against r·w rounding above W.
    let resized_hw = [((h * ratio) as usize).min(ih), ((w * ratio) as usize).min(iw)];
    if resized_hw.contains(&0) {
        return Err(LetterboxError::TooThin { width, height, resized_hw, input_hw });
    }
    let resized = resize_u8(img, resized_hw);

    let plane = ih * iw;
    let [rh, rw] = resized_hw;
    let mut data = vec![0.0f32; 3 * plane];
    for y in 0..ih {
        for x in 0..iw {
            let px = if y < rh && x < rw {
                let i = (y * rw + x) * 3;
                [resized[i], resized[i + 1], resized[i + 2]]
            } else {
                [PAD_VALUE; 3]
            };
            for (c, &v) in px.iter().enumerate() {
                let (out_c, value) = match mode {
                    // f64 like numpy's canvas (`np.ones(...) * 114.0`), cast at the end.
                    Preprocessing::Legacy => {
                        (c, ((f64::from(v) / 255.0 - LEGACY_MEAN[c]) / LEGACY_STD[c]) as f32)
                    }
                    Preprocessing::Raw => (2 - c, f32::from(v)),
                };
                data[out_c * plane + y * iw + x] = value;
            }
        }
    }
    Ok(Letterboxed { data, input_hw, resized_hw, ratio })
}

/// `saturate_cast<short>(w · 2048)`: OpenCV's `cvRound` (half to even) then the `i16` range.
fn fixed_weight(w: f32) -> i32 {
    ((w * COEF_SCALE).round_ties_even() as i32).clamp(i32::from(i16::MIN), i32::from(i16::MAX))
}

/// `cv2.resize(img_u8, (w', h'), INTER_LINEAR)`: interleaved RGB `u8`, row-major.
fn resize_u8(img: &RgbImage, [rh, rw]: [usize; 2]) -> Vec<u8> {
    let (iw, ih) = (img.width() as usize, img.height() as usize);
    let xt = taps(iw as i64, rw, Kernel::Linear);
    let yt = taps(ih as i64, rh, Kernel::Linear);
    let alpha: Vec<i32> = xt.weight.iter().map(|&w| fixed_weight(w)).collect();
    let beta: Vec<i32> = yt.weight.iter().map(|&w| fixed_weight(w)).collect();
    let raw = img.as_raw();

    let hresize = |y: usize| -> Vec<i32> {
        let row = &raw[y * iw * 3..(y + 1) * iw * 3];
        let mut out = vec![0i32; rw * 3];
        for (d, px) in out.chunks_exact_mut(3).enumerate() {
            for k in 0..xt.len {
                let x = xt.index[d * xt.len + k] as usize;
                let a = alpha[d * xt.len + k];
                for c in 0..3 {
                    px[c] += i32::from(row[x * 3 + c]) * a;
                }
            }
        }
        out
    };

    let mut hrows: BTreeMap<i64, Vec<i32>> = BTreeMap::new();
    for &r in &yt.index {
        hrows.entry(r).or_insert_with(|| hresize(r as usize));
    }
    let mut out = vec![0u8; rh * rw * 3];
    for (d, line) in out.chunks_exact_mut(rw * 3).enumerate() {
        let (s0, s1) = (&hrows[&yt.index[d * yt.len]], &hrows[&yt.index[d * yt.len + 1]]);
        let (b0, b1) = (beta[d * yt.len], beta[d * yt.len + 1]);
        for (o, (&v0, &v1)) in line.iter_mut().zip(s0.iter().zip(s1)) {
            let v = ((((v0 >> 4) * b0) >> 16) + (((v1 >> 4) * b1) >> 16) + 2) >> 2;
            *o = v.clamp(0, 255) as u8;
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::Rgb;

    #[test]
    fn weights_quantise_like_opencv() {
        assert_eq!(fixed_weight(1.0), 2048);
        assert_eq!(fixed_weight(0.0), 0);
        assert_eq!(fixed_weight(0.25), 512);
        // 0.5 / 2048 steps round half to even: 1.5 → 2, 2.5 → 2.
        assert_eq!(fixed_weight(1.5 / 2048.0), 2);
        assert_eq!(fixed_weight(2.5 / 2048.0), 2);
    }

    #[test]
    fn identity_size_keeps_pixels_and_pads_with_114() {
        let mut img = RgbImage::new(4, 2);
        for (i, p) in img.pixels_mut().enumerate() {
            *p = Rgb([i as u8 * 10, 200, 3]);
        }
        let lb = letterbox(&img, [4, 4], Preprocessing::Raw).unwrap();
        assert_eq!((lb.ratio, lb.resized_hw), (1.0, [2, 4]));
        let plane = 16;
        // Raw is BGR: channel 0 holds blue.
        assert_eq!(&lb.data[..4], &[3.0; 4]);
        assert_eq!(&lb.data[2 * plane..2 * plane + 4], &[0.0, 10.0, 20.0, 30.0]);
        assert_eq!(lb.data[8], 114.0);
        assert_eq!(lb.data[2 * plane + 15], 114.0);
        let legacy = letterbox(&img, [4, 4], Preprocessing::Legacy).unwrap();
        let expect = ((200.0 / 255.0 - 0.456) / 0.224) as f32;
        assert_eq!(legacy.data[plane], expect);
    }

    #[test]
    fn constant_image_stays_constant_under_resize() {
        let img = RgbImage::from_pixel(37, 23, Rgb([7, 128, 255]));
        let lb = letterbox(&img, [64, 96], Preprocessing::Raw).unwrap();
        let [rh, rw] = lb.resized_hw;
        assert_eq!(lb.resized_hw, [(23.0 * lb.ratio) as usize, (37.0 * lb.ratio) as usize]);
        for y in 0..rh {
            for x in 0..rw {
                assert_eq!(lb.data[y * 96 + x], 255.0, "({y}, {x})");
                assert_eq!(lb.data[2 * 64 * 96 + y * 96 + x], 7.0);
            }
        }
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let empty = RgbImage::new(0, 5);
        assert!(matches!(
            letterbox(&empty, [32, 32], Preprocessing::Raw),
            Err(LetterboxError::EmptyImage { .. })
        ));
        let img = RgbImage::new(4, 4);
        assert!(matches!(
            letterbox(&img, [0, 32], Preprocessing::Raw),
            Err(LetterboxError::EmptyInput { .. })
        ));
        let thin = RgbImage::new(1000, 1);
        let err = letterbox(&thin, [32, 32], Preprocessing::Raw).unwrap_err();
        assert!(matches!(err, LetterboxError::TooThin { resized_hw: [0, 32], .. }), "{err}");
    }
}
