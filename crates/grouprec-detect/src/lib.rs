//! The YOLOX person detector as burn-nn modules whose parameter paths are the official state-dict keys, with its decoding, NMS, the demo's person filter and SAHI's slicing and merging as pure functions — no image decoding, no file IO beyond weight import.
//!
//! The official GroupRec demo detects people with ByteTrack's YOLOX-X
//! (`bytetrack_x_mot17.pth.tar`) before anything else; this crate is that step.
//!
//! | official code | here |
//! |---|---|
//! | `yolox/models/network_blocks.py` | [`BaseConv`], [`Conv`], [`CspLayer`], [`Focus`], [`SppBottleneck`] |
//! | `yolox/models/darknet.py::CSPDarknet` | [`CspDarknet`] |
//! | `yolox/models/yolo_pafpn.py::YOLOPAFPN` | [`YoloPafpn`], [`Yolox::forward_fpn`] |
//! | `yolox/models/yolo_head.py::YOLOXHead` + `decode_outputs` | [`YoloxHead`], [`Yolox::forward`] |
//! | `yolox/exp/default/yolox_{s,m,l,x}.py` | [`YoloxConfig`] |
//! | `yolox/data/data_augment.py::preproc` | `grouprec_image::letterbox` ([`Preprocessing`]) |
//! | `yolox/utils/boxes.py::postprocess` | [`postprocess()`], [`batched_nms`], [`nms`] |
//! | demo `Predictor.predict` (person filter) | [`person_filter`], [`Detector::detect`] |
//! | `sahi` (slicing-aided hyper inference: slices, `GREEDYNMM` / `NMM` / `NMS` merge) | [`tiles`], [`Detector::detect_tiled`] |
//!
//! A module path is the official key: `backbone.backbone.dark5.1.conv1.bn.running_var`,
//! `head.cls_convs.2.1.conv.weight`. `nn.Sequential`s are tuples or `Vec`s (members named
//! `0`, `1`, …), the `BaseConv` / `DWConv` choice an enum whose variant names are skipped, and
//! BatchNorm's `weight`/`bias` burn's `gamma`/`beta` (translated by burn-store's PyTorch
//! adapters). BatchNorm uses eps 1e-3 (`init_yolo`) and running statistics on every
//! non-autodiff device; the official predictor's conv+BN fusion and fp16 are not reproduced
//! (fusion is exact up to rounding).
//!
//! [`Checkpoint`] reads a file's keys and shapes, from which [`config_from_shapes`] infers the
//! size (stem width 32 / 48 / 64 / 80 → S / M / L / X), the classes and so the family
//! ([`DetectorKind`]: one class → ByteTrack, legacy preprocessing; 80 → Megvii COCO, raw
//! BGR). [`Detector`] puts it together for the inference command.
#![warn(missing_docs)]

mod blocks;
mod detector;
mod model;
pub mod postprocess;
pub mod tiles;
mod weights;

pub use blocks::{BN_EPS, BaseConv, Bottleneck, Conv, CspLayer, DwConv, Focus, SppBottleneck};
pub use detector::{
    DEMO_INPUT_HW, Detector, DetectorImport, DetectorOptions, INPUT_MULTIPLE, InputSize, PersonBox,
    TiledDetection, check_input_hw,
};
/// How an image becomes network input (`legacy` or raw `preproc`), re-exported from
/// `grouprec-image`, the crate that decodes and resizes images.
pub use grouprec_image::letterbox::Preprocessing;
pub use model::{CspDarknet, STRIDES, YoloPafpn, Yolox, YoloxConfig, YoloxHead, YoloxSize, decode};
pub use postprocess::{Detection, batched_nms, nms, person_filter, postprocess};
pub use weights::{
    CLASSES_KEY, Checkpoint, CheckpointFormat, DetectorKind, STEM_KEY, YoloxRead,
    config_from_shapes, fits,
};

use std::path::PathBuf;

/// Why detection could not run.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// A checkpoint file that cannot be opened or parsed.
    #[error("{path}: cannot read checkpoint: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A state dict that is not a YOLOX of a known shape.
    #[error("{path}: not a YOLOX checkpoint this crate can build: {reason}")]
    Architecture {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Strict import failed: keys missing, unexpected or of the wrong shape (all named).
    #[error("{origin}: {source}")]
    Weights {
        /// The file (or `in-memory safetensors`).
        origin: String,
        /// The mismatch, by official key.
        source: grouprec_store::WeightsError,
    },
    /// A file of another architecture or size than asked for.
    #[error("{path}: {reason}")]
    Size {
        /// The file.
        path: PathBuf,
        /// What it holds instead.
        reason: String,
    },
    /// A network input size the architecture cannot take.
    #[error("network input {h}x{w}: {reason}", h = hw[0], w = hw[1])]
    InputSize {
        /// `(H, W)`.
        hw: [usize; 2],
        /// What is wrong.
        reason: String,
    },
    /// An image that cannot be letterboxed (empty, or resized to zero pixels).
    #[error(transparent)]
    Letterbox(#[from] grouprec_image::letterbox::LetterboxError),
    /// Predictions that are not rows of `5 + classes` values.
    #[error("predictions: {0}")]
    Prediction(String),
    /// Tiled-detection options that cannot work (a slice of no pixels, an overlap ratio
    /// outside `[0, 1)`, a match threshold outside `[0, 1]`, no slice per batch) or boxes
    /// that cannot be merged (not finite).
    #[error("tiled detection: {0}")]
    Tiles(String),
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tiles_tests;
