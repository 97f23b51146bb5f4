//! Pseudo ground truth by per-image fine-tuning (paper §4, after EFT), as the authors' released
//! annotator does it (CrowdRec `utils/process.py::pseudo_train`; the recipe and its sources:
//! `docs/design/pseudo-ground-truth.md`).
//!
//! [`Annotator::fit_image`] takes the people of one image in fit batches (CrowdRec: up to 50
//! people each) and for each batch runs the network forward with no Gumbel noise (the network
//! in eval mode), the objective [`grouprec_losses::fit_loss`] against the batch's 2D keypoints,
//! and an AdamW step, iteration after iteration:
//! - weights: the pretrained ones and a fresh AdamW at each image; a later batch of the same
//!   image continues from the tuned weights and the optimizer's moments, with a fresh schedule
//!   (period [`FitSettings::later_period`]) whose base weight decay is the last one the
//!   previous schedule set — the released code's behaviour, which leaves it ≈ 0;
//! - schedule: the official `CyclicLRWithRestarts` with an epoch of one iteration, its
//!   `step()` before each forward pass, its `batch_step()` after each update;
//! - the rotation prior: the batch's first forward pass, detached (as axis-angle, rebuilt with
//!   Rodrigues, as CrowdRec stores it);
//! - stopping: at least `N + 2` forward passes (`N` = [`FitSettings::first_iterations`] for an
//!   image's first batch, [`FitSettings::later_iterations`] after), then at the first whose
//!   loss is strictly below the fifth-lowest loss so far (itself included), or at
//!   [`FitSettings::max_iterations`], which the released code does not have;
//! - the result: each person's prediction of the last forward pass (before its update).
//!
//! What is fine-tuned ([`FineTune`]): every parameter (CrowdRec, [`FineTune::Full`]), with
//! BatchNorm on its running statistics and dropout off (the released code's `model.eval()`):
//! burn's layers take their training path on an autodiff device unless their training flag is
//! off, so the annotator turns every flag off and leaves the parameters trainable. Or, for
//! large crowds on the CPU, only the relation head ([`FineTune::Head`], a departure): the
//! pretrained backbone's features are computed once per fit batch and the head is fine-tuned
//! on them.
//!
//! The 2D keypoints and the prediction's projection are in box units, `(pixel − box centre) /
//! b` with `b = 200 · scale` of the person's crop.

use burn::module::{Flag, Module, ModuleMapper, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use grouprec_data::DataError;
use grouprec_data::sample::host_tensor;
use grouprec_data::sample::{Batch, GroupSample, Padding, collate_padded};
use grouprec_eval::BatchInput;
use grouprec_geometry::axis_angle_to_matrix_spin;
use grouprec_losses::{FitInput, FitWeights, fit_loss};
use grouprec_model::GumbelNoise;
use grouprec_model::decode::KEYPOINT_NORMALIZER;
use grouprec_model::full::GroupRec;
use grouprec_smpl::Smpl;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::adamw::{AdamW, AdamWConfig};
use crate::schedule::{CyclicLrWithRestarts, ScheduleConfig};

/// Halpe-26 keypoints per person.
pub(crate) const KEYPOINTS: usize = 26;

/// Which parameters the annotation fine-tunes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FineTune {
    /// The whole network, backbone included (CrowdRec, EFT).
    #[default]
    Full,
    /// The relation head on the pretrained backbone's features, computed once (a departure,
    /// for large crowds on the CPU).
    Head,
}

impl std::fmt::Display for FineTune {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Full => "full",
            Self::Head => "head",
        })
    }
}

impl std::str::FromStr for FineTune {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "full" => Ok(Self::Full),
            "head" => Ok(Self::Head),
            other => Err(format!("fine-tune mode {other:?}: expected full or head")),
        }
    }
}

