//! A license-free surrogate body model generated at run time, in SMPL's format.
//!
//! # Why
//! SMPL's model files are licensed and cannot ship with the project, yet training, evaluation,
//! rendering and the demo must run on a fresh machine. [`surrogate`] builds, from code alone, a
//! human-shaped body model with exactly the arrays a licensed file provides ([`SmplData`]) plus
//! the two extra regressors the pipeline uses (Halpe-26 and H36M-17), so every code path that
//! consumes a body model can run and be tested without the licensed file.
//!
//! # What it is — and is not
//! It is **not SMPL**. It shares SMPL's 24-joint kinematic tree and joint order
//! ([`SMPL_PARENTS`]), coordinate conventions (metres, y up, facing +z, the person's left at +x,
//! T-pose with the arms along ±x, pelvis near the origin) and array shapes (`[V, 3, 10]` shape
//! directions, `[V, 3, 207]` pose directions, `[24, V]` regressors), but its topology (vertex
//! count and order), its joint placement and the meaning of its betas are its own. Numbers
//! computed with it (MPJPE, PVE, fitted betas) are not comparable to numbers computed with SMPL,
//! and weights trained with it do not transfer to SMPL.
//!
//! # How it is built
//! 1. The body is an implicit surface: a smooth union (polynomial smooth-min) of about thirty
//!    tapered capsules and ellipsoids placed around a designed skeleton
//!    ([`SURROGATE_REST_JOINTS`]), about 1.70 m tall from sole to head top.
//! 2. Marching tetrahedra on a regular grid polygonise it; with one consistent tetrahedral
//!    split of every cube and vertices shared per grid edge, the result is closed and
//!    consistently wound by construction. Shortest-edge collapses (guarded by the link
//!    condition, so it stays a 2-manifold) bring it down to [`SURROGATE_NUM_VERTICES`]
//!    vertices, valence-improving edge flips and tangential smoothing with re-projection onto
//!    the implicit surface make the triangles well shaped.
//! 3. Skinning weights: each vertex starts fully bound to the joint owning the body part it
//!    lies on; the weights are then diffused along the mesh (so they blend smoothly across each
//!    joint but never leak across a gap, e.g. between the thighs), pruned and renormalised.
//! 4. Shape directions: every vertex is bound to the bone segments it is skinned to (closest
//!    point on the bone plus radial offset); editing the skeleton (bone lengths, joint spacing)
//!    and the radial offsets and re-blending gives each direction's displacement field. The
//!    topology is the same for every beta.
//! 5. Regressors: each interior joint is a non-negative, normalised weighting of the vertices
//!    around it, tilted so that its weighted mean is exactly the designed joint; surface
//!    landmarks (nose, eyes, ears, toes, heels) are the barycentric weights of the point where a
//!    ray from inside the body leaves the surface; the Halpe head top is the topmost vertex.
//!
//! Only `+ − × ÷` and `sqrt` (all correctly rounded in IEEE 754) are used — no `exp`, `sin` or
//! `powf`, whose last bits differ between math libraries — so the output is bit-identical on
//! every call, build profile and machine (IEEE 754 doubles, which Rust never contracts or
//! reorders); a test pins a fingerprint of the output, so any change is deliberate. Generation
//! takes about 0.2 s in release builds and is done once per process ([`surrogate`] caches it).
//!
//! # Shape directions
//! Each column of `shapedirs` is the displacement for one unit of beta; like SMPL's (where one
//! unit is about one standard deviation of the population), β = ±2 gives a plausible but
//! clearly different body. The directions are independent edits and add linearly.
//!
//! | β | meaning | per unit β |
//! |---|---------|------------|
//! | 0 | overall height | uniform scale by 4 % about the centre of the soles (≈ 6.8 cm taller) |
//! | 1 | girth / weight | torso, thighs, upper arms 12 % thicker (shins, forearms 9–10 %) ¹ |
//! | 2 | leg length | thigh and shin 5 % longer (≈ 4 cm; the feet move down, pelvis fixed) |
//! | 3 | arm length | upper arm and forearm 5 % longer (≈ 2.6 cm per arm) |
//! | 4 | shoulder width | each shoulder 2 cm further out, chest 4 % wider |
//! | 5 | hip width | pelvis and upper thighs 6 % wider about the midline (hips ≈ 2 cm broader) |
//! | 6 | torso length | spine and neck base 6 % longer (≈ 2.5 cm), upper body moves up |
//! | 7 | head size | head 6 % larger, scaled from the neck |
//! | 8 | belly | abdomen front pushed forward by up to 3 cm |
//! | 9 | chest depth | chest 10 % deeper front to back (upper abdomen 5 %) |
//!
//! ¹ The neck grows 8 %, hands, feet and head 2–4 %; the torso only in x and z, so it fills out
//! without getting taller.
//!
//! `posedirs` is all zeros: the surrogate has no pose-corrective blend shapes, so posing it is
//! plain linear blend skinning.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::sync::OnceLock;

