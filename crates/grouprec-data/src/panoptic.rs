//! CMU Panoptic from the toolbox files: per-frame
//! `<seq>/hdPose3d_stage1_coco19/body3DScene_<frame:08>.json` (`bodies[].joints19`: 19 ×
//! `[x, y, z, conf]`, centimetres, world frame) and `<seq>/calibration_<seq>.json` (HD cameras
//! by `name`, `K`, `distCoef` = `[k1, k2, p1, p2, k3]`, `R`, `t` in cm).
//!
//! One [`FrameAnnotation`] per (sequence, frame, camera): sequence = `<seq>`, frame =
//! `<cam>_<frame:08>`, image `<seq>/hdImgs/<cam>/<cam>_<frame:08>.jpg`. Per body:
//! - 3D: `R·X + t`, then cm → m; conf = `c > 0.1` (CRMH's binarisation); stored in the
//!   configured layout — [`JointLayout::Bev14`] (default: BEV's 14 evaluation joints, pelvis =
//!   coco19 BodyCenter), [`JointLayout::Lsp14`] (CRMH's J24 order, the **nose** in LSP's
//!   head-top slot) or the raw [`JointLayout::PanopticCoco19`]. Left / right are the
//!   person's, as coco19 names them (`lShoulder` = index 3).
//! - 2D ([`JointLayout::PanopticCoco19`]): the full projection with OpenCV's distortion model
//!   and `K` (skew included), in pixels of the full-resolution HD image (not CRMH's 832×512
//!   letterbox). Which joints count is [`Visibility2d`]: by default CRMH's preprocessing
//!   (the protocol behind the published Panoptic numbers) — conf 1 for every joint with
//!   `c > 0.1`, wherever it projects; [`Visibility2d::InImage`] also asks for it to be in
//!   front of the camera and inside the image. Bodies with no such joint are skipped.
//! - box: extent of those 2D joints grown by 10 % per side, clamped to the image. CRMH builds
//!   it (and decides whether a body has a valid joint) from its 15 body joints alone, coco19
//!   0–14, so under [`Visibility2d::Crmh`] the eyes and ears (15–18) do not raise its top;
//!   [`Visibility2d::InImage`] uses all 19. A body whose clamped box is empty (nothing of it
//!   projects into the image) cannot be cropped, but CRMH keeps it in the ground truth: it is
//!   kept as [`FrameAnnotation::ground_truth_only`] (no sample; the evaluation counts it as a
//!   person without a prediction).
//!
//! **Distortion.** The toolbox's `projectPoints` (`panutils.py`) overwrites `x` with its
//! distorted value before computing `y`'s tangential term `2·p2·x·y`; here both terms use the
//! undistorted `x`, as OpenCV's model does (the correct form). The difference measured
//! on the evaluation cameras is ≤ 0.034 px.
//!
//! **Not available here:** the *hybrid* H36M-17 joints of GroupRec's own Panoptic protocol
//! (spine, jaw and head come from SMPL fits that CRMH distributes pre-processed): asking for
//! [`JointLayout::H36m17`] is a [`DataError::Unsupported`] pointing at the official
//! `annot/test.pkl` ([`crate::official`]).
//!
//! Frames: `test_frames/<seq>.txt` under the root when present (CRMH's lists: one HD frame
//! number per line), else every `body3DScene_*.json` of the sequence.

use std::path::{Path, PathBuf};

use crate::annotation::{
    Dataset, FrameAnnotation, Intrinsics, JointLayout, Joints3d, Keypoints2d, PersonAnnotation,
    Split,
};
use crate::joints::{COCO19_TO_BEV14, COCO19_TO_LSP14, select};
use crate::values::{json_numbers, read_json};
use crate::{DataError, frame_out_of_range};

/// The four evaluation sequences (Haggling, Mafia, Ultimatum, Pizza).
pub const EVAL_SEQUENCES: [&str; 4] =
    ["160422_haggling1", "160422_mafia2", "160422_ultimatum1", "160906_pizza1"];
/// The two HD cameras of the evaluation protocol.
pub const EVAL_CAMERAS: [&str; 2] = ["00_16", "00_30"];
/// Joint confidence threshold (CRMH: `c > 0.1`).
pub const CONF_THRESHOLD: f64 = 0.1;
/// The coco19 joints CRMH converts (0–14, into its J24 slots); the eyes and ears are dropped.
pub const CRMH_BODY_JOINTS: usize = 15;

/// Which projected joints a Panoptic body's 2D keypoints (and box) use.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Visibility2d {
    /// CRMH's preprocessing: every joint with `c > 0.1`, wherever it projects (CRMH tests
    /// neither the depth nor the image bounds; the box is clamped to the image afterwards).
    #[default]
    Crmh,
    /// Only joints with `c > 0.1` that are in front of the camera and inside the image.
    InImage,
}

