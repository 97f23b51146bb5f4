//! `training_golden`: K optimizer steps of the official trainer on `relation_head`, replayed
//! through this project's own [`Trainer`] — the same config path, loss, AdamW and schedule a
//! `grouprec train` run takes.
//!
//! Everything about the run is read from the golden (`config.steps`, `config.lr`,
//! `config.batch_size`, `config.epoch_size`, `config.restart_period`, `config.t_mult`, and
//! B, N and the people from `input.*` / `gt.*`); the rest is the official setting: the
//! `train_loss` of the official `config.yaml` (the [`LossPreset::Official`] weights), AdamW
//! with torch's defaults (betas 0.9 / 0.999, ε 1e-8, weight decay 0.01), the cosine
//! `CyclicLRWithRestarts` (min lr 1e-7), Gumbel noise off, one epoch started before the
//! first batch. Every step trains on the same batch (the golden's inputs).
//!
//! Rows, with the tolerances of the fixture README:
//! - `step{s}.loss.<term>` / `.total`, `step{s}.lr`, `step{s}.weight_decay`: relative 1e-4;
//! - `gt.verts`: the batch's ground-truth meshes, SMPL of the ground-truth pose and shape
//!   (the trainer builds them itself), at the SMPL tolerance;
//! - `grad0.norm.<param>` (relative 1e-3) and `grad0.head.<param>` (relative L2 1e-3) of
//!   the first step's gradient, in PyTorch layout and official key names;
//! - `grad0.unused`: the parameters that receive no gradient are exactly the golden's;
//! - `delta.norm.<param>` (relative 1e-3) and `delta.head.<param>` (relative L2 1e-3 over
//!   the elements whose first-step gradient is at least 1e-4 of that head's largest: AdamW's
//!   first steps are ≈ lr · sign(g), so an element whose gradient is float noise may step
//!   either way); for a `grad0.unused` parameter `delta.max_abs.<param>`, which must be
//!   exactly 0 (no weight decay on a parameter without gradient);
//! - `final.pred_*`: the updated head's outputs on the same inputs, relative L2 1e-3
//!   (`final.pred_joints` read in the order its bytes hold, see [`golden_final_joints`]).
//!
//! From the second step on, a row's tolerance is the README's or [`NOISE_FLOOR_FACTOR`]
//! times its measured float-noise floor, whichever is larger ([`noise_aware_row`]): the same
//! steps replayed on the other CPU backend and on features perturbed by a few ulps show how
//! far rounding alone moves the row. The first step, every gradient, the learning rate, the
//! weight decay and the untouched parameters keep the README's tolerances.
//!
//! The official state dict's `smpl.*` entries hold no network weights (the model has no such
//! parameters, [`IGNORED_KEYS`]); any other golden key the model does not hold is an error.

use grouprec_eval::BatchInput;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use burn::module::{Module, ModuleMapper, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use grouprec_data::annotation::JointLayout;
use grouprec_data::sample::{
    Batch, GroupSample, NUM_BETAS, NUM_KEYPOINTS, POSE_DIM, PersonSample, SampleSource, collate,
};
use grouprec_model::full::GroupRec;
use grouprec_model::weights::IGNORED_KEYS;
use grouprec_model::{GumbelNoise, ModelConfig, ModelKind};
use grouprec_train::config::{
    LossPreset, LossesConfig, NoiseMode, OptimizerConfig, RunConfig, ScheduleKind, ScheduleSection,
    TrainMode,
};
use grouprec_train::{TrainConfig, Trainer};

use crate::{Golden, GoldenTensor, ParityError, ParityRow, relative_l2, side_file};

/// Tolerance (relative) of the loss terms, the learning rate and the weight decay per step.
pub const TRAINING_LOSS_TOLERANCE: f64 = 1e-4;
/// Tolerance (relative) of gradient and parameter-delta norms and heads, and of the updated
/// head's outputs.
pub const TRAINING_TENSOR_TOLERANCE: f64 = 1e-3;
/// `delta.head` elements count when their first-step gradient is at least this fraction of
/// the head's largest.
pub const DELTA_HEAD_GRADIENT_FLOOR: f64 = 1e-4;
/// Tolerance of the ground-truth meshes the trainer builds (the SMPL tolerance).
const GT_VERTS_TOLERANCE: f64 = 1e-5;

/// Golden loss-term names → this project's [`grouprec_losses::LossTerms`] names.
const LOSS_TERMS: [(&str, &str); 7] = [
    ("pose_Loss", "pose"),
    ("shape_Loss", "betas"),
    ("keyp_Loss", "keypoints_2d"),
    ("vert_loss", "vertices"),
    ("joint_loss", "joints_3d"),
    ("plane_loss", "crowd_code"),
    ("total", "total"),
];

fn golden_error(golden: &Golden, reason: impl std::fmt::Display) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: reason.to_string() }
}

