//! The official demo's detection step as one object: letterbox → YOLOX → postprocess → person
//! filter, with the checkpoint deciding size, classes and preprocessing.

use std::path::Path;
use std::time::Instant;

use burn::prelude::*;
use grouprec_image::RgbImage;
use grouprec_image::letterbox::{LetterboxError, letterbox};

use crate::postprocess::{DEMO_CONF_THRESHOLD, DEMO_NMS_THRESHOLD, postprocess};
use crate::tiles::{SliceBox, TileOptions, merge, slice_boxes};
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
        let mut out = self.predict_batch(&[img])?;
        out.pop().ok_or_else(|| DetectError::Prediction("no output for the image".into()))
    }

    /// [`Self::predict`] of several images in one forward pass: each letterboxed alone, the
    /// inputs stacked into one batch, each image's predictions post-processed alone (batch
    /// normalisation uses running statistics, so no image changes another's result).
    ///
    /// # Shapes
    /// - output: one `(detections, ratio)` per image, in input order
    pub fn predict_batch(
        &self,
        images: &[&RgbImage],
    ) -> Result<Vec<(Vec<Detection>, f64)>, DetectError> {
        check_input_hw(self.input_hw)?;
        if images.is_empty() {
            return Ok(Vec::new());
        }
        let inputs = images
            .iter()
            .map(|img| letterbox(img, self.input_hw, self.preprocessing))
            .collect::<Result<Vec<_>, _>>()?;
        let [h, w] = self.input_hw;
        let data: Vec<f32> = inputs.iter().flat_map(|i| i.data.iter().copied()).collect();
        let x = Tensor::<1>::from_floats(data.as_slice(), &self.device).reshape([
            inputs.len(),
            3,
            h,
            w,
        ]);
        let output = self.model.forward(x);
        let [_, anchors, width] = output.dims();
        let prediction: Vec<f32> = output.into_data().iter::<f32>().collect();
        prediction
            .chunks_exact(anchors * width)
            .zip(&inputs)
            .map(|(rows, input)| {
                let dets = postprocess(
                    rows,
                    self.model.num_classes(),
                    self.conf_threshold,
                    self.nms_threshold,
                )?;
                Ok((dets, input.ratio))
            })
            .collect()
    }

    /// The demo's detection of one image: [`Self::predict`], then the person filter; boxes in
    /// original-image pixels, in the filter's order (confident tier first, each in descending
    /// score).
    pub fn detect(&self, img: &RgbImage) -> Result<Vec<PersonBox>, DetectError> {
        let (dets, ratio) = self.predict(img)?;
        Ok(people(&dets, ratio))
    }

    /// Slicing-aided detection (`sahi`'s `get_sliced_prediction`, see [`crate::tiles`]): the
    /// image cut by [`slice_boxes`], every slice detected as [`Self::detect`] detects a photo
    /// (letterbox, network, official NMS, person filter), [`TileOptions::batch`] slices per
    /// forward pass, each slice's boxes shifted back by its corner; with
    /// [`TileOptions::full_image_pass`] and more than one slice, the boxes of [`Self::detect`]
    /// on the whole image added; then, when there is more than one box, all of them merged by
    /// [`merge`] with [`TileOptions::merge`].
    ///
    /// # Shapes
    /// - output: boxes in original-image pixels (not clipped), in descending score
    ///
    /// # Errors
    /// [`DetectError::Tiles`] for invalid options ([`TileOptions::validate`]); an empty image
    /// as [`Self::detect`].
    pub fn detect_tiled(
        &self,
        img: &RgbImage,
        options: &TileOptions,
    ) -> Result<Vec<PersonBox>, DetectError> {
        Ok(self.detect_tiled_with(img, options, &mut |_, _| {})?.boxes)
    }

    /// [`Self::detect_tiled`], telling `on_slices(done, total)` after each forward pass over
    /// slices (a gigapixel frame has hundreds), with what the run cost.
    pub fn detect_tiled_with(
        &self,
        img: &RgbImage,
        options: &TileOptions,
        on_slices: &mut dyn FnMut(usize, usize),
    ) -> Result<TiledDetection, DetectError> {
        options.validate(self.input_hw)?;
        let (width, height) = img.dimensions();
        if width == 0 || height == 0 {
            return Err(LetterboxError::EmptyImage { width, height }.into());
        }
        let slices =
            slice_boxes(height as usize, width as usize, options.slice_spec(self.input_hw))?;
        let mut found = Vec::new();
        let started = Instant::now();
        let mut done = 0;
        for chunk in slices.chunks(options.batch) {
            let crops = chunk.iter().map(|s| crop(img, s)).collect::<Result<Vec<_>, _>>()?;
            let refs: Vec<&RgbImage> = crops.iter().collect();
            for (slice, (dets, ratio)) in chunk.iter().zip(self.predict_batch(&refs)?) {
                let (dx, dy) = (slice.x1 as f64, slice.y1 as f64);
                found.extend(people(&dets, ratio).into_iter().map(|p| {
                    let [x1, y1, x2, y2] = p.bbox;
                    PersonBox { bbox: [x1 + dx, y1 + dy, x2 + dx, y2 + dy], ..p }
                }));
            }
            done += chunk.len();
            on_slices(done, slices.len());
        }
        let slice_seconds = started.elapsed().as_secs_f64();
        let started = Instant::now();
        let full_image_pass = slices.len() > 1 && options.full_image_pass;
        if full_image_pass {
            found.extend(self.detect(img)?);
        }
        let full_image_seconds = started.elapsed().as_secs_f64();
        let started = Instant::now();
        let before_merge = found.len();
        let boxes = if found.len() > 1 { merge(&found, &options.merge)? } else { found };
        Ok(TiledDetection {
            boxes,
            slices: slices.len(),
            full_image_pass,
            before_merge,
            slice_seconds,
            full_image_seconds,
            merge_seconds: started.elapsed().as_secs_f64(),
        })
    }
}

