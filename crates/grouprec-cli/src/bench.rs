//! `grouprec bench …`: throughput tables measured on this machine.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use clap::Subcommand;
use grouprec_device::DeviceName;
use grouprec_smpl::{Pose, Smpl, SmplInput};

#[path = "bench_all.rs"]
pub(crate) mod bench_all;
#[path = "bench_crops.rs"]
pub(crate) mod bench_crops;
#[path = "bench_crowd.rs"]
pub(crate) mod bench_crowd;
#[path = "bench_flops.rs"]
pub(crate) mod bench_flops;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Every CPU workload of the performance table (HRNet-W48, ResNet-50, YOLOX-X at two
    /// sizes, head training step, SMPL, relation head + decode) in one table: throughput,
    /// the PyTorch side with `--torch` and the ratio, GFLOP/s against the FP32 peak, peak
    /// memory; every row and side in its own process.
    #[command(after_help = "Examples:\n  \
        grouprec bench all --torch\n  \
        grouprec bench all --torch --rows smpl,head --iters 5")]
    All(bench_all::AllArgs),
    /// CLIFF crops per second: 32 boxes from a 1920×1080 image, one thread and several.
    #[command(after_help = "Examples:\n  \
        grouprec bench crops\n  \
        grouprec bench crops --boxes 64 --threads 2")]
    Crops(bench_crops::CropsArgs),
    /// One relational pass over a crowd of N people (head + SMPL decode, features given):
    /// time and peak memory of the whole-crowd neighbourhood mode and of the official chunks
    /// of 8, per N, each row in its own process.
    #[command(after_help = "Examples:\n  \
        grouprec bench crowd\n  \
        grouprec bench crowd --sizes 8,1000 --iters 5")]
    Crowd(bench_crowd::CrowdArgs),
    /// SMPL forward (betas + axis-angle → vertices + Halpe joints), meshes per second.
    #[command(after_help = "Examples:\n  \
        grouprec bench smpl\n  \
        grouprec bench smpl --batch 64 --devices ndarray,flex --torch\n  \
        grouprec bench smpl --body-model SMPL_NEUTRAL.pkl")]
    Smpl {
        /// Body model; default: the SMPL-sized synthetic model of the reference fixtures when
        /// present (6890 vertices, pose correctives), else the bundled surrogate.
        #[arg(long, alias = "model")]
        body_model: Option<PathBuf>,
        /// Batch size.
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Timed iterations per device (after 3 warm-up iterations).
        #[arg(long, default_value_t = 20)]
        iters: usize,
        /// Devices to compare, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "ndarray,flex")]
        devices: Vec<DeviceName>,
        /// Also time the official PyTorch SMPL layer (needs `python3` with numpy and torch, and
        /// the reference `smpl_synthetic.npz`) in the same run, with 2 threads.
        #[arg(long)]
        torch: bool,
    },
    /// The model parts: relation head + SMPL decode (people / s, 32 samples × 8 people),
    /// HRNet-W48 on 256×192 and ResNet-50 on 224×224 crops (crops / s, batch 8). Weights are
    /// random: speed does not depend on their values.
    #[command(after_help = "Examples:\n  \
        grouprec bench model\n  \
        grouprec bench model --devices ndarray,flex --torch\n  \
        grouprec bench model --body-model SMPL_NEUTRAL.pkl")]
    Model {
        /// Body model for the decode (pkl / npz / safetensors); default: the bundled surrogate.
        #[arg(long, alias = "smpl")]
        body_model: Option<PathBuf>,
        /// Timed iterations per row (after one warm-up iteration).
        #[arg(long, default_value_t = 5)]
        iters: usize,
        /// Devices to compare, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "flex")]
        devices: Vec<DeviceName>,
        /// Also time a PyTorch ResNet-50 (torchvision's when installed, else the same network
        /// re-typed; needs `python3` with torch) in the same run, with 2 threads.
        #[arg(long)]
        torch: bool,
    },
    /// YOLOX alone: letterbox, network, NMS + person filter per input size (`--torch`: a
    /// PyTorch YOLOX of the same architecture in the same run).
    #[command(after_help = "Examples:\n  \
        grouprec bench detect\n  \
        grouprec bench detect --yolox s --sizes 384x640 --torch")]
    Detect(crate::bench_infer::InferBenchArgs),
    /// The inference path stage by stage on a 1920×1080 photo: detector, crops, backbone,
    /// head + SMPL, output files; images / s.
    #[command(after_help = "Examples:\n  \
        grouprec bench infer\n  \
        grouprec bench infer --sizes 800x1440 --iters 3")]
    Infer(crate::bench_infer::InferBenchArgs),
    /// Head-only training steps (official head, 32 samples × 8 people, official losses, AdamW
    /// + SGDR): samples per second.
    #[command(after_help = "Examples:\n  \
        grouprec bench train\n  \
        grouprec bench train --devices ndarray,flex --iters 10")]
    Train {
        /// Timed steps per device (after one warm-up step).
        #[arg(long, default_value_t = 5)]
        iters: usize,
        /// Devices to compare, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "cpu")]
        devices: Vec<DeviceName>,
    },
}

