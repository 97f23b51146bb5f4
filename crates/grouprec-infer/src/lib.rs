//! Photos in, people out: boxes → crops → the GroupRec model → per-person results and their exports (JSON schema, npz, meshes, pictures); [`Pipeline`] runs the whole of it, files included, for `grouprec infer` and library users alike — no argument parsing.
//!
//! | official demo (`demo.py`, `demo_data.py`, `save_demo_results`) | here |
//! |---|---|
//! | per-box centre / scale and crop | [`reconstruct::Reconstructor`] (CLIFF or SPIN crop by backbone, `grouprec-data`) |
//! | 8 people per sample in detection order | [`reconstruct::Reconstructor::reconstruct`] |
//! | fixed JTA camera | [`camera::CameraChoice::Jta`]; the default is CLIFF's image diagonal |
//! | OBJ per person, overlay render | [`scene`] (through `grouprec-render`) |
//! | `demo.py` as a whole (detector, model, outputs per image) | [`Pipeline`] |
//! | (not in the official code) frames of a clip, ByteTrack ids, smoothed tracks | [`clip`], [`Pipeline::run_clip`] |
#![warn(missing_docs)]

pub mod camera;
pub mod clip;
pub mod export;
pub mod finder;
pub mod pipeline;
pub mod reconstruct;
pub mod scene;
pub mod schema;
pub mod video;

pub use camera::{CameraChoice, ImageCamera, intrinsics_from_file, intrinsics_from_json};
pub use clip::{ClipOptions, ClipSummary, ClipTracker, Smoothing, TrackSequence};
pub use finder::{BoxFinder, BoxSource, FoundBoxes};
pub use grouprec_geometry::Intrinsics;
pub use pipeline::{
    ImageList, ImageOutput, InferSummary, ModelWeights, Pipeline, PipelineOptions, list_images,
};
pub use reconstruct::{
    ImageJob, Person, PersonBox, Progress, Reconstruction, Reconstructor, StageSeconds, joint_names,
};
pub use schema::{ImageResult, SCHEMA_VERSION};

use std::path::PathBuf;

/// Why a run or an image could not be reconstructed. Every variant names its file once:
/// those of one image name the image (decoding errors through `grouprec-image`, the others
/// through [`InferError::InImage`]).
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// The camera choice is invalid.
    #[error("camera: {0}")]
    Camera(String),
    /// The model cannot run on this input.
    #[error("model: {0}")]
    Model(String),
    /// An output could not be encoded.
    #[error("encoding: {0}")]
    Encode(String),
    /// Options that cannot work together (an architecture without a backbone, a body model
    /// without the regressor the model needs).
    #[error("{0}")]
    Options(String),
    /// A weights path that is not a file (nor a checkpoint directory holding one).
    #[error("weights {}: no such file", path.display())]
    NoWeights {
        /// The file looked for.
        path: PathBuf,
    },
    /// The weights do not import into the architecture (the source names the file).
    #[error("weights for {arch}: {source}")]
    Weights {
        /// The architecture.
        arch: grouprec_model::ModelKind,
        /// Why, naming the file.
        source: grouprec_model::WeightsError,
    },
    /// The detector could not be read or run (the source names the file).
    #[error("detector: {0}")]
    Detector(#[from] grouprec_detect::DetectError),
    /// The body model could not be read (the source names the file).
    #[error("body model: {0}")]
    BodyModel(#[from] grouprec_smpl::SmplError),
    /// A photo could not be read or decoded (the source names it).
    #[error(transparent)]
    Image(#[from] grouprec_image::Error),
    /// A video that cannot be decoded or encoded (no FFmpeg on the `PATH`, FFmpeg's error).
    #[error("video {}: {reason}", path.display())]
    Video {
        /// The video file.
        path: PathBuf,
        /// What is wrong, and the fix where there is one.
        reason: String,
    },
    /// An intrinsics file that cannot be read or is not intrinsics.
    #[error("intrinsics {}: {reason}", path.display())]
    Intrinsics {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A file or folder could not be listed, created or written.
    #[error("{what} {}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// `listing`, `creating`, `writing`, `reading`.
        what: &'static str,
        /// Underlying error.
        source: std::io::Error,
    },
    /// One image's failure that its cause does not name the image in.
    #[error("{}: {source}", path.display())]
    InImage {
        /// The photo.
        path: PathBuf,
        /// What went wrong.
        source: Box<InferError>,
    },
}

impl InferError {
    /// An IO error on `path` while `what`-ing it.
    pub fn io(path: &std::path::Path, what: &'static str, source: std::io::Error) -> Self {
        Self::Io { path: path.to_owned(), what, source }
    }
}

#[cfg(test)]
mod clip_tests;
#[cfg(test)]
mod pipeline_tests;
#[cfg(test)]
mod tests;
