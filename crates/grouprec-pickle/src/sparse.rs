//! scipy compressed sparse matrices (CSC / CSR) rebuilt from their pickled `__dict__`, and
//! their validated densification.

use crate::{NdArray, PickleError, ndarray::format_shape};

/// Largest dense matrix [`SparseMatrix::to_dense_row_major`] builds (2^28 elements, 2 GiB of
/// `f64`): a pickle can claim any shape, and densifying must not abort the process.
pub const MAX_DENSE_ELEMENTS: usize = 1 << 28;

/// Which axis a compressed sparse matrix compresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SparseFormat {
    /// Compressed sparse column (`csc_matrix`): `indptr` runs over columns, `indices` are
    /// row numbers.
    Csc,
    /// Compressed sparse row (`csr_matrix`): `indptr` runs over rows, `indices` are column
    /// numbers.
    Csr,
}

/// A `scipy.sparse.csc_matrix` / `csr_matrix`, as its pickled state stores it.
///
/// The decoder copies the state as found (it only checks that the three arrays exist and
/// that `indices` / `indptr` hold integers); [`validate`](Self::validate) and
/// [`to_dense_row_major`](Self::to_dense_row_major) check consistency.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseMatrix {
    /// CSC or CSR.
    pub format: SparseFormat,
    /// `[rows, columns]`.
    pub shape: [usize; 2],
    /// The stored values (`data`), one per entry of `indices`.
    pub data: NdArray,
    /// Row (CSC) or column (CSR) of each stored value.
    pub indices: Vec<i64>,
    /// Start of each column (CSC) or row (CSR) in `data`; one more entry than columns/rows.
    pub indptr: Vec<i64>,
}

impl SparseMatrix {
    /// Number of stored values.
    pub fn nnz(&self) -> usize {
        self.indices.len()
    }

    /// `"scipy csc_matrix float64 (24, 6890)"`, for error messages.
    pub fn type_name(&self) -> String {
        let format = match self.format {
            SparseFormat::Csc => "csc_matrix",
            SparseFormat::Csr => "csr_matrix",
        };
        format!("scipy {format} {} {}", self.data.dtype.name(), format_shape(&self.shape))
    }

    /// Checks that the compressed structure is consistent: `indptr` has one entry per
    /// column (CSC) or row (CSR) plus one, starts at 0, never decreases and ends at the number
    /// of stored values; `indices` and `data` have that many entries; every index is inside
    /// the matrix.
    pub fn validate(&self) -> Result<(), PickleError> {
        let [rows, cols] = self.shape;
        let (major, minor) = match self.format {
            SparseFormat::Csc => (cols, rows),
            SparseFormat::Csr => (rows, cols),
        };
        let bad =
            |reason: String| Err(PickleError::Malformed(format!("{}: {reason}", self.type_name())));
        if self.indptr.len() != major.saturating_add(1) {
            return bad(format!(
                "indptr has {} entries, expected {}",
                self.indptr.len(),
                major + 1
            ));
        }
        if self.indptr.first() != Some(&0) {
            return bad("indptr does not start at 0".to_owned());
        }
        if let Some(k) = self.indptr.windows(2).position(|w| w[1] < w[0]) {
            return bad(format!("indptr decreases at entry {}", k + 1));
        }
        let nnz = self.nnz();
        if self.indptr.last().and_then(|&n| usize::try_from(n).ok()) != Some(nnz) {
            return bad(format!(
                "indptr ends at {:?}, but there are {nnz} indices",
                self.indptr.last()
            ));
        }
        if self.data.len() != nnz {
            return bad(format!("data has {} values, indices {nnz}", self.data.len()));
        }
        if let Some(k) =
            self.indices.iter().position(|&i| usize::try_from(i).map_or(true, |i| i >= minor))
        {
            return bad(format!("index {} at position {k} is outside 0..{minor}", self.indices[k]));
        }
        Ok(())
    }

