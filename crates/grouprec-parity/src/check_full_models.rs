//! `relation_hrnet_w48_golden` and `relation_joint_resnet50_golden`: the two full official
//! models ([`GroupRec`]) on formula weights for **every** key of their manifests, imported
//! through the full-model import path a real checkpoint takes, run end to end on the golden's
//! crops — `noisy.*` with the recorded Gumbel noise, `zero.*` (with every `zero.hook.*` and
//! `zero.backbone_features`) without it.
//!
//! B, N and the valid mask come from the golden's `input.*` tensors. Every `noisy.*` / `zero.*`
//! key of the file must be produced here, or the check fails with the key named.

use std::collections::BTreeMap;
use std::path::Path;

use burn::prelude::*;
use grouprec_model::decode::{decode, decode_joints};
use grouprec_model::{
    Appearance, GroupRec, GroupRecInput, GumbelNoise, ModelKind, RelationHeadInput,
    RelationHeadTrace,
};
use grouprec_smpl::load::{load_pkl, load_regressor_npy};
use grouprec_smpl::{BodyModel, Smpl};
use grouprec_store::WeightSource;

use crate::check_relation_head::golden_noise;
use crate::formula::{formula_state_dict, read_manifest};
use crate::{Golden, ParityError, ParityRow, side_file};

/// Tolerance (relative L2) of every output of the two full models (README: deep backbones on
/// formula weights, features of magnitude ~10³, float32).
pub const FULL_MODEL_TOLERANCE: f64 = 1e-3;

/// Key manifest of a full official model (the fixtures have none for `relation_head`, whose
/// real checkpoint is shipped instead).
pub fn manifest(kind: ModelKind) -> Option<&'static str> {
    match kind {
        ModelKind::Relation => Some("relation_hrnet_w48_keys.json"),
        ModelKind::RelationJoint => Some("relation_joint_resnet50_keys.json"),
        ModelKind::RelationHead => None,
    }
}

fn model_error(golden: &Golden, e: impl std::fmt::Display) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: e.to_string() }
}

/// The official `kind` with formula weights for every key of its manifest, imported as a full
/// official checkpoint (counters included, then ignored).
pub fn formula_model(
    kind: ModelKind,
    dir: &Path,
    device: &Device,
) -> Result<GroupRec, ParityError> {
    let file = manifest(kind).ok_or_else(|| ParityError::Golden {
        file: kind.name().to_owned(),
        reason: "no key manifest for this model".into(),
    })?;
    let entries = read_manifest(&side_file(dir, file)?)?;
    let bytes = formula_state_dict(&entries)?;
    let (model, _) = GroupRec::official(kind, device)
        .import_source(WeightSource::SafetensorsBytes(bytes))
        .map_err(|e| ParityError::Golden { file: file.to_owned(), reason: e.to_string() })?;
    Ok(model)
}

/// The golden's `input.*` tensors with its crops `input.img` (B, N, 3, H, W).
fn golden_input(golden: &Golden, device: &Device) -> Result<GroupRecInput, ParityError> {
    Ok(GroupRecInput {
        appearance: Appearance::Crops(golden.tensor::<5>("input.img", device)?),
        slots: crate::check_relation_head::golden_slots(golden, device)?,
    })
}

/// Rows keyed by output key, so that coverage of the file can be checked.
struct Rows<'a> {
    golden: &'a Golden,
    rows: BTreeMap<String, ParityRow>,
}

impl Rows<'_> {
    fn add<const D: usize>(&mut self, key: String, ours: Tensor<D>) -> Result<(), ParityError> {
        let row = ParityRow::compare(
            self.golden.name.as_str(),
            key.as_str(),
            ours,
            self.golden.get(&key)?,
            FULL_MODEL_TOLERANCE,
        );
        self.rows.insert(key, row);
        Ok(())
    }

    fn trace(&mut self, trace: RelationHeadTrace) -> Result<(), ParityError> {
        for (module, t) in trace.graph_hooks() {
            self.add(format!("zero.hook.{module}"), t)?;
        }
        self.add("zero.hook.project".into(), trace.project)?;
        self.add("zero.hook.project1".into(), trace.project1)?;
        self.add("zero.hook.past_encoder".into(), trace.past_encoder)
    }

    /// Every `noisy.*` / `zero.*` key of the golden, or an error naming the first one missed.
    fn finish(self) -> Result<Vec<ParityRow>, ParityError> {
        let missed: Vec<&str> = self
            .golden
            .keys()
            .filter(|k| k.starts_with("noisy.") || k.starts_with("zero."))
            .filter(|k| !self.rows.contains_key(*k))
            .collect();
        if !missed.is_empty() {
            return Err(model_error(self.golden, format!("outputs not checked: {missed:?}")));
        }
        Ok(self.rows.into_values().collect())
    }
}

