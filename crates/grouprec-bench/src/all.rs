//! `grouprec-bench all [--torch] [--rows …]`: every CPU workload of the performance table in
//! one run and one Markdown table — PyTorch and grouprec side by side where PyTorch has the
//! workload, the ratio of their throughputs, achieved GFLOP/s of the convolutional rows against
//! the machine's FP32 peak, and the peak resident memory of each side.
//!
//! Every row and side runs in its own process, so no peak carries over: the grouprec side
//! re-invokes this executable with the internal `--row KEY` (peak = `VmHWM` of
//! `/proc/self/status`), the PyTorch side runs the row's script in
//! `scripts/torch_reference/` (peak = `ru_maxrss`). PyTorch runs twice, before and after the
//! grouprec rows, to bracket the machine's drift; both figures are printed and the ratio takes
//! the faster one.

use std::path::{Path, PathBuf};
use std::process::Command;

use burn::prelude::*;
use burn::tensor::Distribution;
use clap::{Args, ValueEnum};
use grouprec_detect::{Detector, YoloxConfig};
use grouprec_device::{DeviceName, FloatPrecision};
use grouprec_image::crops::cliff_crop;
use grouprec_model::model::BackboneKind;
use grouprec_model::{Backbone, GumbelNoise, GumbelRng, RelationHeadConfig};
use grouprec_render::Shading;
use grouprec_smpl::Smpl;

use crate::common::{
    PEOPLE, SAMPLES, device_reserved_mib, head_input, reference_body, smpl_forward_once,
    smpl_inputs, time_it,
};
use crate::flops;
use crate::render::{Crowd, View};

/// Arguments of `all`.
#[derive(Debug, Args)]
pub struct AllArgs {
    /// Also run the PyTorch side of every row that has one (needs `python3` with torch and
    /// numpy; 2 threads), twice: before and after the grouprec rows. The ratio uses the
    /// faster PyTorch run.
    #[arg(long)]
    pub torch: bool,
    /// Timed iterations per row and side (after one warm-up iteration).
    #[arg(long, default_value_t = 3)]
    pub iters: usize,
    /// Device of the grouprec side.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    /// Float type the grouprec side computes in (f16 / bf16 where the device supports it).
    #[arg(long, default_value = "f32")]
    pub float: FloatPrecision,
    /// Rows to run, comma-separated (default: all, in table order).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub rows: Vec<Row>,
    /// Internal: run one grouprec row in this process and print `seconds peak_MiB`.
    #[arg(long, hide = true, value_enum)]
    pub row: Option<Row>,
}

/// One workload of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Row {
    /// HRNet-W48-C on 256×192 crops, batch 8.
    #[value(name = "hrnet")]
    Hrnet,
    /// ResNet-50 on 224×224 crops, batch 8.
    #[value(name = "resnet50")]
    Resnet50,
    /// YOLOX-X network at 800×1440.
    #[value(name = "yolox-800x1440")]
    YoloxLarge,
    /// YOLOX-X network at 384×640.
    #[value(name = "yolox-384x640")]
    YoloxSmall,
    /// Head-only training step, 32 samples × 8 people, AdamW.
    #[value(name = "train")]
    Train,
    /// SMPL forward, batch 64.
    #[value(name = "smpl")]
    Smpl,
    /// Relation head + SMPL decode, 32 samples × 8 people.
    #[value(name = "head")]
    Head,
    /// CLIFF crops (256×192) of 32 boxes from a 1920×1080 image, one thread.
    #[value(name = "crops")]
    Crops,
    /// The same crops on every available thread.
    #[value(name = "crops-parallel")]
    CropsParallel,
    /// The overlay of 10 SMPL-sized meshes on a 1920×1080 photo, no supersampling, flat.
    #[value(name = "overlay-flat")]
    OverlayFlat,
    /// The same, smooth shading.
    #[value(name = "overlay-smooth")]
    OverlaySmooth,
    /// The same as `infer` draws it: 2×2 supersampling, smooth.
    #[value(name = "overlay")]
    Overlay,
    /// The side view of the 10 meshes (2×2 supersampling, smooth, white canvas).
    #[value(name = "side-view")]
    SideView,
    /// One GLB scene of the 10 meshes.
    #[value(name = "glb")]
    Glb,
}

/// Crops per backbone batch; SMPL batch; boxes of the crop rows.
const CROP_BATCH: usize = 8;
const SMPL_BATCH: usize = 64;
const CROP_BOXES: usize = 32;
/// Threads of the PyTorch side.
const TORCH_THREADS: usize = 2;

