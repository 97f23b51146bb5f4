//! The body-model layer: host arrays → device tensors, and the batched forward pass.

use burn::prelude::*;
use grouprec_geometry::axis_angle_to_matrix_smpl;

use crate::data::{JointRegressor, NUM_SMPL_JOINTS, SmplData};
use crate::lbs::{LbsOutput, LbsTensors, lbs, regress_joints};

/// A body model with its optional extra regressors, as loaded from disk or generated.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyModel {
    /// The LBS arrays.
    pub data: SmplData,
    /// The Halpe-26 regressor (`J_regressor_halpe.npy`), if known.
    pub halpe: Option<JointRegressor>,
    /// The H36M-17 regressor (`J_regressor_h36m.npy`), if known.
    pub h36m: Option<JointRegressor>,
}

impl BodyModel {
    /// The bundled licence-free surrogate with its Halpe-26 and H36M-17 regressors.
    pub fn surrogate() -> Self {
        let s = crate::surrogate::surrogate();
        Self { data: s.data, halpe: Some(s.halpe), h36m: Some(s.h36m) }
    }
}

/// Per-joint rotations, in either representation.
#[derive(Debug, Clone)]
pub enum Pose {
    /// Axis-angle, `[n, 72]` (24 × 3), converted with the official SMPL-layer Rodrigues.
    AxisAngle(Tensor<2>),
    /// Rotation matrices, `[n, 24, 3, 3]`.
    RotationMatrices(Tensor<4>),
}

/// Input of [`Smpl::forward`].
#[derive(Debug, Clone)]
pub struct SmplInput {
    /// Shape coefficients, `[n, S]`.
    pub betas: Tensor<2>,
    /// Joint rotations.
    pub pose: Pose,
    /// Translation added to every output point, `[n, 3]`; `None` = zero (as the official
    /// GroupRec heads call SMPL).
    pub translation: Option<Tensor<2>>,
}

/// Output of [`Smpl::forward`]. All points include the translation.
#[derive(Debug, Clone)]
pub struct SmplOutput {
    /// Posed mesh, `[n, V, 3]`.
    pub vertices: Tensor<3>,
    /// The 24 SMPL joints regressed from the posed mesh (the official layer's `halpe=False`
    /// output), `[n, 24, 3]`.
    pub joints: Tensor<3>,
    /// Forward-kinematics joint positions, `[n, 24, 3]`.
    pub kinematic_joints: Tensor<3>,
    /// Halpe-26 joints from the posed mesh (`halpe=True`), `[n, 26, 3]`, if the model has that
    /// regressor.
    pub halpe: Option<Tensor<3>>,
    /// H36M-17 joints from the posed mesh, `[n, 17, 3]`, if the model has that regressor.
    pub h36m: Option<Tensor<3>>,
}

/// A body model on a device: SMPL (from a licensed file) or the bundled surrogate.
///
/// Holds constants only (nothing trainable), so it is a plain struct rather than a burn
/// `Module`: it is never part of a checkpoint.
#[derive(Debug, Clone)]
pub struct Smpl {
    lbs: LbsTensors,
    j_regressor: Tensor<2>,
    halpe: Option<Tensor<2>>,
    h36m: Option<Tensor<2>>,
    faces: Vec<[u32; 3]>,
    num_vertices: usize,
}

fn tensor_2d(data: &[f64], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    let values: Vec<f32> = data.iter().map(|&x| x as f32).collect();
    Tensor::<1>::from_floats(values.as_slice(), device).reshape([rows, cols])
}

