//! Joint and vertex position errors: MPJPE, PA-MPJPE (generic, LSP-14, Panoptic hybrid H36M-17)
//! and PVE, in millimetres.

use burn::prelude::*;
use grouprec_geometry::procrustes_align_host;
use grouprec_smpl::JointRegressor;
use grouprec_smpl::joints::{HALPE_TO_H36M, HALPE_TO_LSP, HYBRID_H36M_FROM_REGRESSOR};
use grouprec_smpl::lbs::regress_joints;

use super::PerPerson;
use crate::{AnnotatedPoses, Poses};

/// Where each skeleton is anchored before comparing (applied to prediction and ground truth
/// separately).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Root {
    /// No alignment: absolute positions.
    None,
    /// Subtract joint `k` (H36M-17 pelvis = 0).
    Joint(usize),
    /// Subtract the midpoint of two joints (LSP-14 hips = 2, 3).
    Midpoint(usize, usize),
}

impl Root {
    /// The LSP-14 pelvis: the midpoint of the right (2) and left (3) hips.
    pub const LSP_PELVIS: Self = Self::Midpoint(2, 3);
    /// The H36M-17 pelvis, joint 0.
    pub const H36M_PELVIS: Self = Self::Joint(0);

    /// The anchor point of one skeleton (the origin for [`Root::None`]).
    pub fn point(self, joints: &[[f64; 3]]) -> [f64; 3] {
        match self {
            Self::None => [0.0; 3],
            Self::Joint(k) => joints[k],
            Self::Midpoint(a, b) => std::array::from_fn(|c| (joints[a][c] + joints[b][c]) / 2.0),
        }
    }

    fn apply(self, joints: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let r = self.point(joints);
        joints.iter().map(|p| std::array::from_fn(|c| p[c] - r[c])).collect()
    }
}

/// Predicted joints against confidence-masked ground truth, in the same joint order.
#[derive(Debug, Clone, Copy)]
pub struct JointErrorInput<'a> {
    /// Predicted joints, metres.
    pub pred: &'a Poses,
    /// Ground-truth joints, metres, with a confidence per joint.
    pub gt: &'a AnnotatedPoses,
    /// Alignment applied to both before comparing.
    pub root: Root,
}

fn check_shapes(pred: &Poses, gt: &AnnotatedPoses) {
    assert_eq!(pred.len(), gt.len(), "metric: {} predictions for {} people", pred.len(), gt.len());
    assert_eq!(
        pred.num_points(),
        gt.poses.num_points(),
        "metric: prediction and ground truth differ in joint count"
    );
}

/// The official masked mean: `mean_k sqrt(‖p_k − g_k‖² · c_k)` over **all** joints (masked
/// joints count 0 and stay in the denominator), × 1000.
fn masked_mean_mm(pred: &[[f64; 3]], gt: &[[f64; 3]], conf: &[f64]) -> f64 {
    if pred.is_empty() {
        return f64::NAN;
    }
    let sum: f64 = pred
        .iter()
        .zip(gt)
        .zip(conf)
        .map(|((p, g), c)| {
            let sq: f64 = (0..3).map(|k| (p[k] - g[k]) * (p[k] - g[k])).sum();
            (sq * c).sqrt()
        })
        .sum();
    sum / pred.len() as f64 * 1000.0
}

fn joint_errors(input: &JointErrorInput<'_>, procrustes: bool) -> PerPerson {
    let JointErrorInput { pred, gt, root } = *input;
    check_shapes(pred, gt);
    PerPerson::collect(
        pred.len(),
        |i| pred.is_finite(i) && gt.is_finite(i),
        |i| {
            let p = root.apply(pred.person(i));
            let g = root.apply(gt.poses.person(i));
            let p = if procrustes { procrustes_align_host(&p, &g) } else { p };
            masked_mean_mm(&p, &g, gt.person_conf(i))
        },
    )
}

/// MPJPE per person, millimetres: root-align both skeletons, then the official masked mean
/// `mean_k sqrt(‖p_k − g_k‖² · c_k) × 1000` over all joints (CRMH/BEV's `‖p − g‖ · v` is the
/// same number for 0/1 masks). Not ROMP's visible-count mean.
///
/// # Panics
/// If prediction and ground truth differ in people or joints.
pub fn mpjpe(input: &JointErrorInput<'_>) -> PerPerson {
    joint_errors(input, false)
}

/// PA-MPJPE per person, millimetres: root-align, fit the similarity (scale, rotation without
/// reflection, translation) of the prediction onto the ground truth over **all** joints
/// (confidence does not weigh the fit, as in the official `batch_compute_similarity_transform`),
/// then the masked mean of [`mpjpe`].
///
/// # Panics
/// As [`mpjpe`].
pub fn pa_mpjpe(input: &JointErrorInput<'_>) -> PerPerson {
    joint_errors(input, true)
}

