//! `grouprec-bench infer --tiles`: a crowd photo of 8,000 × 6,000 and one of gigapixel size
//! (26,753 × 15,052, a PANDA frame's) through the large-image path, stage by stage, with the
//! process's peak resident memory.
//!
//! Each photo is generated first — a textured background with `--tile-people` surrogate
//! bodies drawn by the project's renderer at crowd sizes (smaller towards the horizon) — and
//! written as a JPEG; a fresh process then measures it, so the peak RSS is what a run of
//! `grouprec infer` on the file needs: decoding the file, tiled detection (YOLOX with random
//! weights and the official prior-probability biases, so it finds no one: its cost does not
//! depend on what it finds), the same detector untiled, then — from the generated people's
//! boxes, since an untrained detector finds no one — the CLIFF crops cut from the
//! full-resolution photo, the HRNet-W48 backbone in bounded pieces, the whole-crowd relation
//! head (`--relation neighbourhoods`), and every output file (JSON, npz, one OBJ per person,
//! GLB, overlay and side view drawn at most 4096 px on a side). The merge row merges what a
//! detector finding everyone would hand it: each person's box clipped to every slice it
//! overlaps (people cut by slice edges), plus the full-image pass's box.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use burn::prelude::*;
use clap::Args;
use grouprec_detect::tiles::{
    MatchMetric, MergeKind, MergeSpec, SliceSize, TileOptions, merge, slice_boxes,
};
use grouprec_detect::{Detector, InputSize, PersonBox, YoloxSize};
use grouprec_device::DeviceName;
use grouprec_image::crops::RgbImage;
use grouprec_image::{ReadOptions, Rgb, read_rgb_with};
use grouprec_infer::export::image_result;
use grouprec_infer::pipeline::{ResultFiles, write_file};
use grouprec_infer::scene::DEFAULT_PICTURE_MAX_SIDE;
use grouprec_infer::schema::{DetectorInfo, ImageInfo, TileCounts};
use grouprec_infer::{CameraChoice, ImageJob, Reconstructor};
use grouprec_model::{GroupRec, ModelConfig, ModelKind, RelationMode};
use grouprec_render::{Camera, Image, MeshInstance, RenderOptions, Scene, palette, render};
use grouprec_smpl::{BodyModel, Smpl};

/// Arguments of `infer --tiles`.
#[derive(Debug, Args)]
pub struct TilesBenchArgs {
    /// Photo sizes WxH to generate and run.
    #[arg(long, value_delimiter = ',', default_value = "8000x6000,26753x15052")]
    pub tile_images: Vec<String>,
    /// People drawn in each photo (and reconstructed).
    #[arg(long, default_value_t = 1000)]
    pub tile_people: usize,
    /// YOLOX size of the tiled detector (X, the official one, costs ≈ 10× S per slice).
    #[arg(long, default_value = "s")]
    pub tile_yolox: YoloxSize,
    /// Detector input HxW (the official demo's 800x1440).
    #[arg(long, default_value = "800x1440")]
    pub tile_detector_size: InputSize,
    /// Slice size (`auto`: the detector input, as `grouprec infer --tiles auto`).
    #[arg(long, default_value = "auto")]
    pub tile_slice: SliceSize,
    /// Most group samples per backbone pass (× 8 crops), as `grouprec infer`'s.
    #[arg(long, default_value_t = 4)]
    pub tile_samples_per_forward: usize,
    /// Keep each generated photo and its output files in this folder (to look at them);
    /// otherwise they go to a temporary folder that is removed.
    #[arg(long)]
    pub tile_keep: Option<PathBuf>,
    /// Internal: measure this generated photo in this process (the parent generates it).
    #[arg(long, hide = true)]
    pub tile_measure: Option<PathBuf>,
}

/// The process's peak resident set (VmHWM of `/proc/self/status`), MiB; `None` off Linux.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = text.split_once(['x', 'X']).context("a photo size is WxH, e.g. 8000x6000")?;
    Ok((w.trim().parse()?, h.trim().parse()?))
}

