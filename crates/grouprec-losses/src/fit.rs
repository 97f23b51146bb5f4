//! The objective of per-image fine-tuning for pseudo ground truth (paper §4, after EFT): the
//! released recipe of the same authors, CrowdRec's `pseudo_train` (`train_loss: SMPL_Loss
//! Keyp_Loss Height_Loss`, every term ×60 by `LossLoader`). Its terms differ from the training
//! objective's ([`crate::compute`]) in four ways, each taken from that code:
//!
//! | CrowdRec (`utils/loss_func.py`) | here |
//! |---|---|
//! | `SMPL_Loss.pose_Loss`: rotmat MSE against the chunk's **first-iteration prediction, detached**, ×5 | [`rotation_prior_loss`] |
//! | `SMPL_Loss.shape_Loss`: MSE of β against **zeros**, ×0.001 | [`shape_prior_loss`] |
//! | `Keyp_Loss`: conf-weighted MSE on **all 26 Halpe joints**, no drop threshold, in `(p − c) / b` box units, ×5 | [`keypoint_fit_loss`] |
//! | `Height_Loss`: std over the image's people of the **camera-frame pelvis** (Halpe 19) projected on the plain mean of their unit up vectors, ×0.001 | [`height_loss`] |
//!
//! `L = 60 · [5 · pose + 0.001 · shape + 5 · keypoints + 0.001 · height]` ([`FitWeights::crowdrec`]).

use burn::prelude::*;
use grouprec_smpl::joints::halpe;
use serde::{Deserialize, Serialize};

use crate::crowd::{image_membership, mean_image_std, up_and_hips};
use crate::mask::zero;

/// The terms' weights, the global ×60 included.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitWeights {
    /// [`rotation_prior_loss`].
    pub pose: f64,
    /// [`shape_prior_loss`].
    pub betas: f64,
    /// [`keypoint_fit_loss`].
    pub keypoints_2d: f64,
    /// [`height_loss`] (the crowd term).
    pub height: f64,
}

impl Default for FitWeights {
    fn default() -> Self {
        Self::crowdrec()
    }
}

impl FitWeights {
    /// CrowdRec's `pseudo_train`: 60 × (5, 0.001, 5, 0.001).
    pub fn crowdrec() -> Self {
        FitWeights {
            pose: 60.0 * 5.0,
            betas: 60.0 * 0.001,
            keypoints_2d: 60.0 * 5.0,
            height: 60.0 * 0.001,
        }
    }

    /// [`Self::crowdrec`] without the crowd term (each person fitted alone, as EFT does).
    pub fn without_crowd() -> Self {
        FitWeights { height: 0.0, ..Self::crowdrec() }
    }
}

/// What the objective reads of one batch of people (one image, or consecutive images' people
/// in `valid`'s row-major order, as [`crate::LossInput`]).
#[derive(Debug, Clone)]
pub struct FitInput {
    /// `[n, 24, 3, 3]` predicted joint rotations.
    pub pred_rotmat: Tensor<4>,
    /// `[n, 24, 3, 3]` the rotations the fit is held to (the first iteration's prediction);
    /// detached here, whatever the caller passes.
    pub prior_rotmat: Tensor<4>,
    /// `[n, 10]` predicted shape.
    pub pred_betas: Tensor<2>,
    /// `[n, 26, 2]` predicted Halpe keypoints in box units, `(pixel − box centre) / b`.
    pub pred_keypoints_2d: Tensor<3>,
    /// `[n, 26, 3]` the 2D keypoints to fit, `(x, y, confidence)`, in the same units.
    pub keypoints_2d: Tensor<3>,
    /// `[n, 26, 3]` predicted Halpe joints in the camera frame (translation included), m.
    pub pred_joints_cam: Tensor<3>,
    /// `[B, N]` 0/1: which rows belong to which image (see [`image_membership`]).
    pub valid: Tensor<2>,
}

/// Each term before its weight, and the weighted total.
#[derive(Debug, Clone)]
pub struct FitTerms {
    /// [`rotation_prior_loss`].
    pub pose: Tensor<1>,
    /// [`shape_prior_loss`].
    pub betas: Tensor<1>,
    /// [`keypoint_fit_loss`].
    pub keypoints_2d: Tensor<1>,
    /// [`height_loss`].
    pub height: Tensor<1>,
    /// `Σ weight · term`.
    pub total: Tensor<1>,
}

