//! 2D keypoints of people in photos, as a pose estimator or a keypoint dataset writes them:
//! the input of `grouprec annotate`.
//!
//! Two layouts, told apart by the top level of the JSON:
//! - **AlphaPose results** (a list): `[{image_id, keypoints: [x, y, score] × J, box:
//!   [x, y, w, h], score, idx, category_id}]`, one entry per person. `image_id` is the image's
//!   file name. J is 26 (Halpe-26, AlphaPose's `halpe26` models), 136 (Halpe-136, whose first
//!   26 rows are Halpe-26), 17 (COCO-17) or 14 (CrowdPose-14); the keypoint score is the
//!   confidence. Without a `box`, the box is the extent of the keypoints of positive score.
//! - **COCO / CrowdPose annotations** (a dict with `images` and `annotations`), read by
//!   [`crate::coco::CocoKeypoints`] (confidence 1 for labelled keypoints, 0 otherwise), the
//!   format (17 or 14 keypoints) taken from the first annotation.
//!
//! People whose keypoints have no positive score are dropped, as are AlphaPose entries of
//! another `category_id` than 1 and those below a minimum detection score. COCO-17 and
//! CrowdPose-14 keypoints are mapped onto Halpe-26 by the sample builder
//! ([`crate::joints::to_halpe26`]), with confidence 0 for the Halpe joints they lack.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::DataError;
use crate::annotation::{JointLayout, Keypoints2d, PersonAnnotation, Split};
use crate::coco::{CocoKeypoints, CocoOptions, KeypointFormat};
use crate::values::{json_numbers, read_json};

/// The people of every image of a keypoint file, by image file name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeypointFile {
    /// The file read.
    pub path: PathBuf,
    /// Which layout it had (`alphapose`, `coco` or `crowdpose`).
    pub format: &'static str,
    /// People per image file name (the name as the file gives it: AlphaPose's `image_id`,
    /// COCO's `file_name`), in file order.
    pub people: HashMap<String, Vec<PersonAnnotation>>,
}

impl KeypointFile {
    /// Reads `path`; people whose detection score is below `min_score` are dropped.
    pub fn read(path: &Path, min_score: f64) -> Result<Self, DataError> {
        let doc = read_json(path)?;
        match &doc {
            serde_json::Value::Array(entries) => alphapose(path, entries, min_score),
            serde_json::Value::Object(map) if map.contains_key("annotations") => coco(path, &doc),
            other => Err(DataError::field(
                path,
                "document",
                "(top level)",
                format!(
                    "a {}, expected a list of AlphaPose results or a COCO / CrowdPose dict with \
                     `images` and `annotations`",
                    json_type(other)
                ),
            )),
        }
    }

    /// The people of the image at `image`: those of the entry named by its file name, else of
    /// the one entry whose name is a path ending in it (a COCO `file_name` with folders).
    /// `None` when the file has no entry for it.
    pub fn people_of(&self, image: &Path) -> Option<&[PersonAnnotation]> {
        let name = image.file_name()?.to_str()?;
        if let Some(p) = self.people.get(name) {
            return Some(p);
        }
        let mut hits =
            self.people.iter().filter(|(k, _)| Path::new(k).file_name() == Some(name.as_ref()));
        match (hits.next(), hits.next()) {
            (Some((_, p)), None) => Some(p),
            _ => None,
        }
    }
}

fn json_type(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "boolean",
        serde_json::Value::Number(_) => "number",
        serde_json::Value::String(_) => "string",
        serde_json::Value::Array(_) => "list",
        serde_json::Value::Object(_) => "dict",
    }
}

/// The layout of `values` keypoint numbers: `(layout, rows kept)`.
fn layout_of(values: usize) -> Option<(JointLayout, usize)> {
    match values {
        78 => Some((JointLayout::Halpe26, 26)),
        408 => Some((JointLayout::Halpe26, 26)), // Halpe-136: its first 26 rows
        51 => Some((JointLayout::Coco17, 17)),
        42 => Some((JointLayout::CrowdPose14, 14)),
        _ => None,
    }
}