/// The fine-tuning recipe; [`Default`] is CrowdRec's GigaCrowd run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitSettings {
    /// AdamW's base learning rate (CrowdRec 1e-5).
    pub lr: f64,
    /// AdamW's base weight decay (torch's default 0.01, which CrowdRec keeps).
    pub weight_decay: f64,
    /// The schedule's floor (1e-7).
    pub min_lr: f64,
    /// First restart period of an image's first batch, iterations (20).
    pub first_period: f64,
    /// First restart period of the image's later batches (140).
    pub later_period: f64,
    /// Period multiplier at each restart (2).
    pub t_mult: f64,
    /// `N` of an image's first batch (260; CrowdRec's demo: 100).
    pub first_iterations: usize,
    /// `N` of the image's later batches (100; the demo: 50).
    pub later_iterations: usize,
    /// Stop a batch after this many forward passes even if its loss still falls (the released
    /// loop has no cap; a fit that hits it is reported).
    pub max_iterations: usize,
    /// People per fit batch (CrowdRec: 50); an image with more is fitted in consecutive
    /// batches of whole samples.
    pub max_people: usize,
    /// The objective's weights.
    pub weights: FitWeights,
    /// What is fine-tuned.
    pub fine_tune: FineTune,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            lr: 1e-5,
            weight_decay: 0.01,
            min_lr: 1e-7,
            first_period: 20.0,
            later_period: 140.0,
            t_mult: 2.0,
            first_iterations: 260,
            later_iterations: 100,
            max_iterations: 2000,
            max_people: 50,
            weights: FitWeights::crowdrec(),
            fine_tune: FineTune::Full,
        }
    }
}

/// One person's fitted parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonFit {
    /// Axis-angle pose, 72 values.
    pub pose: Vec<f32>,
    /// Shape, 10 values.
    pub betas: Vec<f32>,
    /// Camera-frame translation, m.
    pub trans: [f32; 3],
    /// Mean distance in pixels between the fitted projection and the keypoints of positive
    /// confidence (NaN when none has; JSON `null`).
    #[serde(deserialize_with = "nan_from_null")]
    pub reprojection_px: f64,
    /// The same for the batch's first forward pass (the network's own prediction).
    #[serde(deserialize_with = "nan_from_null")]
    pub initial_reprojection_px: f64,
}

/// serde_json writes a NaN as `null`; read it back as NaN.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// How one fit batch went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchReport {
    /// People in the batch.
    pub people: usize,
    /// Forward passes run.
    pub iterations: usize,
    /// The objective at the first forward pass.
    #[serde(deserialize_with = "nan_from_null")]
    pub initial_loss: f64,
    /// The objective at the last forward pass (the one whose prediction is kept).
    #[serde(deserialize_with = "nan_from_null")]
    pub final_loss: f64,
    /// True when [`FitSettings::max_iterations`] ended the fit.
    pub capped: bool,
}

/// One image's result: its people in the order of the batches given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageFit {
    /// Per person.
    pub people: Vec<PersonFit>,
    /// Per fit batch.
    pub batches: Vec<BatchReport>,
}

/// Where a fit is, told after each forward pass ([`Annotator::fit_image_with`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// Fit batch of the image (0-based).
    pub batch: usize,
    /// Fit batches of the image.
    pub batches: usize,
    /// Forward passes of this batch so far.
    pub iteration: usize,
    /// The objective of the last one.
    pub loss: f64,
}

/// One fit batch: a model input and, per valid person (row-major), 26 keypoints
/// `(x, y, confidence)` in box units.
#[derive(Debug, Clone)]
pub struct FitBatch {
    /// The people, as the model reads them (features in head-only mode, or crops).
    pub batch: Batch,
    /// `[n · 26 · 3]` keypoints in box units.
    pub keypoints: Vec<f32>,
}

impl FitBatch {
    /// The batch's own 2D ground truth (`(p − c) / 256`) as fit targets in box units.
    pub fn from_ground_truth(batch: Batch) -> Self {
        let keypoints = to_box_units(&batch, &batch.gather(&batch.gt_keypoints_2d, KEYPOINTS * 3));
        FitBatch { batch, keypoints }
    }
}

/// `(p − c) / 256` keypoints of the valid people → box units `(p − c) / (200 · scale)`.
pub fn to_box_units(batch: &Batch, keypoints_256: &[f32]) -> Vec<f32> {
    let scales = batch.gather(&batch.scale, 1);
    let mut out = keypoints_256.to_vec();
    for (person, s) in out.chunks_mut(KEYPOINTS * 3).zip(scales) {
        let f = KEYPOINT_NORMALIZER as f32 / (200.0 * s);
        for k in person.chunks_mut(3) {
            k[0] *= f;
            k[1] *= f;
        }
    }
    out
}

/// One forward pass's prediction, detached, valid people row-major: `[n, 72]` pose, `[n, 10]`
/// betas, `[n, 3]` translation, `[n, 26 · 2]` keypoints in box units.
#[derive(Debug)]
struct Forward {
    pose: Tensor<2>,
    betas: Tensor<2>,
    cam_t: Tensor<2>,
    keypoints: Tensor<2>,
}

