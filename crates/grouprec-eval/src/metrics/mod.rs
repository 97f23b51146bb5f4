//! The metrics, one file per family; every function is pure and host-side except
//! [`hybrid_h36m_joints`], which regresses joints from meshes on their device.
//!
//! Units: inputs in metres (2D inputs in pixels), outputs in millimetres for errors and in
//! percent for rates, except the GigaCrowd scores (OKS, PPDS, SS, RP, PCOD as fractions in
//! [0, 1], as that benchmark reports them) and the per-frame detection scores
//! ([`DetectionScores`], fractions; [`jta_f1`] reports percent).

mod aggregate;
mod crowd;
mod detection;
mod matching;
mod mpjpe;
mod oks;
mod pck;
mod pcod;

pub use aggregate::{Aggregate, PerPerson, mean_of_batch_means, per_person_mean};
pub use crowd::{
    PaFit, PaPpds, PpdsInput, gigacrowd_score, pa_ppds, pa_ppds_fit, ppds, redundancy_penalty,
};
pub use detection::{
    DetectionCounts, DetectionScores, JTA_THRESHOLDS_M, JointDetection, JointDetectionInput, JtaF1,
    TypedJoint, joint_detection, jta_f1,
};
pub use matching::{
    ArgminMatching, Greedy2dInput, Matching, match_argmin_3d, match_greedy_2d, match_oks_greedy,
};
pub use mpjpe::{
    JointErrorInput, LspInput, PanopticInput, PveAlignment, PveInput, Root, hybrid_h36m_joints,
    hybrid_h36m_joints_host, mpjpe, mpjpe_h36m, mpjpe_lsp, pa_mpjpe, pa_mpjpe_lsp, pve,
};
pub use oks::{COCO_SIGMAS, CROWDPOSE_SIGMAS, HALPE_TO_COCO_17, OksInput, OksVariant, oks};
pub use pck::{PCK_THRESHOLD_M, PckInput, PooledPck, pck_instance, pck_pooled};
pub use pcod::{PCOD_EQUAL_BAND_M, Pcod, PcodInput, pcod_gigacrowd, pcod_official};

#[cfg(test)]
mod tests;
