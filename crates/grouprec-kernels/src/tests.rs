use burn::module::{Param, RunningState};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::TensorData;

use super::im2col::conv_direct;
use super::winograd::{Schedule, conv3x3_scheduled};
use super::*;

/// Deterministic values in [−1, 1) (the workspace's splitmix64 stream).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = grouprec_rng::SplitMix64(seed);
    (0..n).map(|_| grouprec_rng::unit_f32(rng.next_u64()) * 2.0 - 1.0).collect()
}

fn rel_l2(ours: &[f32], reference: &[f32]) -> f64 {
    assert_eq!(ours.len(), reference.len());
    let num: f64 = ours.iter().zip(reference).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum();
    let den: f64 = reference.iter().map(|b| (*b as f64).powi(2)).sum();
    (num / den).sqrt()
}

/// [`rel_l2`] of two tensors' values.
fn tensor_rel_l2(ours: Tensor<4>, reference: Tensor<4>) -> f64 {
    rel_l2(
        &ours.into_data().try_to_vec::<f32>().unwrap_or_default(),
        &reference.into_data().try_to_vec::<f32>().unwrap_or_default(),
    )
}

fn shape(n: usize, c: usize, k: usize, h: usize, w: usize, padding: [usize; 4]) -> Conv3x3Shape {
    Conv3x3Shape { batch: n, channels_in: c, channels_out: k, height: h, width: w, padding }
}

#[test]
fn winograd_matches_a_direct_convolution() {
    // Edge tiles in both directions (sizes not multiples of 4), a 1×1 input, asymmetric and
    // zero padding, one output channel, more output than input channels and the reverse,
    // a batch whose tile blocks straddle images, an odd number of tile rows (a short last
    // block), and more output channels than one weight-transform step (`KC`) — each under
    // both schedules.
    let cases = [
        shape(2, 5, 7, 9, 11, [1; 4]),
        shape(1, 16, 24, 4, 3, [1; 4]),
        shape(3, 8, 1, 1, 1, [1; 4]),
        shape(1, 9, 6, 7, 10, [0; 4]),
        shape(2, 12, 20, 6, 5, [2, 0, 1, 2]),
        shape(8, 32, 48, 16, 12, [1; 4]),
        shape(1, 24, 16, 37, 61, [1; 4]),
        shape(5, 8, 12, 18, 13, [1; 4]),
        shape(2, 16, 80, 5, 6, [1; 4]),
    ];
    for (i, s) in cases.iter().enumerate() {
        let input = values(s.batch * s.channels_in * s.height * s.width, 3 * i as u64);
        let weight = values(s.channels_out * s.channels_in * 9, 3 * i as u64 + 1);
        let bias = values(s.channels_out, 3 * i as u64 + 2);
        for b in [None, Some(bias.as_slice())] {
            let reference = conv_direct(&input, &weight, b, &ConvShape::from(*s));
            for schedule in [Schedule::TileRows, Schedule::OutputChannels] {
                let ours = conv3x3_scheduled(&input, &weight, &Epilogue::bias(b), s, schedule);
                let err = rel_l2(&ours, &reference);
                let bias = b.is_some();
                assert!(err < 2e-6, "case {i} {s:?} bias {bias} {schedule:?}: relative L2 {err:e}");
            }
            let chosen = conv3x3_scheduled(&input, &weight, &Epilogue::bias(b), s, Schedule::of(s));
            assert_eq!(conv3x3(&input, &weight, &Epilogue::bias(b), s), chosen);
        }
    }
}

#[test]
fn an_input_smaller_than_the_kernel_gives_an_empty_output() {
    let s = shape(1, 8, 4, 1, 1, [0; 4]);
    assert_eq!((s.height_out(), s.width_out()), (0, 0));
    assert!(conv3x3(&[0.0; 8], &[0.0; 4 * 8 * 9], &Epilogue::bias(None), &s).is_empty());
}

#[test]
#[should_panic(expected = "conv3x3: input length")]
fn a_shape_that_disagrees_with_the_data_is_refused() {
    conv3x3(&[0.0; 10], &[0.0; 9], &Epilogue::bias(None), &shape(1, 1, 1, 3, 3, [0; 4]));
}

