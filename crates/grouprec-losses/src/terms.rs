//! The weighted objective: [`LossWeights`] (configuration, two presets), [`LossInput`],
//! [`compute`] and its named [`LossTerms`].

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{
    betas_loss, crowd_loss_code, crowd_loss_paper, joint_3d_loss, joint_abs_loss, keypoint_2d_loss,
    pose_loss, shape_reg_loss, skeleton_loss, vertex_loss,
};

/// The released code's weights: every official class multiplies its raw term by an internal
/// weight, and `modules.LossLoader` multiplies every class's output by [`GLOBAL_WEIGHT`](official::GLOBAL_WEIGHT)
/// (`modules.py`). The effective weight of a term is `GLOBAL_WEIGHT × internal`; the values in
/// `losses_golden.safetensors` are `internal × raw`, i.e. before the ×60.
pub mod official {
    /// `LossLoader`'s factor on every term.
    pub const GLOBAL_WEIGHT: f64 = 60.0;
    /// `SMPL_Loss.pose_loss_weight` (`pose_Loss`).
    pub const POSE_WEIGHT: f64 = 1.0;
    /// `SMPL_Loss.beta_loss_weight` (`shape_Loss`).
    pub const BETAS_WEIGHT: f64 = 0.001;
    /// `Keyp_Loss.keyp_weight` (`keyp_Loss`).
    pub const KEYPOINTS_2D_WEIGHT: f64 = 10.0;
    /// `Mesh_Loss.verts_weight` (`vert_loss`).
    pub const VERTICES_WEIGHT: f64 = 5.0;
    /// `Joint_Loss.joint_weight` (`joint_loss`).
    pub const JOINTS_3D_WEIGHT: f64 = 5.0;
    /// `Joint_abs_Loss.joint_weight` (`joint_abs_loss`; off in the released trainer).
    pub const JOINTS_ABS_WEIGHT: f64 = 0.5;
    /// `Skeleton_Loss.skeleton_weight` (`skeleton_loss`; off in the released trainer).
    pub const SKELETON_WEIGHT: f64 = 5.0;
    /// `Shape_reg.reg_weight` (`shape_reg_loss`; off in the released trainer).
    pub const SHAPE_REG_WEIGHT: f64 = 0.001;
    /// `Plane_Loss.height_weight` (`plane_loss`).
    pub const CROWD_WEIGHT: f64 = 1.0;
}

/// The weight of every term in the total; 0 disables a term, and a disabled term is not
/// computed. Each weight multiplies the term's **raw** value (the functions of this crate), so
/// the official internal weights are part of these numbers.
///
/// Deserialises with unknown fields rejected; a missing field takes its [`official`](Self::official)
/// value (also the [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossWeights {
    /// [`pose_loss`] (rotation-matrix MSE).
    pub pose: f64,
    /// [`betas_loss`] (betas MSE).
    pub betas: f64,
    /// [`keypoint_2d_loss`] (2D reprojection).
    pub keypoints_2d: f64,
    /// [`vertex_loss`] (vertex L1).
    pub vertices: f64,
    /// [`joint_3d_loss`] (pelvis-centred 3D joints).
    pub joints_3d: f64,
    /// [`joint_abs_loss`] (camera-frame 3D joints).
    pub joints_abs: f64,
    /// [`skeleton_loss`] (bone-length symmetry).
    pub skeleton: f64,
    /// [`shape_reg_loss`] (mean ‖β‖).
    pub shape_reg: f64,
    /// [`crowd_loss_code`] (the official `Plane_Loss`).
    pub crowd_code: f64,
    /// [`crowd_loss_paper`] (paper Eq. 12–13).
    pub crowd_paper: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self::official()
    }
}

