//! The crowd constraint in both forms: the released code's `Plane_Loss` and the paper's
//! Eq. 12–13.
//!
//! Both follow one scheme: per person k an up direction `l_k` (ankle midpoint → head top, unit
//! length) and a root `r_k`; per image the people's mean direction `l̄`; `d_k = r_k · l̄`; the
//! image's term is the unbiased standard deviation of its `d_k` (0 with at most one person); the
//! loss is the sum over images divided by **all** images `B`. People of the same image standing
//! on one ground plane perpendicular to `l̄` have equal `d_k`, hence a zero term.
//!
//! Persons are the rows of `pred_joints`: the valid people of `valid` `[B, N]` in row-major
//! order, so image b owns the `m_b = Σ_j valid[b, j]` consecutive rows after those of images
//! `0..b` (a valid entry is one ≥ 1, the official `valid.to(int8)`). Everything is computed on the
//! device through a `[B, n]` membership matrix ([`image_membership`]), so the loss needs no
//! host round trip and stays differentiable. A zero standard deviation (m ≤ 1, or exactly equal
//! `d_k`) is 0 with a zero gradient, where PyTorch's `std` backward would give NaN.

use burn::prelude::*;
use grouprec_smpl::joints::halpe;

use crate::mask::{safe_norm, zero};

/// Which person row belongs to which image: `[B, n]`, 1 where row k is one of image b's valid
/// people (see the module doc), else 0. Rows past `Σ valid` belong to no image.
///
/// # Shapes
/// - `valid`: `[B, N]` 0/1
/// - returns `[B, n]`
pub fn image_membership(valid: Tensor<2>, n: usize) -> Tensor<2> {
    let [b, _] = valid.dims();
    let device = valid.device();
    let counts = valid.greater_equal_elem(1.0).float().sum_dim(1); // [B, 1]
    let ends = counts.clone().cumsum(0);
    let starts = ends.clone() - counts;
    let k = Tensor::<1, Int>::arange(0..n as i64, &device).float().reshape([1, n]).expand([b, n]);
    let after_start = k.clone().greater_equal(starts.expand([b, n])).float();
    let before_end = k.lower(ends.expand([b, n])).float();
    after_start * before_end
}

/// Per person: unit up vector `l_k` (ankles' midpoint → head top) and hip midpoint, both `[n, 3]`.
pub(crate) fn up_and_hips(joints: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
    let [n, _, _] = joints.dims();
    let joint = |i: usize| joints.clone().narrow(1, i, 1).reshape([n, 3]);
    let bottom = (joint(halpe::LEFT_ANKLE) + joint(halpe::RIGHT_ANKLE)) / 2.0;
    let axis = joint(halpe::HEAD_TOP) - bottom;
    let up = axis.clone() / safe_norm(axis);
    let hips = (joint(halpe::LEFT_HIP) + joint(halpe::RIGHT_HIP)) / 2.0;
    (up, hips)
}

/// Σ_b std_b / B for `d[b, k] = roots_k · directions_b`, the std unbiased over image b's rows.
pub(crate) fn mean_image_std(
    membership: Tensor<2>,
    roots: Tensor<2>,
    directions: Tensor<2>,
) -> Tensor<1> {
    let [b, _] = membership.dims();
    let counts = membership.clone().sum_dim(1); // [B, 1]
    let d = directions.matmul(roots.transpose()); // [B, n]
    let mean = (membership.clone() * d.clone()).sum_dim(1) / counts.clone().clamp_min(1.0);
    let var = (membership * (d - mean).square()).sum_dim(1) / (counts.clone() - 1.0).clamp_min(1.0);
    let degenerate = counts.lower_equal_elem(1.0).bool_or(var.clone().lower_equal_elem(0.0));
    let std = var.mask_fill(degenerate.clone(), 1.0).sqrt().mask_fill(degenerate, 0.0); // [B, 1]
    std.sum() / b as f64
}

/// `plane_loss` (the official `Plane_Loss`, internal weight 1): the crowd constraint on the
/// **translation-free** predicted joints, root = hip midpoint (Halpe 11, 12), `l̄` = the plain
/// mean of the people's unit up vectors, **not renormalised** — exactly the released code, which
/// therefore never constrains the translations (the paper's form on camera-frame roots is
/// [`crowd_loss_paper`]).
///
/// # Shapes
/// - `pred_joints`: `[n, 26, 3]` Halpe joints without translation, `n = Σ valid`
/// - `valid`: `[B, N]` 0/1
/// - returns `[1]`
pub fn crowd_loss_code(pred_joints: Tensor<3>, valid: Tensor<2>) -> Tensor<1> {
    let [n, _, _] = pred_joints.dims();
    if n == 0 || valid.dims()[0] == 0 {
        return zero(&pred_joints.device());
    }
    let membership = image_membership(valid, n);
    let (up, hips) = up_and_hips(pred_joints);
    let counts = membership.clone().sum_dim(1).clamp_min(1.0); // [B, 1]
    let mean_up = membership.clone().matmul(up) / counts; // [B, 3]
    mean_image_std(membership, hips, mean_up)
}

/// The paper's crowd constraint (Eq. 12–13, `L_crowd = std(J_root · l)`), on camera-frame
/// absolute roots: root = hip midpoint of `pred_joints + pred_cam_t`, and `l̄` = the people's
/// mean unit up vector **renormalised to unit length** (this project's reading of "the mean
/// direction" `l`, so that `d_k` is a signed distance along the up axis and the term is in metres;
/// the up vectors themselves are translation-invariant). Unbiased std per image, 0 with at most
/// one person, summed over images and divided by `B`.
///
/// # Shapes
/// - `pred_joints`: `[n, 26, 3]` Halpe joints without translation, `n = Σ valid`
/// - `pred_cam_t`: `[n, 3]` camera-frame translations
/// - `valid`: `[B, N]` 0/1
/// - returns `[1]`
pub fn crowd_loss_paper(
    pred_joints: Tensor<3>,
    pred_cam_t: Tensor<2>,
    valid: Tensor<2>,
) -> Tensor<1> {
    let [n, _, _] = pred_joints.dims();
    if n == 0 || valid.dims()[0] == 0 {
        return zero(&pred_joints.device());
    }
    let membership = image_membership(valid, n);
    let (up, hips) = up_and_hips(pred_joints);
    let roots = hips + pred_cam_t;
    let sum_up = membership.clone().matmul(up); // [B, 3]
    let direction = sum_up.clone() / safe_norm(sum_up);
    mean_image_std(membership, roots, direction)
}