/// The generated people's boxes: rows from the horizon (40% of the height) down, each
/// person 1/8 of the height near the bottom and a quarter of that at the horizon, with a
/// deterministic jitter so that neighbours overlap as in a crowd.
fn crowd_boxes(width: u32, height: u32, people: usize) -> Vec<[f64; 4]> {
    let (w, h) = (f64::from(width), f64::from(height));
    let mut out = Vec::with_capacity(people);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state =
            state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..people {
        // Depth ∝ 1/size: more people far away, as in a photo of a square.
        let t = next().sqrt();
        let tall = h / 8.0 * (0.25 + 0.75 * t);
        let wide = tall * 0.38;
        let foot = h * 0.4 + tall + (h * 0.6 - tall) * t;
        let x = next() * (w - wide);
        out.push([x, foot - tall, x + wide, foot]);
    }
    // Far people first, so nearer ones are drawn over them.
    out.sort_by(|a, b| a[3].total_cmp(&b[3]));
    out
}

/// Draws the surrogate body (rest pose, y up) into `photo` filling `bbox`: rendered into a
/// patch of the photo with the camera's principal point shifted, so only the patch is drawn.
fn draw_person(
    photo: &mut RgbImage,
    body: &[[f32; 3]],
    faces: &[[u32; 3]],
    bbox: [f64; 4],
    colour: [u8; 3],
) -> anyhow::Result<()> {
    let (x0, y0) = (bbox[0].max(0.0) as u32, bbox[1].max(0.0) as u32);
    let x1 = (bbox[2].ceil() as u32).min(photo.width());
    let y1 = (bbox[3].ceil() as u32).min(photo.height());
    if x1 <= x0 + 1 || y1 <= y0 + 1 {
        return Ok(());
    }
    let (pw, ph) = (x1 - x0, y1 - y0);
    let (lo, hi) = body.iter().fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), v| {
        (std::array::from_fn(|k| lo[k].min(v[k])), std::array::from_fn(|k| hi[k].max(v[k])))
    });
    // Depth at which the body's height fills the box under a focal of the box height.
    let focal = 4.0 * (bbox[3] - bbox[1]) as f32;
    let z = 4.0 * (hi[1] - lo[1]);
    let mid = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
    let vertices: Vec<[f32; 3]> =
        body.iter().map(|v| [v[0] - mid[0], mid[1] - v[1], v[2] - mid[2] + z]).collect();
    let mut camera = Camera::pinhole(focal, pw, ph);
    camera.intrinsics.cx = ((bbox[0] + bbox[2]) / 2.0 - f64::from(x0)) as f32;
    camera.intrinsics.cy = ((bbox[1] + bbox[3]) / 2.0 - f64::from(y0)) as f32;
    let mut patch = Vec::with_capacity((4 * pw * ph) as usize);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = photo.get_pixel(x, y).0;
            patch.extend_from_slice(&[p[0], p[1], p[2], 255]);
        }
    }
    let background = Image::from_rgba8(pw, ph, patch)?;
    let scene = Scene { meshes: vec![MeshInstance { vertices: &vertices, faces, colour }] };
    let drawn = render(&scene, &camera, &RenderOptions::default(), Some(&background))?;
    for (i, px) in drawn.as_rgba8().chunks_exact(4).enumerate() {
        let (x, y) = (x0 + i as u32 % pw, y0 + i as u32 / pw);
        photo.put_pixel(x, y, Rgb([px[0], px[1], px[2]]));
    }
    Ok(())
}

/// The body model's template (rest pose, y up) as `f32` points.
fn rest_vertices(body: &BodyModel) -> Vec<[f32; 3]> {
    body.data.v_template.chunks_exact(3).map(|v| [v[0] as f32, v[1] as f32, v[2] as f32]).collect()
}

