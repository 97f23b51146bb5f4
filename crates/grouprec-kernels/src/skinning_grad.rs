//! Differentiable host skinning: [`skin_tracked`] records step 6 of linear blend skinning
//! as **one** node of burn's autodiff graph on burn-flex, its forward [`skin_host`] and its
//! backward [`skin_backward_host`], instead of the batched matmul, broadcast product and sum
//! that burn's operations record.
//!
//! Why: in a training step on the CPU those three operations and their backward were a
//! third of the step (the demo: ≈ 22 of 70 ms for 64 bodies of 6,000 vertices, measured by
//! running the step with and without skinning). Their cost is memory, not arithmetic: every
//! one writes or reads a `[n, 12, V]` buffer (18 MB at 64 bodies), forward and backward.
//! The host backward makes one pass over the vertices per body, with the per-joint
//! accumulators in registers and L1, and writes only the two gradients.
//!
//! The gradients, with `T_v = Σ_j w_jv A_j` (3 × 4) and `h_v = [x, y, z, 1]`:
//! - `∂L/∂x_v[k] = Σ_c G_v[c] · T_v[c, k]` for `k < 3`;
//! - `∂L/∂A_j[c, k] = Σ_v w_jv · G_v[c] · h_v[k]`.
//!
//! The skinning weights are the model's constants: no gradient is computed for them, and a
//! tracked weight tensor falls back to burn's operations ([`Fallback::Tracked`]).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::{Autodiff, Flex};
use burn::prelude::*;
use burn::tensor::{DType, TensorData};
use multiversion::multiversion;
use rayon::prelude::*;

use crate::host::HostData;
use crate::select::{Fallback, Kernels, kernels};
use crate::skinning::{ActiveJoints, L, lanes, skin_dims, skin_host};

/// The autodiff backend a training device on burn-flex runs (`Device::flex().autodiff()`,
/// no gradient checkpointing).
type Ad = Autodiff<Flex, NoCheckpointing>;

/// Whether [`skin_tracked`] records the host node for these operands, under the calling
/// thread's [`kernels`] selection: host kernels on, the shapes of [`crate::skin`], `affine`
/// and `v_posed` float32 autodiff tensors on burn-flex (tracked or not), and `weights_t`
/// untracked.
pub fn skin_tracked_route(
    affine: &Tensor<3>,
    weights_t: &Tensor<2>,
    v_posed: &Tensor<3>,
) -> Result<(), Fallback> {
    let kernels = kernels();
    if kernels == Kernels::BurnOnly {
        return Err(Fallback::Disabled(kernels));
    }
    let [n, _, nv] = skin_dims(affine, weights_t, v_posed)?;
    if n == 0 || nv == 0 {
        return Err(Fallback::Shape);
    }
    if weights_t.is_tracked() {
        return Err(Fallback::Tracked);
    }
    if [affine.dtype(), weights_t.dtype(), v_posed.dtype()].iter().any(|d| *d != DType::F32) {
        return Err(Fallback::NotF32);
    }
    // A clone is a reference-count increment; the conversion fails for another backend, a
    // device without autodiff and one with gradient checkpointing.
    let on_flex_autodiff = |t: &Tensor<3>| t.clone().try_into_primitive::<Ad>().is_ok();
    if !on_flex_autodiff(affine)
        || !on_flex_autodiff(v_posed)
        || weights_t.device().inner() != grouprec_device::flex()
    {
        return Err(Fallback::NotFlex);
    }
    Ok(())
}

