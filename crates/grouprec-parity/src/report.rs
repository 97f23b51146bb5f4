//! Parity rows, the relative-L2 measure, and the printed table.

use std::fmt;

use burn::prelude::*;

use crate::GoldenTensor;

/// `‖ours − ref‖ / ‖ref‖` (or `‖ours‖` when the reference is exactly zero). A shape mismatch
/// or a non-finite value gives `+∞`, which fails every tolerance.
pub fn relative_l2(ours: &[f32], reference: &[f32]) -> f64 {
    if ours.len() != reference.len() {
        return f64::INFINITY;
    }
    let (mut diff, mut norm) = (0.0f64, 0.0f64);
    for (&a, &b) in ours.iter().zip(reference) {
        let (a, b) = (f64::from(a), f64::from(b));
        diff += (a - b) * (a - b);
        norm += b * b;
    }
    let err = if norm > 0.0 { (diff / norm).sqrt() } else { diff.sqrt() };
    if err.is_finite() { err } else { f64::INFINITY }
}

/// One compared output.
#[derive(Debug, Clone, PartialEq)]
pub struct ParityRow {
    /// Golden file stem (plus a variant in brackets, e.g. `smpl_golden[npz]`).
    pub golden: String,
    /// Output key.
    pub key: String,
    /// Relative L2 error.
    pub error: f64,
    /// Tolerance on that error.
    pub tolerance: f64,
}

impl ParityRow {
    /// Compares a tensor with its golden; shapes must match exactly.
    pub fn compare<const D: usize>(
        golden: impl Into<String>,
        key: impl Into<String>,
        ours: Tensor<D>,
        reference: &GoldenTensor,
        tolerance: f64,
    ) -> Self {
        let shape_ok = ours.dims().as_slice() == reference.shape.as_slice();
        let values: Vec<f32> = ours.into_data().iter::<f32>().collect();
        let error = if shape_ok { relative_l2(&values, &reference.data) } else { f64::INFINITY };
        Self { golden: golden.into(), key: key.into(), error, tolerance }
    }

    /// Whether the error is within tolerance.
    pub fn pass(&self) -> bool {
        self.error <= self.tolerance
    }
}

/// The result of a parity run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParityReport {
    /// Compared outputs.
    pub rows: Vec<ParityRow>,
    /// Golden files found but not checked, each with the reason (e.g. `x_golden (not
    /// implemented yet)`).
    pub skipped: Vec<String>,
}

impl ParityReport {
    /// True when there is at least one row and every row passes.
    pub fn all_pass(&self) -> bool {
        !self.rows.is_empty() && self.rows.iter().all(ParityRow::pass)
    }

    /// The rows that fail.
    pub fn failures(&self) -> Vec<&ParityRow> {
        self.rows.iter().filter(|r| !r.pass()).collect()
    }

    /// Every tolerance raised to at least `floor` — the report of a run in a lower precision
    /// than the goldens' f32 ([`precision_floor`]).
    #[must_use]
    pub fn with_tolerance_floor(mut self, floor: f64) -> Self {
        for row in &mut self.rows {
            row.tolerance = row.tolerance.max(floor);
        }
        self
    }
}

/// The least tolerance of a parity run computed in `precision`: none in f32 (the goldens'
/// type), else 40 unit roundoffs of the type (f16: 40 · 2⁻¹¹ ≈ 2.0e-2, bf16: 40 · 2⁻⁸ ≈
/// 0.16). A network's relative output error in a low precision grows with its depth and the
/// conditioning of its layers; tens of roundoffs is what a ResNet- or HRNet-deep f16 network
/// keeps, and a bug (a wrong layer, a lost term) is far above it.
pub fn precision_floor(precision: grouprec_device::FloatPrecision) -> f64 {
    use grouprec_device::FloatPrecision::{Bf16, F16, F32};
    match precision {
        F32 => 0.0,
        F16 => 40.0 * 2f64.powi(-11),
        Bf16 => 40.0 * 2f64.powi(-8),
    }
}

impl fmt::Display for ParityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let gw = self.rows.iter().map(|r| r.golden.len()).max().unwrap_or(6).max(6);
        let kw = self.rows.iter().map(|r| r.key.len()).max().unwrap_or(3).max(3);
        writeln!(f, "| {:gw$} | {:kw$} | rel. L2 error | tolerance | result |", "golden", "key")?;
        writeln!(
            f,
            "|{}|{}|---------------|-----------|--------|",
            "-".repeat(gw + 2),
            "-".repeat(kw + 2)
        )?;
        for r in &self.rows {
            let result = if r.pass() { "pass" } else { "FAIL" };
            writeln!(
                f,
                "| {:gw$} | {:kw$} | {:13.3e} | {:9.0e} | {result:6} |",
                r.golden, r.key, r.error, r.tolerance
            )?;
        }
        for s in &self.skipped {
            writeln!(f, "skipped: {s}")?;
        }
        let failed = self.failures().len();
        write!(
            f,
            "{} rows, {} passed, {failed} failed, {} goldens skipped",
            self.rows.len(),
            self.rows.len() - failed,
            self.skipped.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_l2_cases() {
        assert_eq!(relative_l2(&[1.0, 2.0], &[1.0, 2.0]), 0.0);
        assert!((relative_l2(&[3.0, 0.0], &[0.0, 4.0]) - 1.25).abs() < 1e-12);
        assert_eq!(relative_l2(&[0.5], &[0.0]), 0.5);
        assert_eq!(relative_l2(&[1.0], &[1.0, 2.0]), f64::INFINITY);
        assert_eq!(relative_l2(&[f32::NAN], &[1.0]), f64::INFINITY);
    }

    #[test]
    fn empty_report_does_not_pass() {
        assert!(!ParityReport::default().all_pass());
        let row = ParityRow { golden: "g".into(), key: "k".into(), error: 2e-5, tolerance: 1e-5 };
        let report = ParityReport { rows: vec![row], skipped: vec![] };
        assert!(!report.all_pass());
        assert!(report.to_string().contains("FAIL"));
        // an f16 run holds every row to at least its floor; f32 changes nothing
        use grouprec_device::FloatPrecision;
        assert_eq!(
            report.clone().with_tolerance_floor(precision_floor(FloatPrecision::F32)),
            report
        );
        let half = report.with_tolerance_floor(precision_floor(FloatPrecision::F16));
        assert!(half.all_pass());
        assert!((half.rows[0].tolerance - 0.01953125).abs() < 1e-12);
        assert!((precision_floor(FloatPrecision::Bf16) - 0.15625).abs() < 1e-12);
    }
}
