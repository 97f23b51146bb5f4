//! A reconstruction as pictures and scene files, through `grouprec-render`: the mesh overlay on
//! the photo, the side view, the skeleton overlay of the joint model, one OBJ per person and
//! one GLB scene with every person.
//!
//! Every picture uses the camera the people were placed with, so the overlay is where the
//! network put them; colours come from [`grouprec_render::palette`] by person index (by track id in a clip), the same in
//! every picture and in the GLB. A photo larger than the pictures' longest side
//! ([`picture_frame`]) is drawn on downscaled, with the camera scaled by the same factor, so
//! that the overlay of a gigapixel frame is a picture a viewer opens (and not 1.2 GB twice
//! over in the renderer's buffers).

use std::borrow::Cow;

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

/// Default longest side of the pictures (`--picture-max-side`): 4096 px, a 4K screen.
pub const DEFAULT_PICTURE_MAX_SIDE: u32 = 4096;

/// The photo and camera the pictures of an image are drawn on.
#[derive(Debug, Clone, PartialEq)]
pub struct PictureFrame<'a> {
    /// The photo, downscaled when its longest side is over the limit (else the photo).
    pub background: Cow<'a, RgbImage>,
    /// The image camera scaled to `background`.
    pub camera: ImageCamera,
    /// `background` pixels per photo pixel (1 when not downscaled).
    pub scale: f64,
}

/// The factor that brings a `width × height` photo's longest side to at most `max_side`
/// (`None`: full size), never above 1.
pub fn picture_scale(width: u32, height: u32, max_side: Option<u32>) -> f64 {
    let longest = width.max(height);
    match max_side {
        Some(side) if side > 0 && longest > side => f64::from(side) / f64::from(longest),
        _ => 1.0,
    }
}

/// The photo at [`picture_scale`] (an area-averaging downscale, `image`'s `thumbnail`) with
/// its camera scaled: focal and principal point times the factor, so every projected point
/// lands at its photo position times the factor.
pub fn picture_frame(
    image: &RgbImage,
    camera: ImageCamera,
    max_side: Option<u32>,
) -> PictureFrame<'_> {
    let scale = picture_scale(image.width(), image.height(), max_side);
    if scale == 1.0 {
        return PictureFrame { background: Cow::Borrowed(image), camera, scale };
    }
    let side = |v: u32| ((f64::from(v) * scale).round() as u32).max(1);
    let background = image::imageops::thumbnail(image, side(image.width()), side(image.height()));
    let camera = ImageCamera {
        focal: camera.focal * scale,
        principal_point: camera.principal_point.map(|c| c * scale),
    };
    PictureFrame { background: Cow::Owned(background), camera, scale }
}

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
                    colour: colour_of(i, p),
                })
            })
            .collect(),
    }
}

/// A person's colour: by track id through a clip (the same person, the same colour in every
/// frame), else by position in the image.
fn colour_of(index: usize, person: &crate::Person) -> [u8; 3] {
    palette(person.track_id.map_or(index, |id| id as usize))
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

/// People from which a robust framing starts: at least this many, and the side and top views
/// leave out of their framing the 2 % at either end of each axis of the people's translations.
const ROBUST_FIT_PEOPLE: usize = 50;

/// The points the side and top views are framed on: every mesh vertex, or — for a crowd of
/// [`ROBUST_FIT_PEOPLE`] or more — the vertices of the people whose translation lies within
/// the 2nd–98th percentile on every axis, so that a few people placed far off (a wrong depth)
/// do not shrink everyone else to a dot. People outside are still drawn, where they fall.
pub(crate) fn fit_points(rec: &Reconstruction) -> impl Iterator<Item = [f32; 3]> + '_ {
    let with_mesh = || rec.people.iter().filter(|p| p.vertices.is_some());
    let n = with_mesh().count();
    // Streamed, not collected: a crowd of 1,000 has 6.9 million vertices.
    let ranges = (n >= ROBUST_FIT_PEOPLE).then(|| {
        std::array::from_fn::<_, 3, _>(|axis| {
            let mut v: Vec<f32> = with_mesh().map(|p| p.translation[axis]).collect();
            v.sort_by(f32::total_cmp);
            (v[n * 2 / 100], v[(n * 98 / 100).min(n - 1)])
        })
    });
    with_mesh()
        .filter(move |p| {
            ranges.is_none_or(|r| (0..3).all(|a| (r[a].0..=r[a].1).contains(&p.translation[a])))
        })
        .flat_map(|p| p.vertices.iter().flatten().copied())
}

