//! [`conv2d`] and [`conv_bn_act`]: which layers and inputs take the host convolutions, and
//! the tensors' values through them.

use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::prelude::*;

use crate::epilogue::{Activation, BatchNormParams, Epilogue};
use crate::host::{HostData, output, values};
use crate::im2col::{ConvShape, conv_gemm};
use crate::select::{Fallback, Kernels, Operand, host_eligible, kernels};
use crate::winograd::{Conv3x3Shape, conv3x3};

/// Which implementation [`conv2d`] / [`conv_bn_act`] runs for a layer and an input, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// Winograd F(4×4, 3×3) on the host (3×3, stride 1).
    Winograd,
    /// im2col + GEMM per image on the host (strided kernels; under [`conv_bn_act`] also
    /// 1×1 stride 1, as a plain GEMM on the input planes).
    Gemm,
    /// burn's own operations, for the reason given.
    Burn(Fallback),
}

/// Fewer input channels than this stay on burn: the GEMMs' inner dimension would be too short
/// to pay for the transforms (burn-flex has its own small-channel kernel below 16).
pub const MIN_CHANNELS: usize = 8;

/// Decides the implementation of [`conv2d`] for `conv` applied to `x`, under the calling
/// thread's [`kernels`] selection.
pub fn route(conv: &Conv2d, x: &Tensor<4>) -> Route {
    decide(conv, None, x, kernels())
}

/// Decides the implementation of [`conv_bn_act`] for `conv` then `bn` applied to `x`: as
/// [`route`], and 1×1 stride-1 kernels on the host GEMM too, where the epilogue saves burn's
/// passes; only under [`Kernels::All`], and only where BatchNorm does not train.
pub fn route_fused(conv: &Conv2d, bn: &BatchNorm, x: &Tensor<4>) -> Route {
    decide(conv, Some(bn), x, kernels())
}

fn decide(conv: &Conv2d, bn: Option<&BatchNorm>, x: &Tensor<4>, kernels: Kernels) -> Route {
    if kernels == Kernels::BurnOnly {
        return Route::Burn(Fallback::Disabled(kernels));
    }
    if bn.is_some() && kernels != Kernels::All {
        return match decide(conv, None, x, kernels) {
            Route::Burn(reason) => Route::Burn(reason),
            Route::Winograd | Route::Gemm => Route::Burn(Fallback::Disabled(kernels)),
        };
    }
    if conv.groups != 1 {
        return Route::Burn(Fallback::Grouped);
    }
    if conv.dilation != [1, 1] {
        return Route::Burn(Fallback::Dilated);
    }
    let winograd = conv.kernel_size == [3, 3] && conv.stride == [1, 1];
    let strided = conv.stride[0] > 1 || conv.stride[1] > 1;
    let pointwise = bn.is_some() && conv.kernel_size == [1, 1] && conv.stride == [1, 1];
    if !winograd && !strided && !pointwise {
        return Route::Burn(Fallback::Stride1Kernel);
    }
    let Some(padding) = fixed_padding(&conv.padding) else {
        return Route::Burn(Fallback::SamePadding);
    };
    if pointwise && padding != [0; 4] {
        return Route::Burn(Fallback::PaddedPointwise);
    }
    let Some(shape) = conv_shape(conv, x, padding) else {
        return Route::Burn(Fallback::Shape);
    };
    let weight = conv.weight.val();
    let bias = conv.bias.as_ref().map(|b| b.val());
    let mut operands = vec![Operand::of(x), Operand::of(&weight)];
    operands.extend(bias.as_ref().map(Operand::of));
    if let Some(bn) = bn {
        let [bn_channels] = bn.gamma.dims();
        if bn_channels != shape.channels_out {
            return Route::Burn(Fallback::Shape);
        }
        let params =
            [bn.gamma.val(), bn.beta.val(), bn.running_mean.value(), bn.running_var.value()];
        operands.extend(params.iter().map(Operand::of));
    }
    if let Err(reason) = host_eligible(kernels, &operands) {
        return Route::Burn(reason);
    }
    // burn's BatchNorm takes batch statistics and updates its running ones there.
    if bn.is_some_and(|bn| x.is_autodiff() && bn.training.is_enabled()) {
        return Route::Burn(Fallback::BatchNormTraining);
    }
    if strided || pointwise {
        return match kernels {
            Kernels::WinogradOnly => Route::Burn(Fallback::Disabled(kernels)),
            _ => Route::Gemm,
        };
    }
    if shape.channels_in < MIN_CHANNELS {
        return Route::Burn(Fallback::FewChannels);
    }
    // Under one full 4×4 output tile, most of the tile's work would be thrown away.
    let [top, left, bottom, right] = padding;
    let [height, width] = shape.size;
    if height + top + bottom < 6 || width + left + right < 6 {
        return Route::Burn(Fallback::BelowOneTile);
    }
    Route::Winograd
}

