//! Pictures of a few held-out scenes after training (`<output>/scenes/scene_NN.png`): ground
//! truth and prediction side by side, seen from the camera (top row) and from above (bottom
//! row), one colour per person in both — so a run ends with something to look at, not just a
//! table. Where the samples come from photos (rendered crowds, datasets with images), the top
//! row is the photo itself beside the prediction drawn over it. Rendered by
//! `grouprec-render`; labels with the bundled font of [`crate::plot`].
//!
//! Both panels of a row share one camera (the top view is fitted to the ground-truth and the
//! predicted meshes together), so a person drawn further left or lower in the prediction really
//! is placed there.

use grouprec_eval::BatchInput;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use grouprec_model::GumbelNoise;
use grouprec_model::full::GroupRec;
use grouprec_render::{Camera, Image, MeshInstance, RenderOptions, Scene, palette, render};
use plotters::prelude::*;

use crate::TrainError;
use crate::trainer::{SampleSet, Trainer};

/// Scenes drawn by default.
pub const DEFAULT_SCENES: usize = 4;

/// Width of one panel (the scene's image scaled to it).
const PANEL_WIDTH: u32 = 480;

/// People's camera-frame meshes of one sample: `(ground truth, prediction)` per person.
type Meshes = Vec<(Vec<[f32; 3]>, Vec<[f32; 3]>)>;

fn placed(verts: &[f32], cam_t: &[f32], row: usize, nv: usize) -> Vec<[f32; 3]> {
    let t = &cam_t[3 * row..3 * row + 3];
    verts[row * nv * 3..(row + 1) * nv * 3]
        .chunks_exact(3)
        .map(|v| [v[0] + t[0], v[1] + t[1], v[2] + t[2]])
        .collect()
}

fn render_error(path: &Path) -> impl Fn(String) -> TrainError + '_ {
    move |message| TrainError::Checkpoint { path: path.to_owned(), message }
}

/// Draws the ground truth (`gt = true`) or the prediction of `people` with `camera`, over
/// `photo` when given (then 70 % opaque, so the photo's people show through).
fn panel(
    people: &Meshes,
    faces: &[[u32; 3]],
    camera: &Camera,
    gt: bool,
    photo: Option<&Image>,
) -> Result<Image, String> {
    let scene = Scene {
        meshes: people
            .iter()
            .enumerate()
            .map(|(i, (g, p))| MeshInstance {
                vertices: if gt { g } else { p },
                faces,
                colour: palette(i),
            })
            .collect(),
    };
    let alpha = if photo.is_some() { 0.7 } else { 1.0 };
    let options = RenderOptions { alpha, canvas: [236, 236, 236, 255], ..Default::default() };
    render(&scene, camera, &options, photo).map_err(|e| e.to_string())
}

/// `img` scaled to `w × h` as a background.
fn backdrop(img: &image::RgbImage, w: u32, h: u32) -> Result<Image, String> {
    let scaled = image::imageops::resize(img, w, h, image::imageops::FilterType::Triangle);
    let rgba = scaled.pixels().flat_map(|p| [p[0], p[1], p[2], 255]).collect();
    Image::from_rgba8(w, h, rgba).map_err(|e| e.to_string())
}