impl Smpl {
    /// Uploads a body model to `device`.
    ///
    /// # Panics
    /// If an extra regressor's vertex count differs from the model's (loaders check this).
    pub fn new(model: &BodyModel, device: &Device) -> Self {
        let d = &model.data;
        let (nv, ns, nj) = (d.num_vertices, d.num_betas, NUM_SMPL_JOINTS);
        // The LBS products want coordinate-major rows: entry (c, v) at c·V + v.
        // shapedirs is [V, 3, S] → [S, 3·V]; posedirs [V, 3, 207] → [207, 3·V].
        let coordinate_major = |src: &[f64], k_count: usize| {
            let mut t = vec![0.0; k_count * 3 * nv];
            for (i, chunk) in src.chunks_exact(k_count).enumerate() {
                let (v, c) = (i / 3, i % 3);
                for (k, &x) in chunk.iter().enumerate() {
                    t[k * 3 * nv + c * nv + v] = x;
                }
            }
            t
        };
        let shapedirs_t = coordinate_major(&d.shapedirs, ns);
        let v_template_cm = coordinate_major(&d.v_template, 1);
        let blend_dirs = if d.posedirs.iter().all(|&x| x == 0.0) {
            None
        } else {
            let np = crate::data::NUM_POSE_BASIS;
            let rows =
                [shapedirs_t.clone(), coordinate_major(&d.posedirs, np), v_template_cm.clone()];
            Some(tensor_2d(&rows.concat(), ns + np + 1, 3 * nv, device))
        };
        let mut weights_t = vec![0.0; nj * nv];
        for (v, row) in d.weights.chunks_exact(nj).enumerate() {
            for (j, &w) in row.iter().enumerate() {
                weights_t[j * nv + v] = w;
            }
        }
        // Joint regression of the template and of each shape direction, in f64 on the host.
        let mut joints_template = vec![0.0; nj * 3];
        let mut joints_shapedirs = vec![0.0; ns * nj * 3];
        for j in 0..nj {
            let row = &d.j_regressor[j * nv..(j + 1) * nv];
            for (v, &w) in row.iter().enumerate() {
                if w == 0.0 {
                    continue;
                }
                for c in 0..3 {
                    joints_template[j * 3 + c] += w * d.v_template[v * 3 + c];
                    for k in 0..ns {
                        joints_shapedirs[k * nj * 3 + j * 3 + c] +=
                            w * d.shapedirs[(v * 3 + c) * ns + k];
                    }
                }
            }
        }
        let regressor = |r: &JointRegressor| {
            assert_eq!(r.num_vertices, nv, "regressor has {} vertices, model {nv}", r.num_vertices);
            tensor_2d(&r.weights, r.num_joints, nv, device)
        };
        let parents = d.parents.iter().map(|&p| p.max(0) as usize).collect();
        Self {
            lbs: LbsTensors {
                v_template: tensor_2d(&v_template_cm, 1, nv * 3, device),
                shapedirs: tensor_2d(&shapedirs_t, ns, nv * 3, device),
                blend_dirs,
                joints_template: tensor_2d(&joints_template, 1, nj * 3, device),
                joints_shapedirs: tensor_2d(&joints_shapedirs, ns, nj * 3, device),
                weights_t: tensor_2d(&weights_t, nj, nv, device),
                parents,
            },
            j_regressor: tensor_2d(&d.j_regressor, nj, nv, device),
            halpe: model.halpe.as_ref().map(regressor),
            h36m: model.h36m.as_ref().map(regressor),
            faces: d.faces.clone(),
            num_vertices: nv,
        }
    }

    /// Number of mesh vertices `V`.
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Number of shape coefficients `S`.
    pub fn num_betas(&self) -> usize {
        self.lbs.shapedirs.dims()[0]
    }

    /// Triangle faces (0-based).
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// Whether the Halpe-26 regressor is loaded.
    pub fn has_halpe(&self) -> bool {
        self.halpe.is_some()
    }

    /// Poses and shapes a batch of bodies.
    ///
    /// # Shapes
    /// - `input.betas`: `[n, S]`; `input.pose`: `[n, 72]` or `[n, 24, 3, 3]`;
    ///   `input.translation`: `[n, 3]`
    /// - outputs as documented on [`SmplOutput`]
    pub fn forward(&self, input: SmplInput) -> SmplOutput {
        let [n, _] = input.betas.dims();
        let rotmats = match input.pose {
            Pose::RotationMatrices(r) => r,
            Pose::AxisAngle(aa) => axis_angle_to_matrix_smpl(aa.reshape([n * NUM_SMPL_JOINTS, 3]))
                .reshape([n, NUM_SMPL_JOINTS, 3, 3]),
        };
        let LbsOutput { vertices: mut cm, mut kinematic_joints } =
            lbs(&self.lbs, input.betas, rotmats);
        if let Some(t) = input.translation {
            cm = cm + t.clone().reshape([n, 3, 1]);
            kinematic_joints = kinematic_joints + t.reshape([n, 1, 3]);
        }
        SmplOutput {
            joints: regress_joints(&self.j_regressor, cm.clone()),
            halpe: self.halpe.as_ref().map(|r| regress_joints(r, cm.clone())),
            h36m: self.h36m.as_ref().map(|r| regress_joints(r, cm.clone())),
            kinematic_joints,
            vertices: cm.swap_dims(1, 2),
        }
    }
}
