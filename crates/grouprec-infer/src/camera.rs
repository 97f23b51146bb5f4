//! The camera an image is reconstructed with: focal length and principal point in pixels.
//!
//! The network predicts a weak-perspective camera per crop and turns it into a full-image
//! translation with the focal length and the principal point (CLIFF's `cam_crop2full`, which
//! takes the principal point to be the image centre `(W/2, H/2)`). A principal point elsewhere
//! is honoured by handing the model a virtual image of size `(2·cx, 2·cy)`: `cam_crop2full` and
//! `bbox_info` only ever use the image size through `W/2` and `H/2`, so this is exact.

use grouprec_geometry::Intrinsics;
use serde::{Deserialize, Serialize};

use crate::InferError;

/// JTA's camera, which the official demo hard-codes for every image.
pub const JTA_FOCAL: f64 = 1158.0;
/// JTA's principal point (its images are 1920×1080).
pub const JTA_PRINCIPAL_POINT: [f64; 2] = [960.0, 540.0];

/// How to choose the camera of an image.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraChoice {
    /// CLIFF's convention: focal = image diagonal `sqrt(W² + H²)`, principal point at the centre.
    Diagonal,
    /// JTA's fixed camera (the official demo's choice for every image).
    Jta,
    /// A given focal length, principal point at the centre.
    Focal(f64),
    /// Given intrinsics.
    Intrinsics(Intrinsics),
}

/// An intrinsics file: `{"fx", "fy", "cx", "cy"}` or `{"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]}`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum IntrinsicsFile {
    Named(Intrinsics),
    Matrix {
        #[serde(rename = "K")]
        k: [[f64; 3]; 3],
    },
}

/// Parses an intrinsics JSON document (either layout of the module docs). The model takes one
/// focal length: `fx` is used, and a different `fy` is refused rather than silently ignored.
pub fn intrinsics_from_json(text: &str) -> Result<Intrinsics, String> {
    let parsed: IntrinsicsFile = serde_json::from_str(text).map_err(|e| {
        format!("{e} (expected {{\"fx\", \"fy\", \"cx\", \"cy\"}} or {{\"K\": 3×3}})")
    })?;
    let k = match parsed {
        IntrinsicsFile::Named(k) => k,
        IntrinsicsFile::Matrix { k } => {
            if k[0][1] != 0.0 || k[1][0] != 0.0 || k[2] != [0.0, 0.0, 1.0] {
                return Err(format!("K {k:?} has skew or is not a pinhole matrix"));
            }
            Intrinsics { fx: k[0][0], fy: k[1][1], cx: k[0][2], cy: k[1][2] }
        }
    };
    validate(&k)?;
    Ok(k)
}

/// Reads an intrinsics JSON file ([`intrinsics_from_json`]).
pub fn intrinsics_from_file(path: &std::path::Path) -> Result<Intrinsics, InferError> {
    let text = std::fs::read_to_string(path).map_err(|e| InferError::io(path, "reading", e))?;
    intrinsics_from_json(&text)
        .map_err(|reason| InferError::Intrinsics { path: path.to_owned(), reason })
}

fn validate(k: &Intrinsics) -> Result<(), String> {
    let v = [k.fx, k.fy, k.cx, k.cy];
    if v.iter().any(|x| !x.is_finite()) || k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(format!("intrinsics {k:?}: focal lengths must be finite and > 0"));
    }
    if k.cx <= 0.0 || k.cy <= 0.0 {
        return Err(format!("intrinsics {k:?}: the principal point must be > 0"));
    }
    if (k.fx - k.fy).abs() > 1e-3 * k.fx {
        return Err(format!(
            "intrinsics {k:?}: fx ≠ fy; the model takes one focal length (square pixels)"
        ));
    }
    Ok(())
}

/// The camera used for one image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageCamera {
    /// Focal length in pixels.
    pub focal: f64,
    /// Principal point `(cx, cy)` in pixels.
    pub principal_point: [f64; 2],
}

