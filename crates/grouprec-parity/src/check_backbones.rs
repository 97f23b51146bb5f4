//! `relation_hrnet_w48_golden` and `relation_joint_resnet50_golden`: the image backbones on
//! formula weights, fed the golden's valid crops, against `zero.backbone_features`.
//!
//! The head rows of these goldens belong to the head's checks; [`backbone_features`] returns
//! the features so such a check can continue from them.

use std::path::Path;

use burn::prelude::*;
use grouprec_backbone::{
    Hrnet, HrnetConfig, OFFICIAL_PREFIX, Resnet, ResnetConfig, WeightSource, load_weights,
};

use crate::formula::{formula_state_dict, read_manifest};
use crate::{Golden, ParityError, ParityRow, side_file};

/// Tolerance (relative L2) of the backbone features: deep nets on formula weights, features
/// of magnitude ~10³ in float32.
pub const BACKBONE_TOLERANCE: f64 = 1e-3;

/// Output key of the backbone rows.
pub const FEATURES_KEY: &str = "zero.backbone_features";

/// The two shipped backbones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BackboneKind {
    /// HRNet-W48-C, `relation` (256×192 crops).
    HrnetW48,
    /// ResNet-50 with `AvgPool2d(7, 7)`, `relation_joint` (224×224 crops).
    Resnet50Joint,
}

impl BackboneKind {
    /// Key manifest of the full official model.
    pub(crate) fn manifest(self) -> &'static str {
        match self {
            Self::HrnetW48 => "relation_hrnet_w48_keys.json",
            Self::Resnet50Joint => "relation_joint_resnet50_keys.json",
        }
    }
}

/// A backbone with its formula weights loaded.
#[derive(Debug)]
pub(crate) enum LoadedBackbone {
    /// HRNet.
    Hrnet(Box<Hrnet>),
    /// ResNet.
    Resnet(Box<Resnet>),
}

impl LoadedBackbone {
    pub(crate) fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        match self {
            Self::Hrnet(m) => m.forward(x),
            Self::Resnet(m) => m.forward(x),
        }
    }
}

/// Builds `kind` and imports the formula weights of the manifest's `backbone.*` keys, as a
/// full-model checkpoint would be imported (prefix stripped, counters ignored).
pub(crate) fn formula_backbone(
    kind: BackboneKind,
    dir: &Path,
    device: &Device,
) -> Result<LoadedBackbone, ParityError> {
    let entries = read_manifest(&side_file(dir, kind.manifest()))?;
    let bytes = formula_state_dict(entries.iter().filter(|e| e.key.starts_with(OFFICIAL_PREFIX)))?;
    let source = WeightSource::SafetensorsBytes(bytes);
    let failed = |e: grouprec_backbone::WeightsError| ParityError::Golden {
        file: kind.manifest().to_owned(),
        reason: e.to_string(),
    };
    Ok(match kind {
        BackboneKind::HrnetW48 => {
            let mut m = HrnetConfig::w48().init(device);
            load_weights(&mut m, source, OFFICIAL_PREFIX).map_err(failed)?;
            LoadedBackbone::Hrnet(Box::new(m))
        }
        BackboneKind::Resnet50Joint => {
            let mut m = ResnetConfig::resnet50_relation_joint().init(device);
            load_weights(&mut m, source, OFFICIAL_PREFIX).map_err(failed)?;
            LoadedBackbone::Resnet(Box::new(m))
        }
    })
}

/// The crops of `input.img` (B, N, 3, H, W) whose `input.valid` (B, N) is set, in row-major
/// (B, N) order, as the official model gathers them: `[n_valid, 3, H, W]`.
pub(crate) fn valid_crops(golden: &Golden, device: &Device) -> Result<Tensor<4>, ParityError> {
    let img = golden.get("input.img")?;
    let valid = golden.get("input.valid")?;
    let bad = |reason: String| ParityError::Golden { file: golden.name.clone(), reason };
    let [b, n, c, h, w]: [usize; 5] = img
        .shape
        .clone()
        .try_into()
        .map_err(|_| bad(format!("input.img has shape {:?}, expected rank 5", img.shape)))?;
    if valid.shape != [b, n] {
        return Err(bad(format!("input.valid has shape {:?}, expected [{b}, {n}]", valid.shape)));
    }
    let crop = c * h * w;
    let mut data = Vec::new();
    for (slot, &v) in valid.data.iter().enumerate() {
        if v > 0.5 {
            data.extend_from_slice(&img.data[slot * crop..(slot + 1) * crop]);
        }
    }
    let count = data.len() / crop;
    Ok(Tensor::<1>::from_floats(data.as_slice(), device).reshape([count, c, h, w]))
}

/// Runs `kind` on the golden's valid crops: the features and their parity row.
pub(crate) fn backbone_features(
    golden: &Golden,
    dir: &Path,
    device: &Device,
    kind: BackboneKind,
) -> Result<(Tensor<2>, ParityRow), ParityError> {
    let model = formula_backbone(kind, dir, device)?;
    let features = model.forward(valid_crops(golden, device)?);
    let row = ParityRow::compare(
        golden.name.as_str(),
        FEATURES_KEY,
        features.clone(),
        golden.get(FEATURES_KEY)?,
        BACKBONE_TOLERANCE,
    );
    Ok((features, row))
}

/// `relation_hrnet_w48_golden` (backbone rows).
pub(crate) fn check_hrnet(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let (_, row) = backbone_features(golden, dir, device, BackboneKind::HrnetW48)?;
    Ok(vec![row])
}

/// `relation_joint_resnet50_golden` (backbone rows).
pub(crate) fn check_resnet(
    golden: &Golden,
    dir: &Path,
    device: &Device,
) -> Result<Vec<ParityRow>, ParityError> {
    let (_, row) = backbone_features(golden, dir, device, BackboneKind::Resnet50Joint)?;
    Ok(vec![row])
}
