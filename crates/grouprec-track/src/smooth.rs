//! Temporal smoothing of what is predicted per track: the One-Euro filter (Casiez, Roussel and
//! Vogel, CHI 2012) — a first-order low-pass filter whose cutoff rises with the signal's speed,
//! so slow motion loses its jitter and fast motion keeps up — for scalars and, on the unit
//! quaternion sphere, for rotations (each step a slerp towards the new sample; the speed is
//! the angle between samples per second). Samples may be unevenly spaced (frames where a
//! track was missed): each step uses its own time difference.

use nalgebra::UnitQuaternion;

/// The filter's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuro {
    /// Cutoff frequency at rest (Hz): lower = smoother, more lag at low speed.
    pub min_cutoff: f64,
    /// Cutoff increase per unit of speed (unit/s): higher = less lag in fast motion.
    pub beta: f64,
    /// Cutoff of the speed estimate (Hz).
    pub d_cutoff: f64,
}

impl Default for OneEuro {
    /// 1 Hz at rest, β 0.5, speed cutoff 1 Hz.
    fn default() -> Self {
        Self { min_cutoff: 1.0, beta: 0.5, d_cutoff: 1.0 }
    }
}

impl OneEuro {
    /// Checks the parameters: cutoffs finite and > 0, β finite and ≥ 0.
    pub fn validate(&self) -> Result<(), String> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let valid =
            ok(self.min_cutoff) && ok(self.d_cutoff) && self.beta.is_finite() && self.beta >= 0.0;
        if !valid {
            return Err(format!(
                "One-Euro min_cutoff {} and d_cutoff {} must be > 0, beta {} ≥ 0",
                self.min_cutoff, self.d_cutoff, self.beta
            ));
        }
        Ok(())
    }
}

/// The smoothing factor of a first-order low-pass filter of `cutoff` Hz over `dt` seconds.
fn alpha(cutoff: f64, dt: f64) -> f64 {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff);
    1.0 / (1.0 + tau / dt)
}

/// The time steps of `times`; a step that does not advance is taken as the smallest positive.
fn steps(times: &[f64]) -> impl Iterator<Item = f64> + '_ {
    times.windows(2).map(|w| w[1] - w[0]).map(|dt| if dt > 0.0 { dt } else { f64::EPSILON })
}

/// One-Euro over a scalar signal sampled at `times` (seconds); the first sample is kept.
///
/// # Panics
/// When `values` and `times` differ in length.
pub fn one_euro(values: &[f64], times: &[f64], p: OneEuro) -> Vec<f64> {
    assert_eq!(values.len(), times.len(), "one sample time per value");
    let Some(&first) = values.first() else { return Vec::new() };
    let mut out = Vec::with_capacity(values.len());
    out.push(first);
    let (mut x, mut dx) = (first, 0.0);
    for (&v, dt) in values[1..].iter().zip(steps(times)) {
        let raw_dx = (v - x) / dt;
        dx += alpha(p.d_cutoff, dt) * (raw_dx - dx);
        let cutoff = p.min_cutoff + p.beta * dx.abs();
        x += alpha(cutoff, dt) * (v - x);
        out.push(x);
    }
    out
}

