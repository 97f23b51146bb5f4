//! Errors of body-model loading and conversion.

use std::path::PathBuf;

/// What can go wrong reading or converting a body-model file. Every variant names its source.
#[derive(Debug, thiserror::Error)]
pub enum SmplError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The pickle could not be decoded (truncated, forbidden global, …).
    #[error(transparent)]
    Pickle(#[from] grouprec_pickle::PickleError),
    /// A container (npz zip, npy header, safetensors) is malformed.
    #[error("{file}: {reason}")]
    Format {
        /// File concerned.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// A required field is absent.
    #[error("{file}: missing field `{field}`")]
    Missing {
        /// File concerned.
        file: String,
        /// Field name as stored in the file.
        field: String,
    },
    /// A field has the wrong shape.
    #[error("{file}: field `{field}` has shape {found}, expected {expected}")]
    Shape {
        /// File concerned.
        file: String,
        /// Field name.
        field: String,
        /// Expected shape.
        expected: String,
        /// Shape found.
        found: String,
    },
    /// A field has the right shape but invalid content (wrong type, bad tree, NaN).
    #[error("{file}: field `{field}` is invalid: {reason}")]
    Invalid {
        /// File concerned.
        file: String,
        /// Field name.
        field: String,
        /// Why it is rejected.
        reason: String,
    },
    /// Options that do not go together.
    #[error("{0}")]
    Options(String),
}
