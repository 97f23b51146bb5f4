//! Every public kernel equals burn's operations under every [`Kernels`] selection, taking the
//! route that selection gives (flex tensors without gradient, where the rule admits them).

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2dConfig;
use burn::nn::pool::MaxPool2dConfig;
use burn::prelude::*;
use burn::tensor::TensorData;

use super::*;
use crate::conv::activate;

const ALL: Kernels = Kernels::All;
const UNFUSED: Kernels = Kernels::Unfused;
const WINOGRAD: Kernels = Kernels::WinogradOnly;
const BURN: Kernels = Kernels::BurnOnly;

/// Routes of a 3×3 stride-1 layer under `conv2d` and of a strided one, in the order of
/// [`Kernels::SETTINGS`].
const WINOGRAD_ROUTES: [Route; 4] =
    [Route::Winograd, Route::Winograd, Route::Winograd, disabled(BURN)];
const GEMM_ROUTES: [Route; 4] = [Route::Gemm, Route::Gemm, disabled(WINOGRAD), disabled(BURN)];

#[test]
fn conv2d_equals_burns_conv_under_every_selection() {
    let device = grouprec_device::flex();
    let strided = |c: [usize; 2], k: usize, p: usize, bias: bool| {
        Conv2dConfig::new(c, [k, k])
            .with_stride([2, 2])
            .with_padding(pad(p))
            .with_bias(bias)
            .init(&device)
    };
    // HRNet/ResNet/YOLOX's 3×3 layers (symmetric, asymmetric padding, with and without bias)
    // and their strided ones (3×3 s2 p1, 1×1 s2 p0, 7×7 s2 p3).
    let layers = [
        ("3×3", layer([16, 24], 1, pad(1), false, &device), 16, WINOGRAD_ROUTES),
        ("3×3 bias", layer([16, 24], 1, pad(1), true, &device), 16, WINOGRAD_ROUTES),
        (
            "3×3 asymmetric",
            layer([16, 24], 1, PaddingConfig2d::Explicit(0, 2, 1, 0), true, &device),
            16,
            WINOGRAD_ROUTES,
        ),
        ("3×3 s2", strided([6, 10], 3, 1, false), 6, GEMM_ROUTES),
        ("1×1 s2", strided([6, 10], 1, 0, true), 6, GEMM_ROUTES),
        ("7×7 s2", strided([6, 10], 7, 3, true), 6, GEMM_ROUTES),
    ];
    for (s, kernels) in Kernels::SETTINGS.into_iter().enumerate() {
        with_kernels(kernels, || {
            for (name, conv, channels, routes) in &layers {
                for batch in [1, 3] {
                    let x = tensor([batch, *channels, 13, 10], 11, &device);
                    assert_eq!(route(conv, &x), routes[s], "{kernels} {name}");
                    let err = tensor_rel_l2(conv2d(conv, x.clone()), conv.forward(x));
                    assert!(err < 2e-6, "{kernels} {name} batch {batch}: relative L2 {err:e}");
                }
            }
        });
    }
}

