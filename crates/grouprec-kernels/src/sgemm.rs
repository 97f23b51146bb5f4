//! The one raw GEMM call of the crate, behind a bounds-checked safe signature.
//!
//! `gemm::gemm` takes raw pointers and strides so that it can read strided views in place
//! (here: one Winograd frequency plane out of the interleaved `[C][36][T]` input transform)
//! without a copy; its safety contract is that every element the strides address lies
//! inside the allocation. [`matmul`] checks exactly that on slices before the call, so the
//! rest of the crate stays safe code.
#![allow(unsafe_code)]

/// A row-major matrix view: `rows × cols` elements, `row_stride` apart between rows,
/// contiguous within a row.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View {
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
}

impl View {
    /// The number of elements of a slice this view needs (0 for an empty view).
    fn extent(self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            0
        } else {
            (self.rows - 1) * self.row_stride + self.cols
        }
    }
}

/// `dst = lhs · rhs` (overwriting `dst`), single-threaded: callers parallelise above it.
///
/// # Panics
/// When the shapes do not chain (`lhs.cols != rhs.rows`, `dst` not `lhs.rows × rhs.cols`) or
/// a view reaches past its slice — both are bugs of the caller, never of the data.
pub(crate) fn matmul(
    dst: &mut [f32],
    dst_view: View,
    lhs: &[f32],
    lhs_view: View,
    rhs: &[f32],
    rhs_view: View,
) {
    assert_eq!(lhs_view.cols, rhs_view.rows, "matmul: inner dimensions differ");
    assert_eq!(dst_view.rows, lhs_view.rows, "matmul: dst rows ≠ lhs rows");
    assert_eq!(dst_view.cols, rhs_view.cols, "matmul: dst cols ≠ rhs cols");
    assert!(dst_view.extent() <= dst.len(), "matmul: dst view exceeds its slice");
    assert!(lhs_view.extent() <= lhs.len(), "matmul: lhs view exceeds its slice");
    assert!(rhs_view.extent() <= rhs.len(), "matmul: rhs view exceeds its slice");
    let strides_fit =
        [dst_view, lhs_view, rhs_view].iter().all(|v| isize::try_from(v.row_stride).is_ok());
    assert!(strides_fit, "matmul: row stride exceeds isize");
    if dst_view.extent() == 0 {
        return;
    }
    if lhs_view.cols == 0 {
        // gemm with k = 0 and read_dst = false must still clear dst; do it ourselves.
        for r in 0..dst_view.rows {
            let start = r * dst_view.row_stride;
            dst[start..start + dst_view.cols].fill(0.0);
        }
        return;
    }
    // SAFETY: every element each view addresses, (rows − 1)·row_stride + cols − 1 at most, is
    // inside its slice (asserted above); the strides fit isize; `dst` is a unique borrow, so
    // it aliases neither input.
    unsafe {
        gemm::gemm(
            dst_view.rows,
            dst_view.cols,
            lhs_view.cols,
            dst.as_mut_ptr(),
            1,
            dst_view.row_stride as isize,
            false,
            lhs.as_ptr(),
            1,
            lhs_view.row_stride as isize,
            rhs.as_ptr(),
            1,
            rhs_view.row_stride as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strided_product_matches_the_definition() {
        // lhs 2×3 (row stride 4), rhs 3×2 read from a 3×5 buffer (row stride 5).
        let lhs = [1.0, 2.0, 3.0, 99.0, 4.0, 5.0, 6.0];
        let rhs = [1.0, 0.5, 9.0, 9.0, 9.0, -1.0, 2.0, 9.0, 9.0, 9.0, 0.0, 3.0];
        let mut dst = [7.0f32; 4];
        let v = |rows, cols, row_stride| View { rows, cols, row_stride };
        matmul(&mut dst, v(2, 2, 2), &lhs, v(2, 3, 4), &rhs, v(3, 2, 5));
        // [1 2 3]·[[1 .5][-1 2][0 3]] = [-1, 13.5]; [4 5 6]·… = [-1, 30]
        assert_eq!(dst, [-1.0, 13.5, -1.0, 30.0]);
    }

    #[test]
    fn empty_inner_dimension_clears_dst() {
        let mut dst = [7.0f32; 4];
        let v = |rows, cols, row_stride| View { rows, cols, row_stride };
        matmul(&mut dst, v(2, 2, 2), &[], v(2, 0, 0), &[], v(0, 2, 2));
        assert_eq!(dst, [0.0; 4]);
    }

    #[test]
    #[should_panic(expected = "rhs view exceeds")]
    fn a_view_past_its_slice_is_refused() {
        let mut dst = [0.0f32; 4];
        let v = |rows, cols, row_stride| View { rows, cols, row_stride };
        matmul(&mut dst, v(2, 2, 2), &[0.0; 6], v(2, 3, 3), &[0.0; 6], v(3, 2, 3));
    }
}
