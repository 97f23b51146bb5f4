//! Person detections for inference, in the COCO results format: records `{"image_id",
//! "category_id", "bbox": [x, y, w, h], "score"}`, either
//! - as a plain list, where `image_id` is the image file name (a string) or the record carries
//!   a `file_name`; or
//! - as `{"images": [{id, file_name[, width, height]}], "annotations": [records]}`, where
//!   `image_id` refers to `images[].id` (COCO's ground-truth layout).
//!
//! Records of other categories than 1 (person) are skipped; `category_id` may be absent.
//! Frames are the images in order of first mention (or `images` order); people keep file
//! order and get ids `0, 1, …` per image, with [`PersonAnnotation::score`] set. Image sizes not
//! in the file are read from the image header. Image paths are relative to the image directory
//! (default: the JSON's directory).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grouprec_image::PersonBox;

use crate::DataError;
use crate::annotation::{FrameAnnotation, PersonAnnotation, Split};
use crate::values::{json_fixed, read_json};

/// How to open a detections file.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionsOptions {
    /// Dataset name.
    pub name: String,
    /// The JSON file.
    pub file: PathBuf,
    /// Image directory; `None` = the JSON's directory.
    pub images: Option<PathBuf>,
    /// Split (reported only).
    pub split: Split,
}

/// Detections grouped by image.
#[derive(Debug, Clone)]
pub struct Detections {
    name: String,
    split: Split,
    frames: Vec<FrameAnnotation>,
}

fn key(v: &serde_json::Value) -> Option<String> {
    match v {
        serde_json::Value::Number(n) => Some(n.to_string()),
        serde_json::Value::String(s) => Some(s.clone()),
        _ => None,
    }
}

/// The detections of one image as listed in a file, before any image is looked at.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageDetections {
    /// `image_id` as text.
    pub id: String,
    /// The image's file name (relative to the image directory).
    pub file_name: String,
    /// Size from the `images` list, when given there.
    pub size: Option<[u32; 2]>,
    /// The people, in file order, with `bbox` and `score`.
    pub people: Vec<PersonAnnotation>,
}

/// Parses a detections file into its images, in frame order, without opening any image
/// (inference decodes the images itself, so it needs neither their sizes nor their folder).
pub fn parse_detections(file: &Path) -> Result<Vec<ImageDetections>, DataError> {
    let doc = read_json(file)?;
    // (image key, file name, optional size) in frame order.
    let mut images: Vec<(String, String, Option<[u32; 2]>)> = Vec::new();
    let records: &[serde_json::Value] = match &doc {
        serde_json::Value::Array(list) => list,
        serde_json::Value::Object(_) => {
            let list = doc.get("images").and_then(|v| v.as_array()).ok_or_else(|| {
                DataError::field(file, "document", "images", "missing or not a list")
            })?;
            for (i, img) in list.iter().enumerate() {
                let record = format!("image {i}");
                let id = img
                    .get("id")
                    .and_then(key)
                    .ok_or_else(|| DataError::field(file, &record, "id", "missing"))?;
                let name = img.get("file_name").and_then(|v| v.as_str()).ok_or_else(|| {
                    DataError::field(file, &record, "file_name", "missing or not a string")
                })?;
                let size = match (
                    img.get("width").and_then(|v| v.as_u64()),
                    img.get("height").and_then(|v| v.as_u64()),
                ) {
                    (Some(w), Some(h))
                        if w >= 1
                            && h >= 1
                            && w <= u64::from(u32::MAX)
                            && h <= u64::from(u32::MAX) =>
                    {
                        Some([w as u32, h as u32])
                    }
                    _ => None,
                };
                images.push((id, name.to_owned(), size));
            }
            doc.get("annotations").and_then(|v| v.as_array()).map(Vec::as_slice).ok_or_else(
                || DataError::field(file, "document", "annotations", "missing or not a list"),
            )?
        }
        other => {
            return Err(DataError::field(
                file,
                "document",
                "(top level)",
                format!("expected a list or an object, found {other}"),
            ));
        }
    };
    let listed = !images.is_empty();
    let mut people: Vec<Vec<PersonAnnotation>> = vec![Vec::new(); images.len()];
    for (ri, r) in records.iter().enumerate() {
        let record = format!("detection {ri}");
        if r.get("category_id").and_then(|c| c.as_i64()).is_some_and(|c| c != 1) {
            continue;
        }
        let id = r
            .get("image_id")
            .and_then(key)
            .ok_or_else(|| DataError::field(file, &record, "image_id", "missing"))?;
        let slot = match images.iter().position(|(k, _, _)| *k == id) {
            Some(s) => s,
            None if listed => {
                return Err(DataError::field(
                    file,
                    &record,
                    "image_id",
                    format!("{id} is not in `images`"),
                ));
            }
            None => {
                let name = match (r.get("file_name").and_then(|v| v.as_str()), r.get("image_id")) {
                    (Some(n), _) => n.to_owned(),
                    (None, Some(serde_json::Value::String(s))) => s.clone(),
                    _ => {
                        return Err(DataError::field(
                            file,
                            &record,
                            "file_name",
                            "an integer image_id needs a file_name (or the {images, annotations} layout)",
                        ));
                    }
                };
                images.push((id, name, None));
                people.push(Vec::new());
                images.len() - 1
            }
        };
        let [x, y, w, h] = json_fixed::<4>(file, &record, r, "bbox")?;
        if !(w > 0.0 && h > 0.0) {
            return Err(DataError::field(
                file,
                &record,
                "bbox",
                format!("width {w} and height {h} must be positive"),
            ));
        }
        let score = match r.get("score") {
            Some(v) => Some(
                v.as_f64()
                    .ok_or_else(|| DataError::field(file, &record, "score", "not a number"))?,
            ),
            None => None,
        };
        let list = &mut people[slot];
        list.push(PersonAnnotation {
            id: list.len().to_string(),
            bbox: Some([x, y, x + w, y + h]),
            score,
            ..Default::default()
        });
    }
    Ok(images
        .into_iter()
        .zip(people)
        .map(|((id, file_name, size), people)| ImageDetections { id, file_name, size, people })
        .collect())
}