fn alphapose(
    path: &Path,
    entries: &[serde_json::Value],
    min_score: f64,
) -> Result<KeypointFile, DataError> {
    let mut people: HashMap<String, Vec<PersonAnnotation>> = HashMap::new();
    for (i, e) in entries.iter().enumerate() {
        let record = format!("entry {i}");
        let field = |name: &str, why: &str| DataError::field(path, &record, name, why.to_owned());
        if !e.is_object() {
            return Err(field("(entry)", "not a dict"));
        }
        let image = match e.get("image_id") {
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(serde_json::Value::Number(n)) => n.to_string(),
            _ => return Err(field("image_id", "missing or not a file name")),
        };
        if e.get("category_id").and_then(serde_json::Value::as_i64).is_some_and(|c| c != 1) {
            continue;
        }
        let score = match e.get("score") {
            None | Some(serde_json::Value::Null) => None,
            Some(v) => Some(v.as_f64().ok_or_else(|| field("score", "not a number"))?),
        };
        if score.is_some_and(|s| s < min_score) {
            continue;
        }
        let kp = e
            .get("keypoints")
            .and_then(json_numbers)
            .ok_or_else(|| field("keypoints", "missing or not a list of numbers"))?;
        let (layout, rows) = layout_of(kp.len()).ok_or_else(|| {
            DataError::field(
                path,
                &record,
                "keypoints",
                format!(
                    "{} values: expected 3 × 26 (Halpe-26), 3 × 136 (Halpe-136), 3 × 17 (COCO-17) \
                     or 3 × 14 (CrowdPose-14)",
                    kp.len()
                ),
            )
        })?;
        if kp.iter().any(|v| !v.is_finite()) {
            return Err(field("keypoints", "a value that is not finite"));
        }
        let points: Vec<[f64; 3]> =
            kp.chunks_exact(3).take(rows).map(|q| [q[0], q[1], q[2].max(0.0)]).collect();
        let seen: Vec<&[f64; 3]> = points.iter().filter(|q| q[2] > 0.0).collect();
        if seen.is_empty() {
            continue;
        }
        let bbox = match e.get("box").or_else(|| e.get("bbox")) {
            None | Some(serde_json::Value::Null) => {
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                for q in &seen {
                    for a in 0..2 {
                        lo[a] = lo[a].min(q[a]);
                        hi[a] = hi[a].max(q[a]);
                    }
                }
                [lo[0], lo[1], hi[0], hi[1]]
            }
            Some(v) => match json_numbers(v).as_deref() {
                Some(&[x, y, w, h]) if [x, y, w, h].iter().all(|v| v.is_finite()) => {
                    [x, y, x + w, y + h]
                }
                _ => return Err(field("box", "not [x, y, w, h] of finite numbers")),
            },
        };
        let id = match e.get("idx") {
            Some(serde_json::Value::Number(n)) => n.to_string(),
            Some(serde_json::Value::Array(a)) if !a.is_empty() => a[0].to_string(),
            _ => people.get(&image).map_or(0, Vec::len).to_string(),
        };
        people.entry(image).or_default().push(PersonAnnotation {
            id,
            bbox: Some(bbox),
            score,
            keypoints_2d: Some(Keypoints2d { layout, points }),
            ..Default::default()
        });
    }
    Ok(KeypointFile { path: path.to_owned(), format: "alphapose", people })
}