#[test]
fn conv_bn_act_equals_burns_three_operations_under_every_selection() {
    let device = grouprec_device::flex();
    let d = disabled;
    let pointwise = Conv2dConfig::new([16, 24], [1, 1]).with_bias(true).init(&device);
    // The fused unit under All; under Unfused and WinogradOnly the plain route's reason
    // where it has one (1×1 stride 1), else the selection's.
    let layers = [
        (
            "3×3",
            layer([16, 24], 1, pad(1), false, &device),
            [Route::Winograd, d(UNFUSED), d(WINOGRAD), d(BURN)],
        ),
        (
            "3×3 s2",
            layer([16, 24], 2, pad(1), true, &device),
            [Route::Gemm, d(UNFUSED), d(WINOGRAD), d(BURN)],
        ),
        (
            "1×1",
            pointwise,
            [
                Route::Gemm,
                Route::Burn(Fallback::Stride1Kernel),
                Route::Burn(Fallback::Stride1Kernel),
                d(BURN),
            ],
        ),
    ];
    let bn = batch_norm(24, 70, &device);
    for (s, kernels) in Kernels::SETTINGS.into_iter().enumerate() {
        with_kernels(kernels, || {
            for (i, (name, conv, routes)) in layers.iter().enumerate() {
                for batch in [1, 3] {
                    let x = tensor([batch, 16, 13, 10], 80 + i as u64, &device);
                    assert_eq!(route_fused(conv, &bn, &x), routes[s], "{kernels} {name}");
                    for activation in [Activation::Identity, Activation::Relu, Activation::Silu] {
                        let ours = conv_bn_act(conv, &bn, activation, x.clone());
                        let reference = activate(bn.forward(conv.forward(x.clone())), activation);
                        let err = tensor_rel_l2(ours, reference);
                        assert!(err < 2e-6, "{kernels} {name} {activation:?}: relative L2 {err:e}");
                    }
                }
            }
        });
    }
}

#[test]
fn max_pooling_equals_burns_under_every_selection() {
    let device = grouprec_device::flex();
    // ResNet's stem (3×3 s2 p1), YOLOX's SPP (5, 9, 13, stride 1, same padding), and an odd
    // size with asymmetric padding; a NaN must come through as burn-flex lets it.
    let pools = [
        ([3, 3], [2, 2], [1, 1, 1, 1]),
        ([5, 5], [1, 1], [2, 2, 2, 2]),
        ([13, 13], [1, 1], [6, 6, 6, 6]),
        ([2, 3], [2, 1], [0, 1, 1, 0]),
    ];
    let mut nan = vec![0.0f32; 16];
    nan[5] = f32::NAN;
    let nan = Tensor::<4>::from_data(TensorData::new(nan, [1, 1, 4, 4]), &device);
    for kernels in Kernels::SETTINGS {
        let expected = if kernels == BURN { Err(Fallback::Disabled(BURN)) } else { Ok(()) };
        with_kernels(kernels, || {
            for (kernel, stride, [t, l, b, r]) in pools {
                let pool = MaxPool2dConfig::new(kernel)
                    .with_strides(stride)
                    .with_padding(PaddingConfig2d::Explicit(t, l, b, r))
                    .init();
                let x = tensor([2, 3, 11, 9], 29, &device);
                assert_eq!(pool_route(&pool, &x), expected, "{kernels} {kernel:?}");
                let err = tensor_rel_l2(max_pool2d(&pool, x.clone()), pool.forward(x));
                assert_eq!(err, 0.0, "{kernels} {kernel:?} {stride:?}");
            }
            let pool = MaxPool2dConfig::new([3, 3]).with_strides([2, 2]).init();
            let y =
                max_pool2d(&pool, nan.clone()).into_data().try_to_vec::<f32>().unwrap_or_default();
            assert!(y[0].is_nan(), "{kernels}: {y:?}");
        });
    }
}

#[test]
fn nearest_upsampling_equals_burns_expand_under_every_selection() {
    let device = grouprec_device::flex();
    for kernels in Kernels::SETTINGS {
        let expected = if kernels == BURN { Err(Fallback::Disabled(BURN)) } else { Ok(()) };
        with_kernels(kernels, || {
            for (dims, s) in [([2, 3, 4, 5], 2), ([1, 2, 3, 1], 4), ([1, 1, 2, 2], 1)] {
                let x = tensor(dims, 23, &device);
                assert_eq!(upsample_route(&x, s), expected, "{kernels} {dims:?}");
                let err = tensor_rel_l2(upsample_nearest(x.clone(), s), burn_upsample(x, s));
                assert_eq!(err, 0.0, "{kernels} {dims:?} ×{s}");
            }
        });
    }
}

