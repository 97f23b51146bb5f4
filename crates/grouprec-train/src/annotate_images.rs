//! `grouprec annotate` as a library: photos and the 2D keypoints of their people in; the
//! people fine-tuned onto their keypoints ([`crate::annotate`], paper §4) out, as files a
//! person can review and `grouprec train` can read.
//!
//! | file under the output folder | what it holds |
//! |---|---|
//! | `<stem>.json` | `infer`'s result schema (`grouprec_infer::schema`, version 3) with the fit: per person SMPL, translation, joints and keypoints, the reprojection error before and after and the fit batch; per image the iterations and losses of each fit batch. Written last: an image with this file is done, and a rerun resumes after it. |
//! | `labels/<stem>.pkl` | the image's pseudo ground truth in the official annotation layout (one sequence of one frame) |
//! | `review/<stem>.png` | the review sheet: the fitted meshes over the photo with each person's index, box and keypoints beside the side view with the same indices |
//! | `annot/<split>.pkl` | every annotated image in one official annotation file, rejected people left out: a dataset `grouprec train` reads as it is (`format = "official_pkl"`, `root` = the output folder) |
//! | `annotate.json` | the run: weights, model, fit settings, camera, keypoint file; a rerun into the same folder must have the same |
//!
//! Per person of the labels: the input keypoints (`halpe_joints_2d`, mapped onto Halpe-26),
//! the fitted `pose` and `betas`, `trans` (the fit's camera-frame translation, which the
//! official loader does not read), the image camera as `intri`, the box, its crop window, and
//! for HRNet-W48 models the pretrained backbone's feature of the crop as
//! `gt_box_cliff_features_hr48` (what the official head-only training reads). The crop window
//! is CLIFF's, as in the official files, whatever crop the model reads. Image paths are
//! stored relative to the output folder when the image lies inside it, else absolute.
//!
//! Rejections ([`Rejections`], `--reject FILE`): a JSON dict from image (file name or stem) to
//! the indices of the people to leave out, as the review sheet numbers them. They apply when
//! `annot/<split>.pkl` is written, at the end of every run, so a rerun with a reject file
//! after reviewing rewrites it without fitting anything again.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use burn::prelude::*;
use grouprec_data::DataError;
use grouprec_data::annotation::{
    CropWindow, Dataset, FrameAnnotation, Intrinsics, PersonAnnotation, SmplParams, Split,
};
use grouprec_data::groups::{CropStyle, GtBranch, SampleOptions, build_samples};
use grouprec_data::keypoint_file::KeypointFile;
use grouprec_data::official::{OfficialJoints, OfficialOptions, OfficialPkl};
use grouprec_data::sample::{Batch, BatchCrops, GroupSample, Padding, collate_padded, host_tensor};
use grouprec_image::crops::CliffCrop;
use grouprec_image::{CropKind, ReadOptions, RgbImage, read_rgb_with};
use grouprec_infer::export::{ResultContext, image_result};
use grouprec_infer::schema::{
    CameraInfo, DetectorInfo, FitBatchInfo, GroupSlot, ImageFitInfo, ImageInfo, ImageResult,
    ModelInfo, PersonFitInfo, SkippedBox,
};
use grouprec_infer::{CameraChoice, ImageCamera, Person, Reconstruction};
use grouprec_model::BackboneKind;
use grouprec_model::full::GroupRec;
use grouprec_smpl::joints::HALPE_26;
use grouprec_smpl::{Pose, Smpl, SmplInput};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::annotate::{
    Annotator, FineTune, FitBatch, FitProgress, FitSettings, ImageFit, backbone_features,
    fit_groups,
};

/// The dataset name of annotated frames (the official loader decides the 3D key by name; any
/// name but `Panoptic` and `JTA` is an SMPL dataset).
pub const DATASET: &str = "annotate";