fn body_model(dir: &Path, device: &Device) -> Result<Smpl, ParityError> {
    let data = load_pkl(&side_file(dir, "smpl_synthetic.pkl")?)?;
    let halpe = load_regressor_npy(&side_file(dir, "J_regressor_halpe.npy")?, data.num_vertices)?;
    Ok(Smpl::new(&BodyModel { data, halpe: Some(halpe), h36m: None }, device))
}

fn check(
    kind: ModelKind,
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let model = formula_model(kind, dir, device)?;
    let input = golden_input(golden, device)?;
    // The backbone runs once; both passes share its features.
    let prepared = model.prepare(&input).map_err(|e| model_error(golden, e))?;
    let head_input: &RelationHeadInput = &prepared.head_input;
    let mut rows = Rows { golden, rows: BTreeMap::new() };
    rows.add("zero.backbone_features".into(), prepared.backbone_features.clone())?;
    let noisy = GumbelNoise::Injected(golden_noise(golden, device)?);
    let err = |e| model_error(golden, e);
    match kind {
        ModelKind::RelationJoint => {
            for (prefix, noise) in [("noisy", noisy), ("zero", GumbelNoise::Off)] {
                let raw =
                    model.head.forward_joints(head_input, noise, prefix == "zero").map_err(err)?;
                let p = decode_joints(&raw, head_input).map_err(err)?;
                rows.add(format!("{prefix}.pred_cam_t"), p.pred_cam_t)?;
                rows.add(format!("{prefix}.pred_joints"), p.pred_joints)?;
                rows.add(format!("{prefix}.focal_length"), p.focal_length)?;
                rows.add(format!("{prefix}.pred_keypoints_2d"), p.pred_keypoints_2d)?;
                if let Some(trace) = raw.trace {
                    rows.add("zero.hook.head".into(), raw.joints)?;
                    rows.add("zero.hook.cam_head".into(), raw.cam)?;
                    rows.trace(trace)?;
                }
            }
        }
        ModelKind::Relation | ModelKind::RelationHead => {
            let smpl = body_model(dir, device)?;
            let convention = model.head.config.rot6d;
            for (prefix, noise) in [("noisy", noisy), ("zero", GumbelNoise::Off)] {
                let raw = model.head.forward(head_input, noise, prefix == "zero").map_err(err)?;
                let p = decode(&raw, head_input, &smpl, convention).map_err(err)?;
                rows.add(format!("{prefix}.pred_pose"), p.pred_pose)?;
                rows.add(format!("{prefix}.pred_shape"), p.pred_shape)?;
                rows.add(format!("{prefix}.pred_cam_t"), p.pred_cam_t)?;
                rows.add(format!("{prefix}.pred_rotmat"), p.pred_rotmat)?;
                rows.add(format!("{prefix}.pred_verts"), p.pred_verts)?;
                rows.add(format!("{prefix}.pred_joints"), p.pred_joints)?;
                rows.add(format!("{prefix}.focal_length"), p.focal_length)?;
                rows.add(format!("{prefix}.pred_keypoints_2d"), p.pred_keypoints_2d)?;
                if let Some(trace) = raw.trace {
                    rows.add("zero.hook.head".into(), raw.pose6d)?;
                    rows.add("zero.hook.shape_head".into(), raw.betas)?;
                    rows.add("zero.hook.cam_head".into(), raw.cam)?;
                    rows.trace(trace)?;
                }
            }
        }
    }
    rows.finish()
}

/// `relation_hrnet_w48_golden`: the full `relation` model.
pub(crate) fn check_relation(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    check(ModelKind::Relation, golden, dir, device)
}

/// `relation_joint_resnet50_golden`: the full `relation_joint` model.
pub(crate) fn check_relation_joint(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    check(ModelKind::RelationJoint, golden, dir, device)
}
