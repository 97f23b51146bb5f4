//! `crops_golden`: the official CLIFF crop (`relation`, 256×192, INTER_LINEAR) and SPIN crop
//! (`relation_joint`, 224×224, INTER_CUBIC, clipped) of `crop_source.png` for the golden's
//! `boxes`, with the CLIFF centre and scale. The crops are cut on the host (`grouprec-data`).

use std::path::Path;

use burn::prelude::*;
use grouprec_image::crops::{Crop, cliff_crop, crops_to_tensor, spin_crop};
use grouprec_image::read_rgb;

use crate::{Golden, ParityError, ParityRow, side_file};

/// Tolerance (relative L2 error) of every crops key.
pub const CROPS_TOLERANCE: f64 = 1e-3;

fn data_error(golden: &Golden, e: grouprec_image::Error) -> ParityError {
    ParityError::Golden { file: golden.name.clone(), reason: e.to_string() }
}

pub(crate) fn check(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let boxes = golden.get("boxes")?;
    if boxes.shape.len() != 2 || boxes.shape[1] != 4 {
        return Err(ParityError::Golden {
            file: golden.name.clone(),
            reason: format!("`boxes` has shape {:?}, expected [n, 4]", boxes.shape),
        });
    }
    let n = boxes.shape[0];
    let img = read_rgb(&side_file(dir, "crop_source.png")?).map_err(|e| data_error(golden, e))?;
    let mut cliff: Vec<Crop> = Vec::with_capacity(n);
    let mut spin: Vec<Crop> = Vec::with_capacity(n);
    for b in boxes.data.chunks_exact(4) {
        let bbox = [b[0], b[1], b[2], b[3]].map(f64::from);
        cliff.push(cliff_crop(&img, bbox).map_err(|e| data_error(golden, e))?);
        spin.push(spin_crop(&img, bbox).map_err(|e| data_error(golden, e))?);
    }
    let center: Vec<f32> = cliff.iter().flat_map(|c| c.center.map(|v| v as f32)).collect();
    let scale: Vec<f32> = cliff.iter().map(|c| c.scale as f32).collect();
    let center = Tensor::<1>::from_floats(center.as_slice(), device).reshape([n, 2]);
    let scale = Tensor::<1>::from_floats(scale.as_slice(), device);
    let cliff = crops_to_tensor(&cliff, device).map_err(|e| data_error(golden, e))?;
    let spin = crops_to_tensor(&spin, device).map_err(|e| data_error(golden, e))?;
    let name = golden.name.as_str();
    let row4 = |key: &str, t: Tensor<4>| -> Result<ParityRow, ParityError> {
        Ok(ParityRow::compare(name, key, t, golden.get(key)?, CROPS_TOLERANCE))
    };
    Ok(vec![
        row4("cliff_crops", cliff)?,
        ParityRow::compare(
            name,
            "cliff_center",
            center,
            golden.get("cliff_center")?,
            CROPS_TOLERANCE,
        ),
        ParityRow::compare(name, "cliff_scale", scale, golden.get("cliff_scale")?, CROPS_TOLERANCE),
        row4("spin_crops", spin)?,
    ])
}
