//! The feature cache's extractor: a model's backbone run over the person crops that
//! `grouprec_data::features::write_feature_cache` cuts.

use burn::prelude::*;
use grouprec_data::DataError;
use grouprec_image::crops::{Crop, crops_to_tensor};
use grouprec_model::full::Backbone;

/// `backbone` on `device` as the feature cache's extractor: crops → `[n, D]` feature rows.
pub fn backbone_extractor<'a>(
    backbone: &'a Backbone,
    device: &'a Device,
) -> impl FnMut(&[Crop]) -> Result<Vec<Vec<f32>>, DataError> + 'a {
    move |crops: &[Crop]| {
        let x = crops_to_tensor(crops, device)?;
        let y = backbone.forward(x);
        let [n, d] = y.dims();
        let values: Vec<f32> = y.into_data().iter::<f32>().collect();
        if values.len() != n * d {
            return Err(DataError::Batch(format!(
                "backbone gave {} values for [{n}, {d}]",
                values.len()
            )));
        }
        Ok(values.chunks_exact(d).map(<[f32]>::to_vec).collect())
    }
}
