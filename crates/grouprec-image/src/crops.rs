//! The two person crops of the official implementation (CLIFF's for
//! `relation`, SPIN's for `relation_joint`), reproducing OpenCV's `cv2.resize` exactly enough
//! for the golden crops.
//!
//! Both crops follow the same steps as the official code: a crop window `[ul, br)` in image
//! pixels, a zero canvas of that size holding the overlapping image region, a resize of the
//! canvas to the network input, then `/255` and the ImageNet normalization in CHW order. The
//! canvas is never materialized: each resize tap reads the `u8` image at `ul + tap` (zero outside
//! the image), so a box over a gigapixel image costs only the taps of its output pixels.
//!
//! **Resize.** OpenCV's `resize` for floating-point images maps output pixel `d` to source
//! coordinate `f = (d + 0.5) · src/dst − 0.5` (computed in `f32`), takes `s = ⌊f⌋` and the
//! fraction `t = f − s`, and combines the taps with no fixed-point rounding:
//! - INTER_LINEAR: taps `s, s+1` with weights `1 − t, t`; where `s < 0` or `s ≥ src − 1`
//!   OpenCV uses the clamped edge pixel alone (`t = 0`).
//! - INTER_CUBIC: taps `s−1 … s+2` with OpenCV's `interpolateCubic` weights (`A = −0.75`),
//!   tap indices clamped to `[0, src − 1]` (border replicate).
//!
//! The resize is separable (rows of the canvas horizontally, then vertically), as in OpenCV.

use std::collections::BTreeMap;

use burn::prelude::*;
/// The decoded image type the crops read, and its pixel (from `image`).
pub use image::{Rgb, RgbImage};

use crate::Error;

/// ImageNet mean per RGB channel, on `[0, 1]` values.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet standard deviation per RGB channel, on `[0, 1]` values.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Largest box coordinate accepted (pixels): far beyond any real image, small enough that the
/// window arithmetic stays exact in `i64` and `f64`.
const MAX_COORD: f64 = 1e9;

/// A crop window in image pixels: the canvas covers columns `ul[0]..br[0]` and rows
/// `ul[1]..br[1]` (end exclusive), as the official `crop` slices it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropWindow {
    /// Upper-left corner `(x, y)`, inclusive.
    pub ul: [i64; 2],
    /// Bottom-right corner `(x, y)`, exclusive.
    pub br: [i64; 2],
}

impl CropWindow {
    /// Canvas width and height `(br − ul)`.
    pub fn size(&self) -> [i64; 2] {
        [self.br[0] - self.ul[0], self.br[1] - self.ul[1]]
    }
}

/// A normalized crop: `data` is `(3, rows, cols)` CHW, `(v/255 − mean)/std` per RGB channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Crop {
    /// Normalized values, channel-major (`3 · rows · cols`).
    pub data: Vec<f32>,
    /// Output height.
    pub rows: usize,
    /// Output width.
    pub cols: usize,
    /// Crop centre `(cx, cy)` in image pixels.
    pub center: [f64; 2],
    /// Crop scale (box side / 200).
    pub scale: f64,
}

/// The window of a crop built from `bbox`, its errors reported against the box.
fn box_window(bbox: [f64; 4], window: Result<CropWindow, Error>) -> Result<CropWindow, Error> {
    window.map_err(|e| match e {
        Error::DegenerateCrop { reason, .. } => Error::DegenerateBox { bbox, reason },
        e => e,
    })
}

/// Checks a box `[x1, y1, x2, y2]`: finite, positive width and height, bounded coordinates.
fn check_box(bbox: [f64; 4]) -> Result<(), Error> {
    let bad = |reason| Err(Error::DegenerateBox { bbox, reason });
    if bbox.iter().any(|v| !v.is_finite()) {
        return bad("non-finite coordinate");
    }
    if bbox.iter().any(|v| v.abs() > MAX_COORD) {
        return bad("coordinate beyond 1e9 pixels");
    }
    if bbox[2] <= bbox[0] {
        return bad("zero or negative width (x2 <= x1)");
    }
    if bbox[3] <= bbox[1] {
        return bad("zero or negative height (y2 <= y1)");
    }
    Ok(())
}

