//! Building blocks shared by both backbones: conv + BN pairs and the two residual blocks.
//!
//! A PyTorch `nn.Sequential(conv, bn[, relu])` is stored as the tuple `(Conv2d, BatchNorm)`:
//! burn names tuple members `0`, `1`, exactly like the `Sequential` indices of the official
//! state dict (`…downsample.0.weight`, `…downsample.1.running_var`), so no key remapping is
//! needed for them. The ReLU of such a `Sequential` holds no parameters and is applied in
//! `forward`.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use grouprec_kernels::{Activation, conv_bn_act};

/// PyTorch's BatchNorm2d default; the official configs never change it.
pub(crate) const BN_EPS: f64 = 1e-5;

/// `nn.Sequential(conv, bn)`: the tuple indices are the official key components.
pub type ConvBn = (Conv2d, BatchNorm);

/// A square convolution with symmetric padding, as `nn.Conv2d(cin, cout, k, stride, pad)`.
pub(crate) fn conv(
    channels: [usize; 2],
    kernel: usize,
    stride: usize,
    padding: usize,
    bias: bool,
    device: &Device,
) -> Conv2d {
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(padding, padding, padding, padding))
        .with_bias(bias)
        .init(device)
}

/// BatchNorm2d with the PyTorch defaults (eps 1e-5, momentum 0.1).
pub(crate) fn bn(channels: usize, device: &Device) -> BatchNorm {
    BatchNormConfig::new(channels).with_epsilon(BN_EPS).init(device)
}

/// conv3×3 (padding 1, no bias) + BN, the unit of the HRNet transitions and fuse chains.
pub(crate) fn conv3x3_bn(channels: [usize; 2], stride: usize, device: &Device) -> ConvBn {
    (conv(channels, 3, stride, 1, false, device), bn(channels[1], device))
}

/// conv1×1 (no bias) + BN, the residual shortcut when shape changes.
pub(crate) fn conv1x1_bn(channels: [usize; 2], stride: usize, device: &Device) -> ConvBn {
    (conv(channels, 1, stride, 0, false, device), bn(channels[1], device))
}

/// Conv then BN (eval mode on a non-autodiff device: running statistics).
pub(crate) fn conv_bn(layer: &ConvBn, x: Tensor<4>) -> Tensor<4> {
    conv_bn_act(&layer.0, &layer.1, Activation::Identity, x)
}

/// Conv, BN, ReLU: `nn.Sequential(conv, bn, nn.ReLU())`.
pub(crate) fn conv_bn_relu(layer: &ConvBn, x: Tensor<4>) -> Tensor<4> {
    conv_bn_act(&layer.0, &layer.1, Activation::Relu, x)
}

/// Bottleneck residual block (expansion 4) with the stride on the 3×3 conv, as in torchvision
/// v1.5 / SPIN's ResNet and HRNet's `Bottleneck`.
#[derive(Module, Debug)]
pub struct Bottleneck {
    /// 1×1 reduction conv.
    pub conv1: Conv2d,
    /// BN after `conv1`.
    pub bn1: BatchNorm,
    /// 3×3 conv, carries the stride.
    pub conv2: Conv2d,
    /// BN after `conv2`.
    pub bn2: BatchNorm,
    /// 1×1 expansion conv (`planes → 4·planes`).
    pub conv3: Conv2d,
    /// BN after `conv3`.
    pub bn3: BatchNorm,
    /// Shortcut projection, present when stride or channels change.
    pub downsample: Option<ConvBn>,
}

/// Channel expansion of [`Bottleneck`].
pub(crate) const BOTTLENECK_EXPANSION: usize = 4;

impl Bottleneck {
    /// `Bottleneck(inplanes, planes, stride)`; the shortcut is built when needed, as
    /// `_make_layer` does.
    pub(crate) fn new(inplanes: usize, planes: usize, stride: usize, device: &Device) -> Self {
        let out = planes * BOTTLENECK_EXPANSION;
        let downsample =
            (stride != 1 || inplanes != out).then(|| conv1x1_bn([inplanes, out], stride, device));
        Self {
            conv1: conv([inplanes, planes], 1, 1, 0, false, device),
            bn1: bn(planes, device),
            conv2: conv([planes, planes], 3, stride, 1, false, device),
            bn2: bn(planes, device),
            conv3: conv([planes, out], 1, 1, 0, false, device),
            bn3: bn(out, device),
            downsample,
        }
    }

    /// # Shapes
    /// - `x`: `[batch, inplanes, h, w]` → `[batch, 4·planes, h/stride, w/stride]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let residual = shortcut(self.downsample.as_ref(), x.clone());
        let y = conv_bn_act(&self.conv1, &self.bn1, Activation::Relu, x);
        let y = conv_bn_act(&self.conv2, &self.bn2, Activation::Relu, y);
        let y = conv_bn_act(&self.conv3, &self.bn3, Activation::Identity, y);
        relu(y + residual)
    }
}

/// The residual branch of both block types: the input itself, or its 1×1 conv + BN
/// projection when the block changes stride or channels.
fn shortcut(downsample: Option<&ConvBn>, x: Tensor<4>) -> Tensor<4> {
    match downsample {
        Some(d) => conv_bn(d, x),
        None => x,
    }
}

/// Basic residual block (two 3×3 convs, expansion 1): HRNet branches and ResNet-18/34.
#[derive(Module, Debug)]
pub struct BasicBlock {
    /// First 3×3 conv, carries the stride.
    pub conv1: Conv2d,
    /// BN after `conv1`.
    pub bn1: BatchNorm,
    /// Second 3×3 conv.
    pub conv2: Conv2d,
    /// BN after `conv2`.
    pub bn2: BatchNorm,
    /// Shortcut projection, present when stride or channels change.
    pub downsample: Option<ConvBn>,
}

impl BasicBlock {
    /// `BasicBlock(inplanes, planes, stride)` with the shortcut built when needed.
    pub(crate) fn new(inplanes: usize, planes: usize, stride: usize, device: &Device) -> Self {
        let downsample = (stride != 1 || inplanes != planes)
            .then(|| conv1x1_bn([inplanes, planes], stride, device));
        Self {
            conv1: conv([inplanes, planes], 3, stride, 1, false, device),
            bn1: bn(planes, device),
            conv2: conv([planes, planes], 3, 1, 1, false, device),
            bn2: bn(planes, device),
            downsample,
        }
    }

    /// # Shapes
    /// - `x`: `[batch, inplanes, h, w]` → `[batch, planes, h/stride, w/stride]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let residual = shortcut(self.downsample.as_ref(), x.clone());
        let y = conv_bn_act(&self.conv1, &self.bn1, Activation::Relu, x);
        let y = conv_bn_act(&self.conv2, &self.bn2, Activation::Identity, y);
        relu(y + residual)
    }
}

/// Global average pool `[b, c, h, w] → [b, c]` (`F.avg_pool2d(y, y.size()[2:])`).
pub(crate) fn global_avg_pool(x: Tensor<4>) -> Tensor<2> {
    let [b, c, h, w] = x.dims();
    x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c])
}
