//! Seeded synthetic crowds: people standing on a ground plane in the camera frame, in groups
//! that share a base pose and orientation (the collectiveness GroupRec exploits), with every
//! ground-truth field the official loader gives and a backbone-like feature that is only a
//! partial, noisy view of the person — corrupted more for occluded people, so that reasoning
//! over the group can help.
//!
//! Conventions (OpenCV camera frame: x right, y down, z forward; metres):
//! - The body model (surrogate or SMPL) is y-up and faces +z. A person's global orientation is
//!   `R_y(yaw) · R_x(π)` (upright in the camera frame; yaw 0 faces the camera).
//! - Each person's translation puts its lowest vertex on the plane `y = ground_y`.
//! - Principal point at the image centre, one focal length per scene (default: the image
//!   diagonal, as the official SMPL demo).
//! - Box `[x1, y1, x2, y2]` = bounds of the projected mesh and keypoints; crop centre = box
//!   centre; crop scale = 1.2 · max(w, h) / 200 (CLIFF's GT-box convention).
//! - Keypoint confidence: 0 outside the image; else visible ∈ [0.8, 1), occluded ∈ [0, 0.3),
//!   where a keypoint is occluded when it falls inside the (80 %-width) box of a nearer person.
//! - Feature (`feature_dim`, 2048 by default) = `mask ⊙ (A·e + σ·n)`: `A` a fixed seeded
//!   Gaussian matrix, `e` = [body pose 69, cos yaw, sin yaw, betas, CLIFF bbox info 3],
//!   `n ~ N(0, 1)`, `σ = σ₀(1 + k·occ)`, each dimension dropped with `p₀ + p₁·occ`, `occ` the
//!   person's occluded-keypoint fraction.
//!
//! Everything random comes from the caller's [`HostRng`], so a scene is a pure function of the
//! RNG state (and the generator's fixed encoder seed).

use burn::prelude::*;
use grouprec_data::annotation::JointLayout;
use grouprec_data::sample::{GroupSample, PersonSample, SampleSource};
use grouprec_smpl::joints::halpe;
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};
use serde::{Deserialize, Serialize};

use crate::rng::HostRng;

pub use grouprec_data::sample::{KEYPOINT_NORM, NUM_BETAS, NUM_KEYPOINTS, POSE_DIM};
/// Length of the encoded person description `e` fed to the feature encoder.
pub const ENCODING_DIM: usize = 69 + 2 + NUM_BETAS + 3;

/// Errors of the generator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyntheticError {
    /// The body model has no Halpe-26 regressor.
    #[error("the body model has no Halpe-26 regressor")]
    NoHalpe,
    /// A bad configuration value.
    #[error("bad configuration: {0}")]
    Config(String),
}

/// The canonical poses groups share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CanonicalPose {
    /// Standing, arms down.
    Standing,
    /// Mid-stride.
    Walking,
    /// Both arms raised.
    ArmsRaised,
    /// Knees and hips bent (squatting / sitting without a seat).
    Sitting,
}

impl CanonicalPose {
    /// All canonical poses.
    pub const ALL: [CanonicalPose; 4] =
        [Self::Standing, Self::Walking, Self::ArmsRaised, Self::Sitting];