/// How to open CMU Panoptic.
#[derive(Debug, Clone, PartialEq)]
pub struct PanopticOptions {
    /// Dataset name.
    pub name: String,
    /// Root holding `<seq>/` directories (and optionally `test_frames/`).
    pub root: PathBuf,
    /// Split (reported only: the protocol is the sequence and frame lists).
    pub split: Split,
    /// Sequences; `None` = [`EVAL_SEQUENCES`].
    pub sequences: Option<Vec<String>>,
    /// HD cameras; `None` = [`EVAL_CAMERAS`].
    pub cameras: Option<Vec<String>>,
    /// Layout of the 3D joints.
    pub joints: JointLayout,
    /// Which joints the 2D keypoints and the box use (default CRMH's).
    pub visibility: Visibility2d,
}

/// One HD camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// 3×3 intrinsics, row-major.
    pub k: [f64; 9],
    /// `[k1, k2, p1, p2, k3]`.
    pub dist: [f64; 5],
    /// World → camera rotation, row-major.
    pub r: [f64; 9],
    /// World → camera translation (cm).
    pub t: [f64; 3],
    /// `[width, height]`.
    pub resolution: [u32; 2],
}

impl Camera {
    /// World point (cm) → camera frame (cm).
    pub fn to_camera(&self, x: [f64; 3]) -> [f64; 3] {
        let r = &self.r;
        std::array::from_fn(|i| {
            r[3 * i] * x[0] + r[3 * i + 1] * x[1] + r[3 * i + 2] * x[2] + self.t[i]
        })
    }

    /// Camera-frame point → pixels (OpenCV distortion, then `K`); `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p[2] <= 0.0 {
            return None;
        }
        self.project_any(p)
    }

    /// [`Self::project`] for any depth but 0 (a point behind the camera lands mirrored, as in
    /// CRMH's projection); `None` when the result is not finite.
    pub fn project_any(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let k = &self.k;
        let px = [k[0] * xd + k[1] * yd + k[2], k[3] * xd + k[4] * yd + k[5]];
        px.iter().all(|v| v.is_finite()).then_some(px)
    }
}

#[derive(Debug, Clone)]
struct Entry {
    sequence: usize,
    camera: usize,
    frame: u32,
}

/// CMU Panoptic frames × cameras.
#[derive(Debug, Clone)]
pub struct Panoptic {
    name: String,
    split: Split,
    root: PathBuf,
    sequences: Vec<String>,
    cameras: Vec<String>,
    /// `[sequence][camera]`.
    calibration: Vec<Vec<Camera>>,
    joints: JointLayout,
    visibility: Visibility2d,
    entries: Vec<Entry>,
}

/// Reads camera `name` from a calibration file.
pub fn read_camera(path: &Path, name: &str) -> Result<Camera, DataError> {
    let doc = read_json(path)?;
    let cameras = doc
        .get("cameras")
        .and_then(|c| c.as_array())
        .ok_or_else(|| DataError::field(path, "calibration", "cameras", "missing or not a list"))?;
    let cam = cameras
        .iter()
        .find(|c| c.get("name").and_then(|n| n.as_str()) == Some(name))
        .ok_or_else(|| {
            DataError::field(path, format!("camera {name}"), "cameras", "no camera of that name")
        })?;
    let record = format!("camera {name}");
    let nums = |field: &str, n: usize| -> Result<Vec<f64>, DataError> {
        let v = cam.get(field).ok_or_else(|| DataError::field(path, &record, field, "missing"))?;
        let x =
            json_numbers(v).ok_or_else(|| DataError::field(path, &record, field, "not numbers"))?;
        if x.len() == n {
            Ok(x)
        } else {
            Err(DataError::field(path, &record, field, format!("{} values, expected {n}", x.len())))
        }
    };
    let arr = |v: Vec<f64>| -> [f64; 9] { std::array::from_fn(|i| v[i]) };
    let res = nums("resolution", 2)?;
    if res.iter().any(|&x| !(x >= 1.0 && x.fract() == 0.0 && x < 1e6)) {
        return Err(DataError::field(
            path,
            &record,
            "resolution",
            format!("{res:?} is not a pixel size"),
        ));
    }
    let dist = nums("distCoef", 5)?;
    let t = nums("t", 3)?;
    Ok(Camera {
        k: arr(nums("K", 9)?),
        dist: std::array::from_fn(|i| dist[i]),
        r: arr(nums("R", 9)?),
        t: [t[0], t[1], t[2]],
        resolution: [res[0] as u32, res[1] as u32],
    })
}

