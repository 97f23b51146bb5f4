//! Group samples (one image chunk of ≤ N people with the official per-person ground truth)
//! and their padded `(B, N)` batches — the one input format of the trainer and of `eval`,
//! whatever the source (official annotation pkl, native readers, synthetic crowds).
//!
//! Conventions are those of `Relation_Feature_Data.create_data`:
//! 2D keypoints are Halpe-26 in normalised crop units `((px − centre) / 256, conf)`, 3D joints
//! carry a confidence column, people without SMPL ground truth have zeros and `has_smpl = 0`,
//! and padding slots are valid 0, features 0, focal 1, everything else 0.

use burn::prelude::*;
use grouprec_smpl::{Pose, Smpl, SmplInput};
use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::annotation::JointLayout;

/// SMPL axis-angle pose length.
pub const POSE_DIM: usize = 72;
/// Shape coefficients.
pub const NUM_BETAS: usize = 10;
/// Halpe-26 keypoints per person.
pub const NUM_KEYPOINTS: usize = 26;
/// The official normalisation of 2D keypoints: `(px − centre) / 256`.
pub const KEYPOINT_NORM: f32 = 256.0;

/// Where a sample came from (for reports, per-sequence tables and error messages).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleSource {
    /// Dataset name.
    pub dataset: String,
    /// Sequence name.
    pub sequence: String,
    /// Frame id.
    pub frame: String,
    /// Chunk index within the frame (frames with more than N people are split; always 0 for
    /// a whole-frame sample).
    pub chunk: usize,
    /// Index in the frame (its annotation's person order) of the sample's first person: a
    /// chunk of `N` people starts at `chunk · N`, a whole-frame sample at 0. Person `k` of the
    /// sample is person `first + k` of the frame.
    #[serde(default)]
    pub first: usize,
}

/// One person's model input and ground truth, as the official loader builds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonSample {
    /// Backbone feature (empty when the batch is built from crops, end to end).
    pub feature: Vec<f32>,
    /// Box `[x1, y1, x2, y2]` in pixels (for crops and detection matching).
    pub bbox: [f32; 4],
    /// Crop centre in full-image pixels.
    pub center: [f32; 2],
    /// Crop scale (box side / 200).
    pub scale: f32,
    /// Focal length in pixels.
    pub focal: f32,
    /// Halpe-26 keypoints `((px − centre)/256, (py − centre)/256, conf)`.
    pub keypoints_2d: Vec<[f32; 3]>,
    /// Axis-angle pose (72); zeros without SMPL ground truth.
    pub pose: Vec<f32>,
    /// Shape (10); zeros without SMPL ground truth.
    pub betas: Vec<f32>,
    /// 3D joints `(x, y, z, conf)`: Halpe-26 without translation for SMPL datasets, the
    /// dataset's own joints (camera frame) for joint datasets.
    pub joints_3d: Vec<[f32; 4]>,
    /// Camera-frame translation (the official weighted least-squares fit, or exact).
    pub cam_t: [f32; 3],
    /// SMPL ground truth present.
    pub has_smpl: bool,
    /// 3D-joint ground truth present.
    pub has_3d: bool,
    /// Camera-frame torso centre in metres, when annotated (GigaCrowd `torso_center`): the
    /// position PA-PPDS and the GigaCrowd PCOD compare.
    #[serde(default)]
    pub torso: Option<[f32; 3]>,
}

/// One chunk of ≤ N people of one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupSample {
    /// Provenance.
    pub source: SampleSource,
    /// Image file (end-to-end training and crops); `None` for feature-only sources.
    pub image: Option<std::path::PathBuf>,
    /// Image width in pixels.
    pub img_w: f32,
    /// Image height in pixels.
    pub img_h: f32,
    /// Layout of every person's `joints_3d`.
    pub joints_layout: JointLayout,
    /// The people (1 ≤ len ≤ N).
    pub people: Vec<PersonSample>,
}

/// Normalised crops of a batch: `(B, N, 3, H, W)` row-major; padding slots are zero.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchCrops {
    /// Crop height.
    pub height: usize,
    /// Crop width.
    pub width: usize,
    /// The pixels.
    pub data: Vec<f32>,
}

