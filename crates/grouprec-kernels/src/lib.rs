//! Inference convolution kernels: [`conv2d`] computes what burn's `Conv2d::forward` computes,
//! and [`conv_bn_act`] what `activation(bn.forward(conv.forward(x)))` computes — for tensors
//! without gradient on a host CPU device through Winograd F(4×4, 3×3) (3×3, stride 1) or
//! im2col + GEMM per image (strided kernels; 1×1 as a plain GEMM), with bias, BatchNorm and
//! activation folded into the output as it is written; through burn unchanged for everything
//! else (autodiff, wgpu, grouped, dilated).
//!
//! [`upsample_nearest`] and [`max_pool2d`] do the same for the nearest upsampling after
//! HRNet's 1×1 fuse convolutions and for the max pooling of ResNet's stem and YOLOX's SPP.
//!
//! Why outside burn: burn-flex lowers every 3×3 convolution to im2col + GEMM, 9 multiplies
//! per weight and output; Winograd F(4×4, 3×3) needs 2.25 (36 per 16 outputs instead of 144)
//! and is where the backbones and the detector spend most of their time (README,
//! Benchmarks). Gradients do not flow through it: a tensor on an autodiff device always
//! takes burn's path, so training is unchanged.
//!
//! `GROUPREC_CONV=burn|winograd|unfused` in the environment turns the levers off one by one
//! for the whole process (see [`kernels`]).
#![warn(missing_docs)]

mod epilogue;
mod im2col;
mod scratch;
mod sgemm;
mod winograd;

#[cfg(test)]
mod tests;

use std::sync::OnceLock;

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::nn::conv::Conv2d;
use burn::nn::pool::MaxPool2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::{DType, TensorData};
use rayon::prelude::*;

pub use epilogue::{Activation, BatchNormParams, Epilogue};
pub use im2col::{ConvShape, conv_gemm};
pub use winograd::{Conv3x3Shape, conv3x3};

/// Which implementation [`conv2d`] / [`conv_bn_act`] runs for a layer and an input, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// Winograd F(4×4, 3×3) on the host (3×3, stride 1).
    Winograd,
    /// im2col + GEMM per image on the host (strided kernels; under [`conv_bn_act`] also
    /// 1×1 stride 1, as a plain GEMM on the input planes).
    Gemm,
    /// burn's own `conv2d`, for the reason given.
    Burn(&'static str),
}

/// Which host kernels `GROUPREC_CONV` leaves on (read once per process), one lever more at
/// each step: `burn` → none; `winograd` → Winograd only; `unfused` → Winograd and the GEMM
/// for strided kernels, BatchNorm and activation as burn's separate passes; unset → all of it,
/// BatchNorm and activation folded into the convolution's output. For A/B timing of each
/// lever and for bisecting a numeric difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernels {
    /// Every kernel, BatchNorm and activation fused (the default).
    All,
    /// Winograd and the strided GEMM; BatchNorm and activation unfused.
    Unfused,
    /// Winograd only.
    WinogradOnly,
    /// burn's `conv2d` for every layer.
    BurnOnly,
}

/// The [`Kernels`] selection of this process.
pub fn kernels() -> Kernels {
    static KERNELS: OnceLock<Kernels> = OnceLock::new();
    *KERNELS.get_or_init(|| match std::env::var("GROUPREC_CONV").as_deref().map(str::trim) {
        Ok("burn") => Kernels::BurnOnly,
        Ok("winograd") => Kernels::WinogradOnly,
        Ok("unfused") => Kernels::Unfused,
        _ => Kernels::All,
    })
}

/// Fewer input channels than this stay on burn: the GEMMs' inner dimension would be too short
/// to pay for the transforms (burn-flex has its own small-channel kernel below 16).
pub const MIN_CHANNELS: usize = 8;

/// Decides the implementation of [`conv2d`] for `conv` applied to `x`.
pub fn route(conv: &Conv2d, x: &Tensor<4>) -> Route {
    route_with(conv, x, false)
}