fn scene_path(root: &Path, seq: &str, frame: u32) -> PathBuf {
    root.join(seq).join(format!("hdPose3d_stage1_coco19/body3DScene_{frame:08}.json"))
}

fn frame_list(root: &Path, seq: &str) -> Result<Vec<u32>, DataError> {
    let list = root.join("test_frames").join(format!("{seq}.txt"));
    if list.exists() {
        let text = std::fs::read_to_string(&list).map_err(|e| DataError::io(&list, e))?;
        return text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                let t = l.trim();
                // `np.loadtxt` reads "100" and "100.0" alike.
                t.parse::<u32>()
                    .ok()
                    .or_else(|| {
                        t.parse::<f64>()
                            .ok()
                            .filter(|x| x.fract() == 0.0 && *x >= 0.0)
                            .map(|x| x as u32)
                    })
                    .ok_or_else(|| {
                        DataError::field(
                            &list,
                            format!("line {}", i + 1),
                            "frame",
                            format!("{t:?}"),
                        )
                    })
            })
            .collect();
    }
    let dir = root.join(seq).join("hdPose3d_stage1_coco19");
    let entries = std::fs::read_dir(&dir).map_err(|e| DataError::io(&dir, e))?;
    let mut frames = Vec::new();
    for entry in entries {
        let name = entry.map_err(|e| DataError::io(&dir, e))?.file_name();
        let name = name.to_string_lossy();
        if let Some(n) = name.strip_prefix("body3DScene_").and_then(|s| s.strip_suffix(".json"))
            && let Ok(n) = n.parse()
        {
            frames.push(n);
        }
    }
    frames.sort_unstable();
    Ok(frames)
}

impl Panoptic {
    /// Reads the calibrations and frame lists (bodies are read per frame).
    pub fn open(options: &PanopticOptions) -> Result<Self, DataError> {
        match options.joints {
            JointLayout::Bev14 | JointLayout::Lsp14 | JointLayout::PanopticCoco19 => {}
            JointLayout::H36m17 => {
                return Err(DataError::Unsupported(format!(
                    "{}: the hybrid H36M-17 Panoptic joints (spine, jaw, head from SMPL fits) exist \
                     only in the pre-processed official annotations; use format `official_pkl` with \
                     `Panoptic/annot/test.pkl`, or joints `bev14` / `lsp14` / `panoptic_coco19` here",
                    options.name
                )));
            }
            other => {
                return Err(DataError::Config(format!(
                    "{}: Panoptic joints can be bev14, lsp14 or panoptic_coco19, not {other}",
                    options.name
                )));
            }
        }
        let sequences =
            options.sequences.clone().unwrap_or_else(|| EVAL_SEQUENCES.map(str::to_owned).to_vec());
        let cameras =
            options.cameras.clone().unwrap_or_else(|| EVAL_CAMERAS.map(str::to_owned).to_vec());
        let mut calibration = Vec::new();
        let mut entries = Vec::new();
        for (si, seq) in sequences.iter().enumerate() {
            let calib = options.root.join(seq).join(format!("calibration_{seq}.json"));
            calibration.push(
                cameras.iter().map(|c| read_camera(&calib, c)).collect::<Result<Vec<_>, _>>()?,
            );
            for frame in frame_list(&options.root, seq)? {
                entries.extend((0..cameras.len()).map(|camera| Entry {
                    sequence: si,
                    camera,
                    frame,
                }));
            }
        }
        Ok(Self {
            name: options.name.clone(),
            split: options.split,
            root: options.root.clone(),
            sequences,
            cameras,
            calibration,
            joints: options.joints,
            visibility: options.visibility,
            entries,
        })
    }
}

/// A body of a scene: a person samples are built for, or ground truth only (no box in the
/// image).
enum Body {
    Person(PersonAnnotation),
    GroundTruthOnly(PersonAnnotation),
}

