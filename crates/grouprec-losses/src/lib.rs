//! The training objective's terms as pure functions of prediction/target tensors and masks — no
//! model, dataset or optimizer types.
//!
//! Every term is a differentiable burn expression returning a `[1]` tensor, computed on the
//! device with masks applied by multiplication (never by host-side filtering), and every term
//! returns its **raw** value: the official classes' internal weights (`SMPL_Loss.beta_loss_weight`,
//! `Keyp_Loss.keyp_weight`, …) live in [`official`] and in the [`LossWeights`] presets, not in
//! the functions. An empty mask (no person with `has_smpl`, no valid person, one person per
//! image) gives exactly 0 and a finite gradient — unlike the official code, whose MSE over zero
//! persons is NaN in places.
//!
//! | official (`loss_func.py`) / paper | here |
//! |---|---|
//! | `SMPL_Loss` → `pose_Loss` (rotmat MSE, `has_smpl`) | [`pose_loss`] |
//! | `SMPL_Loss` → `shape_Loss` (betas MSE, `has_smpl`, ×0.001) | [`betas_loss`] |
//! | `Keyp_Loss` → `keyp_Loss` (14 LSP joints, conf-weighted, dropped above 300, ×10) | [`keypoint_2d_loss`] |
//! | `Mesh_Loss` → `vert_loss` (vertex L1, `has_smpl`, ×5) | [`vertex_loss`] |
//! | `Joint_Loss` → `joint_loss` (pelvis-centred, `has_3d`, ×5) | [`joint_3d_loss`] |
//! | `Joint_abs_Loss` → `joint_abs_loss` (with translations, `has_3d`, ×0.5) | [`joint_abs_loss`] |
//! | `Skeleton_Loss` → `skeleton_loss` (left/right bone lengths, ×5) | [`skeleton_loss`] |
//! | `Shape_reg` → `shape_reg_loss` (mean ‖β‖, ×0.001) | [`shape_reg_loss`] |
//! | `Plane_Loss` → `plane_loss` (crowd constraint, code form, ×1) | [`crowd_loss_code`] |
//! | paper Eq. 12–13, `L_crowd = std(J_root · l)` on camera-frame roots | [`crowd_loss_paper`] |
//! | paper Eq. 10, `L_reproj` | [`keypoint_2d_loss`] |
//! | paper Eq. 11, `L_smpl` on `[β, θ]` | [`pose_loss`] + 0.001 · [`betas_loss`] (see [`LossWeights::paper`]) |
//! | paper Eq. 9, `L = λ1 L_reproj + λ2 L_smpl + λ3 L_joint + λ4 L_crowd` | [`compute`] with [`LossWeights::paper`] |
//! | `modules.LossLoader` (every term ×60, summed) | [`compute`] with [`LossWeights::official`] |
//! | paper §4 pseudo ground truth, CrowdRec `pseudo_train` (`SMPL_Loss Keyp_Loss Height_Loss`) | [`fit_loss`] with [`FitWeights::crowdrec`] |
//!
//! `LossLoader`'s `train_loss` names map to [`LossWeights`] fields: `SMPL_Loss` → `pose` and
//! `betas`, `Keyp_Loss` → `keypoints_2d`, `Mesh_Loss` → `vertices`, `Joint_Loss` → `joints_3d`,
//! `Joint_abs_Loss` → `joints_abs`, `Skeleton_Loss` → `skeleton`, `Shape_reg` → `shape_reg`,
//! `Plane_Loss` → `crowd_code`; `crowd_paper` has no official class.
#![warn(missing_docs)]

mod crowd;
mod fit;
mod joint_3d;
mod keypoint_2d;
mod mask;
mod mesh;
mod shape_reg;
mod skeleton;
mod smpl_param;
mod terms;

pub use crowd::{crowd_loss_code, crowd_loss_paper, image_membership};
pub use fit::{
    FitInput, FitTerms, FitWeights, fit_loss, height_loss, keypoint_fit_loss, rotation_prior_loss,
    shape_prior_loss,
};
pub use joint_3d::{joint_3d_loss, joint_abs_loss};
pub use keypoint_2d::{KEYPOINT_DROP_THRESHOLD, keypoint_2d_loss};
pub use mesh::vertex_loss;
pub use shape_reg::shape_reg_loss;
pub use skeleton::{SKELETON_LEFT_BONES, SKELETON_RIGHT_BONES, skeleton_loss};
pub use smpl_param::{betas_loss, pose_loss};
pub use terms::{LossInput, LossTerms, LossWeights, compute, official};
