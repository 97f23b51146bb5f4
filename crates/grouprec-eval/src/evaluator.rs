//! The model side: running a model over [`Batch`]es and turning its outputs and the batches'
//! ground truth into [`EvalFrame`]s (chunks of one image merged back into one frame).

use std::borrow::Borrow;
use std::collections::HashMap;

use burn::prelude::*;
use grouprec_data::annotation::{Dataset, FrameAnnotation};
use grouprec_data::sample::{Batch, NUM_KEYPOINTS};
use grouprec_model::{JointPrediction, Prediction};
use grouprec_smpl::{BodyModel, JointRegressor, Smpl};

use crate::frame::{EvalFrame, FrameKey, GtPerson, PredPerson};
use crate::metrics::hybrid_h36m_joints;
use crate::protocol::{MetricKind, ProtocolConfig};
use crate::report::{Report, RunInfo};
use crate::{EvalError, runner};

/// What a model produced for one batch (valid people only, row-major over `(B, N)`).
// One value per batch, moved straight into `add_batch`: boxing would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum ModelOutput {
    /// An SMPL-kind model (`relation_head`, `relation`).
    Smpl(Prediction),
    /// The joint-regression model (`relation_joint`): no meshes.
    Joints(JointPrediction),
}

impl From<Prediction> for ModelOutput {
    fn from(p: Prediction) -> Self {
        Self::Smpl(p)
    }
}

impl From<JointPrediction> for ModelOutput {
    fn from(p: JointPrediction) -> Self {
        Self::Joints(p)
    }
}

/// The body model the evaluation runs with: on a device for the GT meshes, and its regressors
/// for the hybrid H36M joints.
#[derive(Debug, Clone, Copy)]
pub struct EvalModel<'a> {
    /// Host arrays (regressors).
    pub body: &'a BodyModel,
    /// The same model on `device` (GT meshes from the GT pose and shape).
    pub smpl: &'a Smpl,
    /// Where the model's outputs live.
    pub device: &'a Device,
}

fn host(t: Tensor<3>) -> Vec<f64> {
    t.into_data().iter::<f64>().collect()
}

fn points3(v: &[f64]) -> Vec<[f64; 3]> {
    v.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect()
}

fn regressor_tensor(r: &JointRegressor, device: &Device) -> Tensor<2> {
    let w: Vec<f32> = r.weights.iter().map(|&x| x as f32).collect();
    Tensor::<1>::from_floats(w.as_slice(), device).reshape([r.num_joints, r.num_vertices])
}

/// Accumulates frames batch by batch (for a progress bar), then evaluates them.
#[derive(Debug)]
pub struct Evaluator {
    protocol: ProtocolConfig,
    device: Device,
    regressors: Option<(Tensor<2>, Tensor<2>)>,
    keep_vertices: bool,
    frames: Vec<EvalFrame>,
    index: HashMap<FrameKey, usize>,
    next_sample: usize,
    /// Per frame slot and GT person: its index in the frame's annotation, when known.
    person_index: Vec<Vec<Option<usize>>>,
    /// Evaluation-only ground truth of annotated frames, in the order they were added.
    annotations: Vec<Annotated>,
}

/// What [`Evaluator::add_annotation`] keeps of one frame.
#[derive(Debug)]
struct Annotated {
    key: FrameKey,
    /// Per person a [`GtPerson`] holding only what [`GtPerson::annotate`] takes.
    people: Vec<GtPerson>,
    /// The frame's ground-truth-only people ([`GtPerson::from_annotation`]), or why one could
    /// not be read.
    ground_truth_only: Result<Vec<GtPerson>, String>,
}