/// Decides the implementation of [`conv_bn_act`] for `conv` applied to `x`: as [`route`],
/// and 1×1 stride-1 kernels on the host GEMM too, where the epilogue saves burn's passes.
pub fn route_fused(conv: &Conv2d, x: &Tensor<4>) -> Route {
    if kernels() != Kernels::All {
        return match route(conv, x) {
            Route::Burn(reason) => Route::Burn(reason),
            _ => Route::Burn("GROUPREC_CONV: BatchNorm and activation unfused"),
        };
    }
    route_with(conv, x, true)
}

fn route_with(conv: &Conv2d, x: &Tensor<4>, pointwise_on_host: bool) -> Route {
    let kernels = kernels();
    if kernels == Kernels::BurnOnly {
        return Route::Burn("GROUPREC_CONV=burn");
    }
    if conv.dilation != [1, 1] || conv.groups != 1 {
        return Route::Burn("dilated or grouped convolution");
    }
    let winograd = conv.kernel_size == [3, 3] && conv.stride == [1, 1];
    let strided = conv.stride[0] > 1 || conv.stride[1] > 1;
    let pointwise = pointwise_on_host && conv.kernel_size == [1, 1] && conv.stride == [1, 1];
    if !winograd && !strided && !pointwise {
        // 1×1 and other stride-1 kernels: burn-flex's own GEMM paths are as fast.
        return Route::Burn("stride-1 kernel other than 3×3");
    }
    let Some([top, left, bottom, right]) = fixed_padding(&conv.padding) else {
        return Route::Burn("padding not explicit");
    };
    if pointwise && [top, left, bottom, right] != [0; 4] {
        return Route::Burn("padded 1×1 kernel");
    }
    if x.is_autodiff() {
        return Route::Burn("autodiff device (gradients must flow)");
    }
    let device = x.device();
    if device != grouprec_device::flex() && device != grouprec_device::ndarray() {
        return Route::Burn("not a host CPU device");
    }
    if x.dtype() != DType::F32 || conv.weight.val().dtype() != DType::F32 {
        return Route::Burn("not float32");
    }
    if strided || pointwise {
        return match kernels {
            Kernels::WinogradOnly => Route::Burn("GROUPREC_CONV=winograd"),
            _ => Route::Gemm,
        };
    }
    let [_, channels, height, width] = x.dims();
    if channels < MIN_CHANNELS {
        return Route::Burn("fewer than MIN_CHANNELS input channels");
    }
    // Under one full 4×4 output tile, most of the tile's work would be thrown away.
    if height + top + bottom < 6 || width + left + right < 6 {
        return Route::Burn("output smaller than one 4×4 tile");
    }
    Route::Winograd
}

/// `(top, left, bottom, right)` of an explicit or valid (zero) padding; `None` for `Same`,
/// whose amounts burn derives from the input.
fn fixed_padding(padding: &PaddingConfig2d) -> Option<[usize; 4]> {
    match *padding {
        PaddingConfig2d::Explicit(top, left, bottom, right) => Some([top, left, bottom, right]),
        PaddingConfig2d::Valid => Some([0; 4]),
        PaddingConfig2d::Same => None,
    }
}

/// `conv.forward(x)`, through the fastest implementation [`route`] allows.
///
/// # Shapes
/// - `x`: `[batch, channels_in, height, width]`
/// - returns `[batch, channels_out, height_out, width_out]`
pub fn conv2d(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    match route(conv, &x) {
        Route::Burn(_) => conv.forward(x),
        host @ (Route::Winograd | Route::Gemm) => {
            host_forward(conv, x, host, None, |x| conv.forward(x))
        }
    }
}

/// `activation(bn.forward(conv.forward(x)))` — the conv → BN → activation unit of both
/// backbones and of YOLOX — with BatchNorm and activation folded into the convolution's
/// output where [`route_fused`] puts the layer on the host (on an autodiff device, burn's
/// three operations, so BatchNorm trains as before).
///
/// # Shapes
/// - `x`: `[batch, channels_in, height, width]`
/// - returns `[batch, channels_out, height_out, width_out]`
pub fn conv_bn_act(
    conv: &Conv2d,
    bn: &BatchNorm,
    activation: Activation,
    x: Tensor<4>,
) -> Tensor<4> {
    let unfused = |x: Tensor<4>| activate(bn.forward(conv2d(conv, x)), activation);
    let [channels_out, ..] = conv.weight.dims();
    let [bn_channels] = bn.gamma.dims();
    if bn_channels != channels_out {
        // burn's BatchNorm reports the mismatch.
        return unfused(x);
    }
    match route_fused(conv, &x) {
        Route::Burn(_) => unfused(x),
        host @ (Route::Winograd | Route::Gemm) => {
            host_forward(conv, x, host, Some((bn, activation)), unfused)
        }
    }
}