impl LossWeights {
    /// The released trainer (`train_loss: SMPL_Loss Keyp_Loss Mesh_Loss Joint_Loss Plane_Loss`),
    /// effective weight = [`official::GLOBAL_WEIGHT`] (60) × internal weight:
    ///
    /// | term | internal | effective |
    /// |---|---|---|
    /// | pose | 1.0 | 60 |
    /// | betas | 0.001 | 0.06 |
    /// | keypoints_2d | 10 | 600 |
    /// | vertices | 5 | 300 |
    /// | joints_3d | 5 | 300 |
    /// | crowd_code | 1 | 60 |
    /// | joints_abs, skeleton, shape_reg, crowd_paper | — | 0 (off) |
    pub fn official() -> Self {
        use official::*;
        Self {
            pose: GLOBAL_WEIGHT * POSE_WEIGHT,
            betas: GLOBAL_WEIGHT * BETAS_WEIGHT,
            keypoints_2d: GLOBAL_WEIGHT * KEYPOINTS_2D_WEIGHT,
            vertices: GLOBAL_WEIGHT * VERTICES_WEIGHT,
            joints_3d: GLOBAL_WEIGHT * JOINTS_3D_WEIGHT,
            crowd_code: GLOBAL_WEIGHT * CROWD_WEIGHT,
            ..Self::none()
        }
    }

    /// The paper's Eq. 9, `L = λ1 L_reproj + λ2 L_smpl + λ3 L_joint + λ4 L_crowd` with
    /// λ = (5, 5, 5, 0.1), where this project reads the paper's terms as:
    ///
    /// - `L_reproj` = raw [`keypoint_2d_loss`] (without the code's ×10) → keypoints_2d 5;
    /// - `L_smpl` = the code's `SMPL_Loss` sum, pose + 0.001 · betas (its internal balance
    ///   between θ and β kept) → pose 5, betas 0.005;
    /// - `L_joint` = raw [`joint_3d_loss`] (without the code's ×5) → joints_3d 5;
    /// - `L_crowd` = [`crowd_loss_paper`] (camera-frame roots) → crowd_paper 0.1;
    ///
    /// and no mesh, code-form crowd, absolute-joint, skeleton or shape-regulariser term.
    pub fn paper() -> Self {
        Self {
            keypoints_2d: 5.0,
            pose: 5.0,
            betas: 5.0 * official::BETAS_WEIGHT,
            joints_3d: 5.0,
            crowd_paper: 0.1,
            ..Self::none()
        }
    }

    /// Every weight 0 (nothing computed); a base for custom weights.
    pub fn none() -> Self {
        Self {
            pose: 0.0,
            betas: 0.0,
            keypoints_2d: 0.0,
            vertices: 0.0,
            joints_3d: 0.0,
            joints_abs: 0.0,
            skeleton: 0.0,
            shape_reg: 0.0,
            crowd_code: 0.0,
            crowd_paper: 0.0,
        }
    }
}

/// Everything the terms read: predictions for the `n` valid people of a batch (rows in
/// row-major order over `valid`), their targets and masks.
#[derive(Debug, Clone)]
pub struct LossInput {
    /// Predicted rotation matrices `[n, 24, 3, 3]`.
    pub pred_rotmat: Tensor<4>,
    /// Predicted shape `[n, 10]`.
    pub pred_betas: Tensor<2>,
    /// Predicted Halpe keypoints in normalised crop units `[n, 26, 2]`.
    pub pred_keypoints_2d: Tensor<3>,
    /// Predicted vertices without translation `[n, 6890, 3]`.
    pub pred_vertices: Tensor<3>,
    /// Predicted Halpe joints without translation `[n, 26, 3]`.
    pub pred_joints: Tensor<3>,
    /// Predicted camera-frame translation `[n, 3]`.
    pub pred_cam_t: Tensor<2>,
    /// Ground-truth axis-angle pose `[n, 72]`.
    pub gt_pose: Tensor<2>,
    /// Ground-truth shape `[n, 10]`.
    pub gt_betas: Tensor<2>,
    /// Ground-truth keypoints (x, y normalised, confidence) `[n, 26, 3]`.
    pub gt_keypoints_2d: Tensor<3>,
    /// Ground-truth vertices without translation `[n, 6890, 3]`.
    pub gt_vertices: Tensor<3>,
    /// Ground-truth Halpe joints (x, y, z, confidence) `[n, 26, 4]`.
    pub gt_joints: Tensor<3>,
    /// Ground-truth translation `[n, 3]` for [`joint_abs_loss`]; `None` = zero.
    pub gt_cam_t: Option<Tensor<2>>,
    /// 1 where the person has SMPL ground truth `[n]`.
    pub has_smpl: Tensor<1>,
    /// 1 where the person has 3D-joint ground truth `[n]`.
    pub has_3d: Tensor<1>,
    /// Valid-person mask `[B, N]`; `n = Σ valid`.
    pub valid: Tensor<2>,
}