impl ImageCamera {
    /// The image size handed to the model so that its `(W/2, H/2)` is the principal point.
    pub fn model_image_size(&self) -> [f64; 2] {
        [2.0 * self.principal_point[0], 2.0 * self.principal_point[1]]
    }

    /// Pinhole projection of a camera-space point (`u = f·x/z + cx`, `v = f·y/z + cy`), as the
    /// official `perspective_projection`.
    pub fn project(&self, p: [f32; 3]) -> [f32; 2] {
        let (f, [cx, cy]) = (self.focal, self.principal_point);
        let z = f64::from(p[2]);
        [(f * f64::from(p[0]) / z + cx) as f32, (f * f64::from(p[1]) / z + cy) as f32]
    }
}

impl CameraChoice {
    /// Short name for reports (`diagonal`, `jta`, `focal`, `intrinsics`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Diagonal => "diagonal",
            Self::Jta => "jta",
            Self::Focal(_) => "focal",
            Self::Intrinsics(_) => "intrinsics",
        }
    }

    /// The camera of a `width × height` image.
    pub fn resolve(&self, width: u32, height: u32) -> Result<ImageCamera, InferError> {
        let (w, h) = (f64::from(width), f64::from(height));
        let centre = [w / 2.0, h / 2.0];
        let camera = match self {
            Self::Diagonal => ImageCamera { focal: w.hypot(h), principal_point: centre },
            Self::Jta => ImageCamera { focal: JTA_FOCAL, principal_point: JTA_PRINCIPAL_POINT },
            Self::Focal(f) => ImageCamera { focal: *f, principal_point: centre },
            Self::Intrinsics(k) => {
                validate(k).map_err(InferError::Camera)?;
                ImageCamera { focal: k.fx, principal_point: [k.cx, k.cy] }
            }
        };
        if !(camera.focal.is_finite() && camera.focal > 0.0) {
            return Err(InferError::Camera(format!(
                "focal length {} must be finite and > 0",
                camera.focal
            )));
        }
        Ok(camera)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_default_focal_is_the_image_diagonal() {
        let c = CameraChoice::Diagonal.resolve(1920, 1080).unwrap();
        assert!((c.focal - 2202.9071700822983).abs() < 1e-9);
        assert_eq!(c.principal_point, [960.0, 540.0]);
        assert_eq!(c.model_image_size(), [1920.0, 1080.0]);
        let jta = CameraChoice::Jta.resolve(640, 480).unwrap();
        assert_eq!((jta.focal, jta.principal_point), (1158.0, [960.0, 540.0]));
    }

    #[test]
    fn intrinsics_files_parse_in_both_layouts_and_bad_ones_are_refused() {
        let a = intrinsics_from_json(r#"{"fx": 1000, "fy": 1000, "cx": 300, "cy": 200}"#);
        let b = intrinsics_from_json(r#"{"K": [[1000, 0, 300], [0, 1000, 200], [0, 0, 1]]}"#);
        let a = a.unwrap();
        assert_eq!(a, b.unwrap());
        let c = CameraChoice::Intrinsics(a).resolve(640, 480).unwrap();
        assert_eq!(c.model_image_size(), [600.0, 400.0]);
        for bad in [
            r#"{"fx": 1000, "fy": 900, "cx": 300, "cy": 200}"#,
            r#"{"fx": -1, "fy": -1, "cx": 300, "cy": 200}"#,
            r#"{"K": [[1000, 3, 300], [0, 1000, 200], [0, 0, 1]]}"#,
            r#"{"fx": 1000}"#,
            "not json",
        ] {
            assert!(intrinsics_from_json(bad).is_err(), "{bad}");
        }
        assert!(CameraChoice::Focal(f64::NAN).resolve(10, 10).is_err());
    }

    #[test]
    fn projection_is_the_pinhole_model() {
        let c = ImageCamera { focal: 1000.0, principal_point: [320.0, 240.0] };
        assert_eq!(c.project([0.3, -0.2, 5.0]), [380.0, 200.0]);
    }
}