/// burn's activation of the same name.
fn activate(x: Tensor<4>, activation: Activation) -> Tensor<4> {
    match activation {
        Activation::Identity => x,
        Activation::Relu => burn::tensor::activation::relu(x),
        Activation::Silu => burn::tensor::activation::silu(x),
    }
}

/// A parameter vector as f32 values (`None` for another dtype).
fn values(t: Tensor<1>) -> Option<Vec<f32>> {
    t.into_data().try_into_vec::<f32>().ok()
}

/// The host kernels: the tensor's data out of burn, through [`conv3x3`] (`route` is
/// [`Route::Winograd`]) or [`conv_gemm`] with the bias (and BatchNorm + activation) as the
/// epilogue, and back. Where the layer cannot run here after all (shape errors, empty
/// outputs, data not readable as f32) the input goes to `fallback` (burn's operations), which
/// computes or reports it as for every other layer.
fn host_forward(
    conv: &Conv2d,
    x: Tensor<4>,
    route: Route,
    bn: Option<(&BatchNorm, Activation)>,
    fallback: impl FnOnce(Tensor<4>) -> Tensor<4>,
) -> Tensor<4> {
    let [batch, channels_in, height, width] = x.dims();
    let [channels_out, weight_in, _, _] = conv.weight.dims();
    let Some(padding) = fixed_padding(&conv.padding) else {
        return fallback(x);
    };
    let shape = ConvShape {
        batch,
        channels_in,
        channels_out,
        size: [height, width],
        kernel: conv.kernel_size,
        stride: conv.stride,
        padding,
    };
    let [height_out, width_out] = shape.size_out();
    if weight_in != channels_in || height_out == 0 || width_out == 0 {
        return fallback(x);
    }
    let bias = match conv.bias.as_ref().map(|b| values(b.val())) {
        None => None,
        Some(Some(values)) => Some(values),
        Some(None) => return fallback(x),
    };
    let epilogue = match bn {
        None => Epilogue::bias(bias.as_deref()),
        Some((bn, activation)) => {
            let params = (
                values(bn.gamma.val()),
                values(bn.beta.val()),
                values(bn.running_mean.value()),
                values(bn.running_var.value()),
            );
            let (Some(gamma), Some(beta), Some(mean), Some(var)) = params else {
                return fallback(x);
            };
            let params = BatchNormParams {
                gamma: &gamma,
                beta: &beta,
                mean: &mean,
                var: &var,
                epsilon: bn.epsilon,
            };
            Epilogue::batch_norm(bias.as_deref(), &params, activation)
        }
    };
    let device = x.device();
    let input = HostData::of(x);
    let weight = HostData::of(conv.weight.val());
    let computed = match (input.as_f32(), weight.as_f32()) {
        (Some(input), Some(weight)) if route == Route::Winograd => {
            let shape3 = Conv3x3Shape {
                batch,
                channels_in,
                channels_out,
                height,
                width,
                padding: shape.padding,
            };
            Some(conv3x3(input, weight, &epilogue, &shape3))
        }
        (Some(input), Some(weight)) => Some(conv_gemm(input, weight, &epilogue, &shape)),
        // Not viewable as f32 (the routes admit f32 only, so never expected).
        _ => None,
    };
    match computed {
        Some(out) => {
            let dims = [batch, channels_out, height_out, width_out];
            Tensor::from_data(TensorData::new(out, dims), &device)
        }
        None => fallback(input.into_tensor(&device)),
    }
}

