//! Meshes, skeletons and cameras in, pictures and scene files out, in memory — a CPU z-buffer
//! rasteriser and the GLB and OBJ encoders, with no file IO and no model or dataset types.
//!
//! Coordinates are the official demo's camera space: the camera sits at the origin looking down
//! +z, x points right and y points **down** (image convention), metres. Pixel `(i, j)` covers
//! `[i, i+1) × [j, j+1)` of the continuous image plane, so its centre is at `(i + 0.5, j + 0.5)`
//! (the OpenGL/pyrender convention the demo's renderer uses).
//!
//! | piece | here |
//! |---|---|
//! | pinhole camera, side and top views | [`Camera`], [`Camera::side_view`], [`Camera::top_view`] |
//! | z-buffer overlay of people's meshes | [`render`] with [`Scene`], [`RenderOptions`] |
//! | joints-only model overlay | [`draw_skeleton`] |
//! | one colour per person | [`palette`] |
//! | binary glTF 2.0 scene, one node per person | [`write_glb`] |
//! | binary glTF 2.0 of skinned, animated characters (tracked people of a clip) | [`write_animated_glb`] |
//! | Biovision Hierarchy motion of one skeleton | [`write_bvh`] |
//! | Wavefront OBJ per person (the official demo's `save_demo_results`) | [`write_obj`] |
//!
//! An [`Image`] is plain RGBA8, row-major; `image::RgbaImage::from_raw(w, h, img.into_rgba8())`
//! turns it into the `image` crate's buffer without copying.
#![warn(missing_docs)]

mod bvh;
mod camera;
mod error;
mod glb;
mod glb_anim;
mod image;
mod obj;
mod palette;
mod raster;
mod scene;
mod skeleton;
#[cfg(test)]
mod test_meshes;

pub use bvh::{BvhMotion, quaternion_to_zxy_degrees, write_bvh};
pub use camera::{Camera, DEFAULT_NEAR, Intrinsics, Pose};
pub use error::Error;
pub use glb::{GlbMesh, ROOT_NODE_NAME, write_glb};
pub use glb_anim::{AnimatedCharacter, write_animated_glb};
pub use image::Image;
pub use obj::write_obj;
pub use palette::palette;
pub use raster::{Light, RenderOptions, Shading, render};
pub use scene::{MeshInstance, Scene, vertex_normals};
pub use skeleton::{SkeletonStyle, draw_skeleton};
