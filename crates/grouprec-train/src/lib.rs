//! Training — config files, the epoch loop, checkpoints, logs and plots, schedule, optimizer step, host RNG, synthetic crowds — owning every source of randomness so runs are reproducible and resumable.
//!
//! - [`config`]: the strict TOML schema of a training run and the command-line overrides.
//! - [`trainer`]: [`Trainer`] — epochs of shuffled batches → model → losses → AdamW under the
//!   schedule, validation, atomic checkpoints, NaN stop, bit-for-bit resume.
//! - [`step`]: the losses' input from a prediction, and the validation metrics.
//! - [`checkpoint`]: the checkpoint directory layout, written atomically.
//! - [`features`]: a backbone as the feature cache's extractor (`grouprec data cache-features`).
//! - [`log`]: per-step / per-epoch JSONL and the progress display.
//! - [`plot`]: the loss-curve PNG (bundled font).
//! - [`probe`]: ridge read-outs of the synthetic features (own, and with the group mates), the
//!   floor a trained model is measured against.
//! - [`schedule`]: the official `CyclicLRWithRestarts` (cosine SGDR with per-batch weight-decay
//!   rescaling), serialisable.
//! - [`adamw`]: the project's AdamW step with per-step lr and weight decay, optional gradient
//!   clipping, host snapshots of its moments.
//! - [`rng`]: the serialisable host RNG (xoshiro256**) every random draw comes from.
//! - [`eval_split`]: the synthetic crowds as an evaluation split ([`SyntheticEvalSplit`]).
//! - [`annotate`]: pseudo ground truth by per-image fine-tuning (paper §4, CrowdRec's recipe);
//!   [`annotate_images`]: `grouprec annotate` over photos and their keypoints, resumable, with
//!   [`review`] sheets; [`annotate_eval`]: its measured effect on synthetic crowds.
//! - [`rendered`]: the synthetic crowds drawn as photos with official-layout ground truth
//!   (`[data] source = "rendered"`, `grouprec data render`).
//! - [`synthetic`]: seeded synthetic crowds (groups sharing pose and yaw on a ground plane) as
//!   official-format group samples.
#![warn(missing_docs)]

pub mod adamw;
pub mod annotate;
pub mod annotate_eval;
pub mod annotate_images;
pub mod baseline;
pub mod checkpoint;
pub mod config;
pub mod eval_split;
pub mod features;
pub mod log;
pub mod plot;
pub mod probe;
pub mod rendered;
pub mod review;
pub mod rng;
pub mod scenes;
pub mod schedule;
pub mod step;
pub mod synthetic;
pub mod trainer;

#[cfg(test)]
mod e2e_tests;

use std::path::PathBuf;

pub use adamw::{AdamW, AdamWConfig, AdamWError, AdamWSnapshot, StepReport};
pub use config::{ConfigError, Overrides, TrainConfig};
pub use eval_split::SyntheticEvalSplit;
pub use rng::{HostRng, HostRngState};
pub use schedule::{CyclicLrWithRestarts, ScheduleConfig, ScheduleError, StepParams};
pub use synthetic::{
    CrowdGenerator, PersonOrder, SyntheticConfig, SyntheticError, SyntheticPerson, SyntheticScene,
};
pub use trainer::{FitReport, TrainData, Trainer};

/// Everything that can stop a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Samples or batches.
    #[error(transparent)]
    Data(#[from] grouprec_data::DataError),
    /// The model's input.
    #[error("model: {0}")]
    Model(#[from] grouprec_model::ConfigError),
    /// The model's configuration.
    #[error("model config: {0}")]
    ModelConfig(#[from] grouprec_model::ModelConfigError),
    /// Weight files.
    #[error(transparent)]
    Weights(#[from] grouprec_model::WeightsError),
    /// Optimizer state.
    #[error(transparent)]
    Optimizer(#[from] AdamWError),
    /// The schedule.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// The synthetic generator.
    #[error(transparent)]
    Synthetic(#[from] SyntheticError),
    /// The body model.
    #[error(transparent)]
    Smpl(#[from] grouprec_smpl::SmplError),
    /// A file operation.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// An input or output file of a run that is not what it should be (a rejection file, a
    /// run record of another run, a keypoint file that names none of the images).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint, log or plot that cannot be written or read.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A NaN or infinity in the loss or the gradients: training stopped before the update,
    /// and the checkpoints on disk are the last good state.
    #[error(
        "non-finite training value at epoch {} (step {step}): {what}; stopped before the update. {}",
        epoch + 1,
        match last_good {
            Some(p) => format!("Last good checkpoint: {}", p.display()),
            None => "No checkpoint was written yet.".to_owned(),
        }
    )]
    NonFinite {
        /// Epoch index.
        epoch: usize,
        /// Global step.
        step: u64,
        /// Which value.
        what: String,
        /// The newest checkpoint on disk.
        last_good: Option<PathBuf>,
    },
}