#[test]
fn skinning_equals_burns_operations_under_every_selection() {
    let device = grouprec_device::flex();
    let (n, nj, nv) = (4, 24, 100);
    let (a, w, p) = (
        tensor([n, nj, 12], 4, &device),
        tensor([nj, nv], 5, &device),
        tensor([n, 3, nv], 6, &device),
    );
    let reference = burn_skin(a.clone(), w.clone(), p.clone());
    for kernels in Kernels::SETTINGS {
        with_kernels(kernels, || match skin(&a, &w, &p) {
            Ok(ours) => {
                assert_ne!(kernels, BURN);
                let err = tensor_rel_l2(ours, reference.clone());
                assert!(err < 1e-6, "{kernels}: relative L2 {err:e}");
            }
            Err(reason) => assert_eq!((kernels, reason), (BURN, Fallback::Disabled(BURN))),
        });
    }
}

#[test]
fn views_and_shared_inputs_read_the_values_they_show() {
    // burn-flex's buffers are read in place: a transposed view, a narrowed one (offset into
    // a larger buffer) and an input whose buffer a residual branch also holds must give
    // burn's results, and the shared input must be left as it was.
    let device = grouprec_device::flex();
    with_kernels(ALL, || {
        let conv = layer([16, 24], 1, pad(1), true, &device);
        let base = tensor([3, 16, 12, 11], 17, &device);
        let views = [
            ("transposed", base.clone().swap_dims(2, 3)),
            ("narrowed", base.clone().slice([1..3, 0..16, 2..12, 0..11])),
            ("shared", base.clone()),
        ];
        for (view, x) in views {
            assert_eq!(route(&conv, &x), Route::Winograd, "{view}");
            let err = tensor_rel_l2(conv2d(&conv, x.clone()), conv.forward(x));
            assert!(err < 2e-6, "{view}: relative L2 {err:e}");
        }
        assert_eq!(tensor_rel_l2(base, tensor([3, 16, 12, 11], 17, &device)), 0.0);
    });
}