/// The same crowd seen from its right-hand side (depth becomes the horizontal axis), on a
/// white canvas of the photo's size: depth errors invisible from the front show here.
pub fn side_view(
    image: &RgbImage,
    rec: &Reconstruction,
    faces: &[[u32; 3]],
    camera: ImageCamera,
) -> Result<RgbImage, InferError> {
    orbit_view(rec, faces, side_view_camera(image, rec, camera))
}

/// The camera [`side_view`] draws `rec` with (for placing labels on the picture).
pub fn side_view_camera(image: &RgbImage, rec: &Reconstruction, camera: ImageCamera) -> Camera {
    render_camera(camera, image.width(), image.height()).side_view(fit_points(rec))
}

/// The crowd on a white canvas seen by the orbiting camera `cam` (framed by [`fit_points`]).
fn orbit_view(
    rec: &Reconstruction,
    faces: &[[u32; 3]],
    cam: Camera,
) -> Result<RgbImage, InferError> {
    let scene = meshes(rec, faces);
    let options = RenderOptions { alpha: 1.0, ..RenderOptions::default() };
    Ok(to_rgb(&render(&scene, &cam, &options, None).map_err(render_error)?))
}

/// The same crowd seen from above (x across, depth growing upwards), on a white canvas of the
/// photo's size: where everyone stands. In a crowd of hundreds the side view stacks the people
/// of one depth on each other; from above they stand apart.
pub fn top_view(
    image: &RgbImage,
    rec: &Reconstruction,
    faces: &[[u32; 3]],
    camera: ImageCamera,
) -> Result<RgbImage, InferError> {
    let cam = render_camera(camera, image.width(), image.height()).top_view(fit_points(rec));
    orbit_view(rec, faces, cam)
}

/// The joint model's people as skeletons over the photo, one colour per person; `scale` maps
/// the people's photo pixels onto `image` ([`PictureFrame::scale`]).
pub fn skeleton_overlay(
    image: &RgbImage,
    rec: &Reconstruction,
    joint_names: &[&str],
    scale: f64,
) -> Result<RgbImage, InferError> {
    let index = |name: &str| joint_names.iter().position(|n| *n == name);
    let edges: Vec<[usize; 2]> =
        BONES.iter().filter_map(|(a, b)| Some([index(a)?, index(b)?])).collect();
    let mut out = to_image(image)?;
    let thickness = (image.width().max(image.height()) as f32 / 400.0).max(2.0);
    for (i, p) in rec.people.iter().enumerate() {
        let style = SkeletonStyle {
            line_colour: colour_of(i, p),
            joint_colour: [255, 255, 255],
            thickness,
            joint_radius: thickness * 1.2,
        };
        let s = scale as f32;
        let keypoints: Vec<[f32; 2]> =
            p.keypoints_2d.iter().map(|&[x, y]| [x * s, y * s]).collect();
        draw_skeleton(&mut out, &keypoints, &edges, &style).map_err(render_error)?;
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
                colour: colour_of(i, p),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_picture_scale_brings_the_longest_side_to_the_limit() {
        assert_eq!(picture_scale(26_753, 15_052, Some(4096)), 4096.0 / 26_753.0);
        assert_eq!(picture_scale(3000, 4000, Some(1000)), 0.25);
        assert_eq!(picture_scale(1920, 1080, Some(4096)), 1.0);
        assert_eq!(picture_scale(5000, 10, None), 1.0);
        assert_eq!(picture_scale(5000, 10, Some(0)), 1.0);
    }

    #[test]
    fn a_downscaled_frame_projects_every_point_to_its_scaled_position() {
        let img = RgbImage::from_fn(1000, 400, |x, y| image::Rgb([x as u8, y as u8, 3]));
        let camera = ImageCamera { focal: 1077.0, principal_point: [480.0, 210.0] };
        let frame = picture_frame(&img, camera, Some(250));
        assert_eq!(frame.background.dimensions(), (250, 100));
        assert_eq!(frame.scale, 0.25);
        for p in [[0.3f32, -0.2, 4.0], [-1.0, 0.5, 9.0]] {
            let (full, small) = (camera.project(p), frame.camera.project(p));
            assert!(
                (small[0] - full[0] * 0.25).abs() < 1e-4
                    && (small[1] - full[1] * 0.25).abs() < 1e-4
            );
        }
        let same = picture_frame(&img, camera, None);
        assert!(matches!(same.background, Cow::Borrowed(_)));
        assert_eq!((same.camera, same.scale), (camera, 1.0));
    }
}
