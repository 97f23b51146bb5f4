//! Boxes of an image → crops → the GroupRec model → people, as the official demo groups them.
//!
//! Per person, the crop the model was trained on (CLIFF 256×192 for HRNet-W48, SPIN 224×224
//! for ResNet-50) from `grouprec-data`, with its centre and scale. People are cut into samples
//! of the model's slot count **in detection order** (the official `len(boxes) // 8 + 1`
//! chunks, without the empty trailing one); padding slots carry valid 0, zero crop, focal 1 as
//! the official loader pads. People of different samples never interact. Samples of several
//! images share forward passes (up to [`Reconstructor::samples_per_forward`]); the result does
//! not depend on that grouping, since samples are independent.
//!
//! With the whole-crowd relation mode (`model.config.relation = Neighbourhoods`) an image is
//! one sample holding all its people: the backbone runs over the crops in pieces of at most
//! `samples_per_forward × slots` crops (the memory bound of the chunked path), then the
//! relation head reasons over the whole crowd at once (each person over its `slots` nearest).

use std::time::Instant;

use burn::prelude::*;
use grouprec_image::crops::{Crop, CropKind, RgbImage};
use grouprec_model::full::{Appearance, GroupRecInput};
use grouprec_model::{
    BackboneKind, GroupRec, GumbelNoise, GumbelRng, HeadKind, JointPrediction, Prediction,
    RelationHeadInput,
};
use grouprec_smpl::Smpl;
use grouprec_smpl::joints::{HALPE_26, RELATION_JOINT_HALPE_SLOTS};

use crate::InferError;
use crate::camera::ImageCamera;
use crate::schema::{GroupSlot, SkippedBox};

/// A person box of the image (from the detector or a boxes file).
pub use grouprec_image::PersonBox;

/// One image to reconstruct.
#[derive(Debug, Clone, Copy)]
pub struct ImageJob<'a> {
    /// The decoded photo.
    pub image: &'a RgbImage,
    /// Its people, in detection order.
    pub boxes: &'a [PersonBox],
    /// Its camera.
    pub camera: ImageCamera,
}

/// One reconstructed person (host values; camera frame, metres; pixels for 2D).
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    /// The box it came from.
    pub bbox: [f64; 4],
    /// Detector score.
    pub score: f64,
    /// Sample and slot it was reasoned in.
    pub group: GroupSlot,
    /// SMPL axis-angle pose (72), for the SMPL models.
    pub pose: Option<Vec<f32>>,
    /// SMPL betas (10), for the SMPL models.
    pub betas: Option<Vec<f32>>,
    /// `pred_cam_t`: camera-frame translation of the body.
    pub translation: [f32; 3],
    /// Joints in the camera frame (body-frame joints + translation), rows [`joint_names`].
    pub joints_3d: Vec<[f32; 3]>,
    /// Pinhole projection of `joints_3d` with the image's camera (pixels).
    pub keypoints_2d: Vec<[f32; 2]>,
    /// Mesh vertices in the camera frame, for the SMPL models.
    pub vertices: Option<Vec<[f32; 3]>>,
    /// The person's track through a clip ([`crate::clip`]); `None` for a photo, or a person
    /// not (yet) on a confirmed track.
    pub track_id: Option<u64>,
}

impl Person {
    /// Every predicted number is finite.
    pub fn is_finite(&self) -> bool {
        let flat = |v: &[[f32; 3]]| v.iter().flatten().all(|x| x.is_finite());
        self.translation.iter().all(|x| x.is_finite())
            && flat(&self.joints_3d)
            && self.keypoints_2d.iter().flatten().all(|x| x.is_finite())
            && self.pose.iter().chain(&self.betas).flatten().all(|x| x.is_finite())
            && self.vertices.as_deref().is_none_or(flat)
    }
}

/// The people of one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Reconstruction {
    /// Reconstructed people, in box order.
    pub people: Vec<Person>,
    /// Boxes that could not be cropped (degenerate), with the reason.
    pub skipped: Vec<SkippedBox>,
    /// Group samples the image was cut into.
    pub samples: usize,
}

