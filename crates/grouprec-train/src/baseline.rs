//! The floor every trained model must clear: predicting each test person as the training
//! split's mean person, scored by the trainer's own metrics over the same test batches.
//!
//! The mean person is each joint's mean rotation (the chordal L2 mean: the training
//! rotations' average matrix projected back onto SO(3) by its SVD), the mean shape, and the
//! mean camera translation (in practice the mean depth), over every training person with
//! SMPL ground truth. A model that reads nothing from its input can reach it; one that learns
//! anything from the pixels lies well below it. MPJPE, PA-MPJPE and PVE are
//! translation-free, so the mean translation shows only in the translation column.

use burn::prelude::*;
use grouprec_data::sample::Batch;
use nalgebra::{Matrix3, SVD};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::step::{EvalBody, EvalSummary, Scores};
use crate::synthetic::axis_angle_to_matrix;
use crate::trainer::SampleSet;

/// The report row of [`mean_baseline`].
pub const LABEL: &str = "training-set mean";

/// SMPL joints.
const JOINTS: usize = 24;

/// The training split's mean person ([`MeanPerson::of`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeanPerson {
    /// Each joint's mean rotation, row-major 3 × 3 (24).
    pub rotations: Vec<[f64; 9]>,
    /// The mean betas.
    pub betas: Vec<f64>,
    /// The mean camera translation (m).
    pub translation: [f64; 3],
    /// Training people it is the mean of.
    pub people: usize,
}

/// The mean person's test numbers ([`mean_baseline`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeanBaseline {
    /// What was predicted.
    pub mean: MeanPerson,
    /// Its test numbers.
    pub test: EvalSummary,
}

/// The nearest rotation to `m` in the Frobenius norm (`U Vᵀ`, with the sign of the last
/// singular direction flipped where that would be a reflection).
pub fn project_to_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = SVD::new(*m, true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else { return Matrix3::identity() };
    let r = u * v_t;
    if r.determinant() >= 0.0 {
        return r;
    }
    // nalgebra does not sort the singular values: flip the smallest one's direction.
    let k = (0..3)
        .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
        .unwrap_or(2);
    let mut flip = Matrix3::identity();
    flip[(k, k)] = -1.0;
    u * flip * v_t
}

impl MeanPerson {
    /// The mean of the people with SMPL ground truth in `batches`.
    pub fn of(
        batches: impl Iterator<Item = Result<Batch, grouprec_data::DataError>>,
    ) -> Result<Option<Self>, TrainError> {
        let mut rot = vec![Matrix3::<f64>::zeros(); JOINTS];
        let mut betas: Vec<f64> = Vec::new();
        let mut translation = [0.0; 3];
        let mut people = 0usize;
        for batch in batches {
            let batch = batch?;
            let nb = batch.gt_betas.len() / batch.has_smpl.len().max(1);
            for r in 0..batch.has_smpl.len() {
                if batch.valid[r] < 0.5 || batch.has_smpl[r] < 0.5 {
                    continue;
                }
                let pose = &batch.gt_pose[r * JOINTS * 3..(r + 1) * JOINTS * 3];
                for (j, sum) in rot.iter_mut().enumerate() {
                    let aa = [0, 1, 2].map(|a| f64::from(pose[3 * j + a]));
                    let m = axis_angle_to_matrix(&aa);
                    *sum += Matrix3::from_fn(|a, b| m[a][b]);
                }
                betas.resize(nb, 0.0);
                for (s, &b) in betas.iter_mut().zip(&batch.gt_betas[r * nb..(r + 1) * nb]) {
                    *s += f64::from(b);
                }
                for (a, t) in translation.iter_mut().enumerate() {
                    *t += f64::from(batch.gt_cam_t[3 * r + a]);
                }
                people += 1;
            }
        }
        if people == 0 {
            return Ok(None);
        }
        let k = 1.0 / people as f64;
        let rotations = rot
            .iter()
            .map(|m| {
                let r = project_to_rotation(&(m * k));
                [0, 1, 2, 3, 4, 5, 6, 7, 8].map(|i| r[(i / 3, i % 3)])
            })
            .collect();
        Ok(Some(Self {
            rotations,
            betas: betas.iter().map(|b| b * k).collect(),
            translation: translation.map(|t| t * k),
            people,
        }))
    }

    /// Scores the mean person as every person's prediction over `batches`, as
    /// [`crate::step::evaluate`] scores a model.
    pub fn score(
        &self,
        batches: impl Iterator<Item = Result<Batch, grouprec_data::DataError>>,
        body: &EvalBody,
        device: &Device,
    ) -> Result<EvalSummary, TrainError> {
        let rot: Vec<f32> = self.rotations.iter().flatten().map(|&v| v as f32).collect();
        // The first 10 betas, as the head predicts them.
        let mut betas: Vec<f32> = self.betas.iter().map(|&b| b as f32).collect();
        betas.resize(10, 0.0);
        let mut scores = Scores::default();
        for batch in batches {
            let batch = batch?;
            let n = batch.num_people();
            if n == 0 {
                continue;
            }
            let rotmats = Tensor::<1>::from_floats(rot.as_slice(), device)
                .reshape([1, JOINTS, 3, 3])
                .repeat_dim(0, n);
            let b = Tensor::<1>::from_floats(betas.as_slice(), device)
                .reshape([1, 10])
                .repeat_dim(0, n);
            let targets = scores.add_smpl(&batch, rotmats, b, body, device)?;
            let t = self.translation.map(|v| v as f32);
            let cam_t =
                Tensor::<1>::from_floats(t.as_slice(), device).reshape([1, 3]).repeat_dim(0, n);
            scores.add_translation(cam_t, &targets);
        }
        Ok(scores.summary())
    }
}

/// The training split's mean person scored on the test split (`None` without SMPL ground
/// truth in training or without a test split), batched as the trained model is tested.
pub fn mean_baseline(
    train: &SampleSet,
    test: &SampleSet,
    batch_size: usize,
    padding: grouprec_data::sample::Padding,
    body: &EvalBody,
    device: &Device,
) -> Result<Option<MeanBaseline>, TrainError> {
    if test.is_empty() {
        return Ok(None);
    }
    let Some(mean) = MeanPerson::of(train.batches(None, batch_size, padding).1)? else {
        return Ok(None);
    };
    let test = mean.score(test.batches(None, batch_size, padding).1, body, device)?;
    Ok(Some(MeanBaseline { mean, test }))
}

#[cfg(test)]
#[path = "baseline_tests.rs"]
mod tests;
