//! Differentiable linear blend skinning: the SMPL forward pass of
//! `utils/smpl_torch_batch.py::SMPLModel.forward`, as pure functions of
//! device tensors.
//!
//! Steps (the comments in the code below use the same numbers):
//! 1. `v_shaped = v_template + Σ_k β_k · shapedirs[:, :, k]` (with step 5 as one product)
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
    /// `[1, 3·V]` rest template, **coordinate-major** (entry `c·V + v`): all x, then all y,
    /// then all z, so each coordinate of the whole mesh is one contiguous row.
    pub v_template: Tensor<2>,
    /// `[S, 3·V]` shape directions, coordinate-major (row k = direction of β_k).
    pub shapedirs: Tensor<2>,
    /// `[S + 207 + 1, 3·V]`: the shape directions, the pose correctives and the template,
    /// coordinate-major, stacked so that steps 1 and 5 are one product
    /// `[β | vec(R − I) | 1] · blend_dirs` (one GEMM writing one buffer, instead of two GEMMs
    /// and two additions over `[n, 3·V]`); `None` when the pose correctives are all zero (the
    /// surrogate: `shapedirs` and `v_template` alone).
    pub blend_dirs: Option<Tensor<2>>,
    /// `[1, 24·3]` joints of the template, `J_regressor · v_template`.
    pub joints_template: Tensor<2>,
    /// `[S, 24·3]` joint shape directions, `J_regressor · shapedirs`.
    pub joints_shapedirs: Tensor<2>,
    /// `[24, V]` skinning weights, transposed.
    pub weights_t: Tensor<2>,
    /// Parent of each joint (`parents[0]` is unused: the root).
    pub parents: Vec<usize>,
}

/// What [`lbs`] returns.
#[derive(Debug, Clone)]
pub struct LbsOutput {
    /// Posed vertices without translation, coordinate-major `[n, 3, V]`.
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

    // 2. Joint regression (from the shape blend's coefficients).
    let joints = (betas.clone().matmul(model.joints_shapedirs.clone())
        + model.joints_template.clone())
    .reshape([n, nj, 3]);

    // 1 + 5. Shape blend and pose blend shapes from vec(R_1..23 − I), row-major per matrix
    // (the mesh stays coordinate-major, [n, 3, V]).
    let v_posed = match &model.blend_dirs {
        Some(blend_dirs) => {
            let eye = Tensor::<2>::eye(3, &device).reshape([1, 1, 3, 3]);
            let pose_feature =
                (rotmats.clone().narrow(1, 1, nj - 1) - eye).reshape([n, (nj - 1) * 9]);
            let ones = Tensor::<2>::ones([n, 1], &device);
            Tensor::cat(vec![betas, pose_feature, ones], 1).matmul(blend_dirs.clone())
        }
        None => betas.matmul(model.shapedirs.clone()) + model.v_template.clone(),
    }
    .reshape([n, 3, nv]);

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
        let g = if j == 0 { t } else { compose(global[model.parents[j]].clone(), t) };
        global.push(g);
    }
    let global = Tensor::stack(global, 1).narrow(2, 0, 3); // [n, 24, 3, 4]
    let rot_global = global.clone().narrow(3, 0, 3); // [n, 24, 3, 3]
    let posed_joints = global.narrow(3, 3, 1); // [n, 24, 3, 1]
    // Remove the rest pose so the transform maps rest-pose vertices.
    // R_global · J as a broadcast product: batched 3×3 matmuls are slow on the CPU backends.
    let rotated = (rot_global.clone() * joints.reshape([n, nj, 1, 3])).sum_dim(3); // [n, 24, 3, 1]
    let t_rest = posed_joints.clone() - rotated;
    let affine = Tensor::cat(vec![rot_global, t_rest], 3).reshape([n, nj, 12]); // [n, 24, 12]

    // 6. Skinning: T_v = Σ_j w_vj A_j as one [12, 24] × [24, V] product per body, giving
    // [n, 12, V]: each of the 12 affine entries is a contiguous row over the vertices, so
    // v_c = Σ_k T_ck · [x, y, z, 1]_k runs along contiguous vertex rows (a per-vertex
    // [n, V, 3, 4] layout would move its data through fresh allocations and strided
    // broadcasts). Where no gradient flows through, the same sums run fused on the host
    // (`grouprec_kernels::skin`), the per-vertex transforms never stored.
    // A training step's skinning is one recorded node with a host backward
    // (`grouprec_kernels::skin_tracked`) on burn-flex.
    let host = grouprec_kernels::skin(&affine, &model.weights_t, &v_posed)
        .or_else(|_| grouprec_kernels::skin_tracked(&affine, &model.weights_t, &v_posed));
    let vertices = match host {
        Ok(vertices) => vertices,
        Err(_) => {
            let per_vertex =
                affine.swap_dims(1, 2).matmul(model.weights_t.clone().reshape([1, nj, nv])); // [n, 12, V]
            // The 12 rows are taken as one broadcast product and a sum over k, not as 12
            // slices: autodiff's backward of every slice allocates a zeroed gradient of the
            // whole sliced tensor ([n, 12, V], 85 MB at 256 bodies) — 15 of them per
            // skinning were a third of a training step (`perf`: page clearing and copies
            // under `float_slice` backward).
            let homogeneous = Tensor::cat(vec![v_posed, Tensor::<3>::ones([n, 1, nv], &device)], 1); // [n, 4, V]
            (per_vertex.reshape([n, 3, 4, nv]) * homogeneous.reshape([n, 1, 4, nv]))
                .sum_dim(2)
                .reshape([n, 3, nv]) // [n, 3, V]
        }
    };

    LbsOutput { vertices, kinematic_joints: posed_joints.reshape([n, nj, 3]) }
}

/// `a · b` for batches of 4×4 matrices, `[n, 4, 4]`, as a broadcast product and a sum: the
/// CPU backends run a batch of tiny matmuls one small GEMM at a time, which dominated the
/// whole forward pass.
fn compose(a: Tensor<3>, b: Tensor<3>) -> Tensor<3> {
    let [n, _, _] = a.dims();
    (a.reshape([n, 4, 4, 1]) * b.reshape([n, 1, 4, 4])).sum_dim(2).reshape([n, 4, 4])
}

/// Applies a `[J, V]` regressor to coordinate-major meshes: `[n, 3, V] → [n, J, 3]`.
pub fn regress_joints(regressor: &Tensor<2>, vertices_cm: Tensor<3>) -> Tensor<3> {
    let [nj, nv] = regressor.dims();
    // [n, 3, V] × [V, J]: a broadcast batched matmul reading the mesh in place.
    vertices_cm.matmul(regressor.clone().swap_dims(0, 1).reshape([1, nv, nj])).swap_dims(1, 2)
}