/// What is annotated and how ([`ImageAnnotator`]).
#[derive(Debug, Clone)]
pub struct AnnotateSetup<'a> {
    /// The pretrained model, with its image backbone, on the autodiff `device`.
    pub model: &'a GroupRec,
    /// The body model on `device` (the fit).
    pub smpl: &'a Smpl,
    /// The body model on `plain` (the results).
    pub body: &'a Smpl,
    /// The plain device of `body`.
    pub plain: Device,
    /// The autodiff device the fit runs on.
    pub device: Device,
    /// The fine-tuning recipe.
    pub settings: FitSettings,
    /// The results' `model` record.
    pub model_info: ModelInfo,
}

/// One photo to annotate.
#[derive(Debug, Clone, Copy)]
pub struct AnnotateJob<'a> {
    /// The photo's path (messages, the JSON, the labels' `img_path`).
    pub path: &'a Path,
    /// The decoded photo.
    pub image: &'a RgbImage,
    /// Its people with their boxes and 2D keypoints.
    pub people: &'a [PersonAnnotation],
    /// Its camera.
    pub camera: ImageCamera,
    /// How the camera was chosen (`diagonal`, `focal`, …).
    pub camera_source: &'a str,
    /// The keypoint file, for the results' `detector` record.
    pub keypoints: &'a Path,
}

/// One annotated photo.
#[derive(Debug, Clone)]
pub struct AnnotatedImage {
    /// The pseudo ground truth (people kept, in order).
    pub frame: FrameAnnotation,
    /// The result record with the fit.
    pub result: ImageResult,
    /// The fitted people with their meshes (the review sheet's).
    pub reconstruction: Reconstruction,
    /// The fit.
    pub fit: ImageFit,
    /// The fit targets, per fit batch (the review sheet draws them).
    pub targets: Vec<FitBatch>,
}

/// Fine-tunes a pretrained model onto the people of photos, one photo at a time.
#[derive(Debug)]
pub struct ImageAnnotator<'a> {
    setup: AnnotateSetup<'a>,
    kind: CropKind,
}

fn fit_error(message: impl Into<String>) -> TrainError {
    TrainError::Data(DataError::Config(message.into()))
}

impl<'a> ImageAnnotator<'a> {
    /// Checks that the model reads photos and decodes SMPL bodies.
    pub fn new(setup: AnnotateSetup<'a>) -> Result<Self, TrainError> {
        let kind = match setup.model.backbone.as_ref().map(|b| b.kind()) {
            Some(BackboneKind::HrnetW48) => CropKind::Cliff,
            Some(BackboneKind::Resnet50) => CropKind::Spin,
            Some(BackboneKind::Resnet18) => CropKind::SpinSmall,
            None => {
                return Err(fit_error(format!(
                    "model {} has no image backbone: annotating photos needs relation",
                    setup.model.kind()
                )));
            }
        };
        if setup.model.head.config.head_kind != grouprec_model::HeadKind::Smpl {
            return Err(fit_error(format!(
                "model {} regresses joints, not SMPL bodies: annotation fits SMPL (relation)",
                setup.model.kind()
            )));
        }
        Ok(Self { setup, kind })
    }

    /// The fine-tuning recipe.
    pub fn settings(&self) -> &FitSettings {
        &self.setup.settings
    }

