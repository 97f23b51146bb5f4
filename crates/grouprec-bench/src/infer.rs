//! `grouprec-bench infer`: the inference path stage by stage on a synthetic 1920×1080 photo,
//! random weights (speed does not depend on their values): YOLOX letterbox, network and
//! postprocess (NMS + person filter) at each input size and YOLOX size, then — for 8 fixed
//! boxes, so every later row does the same work whatever the random detector finds — crops,
//! HRNet-W48 backbone, relation head + SMPL decode, and encoding + writing every output file;
//! the last rows are the whole image. `--detector-only` stops after the detector rows.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use clap::Args;
use grouprec_detect::{Detector, InputSize, YoloxSize, person_filter, postprocess};
use grouprec_device::{DeviceName, FloatPrecision};
use grouprec_image::crops::{RgbImage, cliff_crop};
use grouprec_image::letterbox::letterbox;
use grouprec_infer::export::image_result;
use grouprec_infer::pipeline::{result_files, write_files};
use grouprec_infer::schema::{DetectorInfo, ImageInfo};
use grouprec_infer::{CameraChoice, ImageJob, PersonBox, Reconstructor};
use grouprec_model::full::{Appearance, GroupRecInput};
use grouprec_model::{GroupRec, GumbelNoise, ModelKind};
use grouprec_smpl::{BodyModel, Smpl};

/// People of the stages after the detector.
const BOXES: usize = 8;

/// Arguments of `infer`.
#[derive(Debug, Args)]
pub struct InferBenchArgs {
    /// Detector input sizes HxW (the official demo's 800x1440 and a smaller one).
    #[arg(long, value_delimiter = ',', default_value = "800x1440,384x640")]
    pub sizes: Vec<InputSize>,
    /// YOLOX size (s, m, l, x).
    #[arg(long, default_value = "x")]
    pub yolox: YoloxSize,
    /// Timed iterations per row (after one warm-up).
    #[arg(long, default_value_t = 2)]
    pub iters: usize,
    /// Device.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    /// Float type to compute in (f16 / bf16 where the device supports it).
    #[arg(long, default_value = "f32")]
    pub float: FloatPrecision,
    /// The detector's rows only (letterbox, network, NMS + person filter, whole detector).
    #[arg(long)]
    pub detector_only: bool,
    /// Instead: the large-image path (tiled detection, gigapixel crowd photos) stage by stage,
    /// with peak RSS (`crate::tiles`; its options are the `--tile-*` ones).
    #[arg(long)]
    pub tiles: bool,
    #[command(flatten)]
    pub tile_options: crate::tiles::TilesBenchArgs,
}

/// Mean seconds of `step` over `iters` calls after one warm-up call; the last result.
fn time<T>(iters: usize, mut step: impl FnMut() -> anyhow::Result<T>) -> anyhow::Result<(f64, T)> {
    let mut out = step()?;
    let start = Instant::now();
    for _ in 0..iters.max(1) {
        out = step()?;
    }
    Ok((start.elapsed().as_secs_f64() / iters.max(1) as f64, out))
}

fn row(stage: &str, seconds: f64, unit: &str, per_call: f64) {
    println!("| {stage} | {:>10.1} | {:>10.3} {unit}/s |", seconds * 1e3, per_call / seconds);
}

fn detector(args: &InferBenchArgs, size: InputSize, device: &Device) -> Detector {
    let mut d = Detector::random(&args.yolox.config(1), device);
    d.input_hw = size.0;
    d
}

/// Times the three detector stages at `size`; returns the whole detector's seconds.
fn detector_rows(
    args: &InferBenchArgs,
    size: InputSize,
    img: &RgbImage,
    device: &Device,
) -> anyhow::Result<f64> {
    let det = detector(args, size, device);
    let [h, w] = size.0;
    let label = |what: &str| format!("{} {what} {h}×{w}", args.yolox.name());
    let (t_pre, input) = time(args.iters, || Ok(letterbox(img, size.0, det.preprocessing)?))?;
    row(&label("letterbox"), t_pre, "images", 1.0);
    let (t_net, pred) = time(args.iters, || {
        let x = Tensor::<1>::from_floats(input.data.as_slice(), device).reshape([1, 3, h, w]);
        Ok(det.model.forward(x).into_data().iter::<f32>().collect::<Vec<f32>>())
    })?;
    row(&label("network"), t_net, "images", 1.0);
    let (t_post, _) = time(args.iters, || {
        let dets =
            postprocess(&pred, det.model.num_classes(), det.conf_threshold, det.nms_threshold)?;
        Ok(person_filter(&dets, input.ratio))
    })?;
    row(&label("NMS + person filter"), t_post, "images", 1.0);
    Ok(t_pre + t_net + t_post)
}

fn header(title: &str) {
    println!("{title}\n\n| stage | ms | throughput |\n|---|---:|---:|");
}