/// `(top, left, bottom, right)` of an explicit or valid (zero) padding; `None` for `Same`,
/// whose amounts burn derives from the input.
pub(crate) fn fixed_padding(padding: &PaddingConfig2d) -> Option<[usize; 4]> {
    match *padding {
        PaddingConfig2d::Explicit(top, left, bottom, right) => Some([top, left, bottom, right]),
        PaddingConfig2d::Valid => Some([0; 4]),
        PaddingConfig2d::Same => None,
    }
}

/// The host kernels' shape of `conv` on `x`; `None` where the weight's input channels differ
/// from the input's or the output is empty (burn computes or reports those).
fn conv_shape(conv: &Conv2d, x: &Tensor<4>, padding: [usize; 4]) -> Option<ConvShape> {
    let [batch, channels_in, height, width] = x.dims();
    let [channels_out, weight_in, _, _] = conv.weight.dims();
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
    let empty = height_out == 0 || width_out == 0 || batch == 0 || channels_out == 0;
    (weight_in == channels_in && channels_in > 0 && !empty).then_some(shape)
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
/// output where [`route_fused`] puts the layer on the host; else [`conv2d`] and burn's
/// BatchNorm and activation, so a training BatchNorm trains as burn's does.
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
    match route_fused(conv, bn, &x) {
        Route::Burn(_) => unfused(x),
        host @ (Route::Winograd | Route::Gemm) => {
            host_forward(conv, x, host, Some((bn, activation)), unfused)
        }
    }
}

/// burn's activation of the same name.
pub(crate) fn activate(x: Tensor<4>, activation: Activation) -> Tensor<4> {
    match activation {
        Activation::Identity => x,
        Activation::Relu => burn::tensor::activation::relu(x),
        Activation::Silu => burn::tensor::activation::silu(x),
    }
}

/// The host kernels: the tensor's data out of burn, through [`conv3x3`] (`route` is
/// [`Route::Winograd`]) or [`conv_gemm`] with the bias (and BatchNorm + activation) as the
/// epilogue, and back. [`decide`] has checked shapes, dtypes and devices, so `fallback`
/// (burn's operations) is only the answer to values that cannot be read as f32 after all.
fn host_forward(
    conv: &Conv2d,
    x: Tensor<4>,
    route: Route,
    bn: Option<(&BatchNorm, Activation)>,
    fallback: impl FnOnce(Tensor<4>) -> Tensor<4>,
) -> Tensor<4> {
    let Some(shape) = fixed_padding(&conv.padding).and_then(|p| conv_shape(conv, &x, p)) else {
        return fallback(x);
    };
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
    let input = HostData::of(&x);
    let weight = HostData::of(&conv.weight.val());
    let ConvShape { batch, channels_in, channels_out, size: [height, width], .. } = shape;
    let out = match (input.as_f32(), weight.as_f32()) {
        (Some(input), Some(weight)) if route == Route::Winograd => {
            let shape3 = Conv3x3Shape {
                batch,
                channels_in,
                channels_out,
                height,
                width,
                padding: shape.padding,
            };
            conv3x3(input, weight, &epilogue, &shape3)
        }
        (Some(input), Some(weight)) => conv_gemm(input, weight, &epilogue, &shape),
        _ => return fallback(x),
    };
    let [height_out, width_out] = shape.size_out();
    output(out, [batch, channels_out, height_out, width_out], &x.device())
}
