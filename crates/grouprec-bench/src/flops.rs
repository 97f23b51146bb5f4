//! Analytic FLOP counts of the convolutional rows of `grouprec-bench all`: every convolution
//! of HRNet-W48-C, ResNet-50 and YOLOX enumerated with its output size, from the same
//! configuration the burn modules are built from.
//!
//! The HRNet walk takes [`HrnetShape`], the fields of the backbone crate's `HrnetConfig`
//! with the W48-C values of `cls_hrnet_w48`.
//!
//! A layer costs `c_out · c_in · k² · h_out · w_out` multiply-accumulates (weights only: bias
//! adds, BatchNorm, activations, pooling, upsampling and residual sums are not counted, as
//! `torch.utils.flop_counter` does not count them either); FLOPs = 2 · MACs. The walk also
//! counts parameters (weights, biases, BatchNorm γ/β), and the tests hold it to the networks'
//! known parameter counts — a missed or doubled layer shows there first.

use grouprec_detect::YoloxConfig;

/// The shape parameters of HRNet-C (the `MODEL.EXTRA` block of the official yaml).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HrnetShape {
    /// Channels of the four branches.
    pub branch_channels: [usize; 4],
    /// HR-modules in stages 2, 3 and 4.
    pub num_modules: [usize; 3],
    /// BasicBlocks per branch in every HR-module.
    pub num_blocks: usize,
    /// Bottlenecks of `layer1`.
    pub layer1_blocks: usize,
    /// Bottleneck planes of the four `incre_modules`.
    pub head_channels: [usize; 4],
    /// Channels of `final_layer` (the feature size).
    pub out_channels: usize,
}

impl HrnetShape {
    /// HRNet-W48-C, the backbone of the shipped `relation` model.
    pub const W48: Self = Self {
        branch_channels: [48, 96, 192, 384],
        num_modules: [1, 4, 3],
        num_blocks: 4,
        layer1_blocks: 4,
        head_channels: [32, 64, 128, 256],
        out_channels: 2048,
    };
}

/// One convolution: its shape and where it runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conv {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Square kernel side.
    pub k: usize,
    /// Output height and width.
    pub out_hw: [usize; 2],
    /// Has a bias.
    pub bias: bool,
    /// Followed by a BatchNorm (its γ, β count as parameters).
    pub bn: bool,
}

impl Conv {
    /// Multiply-accumulates per image.
    pub fn macs(&self) -> u64 {
        (self.cout * self.cin * self.k * self.k * self.out_hw[0] * self.out_hw[1]) as u64
    }

    /// Weights, bias and BatchNorm affine parameters (only the tests need it: they hold the
    /// walk to the networks' known parameter counts).
    #[cfg(test)]
    pub fn params(&self) -> usize {
        self.cout * self.cin * self.k * self.k
            + if self.bias { self.cout } else { 0 }
            + if self.bn { 2 * self.cout } else { 0 }
    }
}

/// A feature map: channels, height, width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Map {
    c: usize,
    h: usize,
    w: usize,
}

/// The layers of one network, collected while walking it.
#[derive(Debug, Default)]
pub struct Layers(pub Vec<Conv>);

impl Layers {
    /// Multiply-accumulates per image.
    pub fn macs(&self) -> u64 {
        self.0.iter().map(Conv::macs).sum()
    }

    /// Parameters (BatchNorm running statistics excluded).
    #[cfg(test)]
    pub fn params(&self) -> usize {
        self.0.iter().map(Conv::params).sum()
    }

    /// `nn.Conv2d(x.c, cout, k, stride, padding = k / 2)`, optionally followed by BN.
    fn conv(&mut self, x: Map, cout: usize, k: usize, stride: usize, bias: bool, bn: bool) -> Map {
        let pad = k / 2;
        let out = |s: usize| (s + 2 * pad - k) / stride + 1;
        let y = Map { c: cout, h: out(x.h), w: out(x.w) };
        self.0.push(Conv { cin: x.c, cout, k, out_hw: [y.h, y.w], bias, bn });
        y
    }

    /// conv (no bias) + BN.
    fn cbn(&mut self, x: Map, cout: usize, k: usize, stride: usize) -> Map {
        self.conv(x, cout, k, stride, false, true)
    }