/// The single value of a `[1]` golden tensor.
fn scalar(golden: &Golden, key: &str) -> Result<f64, ParityError> {
    match golden.get(key)?.data.as_slice() {
        [v] => Ok(f64::from(*v)),
        other => {
            Err(golden_error(golden, format!("`{key}` has {} values, expected 1", other.len())))
        }
    }
}

/// A non-negative whole number stored as a float scalar (`config.steps`, …).
fn count(golden: &Golden, key: &str) -> Result<usize, ParityError> {
    let v = scalar(golden, key)?;
    if v >= 0.0 && v.fract() == 0.0 && v < 1e9 {
        Ok(v as usize)
    } else {
        Err(golden_error(golden, format!("`{key}` = {v} is not a count")))
    }
}

/// A row for one scalar: `|ours − ref| / |ref|`.
fn scalar_row(name: &str, key: String, ours: f64, reference: f64, tolerance: f64) -> ParityRow {
    ParityRow {
        golden: name.to_owned(),
        key,
        error: relative_l2(&[ours as f32], &[reference as f32]),
        tolerance,
    }
}

/// The run the golden describes, as a training config.
fn golden_config(golden: &Golden, dir: &Path) -> Result<(TrainConfig, usize, usize), ParityError> {
    let steps = count(golden, "config.steps")?;
    let epoch_size = count(golden, "config.epoch_size")?;
    let batch_size = count(golden, "config.batch_size")?;
    let config = TrainConfig {
        run: RunConfig {
            name: "training_golden".into(),
            batch_size,
            mode: TrainMode::HeadOnly,
            noise: NoiseMode::Off,
            body_model: Some(side_file(dir, "smpl_synthetic.pkl")?),
            halpe: Some(side_file(dir, "J_regressor_halpe.npy")?),
            scene_pictures: 0,
            ..RunConfig::default()
        },
        model: ModelConfig {
            init: Some(grouprec_io::CheckpointSpec::new(side_file(
                dir,
                "relation_head_checkpoint.pkl",
            )?)),
            ..ModelConfig::official(ModelKind::RelationHead)
        },
        losses: LossesConfig { preset: LossPreset::Official, ..LossesConfig::default() },
        optimizer: OptimizerConfig { lr: scalar(golden, "config.lr")?, ..Default::default() },
        schedule: ScheduleSection {
            kind: ScheduleKind::Sgdr,
            restart_period: scalar(golden, "config.restart_period")?,
            t_mult: scalar(golden, "config.t_mult")?,
            ..ScheduleSection::default()
        },
        ..TrainConfig::default()
    };
    config.validate(Path::new("training_golden")).map_err(|e| golden_error(golden, e))?;
    Ok((config, steps, epoch_size))
}

