//! HRNet, classification variant without its classifier (`model/backbones/hrnet/cls_hrnet.py`).
//!
//! Field names, `Vec` positions and tuple members reproduce the official `ModuleList` /
//! `Sequential` layout, `None` slots included (`Vec<Option<_>>`: burn's `Option` adds no path
//! component and `Vec` numbers by position, so `transition2[2]` stays `transition2.2`). The two
//! places where the official code puts differently shaped `Sequential`s into one `ModuleList`
//! (transitions and fuse layers) are enums whose variant names are skipped on import
//! (`skip_enum_variants`), so the paths are the official keys unchanged.

use burn::module::Module;
use burn::nn::BatchNorm;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn::tensor::activation::relu;
use grouprec_kernels::{Activation, conv_bn_act};

use crate::blocks::{
    BOTTLENECK_EXPANSION, BasicBlock, Bottleneck, ConvBn, bn, conv, conv_bn, conv_bn_relu,
    conv1x1_bn, conv3x3_bn, global_avg_pool,
};

/// Channels of the stem and of `layer1`'s bottleneck planes (fixed in `cls_hrnet.py`).
const STEM_CHANNELS: usize = 64;

/// Configuration of [`Hrnet`] (the `MODEL.EXTRA` block of the official yaml).
#[derive(Config, Debug)]
pub struct HrnetConfig {
    /// Channels of the four branches (`STAGE4.NUM_CHANNELS`; W48: 48, 96, 192, 384).
    pub branch_channels: [usize; 4],
    /// HR-modules in stages 2, 3 and 4.
    #[config(default = "[1, 4, 3]")]
    pub num_modules: [usize; 3],
    /// BasicBlocks per branch in every HR-module.
    #[config(default = 4)]
    pub num_blocks: usize,
    /// Bottlenecks of `layer1`.
    #[config(default = 4)]
    pub layer1_blocks: usize,
    /// Bottleneck planes of the four `incre_modules` (outputs are 4× these).
    #[config(default = "[32, 64, 128, 256]")]
    pub head_channels: [usize; 4],
    /// Channels of `final_layer`, i.e. the feature size.
    #[config(default = 2048)]
    pub out_channels: usize,
}

impl HrnetConfig {
    /// HRNet-W48-C, the backbone of the shipped `relation` model.
    pub fn w48() -> Self {
        Self::new([48, 96, 192, 384])
    }

    /// HRNet-W32-C.
    pub fn w32() -> Self {
        Self::new([32, 64, 128, 256])
    }

    /// HRNet-W18-C.
    pub fn w18() -> Self {
        Self::new([18, 36, 72, 144])
    }

    /// Builds the network (parameters are placeholders until weights are imported).
    pub fn init(&self, device: &Device) -> Hrnet {
        let c = self.branch_channels;
        let layer1_out = STEM_CHANNELS * BOTTLENECK_EXPANSION;
        let layer1 = (0..self.layer1_blocks)
            .map(|i| {
                let inplanes = if i == 0 { STEM_CHANNELS } else { layer1_out };
                Bottleneck::new(inplanes, STEM_CHANNELS, 1, device)
            })
            .collect();
        let stage = |branches: usize, modules: usize| -> Vec<HrModule> {
            (0..modules).map(|_| HrModule::new(&c[..branches], self.num_blocks, device)).collect()
        };
        let incre_modules =
            (0..4).map(|i| vec![Bottleneck::new(c[i], self.head_channels[i], 1, device)]).collect();
        let head_out = self.head_channels.map(|h| h * BOTTLENECK_EXPANSION);
        let downsamp_modules = (0..3)
            .map(|i| {
                let ch = [head_out[i], head_out[i + 1]];
                (conv(ch, 3, 2, 1, true, device), bn(ch[1], device))
            })
            .collect();
        let final_ch = [head_out[3], self.out_channels];
        Hrnet {
            conv1: conv([3, STEM_CHANNELS], 3, 2, 1, false, device),
            bn1: bn(STEM_CHANNELS, device),
            conv2: conv([STEM_CHANNELS, STEM_CHANNELS], 3, 2, 1, false, device),
            bn2: bn(STEM_CHANNELS, device),
            layer1,
            transition1: transition(&[layer1_out], &c[..2], device),
            stage2: stage(2, self.num_modules[0]),
            transition2: transition(&c[..2], &c[..3], device),
            stage3: stage(3, self.num_modules[1]),
            transition3: transition(&c[..3], &c[..4], device),
            stage4: stage(4, self.num_modules[2]),
            incre_modules,
            downsamp_modules,
            final_layer: (conv(final_ch, 1, 1, 0, true, device), bn(final_ch[1], device)),
        }
    }
}

