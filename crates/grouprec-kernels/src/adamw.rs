//! One parameter's AdamW update in a single pass over its values, in place.
//!
//! burn's version (the caller's fallback, [`adamw_burn`]) is fifteen elementwise operations,
//! each a pass over the parameter on one thread (burn-flex's scalar operations do not split
//! work), so a step over ResNet-18 and the relation head (12.8 M parameters) read and wrote
//! 0.8 GB and took 22 % of an end-to-end training step. Here each value of the parameter,
//! its gradient and both moments is read once and written back in place, across the rayon
//! pool. Both compute, in f32 and in this order (PyTorch's `torch.optim.AdamW`):
//!
//! ```text
//! g ← g · clip                                  (when clip ≠ 1)
//! m ← m + (g − m) · (1 − β₁)                    (exp_avg.lerp_(grad, 1 − β₁))
//! v ← v · β₂ + g² · (1 − β₂)                    (exp_avg_sq.mul_(β₂).addcmul_(grad, grad, 1 − β₂))
//! p ← p · (1 − lr · wd)
//! p ← p − m / (√v / √(1 − β₂ᵗ) + ε) · (lr / (1 − β₁ᵗ))
//! ```
//!
//! so the two agree bit for bit (test `adamw_matches_burns_operations_bit_for_bit`). The
//! update also returns the gradient's `Σ g²`, summed from cache after each chunk's update, so
//! the global norm costs no pass of its own; [`sum_of_squares`] is that sum alone, for
//! clipping, which needs the norm before the update.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::prelude::*;
use burn::tensor::TensorData;
use rayon::prelude::*;

use crate::host::HostData;
use crate::select::{Fallback, Kernels, Operand, host_eligible, kernels};

/// Values per rayon task: 16 Ki f32 of each of the four operands (256 KiB) is enough work
/// to hide a task's hand-off, spreads a large layer over every thread, and stays in L2 for
/// the gradient's norm read after the update.
const CHUNK: usize = 1 << 14;

/// Running sums of [`sum_of_squares`]: two AVX-512 registers of f64.
const LANES: usize = 16;

/// The scalars of one AdamW update of one parameter (both paths round them to f32, as burn's
/// scalar operations do).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamWUpdate {
    /// The gradient clipping factor (1 = the gradient as it is, and no multiply).
    pub clip: f64,
    /// β₁.
    pub beta_1: f64,
    /// β₂.
    pub beta_2: f64,
    /// ε, added after the bias-corrected root.
    pub epsilon: f64,
    /// This step's learning rate.
    pub lr: f64,
    /// This step's weight decay.
    pub weight_decay: f64,
    /// The parameter's step count `t` (1 at its first update).
    pub step: u64,
}

/// The f32 scalars both paths apply.
#[derive(Debug, Clone, Copy)]
struct Scalars {
    clip: Option<f32>,
    one_minus_beta_1: f32,
    beta_2: f32,
    one_minus_beta_2: f32,
    decay: f32,
    bias_root: f32,
    epsilon: f32,
    step_size: f32,
}

impl AdamWUpdate {
    /// An update with PyTorch's default betas (0.9, 0.999) and ε (1e-8), without clipping.
    pub fn torch_defaults(lr: f64, weight_decay: f64, step: u64) -> Self {
        Self { clip: 1.0, beta_1: 0.9, beta_2: 0.999, epsilon: 1e-8, lr, weight_decay, step }
    }

    fn scalars(&self) -> Scalars {
        let t = i32::try_from(self.step).unwrap_or(i32::MAX);
        let bc1 = 1.0 - self.beta_1.powi(t);
        let bc2 = 1.0 - self.beta_2.powi(t);
        Scalars {
            clip: (self.clip != 1.0).then_some(self.clip as f32),
            one_minus_beta_1: (1.0 - self.beta_1) as f32,
            beta_2: self.beta_2 as f32,
            one_minus_beta_2: (1.0 - self.beta_2) as f32,
            decay: (1.0 - self.lr * self.weight_decay) as f32,
            bias_root: bc2.sqrt() as f32,
            epsilon: self.epsilon as f32,
            step_size: (self.lr / bc1) as f32,
        }
    }
}

/// The update over slices of equal length: `param`, `m` and `v` rewritten in place. Returns
/// `Σ g²` of the gradient as given (before clipping), in f64: the gradient's squared norm,
/// read in the same pass.
///
/// Panics when the lengths differ (the tensor entry points check them first).
pub fn adamw_slices(
    update: &AdamWUpdate,
    param: &mut [f32],
    grad: &[f32],
    m: &mut [f32],
    v: &mut [f32],
) -> f64 {
    check_lengths(param.len(), grad, m, v);
    let s = update.scalars();
    param
        .par_chunks_mut(CHUNK)
        .zip(grad.par_chunks(CHUNK))
        .zip(m.par_chunks_mut(CHUNK))
        .zip(v.par_chunks_mut(CHUNK))
        .map(|(((p, g), m), v)| {
            for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *p = element(&s, *p, g, m, v);
            }
            // The chunk's gradient is still in cache: its norm costs no second trip to memory.
            squares(g)
        })
        .sum()
}