/// [`Forward`]'s values on the host.
#[derive(Debug, Default)]
struct HostForward {
    pose: Vec<f32>,
    betas: Vec<f32>,
    cam_t: Vec<f32>,
    keypoints: Vec<f32>,
}

impl Forward {
    fn host(self) -> HostForward {
        HostForward {
            pose: host(self.pose),
            betas: host(self.betas),
            cam_t: host(self.cam_t),
            keypoints: host(self.keypoints),
        }
    }
}

/// A tensor's f32 values (empty for another dtype).
fn host(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

/// Per-image fine-tuning of a trained model.
#[derive(Debug)]
pub struct Annotator<'a> {
    pretrained: &'a GroupRec,
    smpl: &'a Smpl,
    device: Device,
    settings: FitSettings,
}

impl<'a> Annotator<'a> {
    /// `pretrained` and `smpl` on `device`, an autodiff device.
    pub fn new(
        pretrained: &'a GroupRec,
        smpl: &'a Smpl,
        device: Device,
        settings: FitSettings,
    ) -> Self {
        Annotator { pretrained, smpl, device, settings }
    }

    /// The settings.
    pub fn settings(&self) -> &FitSettings {
        &self.settings
    }

    /// Fine-tunes the pretrained weights on one image's fit batches, in order.
    pub fn fit_image(&self, batches: &[FitBatch]) -> Result<ImageFit, TrainError> {
        self.fit_image_with(batches, &mut |_| {})
    }

    /// [`Self::fit_image`], telling `progress` after each forward pass.
    pub fn fit_image_with(
        &self,
        batches: &[FitBatch],
        progress: &mut dyn FnMut(FitProgress),
    ) -> Result<ImageFit, TrainError> {
        Ok(self.fit_image_tuned(batches, progress)?.0)
    }

    /// [`Self::fit_image_with`], with the fine-tuned model (the head alone in the head mode)
    /// as it is after the image's last update.
    pub fn fit_image_tuned(
        &self,
        batches: &[FitBatch],
        progress: &mut dyn FnMut(FitProgress),
    ) -> Result<(ImageFit, GroupRec), TrainError> {
        let s = &self.settings;
        let mut model = match s.fine_tune {
            FineTune::Full => inference_layers(self.pretrained.clone()),
            FineTune::Head => inference_layers(head_only(self.pretrained)),
        };
        let features;
        let batches = match (s.fine_tune, &self.pretrained.backbone) {
            (FineTune::Head, Some(_)) => {
                features = batches
                    .iter()
                    .map(|fb| {
                        Ok(FitBatch {
                            batch: backbone_features(self.pretrained, &fb.batch, &self.device)?,
                            keypoints: fb.keypoints.clone(),
                        })
                    })
                    .collect::<Result<Vec<_>, TrainError>>()?;
                &features[..]
            }
            _ => batches,
        };
        let mut opt = AdamW::new(AdamWConfig::default());
        let mut weight_decay = s.weight_decay;
        let mut out = ImageFit { people: Vec::new(), batches: Vec::new() };
        for (k, fb) in batches.iter().enumerate() {
            let (period, n) = if k == 0 {
                (s.first_period, s.first_iterations)
            } else {
                (s.later_period, s.later_iterations)
            };
            let mut schedule = CyclicLrWithRestarts::new(ScheduleConfig {
                base_lr: s.lr,
                base_weight_decay: weight_decay,
                min_lr: s.min_lr,
                batch_size: 1,
                epoch_size: 1,
                restart_period: period,
                t_mult: s.t_mult,
            });
            let tell = &mut |iteration, loss| {
                progress(FitProgress { batch: k, batches: batches.len(), iteration, loss })
            };
            let (next, people, report) =
                self.fit_batch(model, &mut opt, &mut schedule, (fb, n), tell)?;
            model = next;
            if let Some(p) = schedule.current() {
                weight_decay = p.weight_decay;
            }
            out.people.extend(people);
            out.batches.push(report);
        }
        Ok((out, model))
    }

