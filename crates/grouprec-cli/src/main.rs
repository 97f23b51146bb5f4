//! `grouprec`: the command-line front end — the only crate that parses arguments or picks a
//! backend.

mod annotate_cmd;
mod args;
mod data_cmd;
mod error_line;
mod eval_cmd;
mod guards;
mod infer_cmd;
mod model_cmd;
mod output;
mod progress;
mod smpl_cmd;
mod train_cmd;
mod weights_cmd;

#[cfg(test)]
mod cli_tests;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

/// Tensor ops allocate and free multi-megabyte buffers at every step; the system allocator
/// hands each back to the kernel and re-faults it in (≈40% of a SMPL forward in `perf`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use clap::{CommandFactory, Parser, Subcommand};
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
    /// Pseudo ground truth for photos of crowds: the network fine-tuned onto each image's 2D
    /// keypoints, as the paper does, written as the official annotation pkl with review sheets.
    Annotate(Box<annotate_cmd::AnnotateArgs>),
    /// Weight files of GroupRec models and YOLOX detectors: convert (burnpack ↔ official-key
    /// safetensors, from any checkpoint layout), inspect.
    Weights {
        #[command(subcommand)]
        command: weights_cmd::WeightsCommand,
    },
    /// Body-model files: convert, inspect, export meshes.
    Smpl {
        #[command(subcommand)]
        command: smpl_cmd::SmplCommand,
    },
    /// Model architectures: parameter counts of the presets.
    Model {
        #[command(subcommand)]
        command: model_cmd::ModelCommand,
    },
    /// Dataset tools: statistics of the configured datasets, the backbone feature cache.
    Data {
        #[command(subcommand)]
        command: data_cmd::DataCommand,
    },
    /// The devices this binary can compute on (cpu, ndarray, flex, wgpu, cuda): each name, and
    /// whether it runs on this machine or why not.
    #[command(after_help = "Examples:\n  \
        grouprec devices\n  \
        grouprec devices --float f16")]
    Devices {
        /// Probe in this float type (f32; f16 / bf16: whether the backend and adapter support it).
        #[arg(long, default_value = "f32")]
        float: grouprec_device::FloatPrecision,
    },
    /// Compare against the golden outputs of the official PyTorch code.
    #[command(
        hide = true,
        after_help = "Examples:\n  \
        grouprec parity\n  \
        grouprec parity --reference tests/fixtures/reference --device ndarray\n  \
        grouprec parity --device wgpu --float f16"
    )]
    Parity {
        /// Directory holding `*_golden.safetensors` (and the body-model files they need).
        #[arg(long, default_value_os_t = grouprec_parity::reference_dir())]
        reference: PathBuf,
        /// Device to compute on (cpu, ndarray, flex, wgpu, cuda).
        #[arg(long, default_value = "cpu")]
        device: DeviceName,
        /// Float type to compute in: f32 (the goldens'), or f16 / bf16 where the device supports
        /// them, each row then held to at least 40 unit roundoffs of that type.
        #[arg(long, default_value = "f32")]
        float: grouprec_device::FloatPrecision,
        /// Only these goldens (file stems, comma-separated, e.g. `smpl_golden,yolox_golden`).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
}

/// Subcommands for the project's developers (checks against the reference implementation),
/// listed apart from the user commands in `grouprec --help`; each is hidden from the main list.
const DEVELOPER_TOOLS: [&str; 1] = ["parity"];

/// The command line with the developer tools under their own heading.
fn command() -> clap::Command {
    let cmd = Cli::command();
    let width = cmd
        .get_subcommands()
        .map(|c| c.get_name().len())
        .chain(std::iter::once("help".len()))
        .max()
        .unwrap_or(0);
    let tools: Vec<String> = cmd
        .get_subcommands()
        .filter(|c| DEVELOPER_TOOLS.contains(&c.get_name()))
        .map(|c| {
            let about = c.get_about().map(ToString::to_string).unwrap_or_default();
            format!("  {:<width$}  {about}", c.get_name())
        })
        .collect();
    let template = format!(
        "{{before-help}}{{about-with-newline}}\n{{usage-heading}} {{usage}}\n\nCommands:\n\
         {{subcommands}}\n\nDeveloper tools:\n{}\n\nOptions:\n{{options}}{{after-help}}",
        tools.join("\n")
    );
    cmd.help_template(template)
}

fn main() -> ExitCode {
    quiet_on_closed_stdout();
    let cli = command()
        .try_get_matches()
        .and_then(|m| <Cli as clap::FromArgMatches>::from_arg_matches(&m))
        .unwrap_or_else(|e| e.exit());
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", error_line::one_line(err.as_ref()));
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
        Command::Train(a) => train_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Eval(a) => eval_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Infer(a) => infer_cmd::run(&a),
        Command::Annotate(a) => annotate_cmd::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Weights { command } => weights_cmd::run(&command).map(|()| ExitCode::SUCCESS),
        Command::Devices { float } => {
            print!("{}", grouprec_device::availability(float));
            Ok(ExitCode::SUCCESS)
        }
        Command::Smpl { command } => smpl_cmd::run(command).map(|()| ExitCode::SUCCESS),
        Command::Model { command } => model_cmd::run(command).map(|()| ExitCode::SUCCESS),
        Command::Data { command } => data_cmd::run(command).map(|()| ExitCode::SUCCESS),
        Command::Parity { reference, device, float, only } => {
            let options = grouprec_parity::RunOptions { precision: float, only };
            let run = grouprec_parity::run_named(&reference, device, &options)
                .with_context(|| format!("parity against {}", reference.display()))?;
            let report = run.report;
            println!("{}", run.heading);
            println!("{report}");
            Ok(if report.all_pass() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
    }
}
