//! The official GroupRec annotation files `data/datasets/<Name>/annot/{train,test}.pkl`,
//! read with the allow-listed pickle VM (nothing is executed).
//!
//! The file is a list of sequences, each a list of frames; a frame is a dict with `img_path`
//! (relative to the dataset directory), `h_w` = (H, W) and one dict per person under any
//! other key, in the order [`Relation_Feature_Data`] iterates them (dict insertion order):
//!
//! | person key | here |
//! |---|---|
//! | `halpe_joints_2d` (26×3, px + conf) | [`PersonAnnotation::keypoints_2d`] (Halpe-26) |
//! | `pose` (72), `betas` (10) | [`PersonAnnotation::smpl`] (required, as `np.array` of them is taken even for joint datasets) |
//! | `trans` (3; not in the official files: `grouprec annotate` writes the fit's) | [`SmplParams::translation`] (optional; the ground truth still estimates the translation from the 2D keypoints, as the official loader does) |
//! | `intri` (9 or 3×3) | [`PersonAnnotation::focal`] = `intri[0][0]`; the frame's intrinsics from the first person |
//! | `bbox` (4) | [`PersonAnnotation::bbox`] |
//! | `gt_box_cliff_features_hr48` (2048) | [`PersonAnnotation::feature`] (optional here: crop-mode files lack it) |
//! | `gt_center` (2), `gt_patch_scale` | [`PersonAnnotation::crop`] |
//! | `h36m_joints_3d` (17×3/4, Panoptic) / `halpe_joints_3d` (26×3/4, JTA) | [`PersonAnnotation::joints_3d`]; with 3 columns conf = `[|x + y + z| > 0]` as `create_data` computes it |
//! | `JTA_joints_3d` / `JTA_joints_2d` (22×3, JTA test) | [`PersonAnnotation::eval_joints_3d`] (conf 1 on every row: `eval_utils.jta()` keeps every `JTA_useful` joint its 2D test passes, whatever its 3D values) / [`PersonAnnotation::eval_keypoints_2d`] (third column as conf): the skeleton the JTA F1 compares, with its on-screen test on the 2D positions, as `eval_utils.jta()` |
//!
//! Which 3D key is read follows the official loader, which decides by dataset **name**
//! ([`OfficialJoints::for_dataset`]: exactly `Panoptic` → `h36m_joints_3d`, exactly `JTA` →
//! `halpe_joints_3d`, anything else → SMPL ground truth); the config can override it.
//!
//! Sequences are named by their index in the file and frames by their index in the sequence;
//! frames with no people are kept (the sample builder skips them, as the official loader does).
//!
//! [`Relation_Feature_Data`]: crate::groups

use std::path::{Path, PathBuf};

pub mod write;

use grouprec_pickle::Value;
use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::annotation::{
    CropWindow, FrameAnnotation, Intrinsics, JointLayout, Joints3d, Keypoints2d, PersonAnnotation,
    SmplParams, Split,
};
use crate::values::{Numbers, pickle_numbers};

/// Which 3D joint key an official annotation file carries per person.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OfficialJoints {
    /// Decide from the dataset name as the official loader does ([`Self::for_dataset`]).
    #[default]
    Auto,
    /// SMPL datasets: no 3D key; ground truth joints come from SMPL(pose, betas).
    Smpl,
    /// `h36m_joints_3d` (Panoptic, 17 joints).
    H36m,
    /// `halpe_joints_3d` (JTA, 26 joints).
    Halpe,
}

impl OfficialJoints {
    /// The official rule (`Relation_Feature_Data.__init__`): `Panoptic` reads `h36m_joints_3d`,
    /// `JTA` reads `halpe_joints_3d`, every other name is an SMPL dataset. The comparison is
    /// exact, as in the official code (`Panoptic_haggling1` is *not* a joint dataset there).
    pub fn for_dataset(name: &str) -> Self {
        match name {
            "Panoptic" => Self::H36m,
            "JTA" => Self::Halpe,
            _ => Self::Smpl,
        }
    }

    /// `Auto` resolved for dataset `name`.
    pub fn resolve(self, name: &str) -> Self {
        match self {
            Self::Auto => Self::for_dataset(name),
            other => other,
        }
    }
}

