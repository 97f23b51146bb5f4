//! The weighted linear least-squares camera-translation fit of the official data pipeline
//! (SPIN's `estimate_translation_np`, used for `gt_cam_t` by `create_data`).

use nalgebra::{Matrix3, Vector3};

/// Inputs of [`estimate_translation`]: body-frame 3D joints and their 2D observations.
#[derive(Debug, Clone, Copy)]
pub struct TranslationFit<'a> {
    /// 3D joints in the body frame (metres), no translation.
    pub joints_3d: &'a [[f64; 3]],
    /// 2D keypoints in full-image pixels.
    pub joints_2d: &'a [[f64; 2]],
    /// Confidence per joint; the fit weights each equation by `√conf`.
    pub confidence: &'a [f64],
    /// Focal length in pixels.
    pub focal: f64,
    /// Principal point `(cx, cy)` in pixels (the official code uses `(W/2, H/2)`).
    pub principal: [f64; 2],
}

/// Finds `t` such that `f·(X + t)_xy/(Z + t_z) + c ≈ x` in the weighted least-squares sense.
///
/// Each joint gives two linear equations in `t`:
/// `f·t_x + (c_x − x)·t_z = (x − c_x)·Z − f·X` (and the same for y). They are weighted by
/// `√conf` and solved through the 3×3 normal equations. Returns `[0, 0, 0]` when the system
/// is singular or the inputs have different lengths, as the official pipeline falls back to
/// zeros on failure.
pub fn estimate_translation(fit: &TranslationFit<'_>) -> [f64; 3] {
    let n = fit.joints_3d.len();
    if fit.joints_2d.len() != n || fit.confidence.len() != n {
        return [0.0; 3];
    }
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for ((p3, p2), &conf) in fit.joints_3d.iter().zip(fit.joints_2d).zip(fit.confidence) {
        let w2 = conf.max(0.0); // (√conf)² — the weight enters the normal equations squared.
        for axis in 0..2 {
            let mut q = Vector3::zeros();
            q[axis] = fit.focal;
            q[2] = fit.principal[axis] - p2[axis];
            let c = (p2[axis] - fit.principal[axis]) * p3[2] - fit.focal * p3[axis];
            a += q * q.transpose() * w2;
            b += q * c * w2;
        }
    }
    match a.lu().solve(&b) {
        Some(t) if t.iter().all(|x| x.is_finite()) => [t.x, t.y, t.z],
        _ => [0.0; 3],
    }
}