/// Names of the joint rows a model kind outputs: Halpe-26 for the SMPL models, the 14
/// regressed joints (Halpe 5..18) for `relation_joint`.
pub fn joint_names(head: HeadKind) -> Vec<&'static str> {
    match head {
        HeadKind::Smpl => HALPE_26.to_vec(),
        HeadKind::Joints => HALPE_26[RELATION_JOINT_HALPE_SLOTS].to_vec(),
    }
}

/// How far a run has got, for a progress bar: a gigapixel frame has hundreds of slices and
/// a thousand people.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// Detector slices of the image being detected ([`grouprec_detect::Detector::detect_tiled_with`]).
    Slices {
        /// Slices detected so far.
        done: usize,
        /// Slices of the image.
        total: usize,
    },
    /// People through the backbone, over the images of one forward group.
    People {
        /// People whose crops went through the backbone so far.
        done: usize,
        /// People of the group.
        total: usize,
    },
}

/// Where a reconstruction's seconds went, stage by stage (for `grouprec-bench`). On a lazy
/// (GPU) device the backbone's work may finish only when the head's results are read back, so
/// part of it shows under `head` there; on the CPU every stage is timed alone.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageSeconds {
    /// Cutting the crops from the photos and uploading them.
    pub crops: f64,
    /// The image backbone over the crops.
    pub backbone: f64,
    /// The relation head, the body model's decode and the read-back to host values.
    pub head: f64,
}

/// Runs a model over images of people.
pub struct Reconstructor<'a> {
    /// The model (with a backbone: `relation` or `relation_joint`).
    pub model: &'a GroupRec,
    /// The body model the SMPL kinds decode with (needs the Halpe regressor); unused by
    /// `relation_joint`.
    pub smpl: &'a Smpl,
    /// Device the model lives on.
    pub device: Device,
    /// Most group samples per forward pass (memory bound: HRNet-W48 needs ≈ 0.2 GB per crop).
    pub samples_per_forward: usize,
    /// `None`: deterministic (Gumbel noise off, the default); `Some(seed)`: the official
    /// stochastic behaviour with sampled noise.
    pub noise_seed: Option<u64>,
    /// Told after each backbone pass ([`Progress::People`]).
    pub progress: Option<&'a dyn Fn(Progress)>,
}

impl std::fmt::Debug for Reconstructor<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reconstructor")
            .field("model", &self.model.kind())
            .field("samples_per_forward", &self.samples_per_forward)
            .field("noise_seed", &self.noise_seed)
            .field("progress", &self.progress.is_some())
            .finish_non_exhaustive()
    }
}

/// A person waiting for a slot: the crop is checked when the person is placed and cut only
/// for the forward pass that reads it, so at most one pass's crops are held (a crowd of 1,000
/// would hold 590 MB of CLIFF crops).
struct Pending {
    job: usize,
    bbox: PersonBox,
    center: [f64; 2],
    scale: f64,
    group: GroupSlot,
}

/// Host values of one prediction row (valid people only, in row order).
struct Outputs {
    pose: Option<Vec<f32>>,
    betas: Option<Vec<f32>>,
    cam_t: Vec<f32>,
    joints: Vec<f32>,
    verts: Option<Vec<f32>>,
    num_joints: usize,
    num_verts: usize,
    num_betas: usize,
}