impl Evaluator {
    /// An evaluator for `protocol`. Errors when the protocol needs the hybrid H36M joints and
    /// the body model has no Halpe or H36M regressor.
    pub fn new(
        protocol: ProtocolConfig,
        body: &BodyModel,
        device: &Device,
    ) -> Result<Self, EvalError> {
        protocol.validate()?;
        let regressors = if protocol.metrics.contains(&MetricKind::MpjpeH36m) {
            let (Some(h), Some(m)) = (&body.halpe, &body.h36m) else {
                return Err(EvalError::Protocol(format!(
                    "protocol {} needs the Halpe-26 and H36M-17 regressors of the body model",
                    protocol.name
                )));
            };
            Some((regressor_tensor(h, device), regressor_tensor(m, device)))
        } else {
            None
        };
        // Meshes are only kept when a metric reads them (PVE): 6890 × 3 values a person.
        let keep_vertices = protocol.metrics.contains(&MetricKind::Pve);
        Ok(Self {
            protocol,
            device: device.clone(),
            regressors,
            keep_vertices,
            frames: Vec::new(),
            index: HashMap::new(),
            next_sample: 0,
            person_index: Vec::new(),
            annotations: Vec::new(),
        })
    }

    /// The protocol.
    pub fn protocol(&self) -> &ProtocolConfig {
        &self.protocol
    }

    /// The frames so far.
    pub fn frames(&self) -> &[EvalFrame] {
        &self.frames
    }

    /// Adds a frame built elsewhere (external predictions, tests); a frame with a key seen
    /// before is merged into it (GT indices of its predictions shifted).
    pub fn add_frame(&mut self, frame: EvalFrame) {
        let slot = self.frame_slot(&frame.key);
        let target = &mut self.frames[slot];
        let offset = target.gt.len();
        self.person_index[slot].extend(frame.gt.iter().map(|_| None));
        target.gt.extend(frame.gt);
        target.pred.extend(frame.pred.into_iter().map(|mut p| {
            p.gt_index = p.gt_index.map(|g| g + offset);
            p
        }));
        self.next_sample =
            self.next_sample.max(target.gt.iter().map(|g| g.sample + 1).max().unwrap_or(0));
    }

    fn frame_slot(&mut self, key: &FrameKey) -> usize {
        if let Some(&i) = self.index.get(key) {
            return i;
        }
        self.frames.push(EvalFrame { key: key.clone(), ..Default::default() });
        self.person_index.push(Vec::new());
        self.index.insert(key.clone(), self.frames.len() - 1);
        self.frames.len() - 1
    }

    /// Adds one batch and the model's output for it (GT boxes: prediction `k` is for valid
    /// person `k`). `smpl` computes the GT meshes when PVE is asked for.
    pub fn add_batch(
        &mut self,
        batch: &Batch,
        output: &ModelOutput,
        smpl: &Smpl,
    ) -> Result<(), EvalError> {
        self.add_people(batch, Some(output), smpl)
    }

    /// Adds the ground truth of one batch without predictions, for a run whose predictions
    /// come from elsewhere ([`Self::add_predictions`]: people detected in the images).
    pub fn add_ground_truth(&mut self, batch: &Batch, smpl: &Smpl) -> Result<(), EvalError> {
        self.add_people(batch, None, smpl)
    }

    /// Adds predictions of one frame made without ground-truth boxes (every
    /// [`PredPerson::gt_index`] `None`; the protocol's association pairs them), after the
    /// frame's own: `joints`, `cam_t` and `keypoints_2d` as [`Self::add_batch`] keeps them,
    /// `vertices` (without translation) for the metrics that read meshes — the hybrid H36M
    /// joints are regressed from them here, and they are dropped when no metric reads them.
    pub fn add_predictions(
        &mut self,
        key: &FrameKey,
        mut preds: Vec<PredPerson>,
    ) -> Result<(), EvalError> {
        let input = |reason: String| EvalError::Input { frame: key.to_string(), reason };
        if let Some(k) = preds.iter().position(|p| p.gt_index.is_some()) {
            return Err(input(format!("prediction {k} names a ground-truth person")));
        }
        if let Some((halpe, h36m)) = &self.regressors {
            for (k, p) in preds.iter_mut().enumerate().filter(|(_, p)| p.h36m.is_none()) {
                let v = p.vertices.as_ref().ok_or_else(|| {
                    input(format!(
                        "protocol {} needs meshes; prediction {k} has none",
                        self.protocol.name
                    ))
                })?;
                let flat: Vec<f32> = v.iter().flatten().map(|&x| x as f32).collect();
                let verts = Tensor::<1>::from_floats(flat.as_slice(), &self.device).reshape([
                    1,
                    v.len(),
                    3,
                ]);
                p.h36m = Some(points3(&host(hybrid_h36m_joints(verts, halpe, h36m))));
            }
        }
        if !self.keep_vertices {
            preds.iter_mut().for_each(|p| p.vertices = None);
        }
        let slot = self.frame_slot(key);
        self.frames[slot].pred.extend(preds);
        Ok(())
    }