/// Halpe-26 predictions and ground truth for the LSP-14 metrics.
#[derive(Debug, Clone, Copy)]
pub struct LspInput<'a> {
    /// Predicted Halpe-26 joints (`pred_joints`), metres.
    pub pred_halpe: &'a Poses,
    /// Ground-truth Halpe-26 joints with confidence (`gt_joints`).
    pub gt_halpe: &'a AnnotatedPoses,
}

impl LspInput<'_> {
    fn lsp(&self) -> (Poses, AnnotatedPoses) {
        (self.pred_halpe.select(&HALPE_TO_LSP), self.gt_halpe.select(&HALPE_TO_LSP))
    }
}

/// The official `MPJPE_instance` / `MPJPE` (the official `loss_func.py` / `eval_utils.py`): LSP-14 joints picked from
/// Halpe-26 with `halpe2lsp`, aligned at the hip midpoint, [`mpjpe`] per person. The official
/// `MPJPE` is [`PerPerson::mean`] of one batch.
///
/// # Panics
/// If the inputs are not Halpe-26 or differ in people.
pub fn mpjpe_lsp(input: &LspInput<'_>) -> PerPerson {
    let (pred, gt) = input.lsp();
    mpjpe(&JointErrorInput { pred: &pred, gt: &gt, root: Root::LSP_PELVIS })
}

/// The official `PA_MPJPE`: as [`mpjpe_lsp`] with the Procrustes fit of [`pa_mpjpe`]; the
/// official value is [`PerPerson::mean`] of one batch.
///
/// # Panics
/// As [`mpjpe_lsp`].
pub fn pa_mpjpe_lsp(input: &LspInput<'_>) -> PerPerson {
    let (pred, gt) = input.lsp();
    pa_mpjpe(&JointErrorInput { pred: &pred, gt: &gt, root: Root::LSP_PELVIS })
}

/// Hybrid H36M-17 predictions and the Panoptic ground truth.
#[derive(Debug, Clone, Copy)]
pub struct PanopticInput<'a> {
    /// Predicted hybrid H36M-17 joints ([`hybrid_h36m_joints`]), metres.
    pub pred_h36m: &'a Poses,
    /// Ground-truth `h36m_joints_3d` (17 joints, confidence in the 4th column).
    pub gt_h36m: &'a AnnotatedPoses,
}

/// The official Panoptic `MPJPE_H36M_instance` / `MPJPE_H36M` (GroupRec's protocol (D), datasets
/// doc §1.1): both skeletons aligned at joint 0 (for the prediction that is Halpe's pelvis, 19),
/// then [`mpjpe`] over all 17 joints. The official `MPJPE_H36M` is [`PerPerson::mean`] of one
/// batch. The lateral convention is GroupRec's (`halpe2h36m`: index 1 is the **right** hip).
///
/// # Panics
/// If the inputs are not 17 joints or differ in people.
pub fn mpjpe_h36m(input: &PanopticInput<'_>) -> PerPerson {
    assert_eq!(input.pred_h36m.num_points(), 17, "mpjpe_h36m: prediction must be H36M-17");
    mpjpe(&JointErrorInput { pred: input.pred_h36m, gt: input.gt_h36m, root: Root::H36M_PELVIS })
}

/// GroupRec's hybrid H36M-17 joints from meshes: Halpe-regressor joints reordered with
/// `halpe2h36m`, with slots 7–10 (spine, thorax, neck/nose, head) taken from the H36M
/// regressor instead.
///
/// # Shapes
/// - `vertices`: `[n, V, 3]` (vertex-major, as `SmplOutput::vertices`)
/// - `halpe_regressor`: `[26, V]`, `h36m_regressor`: `[17, V]`
/// - returns `[n, 17, 3]`
pub fn hybrid_h36m_joints(
    vertices: Tensor<3>,
    halpe_regressor: &Tensor<2>,
    h36m_regressor: &Tensor<2>,
) -> Tensor<3> {
    let [n, _, _] = vertices.dims();
    if n == 0 {
        return Tensor::zeros([0, 17, 3], &vertices.device());
    }
    let cm = vertices.swap_dims(1, 2); // [n, 3, V]
    let halpe = regress_joints(halpe_regressor, cm.clone()); // [n, 26, 3]
    let h36m = regress_joints(h36m_regressor, cm); // [n, 17, 3]
    let pieces: Vec<Tensor<3>> = HALPE_TO_H36M
        .iter()
        .enumerate()
        .map(|(k, &h)| {
            if HYBRID_H36M_FROM_REGRESSOR.contains(&k) {
                h36m.clone().slice([0..n, k..k + 1, 0..3])
            } else {
                halpe.clone().slice([0..n, h..h + 1, 0..3])
            }
        })
        .collect();
    Tensor::cat(pieces, 1)
}

