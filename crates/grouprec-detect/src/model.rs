//! The network: `CSPDarknet` (`darknet.py`) inside `YOLOPAFPN` (`yolo_pafpn.py`), then
//! `YOLOXHead` (`yolo_head.py`) with `decode_in_inference`.

// The PAFPN's `C3_*` fields are the official attribute names (hence the keys); the Module
// derive repeats them as variables in generated code, so the lint is off module-wide.
#![allow(non_snake_case)]

use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use crate::blocks::{BaseConv, Conv, CspLayer, Focus, SppBottleneck, upsample2};

/// Strides of the three PAFPN outputs (and of the head's anchor grids).
pub const STRIDES: [usize; 3] = [8, 16, 32];

/// `in_channels` of `YOLOPAFPN` / `YOLOXHead` before the width multiplier.
const IN_CHANNELS: [usize; 3] = [256, 512, 1024];

/// Width of the head's towers before the multiplier (`int(256 * width)`).
const HEAD_WIDTH: usize = 256;

/// Model size: the two multipliers of `yolox/exp/default/yolox_*.py`, the class count and
/// the convolution kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YoloxConfig {
    /// `depth` (`dep_mul`).
    pub depth: f64,
    /// `width` (`wid_mul`).
    pub width: f64,
    /// Classes of the head (1 for ByteTrack's person models, 80 for COCO).
    pub num_classes: usize,
    /// `DWConv` instead of `BaseConv` where the official code lets it choose (YOLOX-Nano).
    pub depthwise: bool,
}

impl YoloxConfig {
    /// YOLOX-S (0.33 / 0.50), one class.
    pub fn yolox_s() -> Self {
        Self { depth: 0.33, width: 0.50, num_classes: 1, depthwise: false }
    }

    /// YOLOX-M (0.67 / 0.75), one class.
    pub fn yolox_m() -> Self {
        Self { depth: 0.67, width: 0.75, num_classes: 1, depthwise: false }
    }

    /// YOLOX-L (1.0 / 1.0), one class.
    pub fn yolox_l() -> Self {
        Self { depth: 1.0, width: 1.0, num_classes: 1, depthwise: false }
    }

    /// YOLOX-X (1.33 / 1.25), one class: ByteTrack's `bytetrack_x_mot17`, the official
    /// demo's detector.
    pub fn yolox_x() -> Self {
        Self { depth: 1.33, width: 1.25, num_classes: 1, depthwise: false }
    }

    /// The same size with `n` classes (80 for the Megvii COCO checkpoints).
    pub fn with_num_classes(self, n: usize) -> Self {
        Self { num_classes: n, ..self }
    }

    /// `int(c * width)`, the official channel rounding (toward zero).
    pub fn channels(&self, c: usize) -> usize {
        (c as f64 * self.width) as usize
    }

    /// `CSPDarknet`'s `base_channels = int(wid_mul * 64)`.
    pub fn base_channels(&self) -> usize {
        self.channels(64)
    }

    /// `CSPDarknet`'s `base_depth = max(round(dep_mul * 3), 1)` (Python's round: ties to even).
    pub fn base_depth(&self) -> usize {
        self.pafpn_depth().max(1)
    }

    /// Bottlenecks per `CSPLayer` of the PAFPN: `round(3 * depth)`, no lower bound.
    pub fn pafpn_depth(&self) -> usize {
        (3.0 * self.depth).round_ties_even().max(0.0) as usize
    }

    /// The size's name when the multipliers are one of the official ones (`"S"`, …), else
    /// `None`.
    pub fn size_name(&self) -> Option<&'static str> {
        let named = [
            ("Nano", 0.33, 0.25, true),
            ("Tiny", 0.33, 0.375, false),
            ("S", 0.33, 0.50, false),
            ("M", 0.67, 0.75, false),
            ("L", 1.0, 1.0, false),
            ("X", 1.33, 1.25, false),
        ];
        named.iter().find_map(|&(name, d, w, dw)| {
            (self.depth == d && self.width == w && self.depthwise == dw).then_some(name)
        })
    }

    /// The model with random weights (PyTorch-like init, running statistics 0 / 1).
    pub fn init(&self, device: &Device) -> Yolox {
        Yolox { backbone: YoloPafpn::new(self, device), head: YoloxHead::new(self, device) }
    }
}