use crate::data::{JointRegressor, NUM_POSE_BASIS, NUM_SMPL_JOINTS, SMPL_PARENTS, SmplData};

/// Name of the generated model, for logs, file metadata and error messages.
pub const SURROGATE_NAME: &str = "grouprec-surrogate-v1";

/// Number of shape directions (betas) of the surrogate.
pub const SURROGATE_NUM_BETAS: usize = 10;

/// Number of vertices of the surrogate mesh.
pub const SURROGATE_NUM_VERTICES: usize = 6000;

/// Number of joints of the Halpe-26 regressor ([`SurrogateModel::halpe`]).
pub const HALPE_NUM_JOINTS: usize = 26;

/// Number of joints of the H36M-17 regressor ([`SurrogateModel::h36m`]).
pub const H36M_NUM_JOINTS: usize = 17;

/// What each shape direction does (index = beta index); see the module documentation's table.
pub const SHAPE_DIRECTION_NAMES: [&str; SURROGATE_NUM_BETAS] = [
    "height",
    "girth",
    "leg length",
    "arm length",
    "shoulder width",
    "hip width",
    "torso length",
    "head size",
    "belly",
    "chest depth",
];

/// Designed rest-pose (T-pose) joint positions in metres, SMPL's joint order.
///
/// Close to SMPL's neutral rest joints (symmetrised), so code tuned on SMPL's scale behaves
/// alike. `j_regressor · v_template` reproduces them to rounding error. The soles are at
/// y ≈ −1.17 and the head top at y ≈ 0.54.
pub const SURROGATE_REST_JOINTS: [[f64; 3]; NUM_SMPL_JOINTS] = [
    [0.0, -0.222, 0.02],     // 0 pelvis
    [0.07, -0.314, 0.02],    // 1 left hip
    [-0.07, -0.314, 0.02],   // 2 right hip
    [0.0, -0.114, 0.0],      // 3 spine1
    [0.104, -0.69, 0.015],   // 4 left knee
    [-0.104, -0.69, 0.015],  // 5 right knee
    [0.0, 0.02, 0.0],        // 6 spine2
    [0.087, -1.085, -0.03],  // 7 left ankle
    [-0.087, -1.085, -0.03], // 8 right ankle
    [0.0, 0.073, 0.025],     // 9 spine3
    [0.115, -1.14, 0.095],   // 10 left foot (ball of the foot)
    [-0.115, -1.14, 0.095],  // 11 right foot
    [0.0, 0.29, -0.012],     // 12 neck
    [0.076, 0.201, -0.012],  // 13 left collar
    [-0.076, 0.201, -0.012], // 14 right collar
    [0.0, 0.385, 0.035],     // 15 head
    [0.172, 0.236, -0.018],  // 16 left shoulder
    [-0.172, 0.236, -0.018], // 17 right shoulder
    [0.433, 0.216, -0.033],  // 18 left elbow
    [-0.433, 0.216, -0.033], // 19 right elbow
    [0.69, 0.222, -0.035],   // 20 left wrist
    [-0.69, 0.222, -0.035],  // 21 right wrist
    [0.772, 0.212, -0.04],   // 22 left hand (knuckles)
    [-0.772, 0.212, -0.04],  // 23 right hand
];