/// The golden's `input.*` and `gt.*` (ground truth of the valid people in slot order) as the
/// trainer's padded batch.
fn golden_batch(golden: &Golden) -> Result<Batch, ParityError> {
    let dims = |key: &str, rank: usize| -> Result<Vec<usize>, ParityError> {
        let shape = golden.get(key)?.shape.clone();
        if shape.len() == rank {
            Ok(shape)
        } else {
            Err(golden_error(golden, format!("`{key}` has shape {shape:?}, expected rank {rank}")))
        }
    };
    let f = dims("input.features", 3)?;
    let (b, n, feature_dim) = (f[0], f[1], f[2]);
    let get = |key: &str| golden.get(key).map(|t| t.data.as_slice());
    let (features, valid) = (get("input.features")?, get("input.valid")?);
    let (center, scale, focal) =
        (get("input.center")?, get("input.scale")?, get("input.focal_length")?);
    let (img_h, img_w) = (get("input.img_h")?, get("input.img_w")?);
    let (pose, betas) = (get("gt.pose")?, get("gt.betas")?);
    let (keypoints, joints) = (get("gt.keypoints_2d")?, get("gt.joints")?);
    let (has_smpl, has_3d) = (get("gt.has_smpl")?, get("gt.has_3d")?);
    let people = valid.iter().filter(|&&v| v > 0.5).count();
    let joints_shape = dims("gt.joints", 3)?;
    if valid.len() != b * n
        || joints_shape != [people, NUM_KEYPOINTS, 4]
        || pose.len() != people * POSE_DIM
        || betas.len() != people * NUM_BETAS
        || keypoints.len() != people * NUM_KEYPOINTS * 3
        || has_smpl.len() != people
        || has_3d.len() != people
    {
        return Err(golden_error(
            golden,
            format!("the gt.* tensors do not hold the {people} valid people of input.valid"),
        ));
    }
    let mut samples = Vec::with_capacity(b);
    let mut row = 0;
    for image in 0..b {
        let mut persons = Vec::new();
        for slot in 0..n {
            let r = image * n + slot;
            if valid[r] <= 0.5 {
                continue;
            }
            let triples = |src: &[f32], width: usize| -> Vec<[f32; 3]> {
                src[row * NUM_KEYPOINTS * width..(row + 1) * NUM_KEYPOINTS * width]
                    .chunks_exact(width)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect()
            };
            persons.push(PersonSample {
                feature: features[r * feature_dim..(r + 1) * feature_dim].to_vec(),
                bbox: [0.0; 4],
                center: [center[2 * r], center[2 * r + 1]],
                scale: scale[r],
                focal: focal[r],
                keypoints_2d: triples(keypoints, 3),
                pose: pose[row * POSE_DIM..(row + 1) * POSE_DIM].to_vec(),
                betas: betas[row * NUM_BETAS..(row + 1) * NUM_BETAS].to_vec(),
                joints_3d: joints[row * NUM_KEYPOINTS * 4..(row + 1) * NUM_KEYPOINTS * 4]
                    .chunks_exact(4)
                    .map(|c| [c[0], c[1], c[2], c[3]])
                    .collect(),
                cam_t: [0.0; 3],
                has_smpl: has_smpl[row] > 0.5,
                has_3d: has_3d[row] > 0.5,
                torso: None,
            });
            row += 1;
        }
        let first = image * n;
        samples.push(GroupSample {
            source: SampleSource {
                dataset: golden.name.clone(),
                frame: image.to_string(),
                ..SampleSource::default()
            },
            image: None,
            img_w: img_w[first],
            img_h: img_h[first],
            joints_layout: JointLayout::Halpe26,
            people: persons,
        });
    }
    collate(&samples, n).map_err(|e| golden_error(golden, e))
}

/// Every tensor of `model` by official key, in PyTorch layout (what the official
/// `state_dict()` holds), read back from the model's own safetensors export.
fn official_tensors(model: &GroupRec) -> Result<BTreeMap<String, Vec<f32>>, String> {
    let bytes = model.to_safetensors_bytes().map_err(|e| e.to_string())?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| e.to_string())?;
    Ok(st
        .tensors()
        .into_iter()
        .filter(|(_, view)| view.dtype() == safetensors::Dtype::F32)
        .map(|(key, view)| {
            let data = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            (key, data)
        })
        .collect())
}

/// Replaces every parameter by its gradient, or by NaN where it has none (the marker
/// [`gradients_by_key`] reads), so the gradients go through the one official key table and
/// layout conversion of the export.
struct GradientsAsParams<'a> {
    grads: &'a GradientsParams,
}

impl ModuleMapper for GradientsAsParams<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let value = match self.grads.get::<D>(id) {
            Some(g) => Tensor::from_inner(g),
            None => tensor.full_like(f32::NAN),
        };
        Param::from_mapped_value(id, value, mapper)
    }
}

