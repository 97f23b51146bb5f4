//! One batch through the model and the losses, and the validation metrics of a sample set.

use burn::prelude::*;
use grouprec_data::sample::{Batch, GroupSample, GtTargets, collate};
use grouprec_eval::metrics::{
    LspInput, PveAlignment, PveInput, mean_of_batch_means, mpjpe_lsp, pa_mpjpe_lsp, pve,
};
use grouprec_eval::{AnnotatedPoses, PerPerson, Poses};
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// MPJPE, LSP-14 hip-aligned, mm.
    pub mpjpe: Option<f64>,
    /// PA-MPJPE, mm.
    pub pa_mpjpe: Option<f64>,
    /// PVE without translation, mm.
    pub pve: Option<f64>,
    /// People evaluated.
    pub people: usize,
    /// People whose prediction was not finite (left out of the means, reported).
    pub non_finite: usize,
}

/// Runs `model` (no Gumbel noise, no gradients) over `samples` in order, `batch_size` samples
/// per batch, and scores SMPL predictions against the GT joints and meshes.
///
/// `device` and `smpl` must be the model's (a `valid()` copy on the plain device is fastest).
pub fn evaluate(
    model: &GroupRec,
    smpl: &Smpl,
    samples: &[GroupSample],
    batch_size: usize,
    slots: usize,
    device: &Device,
) -> Result<EvalSummary, TrainError> {
    let (mut mj, mut pa, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for chunk in samples.chunks(batch_size.max(1)) {
        let batch = collate(chunk, slots)?;
        let (m, p, v) = score_batch(model, smpl, &batch, device)?;
        mj.push(m);
        pa.push(p);
        pv.push(v);
    }
    let a = mean_of_batch_means(&mj);
    Ok(EvalSummary {
        mpjpe: a.value,
        pa_mpjpe: mean_of_batch_means(&pa).value,
        pve: mean_of_batch_means(&pv).value,
        people: a.persons,
        non_finite: a.non_finite,
    })
}

fn score_batch(
    model: &GroupRec,
    smpl: &Smpl,
    batch: &Batch,
    device: &Device,
) -> Result<(PerPerson, PerPerson, PerPerson), TrainError> {
    let pred = model.predict(&batch.model_input(device), GumbelNoise::Off, smpl)?;
    let t = batch.targets(device, smpl);
    let pred_j = Poses::from_tensor(pred.pred_joints);
    let gt_j = AnnotatedPoses::from_tensor(t.gt_joints);
    let lsp = LspInput { pred_halpe: &pred_j, gt_halpe: &gt_j };
    let pred_v = Poses::from_tensor(pred.pred_verts);
    let gt_v = Poses::from_tensor(t.gt_vertices);
    let mesh = PveInput { pred: &pred_v, gt: &gt_v, alignment: PveAlignment::None };
    Ok((mpjpe_lsp(&lsp), pa_mpjpe_lsp(&lsp), pve(&mesh)))
}