    /// One batch's ground truth, and the output's predictions when there is one.
    fn add_people(
        &mut self,
        batch: &Batch,
        output: Option<&ModelOutput>,
        smpl: &Smpl,
    ) -> Result<(), EvalError> {
        let rows = batch.valid_rows();
        let n = rows.len();
        let preds = output.map(|o| self.batch_predictions(batch, o)).transpose()?;
        let device = self.device.clone();
        let gt_verts = if self.keep_vertices && batch.has_smpl.iter().any(|h| *h > 0.5) {
            Some(points3(&host(batch.targets(&device, smpl).gt_vertices)))
        } else {
            None
        };
        let gt_nv = gt_verts.as_ref().map_or(0, |v| v.len() / n.max(1));
        let j = batch.num_joints;
        let gt_joints = batch.gather(&batch.gt_joints, j * 4);
        let gt_kp = batch.gather(&batch.gt_keypoints_2d, NUM_KEYPOINTS * 3);
        let gt_cam = batch.gather(&batch.gt_cam_t, 3);
        let has_smpl = batch.gather(&batch.has_smpl, 1);
        let mut preds = preds.map(Vec::into_iter);
        for (i, &r) in rows.iter().enumerate() {
            let b = r / batch.slots;
            let source = &batch.sources[b];
            let key = FrameKey {
                dataset: source.dataset.clone(),
                sequence: source.sequence.clone(),
                frame: source.frame.clone(),
            };
            let center = [f64::from(batch.center[r * 2]), f64::from(batch.center[r * 2 + 1])];
            let bbox: [f64; 4] = std::array::from_fn(|c| f64::from(batch.bbox[r * 4 + c]));
            let to_px =
                |x: f64, c: usize| x * f64::from(grouprec_data::sample::KEYPOINT_NORM) + center[c];
            let gt = GtPerson {
                sample: self.next_sample + b,
                joints: (0..j)
                    .map(|k| std::array::from_fn(|c| f64::from(gt_joints[(i * j + k) * 4 + c])))
                    .collect(),
                cam_t: std::array::from_fn(|c| f64::from(gt_cam[i * 3 + c])),
                vertices: gt_verts
                    .as_ref()
                    .filter(|_| has_smpl[i] > 0.5)
                    .map(|v| v[i * gt_nv..(i + 1) * gt_nv].to_vec()),
                keypoints_2d: (0..NUM_KEYPOINTS)
                    .map(|k| {
                        let o = (i * NUM_KEYPOINTS + k) * 3;
                        [
                            to_px(f64::from(gt_kp[o]), 0),
                            to_px(f64::from(gt_kp[o + 1]), 1),
                            f64::from(gt_kp[o + 2]),
                        ]
                    })
                    .collect(),
                bbox,
                torso: (batch.gt_torso[r * 4 + 3] > 0.5)
                    .then(|| std::array::from_fn(|c| f64::from(batch.gt_torso[r * 4 + c]))),
                ..Default::default()
            };
            let slot = self.frame_slot(&key);
            let frame = &mut self.frames[slot];
            if let Some(pred) = preds.as_mut().and_then(Iterator::next) {
                frame.pred.push(PredPerson { gt_index: Some(frame.gt.len()), ..pred });
            }
            frame.gt.push(gt);
            // Valid people come first in each sample, in the frame's order from the sample's
            // first person (a chunk's `chunk · N`, a whole frame's 0), whatever `N` the batch
            // was padded to.
            self.person_index[slot].push(Some(source.first + r % batch.slots));
        }
        self.next_sample += batch.batch;
        Ok(())
    }

