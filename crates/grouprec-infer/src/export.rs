//! A reconstruction as the files people open: the schema record behind `<stem>.json` and the
//! smplx-compatible `<stem>_smpl.npz`, as in-memory values (the command writes them).

use std::io::{Cursor, Write};

use crate::InferError;
use crate::reconstruct::Reconstruction;
use crate::schema::{
    CameraInfo, DetectorInfo, ImageInfo, ImageResult, ModelInfo, PersonResult, SCHEMA_VERSION,
    SmplParams,
};

/// Everything of an image's result that is not the people.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultContext {
    /// The photo.
    pub image: ImageInfo,
    /// Its camera.
    pub camera: CameraInfo,
    /// The model.
    pub model: ModelInfo,
    /// The boxes' source.
    pub detector: DetectorInfo,
    /// Row names of the joints.
    pub joint_names: Vec<String>,
}

/// The schema record of a reconstruction.
pub fn image_result(context: ResultContext, rec: &Reconstruction) -> ImageResult {
    let people = rec
        .people
        .iter()
        .enumerate()
        .map(|(index, p)| PersonResult {
            index,
            bbox: p.bbox,
            score: p.score,
            group: p.group,
            smpl: match (&p.pose, &p.betas) {
                (Some(pose), Some(betas)) => {
                    Some(SmplParams { pose: pose.clone(), betas: betas.clone() })
                }
                _ => None,
            },
            translation: p.translation,
            keypoints_2d: p.keypoints_2d.clone(),
            joints_3d: p.joints_3d.clone(),
            track_id: p.track_id,
            fit: None,
        })
        .collect();
    ImageResult {
        schema_version: SCHEMA_VERSION,
        image: context.image,
        camera: context.camera,
        model: context.model,
        detector: context.detector,
        joint_names: context.joint_names,
        people,
        skipped: rec.skipped.clone(),
        fit: None,
    }
}

/// `.npy` bytes of a C-order `<f4` array.
fn npy(shape: &[u64], data: &[f32]) -> std::io::Result<Vec<u8>> {
    use npyz::WriterBuilder;
    let mut bytes = Vec::new();
    let mut w =
        npyz::WriteOptions::new().default_dtype().shape(shape).writer(&mut bytes).begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()?;
    Ok(bytes)
}

/// The SMPL parameters of every person as smplx's `.npz` layout, leading axis = person:
/// `global_orient` `(P, 3)`, `body_pose` `(P, 69)`, `betas` `(P, 10)`, `transl` `(P, 3)`
/// (float32, stored members; `np.load` and `smplx.SMPL(**params)` read it). An image without
/// people gives arrays with a leading 0.
///
/// Errors for the joint model (no SMPL parameters).
pub fn smplx_npz(rec: &Reconstruction) -> Result<Vec<u8>, InferError> {
    let p = rec.people.len() as u64;
    let (mut global, mut body, mut betas, mut transl) = (vec![], vec![], vec![], vec![]);
    let mut num_betas = 10u64;
    for person in &rec.people {
        let (Some(pose), Some(b)) = (&person.pose, &person.betas) else {
            return Err(InferError::Model("the joint model has no SMPL parameters".into()));
        };
        global.extend_from_slice(&pose[..3]);
        body.extend_from_slice(&pose[3..]);
        num_betas = b.len() as u64;
        betas.extend_from_slice(b);
        transl.extend_from_slice(&person.translation);
    }
    npz(&[
        ("global_orient", &[p, 3], &global),
        ("body_pose", &[p, 69], &body),
        ("betas", &[p, num_betas], &betas),
        ("transl", &[p, 3], &transl),
    ])
}

/// The joint model's people as `.npz`, leading axis = person: `joints_3d` `(P, J, 3)` (camera
/// frame, metres), `keypoints_2d` `(P, J, 2)` (pixels), `transl` `(P, 3)`, `bbox` `(P, 4)`,
/// `score` `(P,)` (float32). Works for the SMPL models too (their Halpe-26 joints).
pub fn joints_npz(rec: &Reconstruction) -> Result<Vec<u8>, InferError> {
    let p = rec.people.len() as u64;
    let j = rec.people.first().map_or(0, |p| p.joints_3d.len()) as u64;
    let mut joints = Vec::new();
    let mut keypoints = Vec::new();
    let mut transl = Vec::new();
    let mut bbox = Vec::new();
    let mut score = Vec::new();
    for person in &rec.people {
        joints.extend(person.joints_3d.iter().flatten());
        keypoints.extend(person.keypoints_2d.iter().flatten());
        transl.extend_from_slice(&person.translation);
        bbox.extend(person.bbox.iter().map(|&v| v as f32));
        score.push(person.score as f32);
    }
    npz(&[
        ("joints_3d", &[p, j, 3], &joints),
        ("keypoints_2d", &[p, j, 2], &keypoints),
        ("transl", &[p, 3], &transl),
        ("bbox", &[p, 4], &bbox),
        ("score", &[p], &score),
    ])
}

/// An `.npz` of float32 members (stored, not deflated: numpy reads both, and the arrays are
/// small).
pub(crate) fn npz(members: &[(&str, &[u64], &[f32])]) -> Result<Vec<u8>, InferError> {
    let io = |e: std::io::Error| InferError::Encode(format!("npz: {e}"));
    let zip_error = |e: zip::result::ZipError| InferError::Encode(format!("npz: {e}"));
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for &(name, shape, data) in members {
        let expected: u64 = shape.iter().product();
        if expected != data.len() as u64 {
            return Err(InferError::Encode(format!(
                "npz member {name}: {} values for shape {shape:?}",
                data.len()
            )));
        }
        zip.start_file(format!("{name}.npy"), options).map_err(zip_error)?;
        zip.write_all(&npy(shape, data).map_err(io)?).map_err(io)?;
    }
    Ok(zip.finish().map_err(zip_error)?.into_inner())
}
