//! The only crate that reads annotation files: readers, official ground truth and batching for
//! GroupRec (images and crops come from `grouprec-image`).
//!
//! Every reader turns its format into [`annotation::FrameAnnotation`]s (pixels for 2D, metres
//! in the camera frame for 3D) behind the [`annotation::Dataset`] trait; [`groups`] turns a
//! frame into official ground-truth [`sample::GroupSample`]s exactly as
//! `Relation_Feature_Data.create_data` does; [`loader`] shuffles, mixes, prefetches and
//! collates them into padded [`sample::Batch`]es.
//!
//! | official code / format | here |
//! |---|---|
//! | `data/datasets/<Name>/annot/{train,test}.pkl` | [`official::OfficialPkl`] |
//! | `Relation_Feature_Data.create_data` | [`groups::build_samples`] |
//! | `DataLoader(ConcatDataset, shuffle=True)` | [`loader::Loader`] |
//! | CMU Panoptic `hdPose3d_stage1_coco19` + calibration | [`panoptic::Panoptic`] |
//! | JTA `seq_*.json` / `.npy` | [`jta::Jta`] |
//! | GigaCrowd / LargeCrowd scene JSON + params | [`gigacrowd::GigaCrowd`] |
//! | COCO / CrowdPose keypoint JSON | [`coco::CocoKeypoints`] |
//! | COCO results (detections) JSON | [`detections::Detections`] |
//! | AlphaPose results / COCO keypoint JSON (annotation input) | [`keypoint_file::KeypointFile`] |
//! | writing `annot/*.pkl` | [`official::write`] |
//!
//! Modules:
//! - [`annotation`]: what every reader produces and the [`annotation::Dataset`] trait.
//! - [`sample`]: official per-person ground truth and the padded `(B, N)` batch.
//! - [`keypoint_file`]: 2D keypoints of photos (AlphaPose, COCO, CrowdPose) for annotation.
//! - [`joints`]: index maps from each dataset's skeleton to Halpe-26, LSP-14 and BEV-14.
//! - [`groups`]: frames → group samples (`create_data`).
//! - [`loader`]: seeded epochs, dataset mixing, multi-threaded prefetch, crops.
//! - [`memory`]: a dataset of frames held in memory.
//! - [`config`]: the `[data]` section of config files and [`config::open_dataset`].
//! - [`stats`]: per-dataset counts (`grouprec data stats`).
//! - [`features`]: the sharded safetensors backbone-feature cache and its reader.
//! - `fixtures` (feature `test-support`, and in this crate's tests): tiny files in each native
//!   format, for tests and examples.
#![warn(missing_docs)]

/// Implements [`annotation::Dataset`] for a reader that decodes every frame at construction
/// into the fields `name: String`, `split: Split` and `frames: Vec<FrameAnnotation>`.
macro_rules! frames_dataset {
    ($t:ty) => {
        impl $crate::annotation::Dataset for $t {
            fn name(&self) -> &str {
                &self.name
            }

            fn split(&self) -> $crate::annotation::Split {
                self.split
            }

            fn len(&self) -> usize {
                self.frames.len()
            }

            fn frame(
                &self,
                index: usize,
            ) -> Result<$crate::annotation::FrameAnnotation, $crate::DataError> {
                self.frames
                    .get(index)
                    .cloned()
                    .ok_or_else(|| $crate::frame_out_of_range(&self.name, index, self.frames.len()))
            }
        }
    };
}

pub mod annotation;
pub mod coco;
pub mod config;
pub mod detections;
pub mod features;
#[cfg(any(test, feature = "test-support"))]
pub mod fixtures;
pub mod gigacrowd;
pub mod groups;
pub mod joints;
pub mod jta;
pub mod keypoint_file;
pub mod loader;
pub mod memory;
pub mod official;
pub mod panoptic;
pub mod sample;
pub mod stats;
mod values;

use std::path::PathBuf;

/// What can go wrong while decoding inputs or cutting crops.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// An image that cannot be read or a crop that cannot be cut.
    #[error(transparent)]
    Image(#[from] grouprec_image::Error),
    /// Samples that cannot be collated into one batch.
    #[error("cannot batch: {0}")]
    Batch(String),
    /// A field of an annotation file that is missing or malformed.
    #[error("{file}: {record}: field `{field}`: {reason}")]
    Field {
        /// The file.
        file: PathBuf,
        /// Which record (sequence / frame / person, image id, row …).
        record: String,
        /// The field as the file spells it.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A JSON file that does not parse.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: serde_json::Error,
    },
    /// A pickle that does not decode (the pickle error names the file and the offset).
    #[error(transparent)]
    Pickle(#[from] grouprec_pickle::PickleError),
    /// A frame that cannot become group samples (missing ground truth for the chosen
    /// branch, wrong lengths).
    #[error("{dataset} {sequence} frame {frame} person {person}: {reason}")]
    Sample {
        /// Dataset name.
        dataset: String,
        /// Sequence.
        sequence: String,
        /// Frame id.
        frame: String,
        /// Person id.
        person: String,
        /// What is wrong.
        reason: String,
    },
    /// A configuration that cannot be used (unknown combination, missing weights, …).
    #[error("data config: {0}")]
    Config(String),
    /// Something the chosen format cannot provide (e.g. the hybrid H36M-17 Panoptic joints
    /// from the native files).
    #[error("{0}")]
    Unsupported(String),
    /// A feature-cache shard that cannot be written or read.
    #[error("{path}: feature cache: {reason}")]
    Cache {
        /// The shard file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

impl DataError {
    /// A [`DataError::Field`] error.
    pub fn field(
        file: &std::path::Path,
        record: impl std::fmt::Display,
        field: &str,
        reason: impl std::fmt::Display,
    ) -> Self {
        Self::Field {
            file: file.to_owned(),
            record: record.to_string(),
            field: field.to_owned(),
            reason: reason.to_string(),
        }
    }

    /// A [`DataError::Io`] error.
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_owned(), source }
    }
}

/// The error of [`annotation::Dataset::frame`] for an index past the end.
pub(crate) fn frame_out_of_range(name: &str, index: usize, frames: usize) -> DataError {
    DataError::Config(format!("{name}: frame {index} out of range ({frames} frames)"))
}