    /// The model's predictions for a batch's valid people, in row order (their `gt_index`
    /// set when they are added).
    fn batch_predictions(
        &self,
        batch: &Batch,
        output: &ModelOutput,
    ) -> Result<Vec<PredPerson>, EvalError> {
        let rows = batch.valid_rows();
        let n = rows.len();
        let (joints, cam_t, kp2d, verts) = match output {
            ModelOutput::Smpl(p) => (
                p.pred_joints.clone(),
                p.pred_cam_t.clone(),
                p.pred_keypoints_2d.clone(),
                Some(p.pred_verts.clone()),
            ),
            ModelOutput::Joints(p) => {
                (p.pred_joints.clone(), p.pred_cam_t.clone(), p.pred_keypoints_2d.clone(), None)
            }
        };
        let [nj, jj, _] = joints.dims();
        if nj != n || jj != NUM_KEYPOINTS {
            return Err(EvalError::Model(format!(
                "the model returned joints {:?} for a batch with {n} people (Halpe-26 expected)",
                joints.dims()
            )));
        }
        let h36m = match (&self.regressors, &verts) {
            (Some((halpe, h36m)), Some(v)) => {
                Some(points3(&host(hybrid_h36m_joints(v.clone(), halpe, h36m))))
            }
            (Some(_), None) => {
                return Err(EvalError::Model(format!(
                    "protocol {} needs meshes; the joint model predicts none",
                    self.protocol.name
                )));
            }
            _ => None,
        };
        let joints = points3(&host(joints));
        let cam_t = points3(&cam_t.into_data().iter::<f64>().collect::<Vec<_>>());
        let kp2d: Vec<f64> = host(kp2d);
        let verts = if self.keep_vertices { verts.map(|v| points3(&host(v))) } else { None };
        let nv = verts.as_ref().map_or(0, |v| v.len() / n.max(1));
        Ok(rows
            .iter()
            .enumerate()
            .map(|(i, &r)| {
                let center = [f64::from(batch.center[r * 2]), f64::from(batch.center[r * 2 + 1])];
                // Normalised crop units back to pixels: px = v · 256 + centre.
                let to_px = |x: f64, c: usize| {
                    x * f64::from(grouprec_data::sample::KEYPOINT_NORM) + center[c]
                };
                PredPerson {
                    gt_index: None, // set by add_people, once the frame offset is known
                    joints: joints[i * NUM_KEYPOINTS..(i + 1) * NUM_KEYPOINTS].to_vec(),
                    cam_t: cam_t[i],
                    h36m: h36m.as_ref().map(|h| h[i * 17..(i + 1) * 17].to_vec()),
                    vertices: verts.as_ref().map(|v| v[i * nv..(i + 1) * nv].to_vec()),
                    keypoints_2d: Some(
                        (0..NUM_KEYPOINTS)
                            .map(|k| {
                                let o = (i * NUM_KEYPOINTS + k) * 2;
                                [to_px(kp2d[o], 0), to_px(kp2d[o + 1], 1)]
                            })
                            .collect(),
                    ),
                }
            })
            .collect())
    }

    /// Adds the evaluation-only ground truth of one annotated frame: each person's JTA-22
    /// evaluation skeleton (JTA F1), `hvip3d`, the ground plane (GigaCrowd PCOD) and torso
    /// centre, which the batches do not carry. At [`Self::finish`] they are given to the batch
    /// people of the same frame (by their index in the annotation); the frame's
    /// [`FrameAnnotation::ground_truth_only`] people join it as ground truth without a
    /// prediction (in the sample of the frame's first batch person, or a sample of their own
    /// after every batch); and an annotated frame without people that no batch holds (group
    /// samples skip them) is evaluated as a frame of those people alone — JTA's F1 counts it
    /// (LoCO: both sets empty ⇒ 100 %).
    pub fn add_annotation(&mut self, frame: &FrameAnnotation) {
        let people = frame
            .people
            .iter()
            .map(|p| {
                let mut g = GtPerson::default();
                g.annotate(frame, p);
                g
            })
            .collect();
        let only = frame
            .ground_truth_only
            .iter()
            .map(|p| GtPerson::from_annotation(frame, p, self.protocol.gt_joints, 0))
            .collect();
        self.annotations.push(Annotated {
            key: FrameKey::of(frame),
            people,
            ground_truth_only: only,
        });
    }