/// Generates the crowd photo of `width × height` and writes it as a JPEG at `path`; the boxes
/// of its people.
fn generate(path: &Path, width: u32, height: u32, people: usize) -> anyhow::Result<Vec<[f64; 4]>> {
    let horizon = height * 2 / 5;
    let mut photo = RgbImage::from_fn(width, height, |x, y| {
        if y < horizon {
            Rgb([(150 + y * 60 / horizon) as u8, (180 + y * 40 / horizon) as u8, 235])
        } else {
            // Paving: a checker whose tiles shrink towards the horizon, plus a gradient.
            let depth = f64::from(y - horizon + 1) / f64::from(height - horizon);
            let tile = (8.0 + 120.0 * depth) as u32;
            let checker = ((x / tile + y / tile) % 2) as u8 * 30;
            Rgb([110 + checker, 100 + checker, (80 + x % 97) as u8])
        }
    });
    let surrogate = BodyModel::surrogate();
    let body = rest_vertices(&surrogate);
    let boxes = crowd_boxes(width, height, people);
    for (i, b) in boxes.iter().enumerate() {
        draw_person(&mut photo, &body, &surrogate.data.faces, *b, palette(i))?;
    }
    let file = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    image::codecs::jpeg::JpegEncoder::new_with_quality(file, 90)
        .encode_image(&photo)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(boxes)
}

fn row(stage: &str, value: String) {
    println!("| {stage} | {value} |");
}

fn ms(seconds: f64) -> String {
    format!("{:.0} ms", seconds * 1e3)
}

/// What a detector that finds every generated person would hand the merge: each box clipped
/// to every slice it overlaps, plus the whole box (the full-image pass).
fn slice_cut_boxes(
    boxes: &[[f64; 4]],
    slices: &[grouprec_detect::tiles::SliceBox],
) -> Vec<PersonBox> {
    let mut out = Vec::new();
    for b in boxes {
        for s in slices {
            let (x1, y1) = (b[0].max(s.x1 as f64), b[1].max(s.y1 as f64));
            let (x2, y2) = (b[2].min(s.x2 as f64), b[3].min(s.y2 as f64));
            if x2 > x1 && y2 > y1 {
                out.push(PersonBox { bbox: [x1, y1, x2, y2], score: 0.8 });
            }
        }
        out.push(PersonBox { bbox: *b, score: 0.9 });
    }
    out
}