/// The four official sizes (`yolox/exp/default/yolox_{s,m,l,x}.py`), by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YoloxSize {
    /// 0.33 / 0.50.
    S,
    /// 0.67 / 0.75.
    M,
    /// 1.0 / 1.0.
    L,
    /// 1.33 / 1.25 (the official demo's ByteTrack weights).
    X,
}

impl YoloxSize {
    /// Every size, smallest first.
    pub const ALL: [Self; 4] = [Self::S, Self::M, Self::L, Self::X];

    /// The size's configuration with `num_classes`.
    pub fn config(self, num_classes: usize) -> YoloxConfig {
        let c = match self {
            Self::S => YoloxConfig::yolox_s(),
            Self::M => YoloxConfig::yolox_m(),
            Self::L => YoloxConfig::yolox_l(),
            Self::X => YoloxConfig::yolox_x(),
        };
        c.with_num_classes(num_classes)
    }

    /// `yolox_s` … `yolox_x`.
    pub fn name(self) -> &'static str {
        match self {
            Self::S => "yolox_s",
            Self::M => "yolox_m",
            Self::L => "yolox_l",
            Self::X => "yolox_x",
        }
    }

    /// The size whose multipliers `config` has (any class count), if it is one of these.
    pub fn of(config: &YoloxConfig) -> Option<Self> {
        Self::ALL.into_iter().find(|s| {
            let c = s.config(config.num_classes);
            (c.depth, c.width, c.depthwise) == (config.depth, config.width, config.depthwise)
        })
    }
}

impl std::fmt::Display for YoloxSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for YoloxSize {
    type Err = String;
    /// `yolox_x` or just `x` (any case).
    fn from_str(s: &str) -> Result<Self, String> {
        let lower = s.to_ascii_lowercase();
        let bare = lower.strip_prefix("yolox_").unwrap_or(&lower);
        Self::ALL
            .into_iter()
            .find(|z| z.name().strip_prefix("yolox_") == Some(bare))
            .ok_or_else(|| format!("unknown YOLOX size {s:?} (yolox_s, yolox_m, yolox_l, yolox_x)"))
    }
}

/// `CSPDarknet` with `out_features = ("dark3", "dark4", "dark5")`.
#[derive(Module, Debug)]
pub struct CspDarknet {
    /// Focus stem, 3 → `base_channels`, stride 2.
    pub stem: Focus,
    /// `Sequential(Conv s2, CSPLayer(n = base_depth))`, stride 4.
    pub dark2: (Conv, CspLayer),
    /// `Sequential(Conv s2, CSPLayer(n = 3·base_depth))`, stride 8.
    pub dark3: (Conv, CspLayer),
    /// `Sequential(Conv s2, CSPLayer(n = 3·base_depth))`, stride 16.
    pub dark4: (Conv, CspLayer),
    /// `Sequential(Conv s2, SPPBottleneck, CSPLayer(n = base_depth, no shortcut))`, stride 32.
    pub dark5: (Conv, SppBottleneck, CspLayer),
}

impl CspDarknet {
    fn new(config: &YoloxConfig, device: &Device) -> Self {
        let (c, n, dw) = (config.base_channels(), config.base_depth(), config.depthwise);
        let stage = |cin: usize, cout: usize, n: usize| {
            (
                Conv::new([cin, cout], 3, 2, dw, device),
                CspLayer::new([cout, cout], n, true, dw, device),
            )
        };
        Self {
            stem: Focus { conv: BaseConv::new([3 * 4, c], 3, 1, 1, device) },
            dark2: stage(c, 2 * c, n),
            dark3: stage(2 * c, 4 * c, 3 * n),
            dark4: stage(4 * c, 8 * c, 3 * n),
            dark5: (
                Conv::new([8 * c, 16 * c], 3, 2, dw, device),
                SppBottleneck::new([16 * c, 16 * c], device),
                CspLayer::new([16 * c, 16 * c], n, false, dw, device),
            ),
        }
    }