/// The first step's gradients by official key (PyTorch layout); `None` for a parameter that
/// received no gradient.
fn gradients_by_key(
    model: &GroupRec,
    grads: &GradientsParams,
) -> Result<BTreeMap<String, Option<Vec<f32>>>, String> {
    let as_params = model.clone().map(&mut GradientsAsParams { grads });
    Ok(official_tensors(&as_params.valid())?
        .into_iter()
        .map(|(k, v)| {
            let unused = v.iter().all(|x| x.is_nan());
            (k, (!unused).then_some(v))
        })
        .collect())
}

fn l2(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>().sqrt()
}

/// `‖(ours − ref)·mask‖ / ‖ref·mask‖` over the elements where `mask` holds.
fn masked_relative_l2(ours: &[f32], reference: &[f32], mask: &[bool]) -> f64 {
    if ours.len() != reference.len() || mask.len() != reference.len() {
        return f64::INFINITY;
    }
    let keep = |v: &[f32]| -> Vec<f32> {
        v.iter().zip(mask).filter(|(_, m)| **m).map(|(x, _)| *x).collect()
    };
    relative_l2(&keep(ours), &keep(reference))
}

/// The first `len` values of `v` (the golden's `*.head.*` entries).
fn head(v: &[f32], len: usize) -> &[f32] {
    &v[..len.min(v.len())]
}

