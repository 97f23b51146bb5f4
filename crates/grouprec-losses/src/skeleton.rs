//! `Skeleton_Loss`: left/right bone-length symmetry (off in the released trainer).

use burn::prelude::*;

use crate::mask::{halpe_to_lsp, safe_norm, zero};

/// The official left bones as (start, end) LSP-14 indices (`left_start`, `left_end` of
/// `Skeleton_Loss`): neck–shoulder, upper arm, forearm, neck–hip, thigh, shin.
pub const SKELETON_LEFT_BONES: [(usize, usize); 6] =
    [(12, 9), (9, 10), (10, 11), (12, 3), (3, 4), (4, 5)];

/// The official right bones (`right_start`, `right_end`), paired with [`SKELETON_LEFT_BONES`].
pub const SKELETON_RIGHT_BONES: [(usize, usize); 6] =
    [(12, 8), (8, 7), (7, 6), (12, 2), (2, 1), (1, 0)];

/// `skeleton_loss` before its internal weight (5): the official definition — the 14 LSP joints
/// (`halpe2lsp`), the lengths of the six bone pairs [`SKELETON_LEFT_BONES`] /
/// [`SKELETON_RIGHT_BONES`], and the MSE between left and right lengths averaged over
/// `[n, 6]`. Over every person (no mask); 0 for zero persons.
///
/// # Shapes
/// - `pred_joints`: `[n, 26, 3]` Halpe joints
/// - returns `[1]`
pub fn skeleton_loss(pred_joints: Tensor<3>) -> Tensor<1> {
    let [n, _, _] = pred_joints.dims();
    let device = pred_joints.device();
    if n == 0 {
        return zero(&device);
    }
    let lsp = halpe_to_lsp(pred_joints);
    let lengths = |bones: &[(usize, usize); 6]| {
        let idx = |f: fn(&(usize, usize)) -> usize| {
            let v: Vec<i32> = bones.iter().map(|b| f(b) as i32).collect();
            Tensor::<1, Int>::from_ints(v.as_slice(), &device)
        };
        let start = lsp.clone().select(1, idx(|b| b.0));
        let end = lsp.clone().select(1, idx(|b| b.1));
        safe_norm(start - end) // [n, 6, 1]
    };
    let diff = lengths(&SKELETON_LEFT_BONES) - lengths(&SKELETON_RIGHT_BONES);
    diff.square().sum() / (n * SKELETON_LEFT_BONES.len()) as f64
}
