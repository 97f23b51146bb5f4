//! COCO and CrowdPose keypoint annotations: `images[{id, file_name,
//! height, width[, crowdIndex]}]`, `annotations[{id, image_id, category_id, keypoints: [x, y,
//! v] × J, num_keypoints, bbox: [x, y, w, h], iscrowd}]` with J = 17 (COCO) or 14 (CrowdPose).
//!
//! One frame per entry of `images`, in file order (images without people included).
//! Annotations with `iscrowd = 1` (crowd regions, not people) and with no labelled keypoint
//! (`num_keypoints = 0`) are dropped, as keypoint training sets do. Visibility `v` (0
//! unlabelled, 1 labelled but occluded, 2 visible) becomes conf `v > 0`; boxes become
//! `[x, y, x + w, y + h]`. CrowdPose's `crowdIndex` goes to [`FrameAnnotation::crowd_index`].
//!
//! File locations when `root` is a directory: COCO
//! `annotations/person_keypoints_<split>2017.json` with images in `<split>2017/`; CrowdPose
//! `json/crowdpose_<split>.json` with images in `images/`. When `root` is the JSON file itself,
//! images are looked up beside it unless an image directory is given.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::DataError;
use crate::annotation::{FrameAnnotation, JointLayout, Keypoints2d, PersonAnnotation, Split};
use crate::values::{json_fixed, json_numbers, read_json};

/// COCO-17 or CrowdPose-14.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KeypointFormat {
    /// COCO person keypoints (17 joints).
    Coco,
    /// CrowdPose (14 joints).
    CrowdPose,
}

impl KeypointFormat {
    /// The joint layout.
    pub fn layout(self) -> JointLayout {
        match self {
            Self::Coco => JointLayout::Coco17,
            Self::CrowdPose => JointLayout::CrowdPose14,
        }
    }
}

/// How to open a keypoint JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct CocoOptions {
    /// Dataset name.
    pub name: String,
    /// Dataset directory or the annotation JSON.
    pub root: PathBuf,
    /// Split.
    pub split: Split,
    /// COCO or CrowdPose.
    pub format: KeypointFormat,
    /// Image directory override.
    pub images: Option<PathBuf>,
}

/// The annotation file and image directory of `options`.
pub fn locate(options: &CocoOptions) -> (PathBuf, PathBuf) {
    let split = options.split.to_string();
    let (file, images) = if options.root.is_file() {
        let dir = options.root.parent().map_or_else(PathBuf::new, Path::to_owned);
        (options.root.clone(), dir)
    } else {
        match options.format {
            KeypointFormat::Coco => (
                options.root.join(format!("annotations/person_keypoints_{split}2017.json")),
                options.root.join(format!("{split}2017")),
            ),
            KeypointFormat::CrowdPose => (
                options.root.join(format!("json/crowdpose_{split}.json")),
                options.root.join("images"),
            ),
        }
    };
    (file, options.images.clone().unwrap_or(images))
}

/// COCO / CrowdPose frames, decoded at construction.
#[derive(Debug, Clone)]
pub struct CocoKeypoints {
    name: String,
    split: Split,
    frames: Vec<FrameAnnotation>,
}

fn id_of(v: Option<&serde_json::Value>) -> Option<String> {
    match v? {
        serde_json::Value::Number(n) => {
            Some(n.as_i64().map_or_else(|| n.to_string(), |i| i.to_string()))
        }
        serde_json::Value::String(s) => Some(s.clone()),
        _ => None,
    }
}

impl CocoKeypoints {
    /// Reads the annotation file.
    pub fn open(options: &CocoOptions) -> Result<Self, DataError> {
        let (file, image_dir) = locate(options);
        let doc = read_json(&file)?;
        let joints = options.format.layout().len();
        let images = doc.get("images").and_then(|v| v.as_array()).ok_or_else(|| {
            DataError::field(&file, "document", "images", "missing or not a list")
        })?;
        let annotations = doc.get("annotations").and_then(|v| v.as_array()).ok_or_else(|| {
            DataError::field(&file, "document", "annotations", "missing or not a list")
        })?;
        let mut people: HashMap<String, Vec<PersonAnnotation>> = HashMap::new();
        for (ai, a) in annotations.iter().enumerate() {
            let aid = id_of(a.get("id")).unwrap_or_else(|| ai.to_string());
            let record = format!("annotation {aid}");
            let image_id = id_of(a.get("image_id"))
                .ok_or_else(|| DataError::field(&file, &record, "image_id", "missing"))?;
            if a.get("category_id").and_then(|c| c.as_i64()).is_some_and(|c| c != 1) {
                continue;
            }
            if a.get("iscrowd").and_then(|c| c.as_i64()).unwrap_or(0) != 0 {
                continue;
            }
            let kp_value = a
                .get("keypoints")
                .ok_or_else(|| DataError::field(&file, &record, "keypoints", "missing"))?;
            let kp = json_numbers(kp_value).ok_or_else(|| {
                DataError::field(&file, &record, "keypoints", "not a list of numbers")
            })?;
            if kp.len() != 3 * joints {
                return Err(DataError::field(
                    &file,
                    &record,
                    "keypoints",
                    format!("{} values, expected {}", kp.len(), 3 * joints),
                ));
            }
            let labelled = kp.chunks_exact(3).filter(|q| q[2] > 0.0).count();
            let num =
                a.get("num_keypoints").and_then(|n| n.as_u64()).map_or(labelled, |n| n as usize);
            if num == 0 {
                continue;
            }
            let [x, y, w, h] = json_fixed::<4>(&file, &record, a, "bbox")?;
            people.entry(image_id).or_default().push(PersonAnnotation {
                id: aid,
                bbox: Some([x, y, x + w, y + h]),
                keypoints_2d: Some(Keypoints2d {
                    layout: options.format.layout(),
                    points: kp
                        .chunks_exact(3)
                        .map(|q| [q[0], q[1], f64::from(u8::from(q[2] > 0.0))])
                        .collect(),
                }),
                ..Default::default()
            });
        }
        let mut frames = Vec::with_capacity(images.len());
        for (ii, img) in images.iter().enumerate() {
            let id = id_of(img.get("id"))
                .ok_or_else(|| DataError::field(&file, format!("image {ii}"), "id", "missing"))?;
            let record = format!("image {id}");
            let name = img.get("file_name").and_then(|v| v.as_str()).ok_or_else(|| {
                DataError::field(&file, &record, "file_name", "missing or not a string")
            })?;
            let dim = |k: &str| {
                img.get(k)
                    .and_then(|v| v.as_u64())
                    .filter(|&v| v >= 1 && v <= u64::from(u32::MAX))
                    .map(|v| v as u32)
                    .ok_or_else(|| {
                        DataError::field(&file, &record, k, "missing or not a positive integer")
                    })
            };
            frames.push(FrameAnnotation {
                dataset: options.name.clone(),
                sequence: String::new(),
                frame: id.clone(),
                image: Some(crate::values::join(&image_dir, name)),
                width: dim("width")?,
                height: dim("height")?,
                crowd_index: img.get("crowdIndex").and_then(|v| v.as_f64()),
                people: people.remove(&id).unwrap_or_default(),
                ..Default::default()
            });
        }
        Ok(Self { name: options.name.clone(), split: options.split, frames })
    }
}

frames_dataset!(CocoKeypoints);