    /// The body pose (joints 1..23, axis-angle, body frame) — global orientation zero.
    pub fn body_pose(self) -> [f64; POSE_DIM] {
        let mut p = [0.0; POSE_DIM];
        let mut set = |joint: usize, aa: [f64; 3]| p[joint * 3..joint * 3 + 3].copy_from_slice(&aa);
        // SMPL joints: 1/2 hips, 4/5 knees, 16/17 shoulders, 18/19 elbows (left = +x).
        match self {
            Self::Standing => {
                set(16, [0.0, 0.0, -1.25]);
                set(17, [0.0, 0.0, 1.25]);
            }
            Self::Walking => {
                set(1, [-0.45, 0.0, 0.0]);
                set(2, [0.35, 0.0, 0.0]);
                set(4, [0.25, 0.0, 0.0]);
                set(5, [0.55, 0.0, 0.0]);
                set(16, [0.35, 0.0, -1.25]);
                set(17, [-0.35, 0.0, 1.25]);
                set(18, [0.0, -0.3, 0.0]);
                set(19, [0.0, 0.3, 0.0]);
            }
            Self::ArmsRaised => {
                set(16, [0.0, 0.0, 1.2]);
                set(17, [0.0, 0.0, -1.2]);
                set(18, [0.0, 0.0, 0.3]);
                set(19, [0.0, 0.0, -0.3]);
            }
            Self::Sitting => {
                set(1, [-1.3, 0.0, 0.0]);
                set(2, [-1.3, 0.0, 0.0]);
                set(4, [1.4, 0.0, 0.0]);
                set(5, [1.4, 0.0, 0.0]);
                set(16, [0.0, 0.0, -1.1]);
                set(17, [0.0, 0.0, 1.1]);
            }
        }
        p
    }
}

/// The order a scene lists its people in (what a detector would hand the model).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PersonOrder {
    /// Group by group, as generated (chunks of 8 then mostly hold one group).
    #[default]
    Generation,
    /// By box position, left to right (box left edge, then top edge): the order a detector's
    /// raster of anchors lists people in, blind to groups — chunks of 8 consecutive people
    /// then cut groups and mix people of different groups and depths.
    Boxes,
}

/// Settings of the generator (defaults in [`SyntheticConfig::default`]; in a config file
/// every key is optional and unknown keys are errors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticConfig {
    /// Image width in pixels.
    pub image_w: u32,
    /// Image height in pixels.
    pub image_h: u32,
    /// Focal length in pixels; `None` = the image diagonal.
    pub focal: Option<f64>,
    /// Groups per scene, inclusive range (unused when `people` is set).
    pub groups: (usize, usize),
    /// People per group, inclusive range.
    pub group_size: (usize, usize),
    /// People per scene, inclusive range (large crowds): when set, a scene draws its total
    /// and fills it with groups of `group_size` people (the last ones adjusted so every group
    /// stays in the range), each spread over `group_spread · √(size / 4)` (at least
    /// `group_spread`) so that big groups fit; people who find no free spot are retried
    /// farther out rather than dropped. Default unset (`groups` decides).
    pub people: Option<(usize, usize)>,
    /// The order of a scene's people (default `generation`; `boxes` = left to right).
    pub order: PersonOrder,
    /// Depth range of people (z, metres).
    pub depth: (f64, f64),
    /// The ground plane `y = ground_y` (camera height above the ground, metres).
    pub ground_y: f64,
    /// Std of the group members' offset from the group centre (metres).
    pub group_spread: f64,
    /// Minimum ground distance between two people (metres).
    pub min_separation: f64,
    /// Std of per-person pose noise around the group pose (radians, per component).
    pub pose_noise: f64,
    /// Std of per-person yaw noise around the group yaw (radians).
    pub yaw_noise: f64,
    /// Std of the shape coefficients (clamped to ±2.5).
    pub betas_std: f64,
    /// Feature length (2048 as the HRNet/ResNet backbones).
    pub feature_dim: usize,
    /// Seed of the fixed feature encoder matrix `A`.
    pub encoder_seed: u64,
    /// Feature noise std σ₀ for an unoccluded person.
    pub feature_noise: f64,
    /// Noise growth with occlusion: σ = σ₀ (1 + k·occ).
    pub occluded_noise_gain: f64,
    /// Fraction of feature dimensions dropped for an unoccluded person, p₀.
    pub feature_drop: f64,
    /// Extra drop fraction at full occlusion, p₁.
    pub occluded_drop: f64,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self {
            image_w: 1920,
            image_h: 1080,
            focal: None,
            groups: (1, 4),
            group_size: (1, 5),
            people: None,
            order: PersonOrder::Generation,
            depth: (4.0, 15.0),
            ground_y: 1.6,
            group_spread: 0.9,
            min_separation: 0.6,
            pose_noise: 0.05,
            yaw_noise: 0.2,
            betas_std: 0.8,
            feature_dim: 2048,
            encoder_seed: 0x6752_6F75_7052_6563,
            feature_noise: 0.1,
            occluded_noise_gain: 4.0,
            feature_drop: 0.25,
            occluded_drop: 0.5,
        }
    }
}