impl Row {
    /// Every row, in table order.
    pub const ALL: [Row; 14] = [
        Row::Hrnet,
        Row::Resnet50,
        Row::YoloxLarge,
        Row::YoloxSmall,
        Row::Train,
        Row::Smpl,
        Row::Head,
        Row::Crops,
        Row::CropsParallel,
        Row::OverlayFlat,
        Row::OverlaySmooth,
        Row::Overlay,
        Row::SideView,
        Row::Glb,
    ];

    /// The `--rows` / `--row` name.
    pub fn key(self) -> &'static str {
        match self {
            Row::Hrnet => "hrnet",
            Row::Resnet50 => "resnet50",
            Row::YoloxLarge => "yolox-800x1440",
            Row::YoloxSmall => "yolox-384x640",
            Row::Train => "train",
            Row::Smpl => "smpl",
            Row::Head => "head",
            Row::Crops => "crops",
            Row::CropsParallel => "crops-parallel",
            Row::OverlayFlat => "overlay-flat",
            Row::OverlaySmooth => "overlay-smooth",
            Row::Overlay => "overlay",
            Row::SideView => "side-view",
            Row::Glb => "glb",
        }
    }

    /// The table's first column.
    pub fn workload(self) -> &'static str {
        match self {
            Row::Hrnet => "HRNet-W48 256×192, batch 8",
            Row::Resnet50 => "ResNet-50 224×224, batch 8",
            Row::YoloxLarge => "YOLOX-X 800×1440 (network)",
            Row::YoloxSmall => "YOLOX-X 384×640 (network)",
            Row::Train => "head training step, 32 × 8 people, AdamW",
            Row::Smpl => "SMPL forward, batch 64",
            Row::Head => "relation head + SMPL decode, 32 × 8",
            Row::Crops => "CLIFF crops of 32 boxes, 1920×1080, 1 thread",
            Row::CropsParallel => "CLIFF crops of 32 boxes, 1920×1080, all threads",
            Row::OverlayFlat => "overlay of 10 meshes, 1920×1080, no SSAA, flat",
            Row::OverlaySmooth => "overlay of 10 meshes, 1920×1080, no SSAA, smooth",
            Row::Overlay => "overlay of 10 meshes, 1920×1080, 2×2 SSAA, smooth",
            Row::SideView => "side view of 10 meshes, 2×2 SSAA, smooth",
            Row::Glb => "GLB scene of 10 meshes",
        }
    }

    /// Throughput unit.
    pub fn unit(self) -> &'static str {
        match self {
            Row::Hrnet | Row::Resnet50 => "crops/s",
            Row::YoloxLarge | Row::YoloxSmall => "images/s",
            Row::Train => "samples/s",
            Row::Smpl => "meshes/s",
            Row::Head => "people/s",
            Row::Crops | Row::CropsParallel => "crops/s",
            Row::OverlayFlat | Row::OverlaySmooth | Row::Overlay | Row::SideView => "images/s",
            Row::Glb => "scenes/s",
        }
    }

    /// Units of work per timed iteration.
    pub fn items(self) -> usize {
        match self {
            Row::Hrnet | Row::Resnet50 => CROP_BATCH,
            Row::YoloxLarge | Row::YoloxSmall => 1,
            Row::Train => SAMPLES,
            Row::Smpl => SMPL_BATCH,
            Row::Head => SAMPLES * PEOPLE,
            Row::Crops | Row::CropsParallel => CROP_BOXES,
            Row::OverlayFlat | Row::OverlaySmooth | Row::Overlay | Row::SideView | Row::Glb => 1,
        }
    }

    /// Input size of the convolutional rows.
    fn input_hw(self) -> Option<[usize; 2]> {
        match self {
            Row::Hrnet => Some(BackboneKind::HrnetW48.input_hw()),
            Row::Resnet50 => Some(BackboneKind::Resnet50.input_hw()),
            Row::YoloxLarge => Some([800, 1440]),
            Row::YoloxSmall => Some([384, 640]),
            _ => None,
        }
    }

    /// Whether a PyTorch script times the same workload.
    fn has_torch(self) -> bool {
        matches!(
            self,
            Row::Hrnet
                | Row::Resnet50
                | Row::YoloxLarge
                | Row::YoloxSmall
                | Row::Train
                | Row::Smpl
                | Row::Head
        )
    }

    /// Multiply-accumulates of convolutions and linears per timed iteration (convolutional
    /// rows only), from the layer shapes ([`flops`]).
    pub fn macs(self) -> Option<u64> {
        let hw = self.input_hw()?;
        let per_image = match self {
            Row::Hrnet => flops::hrnet(&flops::HrnetShape::W48, hw).macs(),
            Row::Resnet50 => flops::resnet50(hw).macs(),
            _ => flops::yolox(&YoloxConfig::yolox_x(), hw).macs(),
        };
        Some(per_image * self.items() as u64)
    }
}

