//! The body model as a skinned rig for animation files (glTF skins, BVH): the shaped rest
//! mesh and joints of one `betas`, the kinematic tree with SMPL's joint names, and each
//! vertex's four strongest skinning weights (renormalised) — what linear blend skinning in a
//! viewer needs. Pose-corrective blend shapes have no place in those formats and are left out,
//! so an animated rig differs from the model's own mesh by them (a few millimetres on SMPL).

use crate::data::{NUM_SMPL_JOINTS, SmplData};

/// SMPL's joint names in its order (smplx's `JOINT_NAMES[:24]`).
pub use crate::joints::SMPL_24 as SMPL_JOINT_NAMES;

/// A shaped rig in the model's rest pose (the body frame: joints and vertices before any
/// rotation or translation).
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// `v_template + shapedirs · β`, `[V]`.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
    /// `J_regressor · vertices`, `[24]`.
    pub joints: Vec<[f32; 3]>,
    /// Parent of each joint (`None` for the root).
    pub parents: Vec<Option<usize>>,
    /// Per vertex its four most weighted joints.
    pub skin_joints: Vec<[u8; 4]>,
    /// Their weights, summing to 1.
    pub skin_weights: Vec<[f32; 4]>,
}

impl Rig {
    /// The rig of `data` shaped by `betas` (fewer than the model's: the rest are 0; more: the
    /// extra ones are ignored).
    pub fn new(data: &SmplData, betas: &[f32]) -> Self {
        let (nv, nb) = (data.num_vertices, data.num_betas);
        let vertices: Vec<[f64; 3]> = (0..nv)
            .map(|v| {
                std::array::from_fn(|c| {
                    let shape: f64 = (0..nb.min(betas.len()))
                        .map(|b| data.shapedirs[(v * 3 + c) * nb + b] * f64::from(betas[b]))
                        .sum();
                    data.v_template[v * 3 + c] + shape
                })
            })
            .collect();
        let joints: Vec<[f32; 3]> = (0..NUM_SMPL_JOINTS)
            .map(|j| {
                std::array::from_fn(|c| {
                    (0..nv).map(|v| data.j_regressor[j * nv + v] * vertices[v][c]).sum::<f64>()
                        as f32
                })
            })
            .collect();
        let (mut skin_joints, mut skin_weights) = (Vec::with_capacity(nv), Vec::with_capacity(nv));
        for v in 0..nv {
            let row = &data.weights[v * NUM_SMPL_JOINTS..(v + 1) * NUM_SMPL_JOINTS];
            let mut order: Vec<usize> = (0..NUM_SMPL_JOINTS).collect();
            order.sort_by(|&a, &b| row[b].total_cmp(&row[a]).then(a.cmp(&b)));
            let top: [usize; 4] = [order[0], order[1], order[2], order[3]];
            let sum: f64 = top.iter().map(|&j| row[j].max(0.0)).sum();
            skin_joints.push(top.map(|j| j as u8));
            skin_weights.push(if sum > 0.0 {
                top.map(|j| (row[j].max(0.0) / sum) as f32)
            } else {
                [1.0, 0.0, 0.0, 0.0]
            });
        }
        Self {
            vertices: vertices.iter().map(|p| p.map(|x| x as f32)).collect(),
            faces: data.faces.clone(),
            joints,
            parents: data.parents.iter().map(|&p| usize::try_from(p).ok()).collect(),
            skin_joints,
            skin_weights,
        }
    }

    /// Each joint's offset from its parent at rest (the root's: its position).
    pub fn offsets(&self) -> Vec<[f32; 3]> {
        self.joints
            .iter()
            .zip(&self.parents)
            .map(|(j, p)| match p {
                Some(p) => std::array::from_fn(|c| j[c] - self.joints[*p][c]),
                None => *j,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn the_surrogate_rig_has_smpls_tree_and_normalised_weights() {
        let body = crate::BodyModel::surrogate();
        let rig = Rig::new(&body.data, &[0.0; 10]);
        assert_eq!((rig.joints.len(), rig.parents[0], rig.parents[15]), (24, None, Some(12)));
        assert_eq!(rig.vertices.len(), body.data.num_vertices);
        for w in &rig.skin_weights {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5 && w[0] >= w[1], "{w:?}");
        }
        // the offsets chain back to the joints
        let offsets = rig.offsets();
        let mut world = vec![[0.0f32; 3]; 24];
        for j in 0..24 {
            let base = rig.parents[j].map_or([0.0; 3], |p| world[p]);
            world[j] = std::array::from_fn(|c| base[c] + offsets[j][c]);
            for (w, r) in world[j].iter().zip(&rig.joints[j]) {
                assert!((w - r).abs() < 1e-5);
            }
        }
        // a shape moves the joints: the first beta changes the height of the head joint
        let tall = Rig::new(&body.data, &[2.0]);
        assert!((tall.joints[15][1] - rig.joints[15][1]).abs() > 1e-3);
    }
}