/// One synthetic person with all its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyntheticPerson {
    /// Group index within the scene.
    pub group: usize,
    /// The group's canonical pose.
    pub canonical: CanonicalPose,
    /// Yaw about the camera's vertical axis (radians).
    pub yaw: f64,
    /// SMPL axis-angle pose (global orientation first), 72.
    pub pose: Vec<f32>,
    /// Shape coefficients, 10.
    pub betas: Vec<f32>,
    /// Camera-frame translation (metres).
    pub translation: [f32; 3],
    /// Halpe-26 joints in the body frame (zero translation), as the official GT joints.
    pub joints_body: Vec<[f32; 3]>,
    /// Halpe-26 joints in the camera frame.
    pub joints_cam: Vec<[f32; 3]>,
    /// Mesh vertices in the body frame (zero translation), `V`.
    pub vertices_body: Vec<[f32; 3]>,
    /// Lowest vertex height `y` in the camera frame (equals `ground_y`).
    pub sole_y: f32,
    /// 2D keypoints in full-image pixels with confidence.
    pub keypoints_2d: Vec<[f32; 3]>,
    /// Box `[x1, y1, x2, y2]` in pixels (not clipped to the image).
    pub bbox: [f32; 4],
    /// Crop centre (pixels).
    pub center: [f32; 2],
    /// Crop scale (box side / 200).
    pub scale: f32,
    /// Fraction of in-image keypoints occluded by nearer people (1 when none is in the image).
    pub occlusion: f32,
    /// Feature noise std used for this person.
    pub feature_noise_std: f32,
    /// Fraction of feature dimensions kept.
    pub feature_kept: f32,
    /// The (corrupted) backbone-like feature.
    pub feature: Vec<f32>,
    /// The clean encoding `A·e` (what a perfect backbone would give), for diagnostics.
    pub feature_clean: Vec<f32>,
}

/// One synthetic image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyntheticScene {
    /// The people, in the generator's [`PersonOrder`] (default: group by group).
    pub people: Vec<SyntheticPerson>,
    /// Image width (pixels).
    pub image_w: u32,
    /// Image height (pixels).
    pub image_h: u32,
    /// Focal length (pixels).
    pub focal: f32,
}

impl SyntheticScene {
    /// Splits into samples of at most `max_people` (the official ≤ 8-person chunks), in order.
    pub fn chunks(&self, max_people: usize) -> Vec<SyntheticScene> {
        self.people
            .chunks(max_people.max(1))
            .map(|c| SyntheticScene {
                people: c.to_vec(),
                image_w: self.image_w,
                image_h: self.image_h,
                focal: self.focal,
            })
            .collect()
    }
}

/// The fixed linear feature encoder `A` (`feature_dim × ENCODING_DIM`).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureEncoder {
    dim: usize,
    matrix: Vec<f32>,
}

impl FeatureEncoder {
    /// `A` with entries `N(0, 1/ENCODING_DIM)` from `seed`.
    pub fn new(dim: usize, seed: u64) -> Self {
        let mut rng = HostRng::seeded(seed);
        let s = 1.0 / (ENCODING_DIM as f64).sqrt();
        let matrix = (0..dim * ENCODING_DIM).map(|_| (rng.normal() * s) as f32).collect();
        Self { dim, matrix }
    }

