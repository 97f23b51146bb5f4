//! Box descriptor, crop camera → full-image translation, and perspective projection
//! (paper Eq. 5–6).

use burn::prelude::*;

/// Per-person crop and camera geometry shared by the box descriptor and the camera conversion.
///
/// Padding slots of the official loader hold centre (0, 0), scale 0, image size 0 × 0 and
/// focal 1; every function here is finite on them.
#[derive(Debug, Clone)]
pub struct CameraBatch {
    /// Crop centre in full-image pixels `(cx, cy)`, `[n, 2]`.
    pub center: Tensor<2>,
    /// Crop scale `s` (box side `b = 200·s` pixels), `[n]`.
    pub scale: Tensor<1>,
    /// Full image `(H, W)` in pixels, `[n, 2]`.
    pub img_hw: Tensor<2>,
    /// Focal length in pixels, `[n]`.
    pub focal: Tensor<1>,
}

impl CameraBatch {
    /// Offset of the crop centre from the principal point `(W/2, H/2)`, `[n, 2]` as (x, y).
    fn center_offset(&self) -> Tensor<2> {
        let h = self.img_hw.clone().narrow(1, 0, 1);
        let w = self.img_hw.clone().narrow(1, 1, 1);
        let principal = Tensor::cat(vec![w, h], 1) / 2.0; // [n, 2] = (W/2, H/2)
        self.center.clone() - principal
    }
}

/// Pinhole intrinsics in pixels: the camera of an annotation or a photo.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

/// How the 3-d box descriptor `b` is normalised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BboxInfoMode {
    /// The constants the released weights were trained with (CLIFF, H36M statistics):
    /// `(2.8·(cx − W/2)/f, 2.8·(cy − H/2)/f, (b − 0.24 f)/(0.06 f))`.
    #[default]
    Cliff,
    /// The paper's Eq. 5: `((cx − W/2)/f, (cy − H/2)/f, b/f)`.
    Plain,
}

/// The box descriptor `bbox_info` fed to the relation head.
///
/// # Shapes
/// - returns `[n, 3]`
pub fn bbox_info(camera: &CameraBatch, mode: BboxInfoMode) -> Tensor<2> {
    let [n] = camera.focal.dims();
    let focal = camera.focal.clone().reshape([n, 1]);
    let b = camera.scale.clone().reshape([n, 1]) * 200.0;
    let offset = camera.center_offset() / focal.clone(); // [n, 2]
    match mode {
        BboxInfoMode::Cliff => {
            let size = (b - focal.clone() * 0.24) / (focal * 0.06);
            Tensor::cat(vec![offset * 2.8, size], 1)
        }
        BboxInfoMode::Plain => Tensor::cat(vec![offset, b / focal], 1),
    }
}

/// Weak-perspective crop camera `(s, tx, ty)` → full-image translation `(t_X, t_Y, t_Z)`,
/// the official `cam_crop2full` (paper Eq. 6).
///
/// With `bs = 200·scale·s + 1e-9`: `t_Z = 2f/bs`, `t_X = 2(cx − W/2)/bs + tx`,
/// `t_Y = 2(cy − H/2)/bs + ty`.
///
/// # Shapes
/// - `crop_cam`: `[n, 3]`
/// - returns `[n, 3]`
pub fn cam_crop_to_full(crop_cam: Tensor<2>, camera: &CameraBatch) -> Tensor<2> {
    let [n, _] = crop_cam.dims();
    let s = crop_cam.clone().narrow(1, 0, 1);
    let txy = crop_cam.narrow(1, 1, 2);
    let bs = camera.scale.clone().reshape([n, 1]) * 200.0 * s + 1e-9;
    let tz = camera.focal.clone().reshape([n, 1]) * 2.0 / bs.clone();
    let txy = camera.center_offset() * 2.0 / bs + txy;
    Tensor::cat(vec![txy, tz], 1)
}

/// Pinhole projection of camera-frame points: `K·((X + t)/Z)` with `K = [[f, 0, cx], [0, f,
/// cy], [0, 0, 1]]`, identity rotation (the official `perspective_projection`).
///
/// # Shapes
/// - `points`: `[n, j, 3]`, `translation`: `[n, 3]`, `focal`: `[n]`, `principal`: `[n, 2]`
/// - returns `[n, j, 2]` pixels
pub fn perspective_projection(
    points: Tensor<3>,
    translation: Tensor<2>,
    focal: Tensor<1>,
    principal: Tensor<2>,
) -> Tensor<3> {
    let [n, _, _] = points.dims();
    let points = points + translation.reshape([n, 1, 3]);
    let z = points.clone().narrow(2, 2, 1); // [n, j, 1]
    let xy = points.narrow(2, 0, 2) / z; // [n, j, 2]
    xy * focal.reshape([n, 1, 1]) + principal.reshape([n, 1, 2])
}