fn box_center(bbox: [f64; 4]) -> [f64; 2] {
    [(bbox[0] + bbox[2]) / 2.0, (bbox[1] + bbox[3]) / 2.0]
}

/// Checks the centre / scale of a hand-built crop and that its window is not empty.
fn checked_window(center: [f64; 2], scale: f64, window: CropWindow) -> Result<CropWindow, Error> {
    let bad = |reason| Err(Error::DegenerateCrop { center, scale, reason });
    if !(center[0].is_finite() && center[1].is_finite() && scale.is_finite()) {
        return bad("non-finite centre or scale");
    }
    if center[0].abs() > MAX_COORD || center[1].abs() > MAX_COORD || scale * 200.0 > MAX_COORD {
        return bad("crop beyond 1e9 pixels");
    }
    let [w, h] = window.size();
    if w <= 0 || h <= 0 {
        return bad("crop window rounds to zero pixels");
    }
    Ok(window)
}

/// The CLIFF crop geometry of `relation` (`utils/cliff_module.py`): aspect-adjusted box times 1.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CliffCrop {
    /// Box centre `(cx, cy)` in image pixels.
    pub center: [f64; 2],
    /// `1.1 · max(w · 256/192, h) / 200`.
    pub scale: f64,
}

impl CliffCrop {
    /// Output rows.
    pub const ROWS: usize = 256;
    /// Output columns.
    pub const COLS: usize = 192;
    /// Box rescale of the official code.
    pub const RESCALE: f64 = 1.1;

    /// Centre and scale of a box `[x1, y1, x2, y2]`.
    pub fn from_box(bbox: [f64; 4]) -> Result<Self, Error> {
        check_box(bbox)?;
        let (w, h) = (bbox[2] - bbox[0], bbox[3] - bbox[1]);
        let aspect = Self::ROWS as f64 / Self::COLS as f64;
        let scale = Self::RESCALE * (w * aspect).max(h) / 200.0;
        Ok(Self { center: box_center(bbox), scale })
    }

    /// The canvas window: `h = 200·scale`, `w = 0.75·h`, `ul = round(c − size/2)`,
    /// `br = round(c + size/2)` with numpy's round-half-to-even.
    pub fn window(&self) -> Result<CropWindow, Error> {
        let h = 200.0 * self.scale;
        let w = h * Self::COLS as f64 / Self::ROWS as f64;
        let [cx, cy] = self.center;
        let r = |v: f64| v.round_ties_even() as i64;
        let window = CropWindow {
            ul: [r(cx - w / 2.0), r(cy - h / 2.0)],
            br: [r(cx + w / 2.0), r(cy + h / 2.0)],
        };
        checked_window(self.center, self.scale, window)
    }
}

/// The SPIN crop geometry of `relation_joint` (`utils/imutils.crop`): square box, no rescale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinCrop {
    /// Box centre `(cx, cy)` in image pixels.
    pub center: [f64; 2],
    /// `max(w, h) / 200`.
    pub scale: f64,
}

impl SpinCrop {
    /// Output side (rows = columns).
    pub const SIZE: usize = 224;

    /// Output side of [`CropKind::SpinSmall`]: the same window at less than a third of the
    /// official side.
    pub const SMALL_SIZE: usize = 64;

    /// Centre and scale of a box `[x1, y1, x2, y2]`.
    pub fn from_box(bbox: [f64; 4]) -> Result<Self, Error> {
        check_box(bbox)?;
        let (w, h) = (bbox[2] - bbox[0], bbox[3] - bbox[1]);
        Ok(Self { center: box_center(bbox), scale: w.max(h) / 200.0 })
    }

