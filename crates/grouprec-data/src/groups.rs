//! Frames → group samples, exactly as `Relation_Feature_Data.create_data`.
//!
//! A frame's people are taken in order and cut into chunks of at most `slots` people (frames
//! with no people give no sample; its [`FrameAnnotation::ground_truth_only`] people never get
//! one); with [`SampleOptions::whole_frames`] (the whole-crowd
//! relation mode, `[model] relation = "neighbourhoods"`) a frame with people is one sample
//! holding all of them. Per person:
//!
//! - **SMPL branch** (every dataset except Panoptic and JTA): pose (72) and betas (10) as
//!   stored (no augmentation: rot 0, no flip); GT joints = the 26 Halpe joints of
//!   SMPL(pose, betas) with zero translation, conf 1 ([`SmplJoints`]); `gt_cam_t` = the
//!   official weighted least squares `estimate_translation_np` of those joints against the 2D
//!   keypoints in **pixels**, weights √conf, focal `f`, principal point `(W/2, H/2)`, zeros
//!   when the fit fails; `has_smpl = 1`.
//! - **Joint branch** (Panoptic `h36m_joints_3d`, JTA `halpe_joints_3d`, native joint
//!   readers): GT joints as read (the reader already added conf `[|x+y+z| > 0]` to 3-column
//!   arrays); pose, betas and `gt_cam_t` zero; `has_smpl = 0`.
//! - All valid people of both branches get `has_3d = 1`. People of native 2D-only datasets
//!   ([`GtBranch::Auto`] with neither SMPL nor 3D joints) get zero joints and `has_3d = 0`.
//! - 2D keypoints: Halpe-26 `((x, y) − centre) / 256`, conf kept.
//! - centre / scale: the file's crop window (`gt_center`, `gt_patch_scale`), else the CLIFF
//!   (or SPIN) window of the box; focal: the person's (`intri[0][0]`), else the frame's
//!   intrinsics, else the demo's `√(W² + H²)`.

use burn::prelude::*;
use grouprec_geometry::{TranslationFit, estimate_translation};
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};

use crate::DataError;
use crate::annotation::{FrameAnnotation, JointLayout, PersonAnnotation, SmplParams};
use crate::joints::to_halpe26;
use crate::sample::{
    GroupSample, KEYPOINT_NORM, NUM_BETAS, NUM_KEYPOINTS, POSE_DIM, PersonSample, SampleSource,
};
use grouprec_image::crops::{CliffCrop, SpinCrop};
use grouprec_image::decode::ReadOptions;

/// Where the ground truth of a dataset's people comes from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum GtBranch {
    /// SMPL datasets: every person needs SMPL parameters.
    Smpl,
    /// Joint datasets: every person needs 3D joints (all of one layout).
    Joints,
    /// Per frame: 3D joints when the frame has them and no SMPL, else SMPL per person where
    /// present, 2D only (`has_3d = 0`) elsewhere. For native readers.
    #[default]
    Auto,
}

/// Which crop window a box implies when the file stores none.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum CropStyle {
    /// CLIFF (`relation`, `relation_head`): 1.1 × aspect-adjusted box.
    #[default]
    Cliff,
    /// SPIN (`relation_joint`): square box, no rescale.
    Spin,
}

/// Options of [`build_samples`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleOptions {
    /// People per sample `N` (official 8); unused with `whole_frames`.
    pub slots: usize,
    /// One sample per frame with all its people (the whole-crowd relation mode) instead of
    /// chunks of `slots` (official, default `false`).
    pub whole_frames: bool,
    /// Ground-truth branch.
    pub branch: GtBranch,
    /// Crop window of people without a stored one.
    pub crop: CropStyle,
    /// Take each person's backbone feature (`gt_box_cliff_features_hr48` or the cache); an
    /// error names a person without one. `false`: empty features (crop batches).
    pub features: bool,
    /// How the loader decodes the images it crops (default: as `cv2.imread`).
    pub image: ReadOptions,
}

impl Default for SampleOptions {
    fn default() -> Self {
        Self {
            slots: 8,
            whole_frames: false,
            branch: GtBranch::Smpl,
            crop: CropStyle::Cliff,
            features: true,
            image: ReadOptions::default(),
        }
    }
}

/// Halpe-26 joints of SMPL bodies, for the SMPL branch.
pub trait SmplJoints: Send + Sync + std::fmt::Debug {
    /// The 26 Halpe joints (metres, zero translation) of SMPL(pose, betas) for each person.
    fn halpe_joints(
        &self,
        people: &[&SmplParams],
    ) -> Result<Vec<[[f64; 3]; NUM_KEYPOINTS]>, DataError>;
}