/// [`crate::skin`]'s product, recorded as one autodiff node whose backward is
/// [`skin_backward_host`], where [`skin_tracked_route`] allows; else the reason, and the caller
/// runs burn's operations.
///
/// # Shapes
/// - `affine`: `[n, J, 12]` rows of each joint's `[R | t]`, row-major
/// - `weights_t`: `[J, V]` skinning weights, transposed (a constant)
/// - `v_posed`: `[n, 3, V]` coordinate-major
/// - returns `[n, 3, V]` coordinate-major, on `v_posed`'s device
pub fn skin_tracked(
    affine: &Tensor<3>,
    weights_t: &Tensor<2>,
    v_posed: &Tensor<3>,
) -> Result<Tensor<3>, Fallback> {
    skin_tracked_route(affine, weights_t, v_posed)?;
    let [n, nj, _] = affine.dims();
    let [_, nv] = weights_t.dims();
    let primitive =
        |t: &Tensor<3>| t.clone().try_into_primitive::<Ad>().map_err(|_| Fallback::NotFlex);
    let (a, p) = (primitive(affine)?, primitive(v_posed)?);
    // The model's own weight buffer where it lives on burn-flex (a reference-count increment;
    // a copy per step otherwise).
    let weights_t = match HostData::of(weights_t) {
        HostData::Flex(flex) => flex,
        HostData::Copied(data) => FlexTensor::from_data(data),
    };
    if weights_t.as_slice::<f32>().is_none() {
        return Err(Fallback::NotF32);
    }
    let state = SkinState {
        affine: contiguous(a.primitive()),
        weights_t,
        v_posed: contiguous(p.primitive()),
        dims: [n, nj, nv],
    };
    let mut out = vec![0.0f32; n * 3 * nv];
    skin_host(state.affine_f32(), state.weights_f32(), state.posed_f32(), [n, nj, nv], &mut out);
    let out = FlexTensor::from_data(TensorData::new(out, [n, 3, nv]));
    let output = match SkinBackward
        .prepare::<NoCheckpointing>([a.node(), p.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(state, out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Ok(Tensor::from_primitive::<Ad>(output))
}

/// A contiguous copy of `t` unless it already is one (a reference-count increment).
fn contiguous(t: &FlexTensor) -> FlexTensor {
    if t.is_contiguous() { t.clone() } else { t.to_contiguous() }
}

/// f32 values of a contiguous burn-flex tensor.
fn f32s(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>().unwrap_or(&[])
}

/// What the backward reads: the forward's operands (contiguous float32 host buffers).
#[derive(Debug, Clone)]
struct SkinState {
    affine: FlexTensor,
    weights_t: FlexTensor,
    v_posed: FlexTensor,
    dims: [usize; 3],
}

impl SkinState {
    fn affine_f32(&self) -> &[f32] {
        f32s(&self.affine)
    }
    fn weights_f32(&self) -> &[f32] {
        f32s(&self.weights_t)
    }
    fn posed_f32(&self) -> &[f32] {
        f32s(&self.v_posed)
    }
}

#[derive(Debug)]
struct SkinBackward;

impl Backward<Flex, 2> for SkinBackward {
    type State = SkinState;

    fn backward(self, ops: Ops<SkinState, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [affine_node, posed_node] = ops.parents;
        let grad = contiguous(&grads.consume::<Flex>(&ops.node));
        let s = ops.state;
        let [n, nj, nv] = s.dims;
        let mut d_affine = vec![0.0f32; n * nj * 12];
        let mut d_posed = vec![0.0f32; n * 3 * nv];
        skin_backward_host(
            s.affine_f32(),
            s.weights_f32(),
            s.posed_f32(),
            f32s(&grad),
            [n, nj, nv],
            &mut d_affine,
            &mut d_posed,
        );
        if let Some(node) = affine_node {
            grads.register::<Flex>(
                node.id,
                FlexTensor::from_data(TensorData::new(d_affine, [n, nj, 12])),
            );
        }
        if let Some(node) = posed_node {
            grads.register::<Flex>(
                node.id,
                FlexTensor::from_data(TensorData::new(d_posed, [n, 3, nv])),
            );
        }
    }
}

/// The gradients of [`skin_host`]'s output for its upstream gradient `grad` (`[n, 3, V]`):
/// `d_affine` (`[n, J, 12]`) and `d_posed` (`[n, 3, V]`), bodies split over the rayon pool.
///
/// # Panics
/// When a slice's length disagrees with `[n, nj, nv]` (a caller bug).
pub fn skin_backward_host(
    affine: &[f32],
    weights_t: &[f32],
    v_posed: &[f32],
    grad: &[f32],
    [n, nj, nv]: [usize; 3],
    d_affine: &mut [f32],
    d_posed: &mut [f32],
) {
    assert_eq!(affine.len(), n * nj * 12, "skin_backward_host: affine length");
    assert_eq!(weights_t.len(), nj * nv, "skin_backward_host: weights length");
    assert_eq!(v_posed.len(), n * 3 * nv, "skin_backward_host: v_posed length");
    assert_eq!(grad.len(), n * 3 * nv, "skin_backward_host: grad length");
    assert_eq!(d_affine.len(), n * nj * 12, "skin_backward_host: d_affine length");
    assert_eq!(d_posed.len(), n * 3 * nv, "skin_backward_host: d_posed length");
    if n == 0 || nv == 0 {
        return;
    }
    let active = ActiveJoints::of(weights_t, nj, nv);
    d_affine.par_chunks_mut(nj * 12).zip(d_posed.par_chunks_mut(3 * nv)).enumerate().for_each(
        |(b, (da, dp))| {
            backward_body(
                &affine[b * nj * 12..][..nj * 12],
                weights_t,
                &active,
                &v_posed[b * 3 * nv..][..3 * nv],
                &grad[b * 3 * nv..][..3 * nv],
                [nj, nv],
                (da, dp),
            )
        },
    );
}

/// One body: a pass over its vertices, 8 at a time.
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn backward_body(
    a_b: &[f32],
    weights_t: &[f32],
    active: &ActiveJoints,
    posed: &[f32],
    grad: &[f32],
    [nj, nv]: [usize; 2],
    (d_affine, d_posed): (&mut [f32], &mut [f32]),
) {
    // acc[j * 12 + e][l]: lane l's share of ∂L/∂A_j entry e.
    let mut acc = vec![[0.0f32; L]; nj * 12];
    for v in (0..nv).step_by(L) {
        let nl = L.min(nv - v);
        let mut t = [[0.0f32; L]; 12];
        // Sparse weights, as in the forward: a joint that moves none of these vertices adds
        // nothing to either gradient.
        let joints = active.at(v);
        for &j in joints {
            let w = lanes(&weights_t[j * nv + v..][..nl]);
            for (e, t_e) in t.iter_mut().enumerate() {
                let a = a_b[j * 12 + e];
                for l in 0..L {
                    t_e[l] += a * w[l];
                }
            }
        }
        let h = [
            lanes(&posed[v..][..nl]),
            lanes(&posed[nv + v..][..nl]),
            lanes(&posed[2 * nv + v..][..nl]),
        ];
        let g = [
            lanes(&grad[v..][..nl]),
            lanes(&grad[nv + v..][..nl]),
            lanes(&grad[2 * nv + v..][..nl]),
        ];
        for k in 0..3 {
            let mut r = [0.0f32; L];
            for l in 0..L {
                r[l] = g[0][l] * t[k][l] + g[1][l] * t[4 + k][l] + g[2][l] * t[8 + k][l];
            }
            d_posed[k * nv + v..][..nl].copy_from_slice(&r[..nl]);
        }
        // gh[4c + k] = G[c] · h[k] (h[3] = 1); lanes past the last vertex hold zeros.
        let mut gh = [[0.0f32; L]; 12];
        for c in 0..3 {
            for k in 0..3 {
                for l in 0..L {
                    gh[4 * c + k][l] = g[c][l] * h[k][l];
                }
            }
            gh[4 * c + 3] = g[c];
        }
        for &j in joints {
            let w = lanes(&weights_t[j * nv + v..][..nl]);
            for (e, gh_e) in gh.iter().enumerate() {
                let acc_e = &mut acc[j * 12 + e];
                for l in 0..L {
                    acc_e[l] += w[l] * gh_e[l];
                }
            }
        }
    }
    for (d, a) in d_affine.iter_mut().zip(&acc) {
        *d = a.iter().sum();
    }
}
