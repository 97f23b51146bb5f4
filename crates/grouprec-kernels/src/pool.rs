//! [`upsample_nearest`] and [`max_pool2d`] on the host.

use burn::nn::pool::MaxPool2d;
use burn::prelude::*;
use rayon::prelude::*;

use crate::conv::fixed_padding;
use crate::host::{HostData, output};
use crate::im2col::ConvShape;
use crate::select::{Fallback, Kernels, Operand, host_eligible, kernels};

/// Whether [`upsample_nearest`] runs on the host for `x` and `s`, under the calling thread's
/// [`kernels`] selection.
pub fn upsample_route(x: &Tensor<4>, s: usize) -> Result<(), Fallback> {
    upsample_decide(x, s, kernels())
}

fn upsample_decide(x: &Tensor<4>, s: usize, kernels: Kernels) -> Result<(), Fallback> {
    if kernels == Kernels::BurnOnly {
        return Err(Fallback::Disabled(kernels));
    }
    if s == 0 || x.dims().contains(&0) {
        return Err(Fallback::Shape);
    }
    host_eligible(kernels, &[Operand::of(x)])
}

/// `nn.Upsample(scale_factor=s, mode='nearest')` for an integer `s` (every pixel repeated
/// `s × s`, exact), as burn's `reshape → expand → reshape` computes it, written on the host
/// where [`upsample_route`] allows: burn-flex materialises the expanded view through its
/// generic strided copy.
///
/// # Shapes
/// - `x`: `[batch, channels, height, width]`
/// - returns `[batch, channels, height · s, width · s]`
pub fn upsample_nearest(x: Tensor<4>, s: usize) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let burn = |x: Tensor<4>| {
        x.reshape([b, c, h, 1, w, 1]).expand([b, c, h, s, w, s]).reshape([b, c, h * s, w * s])
    };
    if s == 1 {
        return x;
    }
    if upsample_route(&x, s).is_err() {
        return burn(x);
    }
    let data = HostData::of(&x);
    let Some(input) = data.as_f32() else {
        return burn(x);
    };
    let (ws, plane_in) = (w * s, h * w);
    let mut out = vec![0.0f32; b * c * plane_in * s * s];
    for (src, dst) in input.chunks_exact(w).zip(out.chunks_exact_mut(ws * s)) {
        let (first, rest) = dst.split_at_mut(ws);
        for (px, run) in src.iter().zip(first.chunks_exact_mut(s)) {
            run.fill(*px);
        }
        for copy in rest.chunks_exact_mut(ws) {
            copy.copy_from_slice(first);
        }
    }
    output(out, [b, c, h * s, w * s], &x.device())
}

/// Whether [`max_pool2d`] runs on the host for `pool` applied to `x`, under the calling
/// thread's [`kernels`] selection.
pub fn pool_route(pool: &MaxPool2d, x: &Tensor<4>) -> Result<(), Fallback> {
    pool_geometry(pool, x, kernels()).map(|_| ())
}

/// The host pooling's geometry of `pool` on `x`, or why burn's pooling runs.
fn pool_geometry(
    pool: &MaxPool2d,
    x: &Tensor<4>,
    kernels: Kernels,
) -> Result<PoolGeometry, Fallback> {
    if kernels == Kernels::BurnOnly {
        return Err(Fallback::Disabled(kernels));
    }
    if pool.dilation != [1, 1] {
        return Err(Fallback::Dilated);
    }
    if pool.ceil_mode {
        return Err(Fallback::CeilMode);
    }
    let padding = fixed_padding(&pool.padding).ok_or(Fallback::SamePadding)?;
    let [b, c, h, w] = x.dims();
    // A pooling window slides as a convolution kernel does.
    let window = ConvShape {
        batch: b,
        channels_in: c,
        channels_out: c,
        size: [h, w],
        kernel: pool.kernel_size,
        stride: pool.stride,
        padding,
    };
    let [ho, wo] = window.size_out();
    let [sh, sw] = pool.stride;
    if [b, c, h, w, ho, wo, sh, sw].contains(&0) {
        return Err(Fallback::Shape);
    }
    host_eligible(kernels, &[Operand::of(x)])?;
    let [top, left, ..] = padding;
    Ok(PoolGeometry {
        h,
        w,
        ho,
        wo,
        kernel: pool.kernel_size,
        stride: pool.stride,
        pad: [top, left],
    })
}

/// `pool.forward(x)` — burn's `MaxPool2d`, padding never winning and NaN propagating as
/// burn-flex's kernel does — written on the host where [`pool_route`] allows (explicit
/// padding, no dilation, no ceil mode): burn-flex records the arg-max of every window for a
/// backward pass even at inference.
///
/// # Shapes
/// - `x`: `[batch, channels, height, width]`
/// - returns `[batch, channels, height_out, width_out]`
pub fn max_pool2d(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    let Ok(geometry) = pool_geometry(pool, &x, kernels()) else {
        return pool.forward(x);
    };
    let data = HostData::of(&x);
    let Some(input) = data.as_f32() else {
        return pool.forward(x);
    };
    let [b, c, h, w] = x.dims();
    let (ho, wo) = (geometry.ho, geometry.wo);
    let mut out = vec![0.0f32; b * c * ho * wo];
    out.par_chunks_mut(ho * wo)
        .zip(input.par_chunks(h * w))
        .for_each(|(dst, src)| geometry.pool_plane(src, dst));
    output(out, [b, c, ho, wo], &x.device())
}

/// One max pooling's sizes (see [`max_pool2d`]), all non-zero.
#[derive(Debug, Clone, Copy)]
struct PoolGeometry {
    h: usize,
    w: usize,
    ho: usize,
    wo: usize,
    kernel: [usize; 2],
    stride: [usize; 2],
    pad: [usize; 2],
}

impl PoolGeometry {
    /// Separable: each input row's horizontal window maxima, then each output row's maximum
    /// over its window of those rows (a vertical pass over contiguous rows).
    fn pool_plane(&self, src: &[f32], dst: &mut [f32]) {
        let ([kh, kw], [sh, sw], [top, left]) = (self.kernel, self.stride, self.pad);
        let mut rows = vec![f32::NEG_INFINITY; self.h * self.wo];
        for (row, maxima) in src.chunks_exact(self.w).zip(rows.chunks_exact_mut(self.wo)) {
            for (x, m) in maxima.iter_mut().enumerate() {
                for kx in 0..kw {
                    if let Some(ix) = (x * sw + kx).checked_sub(left).filter(|&ix| ix < self.w) {
                        *m = max_nan(*m, row[ix]);
                    }
                }
            }
        }
        for (y, out_row) in dst.chunks_exact_mut(self.wo).enumerate() {
            out_row.fill(f32::NEG_INFINITY);
            for ky in 0..kh {
                if let Some(iy) = (y * sh + ky).checked_sub(top).filter(|&iy| iy < self.h) {
                    let maxima = &rows[iy * self.wo..][..self.wo];
                    for (o, m) in out_row.iter_mut().zip(maxima) {
                        *o = max_nan(*o, *m);
                    }
                }
            }
        }
    }
}

/// `max(a, b)` with NaN winning, as burn-flex's pooling (`val > max || val.is_nan()`).
#[inline(always)]
fn max_nan(a: f32, b: f32) -> f32 {
    if b > a || b.is_nan() { b } else { a }
}