/// A PyTorch ResNet-50 trunk, run by `bench model --torch`.
const TORCH_RESNET_SCRIPT: &str = include_str!("../benches/resnet_torch.py");

/// Samples and people per sample of the head row; crops per backbone batch.
const HEAD_SAMPLES: usize = 32;
const HEAD_PEOPLE: usize = 8;
const CROP_BATCH: usize = 8;

/// Runs the PyTorch ResNet-50 and returns its table row, or why it could not run.
fn torch_resnet_row(iters: usize) -> Result<String, String> {
    let script =
        std::env::temp_dir().join(format!("grouprec-resnet-torch-{}.py", std::process::id()));
    std::fs::write(&script, TORCH_RESNET_SCRIPT).map_err(|e| e.to_string())?;
    let output = std::process::Command::new("python3")
        .arg(&script)
        .args([CROP_BATCH.to_string(), iters.to_string(), "2".to_owned()])
        .output();
    let _ = std::fs::remove_file(&script);
    let output = output.map_err(|e| format!("python3: {e}"))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let fields: Vec<&str> = stdout.split_whitespace().collect();
    match fields[..] {
        ["torch", ms, rate, version, source, ..] => Ok(format!(
            "| torch {version} (2 threads, {source}) | ResNet-50 224×224, batch {CROP_BATCH} | \
             {ms:>10} | {rate:>10} crops/s |"
        )),
        _ => Err(String::from_utf8_lossy(&output.stderr)
            .lines()
            .last()
            .unwrap_or("no output")
            .to_owned()),
    }
}

/// Mean seconds per call of `step` over `iters` calls, after one warm-up call.
/// Random SMPL inputs for a benchmark batch: betas ~ N(0, 1), axis-angle pose ~ N(0, 0.3).
pub(crate) fn smpl_inputs(smpl: &Smpl, batch: usize, device: &Device) -> (Tensor<2>, Tensor<2>) {
    let betas = Tensor::<2>::random(
        [batch, smpl.num_betas()],
        burn::tensor::Distribution::Normal(0.0, 1.0),
        device,
    );
    let pose =
        Tensor::<2>::random([batch, 72], burn::tensor::Distribution::Normal(0.0, 0.3), device);
    (betas, pose)
}

/// One timed SMPL forward (vertices and, when the model has it, the Halpe regressor).
pub(crate) fn smpl_forward_once(smpl: &Smpl, betas: &Tensor<2>, pose: &Tensor<2>) {
    let out = smpl.forward(SmplInput {
        betas: betas.clone(),
        pose: Pose::AxisAngle(pose.clone()),
        translation: None,
    });
    // Reading a scalar back forces the (possibly lazy) computation to finish.
    let mut total = out.vertices.sum();
    if let Some(h) = out.halpe {
        total = total + h.sum();
    }
    let _: f32 = total.into_scalar();
}

fn time_it(iters: usize, mut step: impl FnMut()) -> f64 {
    step();
    let start = Instant::now();
    for _ in 0..iters {
        step();
    }
    start.elapsed().as_secs_f64() / iters.max(1) as f64
}