/// Every term's **raw** value (before any weight; `None` when its weight is 0 and it was not
/// computed), the weights used, and the weighted total.
#[derive(Debug, Clone)]
pub struct LossTerms {
    /// [`pose_loss`].
    pub pose: Option<Tensor<1>>,
    /// [`betas_loss`].
    pub betas: Option<Tensor<1>>,
    /// [`keypoint_2d_loss`].
    pub keypoints_2d: Option<Tensor<1>>,
    /// [`vertex_loss`].
    pub vertices: Option<Tensor<1>>,
    /// [`joint_3d_loss`].
    pub joints_3d: Option<Tensor<1>>,
    /// [`joint_abs_loss`].
    pub joints_abs: Option<Tensor<1>>,
    /// [`skeleton_loss`].
    pub skeleton: Option<Tensor<1>>,
    /// [`shape_reg_loss`].
    pub shape_reg: Option<Tensor<1>>,
    /// [`crowd_loss_code`].
    pub crowd_code: Option<Tensor<1>>,
    /// [`crowd_loss_paper`].
    pub crowd_paper: Option<Tensor<1>>,
    /// The weights these terms were computed with.
    pub weights: LossWeights,
    /// `Σ weight · term` over the computed terms, `[1]` (0 when none is enabled).
    pub total: Tensor<1>,
}

impl LossTerms {
    /// The computed terms as `(name, weight, raw value)`, in field order.
    pub fn entries(&self) -> Vec<(&'static str, f64, &Tensor<1>)> {
        let w = &self.weights;
        [
            ("pose", w.pose, &self.pose),
            ("betas", w.betas, &self.betas),
            ("keypoints_2d", w.keypoints_2d, &self.keypoints_2d),
            ("vertices", w.vertices, &self.vertices),
            ("joints_3d", w.joints_3d, &self.joints_3d),
            ("joints_abs", w.joints_abs, &self.joints_abs),
            ("skeleton", w.skeleton, &self.skeleton),
            ("shape_reg", w.shape_reg, &self.shape_reg),
            ("crowd_code", w.crowd_code, &self.crowd_code),
            ("crowd_paper", w.crowd_paper, &self.crowd_paper),
        ]
        .into_iter()
        .filter_map(|(name, weight, t)| t.as_ref().map(|t| (name, weight, t)))
        .collect()
    }