/// One side's measurement of one row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Mean seconds per timed iteration.
    pub secs: f64,
    /// Peak resident set of the process, MiB.
    pub peak_mib: f64,
    /// Bytes the device's allocator holds at the end of the row (its pools keep what the
    /// peak needed), MiB; `None` on backends that do not report it (the CPU ones).
    pub device_mib: Option<f64>,
}

impl Measurement {
    fn rate(&self, row: Row) -> f64 {
        row.items() as f64 / self.secs
    }
}

/// The PyTorch side of a row: not run (why), or its two runs.
#[derive(Debug, Clone, PartialEq)]
pub enum TorchSide {
    /// No PyTorch cell: the reason.
    NotRun(String),
    /// Before and after the grouprec rows.
    Runs([Result<Measurement, String>; 2]),
}

/// Everything measured for one row.
#[derive(Debug, Clone, PartialEq)]
pub struct RowResult {
    /// The workload.
    pub row: Row,
    /// The grouprec side, or why it failed.
    pub rust: Result<Measurement, String>,
    /// The PyTorch side.
    pub torch: TorchSide,
}

/// The FP32 peak of this machine: cores × FMA units × SIMD lanes × 2 × clock.
#[derive(Debug, Clone, PartialEq)]
pub struct CpuPeak {
    /// Cores this process may run on (physical cores, at most the available CPUs).
    pub cores: usize,
    /// FMA units per core (2: both FMA ports of a server core; not readable from `lscpu`).
    pub fma_units: usize,
    /// f32 lanes per vector (AVX-512: 16, AVX2: 8, else SSE: 4).
    pub lanes: usize,
    /// The widest vector extension in the CPU flags.
    pub simd: &'static str,
    /// Clock in GHz.
    pub ghz: f64,
    /// Where the clock came from.
    pub clock_source: String,
}

impl CpuPeak {
    /// Peak GFLOP/s (an FMA counts as 2 FLOPs).
    pub fn gflops(&self) -> f64 {
        (self.cores * self.fma_units * self.lanes * 2) as f64 * self.ghz
    }

    /// The formula with the numbers used.
    pub fn describe(&self) -> String {
        format!(
            "{} cores × {} FMA units × {} lanes ({}) × 2 × {:.2} GHz ({}) = {:.1} GFLOP/s",
            self.cores,
            self.fma_units,
            self.lanes,
            self.simd,
            self.ghz,
            self.clock_source,
            self.gflops()
        )
    }
}

/// The `key: value` field of `lscpu` (or `/proc/cpuinfo`) output.
fn field<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines().find_map(|line| {
        let (k, v) = line.split_once(':')?;
        (k.trim() == key).then_some(v.trim())
    })
}

/// The FP32 peak from `lscpu` output (clock: `CPU max MHz`, else `CPU MHz`, else
/// `/proc/cpuinfo`'s `cpu MHz`, else half of `BogoMIPS`), with `available` CPUs usable.
pub fn cpu_peak(lscpu: &str, cpuinfo: &str, available: usize) -> CpuPeak {
    let num = |text: &str, key: &str| field(text, key).and_then(|v| v.parse::<f64>().ok());
    let physical = match (num(lscpu, "Core(s) per socket"), num(lscpu, "Socket(s)")) {
        (Some(c), Some(s)) => (c * s) as usize,
        _ => available,
    };
    let flags = field(lscpu, "Flags").or_else(|| field(cpuinfo, "flags")).unwrap_or("");
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    let (lanes, simd) = if has("avx512f") {
        (16, "AVX-512")
    } else if has("avx2") {
        (8, "AVX2")
    } else {
        (4, "SSE")
    };
    let (mhz, clock_source) = if let Some(m) = num(lscpu, "CPU max MHz") {
        (m, "lscpu CPU max MHz".to_owned())
    } else if let Some(m) = num(lscpu, "CPU MHz") {
        (m, "lscpu CPU MHz".to_owned())
    } else if let Some(m) = num(cpuinfo, "cpu MHz") {
        (m, "lscpu shows no MHz; /proc/cpuinfo cpu MHz".to_owned())
    } else if let Some(b) = num(lscpu, "BogoMIPS") {
        (b / 2.0, "lscpu BogoMIPS / 2".to_owned())
    } else {
        (f64::NAN, "clock unknown".to_owned())
    };
    CpuPeak {
        cores: physical.clamp(1, available.max(1)),
        fma_units: 2,
        lanes,
        simd,
        ghz: mhz / 1e3,
        clock_source,
    }
}

