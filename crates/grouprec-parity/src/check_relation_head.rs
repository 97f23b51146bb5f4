//! `relation_head_golden`: the official relation head on precomputed features, weights from
//! the official checkpoint format, with the recorded Gumbel noise (`noisy.*`) and without it
//! (`zero.*`, plus every `zero.hook.*` intermediate).
//!
//! B, N and the valid mask are read from the golden's `input.*` tensors, never assumed.
//!
//! The same golden is checked a second time through the whole-crowd code path
//! (`relation_head_golden[neighbourhoods]`: [`RelationMode::Neighbourhoods`] with k = N, the
//! recorded noise mapped onto the sparse edges), which must give the official output for
//! crowds of at most k people. Its graph-module intermediates are compared on the valid rows
//! only (the sparse path computes no padding rows).

use std::path::Path;

use burn::prelude::*;
use grouprec_model::decode::decode;
use grouprec_model::{
    GumbelNoise, Prediction, RelationHead, RelationHeadConfig, RelationHeadInput, RelationMode,
};
use grouprec_smpl::load::{load_pkl, load_regressor_npy};
use grouprec_smpl::{BodyModel, Smpl};

use crate::{Golden, GoldenTensor, ParityError, ParityRow, side_file};

/// Tolerance (relative L2) of relation-head outputs and intermediates.
pub const RELATION_HEAD_TOLERANCE: f64 = 1e-4;

fn model_error(golden: &Golden, e: impl std::fmt::Display) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: e.to_string() }
}

/// The golden's `input.*` tensors as a head input.
pub(crate) fn golden_input(
    golden: &Golden,
    device: &Device,
) -> Result<RelationHeadInput, ParityError> {
    Ok(RelationHeadInput {
        features: golden.tensor::<3>("input.features", device)?,
        slots: golden_slots(golden, device)?,
    })
}

/// The golden's per-slot `input.*` tensors (mask, box centre and scale, image size, focal),
/// the part the head and full-model goldens share.
pub(crate) fn golden_slots(
    golden: &Golden,
    device: &Device,
) -> Result<grouprec_model::Slots, ParityError> {
    let t2 = |key: &str| golden.tensor::<2>(key, device);
    Ok(grouprec_model::Slots {
        valid: t2("input.valid")?,
        center: golden.tensor::<3>("input.center", device)?,
        scale: t2("input.scale")?,
        img_h: t2("input.img_h")?,
        img_w: t2("input.img_w")?,
        focal: t2("input.focal_length")?,
    })
}

/// The recorded noise `gumbel.0`, `gumbel.1`, … in call order.
pub(crate) fn golden_noise(
    golden: &Golden,
    device: &Device,
) -> Result<Vec<Tensor<3>>, ParityError> {
    let mut out = Vec::new();
    while golden.keys().any(|k| k == format!("gumbel.{}", out.len())) {
        out.push(golden.tensor::<3>(&format!("gumbel.{}", out.len()), device)?);
    }
    Ok(out)
}

fn prediction_rows(
    golden: &Golden,
    name: &str,
    prefix: &str,
    p: Prediction,
) -> Result<Vec<ParityRow>, ParityError> {
    let tol = RELATION_HEAD_TOLERANCE;
    let g = |k: &str| golden.get(&format!("{prefix}.{k}"));
    let key = |k: &str| format!("{prefix}.{k}");
    Ok(vec![
        ParityRow::compare(name, key("pred_pose"), p.pred_pose, g("pred_pose")?, tol),
        ParityRow::compare(name, key("pred_shape"), p.pred_shape, g("pred_shape")?, tol),
        ParityRow::compare(name, key("pred_cam_t"), p.pred_cam_t, g("pred_cam_t")?, tol),
        ParityRow::compare(name, key("pred_rotmat"), p.pred_rotmat, g("pred_rotmat")?, tol),
        ParityRow::compare(name, key("pred_verts"), p.pred_verts, g("pred_verts")?, tol),
        ParityRow::compare(name, key("pred_joints"), p.pred_joints, g("pred_joints")?, tol),
        ParityRow::compare(name, key("focal_length"), p.focal_length, g("focal_length")?, tol),
        ParityRow::compare(
            name,
            key("pred_keypoints_2d"),
            p.pred_keypoints_2d,
            g("pred_keypoints_2d")?,
            tol,
        ),
    ])
}

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let head = RelationHeadConfig::official()
        .init(device)
        .load_checkpoint(&side_file(dir, "relation_head_checkpoint.pkl")?)
        .map_err(|e| model_error(golden, e))?;
    let data = load_pkl(&side_file(dir, "smpl_synthetic.pkl")?)?;
    let halpe = load_regressor_npy(&side_file(dir, "J_regressor_halpe.npy")?, data.num_vertices)?;
    let smpl = Smpl::new(&BodyModel { data, halpe: Some(halpe), h36m: None }, device);
    let input = golden_input(golden, device)?;
    let mut rows = check_head(golden, &golden.name, &head, &input, &smpl, None, device)?;
    // The whole-crowd path with neighbourhoods of k = N slots.
    let [_, n] = input.batch_slots();
    let mut sparse = head.clone();
    sparse.config = sparse.config.clone().with_relation(RelationMode::Neighbourhoods, n);
    let valid = input.valid_rows();
    let name = format!("{}[neighbourhoods]", golden.name);
    rows.extend(check_head(golden, &name, &sparse, &input, &smpl, Some(&valid), device)?);
    Ok(rows)
}

