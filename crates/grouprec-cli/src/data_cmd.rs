//! `grouprec data …` and `grouprec cache-features`: dataset statistics and the backbone
//! feature cache.

use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Per-dataset counts (frames, people, people-per-frame histogram) of a config's datasets.
    Stats {
        /// Training or evaluation config (TOML).
        #[arg(long)]
        config: PathBuf,
    },
}

#[derive(Debug, Args)]
pub struct CacheFeaturesArgs {
    /// Config naming the datasets, the backbone and the cache directory (TOML).
    #[arg(long)]
    pub config: PathBuf,
}

pub fn run(command: DataCommand) -> anyhow::Result<()> {
    match command {
        DataCommand::Stats { config } => {
            anyhow::bail!("`data stats` ({}) is being implemented", config.display())
        }
    }
}

pub fn cache_features(args: &CacheFeaturesArgs) -> anyhow::Result<()> {
    anyhow::bail!("`cache-features` ({}) is being implemented", args.config.display())
}
