//! Rendered crowds: the synthetic generator's scenes drawn as photos, with their ground truth
//! in the official annotation layout, so that the ordinary readers and loader (crops,
//! batching) train a backbone on them end to end (`[data] source = "rendered"`,
//! `grouprec data render`).
//!
//! A scene ([`render_scene`]) is the generator's people (groups sharing pose and orientation,
//! varied shape) as the body model's meshes, each person in their own colours by body part
//! ([`Figure`]: skin on the head with hair behind the ears and above the hairline, a shirt
//! with sleeves to the elbows, skin on the forearms and hands, trousers, shoes), with smooth
//! shading, over a background of sky and a checkered ground plane at the generator's ground
//! height, in half the scenes with a brick wall across the view behind the people, seen by
//! the generator's camera (focal = image diagonal by default, principal point
//! at the centre). People occlude each other through the z-buffer.
//!
//! Ground truth per person: the box of the projected mesh (clipped to the photo), the
//! Halpe-26 keypoints projected from the body's joints — confidence 1 where the keypoint's
//! pixel shows this person in the photo's person-label map, 0 where another person covers it,
//! where nobody does (a joint outside the silhouette) and outside the photo —, the SMPL-style
//! pose and shape, the camera-frame translation and 3D joints. People with fewer than
//! [`MIN_VISIBLE`] visible keypoints are left out (no annotator labels a person they cannot
//! see).
//!
//! On disk ([`write_rendered`]): `<dir>/{train,val,test}/` each an official dataset folder
//! (`images/NNNNN.png`, `annot/train.pkl` for train, `annot/test.pkl` for val and test) with
//! its annotated boxes as a detections file ([`BOXES_FILE`]), and `<dir>/render.json`, the
//! record a later run compares before reusing the folder.

use std::path::{Path, PathBuf};

use grouprec_data::annotation::{
    FrameAnnotation, Intrinsics, JointLayout, Joints3d, Keypoints2d, PersonAnnotation, SmplParams,
};
use grouprec_render::{Camera, Image, Light, MeshInstance, RenderOptions, Scene, Shading, render};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::config::SyntheticData;
use crate::rng::HostRng;
use crate::synthetic::{SyntheticPerson, SyntheticScene};

/// The dataset name of rendered frames (an SMPL dataset for the official loader's rule).
pub const DATASET: &str = "Rendered";

/// Each split's annotated boxes in the COCO results layout (`image_id` = the file name, score
/// 1), the detections file `grouprec infer --boxes` reads.
pub const BOXES_FILE: &str = "boxes.json";

/// People with fewer visible keypoints are not annotated.
pub const MIN_VISIBLE: usize = 4;

/// Version of the rendering below: a folder written by another version is rendered again.
const RENDER_VERSION: u32 = 3;

/// `[data.rendered]`: how the synthetic scenes (`[data.synthetic]`) are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderedData {
    /// Folder of the rendered set: rendered at the first run, reused while its record
    /// matches. Default `output/rendered`.
    pub cache: PathBuf,
    /// Supersampling per axis (default 2).
    pub ssaa: u32,
    /// Seed of the looks (clothing, skin, sky, ground and wall), apart from the scenes'.
    pub look_seed: u64,
}

impl Default for RenderedData {
    fn default() -> Self {
        Self { cache: PathBuf::from("output/rendered"), ssaa: 2, look_seed: 1 }
    }
}

/// One rendered scene.
#[derive(Debug, Clone)]
pub struct RenderedScene {
    /// The photo.
    pub image: image::RgbImage,
    /// Per pixel (row-major): the index of the scene person drawn there, or `u32::MAX`.
    pub labels: Vec<u32>,
    /// The annotated people (visible enough), with `id` = their index in the scene.
    pub people: Vec<PersonAnnotation>,
}

/// A colour drawn from `rng` with each channel in `lo..hi`.
fn colour(rng: &mut HostRng, lo: f64, hi: f64) -> [u8; 3] {
    [0; 3].map(|_| rng.range_f64(lo, hi).round() as u8)
}

/// The colour `t` of the way from `a` to `b` (each channel rounded down).
fn mix(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    [0, 1, 2].map(|k| (f64::from(a[k]) * (1.0 - t) + f64::from(b[k]) * t) as u8)
}

