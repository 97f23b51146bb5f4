//! YOLOX's building blocks (`yolox/models/network_blocks.py`): `BaseConv`, `DWConv`,
//! `Bottleneck`, `CSPLayer`, `Focus`, `SPPBottleneck`.
//!
//! Field names are the official attribute names, so module paths are the state-dict keys. A
//! PyTorch `nn.Sequential` of blocks is a `Vec` (indices `0, 1, …`) or a tuple (members `0`,
//! `1`, …); the choice between `BaseConv` and `DWConv` is the [`Conv`] enum, whose variant
//! names are skipped on import and export.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use grouprec_kernels::{Activation, conv_bn_act};

/// BatchNorm epsilon of every YOLOX model: `init_yolo` sets `eps = 1e-3` on each
/// `BatchNorm2d` (PyTorch's default, 1e-5, would shift every activation).
pub const BN_EPS: f64 = 1e-3;

/// `BaseConv`: conv (no bias, padding `(k − 1) / 2`) → BatchNorm (eps 1e-3) → SiLU.
#[derive(Module, Debug)]
pub struct BaseConv {
    /// The convolution.
    pub conv: Conv2d,
    /// Its BatchNorm.
    pub bn: BatchNorm,
}

impl BaseConv {
    /// `BaseConv(cin, cout, ksize, stride, groups)`.
    pub(crate) fn new(
        channels: [usize; 2],
        kernel: usize,
        stride: usize,
        groups: usize,
        device: &Device,
    ) -> Self {
        let pad = (kernel - 1) / 2;
        let conv = Conv2dConfig::new(channels, [kernel, kernel])
            .with_stride([stride, stride])
            .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
            .with_groups(groups)
            .with_bias(false)
            .init(device);
        let bn = BatchNormConfig::new(channels[1]).with_epsilon(BN_EPS).init(device);
        Self { conv, bn }
    }

    /// # Shapes
    /// - `x`: `[batch, cin, h, w]` → `[batch, cout, ⌈h / stride⌉, ⌈w / stride⌉]` (odd kernels)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        conv_bn_act(&self.conv, &self.bn, Activation::Silu, x)
    }
}

/// `DWConv`: a depthwise `BaseConv` (groups = channels) then a pointwise 1×1 `BaseConv`
/// (YOLOX-Nano's convolutions).
#[derive(Module, Debug)]
pub struct DwConv {
    /// Depthwise `k×k` conv.
    pub dconv: BaseConv,
    /// Pointwise 1×1 conv.
    pub pconv: BaseConv,
}

impl DwConv {
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.pconv.forward(self.dconv.forward(x))
    }
}

/// The official `Conv = DWConv if depthwise else BaseConv`.
// A model holds a few hundred of these; boxing the larger variant would save nothing worth
// an indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Conv {
    /// `BaseConv`.
    Base(BaseConv),
    /// `DWConv`.
    Depthwise(DwConv),
}

impl Conv {
    /// `Conv(cin, cout, ksize, stride)` of the configured kind.
    pub(crate) fn new(
        channels: [usize; 2],
        kernel: usize,
        stride: usize,
        depthwise: bool,
        device: &Device,
    ) -> Self {
        if depthwise {
            let cin = channels[0];
            Self::Depthwise(DwConv {
                dconv: BaseConv::new([cin, cin], kernel, stride, cin, device),
                pconv: BaseConv::new(channels, 1, 1, 1, device),
            })
        } else {
            Self::Base(BaseConv::new(channels, kernel, stride, 1, device))
        }
    }

    /// # Shapes
    /// - `x`: `[batch, cin, h, w]` → `[batch, cout, ⌈h / stride⌉, ⌈w / stride⌉]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Self::Base(c) => c.forward(x),
            Self::Depthwise(c) => c.forward(x),
        }
    }
}

/// `Bottleneck` with expansion 1.0 (the only one `CSPLayer` builds): 1×1 `BaseConv` →
/// 3×3 `Conv`, plus the input when `shortcut` (channels are equal by construction).
#[derive(Module, Debug)]
pub struct Bottleneck {
    /// 1×1 `BaseConv`.
    pub conv1: BaseConv,
    /// 3×3 `Conv`.
    pub conv2: Conv,
    /// `use_add`: residual connection.
    #[module(skip)]
    pub shortcut: bool,
}

impl Bottleneck {
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = self.conv2.forward(self.conv1.forward(x.clone()));
        if self.shortcut { y + x } else { y }
    }
}

