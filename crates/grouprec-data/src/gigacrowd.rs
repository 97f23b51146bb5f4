//! GigaCrowd / LargeCrowd (Crowd3D's `largecrowd.md`): one JSON per scene,
//! `annotations/<scene>.json` = `{"image_shape": {"height", "width"}, "frame_info":
//! {<image name>: [person, …]}}` with person = `{"bbox": [l, t, r, b] (px), "keypoints":
//! [x1, y1, …, x17, y17] (COCO-17, **normalised to 0–1** by W and H) | null, "type": "normal" |
//! "severe_occlusion" | "truncation" | "ghost", "hvip2d": [x, y] | null, "hvip3d": [X, Y, Z] |
//! null, "torso_center": [X, Y, Z] | null}`; scene parameters
//! `params/<scene>/{cam_para.npy (3×3), ground.npy (4: A x + B y + C z + D = 0)}` (also looked
//! up under `params/pre_grounds/<scene>/` and Crowd3D's
//! `params/pre_grounds/ground_info_predict_1106/<scene>/`; optional — the test scenes may lack
//! them).
//!
//! Every person is kept; `severe_occlusion` sets [`PersonAnnotation::occluded`] (a "ghost" is a
//! distorted or dislocated body, still a person in the image). Keypoints become pixels with
//! conf 1 (the format has no visibility flag). Frames are the images in name order; images are
//! read from `images/<split>/<scene>/<image name>` when that folder exists (Crowd3D's own code
//! reads `images/test/<scene>/`), else `images/<scene>/<image name>`.
//!
//! **Units.** Crowd3D's docs give every coordinate as a float in 0–1; the keypoints always are.
//! Boxes and `hvip2d` are accepted in either unit, decided per scene: a scene whose every box
//! (every `hvip2d`) lies within `[-1, 1]` is normalised and scaled by the image size (no pixel
//! box of a person fits in 1 px); a scene mixing both is an error naming a person of each.

use std::path::{Path, PathBuf};

use crate::DataError;
use crate::annotation::{
    FrameAnnotation, Intrinsics, JointLayout, Keypoints2d, PersonAnnotation, Split,
};
use crate::values::{json_fixed, json_fixed_opt, json_numbers, read_json, read_npy};

/// How to open GigaCrowd / LargeCrowd.
#[derive(Debug, Clone, PartialEq)]
pub struct GigaCrowdOptions {
    /// Dataset name.
    pub name: String,
    /// Root holding `annotations/`, `params/`, `images/`.
    pub root: PathBuf,
    /// Split (reported only).
    pub split: Split,
    /// Scenes; `None` = every `annotations/*.json`.
    pub scenes: Option<Vec<String>>,
}

/// GigaCrowd frames, decoded at construction.
#[derive(Debug, Clone)]
pub struct GigaCrowd {
    name: String,
    split: Split,
    frames: Vec<FrameAnnotation>,
}

fn scene_params(root: &Path, scene: &str) -> Option<PathBuf> {
    [
        root.join("params").join(scene),
        root.join("params/pre_grounds").join(scene),
        root.join("params/pre_grounds/ground_info_predict_1106").join(scene),
    ]
    .into_iter()
    .find(|d| d.is_dir())
}

/// The scene's image folder: `images/<split>/<scene>` (Crowd3D) when it exists, else
/// `images/<scene>`.
fn image_dir(root: &Path, split: Split, scene: &str) -> PathBuf {
    let split_dir = root.join("images").join(split.to_string()).join(scene);
    if split_dir.is_dir() { split_dir } else { root.join("images").join(scene) }
}

/// Whether a scene's values of one field (boxes, or hvip2d) are normalised: `Ok(true)` when
/// every value lies in `[-1, 1]`, `Ok(false)` when none of the records does; a mix is an error.
fn normalised(path: &Path, field: &str, records: &[(String, Vec<f64>)]) -> Result<bool, DataError> {
    let small = |v: &[f64]| v.iter().all(|x| x.abs() <= 1.0);
    let (a, b) = (records.iter().find(|r| small(&r.1)), records.iter().find(|r| !small(&r.1)));
    match (a, b) {
        (Some(n), Some(p)) => Err(DataError::field(
            path,
            &n.0,
            field,
            format!(
                "{:?} is normalised (all within [-1, 1]) but {} has {:?} in pixels: one unit \
                 per scene",
                n.1, p.0, p.1
            ),
        )),
        (Some(_), None) => Ok(true),
        _ => Ok(false),
    }
}

impl GigaCrowd {
    /// Reads every selected scene.
    pub fn open(options: &GigaCrowdOptions) -> Result<Self, DataError> {
        let dir = options.root.join("annotations");
        let scenes = match &options.scenes {
            Some(s) => s.clone(),
            None => {
                let mut names = Vec::new();
                for entry in std::fs::read_dir(&dir).map_err(|e| DataError::io(&dir, e))? {
                    let path = entry.map_err(|e| DataError::io(&dir, e))?.path();
                    if path.extension().and_then(|e| e.to_str()) == Some("json")
                        && let Some(stem) = path.file_stem().and_then(|s| s.to_str())
                    {
                        names.push(stem.to_owned());
                    }
                }
                names.sort();
                names
            }
        };
        let mut frames = Vec::new();
        for scene in &scenes {
            frames.extend(read_scene(&options.root, &options.name, options.split, scene)?);
        }
        Ok(Self { name: options.name.clone(), split: options.split, frames })
    }
}