    /// [`Self::add_annotation`] for every frame of `dataset`, in its order.
    pub fn add_annotations(&mut self, dataset: &dyn Dataset) -> Result<(), EvalError> {
        for i in 0..dataset.len() {
            self.add_annotation(&dataset.frame(i)?);
        }
        Ok(())
    }

    /// The frames with the annotations merged in (see [`Self::add_annotation`]).
    fn merged_frames(mut self) -> Result<Vec<EvalFrame>, EvalError> {
        for Annotated { key, people, ground_truth_only } in std::mem::take(&mut self.annotations) {
            let only = ground_truth_only
                .map_err(|reason| EvalError::Input { frame: key.to_string(), reason })?;
            let slot = match self.index.get(&key) {
                Some(&slot) => slot,
                None if people.is_empty() => self.frame_slot(&key),
                None => {
                    return Err(EvalError::Input {
                        frame: key.to_string(),
                        reason: format!(
                            "annotated with {} people, but no batch held the frame",
                            people.len()
                        ),
                    });
                }
            };
            if !only.is_empty() {
                let sample = match self.frames[slot].gt.first() {
                    Some(g) => g.sample,
                    None => {
                        self.next_sample += 1;
                        self.next_sample - 1
                    }
                };
                let frame = &mut self.frames[slot];
                for g in only {
                    frame.gt.push(GtPerson { sample, ..g });
                    self.person_index[slot].push(None);
                }
            }
            let frame = &mut self.frames[slot];
            for (g, gt) in frame.gt.iter_mut().enumerate() {
                let Some(i) = self.person_index[slot][g] else { continue };
                let a = people.get(i).ok_or_else(|| EvalError::Input {
                    frame: key.to_string(),
                    reason: format!(
                        "GT person {g} is person {i} of its chunk, the annotation has {}",
                        people.len()
                    ),
                })?;
                gt.eval_joints.clone_from(&a.eval_joints);
                gt.hvip_3d = a.hvip_3d;
                gt.ground_plane = a.ground_plane;
                if gt.torso.is_none() {
                    gt.torso = a.torso;
                }
            }
        }
        Ok(self.frames)
    }

    /// Evaluates everything added.
    pub fn finish(self, run: RunInfo) -> Result<Report, EvalError> {
        let protocol = self.protocol.clone();
        runner::evaluate(&self.merged_frames()?, &protocol, run)
    }
}

/// Runs `predict` over `batches` and evaluates the outputs under `protocol` — the entry point
/// for the trainer's validation table and for `grouprec eval`.
///
/// ```ignore
/// let report = grouprec_eval::evaluate_batches(
///     &protocol,
///     EvalModel { body: &body_model, smpl: &smpl, device: &device },
///     run_info,
///     &batches,
///     |b| head.predict(&b.head_input(&device), GumbelNoise::Off, &smpl).map(Into::into).map_err(EvalError::model),
/// )?;
/// ```
pub fn evaluate_batches<B, F>(
    protocol: &ProtocolConfig,
    model: EvalModel<'_>,
    run: RunInfo,
    batches: impl IntoIterator<Item = B>,
    mut predict: F,
) -> Result<Report, EvalError>
where
    B: Borrow<Batch>,
    F: FnMut(&Batch) -> Result<ModelOutput, EvalError>,
{
    let mut ev = Evaluator::new(protocol.clone(), model.body, model.device)?;
    for b in batches {
        let b = b.borrow();
        let out = predict(b)?;
        ev.add_batch(b, &out, model.smpl)?;
    }
    ev.finish(run)
}