/// The 2×2 picture of one sample as RGB8, with labels.
fn picture(
    people: &Meshes,
    faces: &[[u32; 3]],
    focal: f32,
    img_wh: [f32; 2],
    title: &str,
    photo: Option<&image::RgbImage>,
) -> Result<image::RgbImage, String> {
    let s = PANEL_WIDTH as f32 / img_wh[0].max(1.0);
    let (pw, ph) = (PANEL_WIDTH, ((img_wh[1] * s).round() as u32).max(1));
    let front = Camera::pinhole(focal * s, pw, ph);
    let all = people.iter().flat_map(|(g, p)| g.iter().chain(p.iter()).copied());
    let top = front.top_view(all);
    let photo = photo.map(|p| backdrop(p, pw, ph)).transpose()?;
    let panels = [
        match &photo {
            Some(p) => p.clone(),
            None => panel(people, faces, &front, true, None)?,
        },
        panel(people, faces, &front, false, photo.as_ref())?,
        panel(people, faces, &top, true, None)?,
        panel(people, faces, &top, false, None)?,
    ];
    let header = 28u32;
    let (w, h) = (2 * pw, 2 * ph + header);
    let mut out = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    for (k, p) in panels.iter().enumerate() {
        let (x0, y0) = ((k as u32 % 2) * pw, header + (k as u32 / 2) * ph);
        for (i, px) in p.as_rgba8().chunks_exact(4).enumerate() {
            let (x, y) = (i as u32 % pw, i as u32 / pw);
            out.put_pixel(x0 + x, y0 + y, image::Rgb([px[0], px[1], px[2]]));
        }
    }
    crate::plot::register_font()?;
    {
        let buf: &mut [u8] = &mut out;
        let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
        let font = (crate::plot::FAMILY, 15).into_font().color(&BLACK);
        let label = |text: &str, x: u32, y: u32| {
            root.draw(&Text::new(text.to_owned(), (x as i32 + 6, y as i32 + 5), font.clone()))
                .map_err(|e| e.to_string())
        };
        if photo.is_some() {
            label(&format!("{title} — photo, ground truth below"), 0, 0)?;
            label("prediction over the photo", pw, 0)?;
        } else {
            label(&format!("{title} — ground truth"), 0, 0)?;
            label("prediction", pw, 0)?;
        }
        label("camera view", 0, header)?;
        label("top view (camera at the bottom)", 0, header + ph)?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

impl Trainer {
    /// Writes `scene_NN.png` for the first `count` samples of `samples` (in order) into `dir`,
    /// with the current weights (noise off); samples without SMPL ground truth are passed over.
    /// Returns the files written.
    pub fn write_scene_pictures(
        &self,
        samples: &SampleSet,
        dir: &Path,
        count: usize,
    ) -> Result<Vec<PathBuf>, TrainError> {
        if count == 0 || samples.is_empty() {
            return Ok(Vec::new());
        }
        let model = self.model().valid();
        // A loader cuts batches of its own size: take samples from as many as `count` needs.
        let (_, batches) = samples.batches(None, count, self.padding());
        let images = samples.first_images(count)?;
        std::fs::create_dir_all(dir)
            .map_err(|source| TrainError::Io { path: dir.to_owned(), source })?;
        let mut written = Vec::new();
        let mut first = 0;
        for batch in batches {
            if first >= count {
                break;
            }
            let batch = batch?;
            self.draw_batch(
                &model,
                &batch,
                &images[first.min(images.len())..],
                dir,
                count,
                &mut written,
            )?;
            first += batch.batch;
        }
        Ok(written)
    }

    /// Draws the samples of `batch` (with `images[b]` the photo of its sample `b`) until
    /// `written` holds `count` pictures.
    fn draw_batch(
        &self,
        model: &GroupRec,
        batch: &grouprec_data::sample::Batch,
        images: &[Option<PathBuf>],
        dir: &Path,
        count: usize,
        written: &mut Vec<PathBuf>,
    ) -> Result<(), TrainError> {
        let device = self.eval_device();
        let smpl = &self.eval_body().smpl;
        let pred = model.predict(&batch.model_input(device), GumbelNoise::Off, smpl)?;
        let targets = batch.targets(device, smpl);
        let host = |t: Tensor<3>| t.into_data().iter::<f32>().collect::<Vec<f32>>();
        let host2 = |t: Tensor<2>| t.into_data().iter::<f32>().collect::<Vec<f32>>();
        let nv = smpl.num_vertices();
        let (pv, pt) = (host(pred.pred_verts), host2(pred.pred_cam_t));
        let (gv, gt) = (host(targets.gt_vertices), host2(targets.gt_cam_t));
        let has_smpl: Vec<f32> = targets.has_smpl.into_data().iter::<f32>().collect();
        let mut row = 0;
        for b in 0..batch.batch {
            if written.len() >= count {
                break;
            }
            let mut people: Meshes = Vec::new();
            let mut focal = 0.0;
            for s in 0..batch.slots {
                let r = b * batch.slots + s;
                if batch.valid[r] < 0.5 {
                    continue;
                }
                if has_smpl[row] > 0.5 {
                    people.push((placed(&gv, &gt, row, nv), placed(&pv, &pt, row, nv)));
                    focal = batch.focal[r];
                }
                row += 1;
            }
            if people.is_empty() {
                continue;
            }
            let r0 = b * batch.slots;
            let path = dir.join(format!("scene_{:02}.png", written.len()));
            let title = format!("scene {} ({} people)", written.len(), people.len());
            let bad = render_error(&path);
            let photo = match images.get(b).and_then(Option::as_ref) {
                Some(file) => Some(
                    grouprec_image::decode::read_rgb(file)
                        .map_err(|e| bad(format!("{}: {e}", file.display())))?,
                ),
                None => None,
            };
            let wh = [batch.img_w[r0], batch.img_h[r0]];
            let img =
                picture(&people, smpl.faces(), focal, wh, &title, photo.as_ref()).map_err(&bad)?;
            let mut png = std::io::Cursor::new(Vec::new());
            img.write_to(&mut png, image::ImageFormat::Png).map_err(|e| bad(e.to_string()))?;
            grouprec_io::write_atomic(&path, png.get_ref()).map_err(|e| bad(e.to_string()))?;
            drop(bad);
            written.push(path);
        }
        Ok(())
    }
}