    /// `(dark3, dark4, dark5)`.
    ///
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]` → strides 8, 16, 32 with `4c`, `8c`, `16c` channels
    ///   (`c` = [`YoloxConfig::base_channels`])
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 3] {
        let x = self.stem.forward(x);
        let x = self.dark2.1.forward(self.dark2.0.forward(x));
        let d3 = self.dark3.1.forward(self.dark3.0.forward(x));
        let d4 = self.dark4.1.forward(self.dark4.0.forward(d3.clone()));
        let d5 = self.dark5.0.forward(d4.clone());
        let d5 = self.dark5.2.forward(self.dark5.1.forward(d5));
        [d3, d4, d5]
    }
}

/// `YOLOPAFPN`: the backbone (official attribute `backbone`, hence the doubled
/// `backbone.backbone.` keys) and the top-down / bottom-up path aggregation.
#[derive(Module, Debug)]
pub struct YoloPafpn {
    /// `CSPDarknet`.
    pub backbone: CspDarknet,
    /// 1×1, dark5 → `512·w`.
    pub lateral_conv0: BaseConv,
    /// Top-down CSP at stride 16.
    pub C3_p4: CspLayer,
    /// 1×1, `512·w` → `256·w`.
    pub reduce_conv1: BaseConv,
    /// Top-down CSP at stride 8 (first output).
    pub C3_p3: CspLayer,
    /// 3×3 s2, stride 8 → 16.
    pub bu_conv2: Conv,
    /// Bottom-up CSP at stride 16 (second output).
    pub C3_n3: CspLayer,
    /// 3×3 s2, stride 16 → 32.
    pub bu_conv1: Conv,
    /// Bottom-up CSP at stride 32 (third output).
    pub C3_n4: CspLayer,
}

impl YoloPafpn {
    fn new(config: &YoloxConfig, device: &Device) -> Self {
        let [c0, c1, c2] = IN_CHANNELS.map(|c| config.channels(c));
        let (n, dw) = (config.pafpn_depth(), config.depthwise);
        let csp = |cin: usize, cout: usize| CspLayer::new([cin, cout], n, false, dw, device);
        Self {
            backbone: CspDarknet::new(config, device),
            lateral_conv0: BaseConv::new([c2, c1], 1, 1, 1, device),
            // `int(2 * in_channels[i] * width)`, not `2 * int(…)`: the same for every
            // official width, written as upstream does.
            C3_p4: csp(config.channels(2 * IN_CHANNELS[1]), c1),
            reduce_conv1: BaseConv::new([c1, c0], 1, 1, 1, device),
            C3_p3: csp(config.channels(2 * IN_CHANNELS[0]), c0),
            bu_conv2: Conv::new([c0, c0], 3, 2, dw, device),
            C3_n3: csp(config.channels(2 * IN_CHANNELS[0]), c1),
            bu_conv1: Conv::new([c1, c1], 3, 2, dw, device),
            C3_n4: csp(config.channels(2 * IN_CHANNELS[1]), c2),
        }
    }

    /// `(pan_out2, pan_out1, pan_out0)`.
    ///
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]`, `h` and `w` multiples of 32
    /// - output: `[batch, int(256·w), h/8, w/8]`, `[batch, int(512·w), h/16, w/16]`,
    ///   `[batch, int(1024·w), h/32, w/32]`
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 3] {
        let [x2, x1, x0] = self.backbone.forward(x);
        let fpn_out0 = self.lateral_conv0.forward(x0);
        let f_out0 = self.C3_p4.forward(Tensor::cat(vec![upsample2(fpn_out0.clone()), x1], 1));
        let fpn_out1 = self.reduce_conv1.forward(f_out0);
        let pan_out2 = self.C3_p3.forward(Tensor::cat(vec![upsample2(fpn_out1.clone()), x2], 1));
        let p_out1 = self.bu_conv2.forward(pan_out2.clone());
        let pan_out1 = self.C3_n3.forward(Tensor::cat(vec![p_out1, fpn_out1], 1));
        let p_out0 = self.bu_conv1.forward(pan_out1.clone());
        let pan_out0 = self.C3_n4.forward(Tensor::cat(vec![p_out0, fpn_out0], 1));
        [pan_out2, pan_out1, pan_out0]
    }
}