/// One slot of a transition `ModuleList` (`_make_transition_layer`).
// Variant sizes differ by a few hundred bytes of module metadata, nothing next to the
// tensors; boxing is not an option (burn's `Module` is not implemented for `Box`).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Transition {
    /// An existing branch whose width changes: `Sequential(conv3×3, BN, ReLU)`.
    Adapt(ConvBn),
    /// A new, lower-resolution branch: `Sequential(Sequential(conv3×3 s2, BN, ReLU), …)`.
    New(Vec<ConvBn>),
}

impl Transition {
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Self::Adapt(layer) => conv_bn_relu(layer, x),
            Self::New(chain) => chain.iter().fold(x, |x, layer| conv_bn_relu(layer, x)),
        }
    }
}

/// `_make_transition_layer(pre, cur)`; `None` where a branch passes through unchanged.
fn transition(pre: &[usize], cur: &[usize], device: &Device) -> Vec<Option<Transition>> {
    let last = pre[pre.len() - 1];
    (0..cur.len())
        .map(|i| {
            if i < pre.len() {
                (cur[i] != pre[i])
                    .then(|| Transition::Adapt(conv3x3_bn([pre[i], cur[i]], 1, device)))
            } else {
                let steps = i + 1 - pre.len();
                let chain = (0..steps)
                    .map(|j| {
                        let out = if j + 1 == steps { cur[i] } else { last };
                        conv3x3_bn([last, out], 2, device)
                    })
                    .collect();
                Some(Transition::New(chain))
            }
        })
        .collect()
}

/// One entry `fuse_layers[i][j]` (i ≠ j) of an HR-module.
// Variant sizes differ by a few hundred bytes of module metadata, nothing next to the
// tensors; boxing is not an option (burn's `Module` is not implemented for `Box`).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Fuse {
    /// j > i: `Sequential(conv1×1, BN, Upsample(2^(j−i), nearest))`.
    Up(ConvBn),
    /// j < i: `Sequential(Sequential(conv3×3 s2, BN[, ReLU]), …)`, ReLU on all but the last.
    Down(Vec<ConvBn>),
}

impl Fuse {
    /// Maps branch `j`'s map to branch `i`'s resolution and width; `factor` = 2^(j−i) for `Up`.
    fn forward(&self, x: Tensor<4>, factor: usize) -> Tensor<4> {
        match self {
            Self::Up(layer) => upsample_nearest(conv_bn(layer, x), factor),
            Self::Down(chain) => {
                let n = chain.len();
                chain.iter().enumerate().fold(x, |x, (k, layer)| {
                    if k + 1 < n { conv_bn_relu(layer, x) } else { conv_bn(layer, x) }
                })
            }
        }
    }
}

/// `nn.Upsample(scale_factor=s, mode='nearest')` for an integer `s`: every pixel repeated s×s
/// (exact, unlike a resampling kernel, and what PyTorch computes for integer factors).
pub(crate) fn upsample_nearest(x: Tensor<4>, s: usize) -> Tensor<4> {
    grouprec_kernels::upsample_nearest(x, s)
}

/// `HighResolutionModule` with BasicBlock branches, SUM fusion and multi-scale output.
#[derive(Module, Debug)]
pub struct HrModule {
    /// `branches[i]`: the BasicBlocks of branch i.
    pub branches: Vec<Vec<BasicBlock>>,
    /// `fuse_layers[i][j]`, `None` on the diagonal; empty for a single branch.
    pub fuse_layers: Vec<Vec<Option<Fuse>>>,
}

impl HrModule {
    fn new(channels: &[usize], num_blocks: usize, device: &Device) -> Self {
        let nb = channels.len();
        let branches = channels
            .iter()
            .map(|&ch| (0..num_blocks).map(|_| BasicBlock::new(ch, ch, 1, device)).collect())
            .collect();
        let fuse_layers = if nb == 1 {
            Vec::new()
        } else {
            (0..nb)
                .map(|i| {
                    (0..nb)
                        .map(|j| match j.cmp(&i) {
                            std::cmp::Ordering::Equal => None,
                            std::cmp::Ordering::Greater => {
                                Some(Fuse::Up(conv1x1_bn([channels[j], channels[i]], 1, device)))
                            }
                            std::cmp::Ordering::Less => {
                                let chain = (0..i - j)
                                    .map(|k| {
                                        let out =
                                            if k + 1 == i - j { channels[i] } else { channels[j] };
                                        conv3x3_bn([channels[j], out], 2, device)
                                    })
                                    .collect();
                                Some(Fuse::Down(chain))
                            }
                        })
                        .collect()
                })
                .collect()
        };
        Self { branches, fuse_layers }
    }

