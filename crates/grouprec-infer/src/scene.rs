//! A reconstruction as pictures and scene files, through `grouprec-render`: the mesh overlay on
//! the photo, the side view, the skeleton overlay of the joint model, one OBJ per person and
//! one GLB scene with every person.
//!
//! Every picture uses the camera the people were placed with, so the overlay is where the
//! network put them; colours come from [`grouprec_render::palette`] by person index, the same in
//! every picture and in the GLB.

use grouprec_image::RgbImage;
use grouprec_render::{
    Camera, GlbMesh, Image, MeshInstance, RenderOptions, Scene, SkeletonStyle, draw_skeleton,
    palette, render, write_glb,
};

use crate::InferError;
use crate::camera::ImageCamera;
use crate::reconstruct::Reconstruction;

/// Bones drawn by [`skeleton_overlay`], by Halpe joint name (only pairs whose both joints the
/// model outputs are drawn).
pub const BONES: [(&str, &str); 20] = [
    ("head_top", "neck"),
    ("neck", "left_shoulder"),
    ("neck", "right_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("left_shoulder", "left_hip"),
    ("right_shoulder", "right_hip"),
    ("left_hip", "right_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("left_ankle", "left_heel"),
    ("right_ankle", "right_heel"),
    ("left_ankle", "left_big_toe"),
    ("right_ankle", "right_big_toe"),
    ("nose", "left_eye"),
    ("nose", "right_eye"),
];

fn render_error(e: grouprec_render::Error) -> InferError {
    InferError::Encode(format!("render: {e}"))
}

/// The renderer's camera for an image camera and size.
pub fn render_camera(camera: ImageCamera, width: u32, height: u32) -> Camera {
    let mut c = Camera::pinhole(camera.focal as f32, width, height);
    c.intrinsics.cx = camera.principal_point[0] as f32;
    c.intrinsics.cy = camera.principal_point[1] as f32;
    c
}

fn to_image(img: &RgbImage) -> Result<Image, InferError> {
    let rgba: Vec<u8> = img.pixels().flat_map(|p| [p[0], p[1], p[2], 255]).collect();
    Image::from_rgba8(img.width(), img.height(), rgba).map_err(render_error)
}

fn to_rgb(img: &Image) -> RgbImage {
    let rgb: Vec<u8> = img.as_rgba8().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    // Sizes come from the image itself, so the buffer always fits.
    RgbImage::from_raw(img.width(), img.height(), rgb)
        .unwrap_or_else(|| unreachable!("an RGB buffer of the image's own size"))
}

fn meshes<'a>(rec: &'a Reconstruction, faces: &'a [[u32; 3]]) -> Scene<'a> {
    Scene {
        meshes: rec
            .people
            .iter()
            .enumerate()
            .filter_map(|(i, p)| {
                p.vertices.as_deref().map(|v| MeshInstance {
                    vertices: v,
                    faces,
                    colour: palette(i),
                })
            })
            .collect(),
    }
}

/// The people's meshes over the photo (z-buffered, shaded, 80 % opaque).
pub fn overlay(
    image: &RgbImage,
    rec: &Reconstruction,
    faces: &[[u32; 3]],
    camera: ImageCamera,
) -> Result<RgbImage, InferError> {
    let cam = render_camera(camera, image.width(), image.height());
    let bg = to_image(image)?;
    let out = render(&meshes(rec, faces), &cam, &RenderOptions::default(), Some(&bg))
        .map_err(render_error)?;
    Ok(to_rgb(&out))
}

/// The same crowd seen from its right-hand side (depth becomes the horizontal axis), on a
/// white canvas of the photo's size: depth errors invisible from the front show here.
pub fn side_view(
    image: &RgbImage,
    rec: &Reconstruction,
    faces: &[[u32; 3]],
    camera: ImageCamera,
) -> Result<RgbImage, InferError> {
    let scene = meshes(rec, faces);
    let cam = render_camera(camera, image.width(), image.height()).side_view(scene.vertices());
    let options = RenderOptions { alpha: 1.0, ..RenderOptions::default() };
    Ok(to_rgb(&render(&scene, &cam, &options, None).map_err(render_error)?))
}

/// The joint model's people as skeletons over the photo, one colour per person.
pub fn skeleton_overlay(
    image: &RgbImage,
    rec: &Reconstruction,
    joint_names: &[&str],
) -> Result<RgbImage, InferError> {
    let index = |name: &str| joint_names.iter().position(|n| *n == name);
    let edges: Vec<[usize; 2]> =
        BONES.iter().filter_map(|(a, b)| Some([index(a)?, index(b)?])).collect();
    let mut out = to_image(image)?;
    let thickness = (image.width().max(image.height()) as f32 / 400.0).max(2.0);
    for (i, p) in rec.people.iter().enumerate() {
        let style = SkeletonStyle {
            line_colour: palette(i),
            joint_colour: [255, 255, 255],
            thickness,
            joint_radius: thickness * 1.2,
        };
        draw_skeleton(&mut out, &p.keypoints_2d, &edges, &style).map_err(render_error)?;
    }
    Ok(to_rgb(&out))
}

/// A person's mesh as OBJ text (camera-frame vertices, 1-based faces, as the official demo),
/// through the body-model crate's writer (the one `grouprec smpl export-obj` uses).
pub fn obj(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<Vec<u8>, InferError> {
    let flat: Vec<f64> = vertices.iter().flatten().map(|&v| f64::from(v)).collect();
    let mut out = Vec::with_capacity(vertices.len() * 36 + faces.len() * 20);
    grouprec_render::write_obj(&mut out, &flat, faces)
        .map_err(|e| InferError::Encode(format!("obj: {e}")))?;
    Ok(out)
}

/// Every person's mesh in one binary glTF scene (one named node per person, person colours).
pub fn glb(rec: &Reconstruction, faces: &[[u32; 3]]) -> Result<Vec<u8>, InferError> {
    let meshes: Vec<GlbMesh<'_>> = rec
        .people
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            p.vertices.as_deref().map(|v| GlbMesh {
                name: format!("person_{i:03}"),
                vertices: v,
                faces,
                colour: palette(i),
            })
        })
        .collect();
    write_glb(&meshes).map_err(render_error)
}

/// PNG bytes of an RGB image.
pub fn png(img: &RgbImage) -> Result<Vec<u8>, InferError> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| InferError::Encode(format!("png: {e}")))?;
    Ok(bytes.into_inner())
}
