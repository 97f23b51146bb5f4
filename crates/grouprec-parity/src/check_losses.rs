//! `losses_golden`: every official loss term on the golden's own `pred_*` / `gt_*` inputs.
//!
//! The golden values are the official classes' outputs before `LossLoader`'s ×60, i.e.
//! `internal weight × raw term`; `joint_abs_loss` uses a ground-truth translation of zero.

use std::path::Path;

use burn::prelude::*;
use grouprec_losses::{
    betas_loss, crowd_loss_code, joint_3d_loss, joint_abs_loss, keypoint_2d_loss, official,
    pose_loss, vertex_loss,
};

use crate::{Golden, ParityError, ParityRow};

/// Tolerance (relative error) of the loss values.
pub const LOSSES_TOLERANCE: f64 = 1e-5;

pub(crate) fn check(
    golden: &Golden,
    _dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let t2 = |key: &str| golden.tensor::<2>(key, device);
    let t3 = |key: &str| golden.tensor::<3>(key, device);
    let has_smpl = golden.tensor::<1>("has_smpl", device)?;
    let has_3d = golden.tensor::<1>("has_3d", device)?;
    let pred_joints = t3("pred_joints")?;
    let gt_joints = t3("gt_joints")?;
    let terms: [(&str, Tensor<1>, f64); 7] = [
        (
            "loss.pose_Loss",
            pose_loss(golden.tensor::<4>("pred_rotmat", device)?, t2("gt_pose")?, has_smpl.clone()),
            official::POSE_WEIGHT,
        ),
        (
            "loss.shape_Loss",
            betas_loss(t2("pred_shape")?, t2("gt_betas")?, has_smpl.clone()),
            official::BETAS_WEIGHT,
        ),
        (
            "loss.keyp_Loss",
            keypoint_2d_loss(t3("pred_keypoints_2d")?, t3("gt_keypoints_2d")?),
            official::KEYPOINTS_2D_WEIGHT,
        ),
        (
            "loss.vert_loss",
            vertex_loss(t3("pred_verts")?, t3("gt_verts")?, has_smpl),
            official::VERTICES_WEIGHT,
        ),
        (
            "loss.joint_loss",
            joint_3d_loss(pred_joints.clone(), gt_joints.clone(), has_3d.clone()),
            official::JOINTS_3D_WEIGHT,
        ),
        (
            "loss.plane_loss",
            crowd_loss_code(pred_joints.clone(), t2("valid")?),
            official::CROWD_WEIGHT,
        ),
        (
            "loss.joint_abs_loss",
            joint_abs_loss(pred_joints, t2("pred_cam_t")?, gt_joints, None, has_3d),
            official::JOINTS_ABS_WEIGHT,
        ),
    ];
    terms
        .into_iter()
        .map(|(key, raw, internal)| {
            Ok(ParityRow::compare(
                golden.name.as_str(),
                key,
                raw * internal,
                golden.get(key)?,
                LOSSES_TOLERANCE,
            ))
        })
        .collect()
}
