//! Photos in, people out: boxes → crops → the GroupRec model → per-person results and their exports (JSON schema, npz, meshes, pictures) as in-memory values — no argument parsing, no file writes.
//!
//! | official demo (`demo.py`, `demo_data.py`, `save_demo_results`) | here |
//! |---|---|
//! | per-box centre / scale and crop | [`reconstruct::Reconstructor`] (CLIFF or SPIN crop by backbone, `grouprec-data`) |
//! | 8 people per sample in detection order | [`reconstruct::Reconstructor::reconstruct`] |
//! | fixed JTA camera | [`camera::CameraChoice::Jta`]; the default is CLIFF's image diagonal |
//! | OBJ per person, overlay render | [`scene`] (through `grouprec-render`) |
#![warn(missing_docs)]

pub mod camera;
pub mod export;
pub mod reconstruct;
pub mod scene;
pub mod schema;

pub use camera::{CameraChoice, ImageCamera, intrinsics_from_json};
pub use grouprec_geometry::Intrinsics;
pub use reconstruct::{ImageJob, Person, PersonBox, Reconstruction, Reconstructor, joint_names};
pub use schema::{ImageResult, SCHEMA_VERSION};

/// Why an image could not be reconstructed.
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
}

#[cfg(test)]
mod tests;