/// [`SmplJoints`] through the SMPL layer on a device (`halpe=True` of the official layer).
#[derive(Debug)]
pub struct SmplHalpe {
    smpl: std::sync::Mutex<Smpl>,
    device: Device,
}

impl SmplHalpe {
    /// Uploads `model` to `device`; the model must have its Halpe regressor.
    pub fn new(model: &BodyModel, device: &Device) -> Result<Self, DataError> {
        if model.halpe.is_none() {
            return Err(DataError::Config(
                "the body model has no Halpe-26 regressor (J_regressor_halpe.npy), which the \
                 SMPL-branch ground truth needs"
                    .to_owned(),
            ));
        }
        Ok(Self { smpl: std::sync::Mutex::new(Smpl::new(model, device)), device: device.clone() })
    }
}

impl SmplJoints for SmplHalpe {
    fn halpe_joints(
        &self,
        people: &[&SmplParams],
    ) -> Result<Vec<[[f64; 3]; NUM_KEYPOINTS]>, DataError> {
        let n = people.len();
        if n == 0 {
            return Ok(Vec::new());
        }
        let smpl = self.smpl.lock().map_err(|_| DataError::Batch("SMPL layer poisoned".into()))?;
        let nb = smpl.num_betas();
        let mut pose = Vec::with_capacity(n * POSE_DIM);
        let mut betas = vec![0.0f32; n * nb];
        for (i, p) in people.iter().enumerate() {
            pose.extend(p.pose.iter().map(|&x| x as f32));
            for (k, &b) in p.betas.iter().take(nb).enumerate() {
                betas[i * nb + k] = b as f32;
            }
        }
        let pose = Tensor::<1>::from_floats(pose.as_slice(), &self.device).reshape([n, POSE_DIM]);
        let betas = Tensor::<1>::from_floats(betas.as_slice(), &self.device).reshape([n, nb]);
        let out = smpl.forward(SmplInput { betas, pose: Pose::AxisAngle(pose), translation: None });
        let halpe = out
            .halpe
            .ok_or_else(|| DataError::Batch("SMPL layer has no Halpe regressor".into()))?;
        let values: Vec<f32> = halpe.into_data().iter::<f32>().collect();
        if values.len() != n * NUM_KEYPOINTS * 3 {
            return Err(DataError::Batch(format!(
                "SMPL gave {} Halpe values for {n} people",
                values.len()
            )));
        }
        Ok(values
            .chunks_exact(NUM_KEYPOINTS * 3)
            .map(|c| {
                std::array::from_fn(|j| {
                    [f64::from(c[j * 3]), f64::from(c[j * 3 + 1]), f64::from(c[j * 3 + 2])]
                })
            })
            .collect())
    }
}

/// Number of samples (chunks) a frame of `people` people gives with `slots` per sample.
pub fn num_chunks(people: usize, slots: usize) -> usize {
    people.div_ceil(slots.max(1))
}

impl SampleOptions {
    /// People in one sample of a frame of `people` people: `slots`, or all of them for
    /// whole frames.
    pub fn chunk_size(&self, people: usize) -> usize {
        if self.whole_frames { people.max(1) } else { self.slots.max(1) }
    }

    /// Samples a frame of `people` people gives (0 without people; 1 for whole frames).
    pub fn num_samples(&self, people: usize) -> usize {
        num_chunks(people, self.chunk_size(people))
    }
}

/// All group samples of a frame, chunked in order, or the whole frame as one sample
/// ([`SampleOptions::whole_frames`]); empty for a frame with no people.
pub fn build_samples(
    frame: &FrameAnnotation,
    options: &SampleOptions,
    body: Option<&dyn SmplJoints>,
) -> Result<Vec<GroupSample>, DataError> {
    (0..options.num_samples(frame.people.len()))
        .map(|c| build_chunk(frame, options, body, c))
        .collect()
}

/// The per-frame branch decision.
enum FrameBranch {
    Smpl,
    Joints(JointLayout),
    /// Per person: SMPL where present, 2D only elsewhere.
    Mixed,
}

fn sample_error(frame: &FrameAnnotation, person: &str, reason: impl Into<String>) -> DataError {
    DataError::Sample {
        dataset: frame.dataset.clone(),
        sequence: frame.sequence.clone(),
        frame: frame.frame.clone(),
        person: person.to_owned(),
        reason: reason.into(),
    }
}