/// [`hybrid_h36m_joints`] on the host, in `f64`.
///
/// # Panics
/// If the regressors do not have 26 / 17 joints or their vertex count differs from the meshes'.
pub fn hybrid_h36m_joints_host(
    vertices: &Poses,
    halpe_regressor: &JointRegressor,
    h36m_regressor: &JointRegressor,
) -> Poses {
    assert_eq!(halpe_regressor.num_joints, 26, "hybrid H36M: Halpe regressor must have 26 rows");
    assert_eq!(h36m_regressor.num_joints, 17, "hybrid H36M: H36M regressor must have 17 rows");
    let nv = vertices.num_points();
    assert!(
        halpe_regressor.num_vertices == nv && h36m_regressor.num_vertices == nv,
        "hybrid H36M: regressors and meshes differ in vertex count"
    );
    let regress = |r: &JointRegressor, mesh: &[[f64; 3]], j: usize| -> [f64; 3] {
        let row = &r.weights[j * nv..(j + 1) * nv];
        row.iter()
            .zip(mesh)
            .fold([0.0; 3], |acc, (w, v)| std::array::from_fn(|c| acc[c] + w * v[c]))
    };
    let xyz = vertices
        .people()
        .flat_map(|mesh| {
            HALPE_TO_H36M.iter().enumerate().map(move |(k, &h)| {
                if HYBRID_H36M_FROM_REGRESSOR.contains(&k) {
                    regress(h36m_regressor, mesh, k)
                } else {
                    regress(halpe_regressor, mesh, h)
                }
            })
        })
        .collect();
    Poses::new(17, xyz)
}

/// How meshes are aligned before the vertex error.
#[derive(Debug, Clone, Copy)]
pub enum PveAlignment<'a> {
    /// Absolute positions (translation included).
    None,
    /// Subtract each mesh's vertex centroid.
    Centroid,
    /// Subtract one root point per person, e.g. the LSP pelvis of the regressed joints
    /// ([`Root::LSP_PELVIS`]`.point(..)`), as GroupRec's `compute_errors` does.
    Roots {
        /// One root per predicted mesh.
        pred: &'a [[f64; 3]],
        /// One root per ground-truth mesh.
        gt: &'a [[f64; 3]],
    },
}

/// Predicted and ground-truth meshes of the same topology.
#[derive(Debug, Clone, Copy)]
pub struct PveInput<'a> {
    /// Predicted vertices, metres.
    pub pred: &'a Poses,
    /// Ground-truth vertices, metres.
    pub gt: &'a Poses,
    /// Alignment applied to both before comparing.
    pub alignment: PveAlignment<'a>,
}

/// Per-vertex error (PVE / MPVE) per person, millimetres: mean over vertices of `‖p − g‖`
/// after the chosen alignment, × 1000. No confidence: every vertex counts.
///
/// # Panics
/// If the meshes differ in people or vertices, or the roots are not one per person.
pub fn pve(input: &PveInput<'_>) -> PerPerson {
    let PveInput { pred, gt, alignment } = *input;
    assert_eq!(pred.len(), gt.len(), "pve: meshes differ in people");
    assert_eq!(pred.num_points(), gt.num_points(), "pve: meshes differ in vertices");
    if let PveAlignment::Roots { pred: pr, gt: gr } = alignment {
        assert!(pr.len() == pred.len() && gr.len() == gt.len(), "pve: one root per person");
    }
    let centroid = |m: &[[f64; 3]]| -> [f64; 3] {
        let n = m.len().max(1) as f64;
        m.iter().fold([0.0; 3], |a, v| std::array::from_fn(|c| a[c] + v[c] / n))
    };
    PerPerson::collect(
        pred.len(),
        |i| pred.is_finite(i) && gt.is_finite(i),
        |i| {
            let (p, g) = (pred.person(i), gt.person(i));
            let (rp, rg) = match alignment {
                PveAlignment::None => ([0.0; 3], [0.0; 3]),
                PveAlignment::Centroid => (centroid(p), centroid(g)),
                PveAlignment::Roots { pred, gt } => (pred[i], gt[i]),
            };
            if p.is_empty() {
                return f64::NAN;
            }
            let sum: f64 = p
                .iter()
                .zip(g)
                .map(|(a, b)| {
                    (0..3).map(|c| ((a[c] - rp[c]) - (b[c] - rg[c])).powi(2)).sum::<f64>().sqrt()
                })
                .sum();
            sum / p.len() as f64 * 1000.0
        },
    )
}
