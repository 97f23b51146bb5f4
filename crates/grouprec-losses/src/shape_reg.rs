//! `Shape_reg`: a shape-magnitude prior (off in the released trainer).

use burn::prelude::*;

use crate::mask::{safe_norm, zero};

/// `shape_reg_loss` before its internal weight (0.001): the mean over persons of the Euclidean
/// norm `‖β‖` (not squared), over every person; 0 for zero persons.
///
/// # Shapes
/// - `pred_betas`: `[n, 10]`
/// - returns `[1]`
pub fn shape_reg_loss(pred_betas: Tensor<2>) -> Tensor<1> {
    let [n, _] = pred_betas.dims();
    if n == 0 {
        return zero(&pred_betas.device());
    }
    safe_norm(pred_betas).sum() / n as f64
}