fn bench_model(
    body_model: Option<PathBuf>,
    iters: usize,
    devices: Vec<DeviceName>,
    torch: bool,
) -> anyhow::Result<()> {
    use burn::tensor::Distribution;
    use grouprec_model::model::BackboneKind;
    use grouprec_model::{Backbone, GumbelNoise, GumbelRng, RelationHeadConfig, RelationHeadInput};

    let body = match &body_model {
        Some(path) => {
            let mut body = crate::smpl_cmd::body_model(Some(path))?;
            if body.halpe.is_none() {
                let halpe = grouprec_parity::reference_dir().join("J_regressor_halpe.npy");
                body.halpe =
                    Some(grouprec_smpl::load::load_regressor_npy(&halpe, body.data.num_vertices)?);
            }
            body
        }
        None => grouprec_smpl::BodyModel::surrogate(),
    };
    let name = body_model.map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
    println!(
        "model parts, {iters} timed iterations after 1 warm-up, random weights; body model {name} \
         ({} vertices); CPU GEMM kernels {}",
        body.data.num_vertices,
        grouprec_device::cpu_gemm_kernels()
    );
    println!();
    println!("| device | part | ms / iteration | throughput |");
    println!("|--------|------|---------------:|-----------:|");
    for dev_name in devices {
        let device = grouprec_device::device(dev_name)?;
        let dev = dev_name.resolved().as_str();
        // (a) relation head + SMPL decode, every slot a person, sampled Gumbel noise as the
        // official inference draws it.
        let head = RelationHeadConfig::official().init(&device);
        let smpl = Smpl::new(&body, &device);
        let (b, n) = (HEAD_SAMPLES, HEAD_PEOPLE);
        let ones = Tensor::<2>::ones([b, n], &device);
        let input = RelationHeadInput {
            features: Tensor::random([b, n, 2048], Distribution::Uniform(0.0, 2.0), &device),
            slots: grouprec_model::Slots {
                valid: ones.clone(),
                center: Tensor::random([b, n, 2], Distribution::Uniform(300.0, 900.0), &device),
                scale: Tensor::random([b, n], Distribution::Uniform(0.5, 2.0), &device),
                img_h: ones.clone() * 1080.0,
                img_w: ones.clone() * 1920.0,
                focal: ones * 2202.9,
            },
        };
        let mut rng = GumbelRng::seeded(0);
        let mut failure = None;
        let secs =
            time_it(iters, || match head.predict(&input, GumbelNoise::Sampled(&mut rng), &smpl) {
                Ok(p) => {
                    let _: f32 = (p.pred_verts.sum() + p.pred_keypoints_2d.sum()).into_scalar();
                }
                Err(e) => failure = Some(e),
            });
        if let Some(e) = failure {
            anyhow::bail!("relation head: {e}");
        }
        println!(
            "| {dev} | relation head + SMPL decode, {b} samples × {n} people | {:.1} | {:.0} people/s |",
            secs * 1e3,
            (b * n) as f64 / secs
        );
        // (b), (c) the backbones.
        for kind in [BackboneKind::HrnetW48, BackboneKind::Resnet50] {
            let backbone = Backbone::new(kind, &device);
            let [h, w] = kind.input_hw();
            let crops =
                Tensor::<4>::random([CROP_BATCH, 3, h, w], Distribution::Normal(0.0, 1.0), &device);
            let secs = time_it(iters, || {
                let _: f32 = backbone.forward(crops.clone()).sum().into_scalar();
            });
            let label = match kind {
                BackboneKind::HrnetW48 => "HRNet-W48",
                BackboneKind::Resnet50 => "ResNet-50",
            };
            println!(
                "| {dev} | {label} {h}×{w}, batch {CROP_BATCH} | {:.1} | {:.2} crops/s |",
                secs * 1e3,
                CROP_BATCH as f64 / secs
            );
        }
    }
    if torch {
        match torch_resnet_row(iters) {
            Ok(row) => println!("{row}"),
            Err(why) => println!("| torch | ResNet-50 | not run: {why} | |"),
        }
    }
    Ok(())
}

