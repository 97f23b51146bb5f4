//! `smpl_golden`: the official SMPL layer on the synthetic model, read from both its `.pkl`
//! and its `.npz` layout.

use std::path::Path;

use burn::prelude::*;
use grouprec_smpl::load::{load_npz, load_pkl, load_regressor_npy};
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplData, SmplInput};

use crate::{Golden, ParityError, ParityRow, side_file};

/// Tolerance (relative L2) of SMPL outputs.
pub const SMPL_TOLERANCE: f64 = 1e-5;

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let pkl = load_pkl(&side_file(dir, "smpl_synthetic.pkl")?)?;
    let npz = load_npz(&side_file(dir, "smpl_synthetic.npz")?)?;
    let mut rows = Vec::new();
    for (variant, data) in [("pkl", pkl), ("npz", npz)] {
        rows.extend(check_model(golden, dir, data, variant, device)?);
    }
    Ok(rows)
}

fn check_model(
    golden: &Golden,
    dir: &Path,
    data: SmplData,
    variant: &str,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let halpe = load_regressor_npy(&side_file(dir, "J_regressor_halpe.npy")?, data.num_vertices)?;
    let smpl = Smpl::new(&BodyModel { data, halpe: Some(halpe), h36m: None }, device);
    let out = smpl.forward(SmplInput {
        betas: golden.tensor::<2>("betas", device)?,
        pose: Pose::AxisAngle(golden.tensor::<2>("thetas", device)?),
        translation: Some(golden.tensor::<2>("trans", device)?),
    });
    let name = format!("{}[{variant}]", golden.name);
    let mut rows = vec![
        ParityRow::compare(&name, "verts", out.vertices, golden.get("verts")?, SMPL_TOLERANCE),
        ParityRow::compare(
            &name,
            "joints_smpl",
            out.joints,
            golden.get("joints_smpl")?,
            SMPL_TOLERANCE,
        ),
    ];
    if let Some(h) = out.halpe {
        rows.push(ParityRow::compare(
            &name,
            "joints_halpe",
            h,
            golden.get("joints_halpe")?,
            SMPL_TOLERANCE,
        ));
    }
    Ok(rows)
}
