//! A dataset held in memory: frames built by code (tests, examples, converters, the
//! synthetic generator's output) behind the [`Dataset`] trait.

use crate::DataError;
use crate::annotation::{Dataset, FrameAnnotation, Split};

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

impl Dataset for InMemory {
    fn name(&self) -> &str {
        &self.name
    }

    fn split(&self) -> Split {
        self.split
    }

    fn len(&self) -> usize {
        self.frames.len()
    }

    fn frame(&self, index: usize) -> Result<FrameAnnotation, DataError> {
        self.frames.get(index).cloned().ok_or_else(|| {
            DataError::Config(format!(
                "{}: frame {index} out of range ({} frames)",
                self.name,
                self.frames.len()
            ))
        })
    }
}