#[test]
fn strided_gemm_matches_a_direct_convolution() {
    // HRNet/ResNet/YOLOX's strided layers (3×3 s2 p1, 1×1 s2 p0, 7×7 s2 p3) plus odd sizes,
    // asymmetric padding and stride, a padded input smaller than the kernel's reach, and the
    // pointwise (1×1, stride 1) kernel that multiplies the input planes in place.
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
        conv(2, 6, 5, [7, 9], [1, 1], [1, 1], [0; 4]),
        conv(1, 300, 2, [40, 60], [1, 1], [1, 1], [0; 4]),
    ];
    for (i, s) in cases.iter().enumerate() {
        let [kh, kw] = s.kernel;
        let input = values(s.batch * s.channels_in * s.size[0] * s.size[1], 40 + i as u64);
        let weight = values(s.channels_out * s.channels_in * kh * kw, 50 + i as u64);
        let bias = values(s.channels_out, 60 + i as u64);
        for b in [None, Some(bias.as_slice())] {
            let ours = conv_gemm(&input, &weight, &Epilogue::bias(b), s);
            let reference = conv_direct(&input, &weight, b, s);
            let err = rel_l2(&ours, &reference);
            assert!(err < 1e-6, "case {i} {s:?} bias {}: relative L2 {err:e}", b.is_some());
        }
    }
    let empty = conv(1, 2, 2, [1, 1], [3, 3], [2, 2], [0; 4]);
    assert_eq!(empty.size_out(), [0, 0]);
    assert!(conv_gemm(&[0.0; 2], &[0.0; 36], &Epilogue::bias(None), &empty).is_empty());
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
                assert_eq!(route(&conv, &x), Route::Gemm, "{name}");
                let ours = conv2d(&conv, x.clone());
                let reference = conv.forward(x);
                assert_eq!(ours.dims(), reference.dims(), "{name} k{kernel}");
                let err = tensor_rel_l2(ours, reference);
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
            let err = tensor_rel_l2(ours, reference);
            assert!(err < 2e-6, "{name} {padding:?} bias {bias}: relative L2 {err:e}");
        }
    }
}

#[test]
fn views_and_shared_inputs_read_the_values_they_show() {
    // burn-flex's buffers are read in place: a transposed view, a narrowed one (offset into
    // a larger buffer) and an input whose buffer a residual branch also holds must give
    // burn's results, and the shared input must be left as it was.
    for (name, device) in grouprec_device::cpu_test_devices() {
        let conv = layer([16, 24], 1, PaddingConfig2d::Explicit(1, 1, 1, 1), true, &device);
        let base = tensor([3, 16, 12, 11], 17, &device);
        let views = [
            ("transposed", base.clone().swap_dims(2, 3)),
            ("narrowed", base.clone().slice([1..3, 0..16, 2..12, 0..11])),
            ("shared", base.clone()),
        ];
        for (view, x) in views {
            let ours = conv2d(&conv, x.clone());
            let err = tensor_rel_l2(ours, conv.forward(x));
            assert!(err < 2e-6, "{name} {view}: relative L2 {err:e}");
        }
        assert_eq!(tensor_rel_l2(base, tensor([3, 16, 12, 11], 17, &device)), 0.0, "{name}");
    }
}