/// A brick wall facing the camera (the plane `z = depth`), standing on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Wall {
    /// Camera-frame depth of the wall (metres), behind every person of the scene.
    depth: f64,
    /// A brick's width and height (metres).
    brick: [f64; 2],
    /// Mortar joints as a fraction of a brick's height.
    mortar: f64,
    brick_colour: [u8; 3],
    mortar_colour: [u8; 3],
    /// Seed of each brick's shade.
    shade_seed: u64,
}

impl Wall {
    /// The wall's colour at the point `(x, y)` of its plane: running bond (every other row
    /// shifted by half a brick), each brick's shade its own.
    fn colour_at(&self, x: f64, y: f64) -> [u8; 3] {
        let [bw, bh] = self.brick;
        let row = (y / bh).floor();
        let shifted = x / bw + if row.rem_euclid(2.0) == 1.0 { 0.5 } else { 0.0 };
        let col = shifted.floor();
        let (fx, fy) = (shifted - col, y / bh - row);
        let joint = self.mortar / 2.0;
        let joint_x = joint * bh / bw;
        if fy < joint || fy > 1.0 - joint || fx < joint_x || fx > 1.0 - joint_x {
            return self.mortar_colour;
        }
        let mut state = self.shade_seed
            ^ (row as i64 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (col as i64 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        let shade = 0.8 + 0.4 * grouprec_rng::unit_f64(grouprec_rng::splitmix64(&mut state));
        self.brick_colour.map(|c| (f64::from(c) * shade).min(255.0) as u8)
    }
}

/// What a scene's background shows: a sky (a vertical gradient) above the horizon, a
/// checkered ground plane `y = ground_y` below, both fading into haze with distance so that
/// far squares do not alias, and in some scenes a brick wall across the view behind the
/// people.
#[derive(Debug, Clone, PartialEq)]
struct Backdrop {
    sky_top: [u8; 3],
    sky_low: [u8; 3],
    ground: [[u8; 3]; 2],
    haze: [u8; 3],
    /// A ground square's side (metres).
    square: f64,
    ground_y: f64,
    wall: Option<Wall>,
}

/// Share of scenes with a wall behind the people.
const WALL_SHARE: f64 = 0.5;

/// Depth (metres) at which the ground and the wall have faded into the haze.
const HAZE_DEPTH: f64 = 60.0;

impl Backdrop {
    /// Draws a backdrop from `rng`; a wall stands 2–12 m behind the farthest of the people,
    /// whose camera-frame depth is `farthest`.
    fn draw(ground_y: f64, farthest: f64, rng: &mut HostRng) -> Self {
        let sky_top = colour(rng, 90.0, 200.0);
        let sky_low = colour(rng, 170.0, 250.0);
        let ground = [colour(rng, 40.0, 150.0), colour(rng, 60.0, 200.0)];
        let haze = colour(rng, 120.0, 200.0);
        let square = rng.range_f64(0.4, 1.2);
        let wall = rng.bernoulli(WALL_SHARE).then(|| {
            let width = rng.range_f64(0.5, 0.9);
            Wall {
                depth: farthest + rng.range_f64(2.0, 12.0),
                brick: [width, width / rng.range_f64(2.0, 3.0)],
                mortar: rng.range_f64(0.08, 0.18),
                brick_colour: colour(rng, 90.0, 200.0),
                mortar_colour: colour(rng, 150.0, 220.0),
                shade_seed: rng.next_u64(),
            }
        });
        Self { sky_top, sky_low, ground, haze, square, ground_y, wall }
    }

    /// The colour seen along the ray `(dx, dy, 1)` at row fraction `t` of the upper half
    /// (0 at the top, 1 at the horizon: the sky's gradient).
    fn colour_at(&self, dx: f64, dy: f64, t: f64) -> [u8; 3] {
        let hazed = |c: [u8; 3], z: f64| mix(c, self.haze, (z / HAZE_DEPTH).min(1.0));
        // The ray meets the ground at depth ground_y / dy (below the horizon only).
        let ground_z = if dy > 1e-6 { self.ground_y / dy } else { f64::INFINITY };
        if let Some(wall) = self.wall.filter(|w| w.depth < ground_z) {
            // Heights on the wall from its foot on the ground, upwards.
            let (x, up) = (dx * wall.depth, self.ground_y - dy * wall.depth);
            return hazed(wall.colour_at(x, up), wall.depth);
        }
        if ground_z.is_finite() {
            let z = ground_z;
            let x = dx * z;
            let cell = ((x / self.square).floor() + (z / self.square).floor()).rem_euclid(2.0);
            return hazed(self.ground[cell as usize], z);
        }
        mix(self.sky_top, self.sky_low, t)
    }

    /// The backdrop as a `w × h` photo seen with `focal` from the centre.
    fn image(&self, w: u32, h: u32, focal: f64) -> Image {
        let (cx, cy) = (f64::from(w) / 2.0, f64::from(h) / 2.0);
        let mut rgba = Vec::with_capacity(w as usize * h as usize * 4);
        for v in 0..h {
            let dy = (f64::from(v) + 0.5 - cy) / focal;
            let t = (f64::from(v) / cy.max(1.0)).clamp(0.0, 1.0);
            for u in 0..w {
                let dx = (f64::from(u) + 0.5 - cx) / focal;
                let c = self.colour_at(dx, dy, t);
                rgba.extend_from_slice(&[c[0], c[1], c[2], 255]);
            }
        }
        Image::from_rgba8(w, h, rgba).unwrap_or_else(|_| Image::filled(w, h, [128, 128, 128, 255]))
    }
}

/// The clothing of a body part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    /// Neck and head: skin, hair behind the ears and above the hairline.
    Head,
    /// Forearms and hands.
    Skin,
    /// Torso and upper arms.
    Shirt,
    /// Pelvis and legs.
    Trousers,
    /// Ankles and feet.
    Shoes,
}

/// Parts drawn per person, in this order.
const PARTS: usize = 6;

/// The body model's faces with the part each belongs to, by the SMPL joint that skins most of
/// its vertices (the surrogate and SMPL share the 24-joint tree).
#[derive(Debug, Clone)]
pub struct Figure {
    faces: Vec<[u32; 3]>,
    parts: Vec<Part>,
}

impl Figure {
    /// The figure of `data`.
    pub fn new(data: &grouprec_smpl::SmplData) -> Self {
        let joints = data.parents.len().max(1);
        let part_of = |v: usize| {
            let w = data.weights.get(v * joints..(v + 1) * joints).unwrap_or(&[]);
            let j = (0..w.len()).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap_or(0);
            match j {
                12 | 15 => Part::Head,
                18..=23 => Part::Skin,
                3 | 6 | 9 | 13 | 14 | 16 | 17 => Part::Shirt,
                7 | 8 | 10 | 11 => Part::Shoes,
                _ => Part::Trousers,
            }
        };
        let parts = data
            .faces
            .iter()
            .map(|f| {
                let p = f.map(|i| part_of(i as usize));
                // The part of two of its corners, else the first's.
                if p[1] == p[2] { p[1] } else { p[0] }
            })
            .collect();
        Self { faces: data.faces.clone(), parts }
    }