    /// The canvas window: side `h = 200·scale`, `ul = trunc(c − h/2)`, `br = trunc(c + h/2)`
    /// (numpy `astype(int)`, toward zero).
    pub fn window(&self) -> Result<CropWindow, Error> {
        let h = 200.0 * self.scale;
        let [cx, cy] = self.center;
        let t = |v: f64| v.trunc() as i64;
        let window = CropWindow {
            ul: [t(cx - h / 2.0), t(cy - h / 2.0)],
            br: [t(cx + h / 2.0), t(cy + h / 2.0)],
        };
        checked_window(self.center, self.scale, window)
    }
}

/// The `relation` input crop of `bbox`: `(3, 256, 192)` normalized CHW.
pub fn cliff_crop(img: &RgbImage, bbox: [f64; 4]) -> Result<Crop, Error> {
    let geom = CliffCrop::from_box(bbox)?;
    let window = box_window(bbox, geom.window())?;
    let hwc = resize_window(img, window, CliffCrop::ROWS, CliffCrop::COLS, Kernel::Linear);
    Ok(Crop {
        data: normalize_chw(&hwc, CliffCrop::ROWS, CliffCrop::COLS, None),
        rows: CliffCrop::ROWS,
        cols: CliffCrop::COLS,
        center: geom.center,
        scale: geom.scale,
    })
}

/// The `relation_joint` input crop of `bbox` with the demo's pixel noise (all
/// ones): `(3, 224, 224)` normalized CHW.
pub fn spin_crop(img: &RgbImage, bbox: [f64; 4]) -> Result<Crop, Error> {
    spin_crop_with_pixel_noise(img, bbox, [1.0; 3])
}

/// [`spin_crop`] with a per-channel pixel noise `pn` (training draws it from `U(0.6, 1.4)³`):
/// after the bicubic resize each RGB value becomes `clip(v · pn[c], 0, 255)`.
pub fn spin_crop_with_pixel_noise(
    img: &RgbImage,
    bbox: [f64; 4],
    pn: [f64; 3],
) -> Result<Crop, Error> {
    spin_crop_sized(img, bbox, pn, SpinCrop::SIZE)
}

/// [`spin_crop_with_pixel_noise`] resized to `n × n` instead of 224 × 224: the same window,
/// the same bicubic resize, the same normalization.
pub fn spin_crop_sized(
    img: &RgbImage,
    bbox: [f64; 4],
    pn: [f64; 3],
    n: usize,
) -> Result<Crop, Error> {
    let geom = SpinCrop::from_box(bbox)?;
    let window = box_window(bbox, geom.window())?;
    let hwc = resize_window(img, window, n, n, Kernel::Cubic);
    Ok(Crop {
        data: normalize_chw(&hwc, n, n, Some(pn)),
        rows: n,
        cols: n,
        center: geom.center,
        scale: geom.scale,
    })
}

/// Which of the two official crops a backbone reads: checked without pixels first, cut later,
/// so that a crowd's crops need not all be held at once (1,000 CLIFF crops are 590 MB).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CropKind {
    /// [`cliff_crop`] (`relation`, 256×192).
    Cliff,
    /// [`spin_crop`] (`relation_joint`, 224×224).
    Spin,
    /// SPIN's window at 64×64 ([`spin_crop_sized`]): not an official crop — the ResNet-18
    /// departure for training from pixels on a CPU (a twelfth of the 224 crop's convolution
    /// work; the rendered demo's people are 60–250 px tall in the photo).
    SpinSmall,
}

impl CropKind {
    /// Output `(rows, cols)`.
    pub fn size(self) -> (usize, usize) {
        match self {
            Self::Cliff => (CliffCrop::ROWS, CliffCrop::COLS),
            Self::Spin => (SpinCrop::SIZE, SpinCrop::SIZE),
            Self::SpinSmall => (SpinCrop::SMALL_SIZE, SpinCrop::SMALL_SIZE),
        }
    }

