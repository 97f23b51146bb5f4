//! Rotation representations: 6D, rotation matrices, quaternions (internal) and axis-angle.
//!
//! 6D and matrix → axis-angle as the heads' decoding uses them; the two Rodrigues variants of
//! the SMPL layer and of SPIN's `batch_rodrigues`.

use burn::prelude::*;

/// `F.normalize`'s epsilon: vectors are divided by `max(‖x‖, 1e-12)`.
const NORMALIZE_EPS: f64 = 1e-12;

/// How six numbers are read as two basis vectors of a rotation matrix.
///
/// The two conventions are not weight-compatible: a checkpoint trained with one gives twisted
/// meshes with the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Rot6dConvention {
    /// PyTorch3D `rotation_6d_to_matrix`: `a1 = d[0..3]`, `a2 = d[3..6]`, result has **rows**
    /// `b1, b2, b3`. Used by the released `relation` checkpoints (2024 code).
    #[default]
    RowsPytorch3d,
    /// SPIN `rot6d_to_rotmat`: the six numbers are a row-major 3×2 matrix whose **columns** are
    /// `a1 = (d0, d2, d4)`, `a2 = (d1, d3, d5)`; result has columns `b1, b2, b3` (2023 code).
    ColumnsSpin,
}

/// `x / max(‖x‖, eps)` along the last axis.
fn normalize(x: Tensor<2>) -> Tensor<2> {
    let norm = x.clone().square().sum_dim(1).sqrt().clamp_min(NORMALIZE_EPS);
    x / norm
}

/// Dot product along the last axis, keeping it: `[n, 3] · [n, 3] → [n, 1]`.
fn dot(a: Tensor<2>, b: Tensor<2>) -> Tensor<2> {
    (a * b).sum_dim(1)
}

/// 6D rotation representation → rotation matrix by Gram–Schmidt.
///
/// # Shapes
/// - `d6`: `[n, 6]`
/// - returns `[n, 3, 3]`
pub fn rot6d_to_matrix(d6: Tensor<2>, convention: Rot6dConvention) -> Tensor<3> {
    let [n, _] = d6.dims();
    let (a1, a2) = match convention {
        Rot6dConvention::RowsPytorch3d => {
            (d6.clone().narrow(1, 0, 3), d6.narrow(1, 3, 3)) // [n, 3] each
        }
        Rot6dConvention::ColumnsSpin => {
            let m = d6.reshape([n, 3, 2]);
            (m.clone().narrow(2, 0, 1).reshape([n, 3]), m.narrow(2, 1, 1).reshape([n, 3]))
        }
    };
    let b1 = normalize(a1);
    let b2 = normalize(a2.clone() - b1.clone() * dot(b1.clone(), a2));
    let b3 = b1.clone().cross(b2.clone(), 1);
    match convention {
        Rot6dConvention::RowsPytorch3d => Tensor::stack(vec![b1, b2, b3], 1), // rows
        Rot6dConvention::ColumnsSpin => Tensor::stack(vec![b1, b2, b3], 2),   // columns
    }
}

/// Rotation matrix → axis-angle through a quaternion, PyTorch3D's `matrix_to_axis_angle`.
///
/// The quaternion is chosen among four candidates by the largest `|q_k|` (first maximum on
/// ties), each divided by `2·max(q_k, 0.1)`; its sign is **not** standardised, so angles in
/// `(π, 2π)` occur exactly as in the official `pred_pose`. Small angles (< 1e-6) use the Taylor
/// expansion `sin(θ/2)/θ ≈ 1/2 − θ²/48`.
///
/// # Shapes
/// - `m`: `[n, 3, 3]`
/// - returns `[n, 3]`
pub fn matrix_to_axis_angle(m: Tensor<3>) -> Tensor<2> {
    let [n, _, _] = m.dims();
    let e = |i: usize, j: usize| m.clone().slice([0..n, i..i + 1, j..j + 1]).reshape([n, 1]);
    let (m00, m01, m02) = (e(0, 0), e(0, 1), e(0, 2));
    let (m10, m11, m12) = (e(1, 0), e(1, 1), e(1, 2));
    let (m20, m21, m22) = (e(2, 0), e(2, 1), e(2, 2));

    // q_abs = sqrt⁺([1+m00+m11+m22, 1+m00−m11−m22, 1−m00+m11−m22, 1−m00−m11+m22])  [n, 4]
    let diag = Tensor::cat(
        vec![
            m00.clone() + m11.clone() + m22.clone(),
            m00.clone() - m11.clone() - m22.clone(),
            m11.clone() - m00.clone() - m22.clone(),
            m22.clone() - m00.clone() - m11.clone(),
        ],
        1,
    ) + 1.0;
    let positive = diag.clone().greater_elem(0.0);
    // Square root of the positive part; the masked branch keeps gradients finite at 0.
    let q_abs = diag
        .clone()
        .mask_fill(positive.clone().bool_not(), 1.0)
        .sqrt()
        .mask_fill(positive.bool_not(), 0.0);

    let q = |k: usize| q_abs.clone().narrow(1, k, 1).square();
    let row = |cols: [Tensor<2>; 4]| Tensor::cat(cols.to_vec(), 1); // [n, 4]
    let candidates = Tensor::stack(
        vec![
            row([
                q(0),
                m21.clone() - m12.clone(),
                m02.clone() - m20.clone(),
                m10.clone() - m01.clone(),
            ]),
            row([
                m21.clone() - m12.clone(),
                q(1),
                m10.clone() + m01.clone(),
                m02.clone() + m20.clone(),
            ]),
            row([
                m02.clone() - m20.clone(),
                m10.clone() + m01.clone(),
                q(2),
                m12.clone() + m21.clone(),
            ]),
            row([m10 - m01, m20 + m02, m21 + m12, q(3)]),
        ],
        1,
    ); // [n, 4 candidates, 4]
    let denom = q_abs.clone().clamp_min(0.1).mul_scalar(2.0).reshape([n, 4, 1]);
    let candidates = candidates / denom;
    let best = q_abs.argmax(1).reshape([n, 1, 1]).repeat_dim(2, 4); // [n, 1, 4]
    let quat = candidates.gather(1, best).reshape([n, 4]); // (w, x, y, z)
    quaternion_to_axis_angle(quat)
}