    fn fit_batch(
        &self,
        mut model: GroupRec,
        opt: &mut AdamW,
        schedule: &mut CyclicLrWithRestarts,
        (fb, n): (&FitBatch, usize),
        progress: &mut dyn FnMut(usize, f64),
    ) -> Result<(GroupRec, Vec<PersonFit>, BatchReport), TrainError> {
        let batch = &fb.batch;
        let people = batch.num_people();
        let device = &self.device;
        let input = batch.model_input(device);
        let target = host_tensor(&fb.keypoints, [people, KEYPOINTS, 3], device);
        // Box size b per person, and the factor from the model's 1/256 units to box units.
        let b: Vec<f32> = batch.gather(&batch.scale, 1).iter().map(|s| 200.0 * s).collect();
        let to_box = host_tensor(
            &b.iter().map(|b| KEYPOINT_NORMALIZER as f32 / b).collect::<Vec<_>>(),
            [people, 1, 1],
            device,
        );
        // CrowdRec's batch is one image: the crowd term couples all of its people.
        let valid = Tensor::<2>::ones([1, people], device);
        let mut prior: Option<Tensor<4>> = None;
        let mut losses: Vec<f64> = Vec::new();
        // The kept forward pass stays on the device (detached) until the fit ends: one host
        // copy per batch, not one per iteration.
        let mut kept: Option<Forward> = None;
        let mut initial_kp: Option<Tensor<2>> = None;
        let (mut count, mut not_fitted, mut capped) = (0usize, true, false);
        while count < n || not_fitted {
            if count >= self.settings.max_iterations {
                capped = true;
                break;
            }
            let params = schedule.start_epoch();
            let pred = model.predict(&input, GumbelNoise::Off, self.smpl)?;
            let prior_rotmat = prior
                .get_or_insert_with(|| {
                    let pose = pred.pred_pose.clone().detach().reshape([people * 24, 3]);
                    axis_angle_to_matrix_spin(pose).reshape([people, 24, 3, 3])
                })
                .clone();
            let kp_box = pred.pred_keypoints_2d.clone() * to_box.clone();
            let joints_cam =
                pred.pred_joints.clone() + pred.pred_cam_t.clone().reshape([people, 1, 3]);
            let terms = fit_loss(
                &FitInput {
                    pred_rotmat: pred.pred_rotmat.clone(),
                    prior_rotmat,
                    pred_betas: pred.pred_shape.clone(),
                    pred_keypoints_2d: kp_box.clone(),
                    keypoints_2d: target.clone(),
                    pred_joints_cam: joints_cam,
                    valid: valid.clone(),
                },
                &self.settings.weights,
            );
            let loss = terms.total.clone().into_scalar::<f64>();
            if !loss.is_finite() {
                return Err(TrainError::NonFinite {
                    epoch: 0,
                    step: count as u64,
                    what: format!("annotation objective = {loss}"),
                    last_good: None,
                });
            }
            let forward = Forward {
                pose: pred.pred_pose.clone().inner(),
                betas: pred.pred_shape.clone().inner(),
                cam_t: pred.pred_cam_t.clone().inner(),
                keypoints: kp_box.reshape([people, KEYPOINTS * 2]).inner(),
            };
            initial_kp.get_or_insert_with(|| forward.keypoints.clone());
            kept = Some(forward);
            losses.push(loss);
            progress(count + 1, loss);
            if count > n && loss < fifth_lowest(&losses) {
                not_fitted = false;
            }
            let grads = GradientsParams::from_grads(terms.total.backward(), &model);
            let (next, _) = opt.step(params, model, grads);
            model = next;
            schedule.batch_step()?;
            count += 1;
        }
        let HostForward { pose, betas, cam_t, keypoints: kp } =
            kept.map(Forward::host).unwrap_or_default();
        let initial_kp = initial_kp.map(host).unwrap_or_default();
        let fits = (0..people)
            .map(|i| PersonFit {
                pose: pose.get(i * 72..(i + 1) * 72).map(<[f32]>::to_vec).unwrap_or_default(),
                betas: betas.get(i * 10..(i + 1) * 10).map(<[f32]>::to_vec).unwrap_or_default(),
                trans: [0, 1, 2].map(|c| cam_t.get(i * 3 + c).copied().unwrap_or(f32::NAN)),
                reprojection_px: reprojection_px(&kp, &fb.keypoints, i, b[i]),
                initial_reprojection_px: reprojection_px(&initial_kp, &fb.keypoints, i, b[i]),
            })
            .collect();
        let report = BatchReport {
            people,
            iterations: losses.len(),
            initial_loss: losses.first().copied().unwrap_or(f64::NAN),
            final_loss: losses.last().copied().unwrap_or(f64::NAN),
            capped,
        };
        Ok((model, fits, report))
    }
}