/// A padded batch on the host: `B` samples × `N` slots, valid people first in each sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Samples `B`.
    pub batch: usize,
    /// Slots per sample `N`.
    pub slots: usize,
    /// Feature length `F` (0 for crop batches).
    pub feature_dim: usize,
    /// 3D joints per person `J` (26 Halpe, 17 for Panoptic, …).
    pub num_joints: usize,
    /// Provenance of each sample.
    pub sources: Vec<SampleSource>,
    /// `(B, N, F)`.
    pub features: Vec<f32>,
    /// Crops, when the loader cut them (end-to-end mode).
    pub crops: Option<BatchCrops>,
    /// `(B, N)`.
    pub valid: Vec<f32>,
    /// `(B, N, 4)` boxes.
    pub bbox: Vec<f32>,
    /// `(B, N, 2)`.
    pub center: Vec<f32>,
    /// `(B, N)`.
    pub scale: Vec<f32>,
    /// `(B, N)`.
    pub img_h: Vec<f32>,
    /// `(B, N)`.
    pub img_w: Vec<f32>,
    /// `(B, N)`.
    pub focal: Vec<f32>,
    /// `(B, N, 72)`.
    pub gt_pose: Vec<f32>,
    /// `(B, N, 10)`.
    pub gt_betas: Vec<f32>,
    /// `(B, N, J, 4)`.
    pub gt_joints: Vec<f32>,
    /// `(B, N, 26, 3)`.
    pub gt_keypoints_2d: Vec<f32>,
    /// `(B, N, 3)`.
    pub gt_cam_t: Vec<f32>,
    /// `(B, N)`.
    pub has_smpl: Vec<f32>,
    /// `(B, N)`.
    pub has_3d: Vec<f32>,
    /// `(B, N, 4)`: annotated torso centre `(x, y, z, 1)`, or zeros without one.
    pub gt_torso: Vec<f32>,
}

/// The ground truth of the valid people (row-major over `(B, N)`), on a device.
#[derive(Debug, Clone)]
pub struct GtTargets {
    /// `[n, 72]`.
    pub gt_pose: Tensor<2>,
    /// `[n, 10]`.
    pub gt_betas: Tensor<2>,
    /// `[n, 26, 3]`.
    pub gt_keypoints_2d: Tensor<3>,
    /// `[n, V, 3]`: SMPL(pose, betas) without translation; zeros where `has_smpl = 0`.
    pub gt_vertices: Tensor<3>,
    /// `[n, J, 4]`.
    pub gt_joints: Tensor<3>,
    /// `[n, 3]`.
    pub gt_cam_t: Tensor<2>,
    /// `[n]`.
    pub has_smpl: Tensor<1>,
    /// `[n]`.
    pub has_3d: Tensor<1>,
    /// `[B, N]`.
    pub valid: Tensor<2>,
}

fn check_len(
    what: &str,
    source: &SampleSource,
    person: usize,
    got: usize,
    want: usize,
) -> Result<(), DataError> {
    if got == want {
        Ok(())
    } else {
        Err(DataError::Batch(format!(
            "{} {} frame {} chunk {} person {person}: {what} has {got} values, expected {want}",
            source.dataset, source.sequence, source.frame, source.chunk
        )))
    }
}

/// How wide [`collate_padded`] makes a batch's people axis `N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Padding {
    /// A fixed `N` (the official chunks: 8); a sample with more people is an error.
    Slots(usize),
    /// The largest sample of the batch (whole frames of any size; at least 1).
    Largest,
}

impl Padding {
    /// Whole frames (`true`: [`Padding::Largest`]) or chunks of `slots` people.
    pub fn for_samples(whole_frames: bool, slots: usize) -> Self {
        if whole_frames { Self::Largest } else { Self::Slots(slots) }
    }

    /// The `N` of a batch of `samples`.
    pub fn slots(self, samples: &[GroupSample]) -> usize {
        match self {
            Self::Slots(n) => n,
            Self::Largest => samples.iter().map(|s| s.people.len()).max().unwrap_or(0).max(1),
        }
    }
}

/// [`collate`] with `N` from `padding`: [`Padding::Largest`] pads every sample to the batch's
/// largest (whole frames: `Batch::slots` is then that sample's number of people).
pub fn collate_padded(samples: &[GroupSample], padding: Padding) -> Result<Batch, DataError> {
    collate(samples, padding.slots(samples))
}