/// What one replay of the golden's steps produced, on the host, by official key.
struct Replay {
    /// Per step: `(golden term name, value)`, then `("lr", …)` and `("weight_decay", …)`.
    steps: Vec<Vec<(String, f64)>>,
    /// The first step's gradient per parameter; `None` without gradient.
    grad0: BTreeMap<String, Option<Vec<f32>>>,
    /// Parameter after the last step minus before the first, per parameter.
    delta: BTreeMap<String, Vec<f32>>,
    /// `final.pred_*` of the updated head: key, values, shape.
    outputs: Vec<(&'static str, Vec<f32>, Vec<usize>)>,
}

fn host<const D: usize>(t: Tensor<D>) -> (Vec<f32>, Vec<usize>) {
    let shape = t.dims().to_vec();
    (t.into_data().iter::<f32>().collect(), shape)
}

/// Runs the golden's steps through a fresh [`Trainer`] on `batch`.
fn replay(
    golden: &Golden,
    config: &TrainConfig,
    epoch_size: usize,
    steps: usize,
    batch: &Batch,
    device: &Device,
) -> Result<Replay, ParityError> {
    let err = |e: &dyn std::fmt::Display| golden_error(golden, e);
    let mut trainer = Trainer::new(config.clone(), device, epoch_size).map_err(|e| err(&e))?;
    trainer.quiet = true;
    let initial = official_tensors(trainer.model()).map_err(|e| err(&e))?;
    trainer.start_epoch();
    let mut grad0 = None;
    let mut per_step = Vec::with_capacity(steps);
    for s in 0..steps {
        let record = trainer
            .step_inspect(batch, |model, grads| {
                if s == 0 {
                    grad0 = Some(gradients_by_key(model, grads));
                }
            })
            .map_err(|e| err(&e))?;
        let mut values: Vec<(String, f64)> = LOSS_TERMS
            .iter()
            .map(|(theirs, ours)| {
                let v = record.losses.iter().find(|(k, _)| k == ours).map_or(f64::NAN, |(_, v)| *v);
                (format!("loss.{theirs}"), v)
            })
            .collect();
        values.push(("lr".into(), record.lr));
        values.push(("weight_decay".into(), record.weight_decay));
        per_step.push(values);
    }
    let grad0 =
        grad0.ok_or_else(|| err(&"config.steps is 0: no step to compare"))?.map_err(|e| err(&e))?;
    let last = official_tensors(trainer.model()).map_err(|e| err(&e))?;
    let delta = last
        .iter()
        .filter_map(|(k, after)| {
            initial
                .get(k)
                .map(|before| (k.clone(), after.iter().zip(before).map(|(a, b)| a - b).collect()))
        })
        .collect();
    let device = trainer.eval_device().clone();
    let pred = trainer
        .model()
        .valid()
        .predict(&batch.model_input(&device), GumbelNoise::Off, &trainer.eval_body().smpl)
        .map_err(|e| err(&e))?;
    let out = |key: &'static str, (v, shape): (Vec<f32>, Vec<usize>)| (key, v, shape);
    let outputs = vec![
        out("pred_pose", host(pred.pred_pose)),
        out("pred_shape", host(pred.pred_shape)),
        out("pred_cam_t", host(pred.pred_cam_t)),
        out("pred_verts", host(pred.pred_verts)),
        out("pred_joints", host(pred.pred_joints)),
        out("pred_keypoints_2d", host(pred.pred_keypoints_2d)),
    ];
    Ok(Replay { steps: per_step, grad0, delta, outputs })
}

/// The batch with every feature value scaled by `1 ± 2⁻²¹` (signs from `seed`): a few ulps,
/// the size of the rounding differences between two correct float implementations.
fn perturbed(batch: &Batch, seed: u64) -> Batch {
    let mut rng = grouprec_rng::SplitMix64(seed);
    let mut out = batch.clone();
    for v in &mut out.features {
        let sign = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        *v *= 1.0 + sign * PERTURBATION;
    }
    out
}

/// Relative size of [`perturbed`]'s change of a feature.
const PERTURBATION: f32 = 1.0 / (1 << 21) as f32;
/// Seeds of the perturbed replays that, with the other CPU backends, measure each row's
/// float-noise floor.
const NOISE_SEEDS: [u64; 2] = [0x6E6F_6973_6531, 0x6E6F_6973_6532];
/// A row's tolerance is at least this many times its measured noise floor.
pub const NOISE_FLOOR_FACTOR: f64 = 4.0;

/// Compares `ours` with `reference` under the README's `tolerance`, or [`NOISE_FLOOR_FACTOR`]
/// times the largest relative difference between `ours` and the replays `noisy` (the other
/// CPU backends, and perturbed features), whichever is larger.
///
/// Why a measured floor: after the first step AdamW's normalised update (≈ lr · sign of the
/// averaged gradient) turns rounding-level differences of near-zero or cancelling gradients
/// into parameter differences of up to ±lr, so some quantities — the crowd term (a standard
/// deviation of small differences), the deltas of parameters whose gradient changes sign
/// between steps — differ by more than the README's tolerance between two correct float
/// implementations: this project's flex and ndarray backends, the same code on different
/// kernels, disagree with each other by 6e-4 on the third step's crowd term and fail
/// different `delta.head` rows. Rows that float order cannot move keep the README's tolerance.
fn noise_aware_row(
    name: &str,
    key: String,
    ours: &[f32],
    noisy: &[&[f32]],
    reference: &[f32],
    tolerance: f64,
    error: impl Fn(&[f32], &[f32]) -> f64,
) -> ParityRow {
    let floor = noisy.iter().map(|n| error(n, ours)).fold(0.0f64, f64::max);
    let scale = l2(reference) / l2(ours).max(f64::MIN_POSITIVE);
    let tolerance = tolerance.max(NOISE_FLOOR_FACTOR * floor / scale.max(f64::MIN_POSITIVE));
    ParityRow { golden: name.to_owned(), key, error: error(ours, reference), tolerance }
}

/// The golden's `final.pred_joints` as the `[n, 26, 3]` array it names. Its bytes are those of
/// a `[n, 3, 26]` array (the storage of the official `pred_joints`, a transposed view, written
/// without making it contiguous): read in the declared order they disagree with the golden's
/// own `final.pred_verts` regressed by `J_regressor_halpe` (relative 1.25), in the storage
/// order they agree with it (2.5e-7). The order that agrees with the golden's own vertices is
/// the one used, so a corrected golden is read as it is.
fn golden_final_joints(golden: &Golden, halpe: &[f64]) -> Result<Vec<f32>, ParityError> {
    let joints = golden.get("final.pred_joints")?;
    let verts = golden.get("final.pred_verts")?;
    let (Some(&n), Some(&nv)) = (joints.shape.first(), verts.shape.get(1)) else {
        return Err(golden_error(golden, "final.pred_joints / pred_verts have no people axis"));
    };
    let nj = halpe.len() / nv.max(1);
    if joints.shape != [n, nj, 3] || verts.shape != [n, nv, 3] || halpe.len() != nj * nv {
        return Err(golden_error(
            golden,
            "final.pred_joints / pred_verts / regressor shapes differ",
        ));
    }
    let mut regressed = vec![0.0f32; n * nj * 3];
    for p in 0..n {
        for j in 0..nj {
            for c in 0..3 {
                let s: f64 = (0..nv)
                    .map(|v| halpe[j * nv + v] * f64::from(verts.data[(p * nv + v) * 3 + c]))
                    .sum();
                regressed[(p * nj + j) * 3 + c] = s as f32;
            }
        }
    }
    let storage_order: Vec<f32> = (0..n * nj * 3)
        .map(|i| {
            let (p, j, c) = (i / (nj * 3), (i / 3) % nj, i % 3);
            joints.data[(p * 3 + c) * nj + j]
        })
        .collect();
    let declared = relative_l2(&joints.data, &regressed);
    let stored = relative_l2(&storage_order, &regressed);
    Ok(if declared <= stored { joints.data.clone() } else { storage_order })
}

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let name = golden.name.as_str();
    let (config, steps, epoch_size) = golden_config(golden, dir)?;
    let batch = golden_batch(golden)?;
    let base = replay(golden, &config, epoch_size, steps, &batch, device)?;
    // The noise floor: the same steps on the other CPU backends (other kernels, other
    // summation orders) and on slightly perturbed features.
    let mut noisy = Vec::new();
    for other in [grouprec_device::flex(), grouprec_device::ndarray()] {
        if &other != device {
            noisy.push(replay(golden, &config, epoch_size, steps, &batch, &other)?);
        }
    }
    for seed in NOISE_SEEDS {
        noisy.push(replay(golden, &config, epoch_size, steps, &perturbed(&batch, seed), device)?);
    }
    let mut rows = Vec::new();