fn read_scene(
    root: &Path,
    name: &str,
    split: Split,
    scene: &str,
) -> Result<Vec<FrameAnnotation>, DataError> {
    let path = root.join("annotations").join(format!("{scene}.json"));
    let doc = read_json(&path)?;
    let shape = doc
        .get("image_shape")
        .ok_or_else(|| DataError::field(&path, "scene", "image_shape", "missing"))?;
    let dim = |k: &str| {
        shape
            .get(k)
            .and_then(|v| v.as_u64())
            .filter(|&v| v >= 1 && v <= u64::from(u32::MAX))
            .map(|v| v as u32)
            .ok_or_else(|| {
                DataError::field(&path, "image_shape", k, "missing or not a positive integer")
            })
    };
    let (width, height) = (dim("width")?, dim("height")?);
    let (mut intrinsics, mut ground_plane) = (None, None);
    if let Some(params) = scene_params(root, scene) {
        let cam = params.join("cam_para.npy");
        if cam.exists() {
            let k = read_npy(&cam)?;
            if k.data.len() != 9 {
                return Err(DataError::field(
                    &cam,
                    "array",
                    "shape",
                    format!("{:?}, expected [3, 3]", k.shape),
                ));
            }
            intrinsics =
                Some(Intrinsics { fx: k.data[0], fy: k.data[4], cx: k.data[2], cy: k.data[5] });
        }
        let g = params.join("ground.npy");
        if g.exists() {
            let p = read_npy(&g)?;
            let plane: [f64; 4] = p.data.clone().try_into().map_err(|_| {
                DataError::field(&g, "array", "shape", format!("{:?}, expected [4]", p.shape))
            })?;
            ground_plane = Some(plane);
        }
    }
    let info = doc.get("frame_info").and_then(|f| f.as_object()).ok_or_else(|| {
        DataError::field(&path, "scene", "frame_info", "missing or not an object")
    })?;
    let (w, h) = (f64::from(width), f64::from(height));
    let images = image_dir(root, split, scene);
    let mut frames = Vec::with_capacity(info.len());
    for (image, people) in info {
        let list = people.as_array().ok_or_else(|| {
            DataError::field(&path, format!("image {image}"), "frame_info", "not a list of people")
        })?;
        let mut out = Vec::with_capacity(list.len());
        for (k, p) in list.iter().enumerate() {
            let record = format!("image {image} person {k}");
            let bbox = json_fixed::<4>(&path, &record, p, "bbox")?;
            let keypoints = match p.get("keypoints") {
                None | Some(serde_json::Value::Null) => None,
                Some(v) => {
                    let n = json_numbers(v).ok_or_else(|| {
                        DataError::field(&path, &record, "keypoints", "not a list of numbers")
                    })?;
                    if n.len() != 34 {
                        return Err(DataError::field(
                            &path,
                            &record,
                            "keypoints",
                            format!("{} values, expected 34", n.len()),
                        ));
                    }
                    Some(Keypoints2d {
                        layout: JointLayout::Coco17,
                        points: n.chunks_exact(2).map(|q| [q[0] * w, q[1] * h, 1.0]).collect(),
                    })
                }
            };
            let kind = p.get("type").and_then(|t| t.as_str()).ok_or_else(|| {
                DataError::field(&path, &record, "type", "missing or not a string")
            })?;
            if !matches!(kind, "normal" | "severe_occlusion" | "truncation" | "ghost") {
                return Err(DataError::field(
                    &path,
                    &record,
                    "type",
                    format!("unknown type {kind:?}"),
                ));
            }
            out.push(PersonAnnotation {
                id: k.to_string(),
                bbox: Some(bbox),
                keypoints_2d: keypoints,
                hvip: json_fixed_opt::<2>(&path, &record, p, "hvip2d")?,
                hvip_3d: json_fixed_opt::<3>(&path, &record, p, "hvip3d")?,
                torso_center: json_fixed_opt::<3>(&path, &record, p, "torso_center")?,
                occluded: kind == "severe_occlusion",
                ..Default::default()
            });
        }
        frames.push(FrameAnnotation {
            dataset: name.to_owned(),
            sequence: scene.to_owned(),
            frame: image.clone(),
            image: Some(images.join(image)),
            width,
            height,
            intrinsics,
            ground_plane,
            people: out,
            ..Default::default()
        });
    }
    scale_normalised(&path, &mut frames, w, h)?;
    Ok(frames)
}

/// Scales a scene's normalised boxes and `hvip2d` to pixels (see the module docs).
fn scale_normalised(
    path: &Path,
    frames: &mut [FrameAnnotation],
    w: f64,
    h: f64,
) -> Result<(), DataError> {
    let record = |f: &FrameAnnotation, k: usize| format!("image {} person {k}", f.frame);
    let people =
        || frames.iter().flat_map(|f| f.people.iter().enumerate().map(move |(k, p)| (f, k, p)));
    let boxes: Vec<(String, Vec<f64>)> =
        people().filter_map(|(f, k, p)| Some((record(f, k), p.bbox?.to_vec()))).collect();
    let hvips: Vec<(String, Vec<f64>)> =
        people().filter_map(|(f, k, p)| Some((record(f, k), p.hvip?.to_vec()))).collect();
    let (scale_boxes, scale_hvip) =
        (normalised(path, "bbox", &boxes)?, normalised(path, "hvip2d", &hvips)?);
    for p in frames.iter_mut().flat_map(|f| f.people.iter_mut()) {
        if scale_boxes && let Some(b) = &mut p.bbox {
            *b = [b[0] * w, b[1] * h, b[2] * w, b[3] * h];
        }
        if scale_hvip && let Some(v) = &mut p.hvip {
            *v = [v[0] * w, v[1] * h];
        }
    }
    Ok(())
}

frames_dataset!(GigaCrowd);