fn this_machine_peak() -> CpuPeak {
    let lscpu = Command::new("lscpu")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default();
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let available = std::thread::available_parallelism().map_or(1, |n| n.get());
    cpu_peak(&lscpu, &cpuinfo, available)
}

/// A throughput with as many decimals as it needs.
fn rate(v: f64) -> String {
    if !v.is_finite() {
        "—".to_owned()
    } else if v < 10.0 {
        format!("{v:.2}")
    } else if v < 100.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

/// A failure message fit for one table cell (`|` escaped as Markdown tables want it).
fn cell_text(why: &str) -> String {
    why.replace('|', "\\|").replace('\n', " ")
}

/// The table: header, then one line per row. Pure: the same results give the same text.
pub fn table(results: &[RowResult], backend: &str, peak_gflops: f64) -> String {
    let mut out = format!(
        "| workload | PyTorch | grouprec ({backend}) | ratio (grouprec/PyTorch throughput) | \
         GFLOP/s (conv rows) | peak RSS MiB (each side) |\n|---|---:|---:|---:|---:|---:|\n"
    );
    for r in results {
        let row = r.row;
        let (torch_cell, best, torch_ok): (String, Option<f64>, Vec<Measurement>) = match &r.torch {
            TorchSide::NotRun(why) => (format!("not run: {}", cell_text(why)), None, Vec::new()),
            TorchSide::Runs(runs) => {
                let parts: Vec<String> = runs
                    .iter()
                    .map(|m| match m {
                        Ok(m) => rate(m.rate(row)),
                        Err(e) => format!("failed ({})", cell_text(e)),
                    })
                    .collect();
                let ok: Vec<Measurement> =
                    runs.iter().filter_map(|m| m.as_ref().ok()).copied().collect();
                let best = ok.iter().map(|m| m.rate(row)).reduce(f64::max);
                (format!("{} {}", parts.join(" / "), row.unit()), best, ok)
            }
        };
        let rust_cell = match &r.rust {
            Ok(m) => format!("{} {}", rate(m.rate(row)), row.unit()),
            Err(e) => format!("failed: {}", cell_text(e)),
        };
        let ratio = match (&r.rust, best) {
            (Ok(m), Some(b)) => format!("**{:.2}×**", m.rate(row) / b),
            _ => "—".to_owned(),
        };
        let gflops = match row.macs() {
            Some(macs) => {
                let g = |m: &Measurement| 2.0 * macs as f64 / m.secs / 1e9;
                let pct = |v: f64| 100.0 * v / peak_gflops;
                let mut parts = Vec::new();
                if let Ok(m) = &r.rust {
                    parts.push(format!("grouprec {:.1} ({:.1} %)", g(m), pct(g(m))));
                }
                if let Some(best) = torch_ok.iter().map(g).reduce(f64::max) {
                    parts.push(format!("PyTorch {best:.1} ({:.1} %)", pct(best)));
                }
                if parts.is_empty() { "—".to_owned() } else { parts.join(" · ") }
            }
            None => "—".to_owned(),
        };
        let mut rss = Vec::new();
        if let Ok(m) = &r.rust {
            rss.push(format!("grouprec {:.0}", m.peak_mib));
            if let Some(d) = m.device_mib {
                rss.push(format!("device {d:.0}"));
            }
        }
        if !torch_ok.is_empty() {
            let v: Vec<String> = torch_ok.iter().map(|m| format!("{:.0}", m.peak_mib)).collect();
            rss.push(format!("PyTorch {}", v.join(" / ")));
        }
        let rss = if rss.is_empty() { "—".to_owned() } else { rss.join(" · ") };
        out.push_str(&format!(
            "| {} | {torch_cell} | {rust_cell} | {ratio} | {gflops} | {rss} |\n",
            row.workload()
        ));
    }
    out
}

/// Peak resident set of this process in MiB (`VmHWM`).
fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Runs one grouprec row here; prints `seconds_per_iteration peak_MiB device_MiB|-`.
fn run_row(
    row: Row,
    iters: usize,
    device_name: DeviceName,
    float: FloatPrecision,
) -> anyhow::Result<()> {
    let device = grouprec_device::device_in(device_name, float)?;
    let secs = match row {
        Row::Hrnet | Row::Resnet50 => {
            let kind =
                if row == Row::Hrnet { BackboneKind::HrnetW48 } else { BackboneKind::Resnet50 };
            let backbone = Backbone::new(kind, &device);
            let [h, w] = kind.input_hw();
            let crops =
                Tensor::<4>::random([CROP_BATCH, 3, h, w], Distribution::Normal(0.0, 1.0), &device);
            time_it(iters, || {
                let _: f32 = backbone.forward(crops.clone()).sum().into_scalar();
            })
        }
        Row::YoloxLarge | Row::YoloxSmall => {
            let det = Detector::random(&YoloxConfig::yolox_x(), &device);
            let [h, w] = row.input_hw().unwrap_or([800, 1440]);
            let x = Tensor::<4>::random([1, 3, h, w], Distribution::Normal(0.0, 1.0), &device);
            time_it(iters, || {
                let _: Vec<f32> = det.model.forward(x.clone()).into_data().iter::<f32>().collect();
            })
        }
        Row::Train => {
            let (pkl, halpe, _) = reference_body()?;
            crate::common::train_step_seconds(iters, &device, (pkl, halpe))?
        }
        Row::Smpl => {
            let (_, _, body) = reference_body()?;
            let smpl = Smpl::new(&body, &device);
            let (betas, pose) = smpl_inputs(&smpl, SMPL_BATCH, &device);
            time_it(iters, || smpl_forward_once(&smpl, &betas, &pose))
        }
        Row::Head => {
            let (_, _, body) = reference_body()?;
            let head = RelationHeadConfig::official().init(&device);
            let smpl = Smpl::new(&body, &device);
            let input = head_input(&device);
            let mut rng = GumbelRng::seeded(0);
            let mut failure = None;
            let secs = time_it(iters, || {
                match head.predict(&input, GumbelNoise::Sampled(&mut rng), &smpl) {
                    Ok(p) => {
                        let _: f32 = (p.pred_verts.sum() + p.pred_keypoints_2d.sum()).into_scalar();
                    }
                    Err(e) => failure = Some(e),
                }
            });
            if let Some(e) = failure {
                anyhow::bail!("relation head: {e}");
            }
            secs
        }
        Row::Crops | Row::CropsParallel => {
            let img = crate::common::image();
            let boxes = crate::common::boxes(CROP_BOXES);
            let threads = match row {
                Row::Crops => 1,
                _ => std::thread::available_parallelism().map_or(1, |n| n.get()),
            };
            let chunk = boxes.len().div_ceil(threads).max(1);
            let pass = |part: &[[f64; 4]]| -> Result<f32, grouprec_image::Error> {
                part.iter().map(|b| Ok(cliff_crop(&img, *b)?.data[0])).sum()
            };
            let mut failure = None;
            let secs = time_it(iters, || {
                let results: Vec<_> = std::thread::scope(|s| {
                    let handles: Vec<_> =
                        boxes.chunks(chunk).map(|c| s.spawn(move || pass(c))).collect();
                    handles.into_iter().map(|h| h.join()).collect()
                });
                for r in results {
                    match r {
                        Ok(Ok(_)) => {}
                        Ok(Err(e)) => failure = Some(e.to_string()),
                        Err(_) => failure = Some("a crop thread panicked".to_owned()),
                    }
                }
            });
            if let Some(e) = failure {
                anyhow::bail!("crops: {e}");
            }
            secs
        }
        Row::OverlayFlat | Row::OverlaySmooth | Row::Overlay | Row::SideView | Row::Glb => {
            let crowd = Crowd::new()?;
            let mut failure = None;
            let mut step = |r: Result<usize, grouprec_render::Error>| {
                if let Err(e) = r {
                    failure = Some(e);
                }
            };
            let secs = match row {
                Row::OverlayFlat => {
                    time_it(iters, || step(crowd.draw(View::Front(1, Shading::Flat))))
                }
                Row::OverlaySmooth => {
                    time_it(iters, || step(crowd.draw(View::Front(1, Shading::Smooth))))
                }
                Row::Overlay => {
                    time_it(iters, || step(crowd.draw(View::Front(2, Shading::Smooth))))
                }
                Row::SideView => time_it(iters, || step(crowd.draw(View::Side))),
                _ => time_it(iters, || step(crowd.glb())),
            };
            if let Some(e) = failure {
                anyhow::bail!("render: {e}");
            }
            secs
        }
    };
    let device_mib = device_reserved_mib(&device).map_or("-".to_owned(), |v| v.to_string());
    println!("{secs} {} {device_mib}", peak_rss_mib());
    Ok(())
}

/// Parses `seconds peak` (grouprec) or `torch ms rate version … peak` (PyTorch) output.
fn parse_line(stdout: &str, torch: bool) -> Option<(Measurement, Option<String>)> {
    let fields: Vec<&str> = stdout.split_whitespace().collect();
    if torch {
        match fields[..] {
            ["torch", ms, _, version, .., peak] => Some((
                Measurement {
                    secs: ms.parse::<f64>().ok()? / 1e3,
                    peak_mib: peak.parse().ok()?,
                    device_mib: None,
                },
                Some(version.to_owned()),
            )),
            _ => None,
        }
    } else {
        match fields[..] {
            [secs, peak, device] => Some((
                Measurement {
                    secs: secs.parse().ok()?,
                    peak_mib: peak.parse().ok()?,
                    device_mib: if device == "-" { None } else { Some(device.parse().ok()?) },
                },
                None,
            )),
            _ => None,
        }
    }
}

/// The last line of a failed process's stderr (or its status).
fn failure(output: &std::process::Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr);
    stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map_or_else(|| format!("exit status {}", output.status), |l| l.trim().to_owned())
}