/// One-Euro over rotations sampled at `times` (seconds): each step slerps the estimate
/// towards the sample (on the nearer of `q` and `−q`); the speed is the angle between them
/// per second. The first sample is kept.
///
/// # Panics
/// When `rotations` and `times` differ in length.
pub fn one_euro_rotations(
    rotations: &[UnitQuaternion<f64>],
    times: &[f64],
    p: OneEuro,
) -> Vec<UnitQuaternion<f64>> {
    assert_eq!(rotations.len(), times.len(), "one sample time per rotation");
    let Some(&first) = rotations.first() else { return Vec::new() };
    let mut out = Vec::with_capacity(rotations.len());
    out.push(first);
    let (mut x, mut speed) = (first, 0.0);
    for (&q, dt) in rotations[1..].iter().zip(steps(times)) {
        let raw_speed = x.angle_to(&q) / dt;
        speed += alpha(p.d_cutoff, dt) * (raw_speed - speed);
        let a = alpha(p.min_cutoff + p.beta * speed.abs(), dt);
        // Opposite quaternions are the same rotation: slerp along the shorter arc.
        let target = if x.coords.dot(&q.coords) < 0.0 {
            UnitQuaternion::new_unchecked(-q.into_inner())
        } else {
            q
        };
        x = x.try_slerp(&target, a, 1e-12).unwrap_or(target);
        out.push(x);
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use nalgebra::Vector3;

    /// Mean |second difference| of a signal: its jitter.
    fn jitter(v: &[f64]) -> f64 {
        v.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).sum::<f64>() / (v.len() - 2) as f64
    }

    fn noise(i: usize) -> f64 {
        // a fixed pseudo-random sequence in [-1, 1]
        ((i as f64 * 12.9898).sin() * 43_758.545_3).rem_euclid(1.0) * 2.0 - 1.0
    }

    #[test]
    fn jitter_is_removed_and_a_slow_signal_kept() {
        let times: Vec<f64> = (0..300).map(|i| f64::from(i) / 30.0).collect();
        let truth: Vec<f64> = times.iter().map(|t| (0.5 * t).sin()).collect();
        let noisy: Vec<f64> = truth.iter().enumerate().map(|(i, v)| v + 0.1 * noise(i)).collect();
        let smooth = one_euro(&noisy, &times, OneEuro::default());
        assert!(
            jitter(&smooth) < 0.2 * jitter(&noisy),
            "{} vs {}",
            jitter(&smooth),
            jitter(&noisy)
        );
        let err = |v: &[f64]| {
            v.iter().zip(&truth).skip(30).map(|(a, b)| (a - b).abs()).sum::<f64>() / 270.0
        };
        assert!(err(&smooth) < err(&noisy), "{} vs {}", err(&smooth), err(&noisy));
        // a constant stays, the first sample is kept, an empty signal is empty
        assert_eq!(one_euro(&[2.0; 5], &times[..5], OneEuro::default()), [2.0; 5]);
        assert!(one_euro(&[], &[], OneEuro::default()).is_empty());
    }

    #[test]
    fn beta_lets_fast_motion_through() {
        let times: Vec<f64> = (0..60).map(|i| f64::from(i) / 30.0).collect();
        let ramp: Vec<f64> = times.iter().map(|t| 3.0 * t).collect(); // 3 units/s
        let lag = |beta: f64| {
            let s = one_euro(&ramp, &times, OneEuro { beta, ..OneEuro::default() });
            ramp[59] - s[59]
        };
        assert!(lag(2.0) < 0.5 * lag(0.0), "{} vs {}", lag(2.0), lag(0.0));
    }

    #[test]
    fn rotations_are_smoothed_on_the_sphere_whatever_the_quaternion_sign() {
        let times: Vec<f64> = (0..200).map(|i| f64::from(i) / 30.0).collect();
        let truth: Vec<UnitQuaternion<f64>> = times
            .iter()
            .map(|t| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.05 * t))
            .collect();
        let noisy: Vec<UnitQuaternion<f64>> = truth
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let wobble = UnitQuaternion::from_scaled_axis(
                    Vector3::new(noise(3 * i), noise(3 * i + 1), noise(3 * i + 2)) * 0.03,
                );
                let q = wobble * q;
                // every other sample written as −q, the same rotation
                if i % 2 == 0 { q } else { UnitQuaternion::new_unchecked(-q.into_inner()) }
            })
            .collect();
        // β small: the noise's own frame-to-frame speed (≈ 1.5 rad/s) would open the filter
        let p = OneEuro { beta: 0.1, ..OneEuro::default() };
        let smooth = one_euro_rotations(&noisy, &times, p);
        let err = |v: &[UnitQuaternion<f64>]| {
            v.iter().zip(&truth).skip(30).map(|(a, b)| a.angle_to(b)).sum::<f64>() / 170.0
        };
        assert!(err(&smooth) < 0.6 * err(&noisy), "{} vs {}", err(&smooth), err(&noisy));
        let step = |v: &[UnitQuaternion<f64>]| {
            v.windows(2).map(|w| w[0].angle_to(&w[1])).sum::<f64>() / (v.len() - 1) as f64
        };
        assert!(step(&smooth) < 0.5 * step(&noisy), "{} vs {}", step(&smooth), step(&noisy));
        assert!(OneEuro { min_cutoff: 0.0, ..OneEuro::default() }.validate().is_err());
        assert!(OneEuro::default().validate().is_ok());
    }
}