/// Whole-frame samples padded to the largest of the batch ([`Padding::Largest`]).
pub fn collate_to_largest(samples: &[GroupSample]) -> Result<Batch, DataError> {
    collate_padded(samples, Padding::Largest)
}

/// Pads samples (each with 1..=`slots` people) into one batch.
///
/// All samples must agree on the feature length and on the 3D joint layout; every value must
/// be finite (a NaN in the ground truth would silently poison a loss).
pub fn collate(samples: &[GroupSample], slots: usize) -> Result<Batch, DataError> {
    let b = samples.len();
    let first = samples.iter().flat_map(|s| s.people.first()).next();
    let feature_dim = first.map_or(0, |p| p.feature.len());
    let num_joints = samples.first().map_or(NUM_KEYPOINTS, |s| s.joints_layout.len());
    let bn = b * slots;
    let mut out = Batch {
        batch: b,
        slots,
        feature_dim,
        num_joints,
        sources: samples.iter().map(|s| s.source.clone()).collect(),
        features: vec![0.0; bn * feature_dim],
        crops: None,
        valid: vec![0.0; bn],
        bbox: vec![0.0; bn * 4],
        center: vec![0.0; bn * 2],
        scale: vec![0.0; bn],
        img_h: vec![0.0; bn],
        img_w: vec![0.0; bn],
        focal: vec![1.0; bn],
        gt_pose: vec![0.0; bn * POSE_DIM],
        gt_betas: vec![0.0; bn * NUM_BETAS],
        gt_joints: vec![0.0; bn * num_joints * 4],
        gt_keypoints_2d: vec![0.0; bn * NUM_KEYPOINTS * 3],
        gt_cam_t: vec![0.0; bn * 3],
        has_smpl: vec![0.0; bn],
        has_3d: vec![0.0; bn],
        gt_torso: vec![0.0; bn * 4],
    };
    for (si, s) in samples.iter().enumerate() {
        let src = &s.source;
        if s.people.is_empty() || s.people.len() > slots {
            return Err(DataError::Batch(format!(
                "{} {} frame {} chunk {}: {} people, a sample needs 1 to {slots}",
                src.dataset,
                src.sequence,
                src.frame,
                src.chunk,
                s.people.len()
            )));
        }
        if s.joints_layout.len() != num_joints {
            return Err(DataError::Batch(format!(
                "{} {} frame {}: joints layout {} differs from the batch's ({num_joints} joints)",
                src.dataset, src.sequence, src.frame, s.joints_layout
            )));
        }
        for (k, p) in s.people.iter().enumerate() {
            check_len("feature", src, k, p.feature.len(), feature_dim)?;
            check_len("pose", src, k, p.pose.len(), POSE_DIM)?;
            check_len("betas", src, k, p.betas.len(), NUM_BETAS)?;
            check_len("keypoints_2d", src, k, p.keypoints_2d.len(), NUM_KEYPOINTS)?;
            check_len("joints_3d", src, k, p.joints_3d.len(), num_joints)?;
            let finite = p.feature.iter().chain(&p.pose).chain(&p.betas).all(|v| v.is_finite())
                && p.keypoints_2d.iter().flatten().all(|v| v.is_finite())
                && p.joints_3d.iter().flatten().all(|v| v.is_finite())
                && p.bbox.iter().chain(&p.center).chain(&p.cam_t).all(|v| v.is_finite())
                && p.scale.is_finite()
                && p.focal.is_finite();
            if !finite {
                return Err(DataError::Batch(format!(
                    "{} {} frame {} chunk {} person {k}: non-finite value in the sample",
                    src.dataset, src.sequence, src.frame, src.chunk
                )));
            }
            let r = si * slots + k;
            out.features[r * feature_dim..(r + 1) * feature_dim].copy_from_slice(&p.feature);
            out.valid[r] = 1.0;
            out.bbox[r * 4..r * 4 + 4].copy_from_slice(&p.bbox);
            out.center[r * 2..r * 2 + 2].copy_from_slice(&p.center);
            out.scale[r] = p.scale;
            out.img_h[r] = s.img_h;
            out.img_w[r] = s.img_w;
            out.focal[r] = p.focal;
            out.gt_pose[r * POSE_DIM..(r + 1) * POSE_DIM].copy_from_slice(&p.pose);
            out.gt_betas[r * NUM_BETAS..(r + 1) * NUM_BETAS].copy_from_slice(&p.betas);
            for (j, q) in p.joints_3d.iter().enumerate() {
                let o = (r * num_joints + j) * 4;
                out.gt_joints[o..o + 4].copy_from_slice(q);
            }
            for (j, q) in p.keypoints_2d.iter().enumerate() {
                let o = (r * NUM_KEYPOINTS + j) * 3;
                out.gt_keypoints_2d[o..o + 3].copy_from_slice(q);
            }
            out.gt_cam_t[r * 3..r * 3 + 3].copy_from_slice(&p.cam_t);
            out.has_smpl[r] = f32::from(u8::from(p.has_smpl));
            out.has_3d[r] = f32::from(u8::from(p.has_3d));
            if let Some(t) = p.torso {
                if !t.iter().all(|v| v.is_finite()) {
                    return Err(DataError::Batch(format!(
                        "{} {} frame {} chunk {} person {k}: non-finite torso centre",
                        src.dataset, src.sequence, src.frame, src.chunk
                    )));
                }
                out.gt_torso[r * 4..r * 4 + 4].copy_from_slice(&[t[0], t[1], t[2], 1.0]);
            }
        }
    }
    Ok(out)
}

