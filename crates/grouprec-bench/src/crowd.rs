//! `grouprec-bench crowd`: one relational pass (relation head + SMPL decode on the bundled
//! surrogate body model, backbone features given) over a crowd of N people, in the
//! whole-crowd neighbourhood mode and in the official chunks of 8, with time and peak memory
//! per N. Each row runs in its own subprocess so that peaks do not carry over.

use std::time::Instant;

use anyhow::Context;
use burn::prelude::*;
use burn::tensor::Distribution;
use clap::Args;
use grouprec_device::{DeviceName, FloatPrecision};
use grouprec_model::{GumbelNoise, RelationHeadConfig, RelationHeadInput, RelationMode};
use grouprec_smpl::Smpl;

/// Arguments of `bench crowd`.
#[derive(Debug, Args)]
pub struct CrowdArgs {
    /// Crowd sizes N, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "8,64,256,1000,4000")]
    pub sizes: Vec<usize>,
    /// Timed passes per row (after one warm-up pass).
    #[arg(long, default_value_t = 3)]
    pub iters: usize,
    /// Device.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    /// Float type to compute in (f16 / bf16 where the device supports it).
    #[arg(long, default_value = "f32")]
    pub float: FloatPrecision,
    /// Internal: run one row (`MODE:N`) in this process and print its measurement.
    #[arg(long, hide = true)]
    pub row: Option<String>,
}

/// Neighbourhood (and chunk) size.
const SLOTS: usize = 8;
/// The image the crowd stands in: GigaCrowd-like 8000 × 4000 pixels.
const IMAGE: [f32; 2] = [8000.0, 4000.0];

/// `n` people in groups of up to 12 spread over the image, boxes 40–400 px, listed
/// left to right as a detector would: `(centre, side)`.
fn crowd(n: usize) -> Vec<([f32; 2], f32)> {
    let mut people: Vec<([f32; 2], f32)> = (0..n)
        .map(|i| {
            let (g, j) = ((i / 12) as f32, (i % 12) as f32);
            let side = 40.0 + (g * 37.0) % 360.0;
            let gx = (g * 1733.0) % (IMAGE[0] - 600.0) + 300.0;
            let gy = (g * 911.0) % (IMAGE[1] - 600.0) + 300.0;
            ([gx + 0.6 * side * (j % 4.0), gy + 0.3 * side * (j / 4.0).floor()], side)
        })
        .collect();
    people.sort_by(|a, b| a.0[0].total_cmp(&b.0[0]));
    people
}

/// The crowd as a head input: one image of N slots, or chunks of 8 in order.
fn input(people: &[([f32; 2], f32)], mode: RelationMode, device: &Device) -> RelationHeadInput {
    let (b, n) = match mode {
        RelationMode::Neighbourhoods => (1, people.len()),
        RelationMode::Chunks => (people.len().div_ceil(SLOTS), SLOTS),
    };
    let mut valid = vec![0.0f32; b * n];
    let mut center = vec![0.0f32; b * n * 2];
    let mut scale = vec![0.0f32; b * n];
    let mut focal = vec![1.0f32; b * n];
    let mut hw = vec![0.0f32; b * n];
    for (r, (c, side)) in people.iter().enumerate() {
        valid[r] = 1.0;
        center[2 * r..2 * r + 2].copy_from_slice(c);
        scale[r] = side / 200.0;
        focal[r] = (IMAGE[0] * IMAGE[0] + IMAGE[1] * IMAGE[1]).sqrt();
        hw[r] = 1.0;
    }
    let t2 = |v: &[f32]| Tensor::<1>::from_floats(v, device).reshape([b, n]);
    let valid_t = t2(&valid);
    RelationHeadInput {
        features: Tensor::random([b, n, 2048], Distribution::Uniform(0.0, 2.0), device)
            * valid_t.clone().reshape([b, n, 1]),
        slots: grouprec_model::Slots {
            valid: valid_t,
            center: Tensor::<1>::from_floats(center.as_slice(), device).reshape([b, n, 2]),
            scale: t2(&scale),
            img_h: t2(&hw) * IMAGE[1],
            img_w: t2(&hw) * IMAGE[0],
            focal: t2(&focal),
        },
    }
}

