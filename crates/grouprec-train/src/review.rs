//! The review sheet of an annotated photo (`review/<stem>.png` of `grouprec annotate`): on the
//! left the fitted meshes over the photo, each person's box, the keypoints it was fitted to
//! and its index; on the right the side view with the same colours and indices — so a person
//! can spot a wrong fit (a body in the wrong place, a depth far off) and list its index in a
//! rejection file. Labels in the bundled font of [`crate::plot`].

use grouprec_image::RgbImage;
use grouprec_infer::scene;
use grouprec_render::palette;
use plotters::prelude::*;

use crate::annotate_images::AnnotatedImage;

/// Height of the header line.
const HEADER: u32 = 30;

/// The sheet of `done` as PNG bytes, its panels the photo's size or at most `max_side` on a
/// side.
pub fn sheet(
    image: &RgbImage,
    done: &AnnotatedImage,
    faces: &[[u32; 3]],
    max_side: Option<u32>,
) -> Result<Vec<u8>, String> {
    let rec = &done.reconstruction;
    let frame = scene::picture_frame(image, done.result.camera.camera(), max_side);
    let bg = &*frame.background;
    let overlay = scene::overlay(bg, rec, faces, frame.camera).map_err(|e| e.to_string())?;
    let side = scene::side_view(bg, rec, faces, frame.camera).map_err(|e| e.to_string())?;
    let side_camera = scene::side_view_camera(bg, rec, frame.camera);
    let (pw, ph) = (bg.width(), bg.height());
    let (w, h) = (2 * pw, HEADER + ph);
    let mut out = RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    image::imageops::overlay(&mut out, &overlay, 0, i64::from(HEADER));
    image::imageops::overlay(&mut out, &side, i64::from(pw), i64::from(HEADER));
    crate::plot::register_font()?;
    {
        let buf: &mut [u8] = &mut out;
        let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| e.to_string();
        let fit = done.result.fit.as_ref();
        let px = |v: Option<f64>| v.map_or("–".to_owned(), |v| format!("{v:.1}"));
        let title = format!(
            "{} · {} people · reprojection {} → {} px · {} iterations ({} fine-tuning) · left: fit, right: side view",
            done.result.image.path,
            rec.people.len(),
            px(fit.and_then(|f| f.initial_reprojection_px)),
            px(fit.and_then(|f| f.reprojection_px)),
            fit.map_or(0, |f| f.iterations),
            fit.map_or("", |f| f.fine_tune.as_str()),
        );
        let font = |size: u32| (crate::plot::FAMILY, size).into_font();
        root.draw(&Text::new(title, (6, 7), font(15).color(&BLACK))).map_err(err)?;
        let s = frame.scale;
        let y0 = f64::from(HEADER);
        let to_px = |x: f64, y: f64| ((x * s) as i32, (y * s + y0) as i32);
        for (i, p) in rec.people.iter().enumerate() {
            let [r, g, b] = palette(i);
            let colour = RGBColor(r, g, b);
            let [x1, y1, x2, y2] = p.bbox;
            root.draw(&Rectangle::new([to_px(x1, y1), to_px(x2, y2)], colour.stroke_width(2)))
                .map_err(err)?;
            if let Some(kp) = done.frame.people.get(i).and_then(|q| q.keypoints_2d.as_ref()) {
                for k in kp.points.iter().filter(|k| k[2] > 0.0) {
                    root.draw(&Circle::new(to_px(k[0], k[1]), 3, colour.filled())).map_err(err)?;
                    root.draw(&Circle::new(to_px(k[0], k[1]), 3, BLACK.stroke_width(1)))
                        .map_err(err)?;
                }
            }
            label(&root, &i.to_string(), to_px(x1, y1), colour).map_err(err)?;
            // The side view: the index above the person's highest vertex (y points down).
            let top = p
                .vertices
                .as_deref()
                .and_then(|v| v.iter().copied().min_by(|a, b| a[1].total_cmp(&b[1])));
            if let Some(q) = top.and_then(|v| side_camera.project(v)) {
                let at = (q[0] as i32 + pw as i32, q[1] as i32 + HEADER as i32);
                label(&root, &i.to_string(), at, colour).map_err(err)?;
            }
        }
        root.present().map_err(err)?;
    }
    scene::png(&out).map_err(|e| e.to_string())
}

/// `text` on a white patch with a coloured border, its lower-left corner at `at`.
fn label<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    text: &str,
    at: (i32, i32),
    colour: RGBColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let wide = 9 * text.len() as i32 + 6;
    // Below the header line, where a box reaches the photo's top edge.
    let (x, y) = (at.0, (at.1 - 20).max(HEADER as i32));
    root.draw(&Rectangle::new([(x, y), (x + wide, y + 20)], WHITE.filled()))?;
    root.draw(&Rectangle::new([(x, y), (x + wide, y + 20)], colour.stroke_width(2)))?;
    root.draw(&Text::new(text.to_owned(), (x + 3, y + 2), (crate::plot::FAMILY, 16).into_font()))
}