/// The grouprec side of `row` in a fresh process.
fn rust_subprocess(
    row: Row,
    iters: usize,
    device: DeviceName,
    float: FloatPrecision,
) -> Result<Measurement, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let output = Command::new(exe)
        .args(["all", "--row", row.key(), "--iters", &iters.to_string()])
        .args(["--device", device.as_str(), "--float", float.as_str()])
        .output()
        .map_err(|e| e.to_string())?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    match (output.status.success(), parse_line(&stdout, false)) {
        (true, Some((m, _))) => Ok(m),
        _ => Err(failure(&output)),
    }
}

/// The PyTorch scripts of the rows, run in place (the head script imports the SMPL one).
pub fn scripts_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/torch_reference")
}

/// The script of every row that has one.
const SCRIPTS: [&str; 5] = [
    "hrnet_torch.py",
    "resnet_torch.py",
    "yolox_torch.py",
    "smpl_torch.py",
    "relation_head_torch.py",
];

/// The PyTorch script of `row` and its arguments.
fn torch_command(row: Row, iters: usize, dir: &Path) -> Result<(PathBuf, Vec<String>), String> {
    let reference = grouprec_parity::reference_dir();
    let refs = |name: &str| reference.join(name).display().to_string();
    let it = iters.to_string();
    let threads = TORCH_THREADS.to_string();
    let (script, args): (&str, Vec<String>) = match row {
        Row::Hrnet => ("hrnet_torch.py", vec![CROP_BATCH.to_string(), it, threads]),
        Row::Resnet50 => ("resnet_torch.py", vec![CROP_BATCH.to_string(), it, threads]),
        Row::YoloxLarge | Row::YoloxSmall => {
            let c = YoloxConfig::yolox_x();
            let [h, w] = row.input_hw().unwrap_or([800, 1440]);
            let v = [c.depth.to_string(), c.width.to_string(), c.num_classes.to_string()];
            (
                "yolox_torch.py",
                [v.to_vec(), vec![h.to_string(), w.to_string(), it, threads]].concat(),
            )
        }
        Row::Smpl => (
            "smpl_torch.py",
            vec![
                refs("smpl_synthetic.npz"),
                refs("J_regressor_halpe.npy"),
                SMPL_BATCH.to_string(),
                it,
                threads,
            ],
        ),
        Row::Train | Row::Head => {
            let weights =
                grouprec_parity::reference_file(&reference, "relation_head_weights.safetensors")
                    .map_err(|e| e.to_string())?;
            (
                "relation_head_torch.py",
                vec![
                    (if row == Row::Train { "train" } else { "infer" }).to_owned(),
                    reference.display().to_string(),
                    SAMPLES.to_string(),
                    PEOPLE.to_string(),
                    it,
                    threads,
                    weights.display().to_string(),
                ],
            )
        }
        _ => return Err("no PyTorch counterpart".to_owned()),
    };
    Ok((dir.join(script), args))
}

