//! `grouprec`: the command-line front end — the only crate that parses arguments or picks a
//! backend.

mod bench;
mod bench_infer;
mod bench_train;
mod data_cmd;
mod detect_cmd;
mod eval_cmd;
mod infer_cmd;
mod model_cmd;
mod progress;
mod smpl_cmd;
mod train_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

/// Tensor ops allocate and free multi-megabyte buffers at every step; the system allocator
/// hands each back to the kernel and re-faults it in (≈40% of a SMPL forward in `perf`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use clap::{Parser, Subcommand};
use grouprec_device::DeviceName;

/// GroupRec in Rust: reconstruct groups of people in 3D with hypergraph relational reasoning.
#[derive(Debug, Parser)]
#[command(name = "grouprec", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Body-model files: convert, inspect, export meshes.
    Smpl {
        #[command(subcommand)]
        command: smpl_cmd::SmplCommand,
    },
    /// Compare against the golden outputs of the official PyTorch code.
    Parity {
        /// Directory holding `*_golden.safetensors` (and the body-model files they need).
        #[arg(long, default_value_os_t = grouprec_parity::reference_dir())]
        reference: PathBuf,
        /// Device to compute on (cpu, ndarray, flex, wgpu).
        #[arg(long, default_value = "cpu")]
        device: DeviceName,
    },
    /// Benchmarks, printed as tables.
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
    /// Model architectures: parameter counts of the presets.
    Model {
        #[command(subcommand)]
        command: model_cmd::ModelCommand,
    },
    /// Read official weights strictly and write burn's native record (.bpk).
    ImportWeights(model_cmd::WeightsArgs),
    /// Write safetensors with the official key names and PyTorch layouts (atomically) from a
    /// .bpk or an official file.
    ExportWeights(model_cmd::WeightsArgs),
    /// Train a model from a config file (`configs/demo.toml` trains on synthetic crowds).
    Train(train_cmd::TrainArgs),
    /// Evaluate a model on a dataset split and write JSON + Markdown reports.
    Eval(eval_cmd::EvalArgs),
    /// Reconstruct the people of photos: JSON, smplx npz, OBJ + GLB meshes, overlay and
    /// side-view pictures per image.
    Infer(infer_cmd::InferArgs),
    /// Dataset tools: statistics of the configured datasets.
    Data {
        #[command(subcommand)]
        command: data_cmd::DataCommand,
    },
    /// Run a backbone over every person crop of a dataset and write sharded feature files.
    CacheFeatures(data_cmd::CacheFeaturesArgs),
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Smpl { command } => smpl_cmd::run(command).map(|()| ExitCode::SUCCESS),
        Command::Parity { reference, device } => {
            let dev = grouprec_device::device(device)?;
            let report = grouprec_parity::run(&reference, &dev)
                .with_context(|| format!("parity against {}", reference.display()))?;
            println!("parity against {} on {device}", reference.display());
            println!("{report}");
            Ok(if report.all_pass() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Command::Bench { command } => bench::run(command).map(|()| ExitCode::SUCCESS),
        Command::Model { command } => model_cmd::run(command).map(|()| ExitCode::SUCCESS),
        // A detector file takes the same path either way: strict import, official keys out.
        Command::ImportWeights(a) => match a.arch.model {
            model_cmd::WeightsModel::Yolox(size) => {
                detect_cmd::import_detector(&a.input, &a.out, size).map(|()| ExitCode::SUCCESS)
            }
            model_cmd::WeightsModel::GroupRec(_) => {
                model_cmd::import_weights(&a.input, &a.out, &a.arch).map(|_| ExitCode::SUCCESS)
            }
        },
        Command::ExportWeights(a) => match a.arch.model {
            model_cmd::WeightsModel::Yolox(size) => {
                detect_cmd::import_detector(&a.input, &a.out, size).map(|()| ExitCode::SUCCESS)
            }
            model_cmd::WeightsModel::GroupRec(_) => {
                model_cmd::export_weights(&a.input, &a.out, &a.arch).map(|_| ExitCode::SUCCESS)
            }
        },
        Command::Train(a) => train_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Eval(a) => eval_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Infer(a) => infer_cmd::run(&a),
        Command::Data { command } => data_cmd::run(command).map(|()| ExitCode::SUCCESS),
        Command::CacheFeatures(a) => data_cmd::cache_features(&a).map(|()| ExitCode::SUCCESS),
    }
}