    /// Annotates one photo, telling `progress` after each forward pass of the fit.
    pub fn annotate(
        &self,
        job: &AnnotateJob<'_>,
        progress: &mut dyn FnMut(FitProgress),
    ) -> Result<AnnotatedImage, TrainError> {
        let s = &self.setup;
        let (w, h) = (job.image.width(), job.image.height());
        let camera = job.camera;
        let mut kept = Vec::new();
        let mut skipped = Vec::new();
        for p in job.people {
            let Some(bbox) = p.bbox else {
                skipped.push(SkippedBox { bbox: [0.0; 4], reason: "no box".into() });
                continue;
            };
            match self.kind.check(bbox) {
                // Only what a keypoint file gives: anything else the input carries is not the
                // annotation's to keep.
                Ok(_) => kept.push(PersonAnnotation {
                    id: p.id.clone(),
                    bbox: p.bbox,
                    score: p.score,
                    keypoints_2d: p.keypoints_2d.clone(),
                    ..Default::default()
                }),
                Err(e) => skipped.push(SkippedBox { bbox, reason: e.to_string() }),
            }
        }
        let frame = FrameAnnotation {
            dataset: DATASET.into(),
            sequence: String::new(),
            frame: job.path.display().to_string(),
            image: Some(job.path.to_owned()),
            width: w,
            height: h,
            intrinsics: Some(Intrinsics {
                fx: camera.focal,
                fy: camera.focal,
                cx: camera.principal_point[0],
                cy: camera.principal_point[1],
            }),
            people: kept,
            ..Default::default()
        };
        let config = &s.model.config;
        let whole = config.relation.whole_frames();
        let options = SampleOptions {
            slots: config.slots,
            whole_frames: whole,
            branch: GtBranch::Auto,
            crop: match self.kind {
                CropKind::Cliff => CropStyle::Cliff,
                CropKind::Spin | CropKind::SpinSmall => CropStyle::Spin,
            },
            features: false,
            image: ReadOptions::default(),
        };
        let samples = build_samples(&frame, &options, None)?;
        let padding = Padding::for_samples(whole, config.slots);
        let mut targets = Vec::new();
        let mut features = Vec::new();
        for range in fit_groups(&samples, s.settings.max_people) {
            let group = &samples[range];
            let batch = with_crops(collate_padded(group, padding)?, group, job.image, self.kind)?;
            // The pretrained backbone's features: the labels' feature, and the head mode's
            // input (computed once here, not again by the annotator).
            let with_features = backbone_features(s.model, &batch, &s.device)?;
            features
                .extend(with_features.gather(&with_features.features, with_features.feature_dim));
            let batch = if s.settings.fine_tune == FineTune::Head { with_features } else { batch };
            targets.push(FitBatch::from_ground_truth(batch));
        }
        let annotator = Annotator::new(s.model, s.smpl, s.device.clone(), s.settings);
        let fit = if targets.is_empty() {
            ImageFit { people: Vec::new(), batches: Vec::new() }
        } else {
            annotator.fit_image_with(&targets, progress)?
        };
        let scores: Vec<f64> = frame.people.iter().map(|p| p.score.unwrap_or(1.0)).collect();
        let reconstruction = self.reconstruction(&samples, &scores, &fit, camera, skipped)?;
        let feature_dim = s.model.head.config.feature_dim;
        let mut frame = frame;
        for (i, p) in frame.people.iter_mut().enumerate() {
            let f = &fit.people[i];
            let (sample, k) = place(&samples, i);
            let ps = &samples[sample].people[k];
            p.smpl = Some(SmplParams {
                pose: f.pose.iter().map(|&x| f64::from(x)).collect(),
                betas: f.betas.iter().map(|&x| f64::from(x)).collect(),
                translation: Some(f.trans.map(f64::from)),
            });
            p.focal = Some(camera.focal);
            // The official files store CLIFF's window whatever crop the model reads.
            p.crop = match self.kind {
                CropKind::Cliff => Some(CropWindow {
                    center: ps.center.map(f64::from),
                    scale: f64::from(ps.scale),
                }),
                CropKind::Spin | CropKind::SpinSmall => p
                    .bbox
                    .and_then(|b| CliffCrop::from_box(b).ok())
                    .map(|c| CropWindow { center: c.center, scale: c.scale }),
            };
            p.feature = (self.kind == CropKind::Cliff)
                .then(|| features[i * feature_dim..(i + 1) * feature_dim].to_vec());
        }
        let context = ResultContext {
            image: ImageInfo { path: job.path.display().to_string(), width: w, height: h },
            camera: CameraInfo {
                source: job.camera_source.to_owned(),
                focal: camera.focal,
                principal_point: camera.principal_point,
            },
            model: s.model_info.clone(),
            detector: DetectorInfo {
                source: "keypoints".into(),
                weights: Some(job.keypoints.display().to_string()),
                min_score: 0.0,
                tiles: None,
            },
            joint_names: HALPE_26.iter().map(|&n| n.to_owned()).collect(),
        };
        let mut result = image_result(context, &reconstruction);
        let mut batch_of = Vec::new();
        for (b, report) in fit.batches.iter().enumerate() {
            batch_of.extend(std::iter::repeat_n(b, report.people));
        }
        for (r, f) in result.people.iter_mut().zip(&fit.people) {
            r.fit = Some(PersonFitInfo {
                reprojection_px: finite(f.reprojection_px),
                initial_reprojection_px: finite(f.initial_reprojection_px),
                batch: batch_of.get(r.index).copied().unwrap_or(0),
            });
        }
        result.fit = Some(ImageFitInfo {
            fine_tune: s.settings.fine_tune.to_string(),
            iterations: fit.batches.iter().map(|b| b.iterations).sum(),
            reprojection_px: mean(fit.people.iter().map(|p| p.reprojection_px)),
            initial_reprojection_px: mean(fit.people.iter().map(|p| p.initial_reprojection_px)),
            batches: fit
                .batches
                .iter()
                .map(|b| FitBatchInfo {
                    people: b.people,
                    iterations: b.iterations,
                    initial_loss: b.initial_loss,
                    final_loss: b.final_loss,
                    capped: b.capped,
                })
                .collect(),
        });
        Ok(AnnotatedImage { frame, result, reconstruction, fit, targets })
    }

