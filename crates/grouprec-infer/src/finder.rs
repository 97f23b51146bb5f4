//! Where the people's boxes come from, loaded once: the YOLOX detector over the whole photo
//! (the official demo) or over its SAHI slices, or boxes given per image file name. One type
//! for [`crate::Pipeline`] and for callers that bring their own photos (the evaluation on
//! detected people, `grouprec_eval`), so both find the same boxes in the same order.

use std::collections::BTreeMap;
use std::path::Path;

use burn::prelude::*;
use grouprec_detect::tiles::TileOptions;
use grouprec_detect::{Detector, DetectorOptions};
use grouprec_image::RgbImage;
use grouprec_io::CheckpointSpec;

use crate::InferError;
use crate::reconstruct::PersonBox;
use crate::schema::{DetectorInfo, TileCounts};

/// Where the people's boxes come from.
#[derive(Debug, Clone)]
pub enum BoxSource {
    /// The YOLOX detector of this checkpoint, with these options.
    Detector {
        /// The detector checkpoint (ByteTrack, COCO YOLOX, official-key safetensors, burnpack).
        spec: CheckpointSpec,
        /// Preprocessing and input size overrides.
        options: DetectorOptions,
        /// `Some`: slicing-aided detection ([`Detector::detect_tiled`]) with these options;
        /// `None`: the whole photo in one letterboxed input, as the official demo.
        tiles: Option<TileOptions>,
    },
    /// Given boxes per image file name (in detection order), e.g. a detections file read by
    /// `grouprec_data::detections::person_boxes_by_file_name`.
    Given {
        /// Where they came from, for the results' `detector.weights`.
        origin: String,
        /// The score below which boxes were dropped, for the results' `detector.min_score`.
        min_score: f64,
        /// File name → boxes.
        by_name: BTreeMap<String, Vec<PersonBox>>,
    },
}

/// The boxes of one photo.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundBoxes {
    /// In detection order (the detector's filter order, the given file's score order).
    pub boxes: Vec<PersonBox>,
    /// What the tiled detection did; `None` without tiles.
    pub tiles: Option<TileCounts>,
}

#[derive(Debug)]
enum Finder {
    Detector(Box<Detector>, Option<TileOptions>),
    Given(BTreeMap<String, Vec<PersonBox>>),
}

/// A [`BoxSource`], loaded: the detector read and checked, or the given boxes held.
#[derive(Debug)]
pub struct BoxFinder {
    finder: Finder,
    info: DetectorInfo,
    loaded: Option<String>,
}

impl BoxFinder {
    /// Reads the detector (strict import; tile options checked against its input size) or
    /// takes the given boxes.
    pub fn load(source: BoxSource, device: &Device) -> Result<Self, InferError> {
        Ok(match source {
            BoxSource::Detector { spec, options, tiles } => {
                let (detector, import) = Detector::from_spec(&spec, options, device)?;
                let mut described = import.describe(&detector);
                if let Some(tiles) = &tiles {
                    tiles.validate(detector.input_hw)?;
                    described.push_str(&format!("; {}", tiles.describe(detector.input_hw)));
                }
                Self {
                    loaded: Some(format!("read {}: {described}", spec.path.display())),
                    info: DetectorInfo {
                        source: described,
                        weights: Some(spec.path.display().to_string()),
                        min_score: f64::from(grouprec_detect::postprocess::DEMO_LOW_SCORE),
                        tiles: None,
                    },
                    finder: Finder::Detector(Box::new(detector), tiles),
                }
            }
            BoxSource::Given { origin, min_score, by_name } => Self {
                loaded: None,
                info: DetectorInfo {
                    source: "boxes".into(),
                    weights: Some(origin),
                    min_score,
                    tiles: None,
                },
                finder: Finder::Given(by_name),
            },
        })
    }

    /// The results' `detector` record (its `tiles` left for each image).
    pub fn info(&self) -> &DetectorInfo {
        &self.info
    }

    /// `read <file>: <what the import found>` for a detector; `None` for given boxes.
    pub fn loaded(&self) -> Option<&str> {
        self.loaded.as_deref()
    }

    /// Whether the boxes come from a detector (not a file).
    pub fn is_detector(&self) -> bool {
        matches!(self.finder, Finder::Detector(..))
    }

    /// The boxes of `image`, whose file is `path` (given boxes are looked up by its file name;
    /// an image the file does not list has none). `on_slices(done, total)` hears each forward
    /// pass over tiles.
    ///
    /// # Errors
    /// The detector's, not yet naming the image (the caller knows which image it is).
    pub fn find(
        &self,
        image: &RgbImage,
        path: &Path,
        on_slices: &mut dyn FnMut(usize, usize),
    ) -> Result<FoundBoxes, InferError> {
        Ok(match &self.finder {
            Finder::Detector(d, Some(options)) => {
                let found = d.detect_tiled_with(image, options, on_slices)?;
                FoundBoxes { tiles: Some(TileCounts::from(&found)), boxes: found.boxes }
            }
            Finder::Detector(d, None) => FoundBoxes { boxes: d.detect(image)?, tiles: None },
            Finder::Given(by_name) => FoundBoxes {
                boxes: by_name.get(&crate::pipeline::file_name(path)).cloned().unwrap_or_default(),
                tiles: None,
            },
        })
    }
}