/// Generates one photo, then measures it in a fresh process (`--tile-measure`), so that the
/// peak RSS is what a run of `grouprec infer` on the file needs and nothing of the generation
/// (the allocator keeps freed pages resident for reuse).
fn bench_photo(
    args: &TilesBenchArgs,
    device: DeviceName,
    width: u32,
    height: u32,
) -> anyhow::Result<()> {
    let dir = match &args.tile_keep {
        Some(keep) => keep.join(format!("{width}x{height}")),
        None => std::env::temp_dir().join(format!("grouprec-bench-tiles-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!("crowd_{width}x{height}.jpg"));
    let started = Instant::now();
    generate(&path, width, height, args.tile_people)?;
    let generated = started.elapsed().as_secs_f64();
    let file_mib = std::fs::metadata(&path)?.len() as f64 / (1 << 20) as f64;
    println!(
        "\n{width} × {height}, {} people ({} slices, {} at {}×{}); generated and written in \
         {generated:.0} s (JPEG {file_mib:.0} MiB)\n",
        args.tile_people,
        args.tile_slice,
        args.tile_yolox.name(),
        args.tile_detector_size.0[0],
        args.tile_detector_size.0[1]
    );
    let [h, w] = args.tile_detector_size.0;
    let status = std::process::Command::new(std::env::current_exe()?)
        .args(["infer", "--tiles", "--device", &device.to_string()])
        .arg("--tile-measure")
        .arg(&path)
        .args(["--tile-people", &args.tile_people.to_string()])
        .args(["--tile-yolox", args.tile_yolox.name()])
        .args(["--tile-detector-size", &format!("{h}x{w}")])
        .args(["--tile-slice", &args.tile_slice.to_string()])
        .args(["--tile-samples-per-forward", &args.tile_samples_per_forward.to_string()])
        .status()
        .context("starting the measuring process")?;
    if args.tile_keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    anyhow::ensure!(status.success(), "measuring {}: {status}", path.display());
    Ok(())
}

/// The measured run over a generated photo (its people recomputed from its size).
fn measure(args: &TilesBenchArgs, device: &Device, path: &Path) -> anyhow::Result<()> {
    let (width, height) = grouprec_image::stored_dimensions(path)
        .with_context(|| format!("reading the size of {}", path.display()))?;
    let truth = crowd_boxes(width, height, args.tile_people);
    println!("| stage | value |\n|---|---:|");
    let started = Instant::now();
    let img = read_rgb_with(path, &ReadOptions::default())?;
    row("decode (libjpeg-turbo)", ms(started.elapsed().as_secs_f64()));

    let mut detector = Detector::random(&args.tile_yolox.config(1), device);
    detector.model.head.initialize_biases(0.01);
    detector.input_hw = args.tile_detector_size.0;
    let options = TileOptions { slice: args.tile_slice, ..TileOptions::default() };
    let spec = options.slice_spec(detector.input_hw);
    let found = detector.detect_tiled_with(&img, &options, &mut |_, _| {})?;
    let grid = slice_boxes(height as usize, width as usize, spec)?;
    row("slices", format!("{} ({}×{} px)", found.slices, spec.slice_w, spec.slice_h));
    row("detector per slice", ms(found.slice_seconds / found.slices.max(1) as f64));
    row("detector, every slice", ms(found.slice_seconds));
    row("detector, full-image pass", ms(found.full_image_seconds));
    let cut = slice_cut_boxes(&truth, &grid);
    // SAHI's default merge joins two people when one mostly hides the other; NMS over IoU
    // (`--tile-merge nms --tile-metric iou`) keeps them apart but leaves cut pieces.
    let nms_iou = MergeSpec { kind: MergeKind::Nms, metric: MatchMetric::Iou, ..options.merge };
    for (name, spec) in [("greedynmm / ios 0.5", options.merge), ("nms / iou 0.5", nms_iou)] {
        let started = Instant::now();
        let merged = merge(&cut, &spec)?;
        row(
            &format!(
                "merge {name} ({} slice boxes of {} people → {} boxes)",
                cut.len(),
                truth.len(),
                merged.len()
            ),
            ms(started.elapsed().as_secs_f64()),
        );
    }
    let started = Instant::now();
    let _untiled = detector.detect(&img)?;
    row("same image untiled (one letterbox)", ms(started.elapsed().as_secs_f64()));
    drop(detector);

    let config = ModelConfig {
        relation: RelationMode::Neighbourhoods,
        ..ModelConfig::official(ModelKind::Relation)
    };
    let model = GroupRec::new(&config, device)?;
    let body = BodyModel::surrogate();
    let smpl = Smpl::new(&body, device);
    let camera = CameraChoice::Diagonal.resolve(width, height)?;
    let boxes: Vec<PersonBox> = truth.iter().map(|&bbox| PersonBox { bbox, score: 1.0 }).collect();
    let reconstructor = Reconstructor {
        model: &model,
        smpl: &smpl,
        device: device.clone(),
        samples_per_forward: args.tile_samples_per_forward,
        noise_seed: None,
        progress: None,
    };
    let job = ImageJob { image: &img, boxes: &boxes, camera };
    let (mut recs, seconds) = reconstructor.reconstruct_timed(&[job])?;
    let rec = recs.remove(0);
    let n = rec.people.len();
    row(&format!("CLIFF crops ×{n} (full-resolution photo)"), ms(seconds.crops));
    row(
        &format!(
            "HRNet-W48 backbone ×{n} ({} per pass)",
            args.tile_samples_per_forward * config.slots
        ),
        ms(seconds.backbone),
    );
    row(&format!("relation head (whole crowd) + SMPL ×{n}"), ms(seconds.head));

    let context = crate::common::surrogate_context(
        ImageInfo { path: path.display().to_string(), width, height },
        camera,
        "neighbourhoods (whole crowd)",
        DetectorInfo {
            source: "generated boxes".into(),
            weights: None,
            min_score: 0.0,
            tiles: Some(TileCounts::from(&found)),
        },
        model.head.config.head_kind,
    );
    let result = image_result(context, &rec);
    let out: PathBuf = path.with_file_name("out");
    let mut bytes = 0usize;
    let mut count = 0usize;
    let started = Instant::now();
    let files = ResultFiles {
        stem: "crowd",
        result: &result,
        rec: &rec,
        image: &img,
        faces: smpl.faces(),
        pictures: Some(Some(DEFAULT_PICTURE_MAX_SIDE)),
    };
    files.each(&mut |name, data| {
        bytes += data.len();
        count += 1;
        write_file(&out, &name, &data)
    })?;
    row(
        &format!(
            "outputs: {count} files, {:.0} MiB (pictures ≤ {DEFAULT_PICTURE_MAX_SIDE} px)",
            bytes as f64 / (1 << 20) as f64
        ),
        ms(started.elapsed().as_secs_f64()),
    );
    // The crowd the photo shows, in 3D (each body at the depth its box implies under the
    // diagonal camera): the side and top views of a sane crowd of this size, beside the
    // random-weight model's above.
    let started = Instant::now();
    let truth_rec = truth_crowd(&truth, &rest_vertices(&body), camera);
    let frame = grouprec_infer::scene::picture_frame(&img, camera, Some(DEFAULT_PICTURE_MAX_SIDE));
    for (name, view) in [
        ("crowd_truth_side.png", grouprec_infer::scene::side_view as ViewFn),
        ("crowd_truth_top.png", grouprec_infer::scene::top_view as ViewFn),
    ] {
        let picture = view(&frame.background, &truth_rec, smpl.faces(), frame.camera)?;
        write_file(&out, Path::new(name), &grouprec_infer::scene::png(&picture)?)?;
    }
    row(
        &format!("side + top views of the {n} people the photo shows"),
        ms(started.elapsed().as_secs_f64()),
    );
    let rgb_mib = 3.0 * f64::from(width) * f64::from(height) / (1 << 20) as f64;
    row("decoded photo (RGB8)", format!("{rgb_mib:.0} MiB"));
    if let Some(peak) = peak_rss_mib() {
        row("peak RSS of the whole run (models included)", format!("{peak:.0} MiB"));
    }
    Ok(())
}

/// A picture of a reconstruction (`scene::side_view`, `scene::top_view`).
type ViewFn = fn(
    &RgbImage,
    &grouprec_infer::Reconstruction,
    &[[u32; 3]],
    grouprec_infer::ImageCamera,
) -> Result<RgbImage, grouprec_infer::InferError>;

/// The generated people in the camera frame: the rest body (y up turned to the camera's y
/// down), each at the depth at which its height fills its box, centred on the box.
fn truth_crowd(
    boxes: &[[f64; 4]],
    body: &[[f32; 3]],
    camera: grouprec_infer::ImageCamera,
) -> grouprec_infer::Reconstruction {
    let (lo, hi) = body.iter().fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), v| {
        (std::array::from_fn(|k| lo[k].min(v[k])), std::array::from_fn(|k| hi[k].max(v[k])))
    });
    let tall = f64::from(hi[1] - lo[1]);
    let mid: [f32; 3] = std::array::from_fn(|k| (lo[k] + hi[k]) / 2.0);
    let (f, [cx, cy]) = (camera.focal, camera.principal_point);
    let people = boxes
        .iter()
        .map(|b| {
            let z = f * tall / (b[3] - b[1]);
            let x = ((b[0] + b[2]) / 2.0 - cx) * z / f;
            let y = ((b[1] + b[3]) / 2.0 - cy) * z / f;
            let t = [x as f32, y as f32, z as f32];
            let vertices = body
                .iter()
                .map(|v| [v[0] - mid[0] + t[0], mid[1] - v[1] + t[1], v[2] - mid[2] + t[2]]);
            grouprec_infer::Person {
                bbox: *b,
                score: 1.0,
                group: grouprec_infer::schema::GroupSlot { sample: 0, slot: 0 },
                pose: None,
                betas: None,
                translation: t,
                joints_3d: Vec::new(),
                keypoints_2d: Vec::new(),
                vertices: Some(vertices.collect()),
                track_id: None,
            }
        })
        .collect();
    grouprec_infer::Reconstruction { people, ..Default::default() }
}

/// `grouprec-bench infer --tiles`.
pub fn run(args: &TilesBenchArgs, device: DeviceName) -> anyhow::Result<()> {
    if let Some(path) = &args.tile_measure {
        let device = grouprec_device::device_in(device, grouprec_device::FloatPrecision::F32)?;
        return measure(args, &device, path);
    }
    println!(
        "bench infer --tiles: random weights (the detector with the official prior biases), \
         surrogate body model, whole-crowd relation; each photo generated, then read back \
         from its JPEG by a fresh process"
    );
    for size in &args.tile_images {
        let (w, h) = parse_size(size)?;
        bench_photo(args, device, w, h)?;
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_crowd_stays_in_the_photo_and_is_drawn() {
        let boxes = crowd_boxes(800, 600, 40);
        assert_eq!(boxes.len(), 40);
        for b in &boxes {
            assert!(b[0] >= 0.0 && b[2] <= 800.0 && b[1] >= 240.0 - 1e-9 && b[3] <= 600.0, "{b:?}");
            let tall = b[3] - b[1];
            assert!((600.0 / 32.0 - 1e-9..=600.0 / 8.0 + 1e-9).contains(&tall), "{b:?}");
        }
        assert!(boxes.windows(2).all(|w| w[0][3] <= w[1][3]), "far people first");
        let surrogate = BodyModel::surrogate();
        let body = rest_vertices(&surrogate);
        let mut photo = RgbImage::from_pixel(200, 200, Rgb([0, 0, 0]));
        draw_person(
            &mut photo,
            &body,
            &surrogate.data.faces,
            [50.0, 20.0, 110.0, 180.0],
            [255, 0, 0],
        )
        .unwrap();
        let (mut inside, mut outside) = (0, 0);
        for (x, y, p) in photo.enumerate_pixels() {
            if p.0 != [0, 0, 0] {
                if (50..110).contains(&x) && (20..180).contains(&y) {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
        // The body fills a good part of its box (a standing person is narrow) and nothing
        // is drawn outside it.
        assert!(inside > 60 * 160 / 5, "{inside}");
        assert_eq!(outside, 0);
    }

    #[test]
    fn slice_cut_boxes_merge_back_to_one_box_per_person() {
        let truth = vec![[90.0, 40.0, 130.0, 160.0], [300.0, 10.0, 330.0, 90.0]];
        let spec = grouprec_detect::tiles::SliceSpec::square(100, 0.2);
        let grid = slice_boxes(200, 400, spec).unwrap();
        let cut = slice_cut_boxes(&truth, &grid);
        assert!(cut.len() > 4, "people cut by slice edges: {}", cut.len());
        let merged = merge(&cut, &TileOptions::default().merge).unwrap();
        let mut got: Vec<[f64; 4]> = merged.iter().map(|b| b.bbox).collect();
        got.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert_eq!(got, truth);
    }
}
