//! Similarity (Procrustes) alignment, SPIN's `compute_similarity_transform_batch` as used by
//! the official `PA_MPJPE` (`loss_func.py`).
//!
//! Runs on the host in `f64` with nalgebra's SVD: the official code also runs it on the CPU, and
//! the alignment is an evaluation step, never differentiated.

use burn::prelude::*;
use nalgebra::{Matrix3, Vector3};

/// `x ↦ scale · R x + t`, the similarity that best maps one point set onto another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// Isotropic scale.
    pub scale: f64,
    /// Proper rotation (det = +1).
    pub rotation: Matrix3<f64>,
    /// Translation.
    pub translation: Vector3<f64>,
}

impl Similarity {
    /// Applies the transform to one point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector3::from(p) * self.scale + self.translation;
        [q.x, q.y, q.z]
    }
}

/// The least-squares similarity mapping `source` onto `target` (Umeyama / Kabsch with scale).
///
/// Steps as in the official code: centre both sets; `K = X₁X₂ᵀ`; `K = UΣVᵀ`;
/// `R = V·diag(1, 1, sign det(UVᵀ))·Uᵀ` (reflection fix); `scale = tr(RK)/Σ‖X₁‖²`;
/// `t = μ₂ − scale·Rμ₁`. A degenerate source (all points equal) gives scale 0 and maps every
/// point onto the target centroid, which is the least-squares answer.
///
/// # Panics
/// If the two sets differ in length or are empty.
pub fn similarity_transform(source: &[[f64; 3]], target: &[[f64; 3]]) -> Similarity {
    assert_eq!(source.len(), target.len(), "procrustes: point sets differ in length");
    assert!(!source.is_empty(), "procrustes: empty point set");
    let n = source.len() as f64;
    let mean =
        |pts: &[[f64; 3]]| pts.iter().fold(Vector3::zeros(), |acc, p| acc + Vector3::from(*p)) / n;
    let (mu1, mu2) = (mean(source), mean(target));
    let mut k = Matrix3::zeros();
    let mut var1 = 0.0;
    for (p, q) in source.iter().zip(target) {
        let x1 = Vector3::from(*p) - mu1;
        let x2 = Vector3::from(*q) - mu2;
        k += x1 * x2.transpose();
        var1 += x1.norm_squared();
    }
    let svd = k.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        // nalgebra always returns both factors when asked; keep a defined fallback anyway.
        _ => (Matrix3::identity(), Matrix3::identity()),
    };
    let v = v_t.transpose();
    let sign = if (u * v_t).determinant() < 0.0 { -1.0 } else { 1.0 };
    let z = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, sign));
    let rotation = v * z * u.transpose();
    let scale = if var1 > 0.0 { (rotation * k).trace() / var1 } else { 0.0 };
    let translation = mu2 - rotation * mu1 * scale;
    Similarity { scale, rotation, translation }
}

/// Aligns `source` onto `target` with [`similarity_transform`] and returns the moved points.
pub fn procrustes_align_host(source: &[[f64; 3]], target: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let t = similarity_transform(source, target);
    source.iter().map(|p| t.apply(*p)).collect()
}

/// Batched Procrustes alignment of `pred` onto `target` (per sample), on the host.
///
/// The result is a constant (no gradient flows through it), on `pred`'s device.
///
/// # Shapes
/// - `pred`, `target`: `[n, j, 3]`
/// - returns `[n, j, 3]`
pub fn procrustes_align(pred: Tensor<3>, target: Tensor<3>) -> Tensor<3> {
    let [n, j, _] = pred.dims();
    let device = pred.device();
    let to_points = |t: Tensor<3>| -> Vec<[f64; 3]> {
        let flat: Vec<f64> = t.into_data().iter::<f64>().collect();
        flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    };
    let (p, q) = (to_points(pred), to_points(target));
    let mut out = Vec::with_capacity(n * j * 3);
    if j > 0 {
        for (ps, qs) in p.chunks_exact(j).zip(q.chunks_exact(j)) {
            for a in procrustes_align_host(ps, qs) {
                out.extend(a.iter().map(|&x| x as f32));
            }
        }
    }
    Tensor::<1>::from_floats(out.as_slice(), &device).reshape([n, j, 3])
}
