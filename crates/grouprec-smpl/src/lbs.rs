//! Differentiable linear blend skinning: the SMPL forward pass of
//! `utils/smpl_torch_batch.py::SMPLModel.forward` (reference spec §6), as pure functions of
//! device tensors.
//!
//! Steps (numbered as in the spec):
//! 1. `v_shaped = v_template + Σ_k β_k · shapedirs[:, :, k]`
//! 2. `J = J_regressor · v_shaped` (done as `J_regressor·v_template + β·(J_regressor·shapedirs)`,
//!    the same linear map with the product precomputed on the host in f64)
//! 3. per-joint rotations (the caller converts axis-angle with the SMPL Rodrigues)
//! 4. forward kinematics `G_i = G_parent(i) · [R_i | J_i − J_parent(i)]`, then the rest pose is
//!    removed: `t_i ← t_i − R_i^global J_i`
//! 5. pose blend shapes `v_posed = v_shaped + posedirs · vec(R_1..23 − I)`
//! 6. skinning `v = (Σ_j w_vj G_j) · [v_posed; 1]`
//! 7. `+ trans`

use burn::prelude::*;

/// The device tensors of one body model, laid out for the products of [`lbs`].
#[derive(Debug, Clone)]
pub struct LbsTensors {
    /// `[1, V·3]` rest template.
    pub v_template: Tensor<2>,
    /// `[S, V·3]` shape directions (row k = direction of β_k).
    pub shapedirs: Tensor<2>,
    /// `[207, V·3]` pose correctives, `None` when they are all zero (the surrogate).
    pub posedirs: Option<Tensor<2>>,
    /// `[1, 24·3]` joints of the template, `J_regressor · v_template`.
    pub joints_template: Tensor<2>,
    /// `[S, 24·3]` joint shape directions, `J_regressor · shapedirs`.
    pub joints_shapedirs: Tensor<2>,
    /// `[V, 24]` skinning weights.
    pub weights: Tensor<2>,
    /// Parent of each joint (`parents[0]` is unused: the root).
    pub parents: Vec<usize>,
}

/// What [`lbs`] returns.
#[derive(Debug, Clone)]
pub struct LbsOutput {
    /// Posed vertices without translation, `[n, V, 3]`.
    pub vertices: Tensor<3>,
    /// Posed kinematic joints (forward-kinematics positions) without translation, `[n, 24, 3]`.
    pub kinematic_joints: Tensor<3>,
}

/// Poses and shapes the body model.
///
/// # Shapes
/// - `betas`: `[n, S]`
/// - `rotmats`: `[n, 24, 3, 3]` per-joint local rotations
///
/// # Panics
/// If `betas` has a different number of columns than the model's shape directions.
pub fn lbs(model: &LbsTensors, betas: Tensor<2>, rotmats: Tensor<4>) -> LbsOutput {
    let [n, num_betas] = betas.dims();
    let [model_betas, v3] = model.shapedirs.dims();
    assert_eq!(num_betas, model_betas, "lbs: {num_betas} betas given, model has {model_betas}");
    let nv = v3 / 3;
    let nj = model.parents.len();
    let device = betas.device();

    // 1–2. Shape blend and joint regression.
    let v_shaped = betas.clone().matmul(model.shapedirs.clone()) + model.v_template.clone(); // [n, V·3]
    let joints = (betas.matmul(model.joints_shapedirs.clone()) + model.joints_template.clone())
        .reshape([n, nj, 3]);

    // 5. Pose blend shapes from vec(R_1..23 − I), row-major per matrix.
    let v_posed = match &model.posedirs {
        Some(posedirs) => {
            let eye = Tensor::<2>::eye(3, &device).reshape([1, 1, 3, 3]);
            let pose_feature =
                (rotmats.clone().narrow(1, 1, nj - 1) - eye).reshape([n, (nj - 1) * 9]);
            v_shaped + pose_feature.matmul(posedirs.clone())
        }
        None => v_shaped,
    }
    .reshape([n, nv, 3]);

    // 4. Forward kinematics along the tree (parents precede children).
    let mut rel = Vec::with_capacity(nj);
    for j in 0..nj {
        let jt = joints.clone().narrow(1, j, 1); // [n, 1, 3]
        rel.push(if j == 0 { jt } else { jt - joints.clone().narrow(1, model.parents[j], 1) });
    }
    let rel = Tensor::cat(rel, 1).reshape([n, nj, 3, 1]);
    let bottom = Tensor::<4>::zeros([n, nj, 1, 3], &device);
    let bottom = Tensor::cat(vec![bottom, Tensor::<4>::ones([n, nj, 1, 1], &device)], 3);
    let local = Tensor::cat(vec![Tensor::cat(vec![rotmats, rel], 3), bottom], 2); // [n, 24, 4, 4]
    let mut global: Vec<Tensor<3>> = Vec::with_capacity(nj);
    for j in 0..nj {
        let t = local.clone().narrow(1, j, 1).reshape([n, 4, 4]);
        let g = if j == 0 { t } else { global[model.parents[j]].clone().matmul(t) };
        global.push(g);
    }
    let global = Tensor::stack(global, 1).narrow(2, 0, 3); // [n, 24, 3, 4]
    let rot_global = global.clone().narrow(3, 0, 3); // [n, 24, 3, 3]
    let posed_joints = global.narrow(3, 3, 1); // [n, 24, 3, 1]
    // Remove the rest pose so the transform maps rest-pose vertices.
    let t_rest = posed_joints.clone() - rot_global.clone().matmul(joints.reshape([n, nj, 3, 1]));
    let affine = Tensor::cat(vec![rot_global, t_rest], 3).reshape([n, nj * 12]); // [n, 24·12]

    // 6. Skinning: T_v = Σ_j w_vj A_j as one [V, 24] × [24, n·12] product.
    let affine = affine.reshape([n, nj, 12]).swap_dims(0, 1).reshape([nj, n * 12]);
    let per_vertex = model.weights.clone().matmul(affine).reshape([nv, n, 3, 4]).swap_dims(0, 1); // [n, V, 3, 4]
    let rot = per_vertex.clone().narrow(3, 0, 3); // [n, V, 3, 3]
    let trans = per_vertex.narrow(3, 3, 1).reshape([n, nv, 3]);
    let vertices = (rot * v_posed.reshape([n, nv, 1, 3])).sum_dim(3).reshape([n, nv, 3]) + trans;

    LbsOutput { vertices, kinematic_joints: posed_joints.reshape([n, nj, 3]) }
}

/// Applies a `[J, V]` regressor to a batch of meshes: `[n, V, 3] → [n, J, 3]`.
pub fn regress_joints(regressor: &Tensor<2>, vertices: Tensor<3>) -> Tensor<3> {
    let [n, nv, _] = vertices.dims();
    let [nj, _] = regressor.dims();
    let flat = vertices.swap_dims(0, 1).reshape([nv, n * 3]); // [V, n·3]
    regressor.clone().matmul(flat).reshape([nj, n, 3]).swap_dims(0, 1)
}