/// `YOLOXHead`: per level a 1×1 stem, two 3×3 convs per branch, and 1×1 predictions (with
/// bias) for classes, box and objectness; one anchor per cell.
#[derive(Module, Debug)]
pub struct YoloxHead {
    /// Two `Conv` 3×3 per level, classification branch.
    pub cls_convs: Vec<(Conv, Conv)>,
    /// Two `Conv` 3×3 per level, regression branch.
    pub reg_convs: Vec<(Conv, Conv)>,
    /// Class logits per level.
    pub cls_preds: Vec<Conv2d>,
    /// Box offsets (`x, y, log w, log h`) per level.
    pub reg_preds: Vec<Conv2d>,
    /// Objectness logit per level.
    pub obj_preds: Vec<Conv2d>,
    /// 1×1 `BaseConv` to `int(256·w)` per level.
    pub stems: Vec<BaseConv>,
}

impl YoloxHead {
    fn new(config: &YoloxConfig, device: &Device) -> Self {
        let hw = config.channels(HEAD_WIDTH);
        let dw = config.depthwise;
        let tower =
            || (Conv::new([hw, hw], 3, 1, dw, device), Conv::new([hw, hw], 3, 1, dw, device));
        let pred = |cout: usize| {
            Conv2dConfig::new([hw, cout], [1, 1])
                .with_padding(PaddingConfig2d::Valid)
                .with_bias(true)
                .init(device)
        };
        let levels = 0..IN_CHANNELS.len();
        Self {
            cls_convs: levels.clone().map(|_| tower()).collect(),
            reg_convs: levels.clone().map(|_| tower()).collect(),
            cls_preds: levels.clone().map(|_| pred(config.num_classes)).collect(),
            reg_preds: levels.clone().map(|_| pred(4)).collect(),
            obj_preds: levels.clone().map(|_| pred(1)).collect(),
            stems: IN_CHANNELS
                .iter()
                .map(|&c| BaseConv::new([config.channels(c), hw], 1, 1, 1, device))
                .collect(),
        }
    }

    /// The official `YOLOXHead.initialize_biases(prior_prob)` (`yolox_base.py::get_model`
    /// calls it with 0.01 on every freshly built model): each class and objectness logit's bias
    /// set to `−ln((1 − p) / p)`, so an untrained detector scores about `p²` everywhere and
    /// finds no one, where burn's default bias init gives scores near 0.25.
    pub fn initialize_biases(&mut self, prior_prob: f64) {
        let bias = -((1.0 - prior_prob) / prior_prob).ln();
        for conv in self.cls_preds.iter_mut().chain(self.obj_preds.iter_mut()) {
            if let Some(b) = conv.bias.take() {
                let (shape, device) = (b.shape(), b.device());
                conv.bias = Some(burn::module::Param::from_tensor(Tensor::full(
                    shape,
                    bias as f32,
                    &device,
                )));
            }
        }
    }