fn frame_branch(frame: &FrameAnnotation, branch: GtBranch) -> Result<FrameBranch, DataError> {
    let first_joints = frame.people.iter().find_map(|p| p.joints_3d.as_ref()).map(|j| j.layout);
    match branch {
        GtBranch::Smpl => Ok(FrameBranch::Smpl),
        GtBranch::Joints => match first_joints {
            Some(layout) => Ok(FrameBranch::Joints(layout)),
            None => Err(sample_error(
                frame,
                frame.people.first().map_or("-", |p| p.id.as_str()),
                "joint-dataset branch, but no person has 3D joints",
            )),
        },
        GtBranch::Auto => {
            let any_smpl = frame.people.iter().any(|p| p.smpl.is_some());
            match first_joints {
                Some(layout) if !any_smpl => Ok(FrameBranch::Joints(layout)),
                _ => Ok(FrameBranch::Mixed),
            }
        }
    }
}

/// Sample `chunk` of a frame (people `chunk·N .. (chunk+1)·N`; with whole frames chunk 0 is
/// every person). Only that chunk's people go through SMPL.
pub fn build_chunk(
    frame: &FrameAnnotation,
    options: &SampleOptions,
    body: Option<&dyn SmplJoints>,
    chunk: usize,
) -> Result<GroupSample, DataError> {
    let slots = options.chunk_size(frame.people.len());
    let start = chunk * slots;
    let people = frame.people.get(start..(start + slots).min(frame.people.len())).unwrap_or(&[]);
    if people.is_empty() {
        return Err(DataError::Batch(format!(
            "{} {} frame {}: no chunk {chunk} ({} people, {slots} per sample)",
            frame.dataset,
            frame.sequence,
            frame.frame,
            frame.people.len()
        )));
    }
    let branch = frame_branch(frame, options.branch)?;
    let (w, h) = (f64::from(frame.width), f64::from(frame.height));
    let layout = match branch {
        FrameBranch::Joints(layout) => layout,
        FrameBranch::Smpl | FrameBranch::Mixed => JointLayout::Halpe26,
    };
    // SMPL forward for the people of this chunk that take the SMPL branch, in one batch.
    let smpl_people: Vec<(usize, &SmplParams)> = match branch {
        FrameBranch::Joints(_) => Vec::new(),
        FrameBranch::Smpl => people
            .iter()
            .enumerate()
            .map(|(k, p)| {
                p.smpl.as_ref().map(|s| (k, s)).ok_or_else(|| {
                    sample_error(
                        frame,
                        &p.id,
                        "SMPL-dataset branch, but the person has no pose/betas",
                    )
                })
            })
            .collect::<Result<_, _>>()?,
        FrameBranch::Mixed => {
            people.iter().enumerate().filter_map(|(k, p)| p.smpl.as_ref().map(|s| (k, s))).collect()
        }
    };
    for (k, s) in &smpl_people {
        let id = &people[*k].id;
        if s.pose.len() != POSE_DIM {
            return Err(sample_error(
                frame,
                id,
                format!("pose has {} values, expected {POSE_DIM}", s.pose.len()),
            ));
        }
        if s.betas.len() != NUM_BETAS {
            return Err(sample_error(
                frame,
                id,
                format!("betas has {} values, expected {NUM_BETAS}", s.betas.len()),
            ));
        }
    }
    let smpl_joints = if smpl_people.is_empty() {
        Vec::new()
    } else {
        let body = body.ok_or_else(|| {
            sample_error(
                frame,
                &people[smpl_people[0].0].id,
                "SMPL ground truth needs a body model (SmplJoints)",
            )
        })?;
        let params: Vec<&SmplParams> = smpl_people.iter().map(|(_, s)| *s).collect();
        body.halpe_joints(&params)?
    };
    let mut out = Vec::with_capacity(people.len());
    for (k, p) in people.iter().enumerate() {
        let smpl = smpl_people
            .iter()
            .position(|(i, _)| *i == k)
            .map(|i| (smpl_people[i].1, &smpl_joints[i]));
        let joint_frame = matches!(branch, FrameBranch::Joints(_));
        out.push(person_sample(frame, p, options, (layout, joint_frame), smpl, [w, h])?);
    }
    Ok(GroupSample {
        source: SampleSource {
            dataset: frame.dataset.clone(),
            sequence: frame.sequence.clone(),
            frame: frame.frame.clone(),
            chunk,
            first: start,
        },
        image: frame.image.clone(),
        img_w: w as f32,
        img_h: h as f32,
        joints_layout: layout,
        people: out,
    })
}

fn f32s<const N: usize>(x: [f64; N]) -> [f32; N] {
    x.map(|v| v as f32)
}