    /// Bottleneck (expansion 4, stride on the 3×3, 1×1 shortcut when the shape changes).
    fn bottleneck(&mut self, x: Map, planes: usize, stride: usize) -> Map {
        let y = self.cbn(x, planes, 1, 1);
        let y = self.cbn(y, planes, 3, stride);
        let y = self.cbn(y, 4 * planes, 1, 1);
        if stride != 1 || x.c != 4 * planes {
            self.cbn(x, 4 * planes, 1, stride);
        }
        y
    }

    /// BasicBlock (two 3×3, 1×1 shortcut when the shape changes).
    fn basic(&mut self, x: Map, planes: usize, stride: usize) -> Map {
        let y = self.cbn(x, planes, 3, stride);
        let y = self.cbn(y, planes, 3, 1);
        if stride != 1 || x.c != planes {
            self.cbn(x, planes, 1, stride);
        }
        y
    }
}

/// HRNet-C without classifier (`cls_hrnet.py`) on an `h × w` crop.
pub fn hrnet(config: &HrnetShape, [h, w]: [usize; 2]) -> Layers {
    let mut l = Layers::default();
    let c = config.branch_channels;
    let x = l.cbn(Map { c: 3, h, w }, 64, 3, 2);
    let mut x = l.cbn(x, 64, 3, 2);
    for _ in 0..config.layer1_blocks {
        x = l.bottleneck(x, 64, 1);
    }
    let mut ys = vec![x];
    for (stage, &modules) in config.num_modules.iter().enumerate() {
        // transition: existing branches keep their width (W48: no conv), a new branch is a
        // conv3×3 s2 of the last map
        let branches = stage + 2;
        let mut xs = Vec::with_capacity(branches);
        for i in 0..branches {
            if i < ys.len() {
                xs.push(if ys[i].c == c[i] { ys[i] } else { l.cbn(ys[i], c[i], 3, 1) });
            } else {
                let last = ys[ys.len() - 1];
                xs.push(l.cbn(last, c[i], 3, 2));
            }
        }
        for _ in 0..modules {
            for x in &mut xs {
                for _ in 0..config.num_blocks {
                    *x = l.basic(*x, x.c, 1);
                }
            }
            for i in 0..branches {
                for j in 0..branches {
                    if j > i {
                        l.cbn(xs[j], c[i], 1, 1);
                    } else if j < i {
                        let mut y = xs[j];
                        for k in 0..i - j {
                            y = l.cbn(y, if k + 1 == i - j { c[i] } else { c[j] }, 3, 2);
                        }
                    }
                }
            }
        }
        ys = xs;
    }
    let mut y = l.bottleneck(ys[0], config.head_channels[0], 1);
    for (k, &x) in ys.iter().enumerate().skip(1) {
        let down = l.conv(y, config.head_channels[k] * 4, 3, 2, true, true);
        y = l.bottleneck(x, config.head_channels[k], 1);
        debug_assert_eq!(down, y);
    }
    l.conv(y, config.out_channels, 1, 1, true, true);
    l
}

/// ResNet-50 without fc (torchvision v1.5 layout) on an `h × w` crop.
pub fn resnet50([h, w]: [usize; 2]) -> Layers {
    let mut l = Layers::default();
    let x = l.cbn(Map { c: 3, h, w }, 64, 7, 2);
    // maxpool 3×3 s2 p1
    let mut x = Map { c: 64, h: (x.h - 1) / 2 + 1, w: (x.w - 1) / 2 + 1 };
    for (planes, blocks, stride) in [(64, 3, 1), (128, 4, 2), (256, 6, 2), (512, 3, 2)] {
        for i in 0..blocks {
            x = l.bottleneck(x, planes, if i == 0 { stride } else { 1 });
        }
    }
    l
}

