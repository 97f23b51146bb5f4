//! ResNet without fc, torchvision v1.5 layout as in SPIN's `model/backbones/resnet.py`
//! (stride on the 3×3 conv of the Bottleneck).

use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::nn::pool::{AvgPool2d, AvgPool2dConfig, MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::prelude::*;
use grouprec_kernels::{Activation, conv_bn_act};

use crate::blocks::{BOTTLENECK_EXPANSION, BasicBlock, Bottleneck, bn, conv, global_avg_pool};

/// Configuration of [`Resnet`].
#[derive(Config, Debug)]
pub struct ResnetConfig {
    /// Blocks in `layer1..layer4`.
    pub layers: [usize; 4],
    /// Bottleneck blocks (ResNet-50/101/152) or BasicBlocks (ResNet-18/34).
    #[config(default = true)]
    pub bottleneck: bool,
    /// `None`: global average pool (the official `AvgPool2d((8, 6), 1)` on a 256×192 crop is
    /// exactly that). `Some(k)`: `AvgPool2d(k, k)` then flatten, as `relation_joint`'s
    /// `AvgPool2d(7, 7)` for 224×224 crops.
    #[config(default = "None")]
    pub avg_pool: Option<usize>,
}

impl ResnetConfig {
    /// ResNet-18.
    pub fn resnet18() -> Self {
        Self::new([2, 2, 2, 2]).with_bottleneck(false)
    }

    /// ResNet-34.
    pub fn resnet34() -> Self {
        Self::new([3, 4, 6, 3]).with_bottleneck(false)
    }

    /// ResNet-50 with a global average pool.
    pub fn resnet50() -> Self {
        Self::new([3, 4, 6, 3])
    }

    /// ResNet-50 as `relation_joint` uses it: `AvgPool2d(7, 7)` on 224×224 crops.
    pub fn resnet50_relation_joint() -> Self {
        Self::resnet50().with_avg_pool(Some(7))
    }

    /// ResNet-101.
    pub fn resnet101() -> Self {
        Self::new([3, 4, 23, 3])
    }

    /// ResNet-152.
    pub fn resnet152() -> Self {
        Self::new([3, 8, 36, 3])
    }

    /// Channels of the output feature (2048 with bottlenecks, 512 without).
    pub fn out_channels(&self) -> usize {
        512 * if self.bottleneck { BOTTLENECK_EXPANSION } else { 1 }
    }

    /// Builds the network (parameters are placeholders until weights are imported).
    pub fn init(&self, device: &Device) -> Resnet {
        let expansion = if self.bottleneck { BOTTLENECK_EXPANSION } else { 1 };
        let mut inplanes = 64;
        let mut make_layer = |planes: usize, blocks: usize, stride: usize| -> Vec<ResBlock> {
            (0..blocks)
                .map(|i| {
                    let s = if i == 0 { stride } else { 1 };
                    let block = if self.bottleneck {
                        ResBlock::Bottleneck(Bottleneck::new(inplanes, planes, s, device))
                    } else {
                        ResBlock::Basic(BasicBlock::new(inplanes, planes, s, device))
                    };
                    inplanes = planes * expansion;
                    block
                })
                .collect()
        };
        let layer1 = make_layer(64, self.layers[0], 1);
        let layer2 = make_layer(128, self.layers[1], 2);
        let layer3 = make_layer(256, self.layers[2], 2);
        let layer4 = make_layer(512, self.layers[3], 2);
        Resnet {
            conv1: conv([3, 64], 7, 2, 3, false, device),
            bn1: bn(64, device),
            maxpool: MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(),
            layer1,
            layer2,
            layer3,
            layer4,
            avgpool: self
                .avg_pool
                .map(|k| AvgPool2dConfig::new([k, k]).with_strides([k, k]).init()),
        }
    }
}

/// A residual block of either kind (the variant name is not part of the parameter paths).
// Variant sizes differ by a few hundred bytes of module metadata, nothing next to the
// tensors; boxing is not an option (burn's `Module` is not implemented for `Box`).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum ResBlock {
    /// Two 3×3 convs (ResNet-18/34).
    Basic(BasicBlock),
    /// 1×1 → 3×3 → 1×1 (ResNet-50 and deeper).
    Bottleneck(Bottleneck),
}

impl ResBlock {
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Self::Basic(b) => b.forward(x),
            Self::Bottleneck(b) => b.forward(x),
        }
    }
}

/// ResNet feature extractor (no fc).
#[derive(Module, Debug)]
pub struct Resnet {
    /// Stem conv 7×7 s2 p3, 3 → 64.
    pub conv1: Conv2d,
    /// BN of `conv1`.
    pub bn1: BatchNorm,
    /// Max pool 3 s2 p1.
    pub maxpool: MaxPool2d,
    /// 1/4 resolution.
    pub layer1: Vec<ResBlock>,
    /// 1/8.
    pub layer2: Vec<ResBlock>,
    /// 1/16.
    pub layer3: Vec<ResBlock>,
    /// 1/32.
    pub layer4: Vec<ResBlock>,
    /// Fixed-window average pool; `None` = global average.
    pub avgpool: Option<AvgPool2d>,
}

impl Resnet {
    /// Features of normalized RGB crops.
    ///
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]` (224×224 for `relation_joint`, 256×192 with the global pool)
    /// - output: `[batch, 2048]` (ResNet-50; with a fixed window that does not cover the whole
    ///   map, `[batch, 2048·h'·w']` as PyTorch's `view(b, -1)` gives)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = conv_bn_act(&self.conv1, &self.bn1, Activation::Relu, x);
        let x = grouprec_kernels::max_pool2d(&self.maxpool, x);
        let x = [&self.layer1, &self.layer2, &self.layer3, &self.layer4]
            .into_iter()
            .flatten()
            .fold(x, |x, block| block.forward(x));
        match &self.avgpool {
            None => global_avg_pool(x),
            Some(pool) => {
                let y = pool.forward(x);
                let [b, c, h, w] = y.dims();
                y.reshape([b, c * h * w])
            }
        }
    }
}