    /// Raw (undecoded) predictions, levels concatenated: rows `reg(4), sigmoid(obj),
    /// sigmoid(cls…)` as the official inference forward builds them before `decode_outputs`.
    ///
    /// # Shapes
    /// - `features`: the three PAFPN outputs
    /// - output: `[batch, anchors, 5 + num_classes]`, anchors ordered level by level, each
    ///   row-major (y outer, x inner)
    pub fn forward_raw(&self, features: [Tensor<4>; 3]) -> Tensor<3> {
        let mut levels = Vec::with_capacity(3);
        for (k, x) in features.into_iter().enumerate() {
            let x = self.stems[k].forward(x);
            let (c0, c1) = &self.cls_convs[k];
            let cls = self.cls_preds[k].forward(c1.forward(c0.forward(x.clone())));
            let (r0, r1) = &self.reg_convs[k];
            let reg_feat = r1.forward(r0.forward(x));
            let reg = self.reg_preds[k].forward(reg_feat.clone());
            let obj = self.obj_preds[k].forward(reg_feat);
            let out = Tensor::cat(vec![reg, sigmoid(obj), sigmoid(cls)], 1);
            let [b, c, h, w] = out.dims();
            levels.push(out.reshape([b, c, h * w]));
        }
        Tensor::cat(levels, 2).swap_dims(1, 2)
    }
}

/// YOLOX (`yolox/models/yolox.py`): PAFPN + head, inference mode.
#[derive(Module, Debug)]
pub struct Yolox {
    /// `YOLOPAFPN` (keys `backbone.*`).
    pub backbone: YoloPafpn,
    /// `YOLOXHead` (keys `head.*`).
    pub head: YoloxHead,
}

impl Yolox {
    /// Classes the head predicts (`cls_preds` output channels).
    pub fn num_classes(&self) -> usize {
        self.head.cls_preds.first().map_or(0, |c| c.weight.dims()[0])
    }

    /// The PAFPN outputs (strides 8, 16, 32).
    ///
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]` preprocessed images, `h` and `w` multiples of 32 (other
    ///   sizes do not fit the top-down concatenations, in PyTorch as here)
    /// - output: see [`YoloPafpn::forward`]
    pub fn forward_fpn(&self, x: Tensor<4>) -> [Tensor<4>; 3] {
        self.backbone.forward(x)
    }

    /// Decoded predictions, as the official inference forward returns them
    /// (`decode_in_inference`): rows `cx, cy, w, h, obj, cls…` in input pixels with
    /// `xy = (raw + grid)·stride`, `wh = exp(raw)·stride`, sigmoids on obj and cls.
    ///
    /// # Shapes
    /// - `x`: `[batch, 3, h, w]`, `h` and `w` multiples of 32
    /// - output: `[batch, A, 5 + num_classes]`, `A = Σ (h/s)·(w/s)` over strides 8, 16, 32,
    ///   anchors level by level, each row-major
    pub fn forward(&self, x: Tensor<4>) -> Tensor<3> {
        let features = self.forward_fpn(x);
        let sizes = features.each_ref().map(|f| {
            let [_, _, h, w] = f.dims();
            [h, w]
        });
        decode(self.head.forward_raw(features), sizes)
    }
}

/// `decode_outputs`: grid offsets and strides applied to the raw head output.
///
/// # Shapes
/// - `raw`: `[batch, A, 5 + C]` from [`YoloxHead::forward_raw`]; `sizes`: `(h, w)` per level
/// - output: same shape
///
/// # Panics
/// When `sizes` do not add up to the `A` anchors of `raw` (they are the PAFPN output sizes
/// `raw` was computed from).
pub fn decode(raw: Tensor<3>, sizes: [[usize; 2]; 3]) -> Tensor<3> {
    let [_, a, d] = raw.dims();
    let device = raw.device();
    let (mut grid, mut stride) = (Vec::with_capacity(2 * a), Vec::with_capacity(a));
    for ([h, w], s) in sizes.into_iter().zip(STRIDES) {
        for y in 0..h {
            for x in 0..w {
                grid.extend([x as f32, y as f32]);
                stride.push(s as f32);
            }
        }
    }
    let grid = Tensor::<1>::from_floats(grid.as_slice(), &device).reshape([1, a, 2]);
    let stride = Tensor::<1>::from_floats(stride.as_slice(), &device).reshape([1, a, 1]);
    let xy = (raw.clone().narrow(2, 0, 2) + grid) * stride.clone();
    let wh = raw.clone().narrow(2, 2, 2).exp() * stride;
    let rest = raw.narrow(2, 4, d - 4);
    Tensor::cat(vec![xy, wh, rest], 2)
}
