//! `grouprec-bench`: the project's benchmark harness — it measures and prints tables, never
//! asserts — kept apart so the user binary carries no benchmark or PyTorch code
//! (`cargo run --release -p grouprec-bench -- all --torch`).
//!
//! - `all`: every CPU workload in one table, each row and side in its own process, beside the
//!   PyTorch reference scripts of `scripts/torch_reference/` (`--torch`) — backbones, YOLOX,
//!   head training step, SMPL, relation head, crops, the renderer's pictures and the GLB.
//! - `crowd`: one relational pass over a crowd of N people, whole-crowd neighbourhoods against
//!   the official chunks of 8.
//! - `infer`: the inference path stage by stage on a 1920×1080 photo (any YOLOX size);
//!   `--tiles`: the large-image path on generated 8,000 × 6,000 and gigapixel crowd photos.
//! - `kernels`: the host convolution kernels against burn's, layer by layer.
//! - `track`: ByteTrack and the One-Euro smoothing on synthetic clips with known truth.
//! - `parity`, `devices`: the same as `grouprec parity` / `grouprec devices`, so that the GPU
//!   check's bundle (`scripts/gpu-bundle.sh`, docs/gpu.md) carries one binary, not two — each
//!   is ≈ 100 MB with the GPU backends, and the bundle must fit in 64 MiB with the fixtures.

mod all;
mod annotate;
mod common;
mod crowd;
mod flops;
mod infer;
mod kernels;
mod render;
mod tiles;
mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// The benchmarks allocate and free multi-megabyte buffers at every step, as the user binary
/// does; they time what it runs, so they allocate through the same allocator.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// GroupRec in Rust: throughput tables measured on this machine.
#[derive(Debug, Parser)]
#[command(name = "grouprec-bench", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Every CPU workload of the performance table in one table: throughput, the PyTorch side
    /// with `--torch` and the ratio, GFLOP/s against the FP32 peak, peak memory; every row and
    /// side in its own process.
    #[command(after_help = "Examples:\n  \
        grouprec-bench all --torch\n  \
        grouprec-bench all --torch --rows smpl,head --iters 5\n  \
        grouprec-bench all --rows crops,crops-parallel,overlay,glb --device ndarray")]
    All(all::AllArgs),
    /// One relational pass over a crowd of N people (head + SMPL decode, features given):
    /// time and peak memory of the whole-crowd neighbourhood mode and of the official chunks
    /// of 8, per N, each row in its own process.
    #[command(after_help = "Examples:\n  \
        grouprec-bench crowd\n  \
        grouprec-bench crowd --sizes 8,1000 --iters 5")]
    Crowd(crowd::CrowdArgs),
    /// The inference path stage by stage on a 1920×1080 photo: detector (letterbox, network,
    /// NMS), crops, backbone, head + SMPL, output files; images / s.
    #[command(after_help = "Examples:\n  \
        grouprec-bench infer\n  \
        grouprec-bench infer --sizes 800x1440 --iters 3\n  \
        grouprec-bench infer --yolox s --sizes 384x640 --detector-only\n  \
        grouprec-bench infer --tiles --tile-images 8000x6000 --tile-people 1000")]
    Infer(infer::InferBenchArgs),
    /// ByteTrack and the One-Euro smoothing of `infer --track` on synthetic clips whose truth
    /// is known: MOTA / IDF1 / ID switches, MPJPE and acceleration error with and without
    /// smoothing, the tracker's time per frame.
    #[command(after_help = "Examples:\n  \
        grouprec-bench track\n  \
        grouprec-bench track --people 30 --clips 3 --pose-noise 0.1")]
    Track(track::TrackArgs),
    /// Pseudo ground truth by per-image fine-tuning (CrowdRec's recipe) on the synthetic test
    /// split, whose 3D truth is known: the network alone, annotation without and with the crowd
    /// term; MPJPE / PA-MPJPE / PVE, PCOD, reprojection error, time per image.
    #[command(after_help = "Examples:\n  \
        grouprec-bench annotate --weights output/demo\n  \
        grouprec-bench annotate --weights output/demo --images 10 --first-iterations 100 --later-iterations 50")]
    Annotate(annotate::AnnotateArgs),
    /// The host convolution kernels (Winograd, im2col + GEMM, fused conv + BN + activation)
    /// against burn's operations, per layer of HRNet-W48, ResNet-50 and YOLOX-X.
    #[command(after_help = "Examples:\n  \
        grouprec-bench kernels\n  \
        grouprec-bench kernels HRNet 'YOLOX stem'")]
    Kernels(kernels::KernelsArgs),
    /// The golden comparisons of `grouprec parity` (every golden, or `--only`), on any device
    /// and precision; exit status 1 when a row fails.
    #[command(after_help = "Examples:\n  \
        grouprec-bench parity --device wgpu\n  \
        grouprec-bench parity --device wgpu --float f16 --only smpl_golden")]
    Parity {
        /// Directory holding `*_golden.safetensors` (and the body-model files they need).
        #[arg(long, default_value_os_t = grouprec_parity::reference_dir())]
        reference: std::path::PathBuf,
        /// Device to compute on (cpu, ndarray, flex, wgpu, cuda).
        #[arg(long, default_value = "cpu")]
        device: grouprec_device::DeviceName,
        /// Float type to compute in (f32; f16 / bf16 with every tolerance at least 40 unit
        /// roundoffs of the type).
        #[arg(long, default_value = "f32")]
        float: grouprec_device::FloatPrecision,
        /// Only these goldens (file stems, comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
    /// Which device names compute on this machine, and why not (`grouprec devices`).
    Devices {
        /// Probe in this float type.
        #[arg(long, default_value = "f32")]
        float: grouprec_device::FloatPrecision,
    },
}

/// `parity`: prints the run; `Ok(false)` when a row fails.
fn parity(
    reference: &std::path::Path,
    device: grouprec_device::DeviceName,
    options: &grouprec_parity::RunOptions,
) -> anyhow::Result<bool> {
    let run = grouprec_parity::run_named(reference, device, options)?;
    println!("{}\n{}", run.heading, run.report);
    Ok(run.report.all_pass())
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::All(args) => all::run(&args),
        Command::Crowd(args) => crowd::run(&args),
        Command::Infer(args) => infer::run(&args),
        Command::Kernels(args) => kernels::run(&args),
        Command::Track(args) => track::run(&args),
        Command::Annotate(args) => annotate::run(&args),
        Command::Parity { reference, device, float, only } => {
            let options = grouprec_parity::RunOptions { precision: float, only };
            match parity(&reference, device, &options) {
                Ok(true) => Ok(()),
                Ok(false) => return ExitCode::FAILURE,
                Err(e) => Err(e),
            }
        }
        Command::Devices { float } => {
            print!("{}", grouprec_device::availability(float));
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