impl FitTerms {
    /// `(name, raw value)` of every term and the total, on the host.
    pub fn scalars(&self) -> Vec<(&'static str, f64)> {
        let v = |t: &Tensor<1>| t.clone().into_scalar::<f64>();
        vec![
            ("pose", v(&self.pose)),
            ("betas", v(&self.betas)),
            ("keypoints_2d", v(&self.keypoints_2d)),
            ("height", v(&self.height)),
            ("total", v(&self.total)),
        ]
    }
}

/// The fine-tuning objective: every term of [`FitInput`] and their weighted sum.
pub fn fit_loss(input: &FitInput, weights: &FitWeights) -> FitTerms {
    let pose = rotation_prior_loss(input.pred_rotmat.clone(), input.prior_rotmat.clone());
    let betas = shape_prior_loss(input.pred_betas.clone());
    let keypoints_2d =
        keypoint_fit_loss(input.pred_keypoints_2d.clone(), input.keypoints_2d.clone());
    let height = height_loss(input.pred_joints_cam.clone(), input.valid.clone());
    let total = pose.clone() * weights.pose
        + betas.clone() * weights.betas
        + keypoints_2d.clone() * weights.keypoints_2d
        + height.clone() * weights.height;
    FitTerms { pose, betas, keypoints_2d, height, total }
}

/// `pose_Loss` of the fit before its weight: the mean over `n · 24 · 3 · 3` elements of
/// `(R − R₀)²`, with `R₀` detached; 0 for no person.
///
/// # Shapes
/// - `pred_rotmat`, `prior_rotmat`: `[n, 24, 3, 3]`
/// - returns `[1]`
pub fn rotation_prior_loss(pred_rotmat: Tensor<4>, prior_rotmat: Tensor<4>) -> Tensor<1> {
    if pred_rotmat.dims()[0] == 0 {
        return zero(&pred_rotmat.device());
    }
    (pred_rotmat - prior_rotmat.detach()).square().mean()
}

/// `shape_Loss` of the fit before its weight: the mean of β² over `n · 10`; 0 for no person.
///
/// # Shapes
/// - `pred_betas`: `[n, 10]`
/// - returns `[1]`
pub fn shape_prior_loss(pred_betas: Tensor<2>) -> Tensor<1> {
    if pred_betas.dims()[0] == 0 {
        return zero(&pred_betas.device());
    }
    pred_betas.square().mean()
}

/// `Keyp_Loss` of the fit before its weight: the mean over `n · 26 · 2` of
/// `conf · (pred − target)²` on all 26 Halpe joints, with no threshold: a joint of confidence 0
/// adds nothing but still counts in the mean. 0 for no person.
///
/// # Shapes
/// - `pred`: `[n, 26, 2]`
/// - `target`: `[n, 26, 3]` (x, y, confidence)
/// - returns `[1]`
pub fn keypoint_fit_loss(pred: Tensor<3>, target: Tensor<3>) -> Tensor<1> {
    if pred.dims()[0] == 0 {
        return zero(&pred.device());
    }
    let conf = target.clone().narrow(2, 2, 1);
    let xy = target.narrow(2, 0, 2);
    (conf * (pred - xy).square()).mean()
}