    /// Output length.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `A·e`.
    pub fn encode(&self, e: &[f32; ENCODING_DIM]) -> Vec<f32> {
        self.matrix
            .chunks_exact(ENCODING_DIM)
            .map(|row| row.iter().zip(e).map(|(a, b)| a * b).sum())
            .collect()
    }
}

/// 3×3 row-major rotation helpers on the host.
type M3 = [[f64; 3]; 3];

fn matmul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn rot_x(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

fn rot_y(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

/// Rotation matrix → axis-angle (robust near π).
pub fn matrix_to_axis_angle(r: &M3) -> [f64; 3] {
    let cos = ((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = cos.acos();
    if angle < 1e-9 {
        return [0.0; 3];
    }
    let v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]];
    let s = angle.sin();
    if s > 1e-4 {
        let k = angle / (2.0 * s);
        return [v[0] * k, v[1] * k, v[2] * k];
    }
    // Near π: axis from the diagonal of (R + I)/2 = a aᵀ.
    let d = [(r[0][0] + 1.0) / 2.0, (r[1][1] + 1.0) / 2.0, (r[2][2] + 1.0) / 2.0];
    let i = (0..3).max_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(0);
    let ai = d[i].max(0.0).sqrt();
    let mut axis = [0.0; 3];
    for (j, a) in axis.iter_mut().enumerate() {
        *a = if j == i { ai } else { (r[i][j] + r[j][i]) / (4.0 * ai) };
    }
    // Fix the overall sign with the (small) antisymmetric part.
    if axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2] < 0.0 {
        axis = axis.map(|a| -a);
    }
    axis.map(|a| a * angle)
}

/// Axis-angle → rotation matrix (Rodrigues).
pub fn axis_angle_to_matrix(aa: &[f64; 3]) -> M3 {
    let angle = (aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2]).sqrt();
    if angle < 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = aa.map(|a| a / angle);
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [c + k[0] * k[0] * t, k[0] * k[1] * t - k[2] * s, k[0] * k[2] * t + k[1] * s],
        [k[1] * k[0] * t + k[2] * s, c + k[1] * k[1] * t, k[1] * k[2] * t - k[0] * s],
        [k[2] * k[0] * t - k[1] * s, k[2] * k[1] * t + k[0] * s, c + k[2] * k[2] * t],
    ]
}

/// The global orientation of a person with `yaw` in the camera frame: `R_y(yaw) · R_x(π)`.
pub fn global_orient(yaw: f64) -> [f64; 3] {
    matrix_to_axis_angle(&matmul(&rot_y(yaw), &rot_x(std::f64::consts::PI)))
}

/// The crowd generator: a body model on a device plus the fixed feature encoder.
#[derive(Debug)]
pub struct CrowdGenerator {
    config: SyntheticConfig,
    smpl: Smpl,
    encoder: FeatureEncoder,
    device: Device,
}

struct Placement {
    group: usize,
    canonical: CanonicalPose,
    yaw: f64,
    x: f64,
    z: f64,
    pose: [f64; POSE_DIM],
    betas: [f64; NUM_BETAS],
}

impl CrowdGenerator {
    /// A generator with the bundled surrogate body model.
    pub fn surrogate(config: SyntheticConfig, device: &Device) -> Result<Self, SyntheticError> {
        Self::new(config, &BodyModel::surrogate(), device)
    }

