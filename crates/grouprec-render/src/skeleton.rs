//! Joints-only overlay: bones as thick lines, joints as dots.

use crate::{Error, Image};

/// Colours and sizes of a drawn skeleton, in pixels of the target image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkeletonStyle {
    /// Colour of the bones.
    pub line_colour: [u8; 3],
    /// Colour of the joint dots.
    pub joint_colour: [u8; 3],
    /// Bone width: pixels whose centre is within `thickness / 2` of a bone are filled.
    pub thickness: f32,
    /// Joint dot radius (0 draws no dots).
    pub joint_radius: f32,
}

impl Default for SkeletonStyle {
    fn default() -> Self {
        SkeletonStyle {
            line_colour: [255, 255, 255],
            joint_colour: [255, 64, 64],
            thickness: 3.0,
            joint_radius: 4.0,
        }
    }
}

/// Draws bones (`edges` between `points`, pixel coordinates as [`crate::Camera::project`]
/// gives them) and then joint dots over `image`, opaque.
///
/// A point with a non-finite coordinate counts as missing: its dot and its bones are skipped.
/// Parts outside the image are clipped. Errors when an edge names a point that does not exist
/// or the sizes are negative or not finite; the image is untouched then.
pub fn draw_skeleton(
    image: &mut Image,
    points: &[[f32; 2]],
    edges: &[[usize; 2]],
    style: &SkeletonStyle,
) -> Result<(), Error> {
    for (edge, e) in edges.iter().enumerate() {
        if let Some(&index) = e.iter().find(|&&i| i >= points.len()) {
            return Err(Error::EdgeIndexOutOfRange { edge, index, joint_count: points.len() });
        }
    }
    let size_ok = |v: f32| v.is_finite() && v >= 0.0;
    if !(size_ok(style.thickness) && size_ok(style.joint_radius)) {
        return Err(Error::Invalid {
            what: "skeleton style",
            why: "thickness and joint radius must be finite and non-negative".to_owned(),
        });
    }
    let line = colour4(style.line_colour);
    for &[i, j] in edges {
        fill_capsule(image, points[i], points[j], style.thickness / 2.0, line);
    }
    if style.joint_radius > 0.0 {
        let joint = colour4(style.joint_colour);
        for &p in points {
            fill_capsule(image, p, p, style.joint_radius, joint);
        }
    }
    Ok(())
}

fn colour4([r, g, b]: [u8; 3]) -> [u8; 4] {
    [r, g, b, 255]
}

