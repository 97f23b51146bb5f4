//! The measured effect of annotation where the 3D truth is known (issue 27, item 3): the
//! synthetic crowds' test images are annotated from their ground-truth 2D keypoints, made
//! noisy as a 2D detector's are, and the fits are scored against the 3D truth beside the
//! network's own prediction.
//!
//! Noise ([`KeypointNoise`]): every keypoint moves by an isotropic Gaussian of
//! [`KeypointNoise::sigma_px`] pixels; a [`KeypointNoise::occluded_fraction`] of each person's
//! keypoints, drawn at random, is treated as occluded — moved by
//! [`KeypointNoise::occluded_sigma_px`] and given confidence [`KeypointNoise::occluded_conf`]
//! (a 2D detector's guess at a hidden joint). Keypoints of confidence 0 stay as they are.
//!
//! Scores ([`Score`]): MPJPE / PA-MPJPE / PVE as `grouprec train` reports them (Halpe-26
//! ground truth, LSP-14 hip-aligned, mean of batch means), and PCOD, the official percentage
//! of correctly ordered depth pairs per image (camera-frame translation depth, GigaCrowd's
//! equal band), averaged over images with at least two people.

use std::time::Instant;

use burn::prelude::*;
use grouprec_data::DataError;
use grouprec_data::sample::{Batch, GroupSample, host_tensor};
use grouprec_eval::BatchInput;
use grouprec_eval::metrics::{PcodInput, pcod_official};
use grouprec_model::GumbelNoise;
use grouprec_model::decode::KEYPOINT_NORMALIZER;
use grouprec_model::full::GroupRec;
use grouprec_rng::{SplitMix64, unit_f64};
use grouprec_smpl::{Pose, Smpl, SmplInput};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::annotate::{
    Annotator, FitBatch, ImageFit, KEYPOINTS, PersonFit, reprojection_px, to_box_units,
};
use crate::step::{EvalBody, EvalSummary, Scores};

/// How the ground-truth keypoints are degraded before annotation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeypointNoise {
    /// Standard deviation of every keypoint's offset, px.
    pub sigma_px: f64,
    /// Fraction of each person's keypoints treated as occluded.
    pub occluded_fraction: f64,
    /// Standard deviation of an occluded keypoint's offset, px.
    pub occluded_sigma_px: f64,
    /// Confidence of an occluded keypoint.
    pub occluded_conf: f32,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for KeypointNoise {
    fn default() -> Self {
        KeypointNoise {
            sigma_px: 3.0,
            occluded_fraction: 0.2,
            occluded_sigma_px: 15.0,
            occluded_conf: 0.2,
            seed: 1,
        }
    }
}

/// A standard normal draw (Box–Muller on two uniform draws).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u1 = unit_f64(rng.next_u64()).max(f64::MIN_POSITIVE);
    let u2 = unit_f64(rng.next_u64());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The batch's ground-truth keypoints with `noise` applied, as fit targets in box units.
pub fn noisy_targets(batch: &Batch, noise: &KeypointNoise, rng: &mut SplitMix64) -> FitBatch {
    let mut kp = batch.gather(&batch.gt_keypoints_2d, 26 * 3); // (p − c) / 256
    for person in kp.chunks_mut(26 * 3) {
        for k in person.chunks_mut(3) {
            if k[2] <= 0.0 {
                continue;
            }
            let occluded = unit_f64(rng.next_u64()) < noise.occluded_fraction;
            let sigma = if occluded { noise.occluded_sigma_px } else { noise.sigma_px }
                / KEYPOINT_NORMALIZER;
            k[0] += (sigma * normal(rng)) as f32;
            k[1] += (sigma * normal(rng)) as f32;
            if occluded {
                k[2] = noise.occluded_conf;
            }
        }
    }
    FitBatch { keypoints: to_box_units(batch, &kp), batch: batch.clone() }
}

/// One row of the study.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// MPJPE / PA-MPJPE / PVE.
    pub summary: EvalSummary,
    /// Mean per-image PCOD in percent (`None` without an image of two people).
    pub pcod: Option<f64>,
    /// Mean reprojection error against the noisy keypoints of positive confidence, px.
    pub reprojection_px: f64,
    /// Mean forward passes per image (0 for the network's own prediction).
    pub iterations_per_image: f64,
    /// Wall seconds per image.
    pub seconds_per_image: f64,
}

/// Host parameters of one person, as [`score`] reads them.
struct Params<'a> {
    pose: &'a [f32],
    betas: &'a [f32],
    trans: [f32; 3],
}

