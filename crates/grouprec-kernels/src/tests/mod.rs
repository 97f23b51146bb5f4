//! The crate's tests: the kernels on slices ([`numerics`]), against burn's operations under
//! every [`Kernels`] selection ([`equivalence`]), the eligibility rule per kernel
//! ([`eligibility`]), the selection's scoping ([`selection`]) and the scratch release
//! ([`scratch`]). Every test that asserts a route names its selection with [`with_kernels`],
//! so none depends on `GROUPREC_KERNELS` in the environment.

mod eligibility;
mod equivalence;
mod numerics;
mod scratch;
mod selection;

use burn::module::{Param, RunningState};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::TensorData;

use crate::*;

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
fn tensor_rel_l2<const D: usize>(ours: Tensor<D>, reference: Tensor<D>) -> f64 {
    assert_eq!(ours.dims(), reference.dims());
    rel_l2(
        &ours.into_data().try_to_vec::<f32>().unwrap_or_default(),
        &reference.into_data().try_to_vec::<f32>().unwrap_or_default(),
    )
}

/// A 3×3 convolution.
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

fn pad(p: usize) -> PaddingConfig2d {
    PaddingConfig2d::Explicit(p, p, p, p)
}

fn tensor<const D: usize>(dims: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    let n = dims.iter().product();
    Tensor::from_data(TensorData::new(values(n, seed), dims), device)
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

/// burn's skinning (`grouprec_smpl::lbs`'s operations without the host path).
fn burn_skin(affine: Tensor<3>, weights_t: Tensor<2>, v_posed: Tensor<3>) -> Tensor<3> {
    let [n, nj, _] = affine.dims();
    let [_, nv] = weights_t.dims();
    let device = v_posed.device();
    let per_vertex = affine.swap_dims(1, 2).matmul(weights_t.reshape([1, nj, nv]));
    let homogeneous = Tensor::cat(vec![v_posed, Tensor::<3>::ones([n, 1, nv], &device)], 1);
    (per_vertex.reshape([n, 3, 4, nv]) * homogeneous.reshape([n, 1, 4, nv]))
        .sum_dim(2)
        .reshape([n, 3, nv])
}

/// burn's nearest upsampling by `s`.
fn burn_upsample(x: Tensor<4>, s: usize) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    x.reshape([b, c, h, 1, w, 1]).expand([b, c, h, s, w, s]).reshape([b, c, h * s, w * s])
}

const fn disabled(kernels: Kernels) -> Route {
    Route::Burn(Fallback::Disabled(kernels))
}