#[test]
fn layers_and_inputs_the_host_kernels_do_not_cover_go_to_burn() {
    let device = grouprec_device::flex();
    with_kernels(ALL, || {
        let x = tensor([1, 16, 8, 8], 5, &device);
        let burn = |conv: &burn::nn::conv::Conv2d, x: &Tensor<4>| match route(conv, x) {
            Route::Burn(reason) => Some(reason),
            _ => None,
        };
        let pointwise = Conv2dConfig::new([16, 16], [1, 1]).init(&device);
        assert_eq!(burn(&pointwise, &x), Some(Fallback::Stride1Kernel));
        let five = Conv2dConfig::new([16, 16], [5, 5]).with_padding(pad(2)).init(&device);
        assert_eq!(burn(&five, &x), Some(Fallback::Stride1Kernel));
        let same = layer([16, 16], 1, PaddingConfig2d::Same, false, &device);
        assert_eq!(burn(&same, &x), Some(Fallback::SamePadding));
        let grouped = Conv2dConfig::new([16, 16], [3, 3]).with_groups(4).init(&device);
        assert_eq!(burn(&grouped, &x), Some(Fallback::Grouped));
        let dilated = Conv2dConfig::new([16, 16], [3, 3]).with_dilation([2, 2]).init(&device);
        assert_eq!(burn(&dilated, &x), Some(Fallback::Dilated));
        let same_size = layer([16, 16], 1, pad(1), false, &device);
        let tiny = tensor([1, 16, 3, 2], 7, &device);
        assert_eq!(burn(&same_size, &tiny), Some(Fallback::BelowOneTile));
        let narrow = layer([3, 16], 1, pad(1), false, &device);
        assert_eq!(burn(&narrow, &tensor([1, 3, 8, 8], 6, &device)), Some(Fallback::FewChannels));
        // Operands that disagree and empty outputs: burn computes or reports them.
        let other = layer([8, 16], 1, pad(1), false, &device);
        assert_eq!(burn(&other, &x), Some(Fallback::Shape));
        let strided = layer([16, 16], 2, pad(0), false, &device);
        assert_eq!(burn(&strided, &tensor([1, 16, 2, 2], 8, &device)), Some(Fallback::Shape));

        let padded = Conv2dConfig::new([16, 16], [1, 1]).with_padding(pad(1)).init(&device);
        let bn = batch_norm(16, 3, &device);
        assert_eq!(route_fused(&padded, &bn, &x), Route::Burn(Fallback::PaddedPointwise));
        // Plain conv2d leaves 1×1 on burn-flex's own GEMM: no epilogue to gain from.
        assert_eq!(route_fused(&pointwise, &bn, &x), Route::Gemm);
        let wrong = batch_norm(8, 3, &device);
        assert_eq!(route_fused(&pointwise, &wrong, &x), Route::Burn(Fallback::Shape));

        let pool = |k: usize| MaxPool2dConfig::new([k, k]).with_padding(pad(1));
        assert_eq!(pool_route(&pool(3).with_dilation([2, 2]).init(), &x), Err(Fallback::Dilated));
        assert_eq!(pool_route(&pool(3).with_ceil_mode(true).init(), &x), Err(Fallback::CeilMode));
        let same = MaxPool2dConfig::new([3, 3]).with_padding(PaddingConfig2d::Same).init();
        assert_eq!(pool_route(&same, &x), Err(Fallback::SamePadding));
        assert_eq!(
            pool_route(&pool(3).init(), &tensor([0, 16, 8, 8], 1, &device)),
            Err(Fallback::Shape)
        );
        assert_eq!(upsample_route(&tensor([1, 0, 8, 8], 1, &device), 2), Err(Fallback::Shape));
        assert_eq!(upsample_route(&x, 0), Err(Fallback::Shape));
        let (a, w) = (tensor([2, 5, 12], 1, &device), tensor([5, 7], 2, &device));
        assert_eq!(skin_route(&a, &w, &tensor([2, 3, 6], 3, &device)), Err(Fallback::Shape));
        assert_eq!(
            skin_route(&a, &tensor([4, 7], 2, &device), &tensor([2, 3, 7], 3, &device)),
            Err(Fallback::Shape)
        );
    });
}

/// The values and both gradients of `Σ R ⊙ skin(A, W, x)` for a fixed random `R`, by the
/// tracked host node and by burn's operations.
fn skinning_gradients(
    skin_fn: impl Fn(&Tensor<3>, &Tensor<2>, &Tensor<3>) -> Tensor<3>,
    [n, nj, nv]: [usize; 3],
) -> [Vec<f32>; 3] {
    let device = grouprec_device::flex().autodiff();
    let a = tensor([n, nj, 12], 31, &device).require_grad();
    // Sparse weights as a body model has them: whole 8-vertex groups with no weight on a
    // joint (skipped by the kernel) and single zero vertices.
    let mut w = values(nj * nv, 32);
    for (i, w) in w.iter_mut().enumerate() {
        let (j, v) = (i / nv, i % nv);
        if (j + v / 8) % 3 == 0 || v % 7 == 0 {
            *w = 0.0;
        }
    }
    let w = Tensor::<2>::from_data(TensorData::new(w, [nj, nv]), &device);
    let x = tensor([n, 3, nv], 33, &device).require_grad();
    let r = tensor([n, 3, nv], 34, &device);
    let out = skin_fn(&a, &w, &x);
    let grads = (out.clone() * r).sum().backward();
    let vec = |t: Tensor<3>| t.into_data().try_to_vec::<f32>().unwrap_or_default();
    let (ga, gx) = (a.grad(&grads), x.grad(&grads));
    [vec(out.inner()), ga.map(vec).unwrap_or_default(), gx.map(vec).unwrap_or_default()]
}

