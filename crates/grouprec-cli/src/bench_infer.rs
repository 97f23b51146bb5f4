//! `grouprec bench detect` and `grouprec bench infer`: the inference path stage by stage on a
//! synthetic 1920×1080 photo, random weights (speed does not depend on their values).
//!
//! `detect`: YOLOX letterbox, network and postprocess (NMS + person filter) at each input
//! size, with `--torch` timing a PyTorch YOLOX of the same architecture in the same run.
//! `infer`: the detector at each size, then — for 8 fixed boxes, so every later row does the
//! same work whatever the random detector finds — crops, HRNet-W48 backbone, relation head +
//! SMPL decode, and encoding + writing every output file; the last row is the whole image.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use clap::Args;
use grouprec_detect::{Detector, person_filter, postprocess};
use grouprec_device::DeviceName;
use grouprec_image::crops::{RgbImage, cliff_crop};
use grouprec_image::letterbox::letterbox;
use grouprec_infer::export::{ResultContext, image_result};
use grouprec_infer::schema::{CameraInfo, DetectorInfo, ImageInfo, ModelInfo};
use grouprec_infer::{CameraChoice, ImageJob, PersonBox, Reconstructor, joint_names};
use grouprec_model::full::{Appearance, GroupRecInput};
use grouprec_model::{GroupRec, GumbelNoise, ModelKind};
use grouprec_smpl::{BodyModel, Smpl};

use crate::detect_cmd::{InputSize, YoloxSize};

/// A PyTorch YOLOX, run by `bench detect --torch`.
const TORCH_YOLOX_SCRIPT: &str = include_str!("../benches/yolox_torch.py");

/// People of the stages after the detector.
const BOXES: usize = 8;

/// Arguments of both commands.
#[derive(Debug, Args)]
pub struct InferBenchArgs {
    /// Detector input sizes HxW (the official demo's 800x1440 and a smaller one).
    #[arg(long, value_delimiter = ',', default_value = "800x1440,384x640")]
    pub sizes: Vec<InputSize>,
    /// YOLOX size.
    #[arg(long, value_enum, default_value = "x")]
    pub yolox: YoloxSize,
    /// Timed iterations per row (after one warm-up).
    #[arg(long, default_value_t = 2)]
    pub iters: usize,
    /// Device.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    /// Also time a PyTorch YOLOX of the same architecture (`detect` only; needs `python3`
    /// with torch), 2 threads, in the same run.
    #[arg(long)]
    pub torch: bool,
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

/// Runs the PyTorch YOLOX at `size`; its table row, or why it could not run.
fn torch_row(args: &InferBenchArgs, size: InputSize) -> Result<String, String> {
    let script =
        std::env::temp_dir().join(format!("grouprec-yolox-torch-{}.py", std::process::id()));
    std::fs::write(&script, TORCH_YOLOX_SCRIPT).map_err(|e| e.to_string())?;
    let c = args.yolox.config(1);
    let [h, w] = size.0;
    let output = std::process::Command::new("python3")
        .arg(&script)
        .args([c.depth.to_string(), c.width.to_string(), "1".into()])
        .args([h.to_string(), w.to_string(), args.iters.to_string(), "2".into()])
        .output();
    let _ = std::fs::remove_file(&script);
    let output = output.map_err(|e| format!("python3: {e}"))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    match stdout.split_whitespace().collect::<Vec<_>>()[..] {
        ["torch", ms, rate, version, ..] => Ok(format!(
            "| torch {version} (2 threads) {} network {h}×{w} | {ms:>10} | {rate:>10} images/s |",
            args.yolox.name()
        )),
        _ => Err(String::from_utf8_lossy(&output.stderr)
            .lines()
            .last()
            .unwrap_or("no output")
            .to_owned()),
    }
}

fn header(title: &str) {
    println!("{title}\n\n| stage | ms | throughput |\n|---|---:|---:|");
}

/// `grouprec bench detect`.
pub fn run_detect(args: &InferBenchArgs) -> anyhow::Result<()> {
    let device = grouprec_device::device(args.device)?;
    let img = crate::bench::bench_crops::image();
    header(&format!(
        "bench detect: {} (1 class, random weights) on {}, 1920×1080 image",
        args.yolox.name(),
        args.device
    ));
    for &size in &args.sizes {
        let total = detector_rows(args, size, &img, &device)?;
        let [h, w] = size.0;
        row(&format!("{} whole detector {h}×{w}", args.yolox.name()), total, "images", 1.0);
        if args.torch {
            match torch_row(args, size) {
                Ok(line) => println!("{line}"),
                Err(why) => println!("| torch {h}×{w} | not run: {why} | |"),
            }
        }
    }
    Ok(())
}

/// `grouprec bench infer`.
pub fn run_infer(args: &InferBenchArgs) -> anyhow::Result<()> {
    let device = grouprec_device::device(args.device)?;
    let img = crate::bench::bench_crops::image();
    header(&format!(
        "bench infer: 1920×1080 image on {}, random weights, surrogate body model; {BOXES} fixed boxes after the detector",
        args.device
    ));
    let mut detect_seconds = Vec::new();
    for &size in &args.sizes {
        detect_seconds.push((size, detector_rows(args, size, &img, &device)?));
    }
    let boxes: Vec<PersonBox> = crate::bench::bench_crops::boxes(BOXES)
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
    let (t_backbone, prepared) = time(args.iters, || Ok(model.prepare(&input)?))?;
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
    };
    let job = ImageJob { image: &img, boxes: &boxes, camera };
    let rec = reconstructor.reconstruct(&[job])?.remove(0);
    let dir: PathBuf =
        std::env::temp_dir().join(format!("grouprec-bench-infer-{}", std::process::id()));
    let context = ResultContext {
        image: ImageInfo { path: "synthetic.png".into(), width: img.width(), height: img.height() },
        camera: CameraInfo {
            source: "diagonal".into(),
            focal: camera.focal,
            principal_point: camera.principal_point,
        },
        model: ModelInfo {
            kind: "relation".into(),
            weights: None,
            body_model: Some("surrogate (licence-free; not SMPL)".into()),
            relation: "chunks of 8 in detection order (official)".into(),
            gumbel_noise: "off".into(),
        },
        detector: DetectorInfo { source: "boxes".into(), weights: None, min_score: 0.0 },
        joint_names: joint_names(model.head.config.head_kind)
            .into_iter()
            .map(str::to_owned)
            .collect(),
    };
    let result = image_result(context, &rec);
    let (t_write, _) = time(args.iters, || {
        let files =
            crate::infer_cmd::result_files("bench", &result, &rec, &img, smpl.faces(), true)?;
        crate::infer_cmd::write_files(&dir, &files)
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    row("outputs: JSON, npz, 8 OBJ, GLB, overlay + side PNG", t_write, "images", 1.0);
    let after = t_crop + t_backbone + t_head + t_write;
    for (size, t_det) in detect_seconds {
        let [h, w] = size.0;
        row(
            &format!("whole image (detector {h}×{w} + {BOXES} people)"),
            t_det + after,
            "images",
            1.0,
        );
    }
    Ok(())
}
