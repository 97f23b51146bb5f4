//! `cargo bench -p grouprec-conv`: the 3×3 stride-1 layers of HRNet-W48, ResNet-50 and
//! YOLOX-X, timed through burn's `Conv2d::forward` (im2col + GEMM in burn-flex) and through
//! `grouprec_conv::conv2d` (Winograd F(4×4, 3×3)), on the flex device, with the direct
//! convolution's GFLOP/s (2·K·C·9·outputs per layer, whatever the algorithm) for both.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2dConfig;
use burn::prelude::*;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn time_ms(iters: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up: page faults, thread pool, allocator
    let start = Instant::now();
    for _ in 0..iters {
        f();
    }
    start.elapsed().as_secs_f64() * 1e3 / iters as f64
}

fn main() {
    let device = grouprec_device::flex();
    // (label, batch, channels in, channels out, height, width)
    let layers = [
        ("YOLOX stem 800×1440", 1, 12, 80, 400, 720),
        ("HRNet branch 1", 8, 48, 48, 64, 48),
        ("HRNet branch 2", 8, 96, 96, 32, 24),
        ("HRNet branch 3", 8, 192, 192, 16, 12),
        ("HRNet branch 4", 8, 384, 384, 8, 6),
        ("ResNet layer1", 8, 64, 64, 56, 56),
        ("ResNet layer2", 8, 128, 128, 28, 28),
        ("ResNet layer3", 8, 256, 256, 14, 14),
        ("ResNet layer4", 8, 512, 512, 7, 7),
        ("YOLOX dark2 800×1440", 1, 80, 80, 200, 360),
        ("YOLOX head 800×1440", 1, 320, 320, 100, 180),
        ("YOLOX dark5 800×1440", 1, 640, 640, 25, 45),
    ];
    println!(
        "| layer | N×C×H×W → K | burn ms | winograd ms | speed-up | GFLOP/s burn · winograd |"
    );
    println!("|---|---|---:|---:|---:|---|");
    // `cargo bench -p grouprec-conv -- HRNet`: only the layers whose label contains it.
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    for (label, n, c, k, h, w) in layers {
        if !filter.is_empty() && !filter.iter().any(|f| label.contains(f.as_str())) {
            continue;
        }
        let conv = Conv2dConfig::new([c, k], [3, 3])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .with_bias(false)
            .init(&device);
        let x = Tensor::<4>::random([n, c, h, w], burn::tensor::Distribution::Default, &device);
        let flops = 2.0 * (k * c * 9 * n * h * w) as f64;
        let iters = ((2e10 / flops) as usize).clamp(3, 50);
        // CONV_BENCH_ONLY=winograd: skip burn's side (for profiling the kernel alone).
        let burn_ms = if std::env::var("CONV_BENCH_ONLY").is_ok_and(|v| v == "winograd") {
            f64::NAN
        } else {
            time_ms(iters, || {
                let _ = conv.forward(x.clone()).into_data();
            })
        };
        let wino_ms = time_ms(iters, || {
            let _ = grouprec_conv::conv2d(&conv, x.clone()).into_data();
        });
        println!(
            "| {label} | {n}×{c}×{h}×{w} → {k} | {burn_ms:.2} | {wino_ms:.2} | {:.2}× | {:.1} · {:.1} |",
            burn_ms / wino_ms,
            flops / burn_ms / 1e6,
            flops / wino_ms / 1e6
        );
    }
}