/// Rows `rows` (of the flattened leading axes) of a golden tensor whose last axis is `width`.
fn golden_rows(t: &GoldenTensor, rows: &[usize]) -> GoldenTensor {
    let width = t.shape.last().copied().unwrap_or(1);
    GoldenTensor {
        shape: vec![rows.len(), width],
        data: rows
            .iter()
            .flat_map(|&r| t.data[r * width..(r + 1) * width].iter().copied())
            .collect(),
    }
}

/// Every output and intermediate of `head` on `input` against the golden, under `name`.
/// `valid_only`: compare the per-slot intermediates on these rows only.
fn check_head(
    golden: &Golden,
    name: &str,
    head: &RelationHead,
    input: &RelationHeadInput,
    smpl: &Smpl,
    valid_only: Option<&[usize]>,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let convention = head.config.rot6d;
    let tol = RELATION_HEAD_TOLERANCE;

    let noise = GumbelNoise::Injected(golden_noise(golden, device)?);
    let raw = head.forward(input, noise, false).map_err(|e| model_error(golden, e))?;
    let noisy = decode(&raw, input, smpl, convention).map_err(|e| model_error(golden, e))?;
    let mut rows = prediction_rows(golden, name, "noisy", noisy)?;

    let raw = head.forward(input, GumbelNoise::Off, true).map_err(|e| model_error(golden, e))?;
    let zero = decode(&raw, input, smpl, convention).map_err(|e| model_error(golden, e))?;
    rows.extend(prediction_rows(golden, name, "zero", zero)?);
    let hook = |k: &str| golden.get(&format!("zero.hook.{k}"));
    let hook_key = |k: &str| format!("zero.hook.{k}");
    rows.push(ParityRow::compare(name, hook_key("head"), raw.pose6d, hook("head")?, tol));
    rows.push(ParityRow::compare(
        name,
        hook_key("shape_head"),
        raw.betas,
        hook("shape_head")?,
        tol,
    ));
    rows.push(ParityRow::compare(name, hook_key("cam_head"), raw.cam, hook("cam_head")?, tol));
    let trace = raw.trace.ok_or_else(|| model_error(golden, "no trace returned"))?;
    // Per-slot intermediates, all slots or the valid rows.
    let slot_row = |key: &str, ours: Tensor<2>| -> Result<ParityRow, ParityError> {
        let reference = hook(key)?;
        Ok(match valid_only {
            None => ParityRow::compare(name, hook_key(key), ours, reference, tol),
            Some(rows) => {
                let idx: Vec<i32> = rows.iter().map(|&r| r as i32).collect();
                let ours = ours.select(0, Tensor::<1, Int>::from_ints(idx.as_slice(), device));
                ParityRow::compare(name, hook_key(key), ours, &golden_rows(reference, rows), tol)
            }
        })
    };
    for (module, t) in trace.graph_hooks() {
        rows.push(match valid_only {
            None => ParityRow::compare(name, hook_key(&module), t, hook(&module)?, tol),
            Some(_) => {
                let [b, n, d] = t.dims();
                slot_row(&module, t.reshape([b * n, d]))?
            }
        });
    }
    if valid_only.is_none() {
        rows.push(ParityRow::compare(
            name,
            hook_key("project"),
            trace.project,
            hook("project")?,
            tol,
        ));
        rows.push(ParityRow::compare(
            name,
            hook_key("project1"),
            trace.project1,
            hook("project1")?,
            tol,
        ));
    }
    rows.push(slot_row("past_encoder", trace.past_encoder)?);
    Ok(rows)
}
