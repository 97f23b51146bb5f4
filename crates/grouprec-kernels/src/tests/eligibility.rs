//! The one eligibility rule ([`host_eligible`]) and every kernel following it: tracked
//! operands → burn (gradients flow as before), untracked ones on an autodiff device → host,
//! the result an untracked constant there, plain flex → host, ndarray → burn.

use burn::module::Module;
use burn::nn::pool::MaxPool2dConfig;
use burn::prelude::*;
use burn::tensor::DType;

use super::*;
use crate::conv::activate;

/// The rule's cases: name, device, whether the operands are tracked, the rule's answer.
fn cases() -> [(&'static str, Device, bool, Result<(), Fallback>); 5] {
    let flex = grouprec_device::flex();
    let ndarray = grouprec_device::ndarray();
    [
        ("flex", flex.clone(), false, Ok(())),
        ("flex+autodiff, untracked", flex.clone().autodiff(), false, Ok(())),
        ("flex+autodiff, tracked", flex.autodiff(), true, Err(Fallback::Tracked)),
        ("ndarray", ndarray.clone(), false, Err(Fallback::NotFlex)),
        ("ndarray+autodiff, untracked", ndarray.autodiff(), false, Err(Fallback::NotFlex)),
    ]
}

/// `tensor` requiring a gradient where `tracked`.
fn operand<const D: usize>(
    dims: [usize; D],
    seed: u64,
    device: &Device,
    tracked: bool,
) -> Tensor<D> {
    let t = tensor(dims, seed, device);
    if tracked { t.require_grad() } else { t }
}

/// A kernel's result: on the input's device, tracked exactly where an input was.
fn assert_placed<const D: usize>(out: &Tensor<D>, device: &Device, tracked: bool, what: &str) {
    assert_eq!(out.is_autodiff(), device.is_autodiff(), "{what}: autodiff");
    assert_eq!(out.is_tracked(), tracked, "{what}: tracked");
}

#[test]
fn the_rule_admits_untracked_float32_flex_operands_under_a_selection_with_host_kernels() {
    let flex = grouprec_device::flex();
    let autodiff = flex.clone().autodiff();
    let op = |t: &Tensor<2>| Operand::of(t);
    let plain = tensor([2, 3], 1, &flex);
    let constant = tensor([2, 3], 2, &autodiff);
    let leaf = tensor([2, 3], 3, &autodiff).require_grad();
    let derived = leaf.clone() * 2.0;
    let ndarray = tensor([2, 3], 4, &grouprec_device::ndarray());
    let double = plain.clone().cast(DType::F64);
    for kernels in [Kernels::All, Kernels::Unfused, Kernels::WinogradOnly] {
        assert_eq!(host_eligible(kernels, &[op(&plain)]), Ok(()));
        assert_eq!(host_eligible(kernels, &[op(&constant), op(&plain)]), Ok(()));
        assert_eq!(host_eligible(kernels, &[op(&plain), op(&leaf)]), Err(Fallback::Tracked));
        assert_eq!(host_eligible(kernels, &[op(&derived)]), Err(Fallback::Tracked));
        assert_eq!(host_eligible(kernels, &[op(&plain), op(&ndarray)]), Err(Fallback::NotFlex));
        assert_eq!(host_eligible(kernels, &[op(&double)]), Err(Fallback::NotF32));
        // A detached copy of a tracked tensor is a constant again.
        assert_eq!(host_eligible(kernels, &[op(&derived.clone().detach())]), Ok(()));
    }
    let burn = Kernels::BurnOnly;
    assert_eq!(host_eligible(burn, &[op(&plain)]), Err(Fallback::Disabled(burn)));
}

#[test]
fn conv2d_follows_the_rule() {
    with_kernels(Kernels::All, || {
        for (name, device, tracked, rule) in cases() {
            let conv = layer([8, 8], 1, pad(1), true, &device);
            let conv = if tracked { conv } else { conv.no_grad() };
            let x = operand([1, 8, 6, 6], 9, &device, tracked);
            assert_eq!(
                route(&conv, &x),
                rule.map_or_else(Route::Burn, |()| Route::Winograd),
                "{name}"
            );
            let ours = conv2d(&conv, x.clone());
            assert_placed(&ours, &device, tracked, name);
            let err = tensor_rel_l2(ours.clone(), conv.forward(x.clone()));
            assert!(err < 2e-6, "{name}: relative L2 {err:e}");
            if tracked {
                let grads = ours.sum().backward();
                let gx = x.grad(&grads).map(|g| g.abs().sum().into_scalar::<f32>());
                let gw = conv.weight.val().grad(&grads).map(|g| g.abs().sum().into_scalar::<f32>());
                assert!(
                    gx.is_some_and(|g| g > 0.0) && gw.is_some_and(|g| g > 0.0),
                    "{gx:?} {gw:?}"
                );
            }
        }
        // A training step's first layer: the image is a constant, the weights train.
        let device = grouprec_device::flex().autodiff();
        let conv = layer([8, 8], 1, pad(1), true, &device);
        let image = tensor([1, 8, 6, 6], 9, &device);
        assert_eq!(route(&conv, &image), Route::Burn(Fallback::Tracked));
        let grads = conv2d(&conv, image).sum().backward();
        assert!(conv.weight.val().grad(&grads).is_some());
    });
}

#[test]
fn conv_bn_act_follows_the_rule() {
    with_kernels(Kernels::All, || {
        for (name, device, tracked, rule) in cases() {
            let conv = layer([8, 8], 1, pad(1), false, &device);
            let bn = batch_norm(8, 90, &device);
            // Untracked: the whole unit frozen (no gradients, BatchNorm not training).
            let (conv, bn) = if tracked { (conv, bn) } else { (conv.no_grad(), bn.freeze()) };
            let x = operand([2, 8, 6, 6], 9, &device, tracked);
            let expected = rule.map_or_else(Route::Burn, |()| Route::Winograd);
            assert_eq!(route_fused(&conv, &bn, &x), expected, "{name}");
            let reference = batch_norm(8, 90, &device);
            let reference = if tracked { reference } else { reference.freeze() };
            let y = conv_bn_act(&conv, &bn, Activation::Relu, x.clone());
            assert_placed(&y, &device, tracked, name);
            let burn = activate(reference.forward(conv.forward(x.clone())), Activation::Relu);
            if tracked {
                // burn's own operations, bit for bit, BatchNorm training (batch statistics,
                // gradients reaching γ).
                let diff = (y.clone() - burn).abs().max().into_scalar::<f32>();
                assert_eq!(diff, 0.0, "{name}");
                let grads = y.sum().backward();
                let g_gamma =
                    bn.gamma.val().grad(&grads).map(|g| g.abs().sum().into_scalar::<f32>());
                assert!(g_gamma.is_some_and(|g| g > 0.0), "{g_gamma:?}");
            } else {
                let err = tensor_rel_l2(y, burn);
                assert!(err < 2e-6, "{name}: relative L2 {err:e}");
            }
        }
        // Nothing tracked, but BatchNorm trains on the autodiff device (`no_grad` keeps its
        // training flag): the convolution alone on the host, then burn's BatchNorm with batch
        // statistics, the running ones moving.
        let device = grouprec_device::flex().autodiff();
        let conv = layer([8, 8], 1, pad(1), false, &device).no_grad();
        let bn = batch_norm(8, 90, &device).no_grad();
        let x = tensor([2, 8, 6, 6], 9, &device);
        assert_eq!(route_fused(&conv, &bn, &x), Route::Burn(Fallback::BatchNormTraining));
        let before = bn.running_mean.value().into_data().try_to_vec::<f32>().unwrap_or_default();
        let y = conv_bn_act(&conv, &bn, Activation::Identity, x.clone());
        let reference = batch_norm(8, 90, &device).no_grad();
        assert_eq!(route(&conv, &x), Route::Winograd);
        let burn = reference.forward(conv2d(&conv, x));
        assert_eq!((y - burn).abs().max().into_scalar::<f32>(), 0.0);
        let after =
            bn.running_mean.value_sync().into_data().try_to_vec::<f32>().unwrap_or_default();
        assert_ne!(before, after, "the running mean trains");
    });
}

#[test]
fn pooling_and_upsampling_follow_the_rule() {
    let pool = MaxPool2dConfig::new([3, 3]).with_strides([2, 2]).with_padding(pad(1)).init();
    with_kernels(Kernels::All, || {
        for (name, device, tracked, rule) in cases() {
            let x = operand([2, 3, 11, 9], 29, &device, tracked);
            assert_eq!(pool_route(&pool, &x), rule, "{name}");
            assert_eq!(upsample_route(&x, 2), rule, "{name}");
            let pooled = max_pool2d(&pool, x.clone());
            let upsampled = upsample_nearest(x.clone(), 2);
            assert_placed(&pooled, &device, tracked, name);
            assert_placed(&upsampled, &device, tracked, name);
            assert_eq!(tensor_rel_l2(pooled.clone(), pool.forward(x.clone())), 0.0, "{name}");
            assert_eq!(
                tensor_rel_l2(upsampled.clone(), burn_upsample(x.clone(), 2)),
                0.0,
                "{name}"
            );
            if tracked {
                let grads = (pooled.sum() + upsampled.sum()).backward();
                // Upsampling by 2 sends each pixel's gradient 4 times; pooling adds ≥ 0 more.
                let g = x.grad(&grads).map(|g| g.min().into_scalar::<f32>());
                assert!(g.is_some_and(|g| g >= 4.0), "{name}: {g:?}");
            }
        }
    });
}

#[test]
fn skinning_follows_the_rule() {
    let (n, nj, nv) = (4, 24, 100);
    with_kernels(Kernels::All, || {
        for (name, device, tracked, rule) in cases() {
            // Each operand tracked alone, and none.
            for which in if tracked { vec![0, 1, 2] } else { vec![3] } {
                let a = operand([n, nj, 12], 4, &device, which == 0);
                let w = operand([nj, nv], 5, &device, which == 1);
                let p = operand([n, 3, nv], 6, &device, which == 2);
                assert_eq!(skin_route(&a, &w, &p), rule, "{name} operand {which}");
                match skin(&a, &w, &p) {
                    Ok(ours) => {
                        assert_eq!(rule, Ok(()), "{name}");
                        assert_placed(&ours, &device, false, name);
                        let err = tensor_rel_l2(ours, burn_skin(a, w, p));
                        assert!(err < 1e-6, "{name}: relative L2 {err:e}");
                    }
                    Err(reason) => assert_eq!(Err(reason), rule, "{name}"),
                }
            }
        }
    });
}

#[test]
fn adamw_follows_the_rule() {
    // The optimizer updates a parameter's untracked value; a tracked one keeps burn's
    // operations. Either way the values are burn's and the results on the inputs' device.
    with_kernels(Kernels::All, || {
        for (name, device, tracked, rule) in cases() {
            let p = operand([3, 7], 90, &device, tracked);
            let g = tensor([3, 7], 91, &device);
            let moments =
                AdamWMoments { m: tensor([21], 92, &device), v: tensor([21], 93, &device).abs() };
            assert_eq!(adamw_route(&p, &g, Some(&moments)), rule, "{name}");
            let update = AdamWUpdate::torch_defaults(1e-3, 0.01, 2);
            let AdamWStep { param: ours, moments: mo, .. } =
                adamw(&update, p.clone(), g.clone(), Some(moments.clone()));
            let AdamWStep { param: theirs, moments: mo_ref, .. } =
                adamw_burn(&update, p, g, Some(moments));
            assert_placed(&ours, &device, tracked, name);
            assert_placed(&mo.m, &device, false, name);
            assert_placed(&mo.v, &device, false, name);
            assert_eq!(tensor_rel_l2(ours, theirs), 0.0, "{name}: parameter");
            assert_eq!(tensor_rel_l2(mo.v, mo_ref.v), 0.0, "{name}: v");
        }
    });
}
