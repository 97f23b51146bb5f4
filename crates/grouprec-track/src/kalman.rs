//! ByteTrack's `KalmanFilter` (`yolox/tracker/kalman_filter.py`, from DeepSORT): an
//! 8-dimensional constant-velocity model of a box `(x, y, a, h, vx, vy, va, vh)` — centre,
//! aspect ratio `w / h`, height and their velocities — observed as `(x, y, a, h)`, with noise
//! proportional to the box height. All in `f64`, as numpy computes it.

use nalgebra::{SMatrix, SVector};

/// The state's mean.
pub type Mean = SVector<f64, 8>;
/// The state's covariance.
pub type Covariance = SMatrix<f64, 8, 8>;
/// A measurement `(x, y, a, h)`.
pub type Measurement = SVector<f64, 4>;

/// Position noise per unit of height (`_std_weight_position`).
pub const STD_WEIGHT_POSITION: f64 = 1.0 / 20.0;
/// Velocity noise per unit of height (`_std_weight_velocity`).
pub const STD_WEIGHT_VELOCITY: f64 = 1.0 / 160.0;

fn diagonal_of_squares<const N: usize>(std: [f64; N]) -> SMatrix<f64, N, N> {
    SMatrix::<f64, N, N>::from_diagonal(&SVector::<f64, N>::from(std.map(|s| s * s)))
}

/// The motion matrix `F` (`dt` = 1 frame).
fn motion() -> Covariance {
    let mut f = Covariance::identity();
    for i in 0..4 {
        f[(i, 4 + i)] = 1.0;
    }
    f
}

/// The observation matrix `H` = `[I₄ 0]`.
fn observation() -> SMatrix<f64, 4, 8> {
    SMatrix::<f64, 4, 8>::identity()
}

/// `initiate`: a new track's state from its first measurement, velocities 0.
pub fn initiate(measurement: &Measurement) -> (Mean, Covariance) {
    let mut mean = Mean::zeros();
    mean.fixed_rows_mut::<4>(0).copy_from(measurement);
    let h = measurement[3];
    let (p, v) = (2.0 * STD_WEIGHT_POSITION * h, 10.0 * STD_WEIGHT_VELOCITY * h);
    (mean, diagonal_of_squares([p, p, 1e-2, p, v, v, 1e-5, v]))
}

/// `predict` (and each row of `multi_predict`): one frame of constant velocity; the process
/// noise is taken from the height before the step.
pub fn predict(mean: &Mean, covariance: &Covariance) -> (Mean, Covariance) {
    let h = mean[3];
    let (p, v) = (STD_WEIGHT_POSITION * h, STD_WEIGHT_VELOCITY * h);
    let noise = diagonal_of_squares([p, p, 1e-2, p, v, v, 1e-5, v]);
    let f = motion();
    (f * mean, f * covariance * f.transpose() + noise)
}

/// `project`: the state in measurement space, with the measurement noise added.
pub fn project(mean: &Mean, covariance: &Covariance) -> (Measurement, SMatrix<f64, 4, 4>) {
    let h = mean[3];
    let p = STD_WEIGHT_POSITION * h;
    let noise = diagonal_of_squares([p, p, 1e-1, p]);
    let o = observation();
    (o * mean, o * covariance * o.transpose() + noise)
}

/// `update`: the correction by a measurement, the Kalman gain solved through the Cholesky
/// factor of the innovation covariance (`scipy.linalg.cho_solve`). `None` when that
/// covariance is not positive definite (a degenerate box), where scipy would raise.
pub fn update(
    mean: &Mean,
    covariance: &Covariance,
    measurement: &Measurement,
) -> Option<(Mean, Covariance)> {
    let (projected, projected_cov) = project(mean, covariance);
    let cholesky = projected_cov.cholesky()?;
    // K = P Hᵀ S⁻¹, solved as (S⁻¹ (P Hᵀ)ᵀ)ᵀ.
    let pht = covariance * observation().transpose();
    let gain = cholesky.solve(&pht.transpose()).transpose();
    let innovation = measurement - projected;
    let mean = mean + gain * innovation;
    let covariance = covariance - gain * projected_cov * gain.transpose();
    Some((mean, covariance))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn a_still_box_stays_and_its_uncertainty_grows_then_shrinks() {
        let z = Measurement::new(100.0, 200.0, 0.5, 80.0);
        let (m, p) = initiate(&z);
        assert_eq!(m.fixed_rows::<4>(0), z);
        assert_eq!(m.fixed_rows::<4>(4), SVector::<f64, 4>::zeros());
        // the initial standard deviations: 2/20·h for position, 10/160·h for velocity
        assert!((p[(0, 0)] - (0.1f64 * 80.0).powi(2)).abs() < 1e-12);
        assert!((p[(4, 4)] - (10.0f64 / 160.0 * 80.0).powi(2)).abs() < 1e-12);
        let (m2, p2) = predict(&m, &p);
        assert_eq!(m2, m, "zero velocity: the mean stays");
        assert!(p2[(0, 0)] > p[(0, 0)] && p2[(0, 4)] > 0.0, "uncertainty grows, x and vx couple");
        let (m3, p3) = update(&m2, &p2, &z).unwrap();
        assert!((m3 - m).norm() < 1e-9, "the same measurement keeps the state");
        assert!(p3[(0, 0)] < p2[(0, 0)], "a measurement shrinks the uncertainty");
    }

    #[test]
    fn a_moving_box_is_followed_and_its_velocity_learned() {
        let (mut m, mut p) = initiate(&Measurement::new(0.0, 0.0, 0.5, 100.0));
        for t in 1..=30 {
            (m, p) = predict(&m, &p);
            (m, p) =
                update(&m, &p, &Measurement::new(5.0 * f64::from(t), 0.0, 0.5, 100.0)).unwrap();
        }
        assert!((m[4] - 5.0).abs() < 0.1, "vx = {}", m[4]);
        assert!((m[0] - 150.0).abs() < 1.0, "x = {}", m[0]);
    }
}