/// YOLOX (CSPDarknet + PAFPN + decoupled head, `BaseConv` everywhere) on an `h × w` input.
pub fn yolox(config: &YoloxConfig, [h, w]: [usize; 2]) -> Layers {
    let mut l = Layers::default();
    let (dep, wid) = (config.depth, config.width);
    let scaled = |c: f64| (c * wid) as usize;
    // CSPLayer(cin, cout, n, shortcut; expansion 0.5): the shortcut costs no MACs
    let csp = |l: &mut Layers, x: Map, cout: usize, n: usize| -> Map {
        let hidden = cout / 2;
        let mut y = l.cbn(x, hidden, 1, 1);
        for _ in 0..n {
            let t = l.cbn(y, hidden, 1, 1);
            y = l.cbn(t, hidden, 3, 1);
        }
        let y2 = l.cbn(x, hidden, 1, 1);
        l.cbn(Map { c: y.c + y2.c, ..y }, cout, 1, 1)
    };
    let c = scaled(64.0);
    let d = ((dep * 3.0).round() as usize).max(1);
    // Focus: space-to-depth, then BaseConv 3×3
    let x = l.cbn(Map { c: 12, h: h / 2, w: w / 2 }, c, 3, 1);
    let x = l.cbn(x, 2 * c, 3, 2);
    let x = csp(&mut l, x, 2 * c, d);
    let x = l.cbn(x, 4 * c, 3, 2);
    let d3 = csp(&mut l, x, 4 * c, 3 * d);
    let x = l.cbn(d3, 8 * c, 3, 2);
    let d4 = csp(&mut l, x, 8 * c, 3 * d);
    let x = l.cbn(d4, 16 * c, 3, 2);
    // SPP: conv1×1 to half, max pools (5, 9, 13), conv1×1 of the four maps
    let s = l.cbn(x, 8 * c, 1, 1);
    let x = l.cbn(Map { c: 4 * s.c, ..s }, 16 * c, 1, 1);
    let d5 = csp(&mut l, x, 16 * c, d);
    // PAFPN
    let ch = [scaled(256.0), scaled(512.0), scaled(1024.0)];
    let n = (3.0 * dep).round() as usize;
    let fpn0 = l.cbn(d5, ch[1], 1, 1);
    let f = csp(&mut l, Map { c: 2 * ch[1], ..d4 }, ch[1], n);
    let fpn1 = l.cbn(f, ch[0], 1, 1);
    let p3 = csp(&mut l, Map { c: 2 * ch[0], ..d3 }, ch[0], n);
    let b = l.cbn(p3, ch[0], 3, 2);
    let p4 = csp(&mut l, Map { c: b.c + fpn1.c, ..b }, ch[1], n);
    let b = l.cbn(p4, ch[1], 3, 2);
    let p5 = csp(&mut l, Map { c: b.c + fpn0.c, ..b }, ch[2], n);
    // head: stem, two 3×3 towers, 1×1 predictions with bias
    let hidden = scaled(256.0);
    for x in [p3, p4, p5] {
        let x = l.cbn(x, hidden, 1, 1);
        for preds in [vec![config.num_classes], vec![4, 1]] {
            let t = l.cbn(x, hidden, 3, 1);
            let t = l.cbn(t, hidden, 3, 1);
            for p in preds {
                l.conv(t, p, 1, 1, true, false);
            }
        }
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;
    use grouprec_model::model::{HRNET_W48_PARAMS, RESNET50_PARAMS};

    // Reference MAC counts: torch.utils.flop_counter.FlopCounterMode (conv FLOPs = 2 · MACs,
    // weights only) on the PyTorch networks of `benches/` (hrnet_torch.py, resnet_torch.py,
    // yolox_torch.py), one image, halved.

    #[test]
    fn resnet50_is_4_1_gmac_at_224() {
        let l = resnet50([224, 224]);
        assert_eq!(l.params(), RESNET50_PARAMS);
        assert_eq!(l.macs(), 4_087_136_256);
        assert_eq!(l.0.len(), 53);
    }

    #[test]
    fn hrnet_w48_c_layers_and_macs() {
        let l = hrnet(&HrnetShape::W48, [256, 192]);
        assert_eq!(l.params(), HRNET_W48_PARAMS);
        assert_eq!(l.macs(), 16_923_377_664);
    }

    #[test]
    fn yolox_x_macs_at_both_bench_sizes() {
        let config = YoloxConfig::yolox_x();
        assert_eq!(config.num_classes, 1);
        // 98,995,378: sum of p.numel() over the PyTorch YOLOX-X (1 class)
        assert_eq!(yolox(&config, [800, 1440]).params(), 98_995_378);
        assert_eq!(yolox(&config, [800, 1440]).macs(), 395_135_280_000);
        assert_eq!(yolox(&config, [384, 640]).macs(), 84_295_526_400);
        assert_eq!(yolox(&config, [256, 320]).macs(), 28_098_508_800);
    }
}