/// [`adamw_slices`] with the updated parameter written to `out` (the parameter's buffer
/// shared with another tensor, which must keep its values); `m` and `v` in place.
///
/// Panics when the lengths differ.
pub fn adamw_slices_into(
    update: &AdamWUpdate,
    param: &[f32],
    out: &mut [f32],
    grad: &[f32],
    m: &mut [f32],
    v: &mut [f32],
) -> f64 {
    check_lengths(param.len(), grad, m, v);
    assert_eq!(out.len(), param.len(), "adamw_slices_into: output length");
    let s = update.scalars();
    out.par_chunks_mut(CHUNK)
        .zip(param.par_chunks(CHUNK))
        .zip(grad.par_chunks(CHUNK))
        .zip(m.par_chunks_mut(CHUNK))
        .zip(v.par_chunks_mut(CHUNK))
        .map(|((((o, p), g), m), v)| {
            for ((((o, &p), &g), m), v) in
                o.iter_mut().zip(p).zip(g).zip(m.iter_mut()).zip(v.iter_mut())
            {
                *o = element(&s, p, g, m, v);
            }
            squares(g)
        })
        .sum()
}

fn check_lengths(n: usize, grad: &[f32], m: &[f32], v: &[f32]) {
    assert!(
        grad.len() == n && m.len() == n && v.len() == n,
        "adamw: {n} values but grad {}, m {}, v {}",
        grad.len(),
        m.len(),
        v.len()
    );
}

/// One value's update (the module docs' formula, in its order); returns the new parameter.
#[inline(always)]
fn element(s: &Scalars, p: f32, g: f32, m: &mut f32, v: &mut f32) -> f32 {
    let g = match s.clip {
        Some(c) => g * c,
        None => g,
    };
    *m += (g - *m) * s.one_minus_beta_1;
    *v = *v * s.beta_2 + g * g * s.one_minus_beta_2;
    let decayed = p * s.decay;
    let denom = v.sqrt() / s.bias_root + s.epsilon;
    decayed - *m / denom * s.step_size
}

/// A parameter's AdamW moments: `m` and `v`, flat, on the parameter's device.
#[derive(Debug, Clone)]
pub struct AdamWMoments {
    /// First moment, `[numel]`.
    pub m: Tensor<1>,
    /// Second moment, `[numel]`.
    pub v: Tensor<1>,
}

/// Whether [`adamw`] updates on the host: float32 burn-flex tensors not tracked by autodiff,
/// host kernels on, and moments of the parameter's length.
pub fn adamw_route<const D: usize>(
    param: &Tensor<D>,
    grad: &Tensor<D>,
    moments: Option<&AdamWMoments>,
) -> Result<(), Fallback> {
    let kernels = kernels();
    if kernels == Kernels::BurnOnly {
        return Err(Fallback::Disabled(kernels));
    }
    let numel = param.shape().num_elements();
    if grad.dims() != param.dims()
        || moments.is_some_and(|mo| mo.m.dims() != [numel] || mo.v.dims() != [numel])
    {
        return Err(Fallback::Shape);
    }
    let mut operands = vec![Operand::of(param), Operand::of(grad)];
    if let Some(mo) = moments {
        operands.extend([Operand::of(&mo.m), Operand::of(&mo.v)]);
    }
    host_eligible(kernels, &operands)
}

/// What one [`adamw`] update gives back.
#[derive(Debug, Clone)]
pub struct AdamWStep<const D: usize> {
    /// The updated parameter.
    pub param: Tensor<D>,
    /// Its updated moments.
    pub moments: AdamWMoments,
    /// `Σ g²` of the gradient as given (before clipping): its squared L2 norm, in f64.
    pub grad_sum_sq: f64,
}

/// One AdamW update of `param` (an untracked tensor: a parameter's `inner()` value) with
/// `grad` and its `moments` (`None` at the parameter's first update: zero moments). On the
/// host in place where [`adamw_route`] allows, the gradient's norm read in the same pass;
/// else [`adamw_burn`]; the two agree bit for bit on the update.
///
/// # Shapes
/// - `param`, `grad`: any shape, the same
/// - moments: `[numel]` each
pub fn adamw<const D: usize>(
    update: &AdamWUpdate,
    param: Tensor<D>,
    grad: Tensor<D>,
    moments: Option<AdamWMoments>,
) -> AdamWStep<D> {
    if adamw_route(&param, &grad, moments.as_ref()).is_err() {
        return adamw_burn(update, param, grad, moments);
    }
    let dims = param.dims();
    let numel = param.shape().num_elements();
    let device = param.device();
    let (m, v) = match moments {
        Some(AdamWMoments { m, v }) => (m, v),
        None => (Tensor::zeros([numel], &device), Tensor::zeros([numel], &device)),
    };
    // Tensors on the autodiff device (untracked, as the route requires) are updated on
    // their inner burn-flex values and handed back on the device they came on.
    let autodiff = [param.is_autodiff(), m.is_autodiff(), v.is_autodiff()];
    let mut p = flex(param.reshape([numel]));
    let mut g = flex(grad.reshape([numel]));
    let (mut m, mut v) = (flex(m), flex(v));
    // A parameter whose buffer another tensor shares (the trainer's own handle on the
    // module it steps) is written to a fresh buffer: that other tensor keeps its values, at
    // one pass instead of a copy and a pass. Moments are the optimizer's alone; were one
    // shared after all, `storage_mut` would copy it first.
    let g = values(&mut g, numel);
    let (mv, vv) = (values_mut(&mut m, numel), values_mut(&mut v, numel));
    let grad_sum_sq = if p.is_unique() {
        adamw_slices(update, values_mut(&mut p, numel), g, mv, vv)
    } else {
        let mut out = vec![0.0f32; numel];
        let sum_sq = adamw_slices_into(update, values(&mut p, numel), &mut out, g, mv, vv);
        p = FlexTensor::from_data(TensorData::new(out, [numel]));
        sum_sq
    };
    let back = |t: FlexTensor, autodiff: bool| {
        let t = Tensor::<1>::from_primitive::<Flex>(t);
        if autodiff { Tensor::from_inner(t) } else { t }
    };
    let p = back(p, autodiff[0]).reshape(dims);
    let (m, v) = (back(m, autodiff[1]), back(v, autodiff[2]));
    AdamWStep { param: p, moments: AdamWMoments { m, v }, grad_sum_sq }
}