/// Turns off every training flag of `model` (BatchNorm on running statistics, no dropout),
/// its parameters still trainable: the released annotator's `model.eval()` on a model it
/// still optimises.
pub fn inference_layers(model: GroupRec) -> GroupRec {
    struct Off;
    impl ModuleMapper for Off {
        fn map_flag(&mut self, flag: Param<Flag>) -> Param<Flag> {
            flag.with_value(false)
        }
    }
    model.map(&mut Off)
}

/// The relation head of `model` alone, as a `relation_head` model reading features.
fn head_only(model: &GroupRec) -> GroupRec {
    let mut config = model.config.clone();
    config.model = grouprec_model::ModelKind::RelationHead;
    GroupRec { backbone: None, head: model.head.clone(), config }
}

/// `batch` with the pretrained backbone's features of its crops in place of the crops
/// (computed on `device` without autodiff); a feature batch is returned as it is.
pub fn backbone_features(
    model: &GroupRec,
    batch: &Batch,
    device: &Device,
) -> Result<Batch, TrainError> {
    if batch.crops.is_none() || model.backbone.is_none() {
        return Ok(batch.clone());
    }
    let plain = device.clone().without_autodiff();
    let prepared = model.valid().prepare(&batch.model_input(&plain))?;
    let [_, _, dim] = prepared.head_input.features.dims();
    let features = host3(prepared.head_input.features);
    Ok(Batch { features, feature_dim: dim, crops: None, ..batch.clone() })
}

fn host3(t: Tensor<3>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

/// The fit batches of each image of `samples`: consecutive samples of one frame (dataset,
/// sequence, frame) are one image, cut into batches of whole samples holding at most
/// `max_people` people (a sample larger than that alone), padded as `padding` says.
pub fn image_batches(
    samples: &[GroupSample],
    padding: Padding,
    max_people: usize,
) -> Result<Vec<Vec<Batch>>, DataError> {
    let same_image = |a: &GroupSample, b: &GroupSample| {
        (&a.source.dataset, &a.source.sequence, &a.source.frame)
            == (&b.source.dataset, &b.source.sequence, &b.source.frame)
    };
    samples
        .chunk_by(same_image)
        .map(|image| {
            fit_groups(image, max_people)
                .into_iter()
                .map(|range| collate_padded(&image[range], padding))
                .collect()
        })
        .collect()
}

/// One image's samples cut into runs of whole samples holding at most `max_people` people
/// (a sample larger than that alone): the samples of each fit batch.
pub fn fit_groups(image: &[GroupSample], max_people: usize) -> Vec<std::ops::Range<usize>> {
    let mut groups = Vec::new();
    let mut start = 0;
    while start < image.len() {
        let mut end = start + 1;
        let mut people = image[start].people.len();
        while end < image.len() && people + image[end].people.len() <= max_people {
            people += image[end].people.len();
            end += 1;
        }
        groups.push(start..end);
        start = end;
    }
    groups
}

/// `np.sort(losses)[:5].max()`: the fifth-lowest loss, or the largest of fewer.
fn fifth_lowest(losses: &[f64]) -> f64 {
    let mut sorted = losses.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.iter().take(5).copied().fold(f64::NEG_INFINITY, f64::max)
}

/// Person `i`'s mean pixel distance between predicted (`[n · 26 · 2]`) and target
/// (`[n · 26 · 3]`) keypoints in box units, over the targets of positive confidence.
pub(crate) fn reprojection_px(pred: &[f32], target: &[f32], i: usize, b: f32) -> f64 {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for j in 0..KEYPOINTS {
        let (p, t) = ((i * KEYPOINTS + j) * 2, (i * KEYPOINTS + j) * 3);
        let (Some(p), Some(t)) = (pred.get(p..p + 2), target.get(t..t + 3)) else { continue };
        if t[2] > 0.0 {
            sum += f64::from(p[0] - t[0]).hypot(f64::from(p[1] - t[1]));
            count += 1;
        }
    }
    if count == 0 { f64::NAN } else { sum / count as f64 * f64::from(b) }
}

#[cfg(test)]
#[path = "annotate_tests.rs"]
mod tests;
