//! Host-side body-model arrays: what every loader produces and what the LBS layer consumes.
//!
//! Official counterpart: the fields `utils/smpl_torch_batch.py::SMPLModel.__init__` reads
//! from `SMPL_NEUTRAL.pkl`.

use crate::error::SmplError;

/// Number of kinematic joints of SMPL (and of the surrogate, which shares its tree).
pub const NUM_SMPL_JOINTS: usize = 24;
/// Number of pose-corrective blend-shape coefficients: 23 non-root joints × 9 entries of `R − I`.
pub const NUM_POSE_BASIS: usize = (NUM_SMPL_JOINTS - 1) * 9;

/// SMPL's kinematic tree (parent of each joint; the root's parent is −1).
pub const SMPL_PARENTS: [i64; NUM_SMPL_JOINTS] =
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21];

/// The arrays of an SMPL-family body model, row-major `f64`, with validated shapes.
///
/// `V` vertices, `S` shape directions, 24 joints. Built by the loaders in [`crate::load`] and by
/// [`crate::surrogate`]; turned into device tensors by [`crate::Smpl::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct SmplData {
    /// Rest-pose template, `[V, 3]`.
    pub v_template: Vec<f64>,
    /// Shape blend shapes, `[V, 3, S]`.
    pub shapedirs: Vec<f64>,
    /// Pose-corrective blend shapes, `[V, 3, 207]` (may be all zero).
    pub posedirs: Vec<f64>,
    /// Dense joint regressor of the 24 kinematic joints, `[24, V]`.
    pub j_regressor: Vec<f64>,
    /// Linear-blend-skinning weights, `[V, 24]`.
    pub weights: Vec<f64>,
    /// Parent of each joint, `[24]`, root = −1.
    pub parents: Vec<i64>,
    /// Triangle faces, 0-based vertex indices.
    pub faces: Vec<[u32; 3]>,
    /// `V`.
    pub num_vertices: usize,
    /// `S`.
    pub num_betas: usize,
}

impl SmplData {
    /// Checks every array length against `num_vertices` / `num_betas`, the parents against a
    /// valid tree (each parent precedes its child), and the faces against the vertex count.
    ///
    /// `source` names the file (or generator) in the error.
    pub fn validate(&self, source: &str) -> Result<(), SmplError> {
        let v = self.num_vertices;
        let checks: [(&str, usize, Vec<usize>); 5] = [
            ("v_template", self.v_template.len(), vec![v, 3]),
            ("shapedirs", self.shapedirs.len(), vec![v, 3, self.num_betas]),
            ("posedirs", self.posedirs.len(), vec![v, 3, NUM_POSE_BASIS]),
            ("J_regressor", self.j_regressor.len(), vec![NUM_SMPL_JOINTS, v]),
            ("weights", self.weights.len(), vec![v, NUM_SMPL_JOINTS]),
        ];
        for (field, len, shape) in checks {
            if len != shape.iter().product::<usize>() {
                return Err(SmplError::Shape {
                    file: source.to_owned(),
                    field: field.to_owned(),
                    expected: format!("{shape:?}"),
                    found: format!("{len} elements"),
                });
            }
        }
        if self.parents.len() != NUM_SMPL_JOINTS {
            return Err(SmplError::Shape {
                file: source.to_owned(),
                field: "kintree_table".to_owned(),
                expected: format!("{NUM_SMPL_JOINTS} joints"),
                found: format!("{} joints", self.parents.len()),
            });
        }
        for (j, &p) in self.parents.iter().enumerate() {
            let ok = if j == 0 { p == -1 } else { p >= 0 && (p as usize) < j };
            if !ok {
                return Err(SmplError::Invalid {
                    file: source.to_owned(),
                    field: "kintree_table".to_owned(),
                    reason: format!("joint {j} has parent {p}; parents must precede children"),
                });
            }
        }
        if let Some((i, f)) =
            self.faces.iter().enumerate().find(|(_, f)| f.iter().any(|&x| x as usize >= v))
        {
            return Err(SmplError::Invalid {
                file: source.to_owned(),
                field: "f".to_owned(),
                reason: format!("face {i} = {f:?} indexes past {v} vertices"),
            });
        }
        let all = [&self.v_template, &self.shapedirs, &self.posedirs, &self.j_regressor];
        if all.iter().any(|a| a.iter().any(|x| !x.is_finite()))
            || self.weights.iter().any(|x| !x.is_finite())
        {
            return Err(SmplError::Invalid {
                file: source.to_owned(),
                field: "arrays".to_owned(),
                reason: "non-finite value (NaN or inf)".to_owned(),
            });
        }
        Ok(())
    }
}

/// A joint regressor applied to the posed mesh, `[J, V]` row-major (e.g. Halpe-26, H36M-17).
#[derive(Debug, Clone, PartialEq)]
pub struct JointRegressor {
    /// Number of joints `J`.
    pub num_joints: usize,
    /// Number of mesh vertices `V`.
    pub num_vertices: usize,
    /// `[J, V]` weights, row-major.
    pub weights: Vec<f64>,
}

impl JointRegressor {
    /// Wraps a `[J, V]` row-major matrix, checking its length.
    pub fn new(
        num_joints: usize,
        num_vertices: usize,
        weights: Vec<f64>,
        source: &str,
    ) -> Result<Self, SmplError> {
        if weights.len() != num_joints * num_vertices {
            return Err(SmplError::Shape {
                file: source.to_owned(),
                field: "regressor".to_owned(),
                expected: format!("[{num_joints}, {num_vertices}]"),
                found: format!("{} elements", weights.len()),
            });
        }
        if weights.iter().any(|x| !x.is_finite()) {
            return Err(SmplError::Invalid {
                file: source.to_owned(),
                field: "regressor".to_owned(),
                reason: "non-finite value (NaN or inf)".to_owned(),
            });
        }
        Ok(Self { num_joints, num_vertices, weights })
    }
}