#[test]
fn layers_and_inputs_winograd_does_not_cover_go_to_burn() {
    let device = grouprec_device::flex();
    let pad1 = PaddingConfig2d::Explicit(1, 1, 1, 1);
    let x = tensor([1, 16, 8, 8], 5, &device);
    let strided = layer([16, 16], 2, pad1.clone(), false, &device);
    assert_eq!(route(&strided, &x), Route::Gemm);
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

/// A BatchNorm with non-trivial statistics (`γ` around 1.5, `σ²` in [0.5, 1.5)).
fn batch_norm(channels: usize, seed: u64, device: &Device) -> BatchNorm {
    let v = |s| Tensor::<1>::from_data(TensorData::new(values(channels, s), [channels]), device);
    let mut bn = BatchNormConfig::new(channels).init(device);
    bn.gamma = Param::from_tensor(v(seed).add_scalar(1.5));
    bn.beta = Param::from_tensor(v(seed + 1));
    bn.running_mean = RunningState::new(v(seed + 2).mul_scalar(0.3));
    bn.running_var = RunningState::new(v(seed + 3).abs().add_scalar(0.5));
    bn
}

#[test]
fn conv_bn_act_equals_burns_three_operations_on_both_cpu_backends() {
    let pad1 = PaddingConfig2d::Explicit(1, 1, 1, 1);
    for (name, device) in grouprec_device::cpu_test_devices() {
        let layers = [
            (layer([16, 24], 1, pad1.clone(), false, &device), Route::Winograd),
            (layer([16, 24], 2, pad1.clone(), true, &device), Route::Gemm),
            (Conv2dConfig::new([16, 24], [1, 1]).with_bias(true).init(&device), Route::Gemm),
        ];
        let bn = batch_norm(24, 70, &device);
        for (i, (conv, expected)) in layers.iter().enumerate() {
            for batch in [1, 3] {
                let x = tensor([batch, 16, 13, 10], 80 + i as u64, &device);
                assert_eq!(route_fused(conv, &x), *expected, "{name} layer {i}");
                for activation in [Activation::Identity, Activation::Relu, Activation::Silu] {
                    let ours = conv_bn_act(conv, &bn, activation, x.clone());
                    let reference = activate(bn.forward(conv.forward(x.clone())), activation);
                    assert_eq!(ours.dims(), reference.dims());
                    let err = tensor_rel_l2(ours, reference);
                    assert!(err < 2e-6, "{name} layer {i} {activation:?}: relative L2 {err:e}");
                }
            }
        }
    }
}

#[test]
fn conv_bn_act_keeps_padded_pointwise_and_autodiff_layers_on_burn() {
    let device = grouprec_device::flex();
    let x = tensor([1, 16, 8, 8], 5, &device);
    let padded = Conv2dConfig::new([16, 16], [1, 1])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(&device);
    assert_eq!(route_fused(&padded, &x), Route::Burn("padded 1×1 kernel"));
    // Plain conv2d leaves 1×1 on burn-flex's own GEMM: no epilogue to gain from.
    let pointwise = Conv2dConfig::new([16, 16], [1, 1]).init(&device);
    assert_eq!(route_fused(&pointwise, &x), Route::Gemm);
    assert_eq!(route(&pointwise, &x), Route::Burn("stride-1 kernel other than 3×3"));

    // On an autodiff device BatchNorm trains: batch statistics, gradients to γ and β.
    let device = grouprec_device::flex().autodiff();
    let conv = layer([8, 8], 1, PaddingConfig2d::Explicit(1, 1, 1, 1), false, &device);
    let bn = batch_norm(8, 90, &device);
    let x = tensor([2, 8, 6, 6], 9, &device).require_grad();
    assert_eq!(route_fused(&conv, &x), Route::Burn("autodiff device (gradients must flow)"));
    let y = conv_bn_act(&conv, &bn, Activation::Relu, x.clone());
    let reference = burn::tensor::activation::relu(bn.forward(conv.forward(x.clone())));
    let diff = (y.clone() - reference).abs().max().into_scalar::<f32>();
    assert_eq!(diff, 0.0, "burn's own operations, bit for bit");
    let grads = y.sum().backward();
    let g_gamma = bn.gamma.val().grad(&grads).map(|g| g.abs().sum().into_scalar::<f32>());
    assert!(g_gamma.is_some_and(|g| g > 0.0), "{g_gamma:?}");
}

#[test]
fn batch_norm_folds_into_one_multiply_add() {
    // s = γ / √(σ² + ε) = 2 / √(3 + 1) = 1; t = β + (b − μ)·s = 0.5 + (3 − 1)·1 = 2.5.
    let params =
        BatchNormParams { gamma: &[2.0], beta: &[0.5], mean: &[1.0], var: &[3.0], epsilon: 1.0 };
    let mut v = [1.0f32, -4.0, 0.0];
    Epilogue::batch_norm(Some(&[3.0]), &params, Activation::Identity).apply(0, &mut v);
    assert_eq!(v, [3.5, -1.5, 2.5]);
    let mut v = [1.0f32, -4.0];
    Epilogue::batch_norm(Some(&[3.0]), &params, Activation::Relu).apply(0, &mut v);
    assert_eq!(v, [3.5, 0.0]);
    // SiLU(x·1 + 2.5) at x = −2.5 and −1.5: 0 and 1 / (1 + e^−1).
    let mut v = [-2.5f32, -1.5];
    Epilogue::batch_norm(Some(&[3.0]), &params, Activation::Silu).apply(0, &mut v);
    assert_eq!(v[0], 0.0);
    assert!((v[1] - 0.731_058_6).abs() < 1e-6, "{}", v[1]);
    assert!(Epilogue::bias(None).is_identity());
    assert_eq!(Epilogue::bias(Some(&[1.0, 2.0])).channels(), Some(2));
}

#[test]
#[should_panic(expected = "var has 2 channels, gamma 1")]
fn batch_norm_parameters_of_different_lengths_are_refused() {
    let params = BatchNormParams {
        gamma: &[1.0],
        beta: &[0.0],
        mean: &[0.0],
        var: &[1.0, 1.0],
        epsilon: 1e-5,
    };
    Epilogue::batch_norm(None, &params, Activation::Identity);
}

#[test]
fn branch_free_exp_and_silu_match_f64_within_a_few_ulp() {
    let mut worst_exp = 0.0f64;
    let mut worst_silu = 0.0f64;
    for i in -20_000..=20_000 {
        let x = i as f32 * 0.0043; // −86 … 86
        let exact = (x as f64).exp();
        worst_exp =
            worst_exp.max((super::epilogue::exp_branch_free(x) as f64 - exact).abs() / exact);
        let silu = x as f64 / (1.0 + (-x as f64).exp());
        let ours = Activation::Silu.apply(x) as f64;
        if silu != 0.0 {
            worst_silu = worst_silu.max((ours - silu).abs() / silu.abs());
        }
    }
    assert!(worst_exp < 4e-7, "e^x relative error {worst_exp:e}");
    assert!(worst_silu < 6e-7, "SiLU relative error {worst_silu:e}");
    // Saturation past the clamp, and NaN kept.
    assert_eq!(Activation::Silu.apply(200.0), 200.0);
    assert!(Activation::Silu.apply(-200.0).abs() < 1e-35);
    assert!(Activation::Silu.apply(f32::NAN).is_nan());
    assert_eq!(Activation::Silu.apply(0.0), 0.0);
}

#[test]
fn nearest_upsampling_equals_burns_expand_on_every_device() {
    let ad = grouprec_device::flex().autodiff();
    let devices = grouprec_device::cpu_test_devices().map(|(name, d)| (name.to_string(), d));
    for (name, device) in devices.into_iter().chain([("flex+autodiff".to_string(), ad)]) {
        for (dims, s) in [([2, 3, 4, 5], 2), ([1, 2, 3, 1], 4), ([1, 1, 2, 2], 1)] {
            let x = tensor(dims, 23, &device);
            let [b, c, h, w] = dims;
            let reference = x
                .clone()
                .reshape([b, c, h, 1, w, 1])
                .expand([b, c, h, s, w, s])
                .reshape([b, c, h * s, w * s]);
            let ours = upsample_nearest(x, s);
            assert_eq!(ours.dims(), [b, c, h * s, w * s], "{name}");
            assert_eq!(tensor_rel_l2(ours, reference), 0.0, "{name} {dims:?} ×{s}");
        }
    }
}

#[test]
fn max_pooling_equals_burns_on_every_device() {
    use burn::nn::pool::MaxPool2dConfig;
    let ad = grouprec_device::flex().autodiff();
    let devices = grouprec_device::cpu_test_devices().map(|(name, d)| (name.to_string(), d));
    // ResNet's stem (3×3 s2 p1), YOLOX's SPP (5, 9, 13, stride 1, same padding), and an odd
    // size with asymmetric padding; a NaN must come through as burn-flex lets it.
    let pools = [
        ([3, 3], [2, 2], [1, 1, 1, 1]),
        ([5, 5], [1, 1], [2, 2, 2, 2]),
        ([13, 13], [1, 1], [6, 6, 6, 6]),
        ([2, 3], [2, 1], [0, 1, 1, 0]),
    ];
    for (name, device) in devices.into_iter().chain([("flex+autodiff".to_string(), ad)]) {
        for (kernel, stride, [t, l, b, r]) in pools {
            let pool = MaxPool2dConfig::new(kernel)
                .with_strides(stride)
                .with_padding(PaddingConfig2d::Explicit(t, l, b, r))
                .init();
            let x = tensor([2, 3, 11, 9], 29, &device);
            let ours = max_pool2d(&pool, x.clone());
            let reference = pool.forward(x);
            assert_eq!(ours.dims(), reference.dims(), "{name} {kernel:?}");
            assert_eq!(tensor_rel_l2(ours, reference), 0.0, "{name} {kernel:?} {stride:?}");
        }
    }
    let pool = MaxPool2dConfig::new([3, 3]).with_strides([2, 2]).init();
    let mut values = vec![0.0f32; 16];
    values[5] = f32::NAN;
    let x = Tensor::<4>::from_data(TensorData::new(values, [1, 1, 4, 4]), &grouprec_device::flex());
    let y = max_pool2d(&pool, x).into_data().try_to_vec::<f32>().unwrap_or_default();
    assert!(y[0].is_nan(), "{y:?}");
}