    /// The fitted people as `infer`'s people: meshes and joints of SMPL(pose, betas) on the
    /// plain body model, moved by the fitted translation, projected with the image camera.
    fn reconstruction(
        &self,
        samples: &[GroupSample],
        scores: &[f64],
        fit: &ImageFit,
        camera: ImageCamera,
        skipped: Vec<SkippedBox>,
    ) -> Result<Reconstruction, TrainError> {
        let n = fit.people.len();
        let mut rec = Reconstruction { people: Vec::new(), skipped, samples: samples.len() };
        if n == 0 {
            return Ok(rec);
        }
        let body = self.setup.body;
        let device = self.setup.plain.clone();
        let pose: Vec<f32> = fit.people.iter().flat_map(|p| p.pose.iter().copied()).collect();
        let betas: Vec<f32> = fit.people.iter().flat_map(|p| p.betas.iter().copied()).collect();
        let out = body.forward(SmplInput {
            betas: host_tensor(&betas, [n, 10], &device),
            pose: Pose::AxisAngle(host_tensor(&pose, [n, 72], &device)),
            translation: None,
        });
        let halpe =
            out.halpe.ok_or_else(|| fit_error("the body model has no Halpe-26 regressor"))?;
        let joints: Vec<f32> = halpe.into_data().iter::<f32>().collect();
        let verts: Vec<f32> = out.vertices.into_data().iter::<f32>().collect();
        let nv = body.num_vertices();
        for (i, f) in fit.people.iter().enumerate() {
            let (sample, slot) = place(samples, i);
            let p = &samples[sample].people[slot];
            let t = f.trans;
            let moved = |v: &[f32]| -> Vec<[f32; 3]> {
                v.chunks_exact(3).map(|q| [q[0] + t[0], q[1] + t[1], q[2] + t[2]]).collect()
            };
            let joints_3d = moved(&joints[i * 26 * 3..(i + 1) * 26 * 3]);
            let keypoints_2d = joints_3d.iter().map(|&j| camera.project(j)).collect();
            rec.people.push(Person {
                bbox: p.bbox.map(f64::from),
                score: scores.get(i).copied().unwrap_or(1.0),
                group: GroupSlot { sample, slot },
                pose: Some(f.pose.clone()),
                betas: Some(f.betas.clone()),
                translation: t,
                joints_3d,
                keypoints_2d,
                vertices: Some(moved(&verts[i * nv * 3..(i + 1) * nv * 3])),
                track_id: None,
            });
        }
        Ok(rec)
    }
}