    /// Every face of the body.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// The faces of one person by what they are drawn in: face skin, hair, arm skin, shirt,
    /// trousers, shoes (camera frame, y down). Hair tells a face from the back of a head:
    /// without it a person facing the camera and one facing away differ only in shading.
    fn split(&self, p: &SyntheticPerson) -> [Vec<[u32; 3]>; PARTS] {
        let joint = |k: usize| p.joints_body.get(k).copied().unwrap_or([0.0; 3]);
        // Halpe-26: 0 nose, 3/4 ears, 18 neck.
        let ears = [0, 1, 2].map(|a| (joint(3)[a] + joint(4)[a]) / 2.0);
        let unit = |v: [f32; 3]| {
            let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-6);
            v.map(|x| x / n)
        };
        let forward = unit([0, 1, 2].map(|a| joint(0)[a] - ears[a]));
        let up = unit([0, 1, 2].map(|a| ears[a] - joint(18)[a]));
        let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let mut out: [Vec<[u32; 3]>; PARTS] = Default::default();
        for (f, part) in self.faces.iter().zip(&self.parts) {
            let k = match part {
                Part::Head => {
                    let mut c = [0.0f32; 3];
                    for &i in f {
                        let v = p.vertices_body.get(i as usize).copied().unwrap_or([0.0; 3]);
                        for a in 0..3 {
                            c[a] += v[a] / 3.0 - ears[a] / 3.0;
                        }
                    }
                    let hair =
                        dot(c, up) > HAIRLINE || (dot(c, forward) < 0.0 && dot(c, up) > -HAIRLINE);
                    usize::from(hair)
                }
                Part::Skin => 2,
                Part::Shirt => 3,
                Part::Trousers => 4,
                Part::Shoes => 5,
            };
            out[k].push(*f);
        }
        out
    }
}