/// `grouprec-bench infer`.
pub fn run(args: &InferBenchArgs) -> anyhow::Result<()> {
    if args.tiles {
        return crate::tiles::run(&args.tile_options, args.device);
    }
    let device = grouprec_device::device_in(args.device, args.float)?;
    let img = crate::common::image();
    header(&format!(
        "bench infer: {} (1 class), 1920×1080 image on {} in {}, random weights, surrogate \
         body model; {BOXES} fixed boxes after the detector",
        args.yolox.name(),
        args.device,
        args.float
    ));
    let mut detect_seconds = Vec::new();
    for &size in &args.sizes {
        let seconds = detector_rows(args, size, &img, &device)?;
        let [h, w] = size.0;
        row(&format!("{} whole detector {h}×{w}", args.yolox.name()), seconds, "images", 1.0);
        detect_seconds.push((size, seconds));
    }
    if args.detector_only {
        return Ok(());
    }
    let boxes: Vec<PersonBox> = crate::common::boxes(BOXES)
        .into_iter()
        .map(|bbox| PersonBox { bbox, score: 1.0 })
        .collect();
    let (t_crop, crops) = time(args.iters, || {
        Ok(boxes.iter().map(|b| cliff_crop(&img, b.bbox)).collect::<Result<Vec<_>, _>>()?)
    })?;
    row(&format!("CLIFF crops ×{BOXES}"), t_crop, "images", 1.0);
    let model = GroupRec::official(ModelKind::Relation, &device);
    let body = BodyModel::surrogate();
    let smpl = Smpl::new(&body, &device);
    let camera = CameraChoice::Diagonal.resolve(img.width(), img.height())?;
    let slots = model.config.slots;
    let crop_data: Vec<f32> = crops.iter().flat_map(|c| c.data.iter().copied()).collect();
    let t2 = |v: Vec<f32>| Tensor::<1>::from_floats(v.as_slice(), &device).reshape([1, slots]);
    let input = GroupRecInput {
        appearance: Appearance::Crops(
            Tensor::<1>::from_floats(crop_data.as_slice(), &device)
                .reshape([1, slots, 3, 256, 192]),
        ),
        slots: grouprec_model::Slots {
            valid: t2(vec![1.0; slots]),
            center: Tensor::<1>::from_floats(
                crops
                    .iter()
                    .flat_map(|c| c.center.map(|v| v as f32))
                    .collect::<Vec<_>>()
                    .as_slice(),
                &device,
            )
            .reshape([1, slots, 2]),
            scale: t2(crops.iter().map(|c| c.scale as f32).collect()),
            img_h: t2(vec![img.height() as f32; slots]),
            img_w: t2(vec![img.width() as f32; slots]),
            focal: t2(vec![camera.focal as f32; slots]),
        },
    };
    // The features are read back so that a lazy (GPU) device finishes the backbone inside
    // its own row, not in the head's.
    let (t_backbone, prepared) = time(args.iters, || {
        let prepared = model.prepare(&input)?;
        let _: f32 = prepared.head_input.features.clone().sum().into_scalar();
        Ok(prepared)
    })?;
    row(&format!("HRNet-W48 backbone ×{BOXES}"), t_backbone, "images", 1.0);
    let (t_head, _) = time(args.iters, || {
        let p = model.head.predict(&prepared.head_input, GumbelNoise::Off, &smpl)?;
        Ok(p.pred_verts.into_data())
    })?;
    row(&format!("relation head + SMPL decode ×{BOXES}"), t_head, "images", 1.0);
    let reconstructor = Reconstructor {
        model: &model,
        smpl: &smpl,
        device: device.clone(),
        samples_per_forward: 4,
        noise_seed: None,
        progress: None,
    };
    let job = ImageJob { image: &img, boxes: &boxes, camera };
    let rec = reconstructor.reconstruct(&[job])?.remove(0);
    let dir: PathBuf =
        std::env::temp_dir().join(format!("grouprec-bench-infer-{}", std::process::id()));
    let context = crate::common::surrogate_context(
        ImageInfo { path: "synthetic.png".into(), width: img.width(), height: img.height() },
        camera,
        "chunks of 8 in detection order (official)",
        DetectorInfo { source: "boxes".into(), weights: None, min_score: 0.0, tiles: None },
        model.head.config.head_kind,
    );
    let result = image_result(context, &rec);
    let (t_write, _) = time(args.iters, || {
        let files = result_files("bench", &result, &rec, &img, smpl.faces(), true)?;
        Ok(write_files(&dir, &files)?)
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    row("outputs: JSON, npz, 8 OBJ, GLB, overlay + side + top PNG", t_write, "images", 1.0);
    let model_only = t_crop + t_backbone + t_head;
    for (size, t_det) in detect_seconds {
        let [h, w] = size.0;
        // The paper's frame rate (23.2 FPS on an RTX 3090) counts detector and model, no files.
        row(
            &format!("whole image, no files (detector {h}×{w} + {BOXES} people)"),
            t_det + model_only,
            "images",
            1.0,
        );
        row(
            &format!("whole image (detector {h}×{w} + {BOXES} people + outputs)"),
            t_det + model_only + t_write,
            "images",
            1.0,
        );
    }
    if let Some(mib) = crate::common::device_reserved_mib(&device) {
        println!("\ndevice memory held by the allocator at the end: {mib:.0} MiB");
    }
    Ok(())
}