/// The annotation file of `split` under a dataset directory: `<dir>/annot/train.pkl` or
/// `<dir>/annot/test.pkl`. The official files have no validation split.
pub fn annotation_path(dataset_dir: &Path, split: Split) -> Result<PathBuf, DataError> {
    match split {
        Split::Train => Ok(dataset_dir.join("annot/train.pkl")),
        Split::Test => Ok(dataset_dir.join("annot/test.pkl")),
        Split::Val => Err(DataError::Config(format!(
            "{}: the official annotation files have only train.pkl and test.pkl (no val split)",
            dataset_dir.display()
        ))),
    }
}

/// How to open an official annotation file.
#[derive(Debug, Clone, PartialEq)]
pub struct OfficialOptions {
    /// Dataset name (decides the 3D key under [`OfficialJoints::Auto`]).
    pub name: String,
    /// The split the file holds.
    pub split: Split,
    /// The pickle file.
    pub file: PathBuf,
    /// The directory `img_path` is relative to (`data/datasets/<Name>/`).
    pub image_root: PathBuf,
    /// Which 3D key to read.
    pub joints: OfficialJoints,
}

/// One official annotation file, decoded into frames at construction.
#[derive(Debug, Clone)]
pub struct OfficialPkl {
    name: String,
    split: Split,
    frames: Vec<FrameAnnotation>,
}

impl OfficialPkl {
    /// Opens a dataset directory's `annot/{split}.pkl` with the official 3D-key rule.
    pub fn open_dir(name: &str, dataset_dir: &Path, split: Split) -> Result<Self, DataError> {
        Self::open(&OfficialOptions {
            name: name.to_owned(),
            split,
            file: annotation_path(dataset_dir, split)?,
            image_root: dataset_dir.to_owned(),
            joints: OfficialJoints::Auto,
        })
    }

    /// Reads and decodes the file.
    pub fn open(options: &OfficialOptions) -> Result<Self, DataError> {
        let value = grouprec_pickle::from_file(&options.file)?;
        Self::from_value(&value, options)
    }

    /// Converts an already decoded file (`options.file` is only used in messages).
    pub fn from_value(value: &Value, options: &OfficialOptions) -> Result<Self, DataError> {
        let file = &options.file;
        let joints = options.joints.resolve(&options.name);
        let sequences = value.as_list().ok_or_else(|| {
            DataError::field(file, "top level", "(list of sequences)", value.type_name())
        })?;
        let mut frames = Vec::new();
        for (si, seq) in sequences.iter().enumerate() {
            let seq_frames = seq.as_list().ok_or_else(|| {
                DataError::field(
                    file,
                    format!("sequence {si}"),
                    "(list of frames)",
                    seq.type_name(),
                )
            })?;
            for (fi, frame) in seq_frames.iter().enumerate() {
                let record = format!("sequence {si} frame {fi}");
                frames.push(read_frame(file, &record, frame, options, joints, si, fi)?);
            }
        }
        Ok(Self { name: options.name.clone(), split: options.split, frames })
    }
}

frames_dataset!(OfficialPkl);

fn key_name(key: &Value) -> Option<String> {
    key.as_str().map(str::to_owned).or_else(|| key.as_i64().map(|i| i.to_string()))
}

fn read_frame(
    file: &Path,
    record: &str,
    frame: &Value,
    options: &OfficialOptions,
    joints: OfficialJoints,
    si: usize,
    fi: usize,
) -> Result<FrameAnnotation, DataError> {
    let pairs = frame
        .as_dict()
        .ok_or_else(|| DataError::field(file, record, "(frame dict)", frame.type_name()))?;
    let img_path = frame
        .get("img_path")
        .ok_or_else(|| DataError::field(file, record, "img_path", "missing"))?
        .as_str()
        .ok_or_else(|| DataError::field(file, record, "img_path", "not a str"))?;
    let h_w = frame.get("h_w").ok_or_else(|| DataError::field(file, record, "h_w", "missing"))?;
    let [h, w] = fixed::<2>(file, record, "h_w", h_w)?;
    let size = |x: f64, what: &str| {
        if x.is_finite() && x >= 1.0 && x <= f64::from(u32::MAX) && x.fract() == 0.0 {
            Ok(x as u32)
        } else {
            Err(DataError::field(file, record, "h_w", format!("{what} {x} is not a pixel count")))
        }
    };
    let (height, width) = (size(h, "height")?, size(w, "width")?);
    let mut out = FrameAnnotation {
        dataset: options.name.clone(),
        sequence: si.to_string(),
        frame: fi.to_string(),
        image: Some(crate::values::join(&options.image_root, img_path)),
        width,
        height,
        ..Default::default()
    };
    for (key, person) in pairs {
        let id = key_name(key)
            .ok_or_else(|| DataError::field(file, record, "(person key)", key.type_name()))?;
        if id == "img_path" || id == "h_w" {
            continue;
        }
        let record = format!("{record} person {id}");
        let (p, intri) = read_person(file, &record, id, person, joints)?;
        if out.intrinsics.is_none() {
            out.intrinsics = Some(intri);
        }
        out.people.push(p);
    }
    Ok(out)
}