/// Height of the hairline above the ears (m); hair behind the ears reaches as far below them.
const HAIRLINE: f32 = 0.05;

/// Draws `scene` (the people as `figure`s; the ground at `ground_y`), its looks from `look`.
pub fn render_scene(
    scene: &SyntheticScene,
    figure: &Figure,
    ground_y: f64,
    look: &mut HostRng,
    ssaa: u32,
) -> Result<RenderedScene, TrainError> {
    let (w, h) = (scene.image_w, scene.image_h);
    let focal = f64::from(scene.focal);
    let bad = |e: grouprec_render::Error| {
        TrainError::Data(grouprec_data::DataError::Batch(format!("rendering a scene: {e}")))
    };
    let farthest = scene.people.iter().map(|p| f64::from(p.translation[2])).fold(0.0, f64::max);
    let bg = Backdrop::draw(ground_y, farthest, look).image(w, h, focal);
    let camera = Camera::pinhole(scene.focal, w, h);
    let placed: Vec<Vec<[f32; 3]>> = scene
        .people
        .iter()
        .map(|p| {
            let t = p.translation;
            p.vertices_body.iter().map(|v| [v[0] + t[0], v[1] + t[1], v[2] + t[2]]).collect()
        })
        .collect();
    let faces = figure.faces();
    let parts: Vec<[Vec<[u32; 3]>; PARTS]> = scene.people.iter().map(|p| figure.split(p)).collect();
    let mut meshes = Vec::new();
    for (verts, parts) in placed.iter().zip(&parts) {
        // Skin between a light and a dark tone; clothes any colour.
        let t = look.uniform_f64();
        let skin = [0, 1, 2].map(|k| {
            let (light, dark) = ([255.0, 220.0, 185.0][k], [90.0, 56.0, 37.0][k]);
            (light * (1.0 - t) + dark * t) as u8
        });
        // Hair from black through browns to blond.
        let h = look.uniform_f64();
        let hair = [0, 1, 2].map(|k| {
            let (dark, fair) = ([25.0, 20.0, 15.0][k], [200.0, 170.0, 110.0][k]);
            (dark * (1.0 - h) + fair * h * h) as u8
        });
        let shoes = colour(look, 10.0, 90.0);
        let colours =
            [skin, hair, skin, colour(look, 20.0, 235.0), colour(look, 20.0, 200.0), shoes];
        for (part, c) in parts.iter().zip(colours) {
            meshes.push(MeshInstance { vertices: verts, faces: part, colour: c });
        }
    }
    let options = RenderOptions { alpha: 1.0, ssaa: ssaa.max(1), ..RenderOptions::default() };
    let photo = render(&Scene { meshes }, &camera, &options, Some(&bg)).map_err(bad)?;
    // The label map: every person in a colour that is its index + 1, unlit.
    let exact = RenderOptions {
        alpha: 1.0,
        ssaa: 1,
        shading: Shading::Flat,
        light: Light { direction: [0.0, 0.0, -1.0], ambient: 1.0, diffuse: 0.0 },
        canvas: [0, 0, 0, 255],
    };
    let ids = Scene {
        meshes: placed
            .iter()
            .enumerate()
            .map(|(i, verts)| {
                let k = i as u32 + 1;
                MeshInstance {
                    vertices: verts,
                    faces,
                    colour: [(k & 255) as u8, ((k >> 8) & 255) as u8, ((k >> 16) & 255) as u8],
                }
            })
            .collect(),
    };
    let id_image = render(&ids, &camera, &exact, None).map_err(bad)?;
    let labels: Vec<u32> = id_image
        .as_rgba8()
        .chunks_exact(4)
        .map(|p| {
            let k = u32::from(p[0]) | (u32::from(p[1]) << 8) | (u32::from(p[2]) << 16);
            k.checked_sub(1).unwrap_or(u32::MAX)
        })
        .collect();
    let (cx, cy) = (f64::from(w) / 2.0, f64::from(h) / 2.0);
    let mut people = Vec::new();
    for (i, (p, verts)) in scene.people.iter().zip(&placed).enumerate() {
        let project = |q: [f32; 3]| {
            let z = f64::from(q[2]).max(1e-6);
            [focal * f64::from(q[0]) / z + cx, focal * f64::from(q[1]) / z + cy]
        };
        let points: Vec<[f64; 3]> = p
            .joints_cam
            .iter()
            .map(|&j| {
                let [u, v] = project(j);
                let inside = u >= 0.0 && v >= 0.0 && u < f64::from(w) && v < f64::from(h);
                let seen =
                    inside && labels.get(v as usize * w as usize + u as usize) == Some(&(i as u32));
                [u, v, if seen { 1.0 } else { 0.0 }]
            })
            .collect();
        if points.iter().filter(|k| k[2] > 0.0).count() < MIN_VISIBLE {
            continue;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &v in verts {
            let q = project(v);
            for a in 0..2 {
                lo[a] = lo[a].min(q[a]);
                hi[a] = hi[a].max(q[a]);
            }
        }
        let bbox = [
            lo[0].max(0.0),
            lo[1].max(0.0),
            hi[0].min(f64::from(w) - 1.0),
            hi[1].min(f64::from(h) - 1.0),
        ];
        people.push(PersonAnnotation {
            id: i.to_string(),
            bbox: Some(bbox),
            keypoints_2d: Some(Keypoints2d { layout: JointLayout::Halpe26, points }),
            joints_3d: Some(Joints3d {
                layout: JointLayout::Halpe26,
                points: p
                    .joints_cam
                    .iter()
                    .map(|j| [f64::from(j[0]), f64::from(j[1]), f64::from(j[2]), 1.0])
                    .collect(),
            }),
            smpl: Some(SmplParams {
                pose: p.pose.iter().map(|&x| f64::from(x)).collect(),
                betas: p.betas.iter().map(|&x| f64::from(x)).collect(),
                translation: Some(p.translation.map(f64::from)),
            }),
            focal: Some(focal),
            ..Default::default()
        });
    }
    let rgb: Vec<u8> = photo.as_rgba8().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let image = image::RgbImage::from_raw(w, h, rgb).ok_or_else(|| {
        TrainError::Data(grouprec_data::DataError::Batch("rendered photo size".into()))
    })?;
    Ok(RenderedScene { image, labels, people })
}

/// What `render.json` records; a folder whose record differs is rendered again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderRecord {
    /// [`RENDER_VERSION`].
    pub version: u32,
    /// The scenes.
    pub synthetic: SyntheticData,
    /// Supersampling.
    pub ssaa: u32,
    /// Seed of the looks.
    pub look_seed: u64,
}