/// The official SMPL layer re-typed in PyTorch, run by `--torch`.
const TORCH_SCRIPT: &str = include_str!("../benches/smpl_torch.py");

/// Runs the PyTorch reference and returns its table row, or why it could not run.
fn torch_row(batch: usize, iters: usize) -> Result<String, String> {
    let reference = grouprec_parity::reference_dir();
    let (npz, halpe) =
        (reference.join("smpl_synthetic.npz"), reference.join("J_regressor_halpe.npy"));
    if !npz.exists() || !halpe.exists() {
        return Err(format!("reference files not found in {}", reference.display()));
    }
    let script =
        std::env::temp_dir().join(format!("grouprec-smpl-torch-{}.py", std::process::id()));
    std::fs::write(&script, TORCH_SCRIPT).map_err(|e| e.to_string())?;
    let output = std::process::Command::new("python3")
        .arg(&script)
        .args([npz.as_os_str(), halpe.as_os_str()])
        .args([batch.to_string(), iters.to_string(), "2".to_owned()])
        .output();
    let _ = std::fs::remove_file(&script);
    let output = output.map_err(|e| format!("python3: {e}"))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let fields: Vec<&str> = stdout.split_whitespace().collect();
    match fields[..] {
        ["torch", ms, rate, version, ..] => {
            Ok(format!("| torch {version} (2 threads) | {ms:>10} | {rate:>10} |"))
        }
        _ => Err(String::from_utf8_lossy(&output.stderr)
            .lines()
            .last()
            .unwrap_or("no output")
            .to_owned()),
    }
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::All(args) => bench_all::run(&args)?,
        BenchCommand::Crops(args) => bench_crops::run(&args)?,
        BenchCommand::Crowd(args) => bench_crowd::run(&args)?,
        BenchCommand::Detect(args) => crate::bench_infer::run_detect(&args)?,
        BenchCommand::Infer(args) => crate::bench_infer::run_infer(&args)?,
        BenchCommand::Train { iters, devices } => crate::bench_train::run(iters, &devices)?,
        BenchCommand::Model { body_model, iters, devices, torch } => {
            bench_model(body_model, iters, devices, torch)?;
        }
        BenchCommand::Smpl { body_model, batch, iters, devices, torch } => {
            let default_model = grouprec_parity::reference_file(
                &grouprec_parity::reference_dir(),
                "smpl_synthetic.pkl",
            )?;
            let path = body_model.or_else(|| default_model.exists().then_some(default_model));
            let mut body = crate::smpl_cmd::body_model(path.as_deref())?;
            if body.halpe.is_none() {
                let halpe = grouprec_parity::reference_dir().join("J_regressor_halpe.npy");
                if halpe.exists() {
                    body.halpe = Some(grouprec_smpl::load::load_regressor_npy(
                        &halpe,
                        body.data.num_vertices,
                    )?);
                }
            }
            let name = path.map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
            println!("SMPL forward, batch {batch}, {iters} iterations, model {name}");
            println!(
                "({} vertices, pose correctives: {}, Halpe regressor: {})",
                body.data.num_vertices,
                body.data.posedirs.iter().any(|&x| x != 0.0),
                body.halpe.is_some()
            );
            println!();
            println!("| device  | ms / batch | meshes / s |");
            println!("|---------|-----------:|-----------:|");
            for name in devices {
                let device = grouprec_device::device(name)?;
                let smpl = Smpl::new(&body, &device);
                let (betas, pose) = smpl_inputs(&smpl, batch, &device);
                let step = || smpl_forward_once(&smpl, &betas, &pose);
                for _ in 0..3 {
                    step();
                }
                let start = Instant::now();
                for _ in 0..iters {
                    step();
                }
                let secs = start.elapsed().as_secs_f64() / iters.max(1) as f64;
                println!(
                    "| {:7} | {:10.2} | {:10.0} |",
                    name.resolved().as_str(),
                    secs * 1e3,
                    batch as f64 / secs
                );
            }
            if torch {
                match torch_row(batch, iters) {
                    Ok(row) => println!("{row}"),
                    Err(why) => println!("| torch   | not run: {why} |"),
                }
            }
        }
    }
    Ok(())
}
