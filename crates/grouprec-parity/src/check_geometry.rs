//! `geometry_golden`: rotation conversions, crop → full camera, projection.

use std::path::Path;

use burn::prelude::*;
use grouprec_geometry::{
    CameraBatch, Rot6dConvention, axis_angle_to_matrix_spin, cam_crop_to_full,
    matrix_to_axis_angle, perspective_projection, rot6d_to_matrix,
};

use crate::{Golden, ParityError, ParityRow};

/// Tolerance (relative L2) of the geometry outputs.
pub const GEOMETRY_TOLERANCE: f64 = 1e-5;

pub(crate) fn check(
    golden: &Golden,
    _dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let g = |key: &str| golden.get(key);
    let name = golden.name.as_str();
    let tol = GEOMETRY_TOLERANCE;
    let rotmat = rot6d_to_matrix(golden.tensor::<2>("d6", device)?, Rot6dConvention::RowsPytorch3d);
    let axis_angle = matrix_to_axis_angle(golden.tensor::<3>("rotmat_from_d6", device)?);
    let rodrigues = axis_angle_to_matrix_spin(golden.tensor::<2>("axis_angle", device)?);
    let img_hw = golden.tensor::<2>("img_hw", device)?;
    let camera = CameraBatch {
        center: golden.tensor::<2>("center", device)?,
        scale: golden.tensor::<1>("scale", device)?,
        img_hw: img_hw.clone(),
        focal: golden.tensor::<1>("focal", device)?,
    };
    let cam_t = cam_crop_to_full(golden.tensor::<2>("crop_cam", device)?, &camera);
    // Principal point (W/2, H/2) from img_hw = (H, W).
    let principal =
        Tensor::cat(vec![img_hw.clone().narrow(1, 1, 1), img_hw.narrow(1, 0, 1)], 1) / 2.0;
    let projected = perspective_projection(
        golden.tensor::<3>("points", device)?,
        golden.tensor::<2>("cam_t", device)?,
        camera.focal.clone(),
        principal,
    );
    Ok(vec![
        ParityRow::compare(name, "rotmat_from_d6", rotmat, g("rotmat_from_d6")?, tol),
        ParityRow::compare(
            name,
            "axis_angle_from_rotmat",
            axis_angle,
            g("axis_angle_from_rotmat")?,
            tol,
        ),
        ParityRow::compare(
            name,
            "rotmat_from_axis_angle",
            rodrigues,
            g("rotmat_from_axis_angle")?,
            tol,
        ),
        ParityRow::compare(name, "cam_t", cam_t, g("cam_t")?, tol),
        ParityRow::compare(name, "projected", projected, g("projected")?, tol),
    ])
}
