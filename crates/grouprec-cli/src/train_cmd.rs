//! `grouprec train`: the config-driven training loop.

use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training config (TOML).
    #[arg(long)]
    pub config: PathBuf,
}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    anyhow::bail!("`train` ({}) is being implemented", args.config.display())
}
