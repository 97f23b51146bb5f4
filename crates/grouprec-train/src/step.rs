//! One batch through the model and the losses, and the validation metrics of a sample set.

use burn::prelude::*;
use grouprec_data::DataError;
use grouprec_data::sample::{Batch, GtTargets};
use grouprec_eval::BatchInput;
use grouprec_eval::metrics::{
    LspInput, PanopticInput, PerPerson, PveAlignment, PveInput, hybrid_h36m_joints,
    mean_of_batch_means, mpjpe_h36m, mpjpe_lsp, pa_mpjpe_lsp, pve,
};
use grouprec_eval::{AnnotatedPoses, Poses};
use grouprec_losses::LossInput;
use grouprec_model::full::GroupRec;
use grouprec_model::{GumbelNoise, Prediction};
use grouprec_smpl::Smpl;
use serde::{Deserialize, Serialize};

use crate::TrainError;

/// The losses' input: a decoded prediction and the batch's ground truth (same valid rows).
pub fn loss_input(targets: GtTargets, pred: &Prediction) -> LossInput {
    LossInput {
        pred_rotmat: pred.pred_rotmat.clone(),
        pred_betas: pred.pred_shape.clone(),
        pred_keypoints_2d: pred.pred_keypoints_2d.clone(),
        pred_vertices: pred.pred_verts.clone(),
        pred_joints: pred.pred_joints.clone(),
        pred_cam_t: pred.pred_cam_t.clone(),
        gt_pose: targets.gt_pose,
        gt_betas: targets.gt_betas,
        gt_keypoints_2d: targets.gt_keypoints_2d,
        gt_vertices: targets.gt_vertices,
        gt_joints: targets.gt_joints,
        gt_cam_t: Some(targets.gt_cam_t),
        has_smpl: targets.has_smpl,
        has_3d: targets.has_3d,
        valid: targets.valid,
    }
}

/// Validation / test numbers of a sample set (official aggregation: mean of batch means).
///
/// Samples with Halpe-26 ground truth are scored with the official `MPJPE` / `PA_MPJPE`
/// (LSP-14, hip-aligned) and PVE; samples with H36M-17 ground truth (the official Panoptic
/// annotations) with the official `MPJPE_H36M_instance` on hybrid joints regressed from the
/// predicted mesh, reported as `mpjpe`. Other layouts are not scored here (`grouprec eval`
/// has every protocol).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// MPJPE, mm: LSP-14 hip-aligned, or the hybrid H36M-17 of Panoptic.
    pub mpjpe: Option<f64>,
    /// PA-MPJPE, mm.
    pub pa_mpjpe: Option<f64>,
    /// PVE without translation, mm.
    pub pve: Option<f64>,
    /// Distance between the predicted and the ground-truth camera translation (the root's
    /// position, mostly its depth), mm; absent in summaries written before it was recorded.
    #[serde(default)]
    pub translation: Option<f64>,
    /// People evaluated.
    pub people: usize,
    /// People whose prediction was not finite (left out of the means, reported).
    pub non_finite: usize,
}

/// Runs `model` (no Gumbel noise, no gradients) over `batches` and scores SMPL predictions
/// against the GT joints and meshes (people with SMPL ground truth; LSP-14 joints of Halpe-26
/// ground truth).
///
/// `device` and `smpl` must be the model's (a `valid()` copy on the plain device is fastest).
pub fn evaluate(
    model: &GroupRec,
    smpl: &EvalBody,
    batches: impl Iterator<Item = Result<Batch, DataError>>,
    device: &Device,
) -> Result<EvalSummary, TrainError> {
    let mut scores = Scores::default();
    for batch in batches {
        let batch = batch?;
        let pred = model.predict(&batch.model_input(device), GumbelNoise::Off, &smpl.smpl)?;
        let t = batch.targets(device, &smpl.smpl);
        scores.add_translation(pred.pred_cam_t, &t);
        scores.add(batch.num_joints, pred.pred_joints, pred.pred_verts, &t, smpl);
    }
    Ok(scores.summary())
}

/// The per-batch metrics of [`evaluate`] for predictions from any source (the model, or the
/// feature probes), aggregated as the official code does.
#[derive(Debug, Default)]
pub struct Scores {
    mpjpe: Vec<PerPerson>,
    pa_mpjpe: Vec<PerPerson>,
    pve: Vec<PerPerson>,
    translation: Vec<PerPerson>,
}