    /// # Shapes
    /// - `xs[i]`: `[batch, channels[i], h/2^i, w/2^i]`, same shapes out.
    fn forward(&self, xs: Vec<Tensor<4>>) -> Vec<Tensor<4>> {
        let xs: Vec<Tensor<4>> = self
            .branches
            .iter()
            .zip(xs)
            .map(|(blocks, x)| blocks.iter().fold(x, |x, block| block.forward(x)))
            .collect();
        if self.fuse_layers.is_empty() {
            return xs;
        }
        // Same summation order as the official loop: y = f[i][0](x0), then + f[i][j](xj).
        self.fuse_layers
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let term = |j: usize| match &row[j] {
                    Some(fuse) => fuse.forward(xs[j].clone(), 1 << j.saturating_sub(i)),
                    None => xs[j].clone(),
                };
                let y = (1..xs.len()).fold(term(0), |y, j| y + term(j));
                relu(y)
            })
            .collect()
    }
}

/// HRNet-C without classifier: image crops → one feature vector per crop.
#[derive(Module, Debug)]
pub struct Hrnet {
    /// Stem conv 3×3 s2, 3 → 64.
    pub conv1: Conv2d,
    /// BN of `conv1`.
    pub bn1: BatchNorm,
    /// Stem conv 3×3 s2, 64 → 64.
    pub conv2: Conv2d,
    /// BN of `conv2`.
    pub bn2: BatchNorm,
    /// Bottlenecks at 1/4 resolution (64 → 256).
    pub layer1: Vec<Bottleneck>,
    /// 1 → 2 branches.
    pub transition1: Vec<Option<Transition>>,
    /// 2-branch HR-modules.
    pub stage2: Vec<HrModule>,
    /// 2 → 3 branches (`None` for the two kept branches).
    pub transition2: Vec<Option<Transition>>,
    /// 3-branch HR-modules.
    pub stage3: Vec<HrModule>,
    /// 3 → 4 branches (`None` for the three kept branches).
    pub transition3: Vec<Option<Transition>>,
    /// 4-branch HR-modules.
    pub stage4: Vec<HrModule>,
    /// One Bottleneck per branch widening it for the classification head.
    pub incre_modules: Vec<Vec<Bottleneck>>,
    /// conv3×3 s2 (with bias) + BN + ReLU between consecutive head branches.
    pub downsamp_modules: Vec<ConvBn>,
    /// conv1×1 (with bias) + BN + ReLU to `out_channels`.
    pub final_layer: ConvBn,
}

impl Hrnet {
    /// Features of normalized RGB crops.
    ///
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]` (256×192 for `relation`; h, w divisible by 32)
    /// - output: `[batch, out_channels]` (2048)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = conv_bn_act(&self.conv1, &self.bn1, Activation::Relu, x);
        let x = conv_bn_act(&self.conv2, &self.bn2, Activation::Relu, x);
        let x = self.layer1.iter().fold(x, |x, block| block.forward(x));
        let mut ys = vec![x];
        for (transition, stage) in [
            (&self.transition1, &self.stage2),
            (&self.transition2, &self.stage3),
            (&self.transition3, &self.stage4),
        ] {
            // `cls_hrnet.forward` feeds every transition the last (lowest-resolution) map.
            let last = ys[ys.len() - 1].clone();
            let xs = transition
                .iter()
                .enumerate()
                .map(|(i, t)| match t {
                    Some(t) => t.forward(last.clone()),
                    None => ys[i].clone(),
                })
                .collect();
            ys = stage.iter().fold(xs, |xs, module| module.forward(xs));
        }
        // Head: y = incre[0](x0); y = incre[k](x_k) + downsamp[k-1](y) for k = 1..3.
        let x0 = ys.remove(0);
        let mut y = self.incre_modules[0].iter().fold(x0, |x, b| b.forward(x));
        for ((incre, down), x) in self.incre_modules[1..].iter().zip(&self.downsamp_modules).zip(ys)
        {
            let x = incre.iter().fold(x, |x, b| b.forward(x));
            y = x + conv_bn_relu(down, y);
        }
        global_avg_pool(conv_bn_relu(&self.final_layer, y))
    }
}
