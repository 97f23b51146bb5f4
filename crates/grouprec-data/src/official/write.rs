//! The official annotation pickle written back: the layout [`super::OfficialPkl`] reads (and
//! the official `Relation_Feature_Data` loads), from [`FrameAnnotation`]s — for the
//! pseudo ground truth of `grouprec annotate` and the test fixtures alike.
//!
//! Per person: `halpe_joints_2d` (the keypoints mapped onto Halpe-26), `pose`, `betas`,
//! `intri`, `bbox`, `gt_center` / `gt_patch_scale` (the stored crop, else CLIFF's window of
//! the box), `gt_box_cliff_features_hr48` when the person has a feature, the 3D key of its
//! joints (`h36m_joints_3d` / `halpe_joints_3d`), the JTA evaluation keys, and `trans` when
//! the SMPL parameters carry a translation. The official loader never reads `trans` (it
//! estimates the translation from the 2D keypoints), nor does [`super::OfficialPkl`]; it is
//! there for people who want the annotator's placement.

use std::path::Path;

use grouprec_pickle::write::{DtypeFlags, Memo, Numpy, Py};

use crate::DataError;
use crate::annotation::{CropWindow, FrameAnnotation, JointLayout, PersonAnnotation};
use crate::joints::to_halpe26;

/// A C-order float64 array spelled as in the official annotation files (written by a numpy
/// whose dtype flags are `('f8', 0, 1)`).
pub fn f64_array(shape: &[usize], values: &[f64]) -> Py {
    Numpy::new(DtypeFlags::Ints).f64_array(shape, values)
}

/// [`f64_array`] of float32.
pub fn f32_array(shape: &[usize], values: &[f32]) -> Py {
    Numpy::new(DtypeFlags::Ints).f32_array(shape, values)
}

/// Pickles `value` at protocol 2 as CPython does (without memo: the readers must not rely on
/// one).
pub fn to_pickle(value: &Py) -> Result<Vec<u8>, grouprec_pickle::write::WriteError> {
    grouprec_pickle::write::to_bytes(value, Memo::Off)
}

fn person_id(id: &str) -> Py {
    // Official files key people by int or str; ints round-trip as ints.
    id.parse::<i64>().map_or_else(|_| Py::str(id), Py::Int)
}

fn array2(rows: &[Vec<f64>]) -> Py {
    let cols = rows.first().map_or(0, Vec::len);
    let values: Vec<f64> = rows.iter().flatten().copied().collect();
    f64_array(&[rows.len(), cols], &values)
}

/// One person as the official annotation dict.
fn official_person(frame: &FrameAnnotation, p: &PersonAnnotation) -> Py {
    let (w, h) = (f64::from(frame.width), f64::from(frame.height));
    let mut d: Vec<(Py, Py)> = Vec::new();
    let mut put = |k: &str, v: Py| d.push((Py::str(k), v));
    let kp = p.keypoints_2d.as_ref().map_or_else(|| vec![[0.0; 3]; 26], to_halpe26);
    put("halpe_joints_2d", array2(&kp.iter().map(|r| r.to_vec()).collect::<Vec<_>>()));
    let (pose, betas) = p
        .smpl
        .as_ref()
        .map_or((vec![0.0; 72], vec![0.0; 10]), |s| (s.pose.clone(), s.betas.clone()));
    put("pose", f64_array(&[pose.len()], &pose));
    put("betas", f64_array(&[betas.len()], &betas));
    if let Some(t) = p.smpl.as_ref().and_then(|s| s.translation) {
        put("trans", f64_array(&[3], &t));
    }
    let f = p.focal.or(frame.intrinsics.map(|i| i.fx)).unwrap_or_else(|| (w * w + h * h).sqrt());
    put("intri", f64_array(&[3, 3], &[f, 0.0, w / 2.0, 0.0, f, h / 2.0, 0.0, 0.0, 1.0]));
    let bbox = p.bbox.unwrap_or([0.0; 4]);
    put("bbox", f64_array(&[4], &bbox));
    if let Some(feature) = &p.feature {
        put("gt_box_cliff_features_hr48", f32_array(&[feature.len()], feature));
    }
    let crop = p.crop.or_else(|| {
        p.bbox
            .and_then(|b| grouprec_image::crops::CliffCrop::from_box(b).ok())
            .map(|c| CropWindow { center: c.center, scale: c.scale })
    });
    let crop = crop.unwrap_or(CropWindow { center: [0.0; 2], scale: 1.0 });
    put("gt_center", f64_array(&[2], &crop.center));
    put("gt_patch_scale", Py::Float(crop.scale));
    if let Some(j) = &p.joints_3d {
        let key = match j.layout {
            JointLayout::H36m17 => Some("h36m_joints_3d"),
            JointLayout::Halpe26 => Some("halpe_joints_3d"),
            _ => None,
        };
        if let Some(key) = key {
            put(key, array2(&j.points.iter().map(|r| r.to_vec()).collect::<Vec<_>>()));
        }
    }
    if let Some(j) = &p.eval_joints_3d {
        put("JTA_joints_3d", array2(&j.points.iter().map(|r| r[..3].to_vec()).collect::<Vec<_>>()));
    }
    if let Some(k) = &p.eval_keypoints_2d {
        put("JTA_joints_2d", array2(&k.points.iter().map(|r| r.to_vec()).collect::<Vec<_>>()));
    }
    Py::Dict(d)
}

/// The official annotation value of `sequences` (each a list of frames): what
/// [`write_official_pkl`] pickles. `img_path` is the image path relative to `root` (or as
/// stored when it is not under `root`); 3D joints go to `h36m_joints_3d` (H36M-17) or
/// `halpe_joints_3d` (Halpe-26) with 4 columns; people without SMPL get zero pose and betas.
pub fn official_value(root: &Path, sequences: &[Vec<FrameAnnotation>]) -> Py {
    Py::List(
        sequences
            .iter()
            .map(|seq| {
                Py::List(
                    seq.iter()
                        .map(|frame| {
                            let img = frame.image.as_deref().map_or_else(String::new, |p| {
                                p.strip_prefix(root).unwrap_or(p).to_string_lossy().into_owned()
                            });
                            let mut d = vec![
                                (Py::str("img_path"), Py::Str(img)),
                                (
                                    Py::str("h_w"),
                                    Py::Tuple(vec![
                                        Py::Int(i64::from(frame.height)),
                                        Py::Int(i64::from(frame.width)),
                                    ]),
                                ),
                            ];
                            for p in &frame.people {
                                d.push((person_id(&p.id), official_person(frame, p)));
                            }
                            Py::Dict(d)
                        })
                        .collect(),
                )
            })
            .collect(),
    )
}

/// Writes an official-format annotation pickle (`annot/{train,test}.pkl`) of `sequences`
/// (see [`official_value`]) atomically, creating its folder.
pub fn write_official_pkl(
    path: &Path,
    root: &Path,
    sequences: &[Vec<FrameAnnotation>],
) -> Result<(), DataError> {
    let bytes = to_pickle(&official_value(root, sequences)).map_err(|e| {
        DataError::io(path, std::io::Error::new(std::io::ErrorKind::InvalidInput, e))
    })?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    }
    grouprec_io::write_atomic(path, &bytes).map_err(|e| DataError::io(&e.path, e.source))
}
