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

// ---------------------------------------------------------------------------------------------
// Small vector algebra on [f64; 3].

type V3 = [f64; 3];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn mul(a: V3, b: V3) -> V3 {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

fn dist(a: V3, b: V3) -> f64 {
    norm(sub(a, b))
}

/// `a + t (b − a)`.
fn lerp(a: V3, b: V3, t: f64) -> V3 {
    add(a, scale(sub(b, a), t))
}

/// Mirror through the sagittal plane (left ↔ right).
fn mirror(a: V3) -> V3 {
    [-a[0], a[1], a[2]]
}

/// Parameter of the point of segment `a→b` closest to `p`, clamped to `[0, 1]`.
fn segment_param(p: V3, a: V3, b: V3) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    if len2 <= 0.0 { 0.0 } else { (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0) }
}

/// The joint on the other side of the body (identity for joints on the midline).
fn mirror_joint(j: usize) -> usize {
    match j {
        1 | 4 | 7 | 10 | 13 | 16 | 18 | 20 | 22 => j + 1,
        2 | 5 | 8 | 11 | 14 | 17 | 19 | 21 | 23 => j - 1,
        _ => j,
    }
}

/// Solves the symmetric 3×3 system `m x = b` by Cramer's rule; `None` when (nearly) singular.
fn solve3(m: [V3; 3], b: V3) -> Option<V3> {
    let det = dot(m[0], cross(m[1], m[2]));
    let scale_ref = norm(m[0]) * norm(m[1]) * norm(m[2]);
    // Also rejects a NaN determinant.
    if det.is_nan() || det.abs() <= 1e-14 * scale_ref {
        return None;
    }
    // Columns equal rows for a symmetric matrix, so replacing row k replaces column k.
    let x0 = dot(b, cross(m[1], m[2])) / det;
    let x1 = dot(m[0], cross(b, m[2])) / det;
    let x2 = dot(m[0], cross(m[1], b)) / det;
    Some([x0, x1, x2])
}

// ---------------------------------------------------------------------------------------------
// The implicit body.

/// Field value outside every part's influence box (the field is clamped to at most this).
const FAR: f64 = 0.035;

/// Distance from the zero set (metres) at which a projected point is considered on it.
const PROJECTION_TOLERANCE: f64 = 1e-8;

/// Geometry of one body part.
#[derive(Debug, Clone, Copy)]
enum Shape {
    /// Union of spheres whose centre runs from `a` to `b` and radius from `ra` to `rb`.
    Capsule { a: V3, b: V3, ra: f64, rb: f64 },
    /// Axis-aligned ellipsoid with centre `c` and semi-axes `r`.
    Ellipsoid { c: V3, r: V3 },
}

impl Shape {
    /// Approximate signed distance (negative inside, about unit gradient near the surface).
    fn distance(&self, p: V3) -> f64 {
        match *self {
            Shape::Capsule { a, b, ra, rb } => {
                let t = segment_param(p, a, b);
                dist(p, lerp(a, b, t)) - (ra + t * (rb - ra))
            }
            Shape::Ellipsoid { c, r } => {
                // Quílez's bound: k0 (k0 − 1) / k1 is exact on the surface and close nearby.
                let q = sub(p, c);
                let k0 = norm([q[0] / r[0], q[1] / r[1], q[2] / r[2]]);
                let k1 = norm([q[0] / (r[0] * r[0]), q[1] / (r[1] * r[1]), q[2] / (r[2] * r[2])]);
                if k1 <= 1e-12 { -r[0].min(r[1]).min(r[2]) } else { k0 * (k0 - 1.0) / k1 }
            }
        }
    }

    /// Axis-aligned bounding box of the solid.
    fn bounds(&self) -> (V3, V3) {
        match *self {
            Shape::Capsule { a, b, ra, rb } => {
                let lo = [0, 1, 2].map(|k| (a[k] - ra).min(b[k] - rb));
                let hi = [0, 1, 2].map(|k| (a[k] + ra).max(b[k] + rb));
                (lo, hi)
            }
            Shape::Ellipsoid { c, r } => (sub(c, r), add(c, r)),
        }
    }

    fn mirrored(&self) -> Shape {
        match *self {
            Shape::Capsule { a, b, ra, rb } => {
                Shape::Capsule { a: mirror(a), b: mirror(b), ra, rb }
            }
            Shape::Ellipsoid { c, r } => Shape::Ellipsoid { c: mirror(c), r },
        }
    }
}

/// One body part: its shape, how softly it merges into the parts before it, and which joint
/// moves it.
#[derive(Debug, Clone, Copy)]
struct Part {
    shape: Shape,
    /// Smooth-min radius of the blend with the union of the previous parts (metres).
    blend: f64,
    /// Joint that owns (skins) this part's surface.
    joint: usize,
    /// Optional split of the part between two joints: points beyond `at` along `axis` (beyond
    /// meaning `> at` for `at ≥ 0`, `< at` for `at < 0`) belong to `joint` instead.
    split: Option<(usize, f64, usize)>,
    /// Relative mesh density wanted on this part (1 = body average).
    density: f64,
    /// Influence box: outside it the part cannot change the field.
    lo: V3,
    hi: V3,
}

impl Part {
    fn new(shape: Shape, blend: f64, joint: usize) -> Self {
        let (lo, hi) = shape.bounds();
        // Outside this margin the part's distance exceeds FAR + blend, so the smooth minimum
        // with the accumulated field (≤ FAR) is unaffected: skipping it is exact.
        let m = FAR + blend + 0.005;
        Part {
            shape,
            blend,
            joint,
            split: None,
            density: 1.0,
            lo: lo.map(|x| x - m),
            hi: hi.map(|x| x + m),
        }
    }

    fn split(mut self, axis: usize, at: f64, joint: usize) -> Self {
        self.split = Some((axis, at, joint));
        self
    }

    fn density(mut self, density: f64) -> Self {
        self.density = density;
        self
    }

    fn mirrored(&self) -> Part {
        let split = self
            .split
            .map(|(axis, at, j)| (axis, if axis == 0 { -at } else { at }, mirror_joint(j)));
        Part {
            split,
            joint: mirror_joint(self.joint),
            ..Part::new(self.shape.mirrored(), self.blend, 0)
        }
        .density(self.density)
    }

    fn contains_box(&self, p: V3) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] && p[k] <= self.hi[k])
    }

    /// Joint owning point `p` of this part.
    fn owner(&self, p: V3) -> usize {
        match self.split {
            Some((axis, at, j)) if (at >= 0.0 && p[axis] > at) || (at < 0.0 && p[axis] < at) => j,
            _ => self.joint,
        }
    }
}

/// Polynomial smooth minimum (C¹): equals `min(a, b)` when they differ by more than `k`.
fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// The implicit body: negative inside, positive outside, zero on the skin.
#[derive(Debug, Clone)]
struct Body {
    parts: Vec<Part>,
}

impl Body {
    /// The designed body, about 1.70 m, built around [`SURROGATE_REST_JOINTS`].
    fn new() -> Self {
        use Shape::{Capsule, Ellipsoid};
        let cap = |a: V3, b: V3, ra: f64, rb: f64| Capsule { a, b, ra, rb };
        let ell = |c: V3, r: V3| Ellipsoid { c, r };
        // `Part::new(shape, blend radius, owning joint)`; metres. Midline parts first, in
        // blending order (each blends with the union of those before it).
        let mut parts = vec![
            // Hips, lower belly, upper belly, chest: a stack of ellipsoids, narrower at the
            // waist.
            Part::new(ell([0.0, -0.245, 0.0], [0.168, 0.12, 0.115]), 0.04, 0),
            Part::new(ell([0.0, -0.095, 0.005], [0.143, 0.13, 0.105]), 0.05, 3),
            Part::new(ell([0.0, 0.035, 0.005], [0.143, 0.12, 0.106]), 0.05, 6),
            Part::new(ell([0.0, 0.15, 0.008], [0.165, 0.13, 0.115]), 0.05, 9),
            // Neck.
            Part::new(cap([0.0, 0.255, -0.015], [0.0, 0.39, 0.0], 0.058, 0.052), 0.03, 12),
            // Skull, jaw and nose, meshed more finely than the body.
            Part::new(ell([0.0, 0.43, 0.015], [0.078, 0.11, 0.097]), 0.03, 15).density(1.5),
            Part::new(ell([0.0, 0.355, 0.04], [0.055, 0.042, 0.06]), 0.02, 15).density(1.5),
            Part::new(ell([0.0, 0.405, 0.104], [0.014, 0.024, 0.022]), 0.012, 15).density(1.5),
        ];
        // Left-side parts; the right side is their mirror image.
        let left = [
            // Shoulder girdle, from the neck base to the shoulder.
            Part::new(cap([0.03, 0.232, -0.025], [0.16, 0.236, -0.022], 0.062, 0.054), 0.04, 13),
            // Upper arm and biceps.
            Part::new(cap([0.172, 0.236, -0.018], [0.433, 0.216, -0.033], 0.051, 0.037), 0.03, 16),
            Part::new(ell([0.29, 0.228, -0.025], [0.11, 0.047, 0.046]), 0.02, 16),
            // Forearm and its muscle bulge near the elbow.
            Part::new(cap([0.433, 0.216, -0.033], [0.69, 0.222, -0.035], 0.037, 0.027), 0.02, 18),
            Part::new(ell([0.51, 0.219, -0.034], [0.10, 0.04, 0.043]), 0.02, 18),
            // Hand, palm down: a flat mitten; past the knuckles it is the fingers (joint 22).
            Part::new(ell([0.775, 0.214, -0.035], [0.096, 0.025, 0.047]), 0.02, 20)
                .split(0, 0.772, 22)
                .density(1.4),
            // Buttock.
            Part::new(ell([0.075, -0.3, -0.045], [0.085, 0.085, 0.08]), 0.03, 0),
            // Thigh, shin and calf.
            Part::new(cap([0.085, -0.33, 0.01], [0.104, -0.69, 0.015], 0.088, 0.055), 0.035, 1),
            Part::new(cap([0.104, -0.69, 0.015], [0.087, -1.085, -0.03], 0.052, 0.033), 0.03, 4),
            Part::new(ell([0.1, -0.82, -0.02], [0.052, 0.13, 0.057]), 0.03, 4),
            // Foot (toes past the ball of the foot belong to joint 10) and heel.
            Part::new(ell([0.102, -1.122, 0.045], [0.048, 0.043, 0.13]), 0.03, 7)
                .split(2, 0.09, 10)
                .density(1.3),
            Part::new(ell([0.09, -1.125, -0.045], [0.038, 0.04, 0.04]), 0.03, 7).density(1.3),
        ];
        for p in left {
            parts.push(p);
            parts.push(p.mirrored());
        }
        Body { parts }
    }