fn host(t: Tensor<2>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn host3(t: Tensor<3>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

impl Reconstructor<'_> {
    /// The crop kind of the model's backbone.
    fn crop_kind(&self) -> Result<CropKind, InferError> {
        let kind = self.model.backbone.as_ref().map(|b| b.kind()).ok_or_else(|| {
            InferError::Model(format!(
                "model {} has no image backbone: inference from photos needs relation or \
                 relation_joint",
                self.model.kind()
            ))
        })?;
        Ok(match kind {
            BackboneKind::HrnetW48 => CropKind::Cliff,
            BackboneKind::Resnet50 => CropKind::Spin,
            BackboneKind::Resnet18 => CropKind::SpinSmall,
        })
    }

    /// Reconstructs the people of every job.
    pub fn reconstruct(&self, jobs: &[ImageJob<'_>]) -> Result<Vec<Reconstruction>, InferError> {
        Ok(self.reconstruct_timed(jobs)?.0)
    }

    /// [`Self::reconstruct`], with the seconds each stage took.
    pub fn reconstruct_timed(
        &self,
        jobs: &[ImageJob<'_>],
    ) -> Result<(Vec<Reconstruction>, StageSeconds), InferError> {
        let mut seconds = StageSeconds::default();
        let kind = self.crop_kind()?;
        let whole = self.model.config.relation.whole_frames();
        let slots = self.model.config.slots;
        let mut out: Vec<Reconstruction> = vec![Reconstruction::default(); jobs.len()];
        // Slots of everyone whose crop is valid, in job then detection order.
        let mut pending: Vec<Pending> = Vec::new();
        for (j, job) in jobs.iter().enumerate() {
            let mut placed = 0usize;
            for b in job.boxes {
                match kind.check(b.bbox) {
                    Ok((center, scale)) => {
                        let group = if whole {
                            GroupSlot { sample: 0, slot: placed }
                        } else {
                            GroupSlot { sample: placed / slots, slot: placed % slots }
                        };
                        pending.push(Pending { job: j, bbox: *b, center, scale, group });
                        placed += 1;
                    }
                    Err(e) => {
                        out[j].skipped.push(SkippedBox { bbox: b.bbox, reason: e.to_string() })
                    }
                }
            }
            out[j].samples = if whole { usize::from(placed > 0) } else { placed.div_ceil(slots) };
        }
        // Samples as runs of `pending` (a sample never spans two images).
        let mut samples: Vec<std::ops::Range<usize>> = Vec::new();
        let mut start = 0;
        for i in 0..pending.len() {
            let last = i + 1 == pending.len()
                || pending[i + 1].job != pending[i].job
                || pending[i + 1].group.sample != pending[i].group.sample;
            if last {
                samples.push(start..i + 1);
                start = i + 1;
            }
        }
        let mut rng = self.noise_seed.map(GumbelRng::seeded);
        let mut done = 0;
        let mut tell = |people: usize| {
            done += people;
            if let Some(progress) = self.progress {
                progress(Progress::People { done, total: pending.len() });
            }
        };
        if whole {
            // One image at a time: its whole crowd in one head pass.
            for range in &samples {
                let people = &pending[range.clone()];
                let outputs =
                    self.forward_whole(kind, people, jobs, rng.as_mut(), &mut tell, &mut seconds)?;
                for (row, p) in people.iter().enumerate() {
                    let camera = jobs[p.job].camera;
                    out[p.job].people.push(person(p, &outputs, row, camera));
                }
            }
            return Ok((out, seconds));
        }
        for chunk in samples.chunks(self.samples_per_forward.max(1)) {
            let outputs = self.forward(kind, chunk, &pending, jobs, rng.as_mut(), &mut seconds)?;
            let mut row = 0;
            for range in chunk {
                for p in &pending[range.clone()] {
                    let camera = jobs[p.job].camera;
                    out[p.job].people.push(person(p, &outputs, row, camera));
                    row += 1;
                }
            }
            tell(row);
        }
        Ok((out, seconds))
    }

    /// One forward pass over `chunk` samples.
    fn forward(
        &self,
        kind: CropKind,
        chunk: &[std::ops::Range<usize>],
        pending: &[Pending],
        jobs: &[ImageJob<'_>],
        rng: Option<&mut GumbelRng>,
        seconds: &mut StageSeconds,
    ) -> Result<Outputs, InferError> {
        let started = Instant::now();
        let slots = self.model.config.slots;
        let b = chunk.len();
        let (rows, cols) = kind.size();
        let crop_len = 3 * rows * cols;
        let bn = b * slots;
        let mut crops = vec![0.0f32; bn * crop_len];
        let mut valid = vec![0.0f32; bn];
        let mut center = vec![0.0f32; bn * 2];
        let mut scale = vec![0.0f32; bn];
        let mut img_h = vec![0.0f32; bn];
        let mut img_w = vec![0.0f32; bn];
        // The official loader pads focal with 1 (never 0: it divides by it).
        let mut focal = vec![1.0f32; bn];
        for (s, range) in chunk.iter().enumerate() {
            for (k, p) in pending[range.clone()].iter().enumerate() {
                let r = s * slots + k;
                let crop = cut(kind, jobs, p)?;
                crops[r * crop_len..(r + 1) * crop_len].copy_from_slice(&crop.data);
                valid[r] = 1.0;
                center[2 * r] = p.center[0] as f32;
                center[2 * r + 1] = p.center[1] as f32;
                scale[r] = p.scale as f32;
                let camera = jobs[p.job].camera;
                let [w, h] = camera.model_image_size();
                img_w[r] = w as f32;
                img_h[r] = h as f32;
                focal[r] = camera.focal as f32;
            }
        }
        let d = &self.device;
        let t2 = |v: &[f32]| Tensor::<1>::from_floats(v, d).reshape([b, slots]);
        let input = GroupRecInput {
            appearance: Appearance::Crops(
                Tensor::<1>::from_floats(crops.as_slice(), d).reshape([b, slots, 3, rows, cols]),
            ),
            slots: grouprec_model::Slots {
                valid: t2(&valid),
                center: Tensor::<1>::from_floats(center.as_slice(), d).reshape([b, slots, 2]),
                scale: t2(&scale),
                img_h: t2(&img_h),
                img_w: t2(&img_w),
                focal: t2(&focal),
            },
        };
        drop(crops);
        seconds.crops += started.elapsed().as_secs_f64();
        // `GroupRec::predict` split in its two halves, to time them apart.
        let started = Instant::now();
        let prepared = self.model.prepare(&input).map_err(model_error)?;
        seconds.backbone += started.elapsed().as_secs_f64();
        self.head_outputs(&prepared.head_input, rng, seconds)
    }

    /// The relation head and the body model over `input`, read back to host values.
    fn head_outputs(
        &self,
        input: &RelationHeadInput,
        rng: Option<&mut GumbelRng>,
        seconds: &mut StageSeconds,
    ) -> Result<Outputs, InferError> {
        let started = Instant::now();
        let noise = match rng {
            Some(r) => GumbelNoise::Sampled(r),
            None => GumbelNoise::Off,
        };
        let head = &self.model.head;
        let outputs = match head.config.head_kind {
            HeadKind::Smpl => {
                smpl_outputs(head.predict(input, noise, self.smpl).map_err(model_error)?)
            }
            HeadKind::Joints => {
                joint_outputs(head.predict_joints(input, noise).map_err(model_error)?)
            }
        };
        seconds.head += started.elapsed().as_secs_f64();
        Ok(outputs)
    }

    /// The whole crowd of one image (`people`, all of one job, in detection order): the
    /// backbone over the crops in pieces, then one relation-head pass over `[1, n]`.
    fn forward_whole(
        &self,
        kind: CropKind,
        people: &[Pending],
        jobs: &[ImageJob<'_>],
        rng: Option<&mut GumbelRng>,
        tell: &mut dyn FnMut(usize),
        seconds: &mut StageSeconds,
    ) -> Result<Outputs, InferError> {
        let backbone = self.model.backbone.as_ref().ok_or_else(|| {
            InferError::Model(format!("model {} has no image backbone", self.model.kind()))
        })?;
        let d = &self.device;
        let n = people.len();
        let (rows, cols) = kind.size();
        let crop_len = 3 * rows * cols;
        let piece = (self.samples_per_forward.max(1) * self.model.config.slots.max(1)).max(1);
        let mut features = Vec::with_capacity(n.div_ceil(piece));
        for group in people.chunks(piece) {
            let started = Instant::now();
            let mut crops = Vec::with_capacity(group.len() * crop_len);
            for p in group {
                crops.extend_from_slice(&cut(kind, jobs, p)?.data);
            }
            let x =
                Tensor::<1>::from_floats(crops.as_slice(), d).reshape([group.len(), 3, rows, cols]);
            drop(crops);
            seconds.crops += started.elapsed().as_secs_f64();
            let started = Instant::now();
            features.push(backbone.forward(x));
            seconds.backbone += started.elapsed().as_secs_f64();
            tell(group.len());
        }
        let features = Tensor::cat(features, 0);
        let dim = features.dims()[1];
        let camera = jobs[people[0].job].camera;
        let [w, h] = camera.model_image_size();
        let column = |f: &dyn Fn(&Pending) -> f32| -> Tensor<2> {
            let v: Vec<f32> = people.iter().map(f).collect();
            Tensor::<1>::from_floats(v.as_slice(), d).reshape([1, n])
        };
        let centers: Vec<f32> =
            people.iter().flat_map(|p| [p.center[0] as f32, p.center[1] as f32]).collect();
        let input = RelationHeadInput {
            features: features.reshape([1, n, dim]),
            slots: grouprec_model::Slots {
                valid: column(&|_| 1.0),
                center: Tensor::<1>::from_floats(centers.as_slice(), d).reshape([1, n, 2]),
                scale: column(&|p| p.scale as f32),
                img_h: column(&|_| h as f32),
                img_w: column(&|_| w as f32),
                focal: column(&|_| camera.focal as f32),
            },
        };
        self.head_outputs(&input, rng, seconds)
    }
}

fn model_error(e: grouprec_model::ConfigError) -> InferError {
    InferError::Model(e.to_string())
}

/// The pixels of a placed person's crop (checked when placed, so cutting cannot fail unless
/// the image changed).
fn cut(kind: CropKind, jobs: &[ImageJob<'_>], p: &Pending) -> Result<Crop, InferError> {
    kind.cut(jobs[p.job].image, p.bbox.bbox)
        .map_err(|e| InferError::Model(format!("crop of a checked box failed: {e}")))
}

fn smpl_outputs(p: Prediction) -> Outputs {
    let [_, nv, _] = p.pred_verts.dims();
    let [_, nj, _] = p.pred_joints.dims();
    let [_, nb] = p.pred_shape.dims();
    Outputs {
        pose: Some(host(p.pred_pose)),
        betas: Some(host(p.pred_shape)),
        cam_t: host(p.pred_cam_t),
        joints: host3(p.pred_joints),
        verts: Some(host3(p.pred_verts)),
        num_joints: nj,
        num_verts: nv,
        num_betas: nb,
    }
}

fn joint_outputs(p: JointPrediction) -> Outputs {
    // Only the regressed slots carry joints; the others are exact zeros.
    let joints =
        p.pred_joints.narrow(1, RELATION_JOINT_HALPE_SLOTS.start, RELATION_JOINT_HALPE_SLOTS.len());
    Outputs {
        pose: None,
        betas: None,
        cam_t: host(p.pred_cam_t),
        joints: host3(joints),
        verts: None,
        num_joints: RELATION_JOINT_HALPE_SLOTS.len(),
        num_verts: 0,
        num_betas: 0,
    }
}

/// Row `row` of `outputs` as a person placed in the camera frame.
fn person(p: &Pending, o: &Outputs, row: usize, camera: ImageCamera) -> Person {
    let t = [o.cam_t[3 * row], o.cam_t[3 * row + 1], o.cam_t[3 * row + 2]];
    let place = |v: &[f32], n: usize| -> Vec<[f32; 3]> {
        v[row * n * 3..(row + 1) * n * 3]
            .chunks_exact(3)
            .map(|c| [c[0] + t[0], c[1] + t[1], c[2] + t[2]])
            .collect()
    };
    let joints_3d = place(&o.joints, o.num_joints);
    let keypoints_2d = joints_3d.iter().map(|&j| camera.project(j)).collect();
    Person {
        bbox: p.bbox.bbox,
        score: p.bbox.score,
        group: p.group,
        pose: o.pose.as_ref().map(|v| v[row * 72..(row + 1) * 72].to_vec()),
        betas: o.betas.as_ref().map(|v| v[row * o.num_betas..(row + 1) * o.num_betas].to_vec()),
        translation: t,
        joints_3d,
        keypoints_2d,
        vertices: o.verts.as_ref().map(|v| place(v, o.num_verts)),
        track_id: None,
    }
}
