//! The official demo's detection step as one object: letterbox → YOLOX → postprocess → person
//! filter, with the checkpoint deciding size, classes and preprocessing.

use std::path::Path;

use burn::prelude::*;
use grouprec_image::RgbImage;
use grouprec_image::letterbox::letterbox;

use crate::postprocess::{DEMO_CONF_THRESHOLD, DEMO_NMS_THRESHOLD, postprocess};
use crate::weights::{CheckpointFormat, DetectorKind};
use crate::{DetectError, Detection, Preprocessing, Yolox, YoloxConfig, person_filter};

/// The official demo's network input, `(H, W)`.
pub const DEMO_INPUT_HW: [usize; 2] = [800, 1440];

/// Input sizes must be multiples of the coarsest stride: the top-down path concatenates
/// upsampled stride-32 maps with stride-16 ones (PyTorch fails on other sizes too).
pub const INPUT_MULTIPLE: usize = 32;

/// A network input size as written on a command line, `HxW` (height first, as the official
/// demo's `test_size`), e.g. `800x1440`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputSize(pub [usize; 2]);

impl std::str::FromStr for InputSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (h, w) = s.split_once(['x', 'X']).ok_or_else(|| format!("{s}: expected HxW"))?;
        let parse = |v: &str| v.trim().parse::<usize>().map_err(|e| format!("{s}: {e}"));
        Ok(Self([parse(h)?, parse(w)?]))
    }
}

/// A person found by [`Detector::detect`].
pub use grouprec_image::PersonBox;

/// Choices that override what the checkpoint implies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DetectorOptions {
    /// Preprocessing; `None` = the checkpoint family's ([`DetectorKind::preprocessing`]).
    pub preprocessing: Option<Preprocessing>,
    /// Network input `(H, W)`; `None` = [`DEMO_INPUT_HW`].
    pub input_hw: Option<[usize; 2]>,
}

/// What [`Detector::from_checkpoint`] found and did.
#[derive(Debug, Clone)]
pub struct DetectorImport {
    /// The file's container.
    pub format: CheckpointFormat,
    /// The architecture read from its shapes.
    pub config: YoloxConfig,
    /// The family its class count implies.
    pub kind: DetectorKind,
    /// Whether the preprocessing was overridden (else it is the family's).
    pub preprocessing_overridden: bool,
    /// The strict import's counts.
    pub weights: grouprec_store::ImportReport,
}

impl DetectorImport {
    /// One line: size, classes, family, preprocessing, input size, import counts.
    pub fn describe(&self, detector: &Detector) -> String {
        let c = &self.config;
        let [h, w] = detector.input_hw;
        format!(
            "yolox (depth {}, width {}, {} classes; {:?}), {:?} preprocessing{}, input {h}x{w}; \
             {} tensors imported",
            c.depth,
            c.width,
            c.num_classes,
            self.kind,
            detector.preprocessing,
            if self.preprocessing_overridden { " (overridden)" } else { "" },
            self.weights.applied
        )
    }
}

/// A YOLOX person detector with its preprocessing and input size.
#[derive(Debug)]
pub struct Detector {
    /// The network.
    pub model: Yolox,
    /// How images are normalised.
    pub preprocessing: Preprocessing,
    /// Network input `(H, W)`, multiples of [`INPUT_MULTIPLE`].
    pub input_hw: [usize; 2],
    /// `postprocess`'s `conf_thre`.
    pub conf_threshold: f32,
    /// `postprocess`'s `nms_thre`.
    pub nms_threshold: f64,
    device: Device,
}

/// Checks a network input size.
pub fn check_input_hw(input_hw: [usize; 2]) -> Result<(), DetectError> {
    if input_hw.iter().any(|&v| v == 0 || !v.is_multiple_of(INPUT_MULTIPLE)) {
        return Err(DetectError::InputSize {
            hw: input_hw,
            reason: format!("height and width must be positive multiples of {INPUT_MULTIPLE}"),
        });
    }
    Ok(())
}