/// Sets every pixel whose centre is within `radius` of the segment `a`–`b` (a disc when
/// `a == b`).
fn fill_capsule(image: &mut Image, a: [f32; 2], b: [f32; 2], radius: f32, colour: [u8; 4]) {
    if !a.iter().chain(&b).all(|v| v.is_finite()) {
        return;
    }
    // Pixel i's centre is i + 0.5; `as` saturates, so far-off points just clamp.
    let range = |lo: f32, hi: f32, n: u32| {
        let first = ((lo - radius - 0.5).ceil() as i64).max(0);
        let last = ((hi + radius - 0.5).floor() as i64).min(i64::from(n) - 1);
        (first, last)
    };
    let (x0, x1) = range(a[0].min(b[0]), a[0].max(b[0]), image.width());
    let (y0, y1) = range(a[1].min(b[1]), a[1].max(b[1]), image.height());
    let (dx, dy) = (f64::from(b[0] - a[0]), f64::from(b[1] - a[1]));
    let len2 = dx * dx + dy * dy;
    let r2 = f64::from(radius) * f64::from(radius);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let px = x as f64 + 0.5 - f64::from(a[0]);
            let py = y as f64 + 0.5 - f64::from(a[1]);
            let t = if len2 > 0.0 { ((px * dx + py * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let (ex, ey) = (px - t * dx, py - t * dy);
            if ex * ex + ey * ey <= r2 {
                image.set_pixel(x as u32, y as u32, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_meshes::pixels_of;

    const BG: [u8; 4] = [10, 20, 30, 255];

    fn style(thickness: f32, joint_radius: f32) -> SkeletonStyle {
        SkeletonStyle {
            line_colour: [200, 0, 0],
            joint_colour: [0, 200, 0],
            thickness,
            joint_radius,
        }
    }

    #[test]
    fn a_horizontal_bone_fills_a_band_of_its_thickness() {
        let mut img = Image::filled(40, 20, BG);
        // Along row centres y = 10.5; thickness 3 covers centres within 1.5: rows 9, 10, 11.
        draw_skeleton(&mut img, &[[5.5, 10.5], [30.5, 10.5]], &[[0, 1]], &style(3.0, 0.0))
            .expect("valid skeleton");
        let px = pixels_of(&img, [200, 0, 0]);
        let mut expected = Vec::new();
        for y in 9..=11 {
            for x in 4..=31 {
                // Caps: centres within 1.5 of the end points.
                let ex = if x < 5 { 5.5 - (x as f32 + 0.5) } else { (x as f32 + 0.5) - 30.5 };
                let ey = (y as f32 + 0.5) - 10.5;
                if ex <= 0.0 || ex * ex + ey * ey <= 2.25 {
                    expected.push((x, y));
                }
            }
        }
        expected.sort_by_key(|&(x, y)| (y, x));
        assert_eq!(px, expected);
    }

    #[test]
    fn joint_dots_are_discs_drawn_over_the_bones() {
        let mut img = Image::filled(30, 30, BG);
        draw_skeleton(&mut img, &[[10.5, 10.5], [20.5, 20.5]], &[[0, 1]], &style(1.0, 2.0))
            .expect("valid skeleton");
        let dots = pixels_of(&img, [0, 200, 0]);
        // Centres within radius 2 of each joint: the 13 integer offsets with dx² + dy² ≤ 4.
        assert_eq!(dots.len(), 2 * 13);
        assert!(dots.contains(&(10, 10)) && dots.contains(&(20, 22)));
        assert_eq!(img.pixel(15, 15), Some([200, 0, 0, 255]));
        assert_eq!(img.pixel(15, 17), Some(BG));
    }

    #[test]
    fn missing_and_far_off_points_are_clipped_or_skipped() {
        let mut img = Image::filled(16, 16, BG);
        let pts = [[f32::NAN, 3.0], [8.0, 8.0], [1e30, -1e30], [-5.0, 8.5]];
        draw_skeleton(&mut img, &pts, &[[0, 1], [1, 2], [1, 3]], &style(1.0, 1.0))
            .expect("valid skeleton");
        // The bone to (-5, 8.5) is clipped at the left border.
        assert_eq!(img.pixel(0, 8), Some([200, 0, 0, 255]));
        // Only the in-image joint's dot is drawn: the 4 centres within 1 px of (8, 8).
        assert_eq!(pixels_of(&img, [0, 200, 0]).len(), 4);
        // The bone towards (1e30, -1e30) runs up-right from (8, 8) to the border.
        assert_eq!(img.pixel(12, 3), Some([200, 0, 0, 255]));
        assert_eq!(img.pixel(15, 0), Some([200, 0, 0, 255]));
    }

    #[test]
    fn bad_edges_and_styles_are_errors_and_draw_nothing() {
        let mut img = Image::filled(8, 8, BG);
        let before = img.clone();
        assert_eq!(
            draw_skeleton(&mut img, &[[1.0, 1.0]], &[[0, 1]], &style(1.0, 1.0)),
            Err(Error::EdgeIndexOutOfRange { edge: 0, index: 1, joint_count: 1 })
        );
        assert!(draw_skeleton(&mut img, &[[1.0, 1.0]], &[], &style(f32::NAN, 1.0)).is_err());
        assert!(draw_skeleton(&mut img, &[[1.0, 1.0]], &[], &style(1.0, -1.0)).is_err());
        assert_eq!(img, before);
    }
}