    /// The crop's `(center, scale)`, or the error [`Self::cut`] would return for `bbox` (its
    /// checks need no pixels).
    pub fn check(self, bbox: [f64; 4]) -> Result<([f64; 2], f64), Error> {
        match self {
            Self::Cliff => {
                let geom = CliffCrop::from_box(bbox)?;
                box_window(bbox, geom.window())?;
                Ok((geom.center, geom.scale))
            }
            Self::Spin | Self::SpinSmall => {
                let geom = SpinCrop::from_box(bbox)?;
                box_window(bbox, geom.window())?;
                Ok((geom.center, geom.scale))
            }
        }
    }

    /// The crop of `bbox` in `img`.
    pub fn cut(self, img: &RgbImage, bbox: [f64; 4]) -> Result<Crop, Error> {
        match self {
            Self::Cliff => cliff_crop(img, bbox),
            Self::Spin => spin_crop(img, bbox),
            Self::SpinSmall => spin_crop_sized(img, bbox, [1.0; 3], SpinCrop::SMALL_SIZE),
        }
    }
}

/// Stacks crops of one size into a `[N, 3, rows, cols]` tensor on `device`.
pub fn crops_to_tensor(crops: &[Crop], device: &Device) -> Result<Tensor<4>, Error> {
    let first = crops.first().ok_or_else(|| Error::Batch("no crops".into()))?;
    let (rows, cols) = (first.rows, first.cols);
    let mut data = Vec::with_capacity(crops.len() * 3 * rows * cols);
    for (i, c) in crops.iter().enumerate() {
        if (c.rows, c.cols) != (rows, cols) || c.data.len() != 3 * rows * cols {
            return Err(Error::Batch(format!(
                "crop {i} is {}x{} ({} values), crop 0 is {rows}x{cols}",
                c.rows,
                c.cols,
                c.data.len()
            )));
        }
        data.extend_from_slice(&c.data);
    }
    Ok(Tensor::<1>::from_floats(data.as_slice(), device).reshape([crops.len(), 3, rows, cols]))
}

/// OpenCV interpolation of [`resize_window`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kernel {
    /// `INTER_LINEAR`.
    Linear,
    /// `INTER_CUBIC` (`A = −0.75`).
    Cubic,
}

/// Per output index: the source taps (clamped to `[0, src)`) and their weights.
pub(crate) struct Taps {
    pub(crate) len: usize,
    pub(crate) index: Vec<i64>,
    pub(crate) weight: Vec<f32>,
}

/// OpenCV `interpolateCubic` weights for fraction `x`.
fn cubic_weights(x: f32) -> [f32; 4] {
    const A: f32 = -0.75;
    let c0 = ((A * (x + 1.0) - 5.0 * A) * (x + 1.0) + 8.0 * A) * (x + 1.0) - 4.0 * A;
    let c1 = ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
    let c2 = ((A + 2.0) * (1.0 - x) - (A + 3.0)) * (1.0 - x) * (1.0 - x) + 1.0;
    [c0, c1, c2, 1.0 - c0 - c1 - c2]
}

/// The taps of OpenCV's `resize` along one axis, `src` canvas pixels to `dst` output pixels.
pub(crate) fn taps(src: i64, dst: usize, kernel: Kernel) -> Taps {
    // cv::resize: inv_scale = dst/src, scale = 1/inv_scale, f = (float)((d + 0.5)·scale − 0.5).
    let scale = 1.0 / (dst as f64 / src as f64);
    let len = match kernel {
        Kernel::Linear => 2,
        Kernel::Cubic => 4,
    };
    let mut index = Vec::with_capacity(dst * len);
    let mut weight = Vec::with_capacity(dst * len);
    let clamp = |i: i64| i.clamp(0, src - 1);
    for d in 0..dst {
        let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
        let s = f.floor();
        let t = f - s;
        let s = s as i64;
        match kernel {
            Kernel::Linear => {
                // Outside [0, src − 1) OpenCV takes the edge pixel alone.
                let (s, t) = if s < 0 {
                    (0, 0.0)
                } else if s >= src - 1 {
                    (src - 1, 0.0)
                } else {
                    (s, t)
                };
                index.extend([s, clamp(s + 1)]);
                weight.extend([1.0 - t, t]);
            }
            Kernel::Cubic => {
                index.extend((-1..3).map(|k| clamp(s + k)));
                weight.extend(cubic_weights(t));
            }
        }
    }
    Taps { len, index, weight }
}