    /// The matrix as a dense row-major `rows × columns` vector (duplicate entries add up, as
    /// in scipy). Fails if [`validate`](Self::validate) does, or if the matrix has more than
    /// [`MAX_DENSE_ELEMENTS`] elements.
    pub fn to_dense_row_major(&self) -> Result<Vec<f64>, PickleError> {
        self.validate()?;
        let [rows, cols] = self.shape;
        let size =
            rows.checked_mul(cols).filter(|&n| n <= MAX_DENSE_ELEMENTS).ok_or_else(|| {
                PickleError::Malformed(format!(
                    "{} is too large to densify (limit {MAX_DENSE_ELEMENTS} elements)",
                    self.type_name()
                ))
            })?;
        let values = self.data.to_f64_vec_row_major()?;
        let mut dense = vec![0.0; size];
        // `validate` guarantees every pointer and index below is in range.
        for (major, bounds) in self.indptr.windows(2).enumerate() {
            let (start, end) = (bounds[0] as usize, bounds[1] as usize);
            for (&minor, &value) in self.indices[start..end].iter().zip(&values[start..end]) {
                let minor = minor as usize;
                let at = match self.format {
                    SparseFormat::Csc => minor * cols + major,
                    SparseFormat::Csr => major * cols + minor,
                };
                dense[at] += value;
            }
        }
        Ok(dense)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::{ArrayData, Dtype};

    fn matrix(
        format: SparseFormat,
        shape: [usize; 2],
        data: Vec<f64>,
        indices: Vec<i64>,
        indptr: Vec<i64>,
    ) -> SparseMatrix {
        let n = data.len();
        let data = NdArray {
            dtype: Dtype::F64,
            shape: vec![n],
            fortran_order: false,
            data: ArrayData::F64(data),
        };
        SparseMatrix { format, shape, data, indices, indptr }
    }

    #[test]
    fn csc_and_csr_densify_with_duplicates_summed() {
        // scipy.sparse.csc_matrix(([1., 2., 3., 4.], [0, 2, 1, 1], [0, 2, 2, 4]), shape=(3, 3))
        let csc = matrix(
            SparseFormat::Csc,
            [3, 3],
            vec![1., 2., 3., 4.],
            vec![0, 2, 1, 1],
            vec![0, 2, 2, 4],
        );
        assert_eq!(csc.to_dense_row_major().unwrap(), vec![1., 0., 0., 0., 0., 7., 2., 0., 0.]);
        let csr = SparseMatrix { format: SparseFormat::Csr, ..csc };
        assert_eq!(csr.to_dense_row_major().unwrap(), vec![1., 0., 2., 0., 0., 0., 0., 7., 0.]);
        assert_eq!(csr.type_name(), "scipy csr_matrix float64 (3, 3)");
    }

    #[test]
    fn inconsistent_structures_are_errors() {
        let ok = matrix(SparseFormat::Csc, [2, 2], vec![1., 2.], vec![0, 1], vec![0, 1, 2]);
        assert!(ok.validate().is_ok());
        let cases = [
            SparseMatrix { indptr: vec![0, 1], ..ok.clone() },
            SparseMatrix { indptr: vec![1, 1, 2], ..ok.clone() },
            SparseMatrix { indptr: vec![0, 2, 1], ..ok.clone() },
            SparseMatrix { indptr: vec![0, 1, 3], ..ok.clone() },
            SparseMatrix { indices: vec![0, 2], ..ok.clone() },
            SparseMatrix { indices: vec![0, -1], ..ok.clone() },
            matrix(SparseFormat::Csc, [2, 2], vec![1.], vec![0, 1], vec![0, 1, 2]),
            SparseMatrix {
                shape: [1 << 20, 1 << 20],
                indptr: vec![0; (1 << 20) + 1],
                indices: vec![],
                ..matrix(SparseFormat::Csc, [1, 1], vec![], vec![], vec![])
            },
        ];
        for case in cases {
            assert!(case.to_dense_row_major().is_err(), "{case:?}");
        }
    }
}