    /// A generator with any body model that has the Halpe-26 regressor (e.g. SMPL from a file).
    pub fn new(
        config: SyntheticConfig,
        model: &BodyModel,
        device: &Device,
    ) -> Result<Self, SyntheticError> {
        if model.halpe.is_none() {
            return Err(SyntheticError::NoHalpe);
        }
        if model.data.num_betas < NUM_BETAS {
            return Err(SyntheticError::Config(format!(
                "the body model has {} betas, {NUM_BETAS} needed",
                model.data.num_betas
            )));
        }
        let ok = config.groups.0 >= 1
            && config.groups.0 <= config.groups.1
            && config.group_size.0 >= 1
            && config.group_size.0 <= config.group_size.1
            && config.depth.0 > 0.0
            && config.depth.0 < config.depth.1
            && config.feature_dim > 0;
        if !ok {
            return Err(SyntheticError::Config(format!("{config:?}")));
        }
        if let Some((lo, hi)) = config.people {
            let (g0, g1) = config.group_size;
            if lo > hi || lo < g0 || g1 + 1 < 2 * g0 {
                return Err(SyntheticError::Config(format!(
                    "people = [{lo}, {hi}] with group_size = [{g0}, {g1}]: need people[0] ≤ \
                     people[1], people[0] ≥ group_size[0] and group_size[1] ≥ 2·group_size[0] − 1 \
                     (so that every total splits into groups of the range)"
                )));
            }
        }
        let encoder = FeatureEncoder::new(config.feature_dim, config.encoder_seed);
        Ok(Self { config, smpl: Smpl::new(model, device), encoder, device: device.clone() })
    }

    /// The settings.
    pub fn config(&self) -> &SyntheticConfig {
        &self.config
    }

    /// The feature encoder.
    pub fn encoder(&self) -> &FeatureEncoder {
        &self.encoder
    }

    /// The focal length used for every scene.
    pub fn focal(&self) -> f64 {
        let c = &self.config;
        c.focal
            .unwrap_or_else(|| (f64::from(c.image_w).powi(2) + f64::from(c.image_h).powi(2)).sqrt())
    }

    fn place(&self, rng: &mut HostRng) -> Vec<Placement> {
        let c = &self.config;
        let f = self.focal();
        let half_w = f64::from(c.image_w) / 2.0;
        // Large crowds plan their group sizes first; otherwise the group count is drawn here
        // and each size inside the loop (the draw order the demo's scenes depend on).
        let planned = c.people.map(|(lo, hi)| {
            let total = rng.range_usize(lo, hi);
            group_sizes(total, c.group_size, rng)
        });
        let n_groups = match &planned {
            Some(sizes) => sizes.len(),
            None => rng.range_usize(c.groups.0, c.groups.1),
        };
        let mut out: Vec<Placement> = Vec::new();
        for group in 0..n_groups {
            let canonical = CanonicalPose::ALL[rng.below(CanonicalPose::ALL.len() as u64) as usize];
            let base_pose = canonical.body_pose();
            let group_yaw = rng.range_f64(-std::f64::consts::PI, std::f64::consts::PI);
            let margin = (c.depth.1 - c.depth.0).min(2.0) / 2.0;
            let zc = rng.range_f64(c.depth.0 + margin, c.depth.1 - margin);
            let x_half = 0.7 * zc * half_w / f;
            let xc = rng.range_f64(-x_half, x_half);
            let (size, spread, tries) = match &planned {
                Some(sizes) => {
                    let size = sizes[group];
                    (size, c.group_spread * (size as f64 / 4.0).max(1.0).sqrt(), 400)
                }
                None => (rng.range_usize(c.group_size.0, c.group_size.1), c.group_spread, 30),
            };
            for _ in 0..size {
                // Rejection-sample a free spot near the group centre (large crowds widen the
                // search by 1 % per failed try after the first 30).
                let mut spot = None;
                let mut sigma = spread;
                for t in 0..tries {
                    let x = xc + rng.normal() * sigma;
                    let z = (zc + rng.normal() * sigma).clamp(c.depth.0, c.depth.1);
                    let free = out.iter().all(|p| {
                        ((p.x - x).powi(2) + (p.z - z).powi(2)).sqrt() >= c.min_separation
                    });
                    if free {
                        spot = Some((x, z));
                        break;
                    }
                    if t >= 30 {
                        sigma *= 1.01;
                    }
                }
                let Some((x, z)) = spot else { continue };
                let yaw = group_yaw + rng.normal() * c.yaw_noise;
                let mut pose = base_pose;
                for v in pose.iter_mut().skip(3) {
                    *v += rng.normal() * c.pose_noise;
                }
                pose[..3].copy_from_slice(&global_orient(yaw));
                let mut betas = [0.0; NUM_BETAS];
                for b in betas.iter_mut() {
                    *b = (rng.normal() * c.betas_std).clamp(-2.5, 2.5);
                }
                out.push(Placement { group, canonical, yaw, x, z, pose, betas });
            }
        }
        out
    }