/// Sample and slot of the image's `i`-th person (samples hold people in order).
fn place(samples: &[GroupSample], mut i: usize) -> (usize, usize) {
    for (s, sample) in samples.iter().enumerate() {
        if i < sample.people.len() {
            return (s, i);
        }
        i -= sample.people.len();
    }
    (samples.len(), 0)
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// `batch` (of `samples`, in order) with the crops of its people cut from `image`.
fn with_crops(
    mut batch: Batch,
    samples: &[GroupSample],
    image: &RgbImage,
    kind: CropKind,
) -> Result<Batch, TrainError> {
    let (rows, cols) = kind.size();
    let per = 3 * rows * cols;
    let mut data = vec![0.0f32; batch.batch * batch.slots * per];
    for (b, sample) in samples.iter().enumerate() {
        for (k, p) in sample.people.iter().enumerate() {
            let crop = kind.cut(image, p.bbox.map(f64::from)).map_err(DataError::Image)?;
            let o = (b * batch.slots + k) * per;
            data[o..o + per].copy_from_slice(&crop.data);
        }
    }
    batch.crops = Some(BatchCrops { height: rows, width: cols, data });
    Ok(batch)
}

/// People to leave out of the written annotation, by image: `{"img.jpg": [0, 3]}` (the
/// image's file name or its output stem; indices as the review sheet and the JSON number
/// them).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Rejections {
    /// The file they came from.
    pub file: Option<PathBuf>,
    /// Indices per image name.
    pub by_image: BTreeMap<String, BTreeSet<usize>>,
}

impl Rejections {
    /// Reads a rejection file.
    pub fn read(path: &Path) -> Result<Self, TrainError> {
        let bad = |message: String| TrainError::File { path: path.to_owned(), message };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let by_image: BTreeMap<String, BTreeSet<usize>> =
            serde_json::from_slice(&bytes).map_err(|e| {
                bad(format!("{e}: expected a dict of image name → list of person indices"))
            })?;
        Ok(Self { file: Some(path.to_owned()), by_image })
    }

    /// The rejected indices of the image `path` written as `stem`.
    fn of(&self, path: &Path, stem: &str) -> Option<&BTreeSet<usize>> {
        let name = path.file_name().and_then(|n| n.to_str());
        name.and_then(|n| self.by_image.get(n)).or_else(|| self.by_image.get(stem))
    }

    /// Errors on a name that is none of the images'.
    fn check_names(&self, images: &[PathBuf], stems: &[String]) -> Result<(), TrainError> {
        for name in self.by_image.keys() {
            let known = images.iter().zip(stems).any(|(p, s)| {
                p.file_name().and_then(|n| n.to_str()) == Some(name.as_str()) || s == name
            });
            if !known {
                return Err(TrainError::File {
                    path: self.file.clone().unwrap_or_default(),
                    message: format!("{name:?} is none of the images annotated"),
                });
            }
        }
        Ok(())
    }
}

/// How a run writes its files.
#[derive(Debug, Clone)]
pub struct AnnotateOptions {
    /// The output folder.
    pub output: PathBuf,
    /// The split `annot/<split>.pkl` is written as (train or test).
    pub split: Split,
    /// The camera of every image.
    pub camera: CameraChoice,
    /// How images are decoded.
    pub read: ReadOptions,
    /// Whether `review/<stem>.png` is drawn.
    pub review_sheets: bool,
    /// Longest side of a review sheet's panels (`None`: the photo's size).
    pub sheet_max_side: Option<u32>,
    /// People left out of `annot/<split>.pkl`.
    pub reject: Rejections,
    /// The weights file (the run record).
    pub weights: String,
}

/// What a run records in `annotate.json`; a rerun into the folder must match it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The model's result record (kind, weights, body model, relation mode).
    pub model: ModelInfo,
    /// The fit.
    pub settings: FitSettings,
    /// The camera choice.
    pub camera: String,
}

/// Where a run is ([`run`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunProgress<'p> {
    /// An image starts (`resumed`: it was done by an earlier run and is skipped).
    Image {
        /// 0-based.
        index: usize,
        /// Images of the run.
        total: usize,
        /// Its path.
        path: &'p Path,
        /// People to fit.
        people: usize,
        /// Done before.
        resumed: bool,
    },
    /// A forward pass of the current image's fit.
    Fit(FitProgress),
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    /// Images annotated by this run.
    pub annotated: usize,
    /// Images done by an earlier run, skipped.
    pub resumed: usize,
    /// Images without an entry in the keypoint file (annotated with no people).
    pub without_keypoints: Vec<PathBuf>,
    /// People in `annot/<split>.pkl`.
    pub people_written: usize,
    /// People left out by the rejections.
    pub people_rejected: usize,
    /// `annot/<split>.pkl`.
    pub annotation: PathBuf,
}

