//! `grouprec-bench kernels [LABEL…]`: the 3×3 stride-1 and the strided layers of HRNet-W48,
//! ResNet-50 and YOLOX-X, timed through burn's `Conv2d::forward` (burn-flex) and through
//! `grouprec_kernels::conv2d` (Winograd F(4×4, 3×3) / im2col + GEMM), on the flex device, with
//! the direct convolution's GFLOP/s (2·K·C·kh·kw·outputs, whatever the algorithm) for both;
//! then the whole conv → BatchNorm → activation unit (ReLU, SiLU for YOLOX) as burn's three
//! operations and as `grouprec_kernels::conv_bn_act`. Its sides are burn and the project's
//! kernels, not PyTorch, so it is a table of its own rather than rows of `all`.

use burn::nn::conv::Conv2dConfig;
use burn::nn::{BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use clap::Args;
use grouprec_kernels::Activation;

/// Arguments of `kernels`.
#[derive(Debug, Args)]
pub struct KernelsArgs {
    /// Only the layers whose label contains one of these (e.g. `HRNet`, `YOLOX stem`).
    pub labels: Vec<String>,
    /// Time the project's kernels alone, not burn's side (for profiling a kernel).
    #[arg(long)]
    pub kernels_only: bool,
}

/// Mean milliseconds of `f` over `iters` calls after one warm-up call (page faults, thread
/// pool, allocator).
fn time_ms(iters: usize, f: impl FnMut()) -> f64 {
    crate::common::time_it(iters, f) * 1e3
}

/// `grouprec-bench kernels`.
pub fn run(args: &KernelsArgs) -> anyhow::Result<()> {
    let device = grouprec_device::flex();
    // (label, batch, channels in, channels out, height, width, kernel, stride)
    let layers = [
        ("YOLOX stem 800×1440", 1, 12, 80, 400, 720, 3, 1),
        ("HRNet branch 1", 8, 48, 48, 64, 48, 3, 1),
        ("HRNet branch 2", 8, 96, 96, 32, 24, 3, 1),
        ("HRNet branch 3", 8, 192, 192, 16, 12, 3, 1),
        ("HRNet branch 4", 8, 384, 384, 8, 6, 3, 1),
        ("ResNet layer1", 8, 64, 64, 56, 56, 3, 1),
        ("ResNet layer2", 8, 128, 128, 28, 28, 3, 1),
        ("ResNet layer3", 8, 256, 256, 14, 14, 3, 1),
        ("ResNet layer4", 8, 512, 512, 7, 7, 3, 1),
        ("YOLOX dark2 800×1440", 1, 80, 80, 200, 360, 3, 1),
        ("YOLOX head 800×1440", 1, 320, 320, 100, 180, 3, 1),
        ("YOLOX dark5 800×1440", 1, 640, 640, 25, 45, 3, 1),
        ("HRNet stem conv2 s2", 8, 64, 64, 128, 96, 3, 2),
        ("HRNet fuse down s2", 8, 48, 96, 64, 48, 3, 2),
        ("ResNet stem 7×7 s2", 8, 3, 64, 224, 224, 7, 2),
        ("ResNet layer2.0 3×3 s2", 8, 128, 128, 56, 56, 3, 2),
        ("ResNet downsample 1×1 s2", 8, 256, 512, 56, 56, 1, 2),
        ("YOLOX dark3 s2 800×1440", 1, 160, 320, 200, 360, 3, 2),
        // 1×1 stride 1: burn's conv on both sides of conv2d; the host GEMM under conv_bn_act.
        ("ResNet layer1 1×1", 8, 64, 256, 56, 56, 1, 1),
        ("YOLOX CSP 1×1 800×1440", 1, 320, 160, 100, 180, 1, 1),
    ];
    println!(
        "| layer | N×C×H×W → K | burn ms | grouprec-kernels ms | speed-up | GFLOP/s burn · grouprec-kernels | + BN + act: burn ms | conv_bn_act ms | speed-up |"
    );
    println!("|---|---|---:|---:|---:|---|---:|---:|---:|");
    let filter = &args.labels;
    for (label, n, c, k, h, w, kernel, stride) in layers {
        if !filter.is_empty() && !filter.iter().any(|f| label.contains(f.as_str())) {
            continue;
        }
        let pad = kernel / 2;
        let conv = Conv2dConfig::new([c, k], [kernel, kernel])
            .with_stride([stride, stride])
            .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
            .with_bias(false)
            .init(&device);
        let x = Tensor::<4>::random([n, c, h, w], burn::tensor::Distribution::Default, &device);
        let (ho, wo) = ((h + 2 * pad - kernel) / stride + 1, (w + 2 * pad - kernel) / stride + 1);
        let flops = 2.0 * (k * c * kernel * kernel * n * ho * wo) as f64;
        let iters = ((2e10 / flops) as usize).clamp(3, 50);
        let burn_ms = if args.kernels_only {
            f64::NAN
        } else {
            time_ms(iters, || {
                let _ = conv.forward(x.clone()).into_data();
            })
        };
        let wino_ms = time_ms(iters, || {
            let _ = grouprec_kernels::conv2d(&conv, x.clone()).into_data();
        });
        let bn = BatchNormConfig::new(k).init(&device);
        let activation =
            if label.starts_with("YOLOX") { Activation::Silu } else { Activation::Relu };
        let burn_unit_ms = time_ms(iters, || {
            let y = bn.forward(conv.forward(x.clone()));
            let y = match activation {
                Activation::Silu => burn::tensor::activation::silu(y),
                _ => burn::tensor::activation::relu(y),
            };
            let _ = y.into_data();
        });
        let fused_ms = time_ms(iters, || {
            let _ = grouprec_kernels::conv_bn_act(&conv, &bn, activation, x.clone()).into_data();
        });
        println!(
            "| {label} | {n}×{c}×{h}×{w} → {k} | {burn_ms:.2} | {wino_ms:.2} | {:.2}× | {:.1} · {:.1} | {burn_unit_ms:.2} | {fused_ms:.2} | {:.2}× |",
            burn_ms / wino_ms,
            flops / burn_ms / 1e6,
            flops / wino_ms / 1e6,
            burn_unit_ms / fused_ms,
        );
    }
    if filter.is_empty() || filter.iter().any(|f| "AdamW".contains(f.as_str())) {
        adamw_table(args, &device);
    }
    Ok(())
}

/// The parameter shapes of ResNet-18 without fc (its convolutions; BatchNorm's are small)
/// and of the rendered demo's relation head as one matrix of its size: 12.8 M values, the
/// optimizer step of `configs/rendered_demo.toml`.
const ADAMW_SHAPES: [([usize; 2], usize); 9] = [
    ([64, 3 * 49], 1),
    ([64, 64 * 9], 4),
    ([128, 64 * 9], 1),
    ([128, 128 * 9], 3),
    ([256, 128 * 9], 1),
    ([256, 256 * 9], 3),
    ([512, 256 * 9], 1),
    ([512, 512 * 9], 3),
    ([1024, 1616], 1),
];

/// One AdamW step over [`ADAMW_SHAPES`] (moments carried from step to step, as in training)
/// through burn's operations and through `grouprec_kernels::adamw`.
fn adamw_table(args: &KernelsArgs, device: &Device) {
    let params: Vec<Tensor<2>> = ADAMW_SHAPES
        .iter()
        .flat_map(|&(dims, count)| std::iter::repeat_n(dims, count))
        .map(|dims| Tensor::random(dims, burn::tensor::Distribution::Default, device))
        .collect();
    let grads: Vec<Tensor<2>> = params
        .iter()
        .map(|p| Tensor::random(p.dims(), burn::tensor::Distribution::Default, device))
        .collect();
    let numel: usize = params.iter().map(|p| p.shape().num_elements()).sum();
    let update = grouprec_kernels::AdamWUpdate::torch_defaults(1e-3, 0.01, 10);
    type Step = fn(
        &grouprec_kernels::AdamWUpdate,
        Tensor<2>,
        Tensor<2>,
        Option<grouprec_kernels::AdamWMoments>,
    ) -> grouprec_kernels::AdamWStep<2>;
    let time = |step: Step| {
        // Each parameter owned by its slot alone, as a module owns its weights: the host
        // update then writes in place.
        let mut state: Vec<(Option<Tensor<2>>, Option<grouprec_kernels::AdamWMoments>)> =
            params.iter().map(|p| (Some(p.clone() + 0.0), None)).collect();
        time_ms(10, || {
            for ((p, mo), g) in state.iter_mut().zip(&grads) {
                let Some(value) = p.take() else { continue };
                let done = step(&update, value, g.clone(), mo.take());
                *p = Some(done.param);
                *mo = Some(done.moments);
            }
        })
    };
    let burn_ms = if args.kernels_only { f64::NAN } else { time(grouprec_kernels::adamw_burn) };
    let ours_ms = time(grouprec_kernels::adamw);
    println!();
    println!(
        "| optimizer step | parameters | burn ms | grouprec-kernels ms | speed-up | GB/s burn · grouprec-kernels |"
    );
    println!("|---|---:|---:|---:|---:|---|");
    // The fused pass reads the parameter, its gradient and both moments and writes three
    // (and takes the gradient's norm on the way; burn's side reads the gradient again).
    let bytes = 7.0 * 4.0 * numel as f64;
    println!(
        "| AdamW (ResNet-18 + head) | {:.1} M | {burn_ms:.1} | {ours_ms:.1} | {:.1}× | {:.1} · {:.1} |",
        numel as f64 / 1e6,
        burn_ms / ours_ms,
        bytes / burn_ms / 1e6,
        bytes / ours_ms / 1e6,
    );
}
