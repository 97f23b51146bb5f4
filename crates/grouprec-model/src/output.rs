//! Outputs of the relation head: raw head outputs, the decoded prediction and the trace of
//! named intermediates (the golden `zero.hook.*`).

use burn::prelude::*;

/// Raw outputs of the three heads for the valid people (row-major over `(B, N)`).
#[derive(Debug, Clone)]
pub struct RelationHeadOutput {
    /// `head`: 24 × 6D rotations, `[n, 144]`.
    pub pose6d: Tensor<2>,
    /// `shape_head`: SMPL betas, `[n, 10]`.
    pub betas: Tensor<2>,
    /// `cam_head`: weak-perspective crop camera `(s, tx, ty)`, `[n, 3]`.
    pub cam: Tensor<2>,
    /// Flat indices into `B·N` of the valid people, in output order.
    pub rows: Vec<usize>,
    /// Named intermediates, when asked for.
    pub trace: Option<RelationHeadTrace>,
}

/// Raw outputs of the `relation_joint` heads for the valid people (row-major over `(B, N)`).
#[derive(Debug, Clone)]
pub struct JointHeadOutput {
    /// `head`: 14 body-frame joints × 3, `[n, 42]` (official hook `head`).
    pub joints: Tensor<2>,
    /// `cam_head`: weak-perspective crop camera `(s, tx, ty)`, `[n, 3]`.
    pub cam: Tensor<2>,
    /// Flat indices into `B·N` of the valid people, in output order.
    pub rows: Vec<usize>,
    /// Named intermediates, when asked for.
    pub trace: Option<RelationHeadTrace>,
}

/// Intermediates named after the official modules (forward-hook outputs).
#[derive(Debug, Clone)]
pub struct RelationHeadTrace {
    /// `project` over all slots, `[B·N, 256]` (before masking).
    pub project: Tensor<2>,
    /// `project1` over all slots, `[B·N, 1024]`.
    pub project1: Tensor<2>,
    /// `past_encoder`, `[B·N, 1024]`.
    pub past_encoder: Tensor<2>,
    /// `past_encoder.interaction`, `[B, N, 256]`.
    pub interaction: Option<Tensor<3>>,
    /// `past_encoder.interaction_hyper`, `…hyper2`, …, `[B, N, 256]` each.
    pub interaction_hyper: Vec<Tensor<3>>,
}

impl RelationHeadTrace {
    /// `(official hook name, tensor)` of the graph-module outputs.
    pub fn graph_hooks(&self) -> Vec<(String, Tensor<3>)> {
        let mut out: Vec<(String, Tensor<3>)> = Vec::new();
        if let Some(t) = &self.interaction {
            out.push(("past_encoder.interaction".into(), t.clone()));
        }
        for (i, t) in self.interaction_hyper.iter().enumerate() {
            out.push((
                format!("past_encoder.{}", crate::relation::hyper_module_name(i)),
                t.clone(),
            ));
        }
        out
    }
}

/// The decoded prediction, with the official output names (valid people only).
#[derive(Debug, Clone)]
pub struct Prediction {
    /// Axis-angle pose, `[n, 72]`.
    pub pred_pose: Tensor<2>,
    /// Betas, `[n, 10]`.
    pub pred_shape: Tensor<2>,
    /// Full-image camera translation, `[n, 3]`.
    pub pred_cam_t: Tensor<2>,
    /// Rotation matrices, `[n, 24, 3, 3]`.
    pub pred_rotmat: Tensor<4>,
    /// Mesh vertices without translation, `[n, V, 3]`.
    pub pred_verts: Tensor<3>,
    /// Halpe-26 joints without translation, `[n, 26, 3]`.
    pub pred_joints: Tensor<3>,
    /// Focal lengths, `[n]`.
    pub focal_length: Tensor<1>,
    /// Projected joints relative to the crop centre, in units of 256 px, `[n, 26, 2]`.
    pub pred_keypoints_2d: Tensor<3>,
}

/// The decoded `relation_joint` prediction, with the official output names (valid people
/// only). Absolute camera-frame joints are `pred_joints + pred_cam_t`.
#[derive(Debug, Clone)]
pub struct JointPrediction {
    /// Full-image camera translation, `[n, 3]`.
    pub pred_cam_t: Tensor<2>,
    /// Halpe-26 joints in the body frame, `[n, 26, 3]`: the 14 regressed joints in slots
    /// 5..18 ([`grouprec_smpl::joints::RELATION_JOINT_HALPE_SLOTS`]), every other slot exactly 0.
    pub pred_joints: Tensor<3>,
    /// Focal lengths, `[n]`.
    pub focal_length: Tensor<1>,
    /// Projected `pred_joints + pred_cam_t` relative to the crop centre, in units of 256 px,
    /// `[n, 26, 2]` (the zero slots project too, as in the official code).
    pub pred_keypoints_2d: Tensor<3>,
}