/// The PyTorch side of `row` in a fresh process; the torch version with it.
fn torch_subprocess(row: Row, iters: usize, dir: &Path) -> Result<(Measurement, String), String> {
    let (script, args) = torch_command(row, iters, dir)?;
    let output = Command::new("python3")
        .arg(&script)
        .args(&args)
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    match (output.status.success(), parse_line(&stdout, true)) {
        (true, Some((m, v))) => Ok((m, v.unwrap_or_default())),
        _ => Err(failure(&output)),
    }
}

/// Whether `python3 -c "import torch"` works; why not otherwise.
fn torch_available() -> Result<(), String> {
    let output = Command::new("python3")
        .args(["-c", "import torch"])
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if output.status.success() { Ok(()) } else { Err(failure(&output)) }
}

/// The scripts' directory, when every script is there; why not otherwise.
fn find_scripts() -> Result<PathBuf, String> {
    let dir = scripts_dir();
    match SCRIPTS.iter().find(|name| !dir.join(name).is_file()) {
        Some(missing) => Err(format!("{} not found", dir.join(missing).display())),
        None => Ok(dir),
    }
}

/// One PyTorch pass over `rows`.
fn torch_pass(
    rows: &[Row],
    iters: usize,
    dir: &Path,
    pass: usize,
    version: &mut Option<String>,
) -> Vec<Result<Measurement, String>> {
    rows.iter()
        .map(|&row| {
            if !row.has_torch() {
                return Err("no PyTorch counterpart".to_owned());
            }
            eprintln!("bench all: {} — PyTorch, run {pass} of 2", row.key());
            torch_subprocess(row, iters, dir).map(|(m, v)| {
                version.get_or_insert(v);
                m
            })
        })
        .collect()
}

