//! `metrics_golden`: the official test metrics (`MPJPE_H36M_instance`, `MPJPE_H36M`,
//! `MPJPE(_instance)`, `PA_MPJPE`, `PCK(_instance)`) on the golden's own inputs.
//!
//! The Panoptic rows regress the hybrid H36M-17 joints from `pred_verts` on `device` with the
//! two side-file regressors; every other step runs on the host (`grouprec-eval`).

use std::path::Path;

use burn::prelude::*;
use grouprec_eval::metrics::{
    LspInput, PanopticInput, PckInput, PerPerson, hybrid_h36m_joints, mpjpe_h36m, mpjpe_lsp,
    pa_mpjpe_lsp, pck_instance, pck_pooled,
};
use grouprec_eval::{AnnotatedPoses, Poses};
use grouprec_smpl::JointRegressor;
use grouprec_smpl::load::load_regressor_npy;

use crate::{Golden, ParityError, ParityRow, side_file};

/// Tolerance (relative error) of the metric values.
pub const METRICS_TOLERANCE: f64 = 1e-4;

fn regressor_tensor(r: &JointRegressor, device: &Device) -> Tensor<2> {
    let values: Vec<f32> = r.weights.iter().map(|&x| x as f32).collect();
    Tensor::<1>::from_floats(values.as_slice(), device).reshape([r.num_joints, r.num_vertices])
}

fn values(v: &[f64], device: &Device) -> Tensor<1> {
    let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    Tensor::<1>::from_floats(v.as_slice(), device)
}

/// `[1]` tensor of a batch mean (NaN when undefined, which fails the comparison).
fn mean(p: &PerPerson, device: &Device) -> Tensor<1> {
    values(&[p.mean().unwrap_or(f64::NAN)], device)
}

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let verts = golden.tensor::<3>("pred_verts", device)?;
    let [_, num_vertices, _] = verts.dims();
    let halpe = load_regressor_npy(&side_file(dir, "J_regressor_halpe.npy")?, num_vertices)?;
    let h36m = load_regressor_npy(&side_file(dir, "J_regressor_h36m.npy")?, num_vertices)?;
    let hybrid = hybrid_h36m_joints(
        verts,
        &regressor_tensor(&halpe, device),
        &regressor_tensor(&h36m, device),
    );
    let pred_h36m = Poses::from_tensor(hybrid);
    let gt_h36m = AnnotatedPoses::from_tensor(golden.tensor::<3>("gt_h36m17", device)?);
    let pred_joints = Poses::from_tensor(golden.tensor::<3>("pred_joints", device)?);
    let pck_pred = Poses::from_tensor(golden.tensor::<3>("pck_pred", device)?);
    let gt_joints = AnnotatedPoses::from_tensor(golden.tensor::<3>("gt_joints", device)?);

    let panoptic = mpjpe_h36m(&PanopticInput { pred_h36m: &pred_h36m, gt_h36m: &gt_h36m });
    let lsp = LspInput { pred_halpe: &pred_joints, gt_halpe: &gt_joints };
    let mpjpe = mpjpe_lsp(&lsp);
    let pa = pa_mpjpe_lsp(&lsp);
    let pck = PckInput::official(&pck_pred, &gt_joints);
    let pooled = pck_pooled(&pck).percent.unwrap_or(f64::NAN);
    let pck_inst = pck_instance(&pck);

    let rows: [(&str, Tensor<1>); 7] = [
        ("metric.mpjpe_h36m_instance", values(&panoptic.values, device)),
        ("metric.mpjpe_h36m", mean(&panoptic, device)),
        ("metric.mpjpe_lsp_instance", values(&mpjpe.values, device)),
        ("metric.mpjpe_lsp", mean(&mpjpe, device)),
        ("metric.pa_mpjpe_lsp", mean(&pa, device)),
        ("metric.pck_instance", values(&pck_inst.values, device)),
        ("metric.pck", values(&[pooled], device)),
    ];
    let mut out = rows
        .iter()
        .map(|(key, ours)| {
            Ok(ParityRow::compare(
                golden.name.as_str(),
                *key,
                ours.clone(),
                golden.get(key)?,
                METRICS_TOLERANCE,
            ))
        })
        .collect::<Result<Vec<_>, ParityError>>()?;
    // A `metric.*` key this check does not know is a failing row, never a silent skip.
    for key in golden.keys().filter(|k| k.starts_with("metric.")) {
        if !rows.iter().any(|(known, _)| *known == key) {
            out.push(ParityRow {
                golden: golden.name.clone(),
                key: format!("{key} (not implemented)"),
                error: f64::INFINITY,
                tolerance: METRICS_TOLERANCE,
            });
        }
    }
    Ok(out)
}