fn numbers(file: &Path, record: &str, field: &str, value: &Value) -> Result<Numbers, DataError> {
    let n = pickle_numbers(value).ok_or_else(|| {
        DataError::field(
            file,
            record,
            field,
            format!("expected numbers, found {}", value.type_name()),
        )
    })?;
    if let Some(bad) = n.data.iter().find(|x| !x.is_finite()) {
        return Err(DataError::field(file, record, field, format!("non-finite value {bad}")));
    }
    Ok(n)
}

fn fixed<const N: usize>(
    file: &Path,
    record: &str,
    field: &str,
    value: &Value,
) -> Result<[f64; N], DataError> {
    let n = numbers(file, record, field, value)?;
    let len = n.data.len();
    n.data.try_into().map_err(|_| {
        DataError::field(file, record, field, format!("expected {N} values, found {len}"))
    })
}

fn required<'v>(
    file: &Path,
    record: &str,
    person: &'v Value,
    field: &str,
) -> Result<&'v Value, DataError> {
    match person.get(field) {
        Some(v) if !v.is_none() => Ok(v),
        Some(_) => Err(DataError::field(file, record, field, "is None")),
        None => Err(DataError::field(file, record, field, "missing")),
    }
}

/// The confidence a 3-column joint array gets.
#[derive(Clone, Copy)]
enum ThreeColumns {
    /// `[|x + y + z| > 0]`, as `create_data` computes it for the training joints.
    SumTest,
    /// 1 for every row.
    Present,
}

/// Rows of `joints` × (3 or 4) columns; a 3-column array gets its conf from `three`.
fn joints_3d(
    file: &Path,
    record: &str,
    (field, value): (&str, &Value),
    layout: JointLayout,
    three: ThreeColumns,
) -> Result<Joints3d, DataError> {
    let n = numbers(file, record, field, value)?;
    let j = layout.len();
    let cols = match n.shape[..] {
        [rows, c] if rows == j && (c == 3 || c == 4) => c,
        _ => {
            return Err(DataError::field(
                file,
                record,
                field,
                format!("shape {:?}, expected [{j}, 3] or [{j}, 4]", n.shape),
            ));
        }
    };
    let points = n
        .data
        .chunks_exact(cols)
        .map(|r| {
            let conf = match (cols, three) {
                (4, _) => r[3],
                (_, ThreeColumns::SumTest) => f64::from(u8::from((r[0] + r[1] + r[2]).abs() > 0.0)),
                (_, ThreeColumns::Present) => 1.0,
            };
            [r[0], r[1], r[2], conf]
        })
        .collect();
    Ok(Joints3d { layout, points })
}

/// Rows of `joints` × 2 or 3 columns as keypoints (conf 1 when there are 2 columns).
fn keypoints(
    file: &Path,
    record: &str,
    field: &str,
    value: &Value,
    layout: JointLayout,
) -> Result<Keypoints2d, DataError> {
    let n = numbers(file, record, field, value)?;
    let j = layout.len();
    let cols = match n.shape[..] {
        [rows, c] if rows == j && (c == 2 || c == 3) => c,
        _ => {
            return Err(DataError::field(
                file,
                record,
                field,
                format!("shape {:?}, expected [{j}, 3]", n.shape),
            ));
        }
    };
    let points = n
        .data
        .chunks_exact(cols)
        .map(|r| [r[0], r[1], if cols == 3 { r[2] } else { 1.0 }])
        .collect();
    Ok(Keypoints2d { layout, points })
}