/// `Height_Loss` before its weight: per image, `d_k = pelvis_k · l̄` with `pelvis_k` the
/// camera-frame Halpe pelvis (joint 19) and `l̄` the **plain** mean of the people's unit up
/// vectors (ankles' midpoint → head top), not renormalised and not detached; the image's term is
/// the unbiased standard deviation of its `d_k`, 0 with at most one person; the loss is the sum
/// over images divided by `B` (CrowdRec's batch is one image). A zero standard deviation has a
/// zero gradient.
///
/// # Shapes
/// - `joints_cam`: `[n, 26, 3]` camera-frame Halpe joints, `n = Σ valid`
/// - `valid`: `[B, N]` 0/1
/// - returns `[1]`
pub fn height_loss(joints_cam: Tensor<3>, valid: Tensor<2>) -> Tensor<1> {
    let [n, _, _] = joints_cam.dims();
    if n == 0 || valid.dims()[0] == 0 {
        return zero(&joints_cam.device());
    }
    let membership = image_membership(valid, n); // [B, n]
    let pelvis = joints_cam.clone().narrow(1, halpe::PELVIS, 1).reshape([n, 3]);
    let (up, _) = up_and_hips(joints_cam);
    let counts = membership.clone().sum_dim(1).clamp_min(1.0); // [B, 1]
    let mean_up = membership.clone().matmul(up) / counts; // [B, 3], not renormalised
    mean_image_std(membership, pelvis, mean_up)
}

#[cfg(test)]
mod tests {
    use burn::tensor::TensorData;

    use super::*;

    fn device() -> Device {
        grouprec_device::flex().autodiff()
    }

    /// Deterministic values in [−1, 1) (a small LCG: the crate has no RNG dependency).
    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    fn tensor<const D: usize>(v: &[f32], dims: [usize; D]) -> Tensor<D> {
        Tensor::from_data(TensorData::new(v.to_vec(), dims), &device())
    }

    fn scalar(t: Tensor<1>) -> f64 {
        t.into_scalar::<f64>()
    }

    /// Camera-frame Halpe joints of people standing upright (up = −y, the camera convention),
    /// pelvis at `pelvis_y[k]` below the camera centre, 5 m away.
    fn upright(pelvis_y: &[f32]) -> Vec<f32> {
        let mut j = vec![0.0f32; pelvis_y.len() * 26 * 3];
        for (k, y) in pelvis_y.iter().enumerate() {
            for i in 0..26 {
                let p = &mut j[(k * 26 + i) * 3..][..3];
                p[0] = k as f32;
                p[1] = *y;
                p[2] = 5.0;
            }
            let set = |j: &mut [f32], i: usize, dy: f32| j[(k * 26 + i) * 3 + 1] = y + dy;
            set(&mut j, halpe::LEFT_ANKLE, 0.9);
            set(&mut j, halpe::RIGHT_ANKLE, 0.9);
            set(&mut j, halpe::HEAD_TOP, -0.8);
        }
        j
    }

    #[test]
    fn each_term_equals_its_definition_and_the_total_their_weighted_sum() {
        let n = 3;
        let (r, r0) = (values(n * 216, 1), values(n * 216, 2));
        let betas = values(n * 10, 3);
        let kp = values(n * 52, 4);
        let mut target = values(n * 78, 5);
        for (i, c) in target.iter_mut().enumerate().filter(|(i, _)| i % 3 == 2) {
            *c = if i % 7 == 2 { 0.0 } else { c.abs() };
        }
        let joints = upright(&[0.1, -0.4, 0.7]);
        let input = FitInput {
            pred_rotmat: tensor(&r, [n, 24, 3, 3]),
            prior_rotmat: tensor(&r0, [n, 24, 3, 3]),
            pred_betas: tensor(&betas, [n, 10]),
            pred_keypoints_2d: tensor(&kp, [n, 26, 2]),
            keypoints_2d: tensor(&target, [n, 26, 3]),
            pred_joints_cam: tensor(&joints, [n, 26, 3]),
            valid: tensor(&[1.0, 1.0, 1.0, 0.0], [1, 4]),
        };
        let w = FitWeights::crowdrec();
        let terms = fit_loss(&input, &w);
        let sq = |a: f32, b: f32| ((a - b) as f64).powi(2);
        let pose: f64 = r.iter().zip(&r0).map(|(a, b)| sq(*a, *b)).sum::<f64>() / (n * 216) as f64;
        let shape: f64 = betas.iter().map(|b| (*b as f64).powi(2)).sum::<f64>() / (n * 10) as f64;
        let mut keyp = 0.0f64;
        for k in 0..n * 26 {
            let c = target[k * 3 + 2] as f64;
            keyp += c * (sq(kp[k * 2], target[k * 3]) + sq(kp[k * 2 + 1], target[k * 3 + 1]));
        }
        keyp /= (n * 26 * 2) as f64;
        // Everyone upright along −y: d_k = −pelvis_y, std of (0.1, −0.4, 0.7) unbiased.
        let ys = [0.1f64, -0.4, 0.7];
        let mean = ys.iter().sum::<f64>() / 3.0;
        let height = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
        let got: Vec<f64> = terms.scalars().into_iter().map(|(_, v)| v).collect();
        for (what, got, want) in [
            ("pose", got[0], pose),
            ("betas", got[1], shape),
            ("keypoints", got[2], keyp),
            ("height", got[3], height),
        ] {
            assert!((got - want).abs() <= 1e-5 * want.abs().max(1e-3), "{what}: {got} vs {want}");
        }
        let total =
            w.pose * got[0] + w.betas * got[1] + w.keypoints_2d * got[2] + w.height * got[3];
        assert!((got[4] - total).abs() <= 1e-5 * total, "total {} vs {total}", got[4]);
        assert_eq!((w.pose, w.betas, w.keypoints_2d, w.height), (300.0, 0.06, 300.0, 0.06));
    }

