//! Head outputs → rotations, camera translation, SMPL mesh and 2D keypoints.

use burn::prelude::*;
use grouprec_geometry::{
    CameraBatch, Rot6dConvention, cam_crop_to_full, matrix_to_axis_angle, perspective_projection,
    rot6d_to_matrix,
};
use grouprec_smpl::joints::RELATION_JOINT_HALPE_SLOTS;
use grouprec_smpl::{Pose, Smpl, SmplInput};

use crate::config::ConfigError;
use crate::config::{NUM_JOINTS, NUM_REGRESSED_JOINTS};
use crate::input::{RelationHeadInput, gather_camera};
use crate::output::{JointHeadOutput, JointPrediction, Prediction, RelationHeadOutput};

/// Number of Halpe joints every model outputs.
pub const HALPE_JOINTS: usize = 26;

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
            pred_joints: Tensor::zeros([0, HALPE_JOINTS, 3], &device),
            focal_length: camera.focal,
            pred_keypoints_2d: Tensor::zeros([0, HALPE_JOINTS, 2], &device),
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
    let pred_keypoints_2d = keypoints_2d(pred_joints.clone(), pred_cam_t.clone(), &camera);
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

/// Projects body-frame joints placed at `cam_t` into the full image and expresses them
/// relative to the crop centre in units of [`KEYPOINT_NORMALIZER`].
///
/// # Shapes
/// - `joints`: `[n, J, 3]`; `cam_t`: `[n, 3]`; `camera`: `n` rows
/// - returns `[n, J, 2]`
pub fn keypoints_2d(joints: Tensor<3>, cam_t: Tensor<2>, camera: &CameraBatch) -> Tensor<3> {
    let [n, _, _] = joints.dims();
    // Principal point (W/2, H/2); img_hw is (H, W).
    let h = camera.img_hw.clone().narrow(1, 0, 1);
    let w = camera.img_hw.clone().narrow(1, 1, 1);
    let principal = Tensor::cat(vec![w, h], 1) / 2.0;
    let projected = perspective_projection(joints, cam_t, camera.focal.clone(), principal);
    (projected - camera.center.clone().reshape([n, 1, 2])) / KEYPOINT_NORMALIZER
}

/// Decodes the raw `relation_joint` outputs: the 42 numbers become 14 joints in
/// Halpe slots 5..18 of an otherwise zero `[n, 26, 3]` array, the crop camera becomes the
/// full-image translation, and the 26 joints are projected.
///
/// Errors when the head output is not `[n, 42]`.
pub fn decode_joints(
    raw: &JointHeadOutput,
    input: &RelationHeadInput,
) -> Result<JointPrediction, ConfigError> {
    let [n, width] = raw.joints.dims();
    if width != NUM_REGRESSED_JOINTS * 3 {
        return Err(ConfigError::Input(format!(
            "joint head output is [{n}, {width}], expected [{n}, {}]",
            NUM_REGRESSED_JOINTS * 3
        )));
    }
    let device = raw.joints.device();
    let camera = gather_camera(&input.camera(), &raw.rows);
    if n == 0 {
        return Ok(JointPrediction {
            pred_cam_t: Tensor::zeros([0, 3], &device),
            pred_joints: Tensor::zeros([0, HALPE_JOINTS, 3], &device),
            focal_length: camera.focal,
            pred_keypoints_2d: Tensor::zeros([0, HALPE_JOINTS, 2], &device),
        });
    }
    let regressed = raw.joints.clone().reshape([n, NUM_REGRESSED_JOINTS, 3]);
    // Explicit zero blocks around the regressed slots, so the other slots are exact zeros.
    let before = RELATION_JOINT_HALPE_SLOTS.start;
    let after = HALPE_JOINTS - RELATION_JOINT_HALPE_SLOTS.end;
    let pred_joints = Tensor::cat(
        vec![
            Tensor::zeros([n, before, 3], &device),
            regressed,
            Tensor::zeros([n, after, 3], &device),
        ],
        1,
    );
    let pred_cam_t = cam_crop_to_full(raw.cam.clone(), &camera);
    let pred_keypoints_2d = keypoints_2d(pred_joints.clone(), pred_cam_t.clone(), &camera);
    Ok(JointPrediction { pred_cam_t, pred_joints, focal_length: camera.focal, pred_keypoints_2d })
}