/// `nn.Upsample(scale_factor=s, mode='nearest')` for an integer `s` (every pixel repeated
/// `s × s`, exact), as burn's `reshape → expand → reshape` computes it, written on the host
/// for a burn-flex tensor without gradient: the expanded view's reshape had gone through
/// burn-flex's generic strided copy (`into_contiguous` + `StridedIter`, 3.9 % of HRNet's
/// samples, all of it the fuse layers' upsampling).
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
    if !on_flex_host(&x) {
        return burn(x);
    }
    let device = x.device();
    let data = HostData::of(x);
    let Some(input) = data.as_f32() else {
        return burn(data.into_tensor(&device));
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
    Tensor::from_data(TensorData::new(out, [b, c, h * s, w * s]), &device)
}

/// `pool.forward(x)` — burn's `MaxPool2d`, padding never winning and NaN propagating as
/// burn-flex's kernel does — written on the host for a burn-flex tensor without gradient
/// (explicit padding, no dilation, no ceil mode; burn's own pooling otherwise). burn-flex
/// tracks the arg-max of every window for its backward pass even at inference: ResNet-50's
/// stem pooling was 7.5 % of its samples.
///
/// # Shapes
/// - `x`: `[batch, channels, height, width]`
/// - returns `[batch, channels, height_out, width_out]`
pub fn max_pool2d(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    let padding = fixed_padding(&pool.padding);
    let (Some(padding), true, false, true) =
        (padding, on_flex_host(&x), pool.ceil_mode, pool.dilation == [1, 1])
    else {
        return pool.forward(x);
    };
    let [b, c, h, w] = x.dims();
    let ([kh, kw], [sh, sw]) = (pool.kernel_size, pool.stride);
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
    if ho == 0 || wo == 0 || sh == 0 || sw == 0 {
        return pool.forward(x);
    }
    let [top, left, ..] = padding;
    let device = x.device();
    let data = HostData::of(x);
    let Some(input) = data.as_f32() else {
        return pool.forward(data.into_tensor(&device));
    };
    let geometry = PoolGeometry { h, w, wo, kernel: [kh, kw], stride: [sh, sw], pad: [top, left] };
    let mut out = vec![0.0f32; b * c * ho * wo];
    if !out.is_empty() {
        out.par_chunks_mut(ho * wo)
            .zip(input.par_chunks(h * w))
            .for_each(|(dst, src)| geometry.pool_plane(src, dst));
    }
    Tensor::from_data(TensorData::new(out, [b, c, ho, wo]), &device)
}

/// Whether [`upsample_nearest`] and [`max_pool2d`] run on the host: an f32 burn-flex tensor
/// without autodiff, and `GROUPREC_CONV` not `burn`.
fn on_flex_host(x: &Tensor<4>) -> bool {
    !x.is_autodiff()
        && x.dtype() == DType::F32
        && x.device() == grouprec_device::flex()
        && kernels() != Kernels::BurnOnly
}

/// One max pooling's sizes (see [`max_pool2d`]).
#[derive(Debug, Clone, Copy)]
struct PoolGeometry {
    h: usize,
    w: usize,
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

/// A tensor's values on the host: burn-flex's own buffer, borrowed, where the tensor lives
/// there contiguously; else a copy out of burn (ndarray). `into_data` had copied every
/// layer's weights (the module keeps its own handle on them: ≈ 300 MB per HRNet-W48
/// forward) and every input that a residual branch also holds.
#[derive(Debug)]
enum HostData {
    Flex(FlexTensor),
    Copied(TensorData),
}

impl HostData {
    fn of<const D: usize>(tensor: Tensor<D>) -> Self {
        // A tensor clone is a reference-count increment, on both CPU backends.
        match tensor.clone().try_into_primitive::<Flex>() {
            Ok(flex) if flex.as_slice::<f32>().is_some() => HostData::Flex(flex),
            _ => HostData::Copied(tensor.into_data()),
        }
    }

    fn as_f32(&self) -> Option<&[f32]> {
        match self {
            HostData::Flex(flex) => flex.as_slice::<f32>(),
            HostData::Copied(data) => data.as_slice::<f32>().ok(),
        }
    }

    fn into_tensor(self, device: &Device) -> Tensor<4> {
        match self {
            HostData::Flex(flex) => Tensor::from_primitive::<Flex>(flex),
            HostData::Copied(data) => Tensor::from_data(data, device),
        }
    }
}