/// `CSPLayer(cin, cout, n, shortcut, expansion = 0.5)`: two 1×1 branches of `int(cout / 2)`
/// channels, `n` bottlenecks on the first, concatenated (first branch first) → 1×1 to `cout`.
#[derive(Module, Debug)]
pub struct CspLayer {
    /// Branch through the bottlenecks.
    pub conv1: BaseConv,
    /// Bypass branch.
    pub conv2: BaseConv,
    /// Fusion of both branches.
    pub conv3: BaseConv,
    /// The bottlenecks (`nn.Sequential`).
    pub m: Vec<Bottleneck>,
}

impl CspLayer {
    pub(crate) fn new(
        channels: [usize; 2],
        n: usize,
        shortcut: bool,
        depthwise: bool,
        device: &Device,
    ) -> Self {
        let [cin, cout] = channels;
        let hidden = cout / 2;
        let m = (0..n)
            .map(|_| Bottleneck {
                conv1: BaseConv::new([hidden, hidden], 1, 1, 1, device),
                conv2: Conv::new([hidden, hidden], 3, 1, depthwise, device),
                shortcut,
            })
            .collect();
        Self {
            conv1: BaseConv::new([cin, hidden], 1, 1, 1, device),
            conv2: BaseConv::new([cin, hidden], 1, 1, 1, device),
            conv3: BaseConv::new([2 * hidden, cout], 1, 1, 1, device),
            m,
        }
    }

    /// # Shapes
    /// - `x`: `[batch, cin, h, w]` → `[batch, cout, h, w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x1 = self.m.iter().fold(self.conv1.forward(x.clone()), |y, b| b.forward(y));
        let x2 = self.conv2.forward(x);
        self.conv3.forward(Tensor::cat(vec![x1, x2], 1))
    }
}

/// `Focus`: space-to-depth (the four pixel phases stacked on channels) → `BaseConv`.
#[derive(Module, Debug)]
pub struct Focus {
    /// `BaseConv(4·cin, cout, ksize)`.
    pub conv: BaseConv,
}

impl Focus {
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]` (even `h`, `w`) → `[batch, cout, h/2, w/2]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.conv.forward(space_to_depth(x))
    }
}

/// The official Focus order: `cat(x[::2, ::2], x[1::2, ::2], x[::2, 1::2], x[1::2, 1::2])`
/// along channels (rows, then columns, as the second phase index).
///
/// A reshape instead of strided slicing: `[b, c, h/2, 2 (row phase), w/2, 2 (col phase)]` →
/// `[b, col phase, row phase, c, h/2, w/2]` puts the phases in exactly that order.
pub(crate) fn space_to_depth(x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let (h2, w2) = (h / 2, w / 2);
    x.reshape([b, c, h2, 2, w2, 2]).permute([0, 5, 3, 1, 2, 4]).reshape([b, 4 * c, h2, w2])
}

/// `SPPBottleneck`: 1×1 to `cin / 2`, max pools 5, 9, 13 (stride 1, same size), concatenated
/// with their input (input first), 1×1 to `cout`.
#[derive(Module, Debug)]
pub struct SppBottleneck {
    /// 1×1 reduction.
    pub conv1: BaseConv,
    /// The pools (no parameters; the official `m` `ModuleList`).
    pub m: Vec<MaxPool2d>,
    /// 1×1 fusion.
    pub conv2: BaseConv,
}

/// Kernel sizes of the SPP pools.
pub(crate) const SPP_KERNELS: [usize; 3] = [5, 9, 13];

impl SppBottleneck {
    pub(crate) fn new(channels: [usize; 2], device: &Device) -> Self {
        let hidden = channels[0] / 2;
        // PyTorch pads max pools with −inf (padding never wins), as burn does.
        let m = SPP_KERNELS
            .iter()
            .map(|&k| {
                let p = k / 2;
                MaxPool2dConfig::new([k, k])
                    .with_strides([1, 1])
                    .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                    .init()
            })
            .collect();
        Self {
            conv1: BaseConv::new([channels[0], hidden], 1, 1, 1, device),
            m,
            conv2: BaseConv::new([hidden * (SPP_KERNELS.len() + 1), channels[1]], 1, 1, 1, device),
        }
    }

    /// # Shapes
    /// - `x`: `[batch, cin, h, w]` → `[batch, cout, h, w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = self.conv1.forward(x);
        let mut parts = vec![x.clone()];
        parts.extend(self.m.iter().map(|pool| grouprec_kernels::max_pool2d(pool, x.clone())));
        self.conv2.forward(Tensor::cat(parts, 1))
    }
}

/// `nn.Upsample(scale_factor=2, mode="nearest")`: every pixel repeated 2×2 (exact).
pub(crate) fn upsample2(x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    x.reshape([b, c, h, 1, w, 1]).expand([b, c, h, 2, w, 2]).reshape([b, c, h * 2, w * 2])
}