/// `grouprec-bench all`.
pub fn run(args: &AllArgs) -> anyhow::Result<()> {
    if let Some(row) = args.row {
        return run_row(row, args.iters, args.device, args.float);
    }
    let rows: Vec<Row> = if args.rows.is_empty() { Row::ALL.to_vec() } else { args.rows.clone() };
    let peak = this_machine_peak();
    let torch: Result<PathBuf, String> = if args.torch {
        torch_available().and_then(|()| find_scripts())
    } else {
        Err("no --torch".to_owned())
    };
    let mut version = None;
    let before = match &torch {
        Ok(dir) => torch_pass(&rows, args.iters, dir, 1, &mut version),
        Err(_) => Vec::new(),
    };
    let rust: Vec<Result<Measurement, String>> = rows
        .iter()
        .map(|&row| {
            eprintln!("bench all: {} — grouprec", row.key());
            rust_subprocess(row, args.iters, args.device, args.float)
        })
        .collect();
    let after = match &torch {
        Ok(dir) => torch_pass(&rows, args.iters, dir, 2, &mut version),
        Err(_) => Vec::new(),
    };
    let results: Vec<RowResult> = rows
        .iter()
        .enumerate()
        .map(|(i, &row)| RowResult {
            row,
            rust: rust[i].clone(),
            torch: match &torch {
                Ok(_) if !row.has_torch() => TorchSide::NotRun("no PyTorch counterpart".into()),
                Ok(_) => TorchSide::Runs([before[i].clone(), after[i].clone()]),
                Err(why) => TorchSide::NotRun(why.clone()),
            },
        })
        .collect();
    let backend = match args.float {
        FloatPrecision::F32 => args.device.resolved().as_str().to_owned(),
        float => format!("{} {float}", args.device.resolved()),
    };
    println!(
        "bench all: {} timed iterations per row and side after 1 warm-up; random weights; every \
         row and side in its own process (peak RSS = VmHWM / ru_maxrss of that process)",
        args.iters
    );
    match (&torch, &version) {
        (Ok(_), v) => println!(
            "PyTorch {} ({TORCH_THREADS} threads), run before and after the grouprec rows: \
             both throughputs shown, the ratio uses the faster",
            v.as_deref().unwrap_or("(no run succeeded)")
        ),
        (Err(why), _) => println!("PyTorch: not run: {why}"),
    }
    println!("FP32 peak: {}", peak.describe());
    let flops: Vec<String> = rows
        .iter()
        .filter_map(|r| r.macs().map(|m| format!("{} {:.1}", r.key(), 2.0 * m as f64 / 1e9)))
        .collect();
    if !flops.is_empty() {
        println!(
            "GFLOP per iteration (2 × MACs of the convolutions, from the layer shapes): {}",
            flops.join(", ")
        );
    }
    println!(
        "SMPL, head and training rows: the SMPL-sized synthetic body model of the reference \
         fixtures (6890 vertices, Halpe regressor) on both sides"
    );
    println!();
    print!("{}", table(&results, &backend, peak.gflops()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LSCPU: &str = "Architecture:            x86_64\nCPU(s):                  2\n\
        Model name:              Intel(R) Xeon(R) Processor\nThread(s) per core:      1\n\
        Core(s) per socket:      2\nSocket(s):               1\nBogoMIPS:                5200.00\n\
        Flags:                   fpu sse sse2 avx fma avx2 avx512f avx512dq\n";

    #[test]
    fn peak_from_lscpu_falls_back_to_cpuinfo_for_the_clock() {
        let p = cpu_peak(LSCPU, "processor\t: 0\ncpu MHz\t\t: 2600.000\n", 2);
        assert_eq!((p.cores, p.fma_units, p.lanes, p.simd), (2, 2, 16, "AVX-512"));
        assert!((p.gflops() - 332.8).abs() < 1e-9, "{}", p.describe());
        assert!(p.clock_source.contains("/proc/cpuinfo"));
        // no cpuinfo: half the BogoMIPS; an AVX2-only machine: 8 lanes
        let p = cpu_peak(&LSCPU.replace(" avx512f avx512dq", ""), "", 2);
        assert_eq!((p.lanes, p.ghz), (8, 2.6));
        // lscpu's own clock wins; the process may use fewer CPUs than there are cores
        let p = cpu_peak(&format!("{LSCPU}CPU max MHz:             3500.0000\n"), "", 1);
        assert_eq!((p.cores, p.ghz), (1, 3.5));
        assert_eq!(p.clock_source, "lscpu CPU max MHz");
    }

    #[test]
    fn output_lines_parse() {
        let (m, v) =
            parse_line("torch 250.00 32.00 2.15.0+cpu 812.5\n", true).unwrap_or_else(|| {
                panic!("torch line");
            });
        assert_eq!((m.secs, m.peak_mib, v.as_deref()), (0.25, 812.5, Some("2.15.0+cpu")));
        // resnet_torch.py has one more field (its source) before the peak
        let (m, _) = parse_line("torch 500 16 2.15 re-typed 900.0", true).unwrap_or_else(|| {
            panic!("resnet line");
        });
        assert_eq!((m.secs, m.peak_mib), (0.5, 900.0));
        let (m, _) = parse_line("0.125 640.25 -\n", false).unwrap_or_else(|| panic!("row line"));
        assert_eq!((m.secs, m.peak_mib, m.device_mib), (0.125, 640.25, None));
        let (m, _) = parse_line("0.125 640.25 96.5", false).unwrap_or_else(|| panic!("gpu line"));
        assert_eq!(m.device_mib, Some(96.5));
        assert!(parse_line("0.125 640.25", false).is_none());
        assert!(parse_line("golden check FAILED", true).is_none());
        assert!(parse_line("0.1", false).is_none());
    }

    #[test]
    fn every_torch_row_has_its_script_and_conv_rows_have_flops() {
        let dir = find_scripts().expect("scripts/torch_reference");
        for row in Row::ALL {
            assert_eq!(row.macs().is_some(), row.input_hw().is_some(), "{row:?}");
            let Ok((script, args)) = torch_command(row, 2, &dir) else {
                assert!(!row.has_torch(), "{row:?}");
                continue;
            };
            assert!(row.has_torch() && script.is_file(), "{row:?}: {}", script.display());
            assert!(args.contains(&"2".to_owned()), "{row:?}: {args:?}");
        }
        // every key parses back to its row
        for row in Row::ALL {
            assert_eq!(<Row as ValueEnum>::from_str(row.key(), false), Ok(row));
        }
        // 8 crops of 4.09 GMAC
        assert_eq!(Row::Resnet50.macs(), Some(8 * 4_087_136_256));
    }
}
