//! `Joint_Loss` and `Joint_abs_Loss`: confidence-weighted 3D joint errors on the 14 LSP joints
//! (paper Eq. 9's `L_joint` is the centred one).

use burn::prelude::*;

use crate::mask::{binary, halpe_to_lsp, masked_mean, zero};

/// `joint_loss` before its internal weight (5): both skeletons are centred on their own pelvis
/// (the midpoint of LSP 2 and 3 = Halpe 12 and 11, computed separately for prediction and
/// ground truth), then the mean over `[n, 14, 3]` of `conf · (pred − gt)²` for the persons with
/// `has_3d == 1`; 0 when there are none.
///
/// # Shapes
/// - `pred_joints`: `[n, 26, 3]` Halpe joints
/// - `gt_joints`: `[n, 26, 4]` (x, y, z, confidence)
/// - `has_3d`: `[n]`
/// - returns `[1]`
pub fn joint_3d_loss(pred_joints: Tensor<3>, gt_joints: Tensor<3>, has_3d: Tensor<1>) -> Tensor<1> {
    if pred_joints.dims()[0] == 0 {
        return zero(&pred_joints.device());
    }
    let centre = |j: Tensor<3>| {
        let pelvis = (j.clone().narrow(1, 2, 1) + j.clone().narrow(1, 3, 1)) / 2.0;
        j - pelvis
    };
    let pred = centre(halpe_to_lsp(pred_joints));
    let gt = halpe_to_lsp(gt_joints);
    let conf = gt.clone().narrow(2, 3, 1);
    let gt = centre(gt.narrow(2, 0, 3));
    masked_mean(conf * (pred - gt).square(), binary(has_3d))
}

/// `joint_abs_loss` before its internal weight (0.5): like [`joint_3d_loss`] without pelvis
/// centring, on `pred_joints + pred_cam_t` against `gt_joints + gt_cam_t` (`gt_cam_t = None`:
/// zero, the ground-truth joints already being in the camera frame, as in the golden).
///
/// Checked against `losses_golden.safetensors`: the official `0.5 · mean(conf · (Δ)²)` over
/// `[n, 14, 3]` reproduces `loss.joint_abs_loss` (a plain mean would be twice it).
///
/// # Shapes
/// - `pred_joints`: `[n, 26, 3]`, `pred_cam_t`: `[n, 3]`
/// - `gt_joints`: `[n, 26, 4]`, `gt_cam_t`: `[n, 3]`
/// - `has_3d`: `[n]`
/// - returns `[1]`
pub fn joint_abs_loss(
    pred_joints: Tensor<3>,
    pred_cam_t: Tensor<2>,
    gt_joints: Tensor<3>,
    gt_cam_t: Option<Tensor<2>>,
    has_3d: Tensor<1>,
) -> Tensor<1> {
    let [n, _, _] = pred_joints.dims();
    if n == 0 {
        return zero(&pred_joints.device());
    }
    let pred = halpe_to_lsp(pred_joints) + pred_cam_t.reshape([n, 1, 3]);
    let gt = halpe_to_lsp(gt_joints);
    let conf = gt.clone().narrow(2, 3, 1);
    let mut gt = gt.narrow(2, 0, 3);
    if let Some(t) = gt_cam_t {
        gt = gt + t.reshape([n, 1, 3]);
    }
    masked_mean(conf * (pred - gt).square(), binary(has_3d))
}