/// Quaternion `(w, x, y, z)` → axis-angle, PyTorch3D `quaternion_to_axis_angle`.
fn quaternion_to_axis_angle(quat: Tensor<2>) -> Tensor<2> {
    let w = quat.clone().narrow(1, 0, 1);
    let xyz = quat.narrow(1, 1, 3);
    let norms = xyz.clone().square().sum_dim(1).sqrt(); // [n, 1]
    let half = norms.atan2(w);
    let angles = half.clone() * 2.0;
    let small = angles.clone().abs().lower_elem(1e-6);
    let taylor = (angles.clone().square() / -48.0) + 0.5;
    // Replace the small angles before dividing so neither branch produces NaN.
    let safe_angles = angles.mask_fill(small.clone(), 1.0);
    let ratio = (half.sin() / safe_angles).mask_where(small, taylor);
    xyz / ratio
}

/// Axis-angle → rotation matrix, SPIN's `batch_rodrigues` (the ground-truth rotations of the
/// official `SMPL_Loss`).
///
/// `θ = ‖r + 1e-8‖` (the 1e-8 added to every component), `q = (cos θ/2, sin θ/2 · r/θ)`, then
/// the normalised quaternion's matrix.
///
/// # Shapes
/// - `axis_angle`: `[n, 3]`
/// - returns `[n, 3, 3]`
pub fn axis_angle_to_matrix_spin(axis_angle: Tensor<2>) -> Tensor<3> {
    let [n, _] = axis_angle.dims();
    let angle = (axis_angle.clone() + 1e-8).square().sum_dim(1).sqrt(); // [n, 1]
    let axis = axis_angle / angle.clone();
    let half = angle * 0.5;
    let quat = Tensor::cat(vec![half.clone().cos(), half.sin() * axis], 1); // [n, 4]
    let quat = quat.clone() / quat.square().sum_dim(1).sqrt();
    let c = |k: usize| quat.clone().narrow(1, k, 1);
    let (w, x, y, z) = (c(0), c(1), c(2), c(3));
    let (w2, x2, y2, z2) =
        (w.clone().square(), x.clone().square(), y.clone().square(), z.clone().square());
    let (wx, wy, wz) = (w.clone() * x.clone(), w.clone() * y.clone(), w * z.clone());
    let (xy, xz, yz) = (x.clone() * y.clone(), x * z.clone(), y * z);
    Tensor::cat(
        vec![
            w2.clone() + x2.clone() - y2.clone() - z2.clone(),
            xy.clone() * 2.0 - wz.clone() * 2.0,
            wy.clone() * 2.0 + xz.clone() * 2.0,
            wz * 2.0 + xy * 2.0,
            w2.clone() - x2.clone() + y2.clone() - z2.clone(),
            yz.clone() * 2.0 - wx.clone() * 2.0,
            xz * 2.0 - wy * 2.0,
            wx * 2.0 + yz * 2.0,
            w2 - x2 - y2 + z2,
        ],
        1,
    )
    .reshape([n, 3, 3])
}

/// Axis-angle → rotation matrix, the Rodrigues formula of the official SMPL layer.
///
/// `R = cos θ·I + (1 − cos θ)·r̂r̂ᵀ + sin θ·[r̂]×` with `r̂ = r/θ` and `θ = ‖r + ε‖`. The
/// official layer draws `ε ~ N(0, 1e-8²)` on every call; here `ε = 1e-8` on every component,
/// deterministic, which changes results by ~1e-8 and keeps `θ > 0` for a zero rotation.
///
/// # Shapes
/// - `axis_angle`: `[n, 3]`
/// - returns `[n, 3, 3]`
pub fn axis_angle_to_matrix_smpl(axis_angle: Tensor<2>) -> Tensor<3> {
    let [n, _] = axis_angle.dims();
    let device = axis_angle.device();
    let theta = (axis_angle.clone() + 1e-8).square().sum_dim(1).sqrt(); // [n, 1]
    let r_hat = axis_angle / theta.clone(); // [n, 3]
    let c = |k: usize| r_hat.clone().narrow(1, k, 1);
    let (x, y, z) = (c(0), c(1), c(2));
    let zero = Tensor::<2>::zeros([n, 1], &device);
    let skew = Tensor::cat(
        vec![zero.clone(), -z.clone(), y.clone(), z, zero.clone(), -x.clone(), -y, x, zero],
        1,
    )
    .reshape([n, 3, 3]);
    // Outer product by broadcasting (a batch of 3×1·1×3 matmuls is far slower on the CPU).
    let outer = r_hat.clone().reshape([n, 3, 1]) * r_hat.reshape([n, 1, 3]); // [n, 3, 3]
    let eye = Tensor::<2>::eye(3, &device).reshape([1, 3, 3]);
    let cos = theta.clone().cos().reshape([n, 1, 1]);
    let sin = theta.sin().reshape([n, 1, 1]);
    eye * cos.clone() + outer * (cos.neg() + 1.0) + skew * sin
}
