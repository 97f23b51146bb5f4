use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use burn::tensor::TensorData;

use super::im2col::conv_direct;
use super::winograd::conv3x3_direct;
use super::*;

/// Deterministic values in [−1, 1) (a 64-bit LCG; the tests need spread, not quality).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn rel_l2(ours: &[f32], reference: &[f32]) -> f64 {
    assert_eq!(ours.len(), reference.len());
    let num: f64 = ours.iter().zip(reference).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum();
    let den: f64 = reference.iter().map(|b| (*b as f64).powi(2)).sum();
    (num / den).sqrt()
}

fn shape(n: usize, c: usize, k: usize, h: usize, w: usize, padding: [usize; 4]) -> Conv3x3Shape {
    Conv3x3Shape { batch: n, channels_in: c, channels_out: k, height: h, width: w, padding }
}

#[test]
fn winograd_matches_a_direct_convolution() {
    // Edge tiles in both directions (sizes not multiples of 4), a 1×1 input, asymmetric and
    // zero padding, one output channel, more output than input channels and the reverse,
    // and a batch whose tile blocks straddle images.
    let cases = [
        shape(2, 5, 7, 9, 11, [1; 4]),
        shape(1, 16, 24, 4, 3, [1; 4]),
        shape(3, 8, 1, 1, 1, [1; 4]),
        shape(1, 9, 6, 7, 10, [0; 4]),
        shape(2, 12, 20, 6, 5, [2, 0, 1, 2]),
        shape(8, 32, 48, 16, 12, [1; 4]),
        shape(1, 24, 16, 37, 61, [1; 4]),
    ];
    for (i, s) in cases.iter().enumerate() {
        let input = values(s.batch * s.channels_in * s.height * s.width, 3 * i as u64);
        let weight = values(s.channels_out * s.channels_in * 9, 3 * i as u64 + 1);
        let bias = values(s.channels_out, 3 * i as u64 + 2);
        for b in [None, Some(bias.as_slice())] {
            let ours = conv3x3(&input, &weight, b, s);
            let reference = conv3x3_direct(&input, &weight, b, s);
            let err = rel_l2(&ours, &reference);
            assert!(err < 2e-6, "case {i} {s:?} bias {}: relative L2 {err:e}", b.is_some());
        }
    }
}

#[test]
fn an_input_smaller_than_the_kernel_gives_an_empty_output() {
    let s = shape(1, 8, 4, 1, 1, [0; 4]);
    assert_eq!((s.height_out(), s.width_out()), (0, 0));
    assert!(conv3x3(&[0.0; 8], &[0.0; 4 * 8 * 9], None, &s).is_empty());
}

#[test]
#[should_panic(expected = "conv3x3: input length")]
fn a_shape_that_disagrees_with_the_data_is_refused() {
    conv3x3(&[0.0; 10], &[0.0; 9], None, &shape(1, 1, 1, 3, 3, [0; 4]));
}

#[test]
fn strided_gemm_matches_a_direct_convolution() {
    // HRNet/ResNet/YOLOX's strided layers (3×3 s2 p1, 1×1 s2 p0, 7×7 s2 p3) plus odd sizes,
    // asymmetric padding and stride, and a padded input smaller than the kernel's reach.
    let conv = |n, c, k, size, kernel, stride, padding| ConvShape {
        batch: n,
        channels_in: c,
        channels_out: k,
        size,
        kernel,
        stride,
        padding,
    };
    let cases = [
        conv(2, 5, 7, [9, 11], [3, 3], [2, 2], [1; 4]),
        conv(3, 8, 4, [8, 6], [1, 1], [2, 2], [0; 4]),
        conv(1, 3, 6, [15, 12], [7, 7], [2, 2], [3; 4]),
        conv(2, 4, 5, [10, 7], [3, 3], [3, 2], [0, 2, 1, 0]),
        conv(1, 6, 3, [2, 2], [3, 3], [2, 2], [1; 4]),
    ];
    for (i, s) in cases.iter().enumerate() {
        let [kh, kw] = s.kernel;
        let input = values(s.batch * s.channels_in * s.size[0] * s.size[1], 40 + i as u64);
        let weight = values(s.channels_out * s.channels_in * kh * kw, 50 + i as u64);
        let bias = values(s.channels_out, 60 + i as u64);
        for b in [None, Some(bias.as_slice())] {
            let ours = conv_gemm(&input, &weight, b, s);
            let reference = conv_direct(&input, &weight, b, s);
            let err = rel_l2(&ours, &reference);
            assert!(err < 1e-6, "case {i} {s:?} bias {}: relative L2 {err:e}", b.is_some());
        }
    }
    let empty = conv(1, 2, 2, [1, 1], [3, 3], [2, 2], [0; 4]);
    assert_eq!(empty.size_out(), [0, 0]);
    assert!(conv_gemm(&[0.0; 2], &[0.0; 36], None, &empty).is_empty());
}