/// Resizes the (virtual) zero canvas of `window` to `rows × cols` with `kernel`: interleaved RGB
/// values in `0..255` (not clipped), row-major HWC, `f64`.
fn resize_window(
    img: &RgbImage,
    window: CropWindow,
    rows: usize,
    cols: usize,
    kernel: Kernel,
) -> Vec<f64> {
    let [cw, ch] = window.size();
    let xt = taps(cw, cols, kernel);
    let yt = taps(ch, rows, kernel);
    let (iw, ih) = (i64::from(img.width()), i64::from(img.height()));
    let raw = img.as_raw();

    // Horizontal pass, once per canvas row the vertical taps use.
    let mut hrows: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for &r in &yt.index {
        if hrows.contains_key(&r) {
            continue;
        }
        let mut out = vec![0.0f64; cols * 3];
        let y = window.ul[1] + r;
        if (0..ih).contains(&y) {
            let row = &raw[(y * iw * 3) as usize..((y + 1) * iw * 3) as usize];
            for (d, px) in out.chunks_exact_mut(3).enumerate() {
                for k in 0..xt.len {
                    let x = window.ul[0] + xt.index[d * xt.len + k];
                    if (0..iw).contains(&x) {
                        let w = f64::from(xt.weight[d * xt.len + k]);
                        let p = &row[(x * 3) as usize..(x * 3 + 3) as usize];
                        for c in 0..3 {
                            px[c] += w * f64::from(p[c]);
                        }
                    }
                }
            }
        }
        hrows.insert(r, out);
    }

    // Vertical pass.
    let mut out = vec![0.0f64; rows * cols * 3];
    for (d, line) in out.chunks_exact_mut(cols * 3).enumerate() {
        for k in 0..yt.len {
            let w = f64::from(yt.weight[d * yt.len + k]);
            let src = &hrows[&yt.index[d * yt.len + k]];
            for (o, &v) in line.iter_mut().zip(src) {
                *o += w * v;
            }
        }
    }
    out
}