    #[test]
    fn the_rotation_prior_is_detached() {
        let n = 2;
        let pred = tensor(&values(n * 216, 7), [n, 24, 3, 3]).require_grad();
        let prior = tensor(&values(n * 216, 8), [n, 24, 3, 3]).require_grad();
        let grads = rotation_prior_loss(pred.clone(), prior.clone()).backward();
        let g = pred.grad(&grads).map(|g| g.abs().sum().into_scalar::<f64>());
        assert!(g.is_some_and(|g| g > 0.0), "the prediction gets a gradient: {g:?}");
        let g0 = prior.grad(&grads).map(|g| g.abs().sum().into_scalar::<f64>());
        assert!(g0.is_none_or(|g| g == 0.0), "no gradient into the prior: {g0:?}");
    }

    #[test]
    fn the_height_term_is_zero_on_a_common_ground_and_for_one_person() {
        let on_ground = tensor(&upright(&[0.3, 0.3, 0.3, 0.3]), [4, 26, 3]);
        let valid = tensor(&[1.0; 4], [1, 4]);
        assert!(scalar(height_loss(on_ground, valid)).abs() < 1e-6);
        let one = tensor(&upright(&[0.3]), [1, 26, 3]).require_grad();
        let loss = height_loss(one.clone(), tensor(&[1.0, 0.0], [1, 2]));
        assert_eq!(scalar(loss.clone()), 0.0);
        let g = one.grad(&loss.backward()).map(|g| g.abs().sum().into_scalar::<f64>());
        assert!(g.is_none_or(|g| g == 0.0 || g.is_finite()));
    }

    #[test]
    fn the_height_term_averages_images_and_reads_the_camera_frame_pelvis() {
        // Image 0: pelvises at y = 0 and 1 (std √0.5); image 1: at 0.2 and 0.2 (0).
        let joints = upright(&[0.0, 1.0, 0.2, 0.2]);
        let valid = tensor(&[1.0, 1.0, 1.0, 1.0], [2, 2]);
        let got = scalar(height_loss(tensor(&joints, [4, 26, 3]), valid.clone()));
        assert!((got - 0.5f64.sqrt() / 2.0).abs() < 1e-6, "{got}");
        // Moving a person's hips but not its pelvis changes nothing: the root is joint 19.
        let mut moved = joints.clone();
        moved[halpe::LEFT_HIP * 3 + 1] += 0.5;
        let same = scalar(height_loss(tensor(&moved, [4, 26, 3]), valid));
        assert!((same - got).abs() < 1e-7);
    }

    #[test]
    fn zero_confidence_keypoints_count_in_the_mean_but_add_nothing() {
        let pred = tensor(&[1.0; 52], [1, 26, 2]);
        let mut target = vec![0.0f32; 78];
        target[2] = 1.0; // joint 0 at the origin, confidence 1: (1² + 1²) / 52
        let got = scalar(keypoint_fit_loss(pred, tensor(&target, [1, 26, 3])));
        assert!((got - 2.0 / 52.0).abs() < 1e-7, "{got}");
    }
}
