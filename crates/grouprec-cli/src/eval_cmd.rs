//! `grouprec eval`: run a model over a dataset split and write the paper-layout report.

use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Evaluation config (`configs/eval/<dataset>.toml`).
    #[arg(long)]
    pub config: PathBuf,
    /// Weights: an official checkpoint, a safetensors export or a training checkpoint.
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("`eval` ({}) is being implemented", args.config.display())
}