/// What [`Detector::detect_tiled_with`] found and what it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct TiledDetection {
    /// The merged boxes ([`Detector::detect_tiled`]'s result).
    pub boxes: Vec<PersonBox>,
    /// Slices the image was cut into.
    pub slices: usize,
    /// Whether the whole image was detected too.
    pub full_image_pass: bool,
    /// Boxes of every slice and of the full-image pass, before the merge.
    pub before_merge: usize,
    /// Wall time of the slices: cropping, letterbox, network, NMS, shift.
    pub slice_seconds: f64,
    /// Wall time of the full-image pass (0 without it).
    pub full_image_seconds: f64,
    /// Wall time of the merge.
    pub merge_seconds: f64,
}

/// The person filter's boxes in original-image pixels as [`PersonBox`]es.
fn people(dets: &[Detection], ratio: f64) -> Vec<PersonBox> {
    let (boxes, scores) = person_filter(dets, ratio);
    boxes
        .into_iter()
        .zip(scores)
        .map(|(b, s)| PersonBox { bbox: b.map(f64::from), score: f64::from(s) })
        .collect()
}

/// The pixels of `slice` (inside `img`) as an image of their own.
fn crop(img: &RgbImage, slice: &SliceBox) -> Result<RgbImage, DetectError> {
    let stride = img.width() as usize * 3;
    let (row, raw) = (slice.width() * 3, img.as_raw());
    let mut data = Vec::with_capacity(row * slice.height());
    for y in slice.y1..slice.y2 {
        let start = y * stride + slice.x1 * 3;
        let pixels = raw.get(start..start + row).ok_or_else(|| outside(img, slice))?;
        data.extend_from_slice(pixels);
    }
    RgbImage::from_raw(slice.width() as u32, slice.height() as u32, data)
        .ok_or_else(|| outside(img, slice))
}

fn outside(img: &RgbImage, slice: &SliceBox) -> DetectError {
    DetectError::Tiles(format!(
        "slice {slice:?} is not inside the {}x{} image",
        img.width(),
        img.height()
    ))
}