impl Scores {
    /// Scores one batch: `pred_joints` `[n, 26, 3]` (Halpe, no translation) and `pred_verts`
    /// `[n, V, 3]` of its `n` valid people against `targets`, whose 3D joints have
    /// `num_joints` per person.
    pub fn add(
        &mut self,
        num_joints: usize,
        pred_joints: Tensor<3>,
        pred_verts: Tensor<3>,
        targets: &GtTargets,
        body: &EvalBody,
    ) {
        match num_joints {
            26 => {
                let pred_j = Poses::from_tensor(pred_joints);
                let gt_j = AnnotatedPoses::from_tensor(targets.gt_joints.clone());
                let lsp = LspInput { pred_halpe: &pred_j, gt_halpe: &gt_j };
                let pred_v = Poses::from_tensor(pred_verts);
                let gt_v = Poses::from_tensor(targets.gt_vertices.clone());
                let mesh = PveInput { pred: &pred_v, gt: &gt_v, alignment: PveAlignment::None };
                self.mpjpe.push(mpjpe_lsp(&lsp));
                self.pa_mpjpe.push(pa_mpjpe_lsp(&lsp));
                self.pve.push(pve(&mesh));
            }
            17 => {
                let Some((halpe, h36m)) = &body.regressors else { return };
                let hybrid = hybrid_h36m_joints(pred_verts, halpe, h36m);
                let pred_j = Poses::from_tensor(hybrid);
                let gt_j = AnnotatedPoses::from_tensor(targets.gt_joints.clone());
                self.mpjpe.push(mpjpe_h36m(&PanopticInput { pred_h36m: &pred_j, gt_h36m: &gt_j }));
            }
            _ => {}
        }
    }

    /// Scores `batch`'s people predicted as the body model's meshes of `rotmats` `[n, 24, 3,
    /// 3]` and `betas` `[n, 10]` (the body's further betas zero, no translation), as the
    /// head's outputs are decoded; returns the batch's ground truth (for
    /// [`Self::add_translation`]). Predictions that are not the model's — the probes, the
    /// mean floor — are scored this way.
    pub fn add_smpl(
        &mut self,
        batch: &Batch,
        rotmats: Tensor<4>,
        betas: Tensor<2>,
        body: &EvalBody,
        device: &Device,
    ) -> Result<GtTargets, TrainError> {
        let [n, _] = betas.dims();
        let num_betas = body.smpl.num_betas();
        let betas = if num_betas > 10 {
            Tensor::cat(vec![betas, Tensor::zeros([n, num_betas - 10], device)], 1)
        } else {
            betas
        };
        let out = body.smpl.forward(grouprec_smpl::SmplInput {
            betas,
            pose: grouprec_smpl::Pose::RotationMatrices(rotmats),
            translation: None,
        });
        let joints = out.halpe.ok_or(TrainError::Synthetic(crate::SyntheticError::NoHalpe))?;
        let targets = batch.targets(device, &body.smpl);
        self.add(batch.num_joints, joints, out.vertices, &targets, body);
        Ok(targets)
    }

    /// Scores one batch's predicted camera translations `[n, 3]` (metres) against `targets`
    /// (people with SMPL ground truth; the others have none to compare with).
    pub fn add_translation(&mut self, pred_cam_t: Tensor<2>, targets: &GtTargets) {
        let pred: Vec<f32> = pred_cam_t.into_data().iter::<f32>().collect();
        let gt: Vec<f32> = targets.gt_cam_t.clone().into_data().iter::<f32>().collect();
        let has: Vec<f32> = targets.has_smpl.clone().into_data().iter::<f32>().collect();
        let mut out = PerPerson { values: Vec::new(), non_finite: Vec::new() };
        for (i, (p, g)) in pred.chunks_exact(3).zip(gt.chunks_exact(3)).enumerate() {
            if has.get(i).is_none_or(|&h| h < 0.5) {
                continue;
            }
            let d = (0..3).map(|a| f64::from(p[a] - g[a]).powi(2)).sum::<f64>().sqrt() * 1000.0;
            if d.is_finite() {
                out.values.push(d);
            } else {
                out.non_finite.push(out.values.len());
                out.values.push(f64::NAN);
            }
        }
        if !out.values.is_empty() {
            self.translation.push(out);
        }
    }

    /// The mean of batch means of every metric.
    pub fn summary(&self) -> EvalSummary {
        let a = mean_of_batch_means(&self.mpjpe);
        EvalSummary {
            mpjpe: a.value,
            pa_mpjpe: mean_of_batch_means(&self.pa_mpjpe).value,
            pve: mean_of_batch_means(&self.pve).value,
            translation: mean_of_batch_means(&self.translation).value,
            people: a.persons,
            non_finite: a.non_finite,
        }
    }
}

/// The body model validation runs with: SMPL on the evaluation device, and the Halpe / H36M
/// regressors as tensors for the hybrid Panoptic joints (when the model has both).
#[derive(Debug, Clone)]
pub struct EvalBody {
    /// SMPL on the evaluation device.
    pub smpl: Smpl,
    /// `[26, V]` and `[17, V]`.
    pub regressors: Option<(Tensor<2>, Tensor<2>)>,
}

impl EvalBody {
    /// `body` on `device`.
    pub fn new(body: &grouprec_smpl::BodyModel, device: &Device) -> Self {
        let tensor = |r: &grouprec_smpl::JointRegressor| {
            let w: Vec<f32> = r.weights.iter().map(|&x| x as f32).collect();
            Tensor::<1>::from_floats(w.as_slice(), device).reshape([r.num_joints, r.num_vertices])
        };
        let regressors = match (&body.halpe, &body.h36m) {
            (Some(h), Some(m)) => Some((tensor(h), tensor(m))),
            _ => None,
        };
        Self { smpl: Smpl::new(body, device), regressors }
    }
}
