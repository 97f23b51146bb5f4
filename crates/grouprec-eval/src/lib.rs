//! Metrics, protocols and reports; runs a model over batches, or over the people found in the images, never trains.
//!
//! - [`metrics`]: every metric as a pure function with named inputs (metres and confidence
//!   masks in, millimetres or percent out).
//! - [`protocol`]: per benchmark, which joints, root, association and aggregation
//!   ([`ProtocolConfig`], presets [`Preset`]).
//! - [`evaluate`]: frames of predictions and ground truth ([`EvalFrame`]) → [`Report`] (serde
//!   JSON + Markdown in the paper's table layouts, [`report`]).
//! - [`BatchInput`]: a `grouprec_data` batch as the model's input tensors.
//! - [`Evaluator`] / [`evaluate_batches`]: a model's outputs on `grouprec_data` batches →
//!   frames → report (the trainer's validation table and `grouprec eval`).
//! - [`run`]: a whole evaluation from its config file ([`run::EvalRun`]), what `grouprec
//!   eval` runs.
//! - [`detected`]: its `[detector]` section — predictions from people detected in the images
//!   (YOLOX, whole or SAHI-tiled, or a detections file) through `grouprec_infer`, paired with
//!   the ground truth by the protocol's association.
//!
//! Every metric works on host arrays in `f64` ([`Poses`], [`AnnotatedPoses`], plain slices):
//! evaluation is never differentiated, and the official code runs its Procrustes step on the CPU
//! too. The only device-side step is regressing joints from meshes
//! ([`metrics::hybrid_h36m_joints`]), which is a matmul over 6890 vertices.
//!
//! | official code / benchmark | here |
//! |---|---|
//! | `loss_func.py::MPJPE.forward_instance` / `forward` (`MPJPE_instance`, `MPJPE`) | [`metrics::mpjpe_lsp`] |
//! | `loss_func.py::MPJPE.pa_mpjpe` (`PA_MPJPE`) | [`metrics::pa_mpjpe_lsp`] |
//! | `loss_func.py::MPJPE_H36M` (`MPJPE_H36M_instance`, `MPJPE_H36M`; Panoptic) | [`metrics::hybrid_h36m_joints`] + [`metrics::mpjpe_h36m`] |
//! | `utils/eval_utils.py::compute_errors` vertex error | [`metrics::pve`] |
//! | `loss_func.py::PCK.forward` (`PCK`, pooled over conf = 1 joints) | [`metrics::pck_pooled`] |
//! | `loss_func.py::PCK.forward_instance` (`PCK_instance`) | [`metrics::pck_instance`] |
//! | LoCO `joint_det_metrics` / GroupRec `f1_score` (JTA F1 @ 0.4/0.8/1.2 m) | [`metrics::joint_detection`], [`metrics::jta_f1`] |
//! | `utils/eval_utils.py::PCOD` (SMAP-style, 0.3 m band) | [`metrics::pcod_official`] |
//! | GigaCrowd-style PCOD (sign agreement × match rate) | [`metrics::pcod_gigacrowd`] |
//! | COCO `computeOks` / GigaCrowd OKS (all 17 joints) | [`metrics::oks`] with [`metrics::OksVariant`] |
//! | GigaCrowd PPDS, PA-PPDS, SS, RP | [`metrics::ppds`], [`metrics::pa_ppds`], [`metrics::redundancy_penalty`] |
//! | `calcul_testloss` aggregation (mean of per-batch means) | [`metrics::mean_of_batch_means`] |
//! | CRMH / BEV person-weighted mean | [`metrics::per_person_mean`] |
//! | BEV `match_2d_greedy` (ported from CRMH) | [`metrics::match_greedy_2d`] |
//! | CRMH `PanopticEvalHandler` per-GT arg-min | [`metrics::match_argmin_3d`] |
//! | GigaCrowd OKS-greedy association | [`metrics::match_oks_greedy`] |
//!
//! **Non-finite predictions are reported, never averaged in.** A person whose prediction (or
//! ground truth) holds a NaN or an infinity in the *evaluated* joints gets a NaN value, is
//! listed in [`PerPerson::non_finite`] (or [`metrics::PooledPck::non_finite`], a count for the
//! JTA and PCOD results), and is left out of the association and of every per-person mean; the
//! official code would propagate the NaN into the batch mean (MPJPE) or count the joints as
//! wrong (PCK). It stays in the predicted set where the official code keeps it: its joints are
//! JTA F1 false positives and it is one of RP's predictions.
//!
//! **Empty and degenerate inputs are defined results, never a division by zero:** no person ⇒
//! an empty [`PerPerson`] whose mean is `None`; a pooled PCK without a counted joint ⇒ `None`;
//! a frame with fewer than two matched people scores 0 in PCOD and the pairwise GigaCrowd
//! scores PPDS, PA-PPDS and SS (the public reproduction; [`FewMatches::Exclude`] leaves it out
//! instead), while its OKS is the mean over the matches it has × M/G; JTA frames follow
//! LoCO's empty-set rules; a degenerate Procrustes source (all points equal) uses
//! `grouprec-geometry`'s least-squares answer (scale 0: every point on the target centroid)
//! instead of the official 0/0.
//!
//! **Ground truth the batches lack.** The JTA F1 reads each person's JTA-22 evaluation skeleton
//! and the GigaCrowd PCOD its `hvip3d` (or the ground plane its torso is projected onto);
//! batches carry neither, so [`Evaluator::add_annotations`] takes them from the dataset's
//! frames, and adds the annotated frames without people, which F1 averages over, and the
//! people no sample is built for (`ground_truth_only`: nothing of their box in the image),
//! which stay ground truth without a prediction.
//!
//! **GigaCrowd's official evaluator is not public** (Crowd3D README); PA-PPDS, SS, RP, the
//! GigaCrowd OKS and the GigaCrowd PCOD here are a local reproduction of the formulas of a
//! public third-party reproduction, and numbers from them must be labelled unofficial.
#![warn(missing_docs)]

pub mod detected;
mod error;
mod evaluator;
mod frame;
mod input;
pub mod metrics;
mod poses;
pub mod protocol;
pub mod report;
pub mod run;
mod runner;

pub use error::EvalError;
pub use evaluator::{EvalModel, Evaluator, ModelOutput, evaluate_batches};
pub use frame::{EvalFrame, EvalSkeleton, FrameKey, GtPerson, PredPerson};
pub use input::BatchInput;
pub use metrics::PerPerson;
pub use poses::{AnnotatedPoses, Poses};
pub use protocol::{
    Aggregation, Association, F1GroundTruth, FewMatches, GtFrame, MetricKind, PaFit, PcodDepth,
    Preset, ProtocolConfig, SequenceGroup, TableLayout,
};
pub use report::{Column, Counts, MetricValue, NoiseSetting, NonFiniteEntry, Report, RunInfo};
pub use runner::evaluate;

#[cfg(test)]
mod fidelity_tests;
#[cfg(test)]
mod native_tests;
#[cfg(test)]
mod run_tests;
#[cfg(test)]
mod runner_tests;
