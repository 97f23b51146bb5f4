//! Shared reductions: per-person masks applied by multiplication, `sum / max(count, 1)`.

use burn::prelude::*;
use grouprec_smpl::joints::HALPE_TO_LSP;

/// A `[1]` zero on `device` — the value of every term over zero persons.
pub(crate) fn zero(device: &Device) -> Tensor<1> {
    Tensor::zeros([1], device)
}

/// The official `mask == 1` test as a float 0/1 mask (values other than exactly 1 count as 0).
pub(crate) fn binary(mask: Tensor<1>) -> Tensor<1> {
    mask.equal_elem(1.0).float()
}

/// Mean over the elements of the persons selected by `mask`: rows of `per_element` (shape
/// `[n, …]`) are weighted by `mask` (`[n]`, 0/1), summed, and divided by
/// `max(Σ mask, 1) · elements per row` — the mean over the selected persons' elements, and 0 when
/// no person is selected.
pub(crate) fn masked_mean<const D: usize>(per_element: Tensor<D>, mask: Tensor<1>) -> Tensor<1> {
    let dims = per_element.dims();
    let n = dims[0];
    let per_row: usize = dims[1..].iter().product();
    let rows = per_element.reshape([n, per_row]).sum_dim(1).reshape([n]); // [n]
    let count = mask.clone().sum().clamp_min(1.0) * per_row as f64;
    (rows * mask).sum() / count
}

/// The 14 LSP joints of Halpe-26 joints (`[n, 26, c]` → `[n, 14, c]`), the official `halpe2lsp`.
pub(crate) fn halpe_to_lsp(joints: Tensor<3>) -> Tensor<3> {
    let device = joints.device();
    let idx: [i32; 14] = HALPE_TO_LSP.map(|i| i as i32);
    joints.select(1, Tensor::<1, Int>::from_ints(idx, &device))
}

/// Euclidean norm over the last axis, `sqrt(max(Σ x², 1e-24))`: equal to the norm for any
/// non-degenerate vector, and with a zero (not infinite) gradient at a zero vector.
pub(crate) fn safe_norm<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    x.square().sum_dim(D - 1).clamp_min(1e-24).sqrt()
}
