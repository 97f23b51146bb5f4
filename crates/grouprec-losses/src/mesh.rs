//! `Mesh_Loss`: per-vertex L1 on the persons with SMPL ground truth (absent from the paper's
//! Eq. 9).

use burn::prelude::*;

use crate::mask::{binary, masked_mean, zero};

/// `vert_loss` before its internal weight (5): the L1 mean over `[n, 6890, 3]` of
/// `|pred − gt|` for the persons with `has_smpl == 1`, both meshes without translation; 0 when
/// there are none.
///
/// # Shapes
/// - `pred_vertices`, `gt_vertices`: `[n, V, 3]`
/// - `has_smpl`: `[n]`
/// - returns `[1]`
pub fn vertex_loss(
    pred_vertices: Tensor<3>,
    gt_vertices: Tensor<3>,
    has_smpl: Tensor<1>,
) -> Tensor<1> {
    if pred_vertices.dims()[0] == 0 {
        return zero(&pred_vertices.device());
    }
    masked_mean((pred_vertices - gt_vertices).abs(), binary(has_smpl))
}
