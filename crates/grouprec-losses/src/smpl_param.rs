//! `SMPL_Loss`: rotation-matrix and shape-parameter regression on the persons with SMPL ground
//! truth (paper Eq. 11's `L_smpl`, in the code's rotation-matrix form).

use burn::prelude::*;
use grouprec_geometry::axis_angle_to_matrix_spin;

use crate::mask::{binary, masked_mean, zero};

/// `pose_Loss` before its internal weight (1.0): the MSE between the predicted rotation
/// matrices and SPIN's `batch_rodrigues` of the ground-truth axis-angle pose, averaged over all
/// `24 · 3 · 3` elements of the persons with `has_smpl == 1`; 0 when there are none.
///
/// # Shapes
/// - `pred_rotmat`: `[n, 24, 3, 3]`
/// - `gt_pose`: `[n, 72]` axis-angle (24 joints × 3)
/// - `has_smpl`: `[n]`, 1 where the person has SMPL ground truth
/// - returns `[1]`
pub fn pose_loss(pred_rotmat: Tensor<4>, gt_pose: Tensor<2>, has_smpl: Tensor<1>) -> Tensor<1> {
    let [n, j, _, _] = pred_rotmat.dims();
    if n == 0 {
        return zero(&pred_rotmat.device());
    }
    let gt_rotmat = axis_angle_to_matrix_spin(gt_pose.reshape([n * j, 3])).reshape([n, j, 3, 3]);
    masked_mean((pred_rotmat - gt_rotmat).square(), binary(has_smpl))
}

/// `shape_Loss` before its internal weight (0.001): the MSE of the shape parameters, averaged
/// over the elements of the persons with `has_smpl == 1`; 0 when there are none.
///
/// # Shapes
/// - `pred_betas`, `gt_betas`: `[n, 10]`
/// - `has_smpl`: `[n]`
/// - returns `[1]`
pub fn betas_loss(pred_betas: Tensor<2>, gt_betas: Tensor<2>, has_smpl: Tensor<1>) -> Tensor<1> {
    if pred_betas.dims()[0] == 0 {
        return zero(&pred_betas.device());
    }
    masked_mean((pred_betas - gt_betas).square(), binary(has_smpl))
}