/// Peak and current resident memory of this process in MiB (`VmHWM`, `VmRSS`).
fn memory_mib() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next().and_then(|kb| kb.parse::<f64>().ok()))
            .map_or(f64::NAN, |kb| kb / 1024.0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// One row in this process: prints `ms_per_pass peak_mib before_mib head_ms device_mib|-`
/// (the last: what the device's allocator holds after the passes, where it reports it).
fn run_row(
    spec: &str,
    iters: usize,
    device_name: DeviceName,
    float: FloatPrecision,
) -> anyhow::Result<()> {
    let (mode, n) = spec.split_once(':').context("--row MODE:N")?;
    let mode: RelationMode = mode.parse().map_err(anyhow::Error::msg)?;
    let n: usize = n.parse().context("--row MODE:N")?;
    let device = grouprec_device::device_in(device_name, float)?;
    let head = RelationHeadConfig::official().with_relation(mode, SLOTS).init(&device);
    let smpl = Smpl::new(&grouprec_smpl::BodyModel::surrogate(), &device);
    let x = input(&crowd(n), mode, &device);
    let (_, before) = memory_mib();
    let pass = || -> anyhow::Result<()> {
        let p = head.predict(&x, GumbelNoise::Off, &smpl)?;
        let _: f32 = (p.pred_verts.sum() + p.pred_keypoints_2d.sum()).into_scalar();
        Ok(())
    };
    pass()?;
    let start = Instant::now();
    for _ in 0..iters.max(1) {
        pass()?;
    }
    let secs = start.elapsed().as_secs_f64() / iters.max(1) as f64;
    let (peak, _) = memory_mib();
    // The relational part alone (projections, graph modules, heads; no decode).
    let start = Instant::now();
    for _ in 0..iters.max(1) {
        let raw = head.forward(&x, GumbelNoise::Off, false)?;
        let _: f32 = raw.pose6d.sum().into_scalar();
    }
    let head_secs = start.elapsed().as_secs_f64() / iters.max(1) as f64;
    let device_mib =
        crate::common::device_reserved_mib(&device).map_or("-".to_owned(), |m| format!("{m:.1}"));
    println!("{:.3} {peak:.1} {before:.1} {:.3} {device_mib}", secs * 1e3, head_secs * 1e3);
    Ok(())
}

/// What one row measured.
struct RowMeasurement {
    ms: f64,
    peak_mib: f64,
    before_mib: f64,
    head_ms: f64,
    device_mib: Option<f64>,
}

/// Runs one row in a subprocess.
fn subprocess_row(
    mode: RelationMode,
    n: usize,
    args: &CrowdArgs,
) -> anyhow::Result<RowMeasurement> {
    let exe = std::env::current_exe()?;
    let out = std::process::Command::new(exe)
        .args(["crowd", "--row", &format!("{mode}:{n}")])
        .args(["--iters", &args.iters.to_string(), "--device", args.device.as_str()])
        .args(["--float", args.float.as_str()])
        .output()?;
    if !out.status.success() {
        anyhow::bail!("{mode} N = {n}: {}", String::from_utf8_lossy(&out.stderr).trim());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let fields: Vec<&str> = text.split_whitespace().collect();
    let num = |t: &str| t.parse::<f64>().ok();
    match fields[..] {
        [ms, peak, before, head, device] => Ok(RowMeasurement {
            ms: num(ms).context("ms")?,
            peak_mib: num(peak).context("peak")?,
            before_mib: num(before).context("before")?,
            head_ms: num(head).context("head")?,
            device_mib: num(device),
        }),
        _ => anyhow::bail!("{mode} N = {n}: unexpected output {text:?}"),
    }
}

pub fn run(args: &CrowdArgs) -> anyhow::Result<()> {
    if let Some(spec) = &args.row {
        return run_row(spec, args.iters, args.device, args.float);
    }
    println!(
        "one relational pass (relation head + SMPL decode, surrogate body model, random \
         weights, features given, no Gumbel noise) on {}, {} timed passes after 1 warm-up, \
         each row in its own process; memory = peak resident set of that process (and its \
         increase over the level before the first pass; on a GPU, `device` is what its \
         allocator holds); CPU GEMM kernels {}",
        match args.float {
            FloatPrecision::F32 => args.device.resolved().as_str().to_owned(),
            float => format!("{} in {float}", args.device.resolved()),
        },
        args.iters,
        grouprec_device::cpu_gemm_kernels()
    );
    println!();
    println!(
        "| N | neighbourhoods ms (head only) | people / s | peak MiB (+pass) | chunks of 8 ms \
         (head only) | people / s | peak MiB (+pass) |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &args.sizes {
        let mut cells = vec![n.to_string()];
        for mode in [RelationMode::Neighbourhoods, RelationMode::Chunks] {
            match subprocess_row(mode, n, args) {
                Ok(m) => {
                    cells.push(format!("{:.1} ({:.1})", m.ms, m.head_ms));
                    cells.push(format!("{:.0}", n as f64 / (m.ms / 1e3)));
                    let device = m.device_mib.map_or(String::new(), |d| format!(", device {d:.0}"));
                    cells.push(format!(
                        "{:.0} (+{:.0}){device}",
                        m.peak_mib,
                        m.peak_mib - m.before_mib
                    ));
                }
                Err(e) => {
                    cells.push(format!("failed: {e}"));
                    cells.push(String::new());
                    cells.push(String::new());
                }
            }
        }
        println!("| {} |", cells.join(" | "));
    }
    Ok(())
}
