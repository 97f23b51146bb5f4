//! Pure geometry of GroupRec — rotations, cameras, projection, alignment — with no IO and no
//! model or dataset types.
//!
//! Tensor functions are differentiable burn expressions (they run on any device and inside
//! autodiff graphs); the small host-side solvers (Procrustes SVD, the weighted least-squares
//! translation fit) use nalgebra on `f64`.
//!
//! | official code | here |
//! |---|---|
//! | `utils/rotation_conversions.py::rotation_6d_to_matrix` (PyTorch3D, rows) | [`rot6d_to_matrix`] with [`Rot6dConvention::RowsPytorch3d`] |
//! | SPIN `utils/geometry.py::rot6d_to_rotmat` (columns, 2023 code) | [`rot6d_to_matrix`] with [`Rot6dConvention::ColumnsSpin`] |
//! | `rotation_conversions.py::matrix_to_axis_angle` | [`matrix_to_axis_angle`] |
//! | SPIN `utils/geometry.py::batch_rodrigues` | [`axis_angle_to_matrix_spin`] |
//! | `utils/smpl_torch_batch.py::SMPLModel.rodrigues` | [`axis_angle_to_matrix_smpl`] |
//! | `relation_head.forward` `bbox_info` (CLIFF constants; paper Eq. 5) | [`bbox_info`] |
//! | `utils/imutils.py::cam_crop2full` (paper Eq. 6) | [`cam_crop_to_full`] |
//! | `utils/geometry.py::perspective_projection` | [`perspective_projection`] |
//! | SPIN `compute_similarity_transform_batch` | [`procrustes_align`] |
//! | SPIN `estimate_translation_np` | [`estimate_translation`] |
#![warn(missing_docs)]

mod camera;
mod procrustes;
mod rotation;
mod translation;

pub use camera::{
    BboxInfoMode, CameraBatch, Intrinsics, bbox_info, cam_crop_to_full, perspective_projection,
};
pub use procrustes::{Similarity, procrustes_align, procrustes_align_host, similarity_transform};
pub use rotation::{
    Rot6dConvention, axis_angle_to_matrix_smpl, axis_angle_to_matrix_spin, matrix_to_axis_angle,
    rot6d_to_matrix,
};
pub use translation::{TranslationFit, estimate_translation};