impl Detector {
    /// A detector around `model` (already on `device`), with the demo's thresholds.
    pub fn new(
        model: Yolox,
        preprocessing: Preprocessing,
        input_hw: [usize; 2],
        device: &Device,
    ) -> Result<Self, DetectError> {
        check_input_hw(input_hw)?;
        Ok(Self {
            model,
            preprocessing,
            input_hw,
            conf_threshold: DEMO_CONF_THRESHOLD,
            nms_threshold: DEMO_NMS_THRESHOLD,
            device: device.clone(),
        })
    }

    /// Random weights of `config` at the demo input size, preprocessing of its family (for
    /// benchmarks and tests).
    pub fn random(config: &YoloxConfig, device: &Device) -> Self {
        Self {
            model: config.init(device),
            preprocessing: DetectorKind::from_num_classes(config.num_classes).preprocessing(),
            input_hw: DEMO_INPUT_HW,
            conf_threshold: DEMO_CONF_THRESHOLD,
            nms_threshold: DEMO_NMS_THRESHOLD,
            device: device.clone(),
        }
    }

    /// Loads a checkpoint (safetensors, `torch.save({'model': sd})` or a bare state dict):
    /// size and classes from its shapes, preprocessing from its family unless overridden,
    /// strict import.
    pub fn from_checkpoint(
        path: &Path,
        options: DetectorOptions,
        device: &Device,
    ) -> Result<(Self, DetectorImport), DetectError> {
        Self::from_spec(&grouprec_io::CheckpointSpec::new(path), options, device)
    }

    /// [`Self::from_checkpoint`] with the checkpoint resolver's layout options (state-dict
    /// key, prefixes).
    pub fn from_spec(
        spec: &grouprec_io::CheckpointSpec,
        options: DetectorOptions,
        device: &Device,
    ) -> Result<(Self, DetectorImport), DetectError> {
        let input_hw = options.input_hw.unwrap_or(DEMO_INPUT_HW);
        check_input_hw(input_hw)?;
        let (model, read) = Yolox::read(spec, device)?;
        let kind = DetectorKind::from_num_classes(read.config.num_classes);
        let preprocessing = options.preprocessing.unwrap_or(kind.preprocessing());
        let detector = Self::new(model, preprocessing, input_hw, device)?;
        let import = DetectorImport {
            format: read.format,
            config: read.config,
            kind,
            preprocessing_overridden: options.preprocessing.is_some(),
            weights: read.weights,
        };
        Ok((detector, import))
    }

    /// The device the model runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Letterbox, network and `postprocess` of one image: every detection of every class, in
    /// NMS order, in network-input pixels, with the letterbox ratio that maps them back.
    pub fn predict(&self, img: &RgbImage) -> Result<(Vec<Detection>, f64), DetectError> {
        check_input_hw(self.input_hw)?;
        let input = letterbox(img, self.input_hw, self.preprocessing)?;
        let x = input.to_tensor(&self.device);
        let prediction: Vec<f32> = self.model.forward(x).into_data().iter::<f32>().collect();
        let dets = postprocess(
            &prediction,
            self.model.num_classes(),
            self.conf_threshold,
            self.nms_threshold,
        )?;
        Ok((dets, input.ratio))
    }

    /// The demo's detection of one image: [`Self::predict`], then the person filter; boxes in
    /// original-image pixels, in the filter's order (confident tier first, each in descending
    /// score).
    pub fn detect(&self, img: &RgbImage) -> Result<Vec<PersonBox>, DetectError> {
        let (dets, ratio) = self.predict(img)?;
        let (boxes, scores) = person_filter(&dets, ratio);
        Ok(boxes
            .into_iter()
            .zip(scores)
            .map(|(b, s)| PersonBox { bbox: b.map(f64::from), score: f64::from(s) })
            .collect())
    }
}
