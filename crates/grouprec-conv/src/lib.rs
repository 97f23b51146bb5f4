//! Inference convolution kernels: [`conv2d`] computes what burn's `Conv2d::forward` computes
//! — for tensors without gradient on a host CPU device through Winograd F(4×4, 3×3) (3×3,
//! stride 1) or one im2col + GEMM per image (strided kernels), through burn unchanged for
//! everything else (autodiff, wgpu, 1×1, grouped, dilated).
//!
//! Why outside burn: burn-flex lowers every 3×3 convolution to im2col + GEMM, 9 multiplies
//! per weight and output; Winograd F(4×4, 3×3) needs 2.25 (36 per 16 outputs instead of 144)
//! and is where the backbones and the detector spend most of their time (README,
//! Benchmarks). Gradients do not flow through it: a tensor on an autodiff device always
//! takes burn's path, so training is unchanged.
//!
//! `GROUPREC_CONV=burn` (or `=winograd`) in the environment turns the host kernels (or the
//! strided one) off for the whole process: see [`kernels`].
#![warn(missing_docs)]

mod im2col;
mod scratch;
mod sgemm;
mod winograd;

#[cfg(test)]
mod tests;

use std::sync::OnceLock;

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn::tensor::{DType, TensorData};

pub use im2col::{ConvShape, conv_gemm};
pub use winograd::{Conv3x3Shape, conv3x3};

/// Which implementation [`conv2d`] runs for a layer and an input, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// Winograd F(4×4, 3×3) on the host (3×3, stride 1).
    Winograd,
    /// One im2col + GEMM per image on the host (strided kernels).
    StridedGemm,
    /// burn's own `conv2d`, for the reason given.
    Burn(&'static str),
}

/// Which host kernels `GROUPREC_CONV` leaves on (read once per process): unset → both,
/// `winograd` → Winograd only (strided layers on burn), `burn` → none. For A/B timing of
/// each lever and for bisecting a numeric difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernels {
    /// Winograd and the strided GEMM (the default).
    All,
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
        _ => Kernels::All,
    })
}

/// Fewer input channels than this stay on burn: the GEMMs' inner dimension would be too short
/// to pay for the transforms (burn-flex has its own small-channel kernel below 16).
pub const MIN_CHANNELS: usize = 8;

/// Decides the implementation for `conv` applied to `x`.
pub fn route(conv: &Conv2d, x: &Tensor<4>) -> Route {
    let kernels = kernels();
    if kernels == Kernels::BurnOnly {
        return Route::Burn("GROUPREC_CONV=burn");
    }
    if conv.dilation != [1, 1] || conv.groups != 1 {
        return Route::Burn("dilated or grouped convolution");
    }
    let winograd = conv.kernel_size == [3, 3] && conv.stride == [1, 1];
    let strided = conv.stride[0] > 1 || conv.stride[1] > 1;
    if !winograd && !strided {
        // 1×1 and other stride-1 kernels: burn-flex's own GEMM paths are as fast.
        return Route::Burn("stride-1 kernel other than 3×3");
    }
    let PaddingConfig2d::Explicit(top, left, bottom, right) = conv.padding else {
        return Route::Burn("padding not explicit");
    };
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
    if strided {
        return match kernels {
            Kernels::WinogradOnly => Route::Burn("GROUPREC_CONV=winograd"),
            _ => Route::StridedGemm,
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

/// `conv.forward(x)`, through the fastest implementation [`route`] allows.
///
/// # Shapes
/// - `x`: `[batch, channels_in, height, width]`
/// - returns `[batch, channels_out, height_out, width_out]`
pub fn conv2d(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    match route(conv, &x) {
        Route::Burn(_) => conv.forward(x),
        Route::Winograd | Route::StridedGemm => host_forward(conv, x),
    }
}

/// The host kernels: the tensor's data out of burn, through [`conv3x3`] or [`conv_gemm`],
/// and back.
fn host_forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let [batch, channels_in, height, width] = x.dims();
    let [channels_out, weight_in, _, _] = conv.weight.dims();
    let PaddingConfig2d::Explicit(top, left, bottom, right) = conv.padding else {
        return conv.forward(x);
    };
    let shape = ConvShape {
        batch,
        channels_in,
        channels_out,
        size: [height, width],
        kernel: conv.kernel_size,
        stride: conv.stride,
        padding: [top, left, bottom, right],
    };
    let [height_out, width_out] = shape.size_out();
    // Shape errors and empty outputs: burn reports or handles them as for every other layer.
    if weight_in != channels_in || height_out == 0 || width_out == 0 {
        return conv.forward(x);
    }
    let device = x.device();
    let input = x.into_data();
    let weight = conv.weight.val().into_data();
    let bias = match conv.bias.as_ref().map(|b| b.val().into_data().try_into_vec::<f32>()) {
        None => None,
        Some(Ok(values)) => Some(values),
        Some(Err(_)) => return conv.forward(Tensor::from_data(input, &device)),
    };
    let computed = match (input.as_slice::<f32>(), weight.as_slice::<f32>()) {
        (Ok(input), Ok(weight)) if shape.kernel == [3, 3] && shape.stride == [1, 1] => {
            let shape3 = Conv3x3Shape {
                batch,
                channels_in,
                channels_out,
                height,
                width,
                padding: shape.padding,
            };
            Some(conv3x3(input, weight, bias.as_deref(), &shape3))
        }
        (Ok(input), Ok(weight)) => Some(conv_gemm(input, weight, bias.as_deref(), &shape)),
        // Not viewable as f32 (route() admitted f32 only, so never expected): burn's path.
        _ => None,
    };
    match computed {
        Some(out) => {
            let dims = [batch, channels_out, height_out, width_out];
            Tensor::from_data(TensorData::new(out, dims), &device)
        }
        None => conv.forward(Tensor::from_data(input, &device)),
    }
}