/// A detections file's person boxes per image file name (the name alone: boxes are matched to
/// photos wherever the file lives), each image's boxes sorted by score, highest first (ties
/// keep file order), those below `min_score` dropped; a record without a score counts as 1.
pub fn person_boxes_by_file_name(
    file: &Path,
    min_score: f64,
) -> Result<BTreeMap<String, Vec<PersonBox>>, DataError> {
    let mut by_name: BTreeMap<String, Vec<PersonBox>> = BTreeMap::new();
    for image in parse_detections(file)? {
        let name = Path::new(&image.file_name)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let entry = by_name.entry(name).or_default();
        for p in image.people {
            let (Some(bbox), score) = (p.bbox, p.score.unwrap_or(1.0)) else { continue };
            if score >= min_score {
                entry.push(PersonBox { bbox, score });
            }
        }
    }
    for boxes in by_name.values_mut() {
        boxes.sort_by(|a, b| b.score.total_cmp(&a.score));
    }
    Ok(by_name)
}

impl Detections {
    /// Reads and groups the detections; image sizes not in the file are read from the image
    /// headers.
    pub fn open(options: &DetectionsOptions) -> Result<Self, DataError> {
        let file = &options.file;
        let image_dir = options
            .images
            .clone()
            .unwrap_or_else(|| file.parent().map_or_else(PathBuf::new, Path::to_owned));
        let parsed = parse_detections(file)?;
        let mut frames = Vec::with_capacity(parsed.len());
        for ImageDetections { id, file_name: name, size, people } in parsed {
            let image = crate::values::join(&image_dir, &name);
            let [width, height] = match size {
                Some(s) => s,
                None => {
                    let (w, h) = image::image_dimensions(&image).map_err(|source| {
                        DataError::Image(grouprec_image::Error::Decode {
                            path: image.clone(),
                            source,
                        })
                    })?;
                    [w, h]
                }
            };
            frames.push(FrameAnnotation {
                dataset: options.name.clone(),
                sequence: String::new(),
                frame: id,
                image: Some(image),
                width,
                height,
                people,
                ..Default::default()
            });
        }
        Ok(Self { name: options.name.clone(), split: options.split, frames })
    }
}

frames_dataset!(Detections);

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn boxes_by_file_name_are_sorted_by_score_and_filtered() {
        let dir = std::env::temp_dir().join(format!("grouprec-boxes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("boxes.json");
        std::fs::write(
            &file,
            br#"[{"image_id": "sub/a.png", "bbox": [1, 2, 10, 20], "score": 0.4},
                {"image_id": "sub/a.png", "bbox": [5, 5, 10, 10], "score": 0.9},
                {"image_id": "a.png", "bbox": [0, 0, 4, 4], "score": 0.1},
                {"image_id": "b.jpg", "bbox": [3, 3, 3, 3]}]"#,
        )
        .unwrap();
        let by_name = person_boxes_by_file_name(&file, 0.2).unwrap();
        let a = &by_name["a.png"];
        assert_eq!(a.len(), 2, "{a:?}");
        assert_eq!((a[0].bbox, a[0].score), ([5.0, 5.0, 15.0, 15.0], 0.9));
        assert_eq!((a[1].bbox, a[1].score), ([1.0, 2.0, 11.0, 22.0], 0.4));
        // no score: kept as 1
        assert_eq!(by_name["b.jpg"][0].score, 1.0);
        let err = person_boxes_by_file_name(&dir.join("missing.json"), 0.0).unwrap_err();
        assert!(err.to_string().contains("missing.json"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
