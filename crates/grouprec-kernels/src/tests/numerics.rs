//! The kernels on slices against direct f64/f32 references, and the epilogue's arithmetic.

use super::{rel_l2, values};
use crate::epilogue::exp_branch_free;
use crate::im2col::conv_direct;
use crate::winograd::{Schedule, conv3x3_scheduled};
use crate::*;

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
        worst_exp = worst_exp.max((exp_branch_free(x) as f64 - exact).abs() / exact);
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
fn adamw_slices_follow_the_update_in_f64() {
    // An independent reference: PyTorch's AdamW formula in f64 over two steps.
    let n = 1000;
    let mut p = values(n, 80);
    let (mut m, mut v) = (vec![0.0f32; n], vec![0.0f32; n]);
    let mut reference: Vec<[f64; 3]> = p.iter().map(|&x| [f64::from(x), 0.0, 0.0]).collect();
    for (t, (clip, lr, wd)) in [(1.0, 1e-3, 0.01), (0.5, 5e-4, 0.1)].into_iter().enumerate() {
        let step = t as u64 + 1;
        let g = values(n, 81 + t as u64);
        let update = AdamWUpdate { clip, ..AdamWUpdate::torch_defaults(lr, wd, step) };
        // In place and into a second buffer: the same values.
        let (mut m2, mut v2, mut out) = (m.clone(), v.clone(), vec![0.0f32; n]);
        let sum_sq_into = adamw_slices_into(&update, &p, &mut out, &g, &mut m2, &mut v2);
        let sum_sq = adamw_slices(&update, &mut p, &g, &mut m, &mut v);
        assert_eq!((&out, &m2, &v2), (&p, &m, &v));
        let exact: f64 = g.iter().map(|&x| f64::from(x).powi(2)).sum();
        assert!((sum_sq - exact).abs() < 1e-12 * exact, "{sum_sq} vs {exact}");
        assert_eq!(sum_sq, sum_sq_into);
        let (bc1, bc2) = (1.0 - 0.9f64.powi(step as i32), 1.0 - 0.999f64.powi(step as i32));
        for ([rp, rm, rv], &g) in reference.iter_mut().zip(&g) {
            let g = f64::from(g) * clip;
            *rm = 0.9 * *rm + 0.1 * g;
            *rv = 0.999 * *rv + 0.001 * g * g;
            *rp *= 1.0 - lr * wd;
            *rp -= lr / bc1 * *rm / ((*rv).sqrt() / bc2.sqrt() + 1e-8);
        }
    }
    for (i, [rp, rm, rv]) in reference.iter().enumerate() {
        assert!((f64::from(p[i]) - rp).abs() < 1e-6, "p[{i}] {} vs {rp}", p[i]);
        // Gradients of order 1 round to f32 at ~6e-8: the tolerance is relative plus that.
        assert!((f64::from(m[i]) - rm).abs() < 1e-6 * rm.abs() + 1e-7, "m[{i}] {} vs {rm}", m[i]);
        assert!((f64::from(v[i]) - rv).abs() < 1e-6 * rv.abs() + 1e-9, "v[{i}] {} vs {rv}", v[i]);
    }
}
