//! A dataset held in memory: frames built by code (tests, examples, converters, the
//! synthetic generator's output) behind the [`Dataset`] trait.

use crate::annotation::{FrameAnnotation, Split};

/// Frames in memory, served in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct InMemory {
    /// Dataset name.
    pub name: String,
    /// Split.
    pub split: Split,
    /// The frames.
    pub frames: Vec<FrameAnnotation>,
}

impl InMemory {
    /// A dataset of `frames`.
    pub fn new(name: &str, split: Split, frames: Vec<FrameAnnotation>) -> Self {
        Self { name: name.to_owned(), split, frames }
    }
}

frames_dataset!(InMemory);
