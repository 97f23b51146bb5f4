//! What can go wrong while evaluating.

use std::path::PathBuf;

/// Errors of the protocols, the runner and the report writer. Bad inputs are errors naming
/// the frame (or the key), never panics.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// An invalid protocol or a protocol section with an unknown key or preset.
    #[error("protocol: {0}")]
    Protocol(String),
    /// A frame whose predictions or ground truth do not fit the protocol.
    #[error("{frame}: {reason}")]
    Input {
        /// `dataset/sequence/frame`.
        frame: String,
        /// What is wrong.
        reason: String,
    },
    /// The model failed on a batch, or its output does not fit the batch.
    #[error("model: {0}")]
    Model(String),
    /// A batch could not be built.
    #[error(transparent)]
    Data(#[from] grouprec_data::DataError),
    /// A report file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The report could not be serialised.
    #[error("report: {0}")]
    Json(#[from] serde_json::Error),
    /// An evaluation config that cannot be read or is invalid (the message names the file).
    #[error("{0}")]
    Config(String),
    /// The body model could not be read (the source names the file).
    #[error("body model: {0}")]
    BodyModel(#[from] grouprec_smpl::SmplError),
    /// A weights path that is not a file (nor a checkpoint directory holding one).
    #[error("weights {}: no such file", path.display())]
    NoWeights {
        /// The file looked for.
        path: PathBuf,
    },
    /// The weights do not import (the source names the file).
    #[error("weights: {0}")]
    Weights(#[source] grouprec_model::WeightsError),
    /// Weights of a model with a backbone that fit neither the full model nor its head.
    #[error("neither the full {model} model ({full}) nor its head: {source}")]
    NeitherFullNorHead {
        /// The architecture.
        model: grouprec_model::ModelKind,
        /// Why the full import failed.
        full: String,
        /// Why the head import failed (naming the file).
        source: grouprec_model::WeightsError,
    },
    /// Finding or reconstructing the people of an image failed (`[detector]`; the source
    /// names the image or the detector file).
    #[error(transparent)]
    Infer(#[from] grouprec_infer::InferError),
    /// A synthetic split could not be generated.
    #[error("synthetic split: {0}")]
    Synthetic(String),
}

impl EvalError {
    /// A model error from anything displayable (e.g. `grouprec_model::ConfigError`).
    pub fn model(e: impl std::fmt::Display) -> Self {
        Self::Model(e.to_string())
    }
}