/// A host slice as a tensor of `shape` (empty slices included: burn cannot reshape those).
pub fn host_tensor<const D: usize>(data: &[f32], shape: [usize; D], device: &Device) -> Tensor<D> {
    if data.is_empty() {
        return Tensor::zeros(shape, device);
    }
    Tensor::<1>::from_floats(data, device).reshape(shape)
}

impl Batch {
    /// Row-major indices (into `B·N`) of the valid slots.
    pub fn valid_rows(&self) -> Vec<usize> {
        self.valid.iter().enumerate().filter(|(_, v)| **v > 0.5).map(|(i, _)| i).collect()
    }

    /// Number of valid people.
    pub fn num_people(&self) -> usize {
        self.valid.iter().filter(|v| **v > 0.5).count()
    }

    /// Host values of the valid rows of a `(B, N, width)` field (official `extract_valid`).
    pub fn gather(&self, src: &[f32], width: usize) -> Vec<f32> {
        self.valid_rows()
            .iter()
            .flat_map(|&r| src[r * width..(r + 1) * width].iter().copied())
            .collect()
    }

    /// The ground truth of the valid people on `device`; GT vertices are SMPL(pose, betas)
    /// without translation through `smpl` (as `create_data` does), zeros where
    /// `has_smpl = 0`. `smpl` should live on a non-autodiff device or be detached: no
    /// gradient flows into the targets.
    pub fn targets(&self, device: &Device, smpl: &Smpl) -> GtTargets {
        let n = self.num_people();
        let j = self.num_joints;
        let gt_pose = host_tensor(&self.gather(&self.gt_pose, POSE_DIM), [n, POSE_DIM], device);
        let gt_betas = host_tensor(&self.gather(&self.gt_betas, NUM_BETAS), [n, NUM_BETAS], device);
        let has_smpl = host_tensor(&self.gather(&self.has_smpl, 1), [n], device);
        let gt_vertices = if n == 0 {
            Tensor::zeros([0, smpl.num_vertices(), 3], device)
        } else {
            let out = smpl.forward(SmplInput {
                betas: gt_betas.clone(),
                pose: Pose::AxisAngle(gt_pose.clone()),
                translation: None,
            });
            let mask = has_smpl.clone().reshape([n, 1, 1]);
            (out.vertices * mask).detach()
        };
        GtTargets {
            gt_keypoints_2d: host_tensor(
                &self.gather(&self.gt_keypoints_2d, NUM_KEYPOINTS * 3),
                [n, NUM_KEYPOINTS, 3],
                device,
            ),
            gt_vertices,
            gt_joints: host_tensor(&self.gather(&self.gt_joints, j * 4), [n, j, 4], device),
            gt_cam_t: host_tensor(&self.gather(&self.gt_cam_t, 3), [n, 3], device),
            has_3d: host_tensor(&self.gather(&self.has_3d, 1), [n], device),
            valid: host_tensor(&self.valid, [self.batch, self.slots], device),
            gt_pose,
            gt_betas,
            has_smpl,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(x: f32) -> PersonSample {
        PersonSample {
            feature: vec![x; 4],
            bbox: [0.0, 0.0, 10.0, 20.0],
            center: [5.0, 10.0],
            scale: 0.12,
            focal: 1000.0,
            keypoints_2d: vec![[x, -x, 1.0]; NUM_KEYPOINTS],
            pose: vec![0.0; POSE_DIM],
            betas: vec![x; NUM_BETAS],
            joints_3d: vec![[x, 0.0, 0.0, 1.0]; NUM_KEYPOINTS],
            cam_t: [0.0, 0.0, 5.0],
            has_smpl: true,
            has_3d: true,
            torso: (x > 1.5).then_some([x, 0.0, 7.0]),
        }
    }

    fn sample(people: Vec<PersonSample>) -> GroupSample {
        GroupSample {
            source: SampleSource { dataset: "t".into(), frame: "0".into(), ..Default::default() },
            image: None,
            img_w: 100.0,
            img_h: 50.0,
            joints_layout: JointLayout::Halpe26,
            people,
        }
    }

    #[test]
    fn collate_pads_as_the_official_loader() {
        let b = collate(&[sample(vec![person(1.0), person(2.0)]), sample(vec![person(3.0)])], 3)
            .expect("collate");
        assert_eq!(b.valid, [1.0, 1.0, 0.0, 1.0, 0.0, 0.0]);
        assert_eq!(b.focal, [1000.0, 1000.0, 1.0, 1000.0, 1.0, 1.0]);
        assert_eq!(b.valid_rows(), [0, 1, 3]);
        assert_eq!(&b.features[12..16], &[3.0; 4]);
        assert_eq!(&b.features[8..12], &[0.0; 4]);
        assert_eq!(b.gather(&b.gt_betas, NUM_BETAS)[20], 3.0);
        assert_eq!(b.img_h[3], 50.0);
        assert_eq!(b.img_h[4], 0.0);
        assert_eq!(&b.gt_torso[4..8], &[2.0, 0.0, 7.0, 1.0]);
        assert_eq!(&b.gt_torso[0..4], &[0.0; 4]);
    }

    #[test]
    fn whole_frames_pad_to_the_largest_sample_and_keep_each_persons_place() {
        let frames = [
            sample((0..3).map(|k| person(k as f32)).collect()),
            sample((0..11).map(|k| person(10.0 + k as f32)).collect()),
            sample(vec![person(30.0)]),
        ];
        let b = collate_to_largest(&frames).expect("collate");
        assert_eq!((b.batch, b.slots), (3, 11));
        assert_eq!(b.num_people(), 15);
        let valid: Vec<usize> = b.valid_rows();
        let want: Vec<usize> = (0..3).chain(11..22).chain([22]).collect();
        assert_eq!(valid, want);
        // row r = sample r / N, person r % N of that sample
        for &r in &valid {
            let (s, k) = (r / b.slots, r % b.slots);
            assert_eq!(b.features[r * 4], frames[s].people[k].feature[0], "row {r}");
        }
        assert_eq!(b.focal[3], 1.0, "padding");
        assert_eq!(b.features.len(), 3 * 11 * 4);
        // one person alone, and the fixed padding of the chunks
        let one = collate_to_largest(&frames[2..]).expect("one");
        assert_eq!((one.slots, one.valid.clone()), (1, vec![1.0]));
        assert_eq!(Padding::for_samples(false, 8).slots(&frames), 8);
        assert_eq!(Padding::Largest.slots(&[]), 1);
        let err = collate_padded(&frames, Padding::Slots(8)).expect_err("11 > 8");
        assert!(err.to_string().contains("11 people"), "{err}");
    }

    #[test]
    fn collate_rejects_bad_samples_with_the_place() {
        let err = collate(&[sample(vec![person(1.0); 4])], 3).expect_err("too many");
        assert!(err.to_string().contains("4 people"), "{err}");
        let err = collate(&[sample(vec![])], 3).expect_err("empty");
        assert!(err.to_string().contains("0 people"), "{err}");
        let mut p = person(1.0);
        p.pose[3] = f32::NAN;
        let err = collate(&[sample(vec![p])], 3).expect_err("nan");
        assert!(err.to_string().contains("non-finite"), "{err}");
        let mut p = person(1.0);
        p.betas.pop();
        let err = collate(&[sample(vec![p])], 3).expect_err("short");
        assert!(err.to_string().contains("betas has 9 values"), "{err}");
    }
}