#[test]
fn tracked_skinning_has_burns_values_and_gradients() {
    // 3 bodies (uneven over 2 threads), 5 joints, 261 vertices (a partial lane group at the
    // end), and the demo's 24 joints.
    for dims in [[3, 5, 261], [2, 24, 100]] {
        let ours = with_kernels(ALL, || {
            skinning_gradients(
                |a, w, x| {
                    assert_eq!(skin_tracked_route(a, w, x), Ok(()));
                    skin_tracked(a, w, x).expect("host node")
                },
                dims,
            )
        });
        let burn = skinning_gradients(|a, w, x| burn_skin(a.clone(), w.clone(), x.clone()), dims);
        for (what, (ours, burn)) in
            ["values", "d affine", "d v_posed"].iter().zip(ours.iter().zip(&burn))
        {
            assert!(!burn.is_empty() && burn.iter().any(|v| *v != 0.0), "{what} {dims:?}");
            let err = rel_l2(ours, burn);
            assert!(err < 1e-6, "{what} {dims:?}: relative L2 {err:e}");
        }
    }
}

#[test]
fn tracked_skinning_routes() {
    let (n, nj, nv) = (2, 24, 40);
    let autodiff = grouprec_device::flex().autodiff();
    let (a, w, x) = (
        tensor([n, nj, 12], 1, &autodiff).require_grad(),
        tensor([nj, nv], 2, &autodiff),
        tensor([n, 3, nv], 3, &autodiff).require_grad(),
    );
    with_kernels(ALL, || {
        assert_eq!(skin_tracked_route(&a, &w, &x), Ok(()));
        // Untracked operands on the autodiff device: still one node, an untracked result.
        let (a0, x0) = (tensor([n, nj, 12], 1, &autodiff), tensor([n, 3, nv], 3, &autodiff));
        let out = skin_tracked(&a0, &w, &x0).expect("host");
        assert!(!out.is_tracked());
        assert_eq!(
            skin_tracked_route(&a, &w.clone().require_grad(), &x),
            Err(Fallback::Tracked),
            "the weights are constants"
        );
        let plain = grouprec_device::flex();
        let on = |t: Tensor<3>| t.inner().to_device(&plain);
        assert_eq!(skin_tracked_route(&on(a.clone()), &w, &on(x.clone())), Err(Fallback::NotFlex));
        let nd = grouprec_device::ndarray().autodiff();
        let (a_nd, x_nd) = (tensor([n, nj, 12], 1, &nd), tensor([n, 3, nv], 3, &nd));
        assert_eq!(
            skin_tracked_route(&a_nd, &tensor([nj, nv], 2, &nd), &x_nd),
            Err(Fallback::NotFlex)
        );
        assert_eq!(
            skin_tracked_route(&a, &tensor([nj, nv + 1], 2, &autodiff), &x),
            Err(Fallback::Shape)
        );
    });
    with_kernels(BURN, || {
        assert_eq!(skin_tracked_route(&a, &w, &x), Err(Fallback::Disabled(BURN)));
    });
}

/// Three AdamW updates (the first from zero moments, one with clipping, changing lr and
/// weight decay) of `param` with gradients of its shape.
fn adamw_three_steps<const D: usize>(
    param: Tensor<D>,
    grad_seed: u64,
    step: impl Fn(&AdamWUpdate, Tensor<D>, Tensor<D>, Option<AdamWMoments>) -> AdamWStep<D>,
) -> (Tensor<D>, AdamWMoments) {
    let device = param.device();
    let dims = param.dims();
    let mut p = param;
    let mut moments = None;
    for (t, (clip, lr, wd)) in
        [(1.0, 1e-3, 0.01), (0.37, 3e-4, 0.02), (1.0, 2e-4, 0.0)].into_iter().enumerate()
    {
        let update = AdamWUpdate { clip, ..AdamWUpdate::torch_defaults(lr, wd, t as u64 + 1) };
        let g = tensor(dims, grad_seed + t as u64, &device);
        let exact: f64 = host_values(g.clone()).iter().map(|&x| f64::from(x).powi(2)).sum();
        let done = step(&update, p, g, moments);
        // The gradient's norm as given, whichever path read it (burn's in f32).
        let err = (done.grad_sum_sq - exact).abs() / exact;
        assert!(err < 1e-5, "step {t}: Σ g² {} vs {exact}", done.grad_sum_sq);
        p = done.param;
        moments = Some(done.moments);
    }
    (p, moments.expect("three steps were taken"))
}