/// What [`write_rendered`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSummary {
    /// The three dataset folders: train, val, test.
    pub splits: [PathBuf; 3],
    /// Frames and annotated people per split.
    pub counts: [(usize, usize); 3],
    /// False when the folder already held this rendering.
    pub rendered: bool,
}

/// The dataset folder of each split under `dir`.
pub fn split_dirs(dir: &Path) -> [PathBuf; 3] {
    ["train", "val", "test"].map(|s| dir.join(s))
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io { path: path.to_owned(), source }
}

/// Renders the synthetic splits of `synthetic` into `rendered.cache` (see the module docs),
/// unless the folder already holds this rendering; `progress(done, total)` after each scene.
pub fn write_rendered(
    synthetic: &SyntheticData,
    rendered: &RenderedData,
    body: &grouprec_smpl::BodyModel,
    device: &burn::prelude::Device,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderSummary, TrainError> {
    let dir = &rendered.cache;
    let record = RenderRecord {
        version: RENDER_VERSION,
        synthetic: synthetic.clone(),
        ssaa: rendered.ssaa,
        look_seed: rendered.look_seed,
    };
    let record_path = dir.join("render.json");
    let splits = split_dirs(dir);
    if let Ok(bytes) = std::fs::read(&record_path)
        && serde_json::from_slice::<RenderRecord>(&bytes).ok().as_ref() == Some(&record)
    {
        let counts = [0, 1, 2].map(|k| count(&splits[k], k == 0).unwrap_or((0, 0)));
        return Ok(RenderSummary { splits, counts, rendered: false });
    }
    let _ = std::fs::remove_file(&record_path);
    let generator =
        crate::synthetic::CrowdGenerator::new(synthetic.generator.clone(), body, device)?;
    let figure = Figure::new(&body.data);
    let mut scenes_rng = HostRng::seeded(synthetic.seed);
    let mut look = HostRng::seeded(rendered.look_seed);
    let sizes = [synthetic.train_scenes, synthetic.val_scenes, synthetic.test_scenes];
    let total: usize = sizes.iter().sum();
    let mut done = 0;
    let mut counts = [(0, 0); 3];
    for (k, (&n, split_dir)) in sizes.iter().zip(&splits).enumerate() {
        // The same streams as `synthetic_scenes`: the rendered scenes are the synthetic ones.
        let mut r = scenes_rng.fork();
        let mut frames = Vec::with_capacity(n);
        let mut boxes = Vec::new();
        for i in 0..n {
            let scene = generator.scene(&mut r);
            let drawn = render_scene(
                &scene,
                &figure,
                synthetic.generator.ground_y,
                &mut look,
                rendered.ssaa,
            )?;
            let path = split_dir.join("images").join(format!("{i:05}.png"));
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).map_err(io(parent))?;
            }
            let mut png = std::io::Cursor::new(Vec::new());
            drawn
                .image
                .write_to(&mut png, image::ImageFormat::Png)
                .map_err(|e| TrainError::File { path: path.clone(), message: e.to_string() })?;
            grouprec_io::write_atomic(&path, png.get_ref())
                .map_err(|e| TrainError::Io { path: e.path, source: e.source })?;
            counts[k].1 += drawn.people.len();
            for b in drawn.people.iter().filter_map(|p| p.bbox) {
                boxes.push(serde_json::json!({
                    "image_id": format!("{i:05}.png"),
                    "category_id": 1,
                    "bbox": [b[0], b[1], b[2] - b[0], b[3] - b[1]],
                    "score": 1.0,
                }));
            }
            frames.push(FrameAnnotation {
                dataset: DATASET.into(),
                sequence: "0".into(),
                frame: i.to_string(),
                image: Some(path),
                width: scene.image_w,
                height: scene.image_h,
                intrinsics: Some(Intrinsics {
                    fx: f64::from(scene.focal),
                    fy: f64::from(scene.focal),
                    cx: f64::from(scene.image_w) / 2.0,
                    cy: f64::from(scene.image_h) / 2.0,
                }),
                people: drawn.people,
                ..Default::default()
            });
            done += 1;
            progress(done, total);
        }
        counts[k].0 = frames.len();
        let split = if k == 0 { "annot/train.pkl" } else { "annot/test.pkl" };
        grouprec_data::official::write::write_official_pkl(
            &split_dir.join(split),
            split_dir,
            &[frames],
        )?;
        // The annotated boxes as a detections file, for `grouprec infer --boxes` (no person
        // detector is trained on these photos).
        let boxes_path = split_dir.join(BOXES_FILE);
        let bytes = serde_json::to_vec(&boxes)
            .map_err(|e| TrainError::File { path: boxes_path.clone(), message: e.to_string() })?;
        grouprec_io::write_atomic(&boxes_path, &bytes)
            .map_err(|e| TrainError::Io { path: e.path, source: e.source })?;
    }
    let bytes = serde_json::to_vec_pretty(&record)
        .map_err(|e| TrainError::File { path: record_path.clone(), message: e.to_string() })?;
    grouprec_io::write_atomic(&record_path, &bytes)
        .map_err(|e| TrainError::Io { path: e.path, source: e.source })?;
    Ok(RenderSummary { splits, counts, rendered: true })
}

/// Frames and people of a written split.
fn count(dir: &Path, train: bool) -> Result<(usize, usize), TrainError> {
    use grouprec_data::annotation::{Dataset, Split};
    let split = if train { Split::Train } else { Split::Test };
    let pkl = grouprec_data::official::OfficialPkl::open_dir(DATASET, dir, split)?;
    let mut people = 0;
    for i in 0..pkl.len() {
        people += pkl.frame(i)?.people.len();
    }
    Ok((pkl.len(), people))
}

#[cfg(test)]
#[path = "rendered_tests.rs"]
mod tests;
