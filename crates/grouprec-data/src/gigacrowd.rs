//! GigaCrowd / LargeCrowd (Crowd3D's `largecrowd.md`): one JSON per scene,
//! `annotations/<scene>.json` = `{"image_shape": {"height", "width"}, "frame_info":
//! {<image name>: [person, …]}}` with person = `{"bbox": [l, t, r, b] (px), "keypoints":
//! [x1, y1, …, x17, y17] (COCO-17, **normalised to 0–1** by W and H) | null, "type": "normal" |
//! "severe_occlusion" | "truncation" | "ghost", "hvip2d": [x, y] | null, "hvip3d": [X, Y, Z] |
//! null, "torso_center": [X, Y, Z] | null}`; scene parameters
//! `params/<scene>/{cam_para.npy (3×3), ground.npy (4: A x + B y + C z + D = 0)}` (also looked
//! up under `params/pre_grounds/<scene>/`, Crowd3D's layout; optional — the test scenes may
//! lack them).
//!
//! Every person is kept; `severe_occlusion` sets [`PersonAnnotation::occluded`] (a "ghost" is a
//! distorted or dislocated body, still a person in the image). Keypoints become pixels with
//! conf 1 (the format has no visibility flag). Frames are the images in name order; images are
//! read from `images/<scene>/<image name>`.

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
    [root.join("params").join(scene), root.join("params/pre_grounds").join(scene)]
        .into_iter()
        .find(|d| d.is_dir())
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
            frames.extend(read_scene(&options.root, &options.name, scene)?);
        }
        Ok(Self { name: options.name.clone(), split: options.split, frames })
    }
}

fn read_scene(root: &Path, name: &str, scene: &str) -> Result<Vec<FrameAnnotation>, DataError> {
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
            image: Some(root.join("images").join(scene).join(image)),
            width,
            height,
            intrinsics,
            ground_plane,
            people: out,
            ..Default::default()
        });
    }
    Ok(frames)
}

frames_dataset!(GigaCrowd);
