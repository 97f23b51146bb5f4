//! Strided convolutions (any kernel, stride ≥ 2) as one im2col + GEMM per image.
//!
//! burn-flex lowers these through NHWC tiles of a few hundred output positions, one GEMM per
//! tile; here an image's whole column matrix `[C·kh·kw][Ho·Wo]` is built once (from NCHW, so
//! no layout change) and multiplied by the `[K][C·kh·kw]` weights in one GEMM whose output
//! is the image's NCHW planes directly: one large GEMM instead of many small ones, and no
//! layout conversion on either side.

use rayon::prelude::*;

use crate::epilogue::Epilogue;
use crate::scratch::{COLUMNS, with_scratch};
use crate::sgemm::{View, matmul};

/// Shape, stride and padding of one ungrouped, undilated convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Batch size.
    pub batch: usize,
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Input height and width.
    pub size: [usize; 2],
    /// Kernel height and width.
    pub kernel: [usize; 2],
    /// Vertical and horizontal stride (≥ 1).
    pub stride: [usize; 2],
    /// Zero padding `(top, left, bottom, right)`, as burn's `PaddingConfig2d::Explicit`.
    pub padding: [usize; 4],
}

impl ConvShape {
    /// Output height and width (`(in + pads − kernel) / stride + 1`; 0 when the padded input
    /// is smaller than the kernel).
    pub fn size_out(&self) -> [usize; 2] {
        let out = |len: usize, pads: usize, k: usize, s: usize| {
            (len + pads).checked_sub(k).map_or(0, |span| span / s.max(1) + 1)
        };
        [
            out(self.size[0], self.padding[0] + self.padding[2], self.kernel[0], self.stride[0]),
            out(self.size[1], self.padding[1] + self.padding[3], self.kernel[1], self.stride[1]),
        ]
    }
}

/// The column matrix of image `n` for output rows `rows`: row `(c, r, s)`, column `(y, x)`
/// holds the input pixel under kernel tap `(r, s)` of output `(y, x)`, or 0 in the padding.
fn columns(
    input: &[f32],
    shape: &ConvShape,
    n: usize,
    rows: std::ops::Range<usize>,
    cols: &mut [f32],
) {
    let [h, w] = shape.size;
    let [kh, kw] = shape.kernel;
    let [sh, sw] = shape.stride;
    let [_, wo] = shape.size_out();
    let (pt, pl) = (shape.padding[0], shape.padding[1]);
    let image = &input[n * shape.channels_in * h * w..][..shape.channels_in * h * w];
    for (tap, dst) in cols.chunks_mut(rows.len() * wo).enumerate() {
        let (c, r, s) = (tap / (kh * kw), (tap / kw) % kh, tap % kw);
        let plane = &image[c * h * w..][..h * w];
        for (y, dst_row) in rows.clone().zip(dst.chunks_mut(wo)) {
            // Input row under this tap, if inside the image.
            let Some(iy) = (y * sh + r).checked_sub(pt).filter(|&iy| iy < h) else {
                dst_row.fill(0.0);
                continue;
            };
            let src = &plane[iy * w..][..w];
            // Outputs whose tap lands inside the row: pl ≤ x·sw + s < w + pl.
            let x_lo = pl.saturating_sub(s).div_ceil(sw).min(wo);
            let x_hi = (w + pl).saturating_sub(s).div_ceil(sw).clamp(x_lo, wo);
            dst_row[..x_lo].fill(0.0);
            dst_row[x_hi..].fill(0.0);
            for (x, v) in dst_row[x_lo..x_hi].iter_mut().enumerate() {
                *v = src[(x_lo + x) * sw + s - pl];
            }
        }
    }
}