    /// The field at `p`, clamped to at most [`FAR`].
    fn field(&self, p: V3) -> f64 {
        let mut acc = FAR;
        for part in &self.parts {
            if part.contains_box(p) {
                acc = smin(acc, part.shape.distance(p), part.blend);
            }
        }
        acc
    }

    /// Central-difference gradient of the field.
    fn gradient(&self, p: V3) -> V3 {
        const H: f64 = 1e-5;
        [0, 1, 2].map(|k| {
            let (mut lo, mut hi) = (p, p);
            lo[k] -= H;
            hi[k] += H;
            (self.field(hi) - self.field(lo)) / (2.0 * H)
        })
    }

    /// Projects `p` onto the zero set: Newton steps along the gradient at `p` (the gradient is
    /// evaluated once; points start within a few millimetres of the surface, where it barely
    /// changes, so this converges to well under a micrometre in two or three steps).
    fn project(&self, mut p: V3) -> V3 {
        let mut f = self.field(p);
        if f.abs() < PROJECTION_TOLERANCE {
            return p;
        }
        let g = self.gradient(p);
        let g2 = dot(g, g);
        if g2 < 1e-6 {
            return p;
        }
        for _ in 0..8 {
            p = sub(p, scale(g, f / g2));
            f = self.field(p);
            if f.abs() < PROJECTION_TOLERANCE {
                break;
            }
        }
        p
    }

    /// The part whose own surface is nearest to `p` (the part `p` lies on).
    fn part_at(&self, p: V3) -> &Part {
        let mut best = &self.parts[0];
        let mut best_d = f64::INFINITY;
        for part in &self.parts {
            let d = part.shape.distance(p);
            if d < best_d {
                best_d = d;
                best = part;
            }
        }
        best
    }

    /// Bounding box of all parts.
    fn bounds(&self) -> (V3, V3) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for part in &self.parts {
            let (l, h) = part.shape.bounds();
            for k in 0..3 {
                lo[k] = lo[k].min(l[k]);
                hi[k] = hi[k].max(h[k]);
            }
        }
        (lo, hi)
    }
}

// ---------------------------------------------------------------------------------------------
// Polygonisation: marching tetrahedra.

/// Grid spacing of the polygonisation (metres); fine enough for the thinnest parts (hands,
/// toes: ≥ 4 cm thick) to come out in one piece.
const GRID_STEP: f64 = 0.016;

/// A triangle mesh with positions as points.
#[derive(Debug, Clone)]
struct Mesh {
    positions: Vec<V3>,
    faces: Vec<[u32; 3]>,
}

/// Vertex orders of a tetrahedron that keep its orientation (even permutations) and put the
/// vertex `i` first; used when one vertex is alone on its side of the surface.
const LONE_FIRST: [[usize; 4]; 4] = [[0, 1, 2, 3], [1, 0, 3, 2], [2, 0, 1, 3], [3, 0, 2, 1]];

/// Even permutations putting a pair of vertices first, for the pairs {0,1}, {0,2}, {0,3},
/// {1,2}, {1,3}, {2,3} in that order; used when two vertices are on each side.
const PAIR_FIRST: [[usize; 4]; 6] =
    [[0, 1, 2, 3], [0, 2, 3, 1], [0, 3, 1, 2], [1, 2, 0, 3], [1, 3, 2, 0], [2, 3, 0, 1]];

