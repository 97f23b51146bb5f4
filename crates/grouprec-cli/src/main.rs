//! `grouprec`: the command-line front end — the only crate that parses arguments or picks a
//! backend.

mod bench;
mod bench_infer;
mod bench_train;
mod data_cmd;
mod detect_cmd;
mod error_line;
mod eval_cmd;
mod guards;
mod infer_cmd;
mod layout;
mod model_cmd;
mod output;
mod progress;
mod smpl_cmd;
mod train_cmd;

#[cfg(test)]
mod cli_tests;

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
#[command(
    name = "grouprec",
    version,
    about,
    long_about = None,
    after_help = "One vocabulary: --output is where a command writes (default under output/), \
        --body-model a body-model file (SMPL .pkl / .npz / .safetensors; default: the \
        licence-free surrogate), --arch a GroupRec architecture, --config a TOML config.\n\n\
        Examples:\n  \
        grouprec train --config configs/demo.toml\n  \
        grouprec eval --config configs/eval/demo.toml --weights output/demo/checkpoints/best\n  \
        grouprec infer photos/ --weights relation_common_group8.pkl --boxes detections.json"
)]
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
    #[command(after_help = "Examples:\n  \
        grouprec parity\n  \
        grouprec parity --reference tests/fixtures/reference --device ndarray")]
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
    /// Read official weights strictly and write burn's native record (.bpk; a YOLOX detector:
    /// official-key .safetensors).
    #[command(after_help = "Examples:\n  \
        grouprec import-weights relation_head_checkpoint.pkl --output output/weights/head.bpk\n  \
        grouprec import-weights relation_joint.pkl --arch relation_joint\n  \
        grouprec import-weights bytetrack_x_mot17.pth.tar --arch yolox_x --output output/weights/yolox_x.safetensors")]
    ImportWeights(model_cmd::WeightsArgs),
    /// Write safetensors with the official key names and PyTorch layouts (atomically) from a
    /// .bpk or an official file.
    #[command(after_help = "Examples:\n  \
        grouprec export-weights output/weights/head.bpk --output output/weights/head.safetensors\n  \
        grouprec export-weights output/weights/relation_joint.bpk --arch relation_joint")]
    ExportWeights(model_cmd::WeightsArgs),
    /// Train a model from a config file (`configs/demo.toml` trains on synthetic crowds).
    #[command(after_help = "Examples:\n  \
        grouprec train --config configs/demo.toml\n  \
        grouprec train --config configs/demo.toml --output output/demo-b --epochs 5 --seed 1\n  \
        grouprec train --config configs/demo.toml --resume output/demo")]
    Train(train_cmd::TrainArgs),
    /// Evaluate a model on a dataset split and write JSON + Markdown reports.
    #[command(after_help = "Examples:\n  \
        grouprec eval --config configs/eval/demo.toml --weights output/demo/checkpoints/best\n  \
        grouprec eval --config configs/eval/panoptic.toml --weights relation_head_checkpoint.pkl --output output/eval/panoptic")]
    Eval(eval_cmd::EvalArgs),
    /// Reconstruct the people of photos: JSON, smplx npz, OBJ + GLB meshes, overlay and
    /// side-view pictures per image.
    Infer(Box<infer_cmd::InferArgs>),
    /// Dataset tools: statistics of the configured datasets, the backbone feature cache.
    Data {
        #[command(subcommand)]
        command: data_cmd::DataCommand,
    },
    /// Former spelling of `grouprec data cache-features` (kept for one release).
    #[command(hide = true)]
    CacheFeatures(data_cmd::CacheFeaturesArgs),
}

fn main() -> ExitCode {
    quiet_on_closed_stdout();
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", error_line::one_line(&err));
            ExitCode::FAILURE
        }
    }
}

/// `grouprec model info | head` closes stdout early; `println!` then panics with "failed
/// printing to stdout: Broken pipe". A reader that stops reading is not an error of ours: exit
/// quietly (status 0, as a SIGPIPE-killed Unix tool would be silent) instead of a panic trace.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.contains("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info);
    }));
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
        Command::ImportWeights(a) => {
            let out = a.output_path(model_cmd::WeightsCommand::Import);
            match a.arch.arch {
                model_cmd::WeightsModel::Yolox(size) => {
                    detect_cmd::import_detector(&a.input, &a.layout, &out, size)
                        .map(|()| ExitCode::SUCCESS)
                }
                model_cmd::WeightsModel::GroupRec(_) => {
                    model_cmd::import_weights(&a.layout.spec(&a.input), &out, &a.arch)
                        .map(|_| ExitCode::SUCCESS)
                }
            }
        }
        Command::ExportWeights(a) => {
            let out = a.output_path(model_cmd::WeightsCommand::Export);
            match a.arch.arch {
                model_cmd::WeightsModel::Yolox(size) => {
                    detect_cmd::import_detector(&a.input, &a.layout, &out, size)
                        .map(|()| ExitCode::SUCCESS)
                }
                model_cmd::WeightsModel::GroupRec(_) => {
                    model_cmd::export_weights(&a.layout.spec(&a.input), &out, &a.arch)
                        .map(|_| ExitCode::SUCCESS)
                }
            }
        }
        Command::Train(a) => train_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Eval(a) => eval_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Infer(a) => infer_cmd::run(&a),
        Command::Data { command } => data_cmd::run(command).map(|()| ExitCode::SUCCESS),
        Command::CacheFeatures(a) => {
            eprintln!("note: `grouprec cache-features` is now `grouprec data cache-features`");
            data_cmd::cache_features(&a).map(|()| ExitCode::SUCCESS)
        }
    }
}