/// HWC `0..255` values to normalized CHW `f32`; with `pn`, `clip(v · pn[c], 0, 255)` first.
fn normalize_chw(hwc: &[f64], rows: usize, cols: usize, pn: Option<[f64; 3]>) -> Vec<f32> {
    let plane = rows * cols;
    let mut out = vec![0.0f32; 3 * plane];
    for (i, px) in hwc.chunks_exact(3).enumerate() {
        for c in 0..3 {
            let v = match pn {
                Some(pn) => (px[c] * pn[c]).clamp(0.0, 255.0),
                None => px[c],
            };
            out[c * plane + i] = ((v / 255.0) as f32 - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_weights_sum_to_one_and_interpolate_at_integers() {
        for t in [0.0f32, 0.25, 0.5, 0.9] {
            let w = cubic_weights(t);
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
        assert_eq!(cubic_weights(0.0), [0.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn linear_taps_follow_the_half_pixel_mapping_with_edge_clamping() {
        // Upscale 2 → 4: f = (d + 0.5)/2 − 0.5 = −0.25, 0.25, 0.75, 1.25.
        let t = taps(2, 4, Kernel::Linear);
        assert_eq!(t.index, [0, 1, 0, 1, 0, 1, 1, 1]);
        assert_eq!(t.weight, [1.0, 0.0, 0.75, 0.25, 0.25, 0.75, 1.0, 0.0]);
    }

    #[test]
    fn cubic_taps_clamp_indices() {
        let t = taps(3, 3, Kernel::Cubic);
        assert_eq!(&t.index[..4], &[0, 0, 1, 2]);
        assert_eq!(&t.index[8..], &[1, 2, 2, 2]);
    }

    #[test]
    fn crop_kind_check_returns_the_cut_crops_geometry_or_its_error() {
        let img = RgbImage::from_fn(40, 30, |x, y| Rgb([x as u8, y as u8, 7]));
        let boxes = [
            [5.0, 4.0, 25.0, 28.0],
            [-30.0, -10.0, 5.0, 12.0],
            [10.0, 10.0, 10.0, 20.0],
            [0.0, 0.0, f64::NAN, 3.0],
            [1.0, 1.0, 1.0 + 1e-9, 1.0 + 1e-9],
        ];
        for kind in [CropKind::Cliff, CropKind::Spin, CropKind::SpinSmall] {
            for b in boxes {
                match (kind.check(b), kind.cut(&img, b)) {
                    (Ok((center, scale)), Ok(crop)) => {
                        assert_eq!((center, scale), (crop.center, crop.scale));
                        assert_eq!(kind.size(), (crop.rows, crop.cols));
                    }
                    (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                    (a, c) => panic!("{kind:?} {b:?}: check {a:?}, cut ok {}", c.is_ok()),
                }
            }
        }
    }

    #[test]
    fn the_small_crop_is_the_224_crops_window_at_a_smaller_side() {
        // On a linear gradient OpenCV's resizes reproduce the gradient, so every output pixel
        // holds the gradient at its source position `ul + (k + ½)·side/n − ½` away from the
        // clamped border, whatever the output side n: both crops read the same window.
        let img = RgbImage::from_fn(240, 220, |x, y| Rgb([x as u8, y as u8, 90]));
        let bbox = [60.0, 40.0, 180.0, 180.0];
        let full = CropKind::Spin.cut(&img, bbox).expect("224 crop");
        let small = CropKind::SpinSmall.cut(&img, bbox).expect("small crop");
        assert_eq!((small.center, small.scale), (full.center, full.scale));
        let window = SpinCrop::from_box(bbox).and_then(|c| c.window()).expect("window");
        let side = (window.br[0] - window.ul[0]) as f64;
        // normalize_chw's red and green channels: (v/255 − mean) / std.
        let norm = |v: f64, c: usize| (v / 255.0 - [0.485, 0.456][c]) / [0.229, 0.224][c];
        for crop in [&full, &small] {
            let n = crop.rows;
            let mut worst = 0.0f64;
            for i in 3..n - 3 {
                for j in 3..n - 3 {
                    let at = |k: usize| (k as f64 + 0.5) * side / n as f64 - 0.5;
                    let x = window.ul[0] as f64 + at(j);
                    let y = window.ul[1] as f64 + at(i);
                    for (c, want) in [(0, x), (1, y)] {
                        let got = f64::from(crop.data[c * n * n + i * n + j]);
                        worst = worst.max((got - norm(want, c)).abs());
                    }
                }
            }
            // One 8-bit level is 1/(255·0.229) ≈ 0.017: the resize rounds to levels.
            assert!(worst < 0.02, "{n}: worst {worst}");
        }
        // A window shifted by two source pixels is off by two levels.
        let shifted =
            CropKind::SpinSmall.cut(&img, [62.0, 40.0, 182.0, 180.0]).expect("shifted crop");
        let n = small.rows;
        let d = (0..n * n).map(|k| (shifted.data[k] - small.data[k]).abs()).fold(0.0, f32::max);
        assert!(d > 0.02, "a shifted window should differ: {d}");
    }
}