/// One convolution of NCHW f32 data as im2col + GEMM, images split over threads (or, for
/// fewer images than threads, each image's output channels).
///
/// # Shapes
/// - `input`: `[batch, channels_in, height, width]`
/// - `weight`: `[channels_out, channels_in, kh, kw]`
/// - `epilogue`: bias, BatchNorm and activation per output channel (`[channels_out]`)
/// - returns `[batch, channels_out, height_out, width_out]`
///
/// A 1×1, stride-1, unpadded kernel multiplies the input planes in place (its column
/// matrix is the image itself).
///
/// # Panics
/// When a slice's length disagrees with `shape` (a caller bug: [`crate::conv2d`] derives
/// `shape` from the tensors themselves).
pub fn conv_gemm(
    input: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    shape: &ConvShape,
) -> Vec<f32> {
    let ConvShape {
        batch,
        channels_in: c_in,
        channels_out: k_out,
        size: [h, w],
        kernel: [kh, kw],
        ..
    } = *shape;
    assert_eq!(input.len(), batch * c_in * h * w, "conv_gemm: input length");
    assert_eq!(weight.len(), k_out * c_in * kh * kw, "conv_gemm: weight length");
    if let Some(k) = epilogue.channels() {
        assert_eq!(k, k_out, "conv_gemm: epilogue channels");
    }
    let [ho, wo] = shape.size_out();
    let plane = ho * wo;
    let mut out = vec![0.0f32; batch * k_out * plane];
    if out.is_empty() {
        return out;
    }
    let taps = c_in * kh * kw;
    let pointwise = shape.kernel == [1, 1] && shape.stride == [1, 1] && shape.padding == [0; 4];
    // Output rows per GEMM: a column block of about 1 MiB, built and consumed in cache (for
    // a pointwise kernel, the output block the epilogue then passes over).
    let block_rows = ((1 << 18) / (taps * wo).max(1)).clamp(1, ho);
    // Output channels `ks` of image `n` into `out_k` (those channels' planes).
    let channels = |n: usize, ks: std::ops::Range<usize>, out_k: &mut [f32]| {
        let scratch = if pointwise { 0 } else { taps * block_rows * wo };
        with_scratch(&COLUMNS, scratch, |cols| {
            for y0 in (0..ho).step_by(block_rows) {
                let rows = y0..(y0 + block_rows).min(ho);
                let width = rows.len() * wo;
                let (rhs, rhs_view) = if pointwise {
                    let image = &input[n * c_in * plane..][..c_in * plane];
                    (&image[y0 * wo..], View { rows: taps, cols: width, row_stride: plane })
                } else {
                    columns(input, shape, n, rows, &mut cols[..taps * width]);
                    (&cols[..], View { rows: taps, cols: width, row_stride: width })
                };
                matmul(
                    &mut out_k[y0 * wo..],
                    View { rows: ks.len(), cols: width, row_stride: plane },
                    &weight[ks.start * taps..],
                    View { rows: ks.len(), cols: taps, row_stride: taps },
                    rhs,
                    rhs_view,
                );
                for (i, k) in ks.clone().enumerate() {
                    epilogue.apply(k, &mut out_k[i * plane + y0 * wo..][..width]);
                }
            }
        });
    };
    let threads = rayon::current_num_threads();
    if batch >= threads {
        out.par_chunks_mut(k_out * plane).enumerate().for_each(|(n, o)| channels(n, 0..k_out, o));
    } else {
        // Few images: split each image's output channels (contiguous planes) over threads;
        // each thread builds the column blocks it multiplies.
        let kc = k_out.div_ceil(threads.min(k_out.div_ceil(16)).max(1));
        for (n, out_n) in out.chunks_mut(k_out * plane).enumerate() {
            out_n.par_chunks_mut(kc * plane).enumerate().for_each(|(i, o)| {
                let k0 = i * kc;
                channels(n, k0..(k0 + kc).min(k_out), o)
            });
        }
    }
    out
}

/// The same convolution computed directly (f64 accumulation): the tests' reference.
#[cfg(test)]
pub(crate) fn conv_direct(
    input: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    shape: &ConvShape,
) -> Vec<f32> {
    let ConvShape {
        batch,
        channels_in: c_in,
        channels_out: k_out,
        size: [h, w],
        kernel: [kh, kw],
        stride: [sh, sw],
        padding,
    } = *shape;
    let [ho, wo] = shape.size_out();
    let mut out = vec![0.0f32; batch * k_out * ho * wo];
    for n in 0..batch {
        for k in 0..k_out {
            for y in 0..ho {
                for x in 0..wo {
                    let mut acc = bias.map_or(0.0, |b| b[k] as f64);
                    for c in 0..c_in {
                        for r in 0..kh {
                            for s in 0..kw {
                                let iy = (y * sh + r) as isize - padding[0] as isize;
                                let ix = (x * sw + s) as isize - padding[1] as isize;
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                    continue;
                                }
                                let xv =
                                    input[((n * c_in + c) * h + iy as usize) * w + ix as usize];
                                acc +=
                                    xv as f64 * weight[((k * c_in + c) * kh + r) * kw + s] as f64;
                            }
                        }
                    }
                    out[((n * k_out + k) * ho + y) * wo + x] = acc as f32;
                }
            }
        }
    }
    out
}