fn host_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 values")
}

#[test]
fn adamw_matches_burns_operations_bit_for_bit() {
    let device = grouprec_device::flex();
    for kernels in Kernels::SETTINGS {
        with_kernels(kernels, || {
            // 150,000 values: ten rayon chunks, the last one short.
            let param = tensor([300, 500], 31, &device);
            let expected_route =
                if kernels == BURN { Err(Fallback::Disabled(BURN)) } else { Ok(()) };
            assert_eq!(adamw_route(&param, &param, None), expected_route, "{kernels}");
            let (p, mo) = adamw_three_steps(param.clone(), 40, adamw);
            let (p_ref, mo_ref) = adamw_three_steps(param, 40, adamw_burn);
            assert_eq!(host_values(p), host_values(p_ref), "{kernels}: parameter");
            assert_eq!(host_values(mo.m), host_values(mo_ref.m), "{kernels}: m");
            assert_eq!(host_values(mo.v), host_values(mo_ref.v), "{kernels}: v");
        });
    }
}

#[test]
fn adamw_updates_views_and_leaves_shared_buffers_alone() {
    // A transposed parameter is updated at the values it shows; a parameter whose buffer the
    // caller still holds is updated out of place, the held tensor unchanged.
    let device = grouprec_device::flex();
    with_kernels(ALL, || {
        let base = tensor([40, 30], 50, &device);
        let transposed = base.clone().swap_dims(0, 1);
        let (p, _) = adamw_three_steps(transposed.clone(), 60, adamw);
        let (p_ref, _) = adamw_three_steps(transposed, 60, adamw_burn);
        assert_eq!(host_values(p), host_values(p_ref), "transposed");
        assert_eq!(host_values(base.clone()), host_values(tensor([40, 30], 50, &device)), "base");
        // The caller keeps a handle on the parameter (as the trainer keeps its module).
        let kept = base.clone();
        let (p, _) = adamw_three_steps(base.clone(), 61, adamw);
        let (p_ref, _) = adamw_three_steps(base, 61, adamw_burn);
        assert_eq!(host_values(p), host_values(p_ref), "shared");
        assert_eq!(host_values(kept), host_values(tensor([40, 30], 50, &device)), "kept");
    });
}

#[test]
fn adamw_moments_of_another_length_go_to_burn() {
    let device = grouprec_device::flex();
    with_kernels(ALL, || {
        let p = tensor([4, 5], 70, &device);
        let moments = AdamWMoments { m: tensor([19], 71, &device), v: tensor([19], 72, &device) };
        assert_eq!(adamw_route(&p, &p, Some(&moments)), Err(Fallback::Shape));
    });
}

#[test]
fn sum_of_squares_is_the_f64_sum_under_every_selection() {
    let device = grouprec_device::flex();
    let g = tensor([300, 500], 100, &device);
    let exact: f64 = host_values(g.clone()).iter().map(|&x| f64::from(x).powi(2)).sum();
    for kernels in Kernels::SETTINGS {
        with_kernels(kernels, || {
            let ours = sum_of_squares(&g);
            // Host: f64 throughout; burn: its f32 sum of the squares.
            let tolerance = if kernels == BURN { 1e-5 } else { 1e-12 };
            assert!((ours - exact).abs() <= tolerance * exact, "{kernels}: {ours} vs {exact}");
        });
    }
    // A transposed view sums the same values.
    with_kernels(ALL, || {
        let t = g.clone().swap_dims(0, 1);
        assert!((sum_of_squares(&t) - exact).abs() <= 1e-12 * exact);
    });
}