/// burn's operations for the same update, on any device (the norm: [`sum_of_squares`]).
pub fn adamw_burn<const D: usize>(
    update: &AdamWUpdate,
    param: Tensor<D>,
    grad: Tensor<D>,
    moments: Option<AdamWMoments>,
) -> AdamWStep<D> {
    let grad_sum_sq = sum_of_squares(&grad);
    let s = update.scalars();
    let dims = param.dims();
    let numel = param.shape().num_elements();
    let device = param.device();
    let p = param.reshape([numel]);
    let mut g = grad.reshape([numel]);
    if let Some(c) = s.clip {
        g = g.mul_scalar(c);
    }
    let (m, v) = match moments {
        Some(AdamWMoments { m, v }) => (m, v),
        None => (Tensor::zeros([numel], &device), Tensor::zeros([numel], &device)),
    };
    let m = m.clone().add((g.clone() - m).mul_scalar(s.one_minus_beta_1));
    let v = v.mul_scalar(s.beta_2).add(g.square().mul_scalar(s.one_minus_beta_2));
    let p = p.mul_scalar(s.decay);
    let denom = v.clone().sqrt().div_scalar(s.bias_root).add_scalar(s.epsilon);
    let p = p - m.clone().div(denom).mul_scalar(s.step_size);
    AdamWStep { param: p.reshape(dims), moments: AdamWMoments { m, v }, grad_sum_sq }
}

/// `Σ x²` over a tensor's values (a gradient's squared L2 norm, for the global norm that
/// clipping and the logs read): on the host in f64 over the rayon pool where the tensor is an
/// untracked float32 burn-flex one, else burn's `square().sum()` in the tensor's float type.
/// burn's version materialises the squares, a second pass, on one thread.
pub fn sum_of_squares<const D: usize>(tensor: &Tensor<D>) -> f64 {
    let burn = || f64::from(tensor.clone().square().sum().into_scalar::<f32>());
    if host_eligible(kernels(), &[Operand::of(tensor)]).is_err() {
        return burn();
    }
    let data = HostData::of(tensor);
    let Some(values) = data.as_f32() else {
        return burn();
    };
    values.par_chunks(CHUNK).map(squares).sum()
}

/// `Σ x²` of a chunk in f64, over [`LANES`] running sums (one sum would wait on its own
/// previous addition at every value; independent ones vectorise).
fn squares(values: &[f32]) -> f64 {
    let mut sums = [0.0f64; LANES];
    let mut lanes = values.chunks_exact(LANES);
    for block in &mut lanes {
        for (s, &x) in sums.iter_mut().zip(block) {
            *s += f64::from(x) * f64::from(x);
        }
    }
    let tail: f64 = lanes.remainder().iter().map(|&x| f64::from(x) * f64::from(x)).sum();
    sums.iter().sum::<f64>() + tail
}

/// The burn-flex primitive of a tensor [`adamw_route`] accepted.
fn flex(t: Tensor<1>) -> FlexTensor {
    t.inner()
        .try_into_primitive::<Flex>()
        .expect("adamw_route accepted only float32 tensors that live on burn-flex")
}

/// The `numel` values of a flat tensor: made contiguous from offset 0 first where it is a
/// strided view.
fn values(t: &mut FlexTensor, numel: usize) -> &[f32] {
    if t.layout().contiguous_offsets() != Some((0, numel)) {
        *t = t.to_contiguous();
    }
    &t.storage::<f32>()[..numel]
}

/// The `numel` values of a flat tensor, writable: made contiguous from offset 0 first where it
/// is a strided view.
fn values_mut(t: &mut FlexTensor, numel: usize) -> &mut [f32] {
    if t.layout().contiguous_offsets() != Some((0, numel)) {
        *t = t.to_contiguous();
    }
    &mut t.storage_mut::<f32>()[..numel]
}