fn coco(path: &Path, doc: &serde_json::Value) -> Result<KeypointFile, DataError> {
    let first = doc
        .get("annotations")
        .and_then(serde_json::Value::as_array)
        .and_then(|a| a.iter().find_map(|a| a.get("keypoints").and_then(json_numbers)));
    let (format, name) = match first.map(|k| k.len()) {
        Some(51) | None => (KeypointFormat::Coco, "coco"),
        Some(42) => (KeypointFormat::CrowdPose, "crowdpose"),
        Some(n) => {
            return Err(DataError::field(
                path,
                "annotation 0",
                "keypoints",
                format!("{n} values: expected 3 × 17 (COCO) or 3 × 14 (CrowdPose)"),
            ));
        }
    };
    let file = CocoKeypoints::open(&CocoOptions {
        name: name.to_owned(),
        root: path.to_owned(),
        split: Split::Train,
        format,
        images: None,
    })?;
    let mut people = HashMap::new();
    for i in 0..crate::annotation::Dataset::len(&file) {
        let frame = crate::annotation::Dataset::frame(&file, i)?;
        let key = frame.image.as_deref().map_or_else(
            || frame.frame.clone(),
            |p| {
                // The COCO `file_name` as written: the path below the image folder.
                let dir = path.parent().unwrap_or(Path::new(""));
                p.strip_prefix(dir).unwrap_or(p).to_string_lossy().into_owned()
            },
        );
        people.insert(key, frame.people);
    }
    Ok(KeypointFile { path: path.to_owned(), format: name, people })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("grouprec-kpfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write");
        p
    }

    fn kp(rows: usize, conf: f64) -> String {
        let v: Vec<String> = (0..rows)
            .map(|j| format!("{}, {}, {conf}", 10.0 + j as f64, 20.0 + j as f64))
            .collect();
        format!("[{}]", v.join(", "))
    }

    #[test]
    fn alphapose_results_by_layout_box_and_score() {
        let text = format!(
            r#"[
            {{"image_id": "a.jpg", "category_id": 1, "keypoints": {}, "box": [1, 2, 30, 40], "score": 2.5, "idx": 7}},
            {{"image_id": "a.jpg", "keypoints": {}, "score": 0.1}},
            {{"image_id": "b.jpg", "keypoints": {}, "score": 1.0}},
            {{"image_id": "b.jpg", "keypoints": {}, "score": 1.0}},
            {{"image_id": "b.jpg", "keypoints": {}, "score": 1.0}},
            {{"image_id": "b.jpg", "keypoints": {}, "score": 1.0}},
            {{"image_id": "b.jpg", "category_id": 2, "keypoints": {}}}
        ]"#,
            kp(26, 0.9),
            kp(26, 0.9),
            kp(17, 0.5),
            kp(14, 0.5),
            kp(136, 0.8),
            kp(26, 0.0),
            kp(26, 0.9),
        );
        let f = KeypointFile::read(&write("ap.json", &text), 0.5).expect("read");
        assert_eq!(f.format, "alphapose");
        let a = f.people_of(Path::new("/x/a.jpg")).expect("a");
        // the low-score entry is dropped
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].id, "7");
        assert_eq!(a[0].bbox, Some([1.0, 2.0, 31.0, 42.0]));
        assert_eq!(a[0].score, Some(2.5));
        let k = a[0].keypoints_2d.as_ref().expect("kp");
        assert_eq!((k.layout, k.points.len()), (JointLayout::Halpe26, 26));
        assert_eq!(k.points[3], [13.0, 23.0, 0.9]);
        let b = f.people_of(Path::new("b.jpg")).expect("b");
        // COCO-17, CrowdPose-14, Halpe-136 → 26; no positive score and category 2 dropped
        let layouts: Vec<(JointLayout, usize)> = b
            .iter()
            .map(|p| p.keypoints_2d.as_ref().map(|k| (k.layout, k.points.len())).expect("kp"))
            .collect();
        assert_eq!(
            layouts,
            [(JointLayout::Coco17, 17), (JointLayout::CrowdPose14, 14), (JointLayout::Halpe26, 26)]
        );
        // no box: the keypoints' extent
        assert_eq!(b[0].bbox, Some([10.0, 20.0, 26.0, 36.0]));
        assert!(f.people_of(Path::new("c.jpg")).is_none());
    }

    #[test]
    fn bad_files_name_the_file_and_the_entry() {
        let cases = [
            ("top.json", r#"{"a": 1}"#.to_owned(), "top level"),
            (
                "count.json",
                r#"[{"image_id": "a.jpg", "keypoints": [1, 2, 3, 4]}]"#.to_owned(),
                "4 values",
            ),
            ("id.json", format!(r#"[{{"keypoints": {}}}]"#, kp(26, 1.0)), "image_id"),
            (
                "box.json",
                format!(
                    r#"[{{"image_id": "a.jpg", "keypoints": {}, "box": [1, 2]}}]"#,
                    kp(26, 1.0)
                ),
                "box",
            ),
            ("json.json", "[{".to_owned(), "json.json"),
        ];
        for (name, text, want) in cases {
            let err = KeypointFile::read(&write(name, &text), 0.0).expect_err(name).to_string();
            assert!(err.contains(name) && err.contains(want), "{name}: {err}");
            assert_eq!(err.lines().count(), 1, "{err}");
        }
    }

    #[test]
    fn coco_and_crowdpose_dicts() {
        let dir = std::env::temp_dir().join(format!("grouprec-kpfile-coco-{}", std::process::id()));
        let frames = vec![crate::annotation::FrameAnnotation {
            dataset: "CrowdPose".into(),
            frame: "5".into(),
            image: Some(dir.join("images/100.jpg")),
            width: 64,
            height: 48,
            people: vec![PersonAnnotation {
                id: "9".into(),
                bbox: Some([1.0, 2.0, 21.0, 32.0]),
                keypoints_2d: Some(Keypoints2d {
                    layout: JointLayout::CrowdPose14,
                    points: (0..14).map(|j| [j as f64, 2.0 * j as f64, 1.0]).collect(),
                }),
                ..Default::default()
            }],
            ..Default::default()
        }];
        let file = dir.join("crowdpose_train.json");
        crate::fixtures::write_coco(&file, &dir.join("images"), &frames, KeypointFormat::CrowdPose)
            .expect("write");
        let f = KeypointFile::read(&file, 0.0).expect("read");
        assert_eq!(f.format, "crowdpose");
        let p = f.people_of(Path::new("elsewhere/100.jpg")).expect("by name");
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].bbox, Some([1.0, 2.0, 21.0, 32.0]));
        let k = p[0].keypoints_2d.as_ref().expect("kp");
        assert_eq!((k.layout, k.points[3]), (JointLayout::CrowdPose14, [3.0, 6.0, 1.0]));
    }
}