#[derive(Default)]
struct Tally {
    scores: Scores,
    pcod: Vec<f64>,
    reprojection: Vec<f64>,
    iterations: usize,
}

impl Tally {
    /// Scores one image's batches against the fitted parameters (people in batch order).
    fn add_image(
        &mut self,
        batches: &[&Batch],
        people: &[Params<'_>],
        body: &EvalBody,
        device: &Device,
    ) {
        let mut offset = 0;
        let (mut gt_z, mut pred_z) = (Vec::new(), Vec::new());
        for batch in batches {
            let n = batch.num_people();
            let fits = &people[offset..offset + n];
            offset += n;
            let pose: Vec<f32> = fits.iter().flat_map(|p| p.pose.iter().copied()).collect();
            let betas: Vec<f32> = fits.iter().flat_map(|p| p.betas.iter().copied()).collect();
            let pose = host_tensor(&pose, [n, 72], device);
            let betas = host_tensor(&betas, [n, 10], device);
            let out = body.smpl.forward(SmplInput {
                betas,
                pose: Pose::AxisAngle(pose),
                translation: None,
            });
            if let Some(joints) = out.halpe {
                let targets = batch.targets(device, &body.smpl);
                self.scores.add(batch.num_joints, joints, out.vertices, &targets, body);
            }
            gt_z.extend(batch.gather(&batch.gt_cam_t, 3).chunks(3).map(|t| f64::from(t[2])));
            pred_z.extend(fits.iter().map(|p| f64::from(p.trans[2])));
        }
        if let Some(p) = pcod_official(&PcodInput { gt_depths: &gt_z, pred_depths: &pred_z })
            .and_then(|p| p.percent())
        {
            self.pcod.push(p);
        }
    }

    fn finish(self, images: usize, seconds: f64) -> Score {
        let mean = |v: &[f64]| {
            let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        Score {
            summary: self.scores.summary(),
            pcod: mean(&self.pcod),
            reprojection_px: mean(&self.reprojection).unwrap_or(f64::NAN),
            iterations_per_image: self.iterations as f64 / images.max(1) as f64,
            seconds_per_image: seconds / images.max(1) as f64,
        }
    }
}

/// The network's own prediction (no Gumbel noise) on each image's batches, scored; the
/// reprojection error is against the same noisy keypoints the annotations fit.
pub fn score_network(
    model: &GroupRec,
    images: &[Vec<FitBatch>],
    body: &EvalBody,
    device: &Device,
) -> Result<Score, TrainError> {
    let started = Instant::now();
    let model = model.valid();
    let mut tally = Tally::default();
    for image in images {
        let mut fits = Vec::new();
        for fb in image {
            let pred =
                model.predict(&fb.batch.model_input(device), GumbelNoise::Off, &body.smpl)?;
            let host = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap_or_default();
            let (pose, betas, cam_t) =
                (host(pred.pred_pose), host(pred.pred_shape), host(pred.pred_cam_t));
            let b: Vec<f32> = fb.batch.gather(&fb.batch.scale, 1);
            let n = fb.batch.num_people();
            // The model's (p − c) / 256 keypoints in box units, as the fit targets are.
            let mut kp = host(pred.pred_keypoints_2d.reshape([n, 52]));
            for (person, s) in kp.chunks_mut(52).zip(&b) {
                person.iter_mut().for_each(|v| *v *= KEYPOINT_NORMALIZER as f32 / (200.0 * s));
            }
            for i in 0..n {
                let px = reprojection_px(&kp, &fb.keypoints, i, 200.0 * b[i]);
                fits.push(PersonFit {
                    pose: pose[i * 72..(i + 1) * 72].to_vec(),
                    betas: betas[i * 10..(i + 1) * 10].to_vec(),
                    trans: [cam_t[i * 3], cam_t[i * 3 + 1], cam_t[i * 3 + 2]],
                    reprojection_px: px,
                    initial_reprojection_px: px,
                });
            }
        }
        add(&mut tally, image, &fits, body, device);
    }
    Ok(tally.finish(images.len(), started.elapsed().as_secs_f64()))
}

/// Every image annotated by `annotator` (on its autodiff device), the fits scored on the plain
/// `device` through `body`.
pub fn score_annotation(
    annotator: &Annotator<'_>,
    images: &[Vec<FitBatch>],
    body: &EvalBody,
    device: &Device,
) -> Result<Score, TrainError> {
    let started = Instant::now();
    let fits =
        images.iter().map(|image| annotator.fit_image(image)).collect::<Result<Vec<_>, _>>()?;
    Ok(score_fits(images, &fits, body, device, started.elapsed().as_secs_f64()))
}

/// The fits of `images` (one [`ImageFit`] per image, in order) scored on the plain `device`
/// through `body`; `seconds` is the time they took.
pub fn score_fits(
    images: &[Vec<FitBatch>],
    fits: &[ImageFit],
    body: &EvalBody,
    device: &Device,
    seconds: f64,
) -> Score {
    let mut tally = Tally::default();
    for (image, fit) in images.iter().zip(fits) {
        tally.iterations += fit.batches.iter().map(|b| b.iterations).sum::<usize>();
        add(&mut tally, image, &fit.people, body, device);
    }
    tally.finish(images.len(), seconds)
}

fn add(
    tally: &mut Tally,
    image: &[FitBatch],
    fits: &[PersonFit],
    body: &EvalBody,
    device: &Device,
) {
    tally.reprojection.extend(fits.iter().map(|p| p.reprojection_px));
    let batches: Vec<&Batch> = image.iter().map(|fb| &fb.batch).collect();
    let params: Vec<Params<'_>> =
        fits.iter().map(|p| Params { pose: &p.pose, betas: &p.betas, trans: p.trans }).collect();
    tally.add_image(&batches, &params, body, device);
}

/// Copies of `samples` whose labels are the annotation's instead of the truth, as a dataset
/// built from pseudo ground truth is: per person the fitted pose, betas and translation, the
/// Halpe-26 joints of that body (zero translation, confidence 1), and as 2D labels the
/// keypoints the fit saw (`images`' targets, back in `(p − c) / 256` units). The feature,
/// box and camera stay, and the annotated torso centre is dropped (it is 3D truth).
///
/// `images` and `fits` are [`image_batches`](crate::annotate::image_batches) of `samples` and
/// their fits, in order, so the people of all fits are the people of `samples` in order.
pub fn pseudo_samples(
    samples: &[GroupSample],
    images: &[Vec<FitBatch>],
    fits: &[ImageFit],
    smpl: &Smpl,
    device: &Device,
) -> Result<Vec<GroupSample>, TrainError> {
    let people: Vec<&PersonFit> = fits.iter().flat_map(|f| &f.people).collect();
    let keypoints: Vec<&[f32]> =
        images.iter().flatten().flat_map(|fb| fb.keypoints.chunks(KEYPOINTS * 3)).collect();
    let total: usize = samples.iter().map(|s| s.people.len()).sum();
    if people.len() != total || keypoints.len() != total {
        return Err(TrainError::Data(DataError::Batch(format!(
            "{} fitted people and {} keypoint sets for {total} people of the samples",
            people.len(),
            keypoints.len()
        ))));
    }
    let n = total;
    let pose: Vec<f32> = people.iter().flat_map(|p| p.pose.iter().copied()).collect();
    let betas: Vec<f32> = people.iter().flat_map(|p| p.betas.iter().copied()).collect();
    let joints = if n == 0 {
        Vec::new()
    } else {
        let out = smpl.forward(SmplInput {
            betas: host_tensor(&betas, [n, 10], device),
            pose: Pose::AxisAngle(host_tensor(&pose, [n, 72], device)),
            translation: None,
        });
        let halpe = out.halpe.ok_or_else(|| {
            DataError::Batch("the body model has no Halpe-26 regressor".to_owned())
        })?;
        halpe.into_data().iter::<f32>().collect::<Vec<_>>()
    };
    let mut k = 0;
    let mut out = samples.to_vec();
    for sample in &mut out {
        for person in &mut sample.people {
            let fit = people[k];
            // Box units (p − c) / (200 · s) back to the samples' (p − c) / 256.
            let f = 200.0 * person.scale / KEYPOINT_NORMALIZER as f32;
            person.keypoints_2d =
                keypoints[k].chunks(3).map(|q| [q[0] * f, q[1] * f, q[2]]).collect();
            person.pose.clone_from(&fit.pose);
            person.betas.clone_from(&fit.betas);
            person.cam_t = fit.trans;
            person.joints_3d = joints[k * KEYPOINTS * 3..(k + 1) * KEYPOINTS * 3]
                .chunks(3)
                .map(|j| [j[0], j[1], j[2], 1.0])
                .collect();
            person.has_smpl = true;
            person.has_3d = true;
            person.torso = None;
            k += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::annotate::{BatchReport, image_batches};
    use crate::config::TrainConfig;
    use crate::trainer::{SampleSet, TrainData, body_model, padding, synthetic_unlabelled};

    const TINY: &str = r#"
[model]
scales = [1, 3]
slots = 4
feature_dim = 32
appearance_dim = 32
hidden_dim = 16

[data.synthetic]
train_scenes = 2
val_scenes = 1
test_scenes = 3
seed = 3

[data.synthetic.generator]
feature_dim = 32
groups = [2, 3]
group_size = [2, 3]
"#;

    /// Fits that are the truth give back the samples' labels; the 2D labels survive the trip
    /// through box units; the torso (3D truth) is dropped.
    #[test]
    fn pseudo_labels_of_the_truth_are_the_truth() {
        let c = TrainConfig::from_toml(TINY, Path::new("tiny.toml")).expect("config");
        let body = body_model(&c).expect("body");
        let plain = grouprec_device::flex();
        let d = TrainData::synthetic(&c, &body, &plain).expect("data");
        let SampleSet::Memory(samples) = &d.test else { panic!("in memory") };
        let images: Vec<Vec<FitBatch>> = image_batches(samples, padding(&c), 50)
            .expect("batches")
            .into_iter()
            .map(|bs| bs.into_iter().map(FitBatch::from_ground_truth).collect())
            .collect();
        let fits: Vec<ImageFit> = images
            .iter()
            .map(|image| {
                let mut people = Vec::new();
                for fb in image {
                    let b = &fb.batch;
                    let (pose, betas, t) = (
                        b.gather(&b.gt_pose, 72),
                        b.gather(&b.gt_betas, 10),
                        b.gather(&b.gt_cam_t, 3),
                    );
                    for i in 0..b.num_people() {
                        people.push(PersonFit {
                            pose: pose[i * 72..(i + 1) * 72].to_vec(),
                            betas: betas[i * 10..(i + 1) * 10].to_vec(),
                            trans: [t[3 * i], t[3 * i + 1], t[3 * i + 2]],
                            reprojection_px: 0.0,
                            initial_reprojection_px: 0.0,
                        });
                    }
                }
                let report = BatchReport {
                    people: people.len(),
                    iterations: 0,
                    initial_loss: 0.0,
                    final_loss: 0.0,
                    capped: false,
                };
                ImageFit { people, batches: vec![report] }
            })
            .collect();
        let smpl = Smpl::new(&body, &plain);
        let pseudo = pseudo_samples(samples, &images, &fits, &smpl, &plain).expect("pseudo");
        assert_eq!(pseudo.len(), samples.len());
        let mut people = 0;
        for (p, s) in pseudo.iter().zip(samples) {
            for (q, r) in p.people.iter().zip(&s.people) {
                people += 1;
                assert_eq!((&q.pose, &q.betas, q.cam_t), (&r.pose, &r.betas, r.cam_t));
                assert_eq!(q.feature, r.feature);
                assert!(q.torso.is_none() && q.has_smpl && q.has_3d);
                for (a, b) in q.keypoints_2d.iter().zip(&r.keypoints_2d) {
                    for k in 0..3 {
                        assert!((a[k] - b[k]).abs() < 1e-6, "keypoint {a:?} vs {b:?}");
                    }
                }
                for (a, b) in q.joints_3d.iter().zip(&r.joints_3d) {
                    for k in 0..3 {
                        assert!((a[k] - b[k]).abs() < 1e-5, "joint {a:?} vs {b:?}");
                    }
                }
            }
        }
        assert!(people > 5, "{people} people");
        // One fit too few: refused, not misaligned.
        let mut short = fits.clone();
        short[0].people.pop();
        assert!(pseudo_samples(samples, &images, &short, &smpl, &plain).is_err());
    }

    /// The unlabelled scenes are none of the three splits' and do not move them.
    #[test]
    fn unlabelled_scenes_are_a_fourth_stream() {
        let c = TrainConfig::from_toml(TINY, Path::new("tiny.toml")).expect("config");
        let body = body_model(&c).expect("body");
        let plain = grouprec_device::flex();
        let d = TrainData::synthetic(&c, &body, &plain).expect("data");
        let u = synthetic_unlabelled(&c, &body, &plain, 2).expect("unlabelled");
        assert_eq!(u[0].source.dataset, "synthetic-unlabelled");
        for split in [&d.train, &d.val, &d.test] {
            let SampleSet::Memory(s) = split else { panic!("in memory") };
            assert_ne!(s[0].people[0].pose, u[0].people[0].pose);
        }
        let again = synthetic_unlabelled(&c, &body, &plain, 3).expect("unlabelled");
        assert_eq!(again[0], u[0], "the stream does not depend on its length");
    }
}
