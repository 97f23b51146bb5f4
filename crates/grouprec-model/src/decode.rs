//! Head outputs → rotations, camera translation, SMPL mesh and 2D keypoints (spec §4.8–4.9).

use burn::prelude::*;
use grouprec_geometry::{
    Rot6dConvention, cam_crop_to_full, matrix_to_axis_angle, perspective_projection,
    rot6d_to_matrix,
};
use grouprec_smpl::{Pose, Smpl, SmplInput};

use crate::ConfigError;
use crate::config::NUM_JOINTS;
use crate::input::{RelationHeadInput, gather_camera};
use crate::output::{Prediction, RelationHeadOutput};

/// The constant the official code divides 2D keypoints by (pixels, not the box size).
pub const KEYPOINT_NORMALIZER: f64 = 256.0;

/// Decodes the raw head outputs of the valid people into the official output dict.
///
/// SMPL runs with zero translation on the axis-angle pose (as the official layer is called);
/// `pred_joints` are the Halpe-26 joints, so `smpl` must have the Halpe regressor.
///
/// Errors when `smpl` has no Halpe-26 regressor.
pub fn decode(
    raw: &RelationHeadOutput,
    input: &RelationHeadInput,
    smpl: &Smpl,
    convention: Rot6dConvention,
) -> Result<Prediction, ConfigError> {
    if !smpl.has_halpe() {
        return Err(ConfigError::Input("decoding needs the Halpe-26 regressor".into()));
    }
    let [n, _] = raw.pose6d.dims();
    let device = raw.pose6d.device();
    let camera = gather_camera(&input.camera(), &raw.rows);
    if n == 0 {
        let nv = smpl.num_vertices();
        return Ok(Prediction {
            pred_pose: Tensor::zeros([0, NUM_JOINTS * 3], &device),
            pred_shape: raw.betas.clone(),
            pred_cam_t: Tensor::zeros([0, 3], &device),
            pred_rotmat: Tensor::zeros([0, NUM_JOINTS, 3, 3], &device),
            pred_verts: Tensor::zeros([0, nv, 3], &device),
            pred_joints: Tensor::zeros([0, 26, 3], &device),
            focal_length: camera.focal,
            pred_keypoints_2d: Tensor::zeros([0, 26, 2], &device),
        });
    }
    let rotmat = rot6d_to_matrix(raw.pose6d.clone().reshape([n * NUM_JOINTS, 6]), convention);
    let pred_pose = matrix_to_axis_angle(rotmat.clone()).reshape([n, NUM_JOINTS * 3]);
    let pred_cam_t = cam_crop_to_full(raw.cam.clone(), &camera);
    let out = smpl.forward(SmplInput {
        betas: raw.betas.clone(),
        pose: Pose::AxisAngle(pred_pose.clone()),
        translation: None,
    });
    let Some(pred_joints) = out.halpe else {
        return Err(ConfigError::Input("decoding needs the Halpe-26 regressor".into()));
    };
    // Principal point (W/2, H/2); img_hw is (H, W).
    let h = camera.img_hw.clone().narrow(1, 0, 1);
    let w = camera.img_hw.clone().narrow(1, 1, 1);
    let principal = Tensor::cat(vec![w, h], 1) / 2.0;
    let projected = perspective_projection(
        pred_joints.clone(),
        pred_cam_t.clone(),
        camera.focal.clone(),
        principal,
    );
    let pred_keypoints_2d =
        (projected - camera.center.clone().reshape([n, 1, 2])) / KEYPOINT_NORMALIZER;
    Ok(Prediction {
        pred_pose,
        pred_shape: raw.betas.clone(),
        pred_cam_t,
        pred_rotmat: rotmat.reshape([n, NUM_JOINTS, 3, 3]),
        pred_verts: out.vertices,
        pred_joints,
        focal_length: camera.focal,
        pred_keypoints_2d,
    })
}