fn read_person(
    file: &Path,
    record: &str,
    id: String,
    person: &Value,
    joints: OfficialJoints,
) -> Result<(PersonAnnotation, Intrinsics), DataError> {
    if person.as_dict().is_none() {
        return Err(DataError::field(file, record, "(person dict)", person.type_name()));
    }
    let get = |field: &str| required(file, record, person, field);
    let keypoints_2d =
        keypoints(file, record, "halpe_joints_2d", get("halpe_joints_2d")?, JointLayout::Halpe26)?;
    let pose = numbers(file, record, "pose", get("pose")?)?.data;
    if pose.len() != 72 {
        return Err(DataError::field(
            file,
            record,
            "pose",
            format!("{} values, expected 72", pose.len()),
        ));
    }
    let betas = numbers(file, record, "betas", get("betas")?)?.data;
    if betas.len() != 10 {
        return Err(DataError::field(
            file,
            record,
            "betas",
            format!("{} values, expected 10", betas.len()),
        ));
    }
    let intri = numbers(file, record, "intri", get("intri")?)?.data;
    if intri.len() != 9 {
        return Err(DataError::field(
            file,
            record,
            "intri",
            format!("{} values, expected 9 (3×3)", intri.len()),
        ));
    }
    let bbox = fixed::<4>(file, record, "bbox", get("bbox")?)?;
    let translation = match person.get("trans") {
        None | Some(Value::None) => None,
        Some(v) => Some(fixed::<3>(file, record, "trans", v)?),
    };
    let center = fixed::<2>(file, record, "gt_center", get("gt_center")?)?;
    let [scale] = fixed::<1>(file, record, "gt_patch_scale", get("gt_patch_scale")?)?;
    let feature = match person.get("gt_box_cliff_features_hr48") {
        None | Some(Value::None) => None,
        Some(v) => Some(
            numbers(file, record, "gt_box_cliff_features_hr48", v)?
                .data
                .into_iter()
                .map(|x| x as f32)
                .collect(),
        ),
    };
    let joints3d = match joints {
        OfficialJoints::H36m => Some(joints_3d(
            file,
            record,
            ("h36m_joints_3d", get("h36m_joints_3d")?),
            JointLayout::H36m17,
            ThreeColumns::SumTest,
        )?),
        OfficialJoints::Halpe => Some(joints_3d(
            file,
            record,
            ("halpe_joints_3d", get("halpe_joints_3d")?),
            JointLayout::Halpe26,
            ThreeColumns::SumTest,
        )?),
        OfficialJoints::Smpl | OfficialJoints::Auto => None,
    };
    let eval_joints_3d = match person.get("JTA_joints_3d") {
        None | Some(Value::None) => None,
        // `jta()` reads these rows as `reshape(-1, 3)`: no confidence, no |x + y + z| test.
        Some(v) => Some(joints_3d(
            file,
            record,
            ("JTA_joints_3d", v),
            JointLayout::Jta22,
            ThreeColumns::Present,
        )?),
    };
    let eval_keypoints_2d = match person.get("JTA_joints_2d") {
        None | Some(Value::None) => None,
        Some(v) => Some(keypoints(file, record, "JTA_joints_2d", v, JointLayout::Jta22)?),
    };
    let focal = intri[0];
    if focal <= 0.0 {
        return Err(DataError::field(
            file,
            record,
            "intri",
            format!("focal intri[0][0] = {focal}"),
        ));
    }
    let intrinsics = Intrinsics { fx: intri[0], fy: intri[4], cx: intri[2], cy: intri[5] };
    Ok((
        PersonAnnotation {
            id,
            bbox: Some(bbox),
            keypoints_2d: Some(keypoints_2d),
            joints_3d: joints3d,
            smpl: Some(SmplParams { pose, betas, translation }),
            focal: Some(focal),
            crop: Some(CropWindow { center, scale }),
            feature,
            eval_joints_3d,
            eval_keypoints_2d,
            ..Default::default()
        },
        intrinsics,
    ))
}

#[cfg(test)]
mod tests;