fn person_sample(
    frame: &FrameAnnotation,
    p: &PersonAnnotation,
    options: &SampleOptions,
    (layout, joint_frame): (JointLayout, bool),
    smpl: Option<(&SmplParams, &[[f64; 3]; NUM_KEYPOINTS])>,
    [w, h]: [f64; 2],
) -> Result<PersonSample, DataError> {
    let (center, scale) = match (&p.crop, p.bbox) {
        (Some(c), _) => (c.center, c.scale),
        (None, Some(b)) => match options.crop {
            CropStyle::Cliff => CliffCrop::from_box(b).map(|c| (c.center, c.scale)),
            CropStyle::Spin => SpinCrop::from_box(b).map(|c| (c.center, c.scale)),
        }
        .map_err(|e| sample_error(frame, &p.id, format!("bbox: {e}")))?,
        (None, None) => return Err(sample_error(frame, &p.id, "neither a crop window nor a bbox")),
    };
    let bbox = p.bbox.unwrap_or_else(|| {
        let r = 100.0 * scale;
        [center[0] - r, center[1] - r, center[0] + r, center[1] + r]
    });
    let focal =
        p.focal.or(frame.intrinsics.map(|i| i.fx)).unwrap_or_else(|| (w * w + h * h).sqrt());
    let keypoints_px =
        p.keypoints_2d.as_ref().map_or_else(|| vec![[0.0; 3]; NUM_KEYPOINTS], to_halpe26);
    let feature = if options.features {
        p.feature.clone().ok_or_else(|| {
            sample_error(
                frame,
                &p.id,
                "no backbone feature (gt_box_cliff_features_hr48 / feature cache)",
            )
        })?
    } else {
        Vec::new()
    };
    let zeros_joints = || vec![[0.0f32; 4]; layout.len()];
    let (pose, betas, joints_3d, cam_t, has_smpl, has_3d) = if let Some((s, halpe)) = smpl {
        let joints_2d: Vec<[f64; 2]> = keypoints_px.iter().map(|k| [k[0], k[1]]).collect();
        let confidence: Vec<f64> = keypoints_px.iter().map(|k| k[2]).collect();
        let cam_t = estimate_translation(&TranslationFit {
            joints_3d: halpe,
            joints_2d: &joints_2d,
            confidence: &confidence,
            focal,
            principal: [w / 2.0, h / 2.0],
        });
        (
            s.pose.iter().map(|&x| x as f32).collect(),
            s.betas.iter().map(|&x| x as f32).collect(),
            halpe.iter().map(|j| [j[0] as f32, j[1] as f32, j[2] as f32, 1.0]).collect(),
            f32s(cam_t),
            true,
            true,
        )
    } else if joint_frame {
        let joints = match &p.joints_3d {
            Some(j) if j.layout == layout && j.points.len() == layout.len() => {
                j.points.iter().map(|&q| f32s(q)).collect()
            }
            Some(j) => {
                return Err(sample_error(
                    frame,
                    &p.id,
                    format!(
                        "3D joints are {} ({} rows), the frame's are {layout}",
                        j.layout,
                        j.points.len()
                    ),
                ));
            }
            None if matches!(options.branch, GtBranch::Joints) => {
                return Err(sample_error(
                    frame,
                    &p.id,
                    "joint-dataset branch, but the person has no 3D joints",
                ));
            }
            None => zeros_joints(),
        };
        let has_3d = p.joints_3d.is_some();
        (vec![0.0; POSE_DIM], vec![0.0; NUM_BETAS], joints, [0.0; 3], false, has_3d)
    } else {
        // A native 2D-only person (Auto branch, no SMPL and no 3D joints in the frame).
        (vec![0.0; POSE_DIM], vec![0.0; NUM_BETAS], zeros_joints(), [0.0; 3], false, false)
    };
    let keypoints_2d = keypoints_px
        .iter()
        .map(|k| {
            [
                ((k[0] - center[0]) / f64::from(KEYPOINT_NORM)) as f32,
                ((k[1] - center[1]) / f64::from(KEYPOINT_NORM)) as f32,
                k[2] as f32,
            ]
        })
        .collect();
    Ok(PersonSample {
        feature,
        bbox: f32s(bbox),
        center: f32s(center),
        scale: scale as f32,
        focal: focal as f32,
        keypoints_2d,
        pose,
        betas,
        joints_3d,
        cam_t,
        has_smpl,
        has_3d,
        torso: p.torso_center.map(|t| t.map(|v| v as f32)),
    })
}

#[cfg(test)]
mod tests;
