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
}

impl EvalError {
    /// A model error from anything displayable (e.g. `grouprec_model::ConfigError`).
    pub fn model(e: impl std::fmt::Display) -> Self {
        Self::Model(e.to_string())
    }
}