/// Marching tetrahedra of the body's zero set on a grid of spacing `h`.
///
/// Each cube is split into the six Kuhn tetrahedra around its main diagonal — the same split
/// in every cube, so neighbouring cubes agree on their shared faces — and each surface vertex
/// lives on a grid edge and is shared by every tetrahedron around that edge. The output is
/// therefore closed. Triangles are oriented combinatorially (from the orientation of their
/// tetrahedron, never from a possibly degenerate geometric normal) with outward normals.
fn marching_tetrahedra(body: &Body, h: f64) -> Mesh {
    let (lo, hi) = body.bounds();
    let origin = lo.map(|x| x - 2.0 * h);
    let n = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / h).ceil() as usize + 5);
    let index = |i: usize, j: usize, k: usize| i + n[0] * (j + n[1] * k);
    let point = |g: usize| {
        let (i, j, k) = (g % n[0], (g / n[0]) % n[1], g / (n[0] * n[1]));
        [origin[0] + i as f64 * h, origin[1] + j as f64 * h, origin[2] + k as f64 * h]
    };
    // The same fold as `Body::field`, parts outermost: each part visits only the grid points
    // inside its influence box, and every point still sees the parts in the same order, so the
    // values are bit-identical to `field` at a fraction of the cost.
    let mut values = vec![FAR; n[0] * n[1] * n[2]];
    for part in &body.parts {
        let first = [0, 1, 2].map(|k| ((part.lo[k] - origin[k]) / h).ceil().max(0.0) as usize);
        let last =
            [0, 1, 2].map(|k| (((part.hi[k] - origin[k]) / h).floor() as usize).min(n[k] - 1));
        for k in first[2]..=last[2] {
            for j in first[1]..=last[1] {
                for i in first[0]..=last[0] {
                    let g = index(i, j, k);
                    let p = point(g);
                    if part.contains_box(p) {
                        values[g] = smin(values[g], part.shape.distance(p), part.blend);
                    }
                }
            }
        }
    }

    // Corner offsets of a cube and the six Kuhn tetrahedra (one per axis permutation), the odd
    // permutations with two vertices swapped so every tetrahedron is positively oriented.
    let corner = |c: [usize; 3]| c[0] + n[0] * (c[1] + n[1] * c[2]);
    let tets: Vec<[usize; 4]> = [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]]
        .iter()
        .enumerate()
        .map(|(s, perm)| {
            let mut c = [0usize; 3];
            let mut t = [corner(c), 0, 0, 0];
            for (m, &axis) in perm.iter().enumerate() {
                c[axis] = 1;
                t[m + 1] = corner(c);
            }
            if s >= 3 {
                t.swap(1, 2);
            }
            t
        })
        .collect();

    let mut positions: Vec<V3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut edge_vertex: HashMap<u64, u32> = HashMap::new();
    // Vertex on grid edge (a, b), a inside and b outside; created once per edge.
    let mut vertex_on = |a: usize, b: usize, positions: &mut Vec<V3>| -> u32 {
        let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
        *edge_vertex.entry(key).or_insert_with(|| {
            let (fa, fb) = (values[a], values[b]);
            // Keep the vertex strictly inside the edge so no two vertices coincide.
            let t = (fa / (fa - fb)).clamp(1e-3, 1.0 - 1e-3);
            positions.push(lerp(point(a), point(b), t));
            (positions.len() - 1) as u32
        })
    };

    for k in 0..n[2] - 1 {
        for j in 0..n[1] - 1 {
            for i in 0..n[0] - 1 {
                let base = index(i, j, k);
                let inside = |g: usize| values[g] < 0.0;
                let cube = [0, 1, n[0], n[0] + 1].map(|o| [base + o, base + o + n[0] * n[1]]);
                let count = cube.iter().flatten().filter(|&&g| inside(g)).count();
                if count == 0 || count == 8 {
                    continue;
                }
                for tet in &tets {
                    let g = tet.map(|o| base + o);
                    let ins = g.map(inside);
                    let n_in = ins.iter().filter(|&&x| x).count();
                    match n_in {
                        1 | 3 => {
                            // The vertex alone on its side comes first.
                            let lone = (0..4).find(|&m| ins[m] == (n_in == 1)).unwrap_or(0);
                            let [a, b, c, d] = LONE_FIRST[lone].map(|m| g[m]);
                            let tri = if n_in == 1 {
                                // Inside vertex alone: the triangle faces away from it.
                                let e = [(a, b), (a, c), (a, d)];
                                e.map(|(x, y)| vertex_on(x, y, &mut positions))
                            } else {
                                // Outside vertex alone: the triangle faces towards it.
                                let e = [(b, a), (d, a), (c, a)];
                                e.map(|(x, y)| vertex_on(x, y, &mut positions))
                            };
                            faces.push(tri);
                        }
                        2 => {
                            let pair = match (ins[0], ins[1], ins[2]) {
                                (true, true, _) => 0,
                                (true, false, true) => 1,
                                (true, false, false) => 2,
                                (false, true, true) => 3,
                                (false, true, false) => 4,
                                _ => 5,
                            };
                            let [a, b, c, d] = PAIR_FIRST[pair].map(|m| g[m]);
                            // Quad around the tetrahedron's middle, in outward order.
                            let q = [(a, c), (a, d), (b, d), (b, c)]
                                .map(|(x, y)| vertex_on(x, y, &mut positions));
                            let pq = q.map(|i| positions[i as usize]);
                            if dist(pq[0], pq[2]) <= dist(pq[1], pq[3]) {
                                faces.push([q[0], q[1], q[2]]);
                                faces.push([q[0], q[2], q[3]]);
                            } else {
                                faces.push([q[0], q[1], q[3]]);
                                faces.push([q[1], q[2], q[3]]);
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    Mesh { positions, faces }
}

// ---------------------------------------------------------------------------------------------
// Remeshing: decimation, edge flips, tangential smoothing.

/// Largest vertex valence a collapse may create (keeps triangles from becoming slivers).
const MAX_VALENCE: usize = 10;

/// An edge-collapse candidate. Ordered so the max-heap pops the smallest cost first; ties are
/// broken by the vertex ids, so the order is total and the result deterministic.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    cost: f64,
    a: u32,
    b: u32,
    stamp_a: u32,
    stamp_b: u32,
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Candidate {}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        other.cost.total_cmp(&self.cost).then((other.a, other.b).cmp(&(self.a, self.b)))
    }
}

/// A mutable triangle mesh with vertex → face adjacency, for local remeshing operations that
/// keep it a closed, consistently wound 2-manifold.
#[derive(Debug)]
struct Remesher {
    pos: Vec<V3>,
    /// Wanted relative edge length at each vertex (1 / part density).
    size: Vec<f64>,
    faces: Vec<[u32; 3]>,
    face_alive: Vec<bool>,
    /// Faces around each vertex (alive ones only); on a closed manifold its length is also
    /// the vertex's valence.
    vf: Vec<Vec<u32>>,
    alive: Vec<bool>,
    /// Bumped whenever a vertex moves, to recognise stale queue entries.
    stamp: Vec<u32>,
    alive_count: usize,
    /// Reused neighbour buffers (the remesher's hot loops would otherwise allocate).
    scratch: [Vec<u32>; 2],
}

impl Remesher {
    fn new(mesh: Mesh, size: Vec<f64>) -> Self {
        let n = mesh.positions.len();
        let mut vf = vec![Vec::new(); n];
        for (f, face) in mesh.faces.iter().enumerate() {
            for &v in face {
                vf[v as usize].push(f as u32);
            }
        }
        Remesher {
            pos: mesh.positions,
            size,
            face_alive: vec![true; mesh.faces.len()],
            faces: mesh.faces,
            vf,
            alive: vec![true; n],
            stamp: vec![0; n],
            alive_count: n,
            scratch: [Vec::new(), Vec::new()],
        }
    }

    /// Sorted neighbours of `v`, written into `out`.
    fn neighbours_into(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        for &f in &self.vf[v as usize] {
            out.extend(self.faces[f as usize].iter().filter(|&&x| x != v));
        }
        out.sort_unstable();
        out.dedup();
    }

    fn adjacent(&self, a: u32, b: u32) -> bool {
        self.vf[a as usize].iter().any(|&f| self.faces[f as usize].contains(&b))
    }

    /// The two faces of edge `(a, b)`: first the one traversing it `a → b`, then `b → a`.
    fn edge_faces(&self, a: u32, b: u32) -> Option<(u32, u32)> {
        let (mut forward, mut backward) = (None, None);
        for &f in &self.vf[a as usize] {
            let face = self.faces[f as usize];
            for k in 0..3 {
                if face[k] == a && face[(k + 1) % 3] == b {
                    forward = Some(f);
                } else if face[k] == b && face[(k + 1) % 3] == a {
                    backward = Some(f);
                }
            }
        }
        forward.zip(backward)
    }

    /// The vertex of face `f` that is neither `a` nor `b`.
    fn third(&self, f: u32, a: u32, b: u32) -> u32 {
        self.faces[f as usize].into_iter().find(|&x| x != a && x != b).unwrap_or(a)
    }

    fn face_normal(&self, face: [u32; 3]) -> V3 {
        let [p, q, r] = face.map(|i| self.pos[i as usize]);
        cross(sub(q, p), sub(r, p))
    }

    fn candidate(&self, a: u32, b: u32) -> Candidate {
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let size = 0.5 * (self.size[a as usize] + self.size[b as usize]);
        let (a, b) = (a.min(b), a.max(b));
        Candidate {
            cost: dist(pa, pb) / size,
            a,
            b,
            stamp_a: self.stamp[a as usize],
            stamp_b: self.stamp[b as usize],
        }
    }

    /// Collapses edge `(a, b)` into its midpoint if that keeps the mesh a well-shaped closed
    /// 2-manifold; returns whether it did.
    fn try_collapse(&mut self, a: u32, b: u32) -> bool {
        let [mut na, mut nb] = std::mem::take(&mut self.scratch);
        self.neighbours_into(a, &mut na);
        self.neighbours_into(b, &mut nb);
        let ok = self.collapse_allowed(a, b, &na, &nb);
        self.scratch = [na, nb];
        match ok {
            Some((p, fab)) => {
                self.commit_collapse(a, b, p, fab);
                true
            }
            None => false,
        }
    }

    /// The merged position and the two faces to delete, if collapsing `(a, b)` is allowed.
    fn collapse_allowed(&self, a: u32, b: u32, na: &[u32], nb: &[u32]) -> Option<(V3, [u32; 2])> {
        let (f1, f2) = self.edge_faces(a, b)?;
        let (c, d) = (self.third(f1, a, b), self.third(f2, a, b));
        // Link condition: the only common neighbours are the two opposite vertices; otherwise
        // the collapse would glue two sheets together (a non-manifold edge).
        let mut common = na.iter().filter(|x| nb.binary_search(x).is_ok());
        let cd = (c.min(d), c.max(d));
        if c == d
            || (common.next(), common.next(), common.next()) != (Some(&cd.0), Some(&cd.1), None)
        {
            return None;
        }
        // The opposite vertices each lose one neighbour; at valence 3 they would end up on a
        // doubled (degenerate) triangle.
        if self.vf[c as usize].len() < 4 || self.vf[d as usize].len() < 4 {
            return None;
        }
        let valence = na.len() + nb.len() - 4;
        if !(3..=MAX_VALENCE).contains(&valence) {
            return None;
        }
        let p = lerp(self.pos[a as usize], self.pos[b as usize], 0.5);
        let around = || self.vf[a as usize].iter().chain(&self.vf[b as usize]).copied();
        // Reference orientation of the neighbourhood: the area-weighted normal of the faces
        // around the edge (robust to individual degenerate faces, which weigh nothing).
        let reference =
            around().fold([0.0; 3], |n, f| add(n, self.face_normal(self.faces[f as usize])));
        let ref_len = norm(reference);
        for f in around().filter(|&f| f != f1 && f != f2) {
            let old = self.faces[f as usize];
            let tri = old.map(|i| if i == a || i == b { p } else { self.pos[i as usize] });
            let n_new = cross(sub(tri[1], tri[0]), sub(tri[2], tri[0]));
            let len_new = norm(n_new);
            // No sliver, no fold against the neighbourhood, no flipped face.
            if len_new < 1e-12
                || dot(n_new, reference) < 0.3 * len_new * ref_len
                || dot(n_new, self.face_normal(old)) < 0.0
            {
                return None;
            }
        }
        Some((p, [f1, f2]))
    }

    fn commit_collapse(&mut self, a: u32, b: u32, p: V3, fab: [u32; 2]) {
        for f in fab {
            self.face_alive[f as usize] = false;
            for v in self.faces[f as usize] {
                self.vf[v as usize].retain(|&g| g != f);
            }
        }
        let moved = std::mem::take(&mut self.vf[b as usize]);
        for &f in &moved {
            for x in self.faces[f as usize].iter_mut() {
                if *x == b {
                    *x = a;
                }
            }
        }
        self.vf[a as usize].extend(moved);
        self.alive[b as usize] = false;
        self.alive_count -= 1;
        self.pos[a as usize] = p;
        self.size[a as usize] = 0.5 * (self.size[a as usize] + self.size[b as usize]);
        self.stamp[a as usize] += 1;
    }

    /// Collapses the shortest (size-weighted) edges until `target` vertices remain or no
    /// collapse is allowed any more.
    fn decimate(&mut self, target: usize) {
        let mut nbrs = Vec::new();
        loop {
            let before = self.alive_count;
            let mut edges = Vec::new();
            for (f, face) in self.faces.iter().enumerate() {
                if !self.face_alive[f] {
                    continue;
                }
                for k in 0..3 {
                    let (a, b) = (face[k], face[(k + 1) % 3]);
                    // Each edge is in two faces, once in each direction: queue it once.
                    if a < b {
                        edges.push(self.candidate(a, b));
                    }
                }
            }
            let mut heap = BinaryHeap::from(edges);
            while self.alive_count > target {
                let Some(c) = heap.pop() else { break };
                let (a, b) = (c.a as usize, c.b as usize);
                if !self.alive[a]
                    || !self.alive[b]
                    || self.stamp[a] != c.stamp_a
                    || self.stamp[b] != c.stamp_b
                {
                    continue;
                }
                if self.try_collapse(c.a, c.b) {
                    self.neighbours_into(c.a, &mut nbrs);
                    for &n in &nbrs {
                        heap.push(self.candidate(c.a, n));
                    }
                }
            }
            // A refused collapse is dropped from the queue; once the neighbourhood has changed
            // it may be allowed, so rescan until the target or a pass without progress.
            if self.alive_count <= target || self.alive_count == before {
                break;
            }
        }
    }

    /// Flips edges where that brings the four vertices' valences closer to 6 (regular
    /// triangulations have well-shaped triangles), only between nearly coplanar faces.
    /// Returns the number of flips.
    fn flip_pass(&mut self) -> usize {
        let mut flips = 0;
        for f in 0..self.faces.len() {
            if !self.face_alive[f] {
                continue;
            }
            for k in 0..3 {
                let face = self.faces[f];
                let (a, b) = (face[k], face[(k + 1) % 3]);
                let Some((f1, f2)) = self.edge_faces(a, b) else { continue };
                let (c, d) = (self.third(f1, a, b), self.third(f2, a, b));
                if c == d || self.adjacent(c, d) {
                    continue;
                }
                let [va, vb, vc, vd] = [a, b, c, d].map(|v| self.vf[v as usize].len() as i64);
                if va <= 3 || vb <= 3 {
                    continue;
                }
                let dev = |x: i64| (x - 6).abs();
                let before = dev(va) + dev(vb) + dev(vc) + dev(vd);
                let after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
                if after >= before {
                    continue;
                }
                // Quad a → d → b → c: replace diagonal a–b by d–c.
                let (n1, n2) = (self.face_normal([a, b, c]), self.face_normal([b, a, d]));
                let (m1, m2) = (self.face_normal([a, d, c]), self.face_normal([d, b, c]));
                let sum = add(n1, n2);
                let coplanar = dot(n1, n2) > 0.9 * norm(n1) * norm(n2);
                let unfolded = dot(m1, sum) > 0.0
                    && dot(m2, sum) > 0.0
                    && dot(m1, m2) > 0.8 * norm(m1) * norm(m2)
                    && norm(m1) > 1e-12
                    && norm(m2) > 1e-12;
                if !(coplanar && unfolded) {
                    continue;
                }
                self.faces[f1 as usize] = [a, d, c];
                self.faces[f2 as usize] = [d, b, c];
                self.vf[a as usize].retain(|&g| g != f2);
                self.vf[b as usize].retain(|&g| g != f1);
                self.vf[c as usize].push(f2);
                self.vf[d as usize].push(f1);
                flips += 1;
            }
        }
        flips
    }

    /// The alive part as a compact mesh (vertices keep their relative order).
    fn into_mesh(self) -> Mesh {
        let mut remap = vec![u32::MAX; self.pos.len()];
        let mut positions = Vec::with_capacity(self.alive_count);
        for (v, p) in self.pos.iter().enumerate() {
            if self.alive[v] {
                remap[v] = positions.len() as u32;
                positions.push(*p);
            }
        }
        let faces = self
            .faces
            .iter()
            .zip(&self.face_alive)
            .filter(|(_, alive)| **alive)
            .map(|(f, _)| f.map(|i| remap[i as usize]))
            .collect();
        Mesh { positions, faces }
    }
}

/// Jacobi steps of tangential Laplacian smoothing, each vertex re-projected onto the implicit
/// surface: evens out the sampling without changing the shape (or the connectivity).
fn smooth(mesh: &mut Mesh, body: &Body, steps: usize, lambda: f64) {
    let nbrs = vertex_neighbours(mesh);
    let mut vf = vec![Vec::new(); mesh.positions.len()];
    for (f, face) in mesh.faces.iter().enumerate() {
        for &v in face {
            vf[v as usize].push(f);
        }
    }
    for _ in 0..steps {
        let pos = &mesh.positions;
        let next: Vec<V3> = (0..pos.len())
            .map(|v| {
                let p = pos[v];
                let sum = nbrs[v].iter().fold([0.0; 3], |s, &n| add(s, pos[n as usize]));
                let mut delta = sub(scale(sum, 1.0 / nbrs[v].len() as f64), p);
                let normal = vf[v].iter().fold([0.0; 3], |s, &f| {
                    let [a, b, c] = mesh.faces[f].map(|i| pos[i as usize]);
                    add(s, cross(sub(b, a), sub(c, a)))
                });
                let n2 = dot(normal, normal);
                if n2 > 0.0 {
                    delta = sub(delta, scale(normal, dot(delta, normal) / n2));
                }
                body.project(add(p, scale(delta, lambda)))
            })
            .collect();
        mesh.positions = next;
    }
}

/// Polygonises and remeshes the body to [`SURROGATE_NUM_VERTICES`] vertices.
fn build_mesh(body: &Body) -> Mesh {
    let raw = marching_tetrahedra(body, GRID_STEP);
    let size = raw.positions.iter().map(|&p| 1.0 / body.part_at(p).density).collect();
    let mut r = Remesher::new(raw, size);
    r.decimate(SURROGATE_NUM_VERTICES);
    for _ in 0..4 {
        if r.flip_pass() == 0 {
            break;
        }
    }
    let mut mesh = r.into_mesh();
    smooth(&mut mesh, body, 4, 0.5);
    mesh
}

/// Sorted neighbour lists of a mesh's vertices.
fn vertex_neighbours(mesh: &Mesh) -> Vec<Vec<u32>> {
    let mut nbrs = vec![Vec::new(); mesh.positions.len()];
    for &[a, b, c] in &mesh.faces {
        for (x, y) in [(a, b), (b, c), (c, a)] {
            nbrs[x as usize].push(y);
            nbrs[y as usize].push(x);
        }
    }
    for n in &mut nbrs {
        n.sort_unstable();
        n.dedup();
    }
    nbrs
}

// ---------------------------------------------------------------------------------------------
// Skinning weights.

/// Diffusion steps spreading the per-part weights across joints (each step averages a vertex
/// with its neighbours; with ~2 cm edges the blend zones come out a few centimetres wide).
const SKIN_DIFFUSION_STEPS: usize = 10;

/// Weights below this are dropped (then rows are renormalised), keeping the weights sparse.
const SKIN_PRUNE: f64 = 1e-3;

/// `[V][24]` linear-blend-skinning weights: one-hot on the joint owning each vertex's body
/// part, diffused along the surface, pruned and renormalised (rows sum to 1, all ≥ 0).
fn skinning_weights(body: &Body, mesh: &Mesh) -> Vec<[f64; NUM_SMPL_JOINTS]> {
    let mut w: Vec<[f64; NUM_SMPL_JOINTS]> = mesh
        .positions
        .iter()
        .map(|&p| {
            let mut row = [0.0; NUM_SMPL_JOINTS];
            row[body.part_at(p).owner(p)] = 1.0;
            row
        })
        .collect();
    // Diffusing along mesh edges (not through space) keeps weights from leaking between
    // parts that are close but not connected, like the inner thighs or the arm and the torso.
    let nbrs = vertex_neighbours(mesh);
    for _ in 0..SKIN_DIFFUSION_STEPS {
        let prev = w.clone();
        for (v, row) in w.iter_mut().enumerate() {
            let mut mean = [0.0; NUM_SMPL_JOINTS];
            for &n in &nbrs[v] {
                for (m, x) in mean.iter_mut().zip(&prev[n as usize]) {
                    *m += x;
                }
            }
            let k = 1.0 / nbrs[v].len() as f64;
            for (r, (p, m)) in row.iter_mut().zip(prev[v].iter().zip(&mean)) {
                *r = 0.5 * p + 0.5 * k * m;
            }
        }
    }
    for row in &mut w {
        for x in row.iter_mut() {
            if *x < SKIN_PRUNE {
                *x = 0.0;
            }
        }
        let sum: f64 = row.iter().sum();
        for x in row.iter_mut() {
            *x /= sum;
        }
    }
    w
}

// ---------------------------------------------------------------------------------------------
// Shape directions.

/// The points that define the body's proportions: the 24 joints plus the ends of the terminal
/// bones.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Skeleton {
    joints: [V3; NUM_SMPL_JOINTS],
    head_top: V3,
    /// Left, right.
    fingertip: [V3; 2],
    /// Left, right.
    toe: [V3; 2],
}

impl Skeleton {
    fn rest() -> Self {
        Skeleton {
            joints: SURROGATE_REST_JOINTS,
            head_top: [0.0, 0.54, 0.015],
            fingertip: [[0.87, 0.214, -0.035], [-0.87, 0.214, -0.035]],
            toe: [[0.115, -1.14, 0.175], [-0.115, -1.14, 0.175]],
        }
    }

    fn map(&self, f: impl Fn(V3) -> V3) -> Self {
        Skeleton {
            joints: self.joints.map(&f),
            head_top: f(self.head_top),
            fingertip: self.fingertip.map(&f),
            toe: self.toe.map(&f),
        }
    }

    /// The bone segment joint `j` moves: from the joint to its child (or the end of a terminal
    /// bone); for the pelvis, the segment between the hip joints.
    fn segment(&self, j: usize) -> (V3, V3) {
        let end = match j {
            0 => return (self.joints[2], self.joints[1]),
            10 | 11 => self.toe[j - 10],
            15 => self.head_top,
            22 | 23 => self.fingertip[j - 22],
            9 => self.joints[12],
            12 => self.joints[15],
            _ => {
                // Every other joint has exactly one child in SMPL's tree.
                let child = (j + 1..NUM_SMPL_JOINTS).find(|&c| SMPL_PARENTS[c] == j as i64);
                self.joints[child.unwrap_or(j)]
            }
        };
        (self.joints[j], end)
    }

    /// Moves the joints `ids` by `delta`.
    fn translate(&mut self, ids: &[usize], delta: V3) {
        for &j in ids {
            self.joints[j] = add(self.joints[j], delta);
        }
    }
}

/// Per-joint girth growth per unit β (relative cross-section growth of the part it moves).
const GIRTH: [f64; NUM_SMPL_JOINTS] = [
    0.12, 0.12, 0.12, 0.12, 0.10, 0.10, 0.12, 0.04, 0.04, 0.11, 0.03, 0.03, 0.08, 0.10, 0.10, 0.02,
    0.12, 0.12, 0.09, 0.09, 0.04, 0.04, 0.03, 0.03,
];

/// Torso joints, whose segments are vertical (pelvis: horizontal): girth grows them in x and z
/// only, so inflating the torso does not also stretch it.
const TORSO: [usize; 4] = [0, 3, 6, 9];

/// The skeleton and per-joint growth of the radial offsets (componentwise, relative) of shape
/// direction `k` at β = 1.
fn edit(k: usize, rest: &Skeleton, sole: V3) -> (Skeleton, [V3; NUM_SMPL_JOINTS]) {
    let mut s = *rest;
    let mut growth = [[0.0; 3]; NUM_SMPL_JOINTS];
    // Left and right limb chains: (root, middle, end, hand/foot joint, side index).
    let legs = [(1, 4, 7, 10, 0), (2, 5, 8, 11, 1)];
    let arms = [(16, 18, 20, 22, 0), (17, 19, 21, 23, 1)];
    match k {
        0 => {
            s = rest.map(|p| add(sole, scale(sub(p, sole), 1.04)));
            growth = [[0.04; 3]; NUM_SMPL_JOINTS];
        }
        1 => {
            for (j, g) in growth.iter_mut().enumerate() {
                *g = if TORSO.contains(&j) { [GIRTH[j], 0.0, GIRTH[j]] } else { [GIRTH[j]; 3] };
            }
        }
        2 | 3 => {
            let chains = if k == 2 { legs } else { arms };
            for (root, mid, end, tip_joint, side) in chains {
                let j = rest.joints;
                let mid_new = add(j[root], scale(sub(j[mid], j[root]), 1.05));
                let end_new = add(mid_new, scale(sub(j[end], j[mid]), 1.05));
                s.joints[mid] = mid_new;
                s.joints[end] = end_new;
                let delta = sub(end_new, j[end]);
                s.translate(&[tip_joint], delta);
                if k == 2 {
                    s.toe[side] = add(s.toe[side], delta);
                } else {
                    s.fingertip[side] = add(s.fingertip[side], delta);
                }
            }
        }
        4 => {
            for (root, mid, end, tip_joint, side) in arms {
                let delta = [if side == 0 { 0.02 } else { -0.02 }, 0.0, 0.0];
                s.translate(&[root, mid, end, tip_joint], delta);
                s.fingertip[side] = add(s.fingertip[side], delta);
            }
            growth[9] = [0.04, 0.0, 0.0];
        }
        5 => {
            // Scale the pelvis and the upper thighs in x about the midline (a scaling keeps
            // left and right apart, so the inner thighs cannot fold through each other), and
            // carry the lower legs along with the hip joints.
            for (root, mid, end, tip_joint, side) in legs {
                let delta = [0.06 * rest.joints[root][0], 0.0, 0.0];
                s.translate(&[root, mid, end, tip_joint], delta);
                s.toe[side] = add(s.toe[side], delta);
                growth[root] = [0.06, 0.0, 0.0];
            }
            growth[0] = [0.06, 0.0, 0.0];
        }
        6 => {
            // Stretch the upper body vertically about spine1; head and arms ride along.
            let y1 = rest.joints[3][1];
            for j in [6, 9, 12, 13, 14, 16, 17] {
                s.joints[j][1] = y1 + 1.06 * (rest.joints[j][1] - y1);
            }
            let neck = sub(s.joints[12], rest.joints[12]);
            s.translate(&[15], neck);
            s.head_top = add(s.head_top, neck);
            for (root, mid, end, tip_joint, side) in arms {
                let delta = sub(s.joints[root], rest.joints[root]);
                s.translate(&[mid, end, tip_joint], delta);
                s.fingertip[side] = add(s.fingertip[side], delta);
            }
        }
        7 => {
            let (neck, head) = (rest.joints[12], rest.joints[15]);
            let head_new = add(neck, scale(sub(head, neck), 1.06));
            s.joints[15] = head_new;
            s.head_top = add(head_new, scale(sub(rest.head_top, head), 1.06));
            growth[15] = [0.06; 3];
        }
        9 => {
            growth[9] = [0.0, 0.0, 0.10];
            growth[6] = [0.0, 0.0, 0.05];
        }
        _ => {} // 8 (belly) is a displacement field of its own, see `belly`.
    }
    (s, growth)
}

/// Belly direction at β = 1: pushes the front of the abdomen forward by up to 3 cm, fading out
/// smoothly (polynomial bump) towards the chest, the groin and the flanks.
fn belly(p: V3, torso_weight: f64) -> V3 {
    let q = (p[0] / 0.14) * (p[0] / 0.14) + ((p[1] + 0.09) / 0.13) * ((p[1] + 0.09) / 0.13);
    if q >= 1.0 {
        return [0.0; 3];
    }
    let bump = (1.0 - q) * (1.0 - q);
    let u = (p[2] / 0.08).clamp(0.0, 1.0);
    let front = u * u * (3.0 - 2.0 * u);
    [0.0, 0.0, 0.03 * bump * front * torso_weight]
}

/// `[V, 3, 10]` shape directions.
///
/// Each vertex is bound to the bone segment of every joint it is skinned to: closest point
/// (parameter `t` along the segment) plus radial offset `r`. A direction edits the skeleton
/// and scales the offsets; the vertex's displacement is the skinning-weighted blend of how its
/// bound points move, `Σ_j w_j (Δc_j(t) + g_j ∘ r_j)`. Blending with the same smooth weights
/// as the skinning keeps the displacement field smooth across joints.
fn shape_directions(rest: &Skeleton, mesh: &Mesh, weights: &[[f64; NUM_SMPL_JOINTS]]) -> Vec<f64> {
    let sole_y = mesh.positions.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let sole = [0.0, sole_y, 0.0];
    let v = mesh.positions.len();
    let mut dirs = vec![0.0; v * 3 * SURROGATE_NUM_BETAS];
    for k in 0..SURROGATE_NUM_BETAS {
        let (edited, growth) = edit(k, rest, sole);
        let segments: Vec<((V3, V3), (V3, V3))> =
            (0..NUM_SMPL_JOINTS).map(|j| (rest.segment(j), edited.segment(j))).collect();
        for (i, (&p, w)) in mesh.positions.iter().zip(weights).enumerate() {
            let mut d = [0.0; 3];
            for (j, &wj) in w.iter().enumerate() {
                if wj == 0.0 {
                    continue;
                }
                let ((a, b), (a2, b2)) = segments[j];
                let t = segment_param(p, a, b);
                let r = sub(p, lerp(a, b, t));
                let moved = lerp(sub(a2, a), sub(b2, b), t);
                d = add(d, scale(add(moved, mul(growth[j], r)), wj));
            }
            if k == 8 {
                d = add(d, belly(p, TORSO.iter().map(|&j| w[j]).sum()));
            }
            for (c, x) in d.iter().enumerate() {
                dirs[(i * 3 + c) * SURROGATE_NUM_BETAS + k] = *x;
            }
        }
    }
    dirs
}

// ---------------------------------------------------------------------------------------------
// Regressors.

/// How a regressed keypoint is defined on the surrogate.
#[derive(Debug, Clone, Copy)]
enum Landmark {
    /// An interior point, reproduced exactly by a weighting of the vertices around it.
    Joint(V3),
    /// Where the ray from `from` (inside the body) along `dir` leaves the surface.
    Surface { from: V3, dir: V3 },
    /// The topmost vertex (the official Halpe regressor's head top is a single vertex too).
    Top,
}

const fn joint(j: usize) -> Landmark {
    Landmark::Joint(SURROGATE_REST_JOINTS[j])
}

/// Ray directions for [`Landmark::Surface`].
const FORWARD: V3 = [0.0, 0.0, 1.0];
const BACKWARD: V3 = [0.0, 0.0, -1.0];
const LEFTWARD: V3 = [1.0, 0.0, 0.0];
const RIGHTWARD: V3 = [-1.0, 0.0, 0.0];

const fn ray(from: V3, dir: V3) -> Landmark {
    Landmark::Surface { from, dir }
}

/// Halpe-26 keypoints, in Halpe's order.
const HALPE_LANDMARKS: [Landmark; HALPE_NUM_JOINTS] = [
    ray([0.0, 0.405, 0.0], FORWARD),       // 0 nose
    ray([0.032, 0.43, 0.0], FORWARD),      // 1 left eye
    ray([-0.032, 0.43, 0.0], FORWARD),     // 2 right eye
    ray([0.0, 0.42, 0.0], LEFTWARD),       // 3 left ear
    ray([0.0, 0.42, 0.0], RIGHTWARD),      // 4 right ear
    joint(16),                             // 5 left shoulder
    joint(17),                             // 6 right shoulder
    joint(18),                             // 7 left elbow
    joint(19),                             // 8 right elbow
    joint(20),                             // 9 left wrist
    joint(21),                             // 10 right wrist
    Landmark::Joint([0.09, -0.32, 0.02]),  // 11 left hip (COCO hips: wider and lower than SMPL's)
    Landmark::Joint([-0.09, -0.32, 0.02]), // 12 right hip
    joint(4),                              // 13 left knee
    joint(5),                              // 14 right knee
    joint(7),                              // 15 left ankle
    joint(8),                              // 16 right ankle
    Landmark::Top,                         // 17 head top
    Landmark::Joint([0.0, 0.26, -0.015]),  // 18 neck (base of the neck, between the shoulders)
    Landmark::Joint([0.0, -0.32, 0.02]),   // 19 hip centre
    ray([0.085, -1.14, 0.09], FORWARD),    // 20 left big toe (the inner side of the foot)
    ray([-0.085, -1.14, 0.09], FORWARD),   // 21 right big toe
    ray([0.128, -1.145, 0.08], FORWARD),   // 22 left small toe
    ray([-0.128, -1.145, 0.08], FORWARD),  // 23 right small toe
    ray([0.09, -1.13, -0.01], BACKWARD),   // 24 left heel
    ray([-0.09, -1.13, -0.01], BACKWARD),  // 25 right heel
];

/// Human3.6M-17 joints, in H36M's order. Its hips sit a little wider and lower than SMPL's.
const H36M_LANDMARKS: [Landmark; H36M_NUM_JOINTS] = [
    Landmark::Joint([0.0, -0.3, 0.02]),    // 0 pelvis
    Landmark::Joint([-0.095, -0.3, 0.02]), // 1 right hip
    joint(5),                              // 2 right knee
    joint(8),                              // 3 right ankle
    Landmark::Joint([0.095, -0.3, 0.02]),  // 4 left hip
    joint(4),                              // 5 left knee
    joint(7),                              // 6 left ankle
    Landmark::Joint([0.0, 0.0, 0.0]),      // 7 spine
    Landmark::Joint([0.0, 0.24, -0.01]),   // 8 thorax
    Landmark::Joint([0.0, 0.36, 0.06]),    // 9 neck/nose
    Landmark::Joint([0.0, 0.47, 0.02]),    // 10 head
    joint(16),                             // 11 left shoulder
    joint(18),                             // 12 left elbow
    joint(20),                             // 13 left wrist
    joint(17),                             // 14 right shoulder
    joint(19),                             // 15 right elbow
    joint(21),                             // 16 right wrist
];

/// Writes sparse `(vertex, weight)` pairs into a dense regressor row.
fn write_row(row: &mut [f64], entries: &[(usize, f64)]) {
    for &(i, w) in entries {
        row[i] += w;
    }
}

/// `[J, V]` regressor of `landmarks` on `mesh`.
fn landmark_regressor(landmarks: &[Landmark], mesh: &Mesh) -> Vec<f64> {
    let v = mesh.positions.len();
    let mut out = vec![0.0; landmarks.len() * v];
    for (j, lm) in landmarks.iter().enumerate() {
        let entries = match *lm {
            Landmark::Joint(target) => fit_interior(&mesh.positions, target),
            Landmark::Surface { from, dir } => surface_point(mesh, from, dir),
            Landmark::Top => {
                let top = (0..v).fold(0, |best, i| {
                    if mesh.positions[i][1] > mesh.positions[best][1] { i } else { best }
                });
                vec![(top, 1.0)]
            }
        };
        write_row(&mut out[j * v..(j + 1) * v], &entries);
    }
    out
}

/// Non-negative weights summing to 1 over the vertices around `target` whose weighted mean is
/// `target` (to rounding).
///
/// Starts from a smooth radial kernel over the vertices within a radius a little larger than
/// the distance to the nearest vertex (a ring of skin around an interior joint), then tilts it
/// multiplicatively towards the target (see [`tilt`]). If the target is not surrounded by the
/// selected vertices, the radius grows.
fn fit_interior(vertices: &[V3], target: V3) -> Vec<(usize, f64)> {
    let nearest = vertices.iter().map(|&p| dist(p, target)).fold(f64::INFINITY, f64::min);
    let mut radius = (1.6 * nearest).max(nearest + 0.03);
    for _ in 0..10 {
        let mut sel = Vec::new();
        let mut kernel = Vec::new();
        for (i, &p) in vertices.iter().enumerate() {
            let u = dist(p, target) / radius;
            if u < 1.0 {
                sel.push(i);
                kernel.push((1.0 - u * u) * (1.0 - u * u));
            }
        }
        let points: Vec<V3> = sel.iter().map(|&i| vertices[i]).collect();
        if let Some(w) = tilt(&points, kernel, target) {
            return sel.into_iter().zip(w).filter(|(_, w)| *w > 0.0).collect();
        }
        radius *= 1.3;
    }
    // Unreachable for points inside the body (every joint is); keep a sane answer anyway.
    let nearest_vertex = (0..vertices.len()).fold(0, |best, i| {
        if dist(vertices[i], target) < dist(vertices[best], target) { i } else { best }
    });
    vec![(nearest_vertex, 1.0)]
}

/// Reweights `w` (positive) over `points` so that `Σ w p = target`, `Σ w = 1`, `w > 0`.
///
/// Each step multiplies the weights by the affine factor `1 + λ·(p − m)` (`m` the current
/// mean): it keeps the sum, and `λ = C⁻¹ (target − m)` (`C` the weighted covariance) moves the
/// mean exactly onto the target. When that would make a factor small or negative the step is
/// shortened so every factor stays ≥ ½ — a damped Newton step of maximum-entropy tilting,
/// using only arithmetic. Fails (`None`) when the target is not strictly inside the points'
/// convex hull.
fn tilt(points: &[V3], mut w: Vec<f64>, target: V3) -> Option<Vec<f64>> {
    if points.len() < 4 {
        return None;
    }
    let total: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= total);
    for _ in 0..200 {
        let mut m = [0.0; 3];
        for (p, x) in points.iter().zip(&w) {
            m = add(m, scale(*p, *x));
        }
        let residual = sub(target, m);
        if norm(residual) < 1e-10 {
            return Some(w);
        }
        let mut cov = [[0.0; 3]; 3];
        for (p, x) in points.iter().zip(&w) {
            let q = sub(*p, m);
            for r in 0..3 {
                for c in 0..3 {
                    cov[r][c] += x * q[r] * q[c];
                }
            }
        }
        let lambda = solve3(cov, residual)?;
        let lowest = points.iter().map(|p| dot(lambda, sub(*p, m))).fold(0.0, f64::min);
        let step = if 1.0 + lowest >= 0.1 { 1.0 } else { 0.5 / -lowest };
        for (p, x) in points.iter().zip(w.iter_mut()) {
            *x *= 1.0 + step * dot(lambda, sub(*p, m));
        }
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= total);
    }
    None
}

/// Barycentric weights of the point where the ray `from + t dir` (t > 0) first meets the mesh
/// (Möller–Trumbore); the nearest vertex to `from` if it meets nothing.
fn surface_point(mesh: &Mesh, from: V3, dir: V3) -> Vec<(usize, f64)> {
    let mut best: Option<(f64, [u32; 3], V3)> = None;
    for &f in &mesh.faces {
        let [p0, p1, p2] = f.map(|i| mesh.positions[i as usize]);
        let (e1, e2) = (sub(p1, p0), sub(p2, p0));
        let pv = cross(dir, e2);
        let det = dot(e1, pv);
        if det.abs() < 1e-14 {
            continue;
        }
        let tv = sub(from, p0);
        let u = dot(tv, pv) / det;
        let qv = cross(tv, e1);
        let v = dot(dir, qv) / det;
        if u < 0.0 || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let t = dot(e2, qv) / det;
        if t > 1e-9 && best.is_none_or(|(bt, _, _)| t < bt) {
            best = Some((t, f, [1.0 - u - v, u, v]));
        }
    }
    match best {
        Some((_, f, bary)) => {
            let bary = bary.map(|x| x.max(0.0));
            let sum = bary[0] + bary[1] + bary[2];
            (0..3).map(|k| (f[k] as usize, bary[k] / sum)).collect()
        }
        None => fit_nearest(&mesh.positions, from),
    }
}

fn fit_nearest(vertices: &[V3], p: V3) -> Vec<(usize, f64)> {
    let best = (0..vertices.len())
        .fold(0, |b, i| if dist(vertices[i], p) < dist(vertices[b], p) { i } else { b });
    vec![(best, 1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh;

    /// Left joints and their right mirrors.
    const LEFT_RIGHT: [(usize, usize); 9] =
        [(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21), (22, 23)];

    fn model() -> SurrogateModel {
        surrogate()
    }

    /// `v_template + Σ β_k shapedirs[:, :, k]`, `[V, 3]` flat.
    fn shaped(d: &SmplData, betas: &[f64]) -> Vec<f64> {
        let s = d.num_betas;
        (0..d.num_vertices * 3)
            .map(|i| {
                let dirs = &d.shapedirs[i * s..(i + 1) * s];
                d.v_template[i] + betas.iter().zip(dirs).map(|(b, x)| b * x).sum::<f64>()
            })
            .collect()
    }

    fn beta(k: usize, value: f64) -> [f64; SURROGATE_NUM_BETAS] {
        let mut b = [0.0; SURROGATE_NUM_BETAS];
        b[k] = value;
        b
    }

    /// Joints of a `[J, V]` regressor applied to `[V, 3]` flat vertices.
    fn regress(weights: &[f64], num_vertices: usize, vertices: &[f64]) -> Vec<V3> {
        weights
            .chunks_exact(num_vertices)
            .map(|row| {
                let mut j = [0.0; 3];
                for (w, v) in row.iter().zip(vertices.chunks_exact(3)) {
                    for c in 0..3 {
                        j[c] += w * v[c];
                    }
                }
                j
            })
            .collect()
    }

    fn assert_rows_normalised(name: &str, weights: &[f64], row_len: usize) {
        assert_eq!(weights.len() % row_len, 0, "{name}");
        for (r, row) in weights.chunks_exact(row_len).enumerate() {
            let sum: f64 = row.iter().sum();
            assert!((sum - 1.0).abs() < 1e-9, "{name} row {r} sums to {sum}");
            assert!(row.iter().all(|&w| w >= 0.0), "{name} row {r} has a negative weight");
        }
    }

    fn height(vertices: &[f64]) -> f64 {
        let (lo, hi) = mesh::bounding_box(vertices);
        hi[1] - lo[1]
    }

    #[test]
    fn validates_with_expected_sizes() {
        let m = model();
        let d = &m.data;
        d.validate(SURROGATE_NAME).expect("surrogate arrays are consistent");
        assert!((3000..=7000).contains(&d.num_vertices), "{} vertices", d.num_vertices);
        assert_eq!(d.num_vertices, SURROGATE_NUM_VERTICES);
        assert_eq!(d.num_betas, SURROGATE_NUM_BETAS);
        assert_eq!(d.faces.len(), 2 * d.num_vertices - 4, "closed genus-0 triangle mesh");
        assert_eq!(d.parents, SMPL_PARENTS.to_vec());
        assert!(d.posedirs.iter().all(|&x| x == 0.0), "no pose correctives");
        for (r, n) in [(&m.halpe, HALPE_NUM_JOINTS), (&m.h36m, H36M_NUM_JOINTS)] {
            let checked = JointRegressor::new(n, d.num_vertices, r.weights.clone(), "surrogate")
                .expect("regressor shape");
            assert_eq!(&checked, r);
        }
    }

    #[test]
    fn skinning_weights_are_normalised() {
        let d = model().data;
        assert_rows_normalised("weights", &d.weights, NUM_SMPL_JOINTS);
        // Every joint moves some part of the body.
        for j in 0..NUM_SMPL_JOINTS {
            let used = d.weights.chunks_exact(NUM_SMPL_JOINTS).filter(|row| row[j] > 0.5).count();
            assert!(used > 0, "joint {j} dominates no vertex");
        }
    }

    #[test]
    fn regressor_rows_are_normalised() {
        let m = model();
        let v = m.data.num_vertices;
        assert_rows_normalised("J_regressor", &m.data.j_regressor, v);
        assert_rows_normalised("halpe", &m.halpe.weights, v);
        assert_rows_normalised("h36m", &m.h36m.weights, v);
    }

    #[test]
    fn mesh_is_one_closed_outward_surface_of_human_volume() {
        let d = model().data;
        assert!(mesh::is_closed_manifold(&d.faces));
        assert_eq!(mesh::connected_components(d.num_vertices, &d.faces), 1);
        assert_eq!(mesh::euler_characteristic(d.num_vertices, &d.faces), 2, "sphere-like");
        let volume = mesh::signed_volume(&d.v_template, &d.faces);
        assert!((0.04..0.12).contains(&volume), "volume {volume} m³");
    }

    #[test]
    fn t_pose_proportions() {
        let d = model().data;
        let h = height(&d.v_template);
        assert!((1.55..1.90).contains(&h), "height {h} m");
        let (lo, hi) = mesh::bounding_box(&d.v_template);
        assert!(hi[0] - lo[0] > 1.5, "arms stretched along x: span {}", hi[0] - lo[0]);
        assert!(hi[2] - lo[2] < 0.45, "thin along z: depth {}", hi[2] - lo[2]);
        let pelvis = SURROGATE_REST_JOINTS[0];
        assert!(norm(pelvis) < 0.3, "pelvis near the origin: {pelvis:?}");
        // The head is at the top, the feet at the bottom.
        assert!(hi[1] > SURROGATE_REST_JOINTS[15][1] && lo[1] < SURROGATE_REST_JOINTS[7][1]);
    }

    #[test]
    fn vertices_are_distinct_and_faces_well_shaped() {
        let d = model().data;
        let v: Vec<V3> = d.v_template.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
        let mut order: Vec<usize> = (0..v.len()).collect();
        order.sort_by(|&a, &b| v[a][0].total_cmp(&v[b][0]));
        for (k, &i) in order.iter().enumerate() {
            for &j in order[k + 1..].iter().take_while(|&&j| v[j][0] - v[i][0] < 1e-6) {
                assert!(dist(v[i], v[j]) >= 1e-6, "vertices {i} and {j} coincide");
            }
        }
        for f in &d.faces {
            assert!(mesh::face_area(&d.v_template, *f) > 1e-6, "degenerate face {f:?}");
            let p = f.map(|i| v[i as usize]);
            for k in 0..3 {
                let (a, b) = (sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k]));
                let cos = dot(a, b) / (norm(a) * norm(b));
                assert!(cos < 0.985, "face {f:?} has an angle under 10°");
            }
        }
    }

    #[test]
    fn regressed_joints_match_the_design() {
        let d = model().data;
        let joints = regress(&d.j_regressor, d.num_vertices, &d.v_template);
        for (j, (got, want)) in joints.iter().zip(&SURROGATE_REST_JOINTS).enumerate() {
            assert!(dist(*got, *want) < 1e-6, "joint {j}: {got:?} vs {want:?}");
        }
    }

    #[test]
    fn left_is_positive_x() {
        let m = model();
        let d = &m.data;
        let joints = regress(&d.j_regressor, d.num_vertices, &d.v_template);
        for (l, r) in LEFT_RIGHT {
            assert!(joints[l][0] > 0.05 && joints[r][0] < -0.05, "joints {l}/{r}");
            assert!(SURROGATE_REST_JOINTS[l][0] == -SURROGATE_REST_JOINTS[r][0]);
        }
        let halpe = regress(&m.halpe.weights, d.num_vertices, &d.v_template);
        for l in [1, 3, 5, 7, 9, 11, 13, 15, 20, 22, 24] {
            assert!(halpe[l][0] > 0.02 && halpe[l + 1][0] < -0.02, "halpe {l}/{}", l + 1);
        }
        let h36m = regress(&m.h36m.weights, d.num_vertices, &d.v_template);
        for (l, r) in [(4, 1), (5, 2), (6, 3), (11, 14), (12, 15), (13, 16)] {
            assert!(h36m[l][0] > 0.05 && h36m[r][0] < -0.05, "h36m {l}/{r}");
        }
    }

    #[test]
    fn halpe_landmarks_sit_where_they_belong() {
        let m = model();
        let d = &m.data;
        let v = d.num_vertices;
        let k = regress(&m.halpe.weights, v, &d.v_template);
        let head = SURROGATE_REST_JOINTS[15];
        let (nose, l_eye, r_eye, l_ear, r_ear) = (k[0], k[1], k[2], k[3], k[4]);
        assert!(nose[0].abs() < 0.01 && nose[2] > head[2] + 0.07, "nose at the front: {nose:?}");
        for eye in [l_eye, r_eye] {
            assert!(eye[1] > nose[1] && eye[2] > head[2] + 0.05, "eye {eye:?}");
            assert!((eye[0].abs() - 0.032).abs() < 0.005);
        }
        for ear in [l_ear, r_ear] {
            assert!(ear[0].abs() > 0.06 && ear[2].abs() < 0.05, "ear at the side {ear:?}");
        }
        // Face points lie on the surface: the implicit body's field vanishes there.
        let body = Body::new();
        for p in [nose, l_eye, r_eye, l_ear, r_ear] {
            assert!(body.field(p).abs() < 5e-3, "{p:?} is off the skin");
        }
        // Head top: exactly the topmost vertex.
        let top_row = &m.halpe.weights[17 * v..18 * v];
        let top =
            (0..v).max_by(|&a, &b| d.v_template[3 * a + 1].total_cmp(&d.v_template[3 * b + 1]));
        assert_eq!(top_row.iter().filter(|&&w| w > 0.0).count(), 1);
        assert_eq!(top.map(|t| top_row[t]), Some(1.0));
        // Feet: toes ahead of the ankle, heels behind it, both below it.
        for (toe, heel, ankle) in
            [(k[20], k[24], k[15]), (k[21], k[25], k[16]), (k[22], k[24], k[15])]
        {
            assert!(toe[2] > ankle[2] + 0.1 && toe[1] < ankle[1], "toe {toe:?}");
            assert!(heel[2] < ankle[2] - 0.03 && heel[1] < ankle[1], "heel {heel:?}");
        }
        assert!(k[20][0] < k[22][0], "the big toe is on the inner side");
        // Hip centre between the hips, neck between the shoulders.
        assert!(dist(k[19], lerp(k[11], k[12], 0.5)) < 0.01);
        assert!(k[18][1] > k[19][1] && k[18][1] < k[0][1]);
    }

    #[test]
    fn h36m_joints_are_ordered_along_the_body() {
        let m = model();
        let d = &m.data;
        let j = regress(&m.h36m.weights, d.num_vertices, &d.v_template);
        assert!(dist(j[0], lerp(j[1], j[4], 0.5)) < 0.01, "pelvis between the hips");
        // Pelvis < spine < thorax < neck/nose < head, going up.
        for (lower, upper) in [(0, 7), (7, 8), (8, 9), (9, 10)] {
            assert!(j[upper][1] > j[lower][1] + 0.05, "h36m {lower} below {upper}");
        }
        for (hip, knee, ankle) in [(1, 2, 3), (4, 5, 6)] {
            assert!(j[hip][1] > j[knee][1] && j[knee][1] > j[ankle][1]);
        }
    }

    #[test]
    fn height_beta_scales_body_and_joints_proportionally() {
        let d = model().data;
        let rest = regress(&d.j_regressor, d.num_vertices, &d.v_template);
        let sole = mesh::bounding_box(&d.v_template).0[1];
        let mut last = 0.0;
        for b in [-2.0, 0.0, 2.0] {
            let v = shaped(&d, &beta(0, b));
            let h = height(&v);
            assert!(h > last, "height {h} at β0 = {b}");
            last = h;
            // A uniform scaling about the sole: joints (regressed from the shaped mesh, as
            // SMPL does) scale with it exactly.
            let s = 1.0 + 0.04 * b;
            for (j, (got, r)) in
                regress(&d.j_regressor, d.num_vertices, &v).iter().zip(&rest).enumerate()
            {
                let want = [s * r[0], sole + s * (r[1] - sole), s * r[2]];
                assert!(dist(*got, want) < 1e-9, "joint {j} at β0 = {b}");
            }
        }
        let ratio = height(&shaped(&d, &beta(0, 2.0))) / height(&d.v_template);
        assert!((ratio - 1.08).abs() < 1e-9, "height ratio {ratio}");
    }

    #[test]
    fn girth_beta_increases_volume() {
        let d = model().data;
        let volumes: Vec<f64> = [-2.0, 0.0, 2.0]
            .iter()
            .map(|&b| mesh::signed_volume(&shaped(&d, &beta(1, b)), &d.faces))
            .collect();
        assert!(volumes[0] < volumes[1] && volumes[1] < volumes[2], "{volumes:?}");
        assert!(volumes[0] > 0.03 && volumes[2] < 0.15, "plausible extremes {volumes:?}");
    }

    #[test]
    fn every_direction_keeps_faces_valid_at_two_sigma() {
        let d = model().data;
        let normal = |v: &[f64], f: [u32; 3]| {
            let [a, b, c] = f.map(|i| [0, 1, 2].map(|k| v[3 * i as usize + k]));
            cross(sub(b, a), sub(c, a))
        };
        for k in 0..SURROGATE_NUM_BETAS {
            for b in [-2.0, 2.0] {
                let v = shaped(&d, &beta(k, b));
                for &f in &d.faces {
                    assert!(mesh::face_area(&v, f) > 1e-6, "β{k} = {b}: face {f:?} degenerates");
                    assert!(
                        dot(normal(&v, f), normal(&d.v_template, f)) > 0.0,
                        "β{k} = {b}: face {f:?} folds over"
                    );
                }
                let volume = mesh::signed_volume(&v, &d.faces);
                assert!((0.03..0.15).contains(&volume), "β{k} = {b}: volume {volume}");
            }
        }
    }

    #[test]
    fn each_direction_does_what_its_name_says() {
        let d = model().data;
        let v = d.num_vertices;
        let joints = |k: usize, b: f64| regress(&d.j_regressor, v, &shaped(&d, &beta(k, b)));
        let (j0, j1) = (joints(2, 0.0), joints(2, 1.0));
        // Extreme coordinate `axis` (max) of the vertices inside a box, at β_k = b.
        let extreme = |k: usize, b: f64, axis: usize, lo: V3, hi: V3| {
            let shaped_v = shaped(&d, &beta(k, b));
            (0..v)
                .filter(|&i| (0..3).all(|c| (lo[c]..hi[c]).contains(&d.v_template[3 * i + c])))
                .map(|i| shaped_v[3 * i + axis])
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let grows = |name: &str, before: f64, after: f64, at_least: f64| {
            assert!(after - before > at_least, "{name}: {before} → {after}");
        };
        grows("leg length", dist(j0[1], j0[7]), dist(j1[1], j1[7]), 0.03);
        let j1 = joints(3, 1.0);
        grows("arm length", dist(j0[16], j0[20]), dist(j1[16], j1[20]), 0.02);
        let j1 = joints(4, 1.0);
        grows("shoulder width", j0[16][0], j1[16][0], 0.015);
        let hips = ([0.0, -0.33, -0.2], [0.4, -0.2, 0.2]);
        grows(
            "hip width",
            extreme(5, 0.0, 0, hips.0, hips.1),
            extreme(5, 1.0, 0, hips.0, hips.1),
            0.007,
        );
        let j1 = joints(6, 1.0);
        grows("torso length", j0[12][1] - j0[3][1], j1[12][1] - j1[3][1], 0.02);
        let head = ([-0.2, 0.3, -0.2], [0.2, 0.7, 0.2]);
        grows(
            "head size",
            extreme(7, 0.0, 1, head.0, head.1),
            extreme(7, 1.0, 1, head.0, head.1),
            0.005,
        );
        let belly = ([-0.1, -0.15, 0.0], [0.1, -0.03, 0.3]);
        grows(
            "belly",
            extreme(8, 0.0, 2, belly.0, belly.1),
            extreme(8, 1.0, 2, belly.0, belly.1),
            0.02,
        );
        let chest = ([-0.1, 0.1, 0.0], [0.1, 0.2, 0.3]);
        grows(
            "chest depth",
            extreme(9, 0.0, 2, chest.0, chest.1),
            extreme(9, 1.0, 2, chest.0, chest.1),
            0.008,
        );
        // Directions that are not about height leave the head top where it is (within 1 cm).
        for k in [1, 3, 4, 5, 8, 9] {
            let h = height(&shaped(&d, &beta(k, 1.0)));
            assert!((h - height(&d.v_template)).abs() < 0.01, "β{k} changes height to {h}");
        }
    }

    #[test]
    fn generation_is_deterministic() {
        let (a, b) = (build(), build());
        assert_eq!(a.data, b.data);
        assert_eq!(a.halpe, b.halpe);
        assert_eq!(a.h36m, b.h36m);
        assert_eq!(surrogate().data, a.data, "the cached model is the generated one");
    }

    /// FNV-1a over the bits of every generated array.
    fn fingerprint(m: &SurrogateModel) -> u64 {
        let d = &m.data;
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: u64| {
            for byte in x.to_le_bytes() {
                h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
            }
        };
        for a in [&d.v_template, &d.shapedirs, &d.j_regressor, &d.weights, &m.halpe.weights] {
            a.iter().for_each(|x| eat(x.to_bits()));
        }
        m.h36m.weights.iter().for_each(|x| eat(x.to_bits()));
        d.faces.iter().flatten().for_each(|&i| eat(u64::from(i)));
        h
    }

    #[test]
    fn output_is_pinned() {
        // The generator uses only correctly rounded arithmetic, so every machine and build
        // profile must produce exactly these bits. If the generator is changed on purpose,
        // bump the version in SURROGATE_NAME (saved models depend on the topology) and update
        // the fingerprint.
        let got = fingerprint(&model());
        assert_eq!(got, PINNED, "surrogate output changed: fingerprint {got:#018x}");
    }

    /// Fingerprint of the output of `grouprec-surrogate-v1`.
    const PINNED: u64 = 0x7fb5_d2bf_c147_26d2;

    #[test]
    fn obj_export_round_trips() {
        let d = model().data;
        let mut out = Vec::new();
        mesh::write_obj(&mut out, &d.v_template, &d.faces).expect("write to memory");
        let text = String::from_utf8(out).expect("ASCII");
        let vs = text.lines().filter(|l| l.starts_with("v ")).count();
        let indices: Vec<usize> = text
            .lines()
            .filter_map(|l| l.strip_prefix("f "))
            .flat_map(|l| l.split(' ').map(|x| x.parse::<usize>().expect("index")))
            .collect();
        assert_eq!(vs, d.num_vertices);
        assert_eq!(indices.len(), 3 * d.faces.len());
        assert_eq!(indices.iter().min(), Some(&1));
        assert_eq!(indices.iter().max(), Some(&d.num_vertices));
    }
}