    /// For logging: `(name, weight · raw value)` of every computed term, then `("total", …)`.
    /// Reads all values back in one transfer.
    pub fn scalars(&self) -> Vec<(&'static str, f64)> {
        let entries = self.entries();
        let mut tensors: Vec<Tensor<1>> =
            entries.iter().map(|(_, _, t)| (*t).clone().detach()).collect();
        tensors.push(self.total.clone().detach());
        let values: Vec<f32> = Tensor::cat(tensors, 0).into_data().iter::<f32>().collect();
        let mut out: Vec<(&'static str, f64)> = entries
            .iter()
            .zip(&values)
            .map(|((name, weight, _), &v)| (*name, weight * f64::from(v)))
            .collect();
        out.push(("total", values.last().copied().map_or(0.0, f64::from)));
        out
    }
}

/// Computes every term whose weight is non-zero and the weighted total.
pub fn compute(input: &LossInput, weights: &LossWeights) -> LossTerms {
    let i = input;
    let on = |w: f64| w != 0.0;
    let term = |w: f64, f: &dyn Fn() -> Tensor<1>| on(w).then(f);
    let pose = term(weights.pose, &|| {
        pose_loss(i.pred_rotmat.clone(), i.gt_pose.clone(), i.has_smpl.clone())
    });
    let betas = term(weights.betas, &|| {
        betas_loss(i.pred_betas.clone(), i.gt_betas.clone(), i.has_smpl.clone())
    });
    let keypoints_2d = term(weights.keypoints_2d, &|| {
        keypoint_2d_loss(i.pred_keypoints_2d.clone(), i.gt_keypoints_2d.clone())
    });
    let vertices = term(weights.vertices, &|| {
        vertex_loss(i.pred_vertices.clone(), i.gt_vertices.clone(), i.has_smpl.clone())
    });
    let joints_3d = term(weights.joints_3d, &|| {
        joint_3d_loss(i.pred_joints.clone(), i.gt_joints.clone(), i.has_3d.clone())
    });
    let joints_abs = term(weights.joints_abs, &|| {
        joint_abs_loss(
            i.pred_joints.clone(),
            i.pred_cam_t.clone(),
            i.gt_joints.clone(),
            i.gt_cam_t.clone(),
            i.has_3d.clone(),
        )
    });
    let skeleton = term(weights.skeleton, &|| skeleton_loss(i.pred_joints.clone()));
    let shape_reg = term(weights.shape_reg, &|| shape_reg_loss(i.pred_betas.clone()));
    let crowd_code =
        term(weights.crowd_code, &|| crowd_loss_code(i.pred_joints.clone(), i.valid.clone()));
    let crowd_paper = term(weights.crowd_paper, &|| {
        crowd_loss_paper(i.pred_joints.clone(), i.pred_cam_t.clone(), i.valid.clone())
    });
    let mut terms = LossTerms {
        pose,
        betas,
        keypoints_2d,
        vertices,
        joints_3d,
        joints_abs,
        skeleton,
        shape_reg,
        crowd_code,
        crowd_paper,
        weights: *weights,
        total: Tensor::zeros([1], &i.pred_joints.device()),
    };
    terms.total = terms
        .entries()
        .into_iter()
        .map(|(_, w, t)| t.clone() * w)
        .reduce(|a, b| a + b)
        .unwrap_or(terms.total.clone());
    terms
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn official_preset_is_sixty_times_the_internal_weights() {
        let w = LossWeights::official();
        assert_eq!(w, LossWeights::default());
        assert_eq!(
            [w.pose, w.keypoints_2d, w.vertices, w.joints_3d, w.crowd_code],
            [60.0, 600.0, 300.0, 300.0, 60.0]
        );
        assert!((w.betas - 0.06).abs() < 1e-15);
        assert_eq!([w.joints_abs, w.skeleton, w.shape_reg, w.crowd_paper], [0.0; 4]);
        let p = LossWeights::paper();
        assert_eq!([p.keypoints_2d, p.pose, p.joints_3d, p.crowd_paper], [5.0, 5.0, 5.0, 0.1]);
        assert_eq!([p.vertices, p.crowd_code], [0.0, 0.0]);
    }

    #[test]
    fn weights_deserialise_with_defaults_and_reject_unknown_fields() {
        let w: LossWeights = serde_json::from_str(r#"{"crowd_paper": 0.5}"#).unwrap_or_else(|e| {
            panic!("{e}");
        });
        assert_eq!(w, LossWeights { crowd_paper: 0.5, ..LossWeights::official() });
        assert!(serde_json::from_str::<LossWeights>(r#"{"plane": 1.0}"#).is_err());
        let text = serde_json::to_string(&LossWeights::paper()).unwrap_or_default();
        assert_eq!(serde_json::from_str::<LossWeights>(&text).ok(), Some(LossWeights::paper()));
    }
}