    /// Generates one scene from `rng`.
    pub fn scene(&self, rng: &mut HostRng) -> SyntheticScene {
        let c = &self.config;
        let f = self.focal();
        let (w, h) = (f64::from(c.image_w), f64::from(c.image_h));
        let placements = self.place(rng);
        let n = placements.len();
        let nv = self.smpl.num_vertices();
        let mut people = Vec::with_capacity(n);
        if n == 0 {
            return SyntheticScene {
                people,
                image_w: c.image_w,
                image_h: c.image_h,
                focal: f as f32,
            };
        }
        let pose: Vec<f32> = placements.iter().flat_map(|p| p.pose.map(|v| v as f32)).collect();
        let betas_all: Vec<f32> =
            placements.iter().flat_map(|p| p.betas.map(|v| v as f32)).collect();
        let num_betas = self.smpl.num_betas();
        let mut betas_in = vec![0.0f32; n * num_betas];
        for i in 0..n {
            betas_in[i * num_betas..i * num_betas + NUM_BETAS]
                .copy_from_slice(&betas_all[i * NUM_BETAS..(i + 1) * NUM_BETAS]);
        }
        let out = self.smpl.forward(SmplInput {
            betas: Tensor::<1>::from_floats(betas_in.as_slice(), &self.device)
                .reshape([n, num_betas]),
            pose: Pose::AxisAngle(
                Tensor::<1>::from_floats(pose.as_slice(), &self.device).reshape([n, POSE_DIM]),
            ),
            translation: None,
        });
        let verts: Vec<f32> = out.vertices.into_data().iter::<f32>().collect();
        let joints: Vec<f32> = match out.halpe {
            Some(j) => j.into_data().iter::<f32>().collect(),
            None => vec![0.0; n * NUM_KEYPOINTS * 3],
        };
        let project = |p: [f64; 3]| [f * p[0] / p[2] + w / 2.0, f * p[1] / p[2] + h / 2.0];

        // Geometry: translation, camera-frame joints, keypoints, boxes.
        struct Geo {
            t: [f64; 3],
            sole_y: f64,
            joints_body: Vec<[f32; 3]>,
            joints_cam: Vec<[f32; 3]>,
            verts_body: Vec<[f32; 3]>,
            kp: Vec<[f64; 2]>,
            bbox: [f64; 4],
        }
        let mut geos = Vec::with_capacity(n);
        for (i, pl) in placements.iter().enumerate() {
            let vb: Vec<[f32; 3]> = verts[i * nv * 3..(i + 1) * nv * 3]
                .chunks_exact(3)
                .map(|v| [v[0], v[1], v[2]])
                .collect();
            let jb: Vec<[f32; 3]> = joints[i * NUM_KEYPOINTS * 3..(i + 1) * NUM_KEYPOINTS * 3]
                .chunks_exact(3)
                .map(|v| [v[0], v[1], v[2]])
                .collect();
            let max_y = vb.iter().map(|v| f64::from(v[1])).fold(f64::NEG_INFINITY, f64::max);
            let t = [pl.x, c.ground_y - max_y, pl.z];
            let add = |v: &[f32; 3]| {
                [f64::from(v[0]) + t[0], f64::from(v[1]) + t[1], f64::from(v[2]) + t[2]]
            };
            let jc: Vec<[f64; 3]> = jb.iter().map(add).collect();
            let kp: Vec<[f64; 2]> = jc.iter().map(|&p| project(p)).collect();
            let mut bbox = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
            for q in vb.iter().map(|v| project(add(v))).chain(kp.iter().copied()) {
                bbox[0] = bbox[0].min(q[0]);
                bbox[1] = bbox[1].min(q[1]);
                bbox[2] = bbox[2].max(q[0]);
                bbox[3] = bbox[3].max(q[1]);
            }
            geos.push(Geo {
                t,
                sole_y: max_y + t[1],
                joints_body: jb,
                joints_cam: jc.iter().map(|p| p.map(|v| v as f32)).collect(),
                verts_body: vb,
                kp,
                bbox,
            });
        }

        for (i, (pl, g)) in placements.iter().zip(&geos).enumerate() {
            // Occlusion: a keypoint inside the narrowed box of a nearer person.
            let mut keypoints = Vec::with_capacity(NUM_KEYPOINTS);
            let (mut in_image, mut occluded) = (0usize, 0usize);
            for q in &g.kp {
                let inside = q[0] >= 0.0 && q[0] < w && q[1] >= 0.0 && q[1] < h;
                let hidden = geos.iter().enumerate().any(|(j, o)| {
                    if j == i || o.t[2] >= g.t[2] {
                        return false;
                    }
                    let cx = (o.bbox[0] + o.bbox[2]) / 2.0;
                    let hw = 0.4 * (o.bbox[2] - o.bbox[0]);
                    q[0] >= cx - hw && q[0] <= cx + hw && q[1] >= o.bbox[1] && q[1] <= o.bbox[3]
                });
                let conf = if !inside {
                    0.0
                } else if hidden {
                    in_image += 1;
                    occluded += 1;
                    rng.range_f64(0.0, 0.3)
                } else {
                    in_image += 1;
                    rng.range_f64(0.8, 1.0)
                };
                keypoints.push([q[0] as f32, q[1] as f32, conf as f32]);
            }
            let occlusion = if in_image == 0 { 1.0 } else { occluded as f64 / in_image as f64 };
            let center = [(g.bbox[0] + g.bbox[2]) / 2.0, (g.bbox[1] + g.bbox[3]) / 2.0];
            let side = (g.bbox[2] - g.bbox[0]).max(g.bbox[3] - g.bbox[1]);
            let scale = 1.2 * side / 200.0;

            // Feature: A·e, plus occlusion-scaled noise, with dropped dimensions.
            let mut e = [0.0f32; ENCODING_DIM];
            for (k, v) in pl.pose[3..].iter().enumerate() {
                e[k] = *v as f32;
            }
            e[69] = pl.yaw.cos() as f32;
            e[70] = pl.yaw.sin() as f32;
            for (k, b) in pl.betas.iter().enumerate() {
                e[71 + k] = *b as f32;
            }
            let b = 200.0 * scale;
            e[81] = ((center[0] - w / 2.0) / f) as f32;
            e[82] = ((center[1] - h / 2.0) / f) as f32;
            e[83] = (b / f) as f32;
            let clean = self.encoder.encode(&e);
            let sigma = c.feature_noise * (1.0 + c.occluded_noise_gain * occlusion);
            let drop = (c.feature_drop + c.occluded_drop * occlusion).clamp(0.0, 1.0);
            let mut kept = 0usize;
            let feature: Vec<f32> = clean
                .iter()
                .map(|&x| {
                    let noisy = f64::from(x) + sigma * rng.normal();
                    if rng.bernoulli(drop) {
                        0.0
                    } else {
                        kept += 1;
                        noisy as f32
                    }
                })
                .collect();

            people.push(SyntheticPerson {
                group: pl.group,
                canonical: pl.canonical,
                yaw: pl.yaw,
                pose: pl.pose.iter().map(|&v| v as f32).collect(),
                betas: pl.betas.iter().map(|&v| v as f32).collect(),
                translation: g.t.map(|v| v as f32),
                joints_body: g.joints_body.clone(),
                joints_cam: g.joints_cam.clone(),
                vertices_body: g.verts_body.clone(),
                sole_y: g.sole_y as f32,
                keypoints_2d: keypoints,
                bbox: g.bbox.map(|v| v as f32),
                center: center.map(|v| v as f32),
                scale: scale as f32,
                occlusion: occlusion as f32,
                feature_noise_std: sigma as f32,
                feature_kept: kept as f32 / clean.len() as f32,
                feature,
                feature_clean: clean,
            });
        }
        if c.order == PersonOrder::Boxes {
            // After every random draw, so the order changes nothing else in the scene.
            people.sort_by(|a, b| {
                a.bbox[0].total_cmp(&b.bbox[0]).then(a.bbox[1].total_cmp(&b.bbox[1]))
            });
        }
        SyntheticScene { people, image_w: c.image_w, image_h: c.image_h, focal: f as f32 }
    }
}