    // The ground truth the trainer builds for the people with SMPL annotations (the others
    // hold zeros, as `create_data` gives them; no loss reads them).
    let body = grouprec_train::trainer::body_model(&config).map_err(|e| golden_error(golden, e))?;
    let halpe = body
        .halpe
        .as_ref()
        .map(|r| r.weights.clone())
        .ok_or_else(|| golden_error(golden, "the body model has no Halpe regressor"))?;
    let smpl = grouprec_smpl::Smpl::new(&body, device);
    let targets = batch.targets(device, &smpl);
    let has_smpl: Vec<usize> = golden
        .get("gt.has_smpl")?
        .data
        .iter()
        .enumerate()
        .filter(|(_, h)| **h > 0.5)
        .map(|(i, _)| i)
        .collect();
    let (verts, shape) = host(targets.gt_vertices);
    let width: usize = shape[1..].iter().product();
    let rows_of = |v: &[f32]| -> Vec<f32> {
        has_smpl.iter().flat_map(|&i| v[i * width..(i + 1) * width].iter().copied()).collect()
    };
    rows.push(ParityRow {
        golden: name.to_owned(),
        key: format!("gt.verts ({} people with has_smpl)", has_smpl.len()),
        error: relative_l2(&rows_of(&verts), &rows_of(&golden.get("gt.verts")?.data)),
        tolerance: GT_VERTS_TOLERANCE,
    });

    for (s, values) in base.steps.iter().enumerate() {
        for (i, (key, ours)) in values.iter().enumerate() {
            let key = format!("step{s}.{key}");
            let noise: Vec<[f32; 1]> = noisy.iter().map(|r| [r.steps[s][i].1 as f32]).collect();
            let noise: Vec<&[f32]> = noise.iter().map(|n| n.as_slice()).collect();
            rows.push(noise_aware_row(
                name,
                key.clone(),
                &[*ours as f32],
                &noise,
                &[scalar(golden, &key)? as f32],
                TRAINING_LOSS_TOLERANCE,
                relative_l2,
            ));
        }
    }

    // The parameters without gradient: the golden's set, exactly.
    let theirs_unused: BTreeSet<&str> =
        golden.keys().filter_map(|k| k.strip_prefix("grad0.unused.")).collect();
    let ours_unused: BTreeSet<&str> =
        base.grad0.iter().filter(|(_, g)| g.is_none()).map(|(k, _)| k.as_str()).collect();
    let differ: Vec<&str> = theirs_unused
        .symmetric_difference(&ours_unused)
        .copied()
        .filter(|k| !IGNORED_KEYS.contains(k))
        .collect();
    if !differ.is_empty() {
        return Err(golden_error(
            golden,
            format!(
                "parameters with and without gradient differ from the official: {}",
                differ.join(", ")
            ),
        ));
    }
    rows.push(ParityRow {
        golden: name.to_owned(),
        key: format!("grad0.unused ({} parameters, as the golden's)", ours_unused.len()),
        error: 0.0,
        tolerance: 0.0,
    });