/// A generated body model and its extra regressors.
#[derive(Debug, Clone)]
pub struct SurrogateModel {
    /// The body model in SMPL's format: `V` = [`SURROGATE_NUM_VERTICES`], 10 betas, zero
    /// `posedirs`.
    pub data: SmplData,
    /// Halpe-26 keypoint regressor `[26, V]`: 0 nose, 1/2 left/right eye, 3/4 ears,
    /// 5/6 shoulders, 7/8 elbows, 9/10 wrists, 11/12 hips, 13/14 knees, 15/16 ankles, 17 head
    /// top, 18 neck, 19 hip centre, 20/21 big toes, 22/23 small toes, 24/25 heels (left first).
    pub halpe: JointRegressor,
    /// Human3.6M-17 joint regressor `[17, V]`: 0 pelvis, 1–3 right hip/knee/ankle, 4–6 left
    /// hip/knee/ankle, 7 spine, 8 thorax, 9 neck/nose, 10 head, 11–13 left
    /// shoulder/elbow/wrist, 14–16 right shoulder/elbow/wrist.
    pub h36m: JointRegressor,
}

/// Builds the surrogate (deterministic; same output on every call and machine).
///
/// Generation takes about 0.2 s in a release build (0.3 s at opt-level 1, 1.3 s at opt-level
/// 0), so the model is generated once per process and later calls return a clone of it (about
/// 15 ms, most of it copying the 30 MB of zero `posedirs`).
pub fn surrogate() -> SurrogateModel {
    static MODEL: OnceLock<SurrogateModel> = OnceLock::new();
    MODEL.get_or_init(build).clone()
}

/// Generates the surrogate from scratch (what [`surrogate`] caches).
fn build() -> SurrogateModel {
    let body = Body::new();
    let mesh = build_mesh(&body);
    let v = mesh.positions.len();
    let weights = skinning_weights(&body, &mesh);
    let skeleton = Skeleton::rest();
    let shapedirs = shape_directions(&skeleton, &mesh, &weights);

    let vertices = &mesh.positions;
    let mut j_regressor = vec![0.0; NUM_SMPL_JOINTS * v];
    for (j, target) in SURROGATE_REST_JOINTS.iter().enumerate() {
        write_row(&mut j_regressor[j * v..(j + 1) * v], &fit_interior(vertices, *target));
    }
    let halpe = landmark_regressor(&HALPE_LANDMARKS, &mesh);
    let h36m = landmark_regressor(&H36M_LANDMARKS, &mesh);

    let data = SmplData {
        v_template: vertices.iter().flatten().copied().collect(),
        shapedirs,
        posedirs: vec![0.0; v * 3 * NUM_POSE_BASIS],
        j_regressor,
        weights: weights.into_iter().flatten().collect(),
        parents: SMPL_PARENTS.to_vec(),
        faces: mesh.faces,
        num_vertices: v,
        num_betas: SURROGATE_NUM_BETAS,
    };
    SurrogateModel {
        data,
        halpe: JointRegressor { num_joints: HALPE_NUM_JOINTS, num_vertices: v, weights: halpe },
        h36m: JointRegressor { num_joints: H36M_NUM_JOINTS, num_vertices: v, weights: h36m },
    }
}

mod body;
mod polygonise;
mod regressors;
mod remesh;
mod shape_dirs;
#[cfg(test)]
mod tests;
mod vec3;
mod weights;

use body::*;
use polygonise::*;
use regressors::*;
use remesh::*;
use shape_dirs::*;
use vec3::*;
use weights::*;