#[test]
fn strided_conv2d_equals_burns_conv_on_both_cpu_backends() {
    for (name, device) in grouprec_device::cpu_test_devices() {
        for (kernel, padding, bias) in [(3, 1, false), (1, 0, true), (7, 3, true)] {
            let conv = Conv2dConfig::new([6, 10], [kernel, kernel])
                .with_stride([2, 2])
                .with_padding(PaddingConfig2d::Explicit(padding, padding, padding, padding))
                .with_bias(bias)
                .init(&device);
            for batch in [1, 3] {
                let x = tensor([batch, 6, 13, 10], 21, &device);
                assert_eq!(route(&conv, &x), Route::StridedGemm, "{name}");
                let ours = conv2d(&conv, x.clone());
                let reference = conv.forward(x);
                assert_eq!(ours.dims(), reference.dims(), "{name} k{kernel}");
                let err = rel_l2(
                    &ours.into_data().try_to_vec::<f32>().unwrap_or_default(),
                    &reference.into_data().try_to_vec::<f32>().unwrap_or_default(),
                );
                assert!(err < 1e-6, "{name} k{kernel} batch {batch}: relative L2 {err:e}");
            }
        }
    }
}

fn layer(
    channels: [usize; 2],
    stride: usize,
    padding: PaddingConfig2d,
    bias: bool,
    device: &Device,
) -> Conv2d {
    Conv2dConfig::new(channels, [3, 3])
        .with_stride([stride, stride])
        .with_padding(padding)
        .with_bias(bias)
        .init(device)
}

fn tensor(dims: [usize; 4], seed: u64, device: &Device) -> Tensor<4> {
    let n = dims.iter().product();
    Tensor::from_data(TensorData::new(values(n, seed), dims), device)
}

#[test]
fn conv2d_equals_burns_conv_on_both_cpu_backends() {
    for (name, device) in grouprec_device::cpu_test_devices() {
        for (padding, bias) in [
            (PaddingConfig2d::Explicit(1, 1, 1, 1), false),
            (PaddingConfig2d::Explicit(1, 1, 1, 1), true),
            (PaddingConfig2d::Explicit(0, 2, 1, 0), true),
        ] {
            let conv = layer([16, 24], 1, padding.clone(), bias, &device);
            let x = tensor([2, 16, 13, 10], 11, &device);
            assert_eq!(route(&conv, &x), Route::Winograd, "{name}");
            let ours = conv2d(&conv, x.clone());
            let reference = conv.forward(x);
            assert_eq!(ours.dims(), reference.dims(), "{name} {padding:?}");
            let err = rel_l2(
                &ours.into_data().try_to_vec::<f32>().unwrap_or_default(),
                &reference.into_data().try_to_vec::<f32>().unwrap_or_default(),
            );
            assert!(err < 2e-6, "{name} {padding:?} bias {bias}: relative L2 {err:e}");
        }
    }
}

#[test]
fn layers_and_inputs_winograd_does_not_cover_go_to_burn() {
    let device = grouprec_device::flex();
    let pad1 = PaddingConfig2d::Explicit(1, 1, 1, 1);
    let x = tensor([1, 16, 8, 8], 5, &device);
    let strided = layer([16, 16], 2, pad1.clone(), false, &device);
    assert_eq!(route(&strided, &x), Route::StridedGemm);
    let pointwise = Conv2dConfig::new([16, 16], [1, 1]).init(&device);
    assert_eq!(route(&pointwise, &x), Route::Burn("stride-1 kernel other than 3×3"));
    let same = layer([16, 16], 1, PaddingConfig2d::Same, false, &device);
    assert_eq!(route(&same, &x), Route::Burn("padding not explicit"));
    let grouped = Conv2dConfig::new([16, 16], [3, 3]).with_groups(4).init(&device);
    assert_eq!(route(&grouped, &x), Route::Burn("dilated or grouped convolution"));
    let dilated = Conv2dConfig::new([16, 16], [3, 3]).with_dilation([2, 2]).init(&device);
    assert_eq!(route(&dilated, &x), Route::Burn("dilated or grouped convolution"));
    let tiny = tensor([1, 16, 3, 2], 7, &device);
    let same_size = layer([16, 16], 1, pad1.clone(), false, &device);
    assert_eq!(route(&same_size, &tiny), Route::Burn("output smaller than one 4×4 tile"));
    let narrow = layer([3, 16], 1, pad1, false, &device);
    let rgb = tensor([1, 3, 8, 8], 6, &device);
    assert_eq!(route(&narrow, &rgb), Route::Burn("fewer than MIN_CHANNELS input channels"));
}

#[test]
fn on_an_autodiff_device_gradients_still_flow() {
    let device = grouprec_device::flex().autodiff();
    let conv = layer([8, 8], 1, PaddingConfig2d::Explicit(1, 1, 1, 1), true, &device);
    let x = tensor([1, 8, 6, 6], 9, &device).require_grad();
    assert_eq!(route(&conv, &x), Route::Burn("autodiff device (gradients must flow)"));
    let grads = conv2d(&conv, x.clone()).sum().backward();
    let gx = x.grad(&grads).map(|g| g.abs().sum().into_scalar::<f32>());
    let gw = conv.weight.val().grad(&grads).map(|g| g.abs().sum().into_scalar::<f32>());
    assert!(gx.is_some_and(|g| g > 0.0) && gw.is_some_and(|g| g > 0.0), "{gx:?} {gw:?}");
}