    for (key, grad) in &base.grad0 {
        let Some(grad) = grad else { continue };
        let norm_key = format!("grad0.norm.{key}");
        rows.push(scalar_row(
            name,
            norm_key.clone(),
            l2(grad),
            scalar(golden, &norm_key)?,
            TRAINING_TENSOR_TOLERANCE,
        ));
        let head_key = format!("grad0.head.{key}");
        let reference = golden.get(&head_key)?;
        rows.push(ParityRow {
            golden: name.to_owned(),
            key: head_key,
            error: relative_l2(head(grad, reference.data.len()), &reference.data),
            tolerance: TRAINING_TENSOR_TOLERANCE,
        });
    }

    let golden_params: BTreeSet<&str> =
        golden.keys().filter_map(|k| k.strip_prefix("delta.norm.")).collect();
    for key in base.delta.keys() {
        if !golden_params.contains(key.as_str()) {
            return Err(golden_error(golden, format!("the golden has no delta for `{key}`")));
        }
    }
    for key in &golden_params {
        let Some(delta) = base.delta.get(*key) else {
            if IGNORED_KEYS.contains(key) {
                continue;
            }
            return Err(golden_error(golden, format!("the model has no parameter `{key}`")));
        };
        if ours_unused.contains(key) {
            let max_abs = delta.iter().fold(0.0f64, |m, d| m.max(f64::from(d.abs())));
            rows.push(ParityRow {
                golden: name.to_owned(),
                key: format!("delta.max_abs.{key}"),
                error: max_abs,
                tolerance: 0.0,
            });
            continue;
        }
        let noisy_delta: Vec<&Vec<f32>> = noisy.iter().filter_map(|r| r.delta.get(*key)).collect();
        let norm_key = format!("delta.norm.{key}");
        let norms: Vec<[f32; 1]> = noisy_delta.iter().map(|d| [l2(d) as f32]).collect();
        let norms: Vec<&[f32]> = norms.iter().map(|n| n.as_slice()).collect();
        rows.push(noise_aware_row(
            name,
            norm_key.clone(),
            &[l2(delta) as f32],
            &norms,
            &[scalar(golden, &norm_key)? as f32],
            TRAINING_TENSOR_TOLERANCE,
            relative_l2,
        ));
        let head_key = format!("delta.head.{key}");
        let reference: &GoldenTensor = golden.get(&head_key)?;
        let len = reference.data.len();
        let g = &golden.get(&format!("grad0.head.{key}"))?.data;
        let largest = g.iter().fold(0.0f64, |m, v| m.max(f64::from(v.abs())));
        let mask: Vec<bool> =
            g.iter().map(|v| f64::from(v.abs()) >= DELTA_HEAD_GRADIENT_FLOOR * largest).collect();
        let heads: Vec<&[f32]> = noisy_delta.iter().map(|d| head(d, len)).collect();
        rows.push(noise_aware_row(
            name,
            head_key,
            head(delta, len),
            &heads,
            &reference.data,
            TRAINING_TENSOR_TOLERANCE,
            |a, b| masked_relative_l2(a, b, &mask),
        ));
    }

    for (i, (key, ours, shape)) in base.outputs.iter().enumerate() {
        let full_key = format!("final.{key}");
        let reference = golden.get(&full_key)?;
        if &reference.shape != shape {
            return Err(golden_error(
                golden,
                format!("`{full_key}` is {:?}, the model gives {shape:?}", reference.shape),
            ));
        }
        let reference = if *key == "pred_joints" {
            golden_final_joints(golden, &halpe)?
        } else {
            reference.data.clone()
        };
        let noise: Vec<&[f32]> = noisy.iter().map(|r| r.outputs[i].1.as_slice()).collect();
        rows.push(noise_aware_row(
            name,
            full_key,
            ours,
            &noise,
            &reference,
            TRAINING_TENSOR_TOLERANCE,
            relative_l2,
        ));
    }
    Ok(rows)
}