/// `total` people split into groups of `lo..=hi` (each size drawn, the last ones adjusted so
/// that no group falls out of the range; needs `total ≥ lo` and `hi ≥ 2·lo − 1`).
fn group_sizes(total: usize, (lo, hi): (usize, usize), rng: &mut HostRng) -> Vec<usize> {
    let mut sizes = Vec::new();
    let mut left = total;
    while left > 0 {
        let mut size = rng.range_usize(lo, hi).min(left);
        let rest = left - size;
        if rest > 0 && rest < lo {
            // the remainder alone would be too small: take it all, or leave exactly `lo`
            size = if left <= hi { left } else { left - lo };
        }
        sizes.push(size);
        left -= size;
    }
    sizes
}

impl SyntheticScene {
    /// The scene as official-format group samples: chunks of at most `slots` people, in the
    /// scene's order (`slots` ≥ the people: the whole scene as one sample), with SMPL ground truth (pose, betas, body-frame Halpe joints with
    /// conf 1), keypoints normalised as `create_data` does, and the **exact** translation as
    /// `cam_t` (the official loader estimates it; here it is known).
    pub fn to_samples(&self, slots: usize, dataset: &str, frame: &str) -> Vec<GroupSample> {
        self.people
            .chunks(slots.max(1))
            .enumerate()
            .map(|(chunk, people)| GroupSample {
                source: SampleSource {
                    dataset: dataset.to_owned(),
                    sequence: String::new(),
                    frame: frame.to_owned(),
                    chunk,
                    first: chunk * slots.max(1),
                },
                image: None,
                img_w: self.image_w as f32,
                img_h: self.image_h as f32,
                joints_layout: JointLayout::Halpe26,
                people: people.iter().map(|p| p.to_sample(self.focal)).collect(),
            })
            .collect()
    }
}

impl SyntheticPerson {
    /// This person as an official-format [`PersonSample`].
    pub fn to_sample(&self, focal: f32) -> PersonSample {
        PersonSample {
            feature: self.feature.clone(),
            bbox: self.bbox,
            center: self.center,
            scale: self.scale,
            focal,
            keypoints_2d: self
                .keypoints_2d
                .iter()
                .map(|q| {
                    [
                        (q[0] - self.center[0]) / KEYPOINT_NORM,
                        (q[1] - self.center[1]) / KEYPOINT_NORM,
                        q[2],
                    ]
                })
                .collect(),
            pose: self.pose.clone(),
            betas: self.betas.clone(),
            joints_3d: self.joints_body.iter().map(|q| [q[0], q[1], q[2], 1.0]).collect(),
            cam_t: self.translation,
            has_smpl: true,
            has_3d: true,
            torso: None,
        }
    }
}

/// The Halpe ankle indices (for ground-contact checks).
pub const ANKLES: [usize; 2] = [halpe::LEFT_ANKLE, halpe::RIGHT_ANKLE];

#[cfg(test)]
mod tests;
