//! `Keyp_Loss`: confidence-weighted 2D reprojection error (paper Eq. 10's `L_reproj`).

use burn::prelude::*;

use crate::mask::{halpe_to_lsp, zero};

/// The official guard: a raw keypoint loss above this value is replaced by 0 (`if loss > 300`).
pub const KEYPOINT_DROP_THRESHOLD: f64 = 300.0;

/// `keyp_Loss` before its internal weight (10): the mean over `[n, 14, 2]` of
/// `conf · (pred − gt)²` on the 14 LSP joints (`halpe2lsp`), and **0 when that mean exceeds
/// [`KEYPOINT_DROP_THRESHOLD`]** (then no gradient flows either). No has-mask: persons without
/// 2D ground truth carry confidence 0.
///
/// Both sides are in the official normalised units, `(pixel − box centre) / 256`; the caller
/// projects and normalises the prediction. A NaN mean is not dropped (`NaN > 300` is false, as in
/// PyTorch). Zero persons give 0.
///
/// # Shapes
/// - `pred`: `[n, 26, 2]` Halpe keypoints
/// - `target`: `[n, 26, 3]` (x, y, confidence)
/// - returns `[1]`
pub fn keypoint_2d_loss(pred: Tensor<3>, target: Tensor<3>) -> Tensor<1> {
    let [n, _, _] = pred.dims();
    let device = pred.device();
    if n == 0 {
        return zero(&device);
    }
    let pred = halpe_to_lsp(pred);
    let target = halpe_to_lsp(target);
    let conf = target.clone().narrow(2, 2, 1);
    let xy = target.narrow(2, 0, 2);
    let loss = (conf * (pred - xy).square()).sum() / (n * 14 * 2) as f64;
    let drop = loss.clone().greater_elem(KEYPOINT_DROP_THRESHOLD);
    loss.mask_where(drop, zero(&device))
}