/// The stored `img_path` of `image`: relative to `root` when inside it, else absolute.
fn stored_path(image: &Path, root: &Path) -> PathBuf {
    let abs = std::fs::canonicalize(image).unwrap_or_else(|_| image.to_owned());
    let root = std::fs::canonicalize(root).unwrap_or_else(|_| root.to_owned());
    abs.strip_prefix(&root).map(Path::to_owned).unwrap_or(abs)
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|source| TrainError::Io { path: dir.to_owned(), source })?;
    }
    grouprec_io::write_atomic(path, bytes)
        .map_err(|e| TrainError::Io { path: e.path, source: e.source })
}

/// Annotates `images` with the people of `keypoints`: each image not done yet is fitted and
/// its files written (the JSON last), then `annot/<split>.pkl` is written from every image's
/// labels with the rejections applied. An image the keypoint file has no entry for is
/// annotated with no people; a keypoint file that names none of the images is an error.
pub fn run(
    annotator: &ImageAnnotator<'_>,
    images: &[PathBuf],
    keypoints: &KeypointFile,
    options: &AnnotateOptions,
    progress: &mut dyn FnMut(RunProgress<'_>),
) -> Result<RunSummary, TrainError> {
    let out = &options.output;
    let stems = check_inputs(images, keypoints, &options.reject)?;
    check_record(annotator, options)?;
    let mut summary = RunSummary::default();
    for (index, (path, stem)) in images.iter().zip(&stems).enumerate() {
        let people = keypoints.people_of(path);
        if people.is_none() {
            summary.without_keypoints.push(path.clone());
        }
        let people = people.unwrap_or(&[]);
        let json = out.join(format!("{stem}.json"));
        let resumed = is_done(&json);
        progress(RunProgress::Image {
            index,
            total: images.len(),
            path,
            people: people.len(),
            resumed,
        });
        if resumed {
            summary.resumed += 1;
            continue;
        }
        let image = read_rgb_with(path, &options.read).map_err(DataError::Image)?;
        let in_image = |e: grouprec_infer::InferError| TrainError::File {
            path: path.clone(),
            message: e.to_string(),
        };
        let camera = options.camera.resolve(image.width(), image.height()).map_err(in_image)?;
        let job = AnnotateJob {
            path,
            image: &image,
            people,
            camera,
            camera_source: options.camera.name(),
            keypoints: &keypoints.path,
        };
        let done = annotator.annotate(&job, &mut |p| progress(RunProgress::Fit(p)))?;
        let mut frame = done.frame.clone();
        frame.image = Some(stored_path(path, out));
        grouprec_data::official::write::write_official_pkl(
            &out.join("labels").join(format!("{stem}.pkl")),
            out,
            &[vec![frame]],
        )?;
        if options.review_sheets {
            let file = out.join("review").join(format!("{stem}.png"));
            let faces = annotator.setup.body.faces();
            let sheet = crate::review::sheet(&image, &done, faces, options.sheet_max_side)
                .map_err(|message| TrainError::File { path: file.clone(), message })?;
            write_bytes(&file, &sheet)?;
        }
        let bytes = serde_json::to_vec_pretty(&done.result)
            .map_err(|e| TrainError::File { path: json.clone(), message: e.to_string() })?;
        write_bytes(&json, &bytes)?;
        summary.annotated += 1;
    }
    write_annotation(images, &stems, options, &mut summary)?;
    Ok(summary)
}

/// The checks of [`run`] that need no model: the keypoint file names at least one of the
/// images, and every image a rejection names is one of them. Returns the images' output stems.
pub fn check_inputs(
    images: &[PathBuf],
    keypoints: &KeypointFile,
    reject: &Rejections,
) -> Result<Vec<String>, TrainError> {
    let stems = grouprec_infer::pipeline::unique_stems(images);
    reject.check_names(images, &stems)?;
    if !images.is_empty() && images.iter().all(|p| keypoints.people_of(p).is_none()) {
        return Err(TrainError::File {
            path: keypoints.path.clone(),
            message: format!(
                "no entry for any of the {} images (entries are matched by file name, e.g. {:?})",
                images.len(),
                images[0].file_name().unwrap_or_default()
            ),
        });
    }
    Ok(stems)
}

/// An image's JSON exists and is a finished annotation result.
fn is_done(json: &Path) -> bool {
    std::fs::read(json)
        .ok()
        .and_then(|b| serde_json::from_slice::<ImageResult>(&b).ok())
        .is_some_and(|r| r.fit.is_some())
}

/// Writes `annotate.json`, or checks that the folder's matches this run.
fn check_record(
    annotator: &ImageAnnotator<'_>,
    options: &AnnotateOptions,
) -> Result<(), TrainError> {
    let record = RunRecord {
        model: annotator.setup.model_info.clone(),
        settings: annotator.setup.settings,
        camera: format!("{:?}", options.camera),
    };
    let path = options.output.join("annotate.json");
    match std::fs::read(&path) {
        Ok(bytes) => {
            let old: RunRecord = serde_json::from_slice(&bytes).map_err(|e| TrainError::File {
                path: path.clone(),
                message: format!("not a run record ({e})"),
            })?;
            if old != record {
                let what = if old.model != record.model {
                    "another model or weights"
                } else if old.settings != record.settings {
                    "other fit settings"
                } else {
                    "another camera"
                };
                return Err(TrainError::File {
                    path,
                    message: format!(
                        "this folder was annotated with {what}; resume with the same options, \
                         or write to another --output"
                    ),
                });
            }
            Ok(())
        }
        Err(_) => {
            let bytes = serde_json::to_vec_pretty(&record)
                .map_err(|e| TrainError::File { path: path.clone(), message: e.to_string() })?;
            write_bytes(&path, &bytes)
        }
    }
}

/// `annot/<split>.pkl` from every image's labels, read back through the official reader,
/// with the rejections applied.
fn write_annotation(
    images: &[PathBuf],
    stems: &[String],
    options: &AnnotateOptions,
    summary: &mut RunSummary,
) -> Result<(), TrainError> {
    let out = &options.output;
    let mut frames = Vec::with_capacity(images.len());
    for (path, stem) in images.iter().zip(stems) {
        let file = out.join("labels").join(format!("{stem}.pkl"));
        let labels = OfficialPkl::open(&OfficialOptions {
            name: DATASET.into(),
            split: options.split,
            file: file.clone(),
            image_root: out.clone(),
            joints: OfficialJoints::Smpl,
        })?;
        if labels.len() != 1 {
            return Err(TrainError::File {
                path: file,
                message: format!("{} frames, expected 1", labels.len()),
            });
        }
        let mut frame = labels.frame(0)?;
        if let Some(reject) = options.reject.of(path, stem) {
            if let Some(&i) = reject.iter().find(|&&i| i >= frame.people.len()) {
                return Err(TrainError::File {
                    path: options.reject.file.clone().unwrap_or_default(),
                    message: format!(
                        "{}: person {i} rejected, the image has {} people",
                        path.display(),
                        frame.people.len()
                    ),
                });
            }
            summary.people_rejected += reject.len();
            frame.people = std::mem::take(&mut frame.people)
                .into_iter()
                .enumerate()
                .filter(|(i, _)| !reject.contains(i))
                .map(|(_, p)| p)
                .collect();
        }
        // Back to the stored path (the reader joined it with the root).
        frame.image = Some(stored_path(path, out));
        summary.people_written += frame.people.len();
        frames.push(frame);
    }
    let path = grouprec_data::official::annotation_path(out, options.split)?;
    grouprec_data::official::write::write_official_pkl(&path, out, &[frames])?;
    summary.annotation = path;
    Ok(())
}

#[cfg(test)]
#[path = "annotate_images_tests.rs"]
mod tests;