fn body_person(
    path: &Path,
    bi: usize,
    body: &serde_json::Value,
    cam: &Camera,
    layout: JointLayout,
    visibility: Visibility2d,
) -> Result<Option<Body>, DataError> {
    let record = format!("body {bi}");
    let id = match body.get("id") {
        Some(v) => v
            .as_i64()
            .map(|i| i.to_string())
            .ok_or_else(|| DataError::field(path, &record, "id", "not an integer"))?,
        None => return Err(DataError::field(path, &record, "id", "missing")),
    };
    let raw = body
        .get("joints19")
        .ok_or_else(|| DataError::field(path, &record, "joints19", "missing"))?;
    let v = json_numbers(raw)
        .ok_or_else(|| DataError::field(path, &record, "joints19", "not a list of numbers"))?;
    if v.len() != 19 * 4 {
        return Err(DataError::field(
            path,
            &record,
            "joints19",
            format!("{} values, expected 76 (19 × [x, y, z, c])", v.len()),
        ));
    }
    let [w, h] = cam.resolution.map(f64::from);
    let mut j3 = Vec::with_capacity(19);
    let mut kp = Vec::with_capacity(19);
    let mut extent = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for (i, q) in v.chunks_exact(4).enumerate() {
        let pc = cam.to_camera([q[0], q[1], q[2]]);
        let ok = q[3] > CONF_THRESHOLD;
        j3.push([pc[0] / 100.0, pc[1] / 100.0, pc[2] / 100.0, f64::from(u8::from(ok))]);
        let px = match visibility {
            Visibility2d::Crmh => cam.project_any(pc),
            Visibility2d::InImage => cam.project(pc),
        };
        let used = px.filter(|p| {
            ok && match visibility {
                Visibility2d::Crmh => true,
                Visibility2d::InImage => (0.0..w).contains(&p[0]) && (0.0..h).contains(&p[1]),
            }
        });
        let [x, y] = px.unwrap_or([0.0; 2]);
        kp.push([x, y, f64::from(u8::from(used.is_some()))]);
        let boxed = match visibility {
            Visibility2d::Crmh => i < CRMH_BODY_JOINTS,
            Visibility2d::InImage => true,
        };
        if used.is_some() && boxed {
            extent = [extent[0].min(x), extent[1].min(y), extent[2].max(x), extent[3].max(y)];
        }
    }
    if !extent[0].is_finite() {
        return Ok(None);
    }
    let (mx, my) = (0.1 * (extent[2] - extent[0]), 0.1 * (extent[3] - extent[1]));
    let bbox = [
        (extent[0] - mx).clamp(0.0, w),
        (extent[1] - my).clamp(0.0, h),
        (extent[2] + mx).clamp(0.0, w),
        (extent[3] + my).clamp(0.0, h),
    ];
    let points = match layout {
        JointLayout::Bev14 => select(&j3, &COCO19_TO_BEV14),
        JointLayout::Lsp14 => select(&j3, &COCO19_TO_LSP14),
        _ => j3,
    };
    let person = PersonAnnotation {
        id,
        bbox: Some(bbox),
        keypoints_2d: Some(Keypoints2d { layout: JointLayout::PanopticCoco19, points: kp }),
        joints_3d: Some(Joints3d { layout, points }),
        ..Default::default()
    };
    // Nothing of the body projects into the image: an empty box cannot be cropped, but the
    // body stays in the ground truth, as in CRMH's annotation.
    let empty = bbox[2] <= bbox[0] || bbox[3] <= bbox[1];
    Ok(Some(if empty { Body::GroundTruthOnly(person) } else { Body::Person(person) }))
}

impl Dataset for Panoptic {
    fn name(&self) -> &str {
        &self.name
    }

    fn split(&self) -> Split {
        self.split
    }

    fn len(&self) -> usize {
        self.entries.len()
    }

    fn frame(&self, index: usize) -> Result<FrameAnnotation, DataError> {
        let e = self
            .entries
            .get(index)
            .ok_or_else(|| frame_out_of_range(&self.name, index, self.entries.len()))?;
        let (seq, cam_name) = (&self.sequences[e.sequence], &self.cameras[e.camera]);
        let cam = &self.calibration[e.sequence][e.camera];
        let path = scene_path(&self.root, seq, e.frame);
        let doc = read_json(&path)?;
        let bodies = doc
            .get("bodies")
            .and_then(|b| b.as_array())
            .ok_or_else(|| DataError::field(&path, "scene", "bodies", "missing or not a list"))?;
        let (mut people, mut ground_truth_only) = (Vec::new(), Vec::new());
        for (bi, body) in bodies.iter().enumerate() {
            match body_person(&path, bi, body, cam, self.joints, self.visibility)? {
                Some(Body::Person(p)) => people.push(p),
                Some(Body::GroundTruthOnly(p)) => ground_truth_only.push(p),
                None => {}
            }
        }
        Ok(FrameAnnotation {
            dataset: self.name.clone(),
            sequence: seq.clone(),
            frame: format!("{cam_name}_{:08}", e.frame),
            image: Some(
                self.root
                    .join(seq)
                    .join(format!("hdImgs/{cam_name}/{cam_name}_{:08}.jpg", e.frame)),
            ),
            width: cam.resolution[0],
            height: cam.resolution[1],
            intrinsics: Some(Intrinsics { fx: cam.k[0], fy: cam.k[4], cx: cam.k[2], cy: cam.k[5] }),
            people,
            ground_truth_only,
            ..Default::default()
        })
    }
}
