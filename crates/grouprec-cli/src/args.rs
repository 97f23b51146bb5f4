//! Options several commands share, and their translation into the libraries' types:
//! checkpoint layouts ([`CheckpointSpec`]), the detector's options, the image decoder's limit,
//! model config files.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use grouprec_data::config::DatasetConfig;
use grouprec_detect::tiles::{
    MatchMetric, MergeKind, MergeSpec, SAHI_MATCH_THRESHOLD, SAHI_OVERLAP, SliceSize, TileOptions,
};
use grouprec_detect::{DetectorOptions, InputSize, Preprocessing};
use grouprec_image::ReadOptions;
use grouprec_io::CheckpointSpec;
use grouprec_model::ModelConfig;

/// Layout of the checkpoint a command reads (`--weights`, `--init`, `weights convert IN`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Args)]
pub struct LayoutArgs {
    /// Top-level dictionary holding the state dict (e.g. `ema`); default: `model`,
    /// `state_dict` or `model_state_dict`, else the file itself when its values are tensors.
    #[arg(long, value_name = "KEY")]
    pub key: Option<String>,
    /// Removed from every key that has it (a `module.` prefix on every key is removed without
    /// asking).
    #[arg(long, value_name = "PREFIX")]
    pub strip_prefix: Option<String>,
    /// Put in front of every key, after stripping (e.g. `backbone.` for a bare torchvision
    /// ResNet-50).
    #[arg(long, value_name = "PREFIX")]
    pub add_prefix: Option<String>,
}

impl LayoutArgs {
    /// The resolver's spec for `path`.
    pub fn spec(&self, path: &Path) -> CheckpointSpec {
        CheckpointSpec {
            key: self.key.clone(),
            strip_prefix: self.strip_prefix.clone(),
            add_prefix: self.add_prefix.clone(),
            ..CheckpointSpec::new(path)
        }
    }
}

/// Layout of the detector's checkpoint (`infer --detector-weights`), named apart from the
/// model's.
#[derive(Debug, Clone, Default, Args)]
pub struct DetectorLayoutArgs {
    /// As `--key`, for `--detector-weights`.
    #[arg(long, value_name = "KEY")]
    pub detector_key: Option<String>,
    /// As `--strip-prefix`, for `--detector-weights`.
    #[arg(long, value_name = "PREFIX")]
    pub detector_strip_prefix: Option<String>,
    /// As `--add-prefix`, for `--detector-weights`.
    #[arg(long, value_name = "PREFIX")]
    pub detector_add_prefix: Option<String>,
}

impl DetectorLayoutArgs {
    /// The resolver's spec for `path`.
    pub fn spec(&self, path: &Path) -> CheckpointSpec {
        LayoutArgs {
            key: self.detector_key.clone(),
            strip_prefix: self.detector_strip_prefix.clone(),
            add_prefix: self.detector_add_prefix.clone(),
        }
        .spec(path)
    }
}

/// `auto` = by checkpoint family (1 class → ByteTrack legacy, 80 → COCO raw BGR).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PreprocessingArg {
    /// Chosen from the checkpoint's family.
    Auto,
    /// RGB / 255, ImageNet mean / std (ByteTrack's weights, the official demo).
    Legacy,
    /// BGR 0–255 (Megvii's current COCO weights).
    Raw,
}

/// `--tile-merge`: SAHI's postprocess types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TileMergeArg {
    /// Greedy non-maximum merging (SAHI's default): each best remaining box absorbs the boxes
    /// that overlap it; the merged box is their union.
    Greedynmm,
    /// Non-maximum merging: as greedy, but merged boxes bring their own overlaps along.
    Nmm,
    /// Non-maximum suppression: the best box is kept, the ones overlapping it dropped.
    Nms,
}

/// `--tile-metric`: SAHI's match metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TileMetricArg {
    /// Intersection over the smaller box (SAHI's default): a person cut by a slice edge
    /// matches the whole person.
    Ios,
    /// Intersection over union.
    Iou,
}

/// The detector's options on the command line (`infer`).
#[derive(Debug, Clone, Args)]
pub struct DetectorArgs {
    /// YOLOX checkpoint: ByteTrack's `bytetrack_x_mot17.pth.tar` (the official demo's), a COCO
    /// YOLOX `.pth` (80 classes, person = class 0), a bare state dict, official-key
    /// safetensors or a burnpack. The size (S/M/L/X) and classes are read from the file.
    #[arg(long)]
    pub detector_weights: Option<PathBuf>,
    /// Detector input size HxW (multiples of 32); the official demo's is 800x1440.
    #[arg(long, default_value = "800x1440")]
    pub detector_size: InputSize,
    /// Detector preprocessing.
    #[arg(long, value_enum, default_value = "auto")]
    pub detector_preprocessing: PreprocessingArg,
    #[command(flatten)]
    pub detector_layout: DetectorLayoutArgs,
    /// Slicing-aided detection (SAHI) for large crowd photos: the detector runs on
    /// overlapping slices and on the whole photo, and their boxes are merged. `auto`: slices of
    /// the detector input size (no slice is shrunk); or a slice size in pixels, `SIZE` or
    /// `HxW` (SAHI's default is 512).
    #[arg(long, value_name = "auto|SIZE")]
    pub tiles: Option<SliceSize>,
    /// Overlap of neighbouring slices, a fraction of the slice size in [0, 1).
    #[arg(long, value_name = "RATIO", default_value_t = SAHI_OVERLAP, requires = "tiles")]
    pub tile_overlap: f64,
    /// How the boxes of the slices and of the whole photo are merged.
    #[arg(long, value_enum, default_value = "greedynmm", requires = "tiles")]
    pub tile_merge: TileMergeArg,
    /// How the overlap of two boxes is measured for the merge.
    #[arg(long, value_enum, default_value = "ios", requires = "tiles")]
    pub tile_metric: TileMetricArg,
    /// Boxes overlapping by at least this much (`--tile-metric`) are merged, in [0, 1].
    #[arg(long, value_name = "T", default_value_t = SAHI_MATCH_THRESHOLD, requires = "tiles")]
    pub tile_threshold: f64,
    /// With `--tiles`, detect on the slices only (SAHI also detects on the whole photo, which
    /// finds the people larger than a slice).
    #[arg(long, requires = "tiles")]
    pub no_full_image_pass: bool,
}

impl DetectorArgs {
    /// The detector's overrides of what its checkpoint implies.
    pub fn options(&self) -> DetectorOptions {
        DetectorOptions {
            preprocessing: match self.detector_preprocessing {
                PreprocessingArg::Auto => None,
                PreprocessingArg::Legacy => Some(Preprocessing::Legacy),
                PreprocessingArg::Raw => Some(Preprocessing::Raw),
            },
            input_hw: Some(self.detector_size.0),
        }
    }

    /// The tiled detection of `--tiles` and its flags, checked against the detector size;
    /// `None` without `--tiles`.
    pub fn tiles(&self) -> anyhow::Result<Option<TileOptions>> {
        let Some(slice) = self.tiles else { return Ok(None) };
        let kind = match self.tile_merge {
            TileMergeArg::Greedynmm => MergeKind::GreedyNmm,
            TileMergeArg::Nmm => MergeKind::Nmm,
            TileMergeArg::Nms => MergeKind::Nms,
        };
        let metric = match self.tile_metric {
            TileMetricArg::Ios => MatchMetric::Ios,
            TileMetricArg::Iou => MatchMetric::Iou,
        };
        let options = TileOptions {
            slice,
            overlap_h: self.tile_overlap,
            overlap_w: self.tile_overlap,
            merge: MergeSpec { kind, metric, threshold: self.tile_threshold },
            full_image_pass: !self.no_full_image_pass,
            ..TileOptions::default()
        };
        options.validate(self.detector_size.0)?;
        Ok(Some(options))
    }
}

/// `--image-max-bytes`, on the commands that decode images (`train`, `eval`, `infer`,
/// `data cache-features`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Args)]
pub struct ImageLimitArgs {
    /// Most bytes the image decoder may allocate for one image (a dataset image, replacing
    /// every dataset's `image_max_bytes` key; a photo of `infer`). Default 4294967296 = 4 GiB,
    /// enough for a gigapixel panorama; an image whose header declares more is refused before
    /// decoding.
    #[arg(long, value_name = "BYTES", value_parser = clap::value_parser!(u64).range(1..))]
    pub image_max_bytes: Option<u64>,
}

impl ImageLimitArgs {
    /// Sets the flag's limit, when given, on each of `datasets`.
    pub fn apply<'a>(&self, datasets: impl IntoIterator<Item = &'a mut DatasetConfig>) {
        if let Some(limit) = self.image_max_bytes {
            for d in datasets {
                d.image_max_bytes = limit;
            }
        }
    }

    /// The decoding options of an image outside any dataset (`infer`'s photos): `cv2.imread`
    /// with the flag's limit.
    pub fn read_options(&self) -> ReadOptions {
        let mut options = ReadOptions::default();
        if let Some(limit) = self.image_max_bytes {
            options.max_alloc = limit;
        }
        options
    }
}

/// Reads a model config file (TOML, strict: unknown keys are errors) and validates it.
pub fn read_model_config(path: &Path) -> anyhow::Result<ModelConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config: ModelConfig =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    config.validate().with_context(|| format!("checking {}", path.display()))?;
    Ok(config)
}

/// A named camera (`--camera`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraArg {
    /// Focal = image diagonal, principal point at the centre (CLIFF).
    Diagonal,
    /// The official demo's fixed JTA camera (f = 1158, c = (960, 540)).
    Jta,
}

/// The camera of every photo a command reads (`infer`, `annotate`).
#[derive(Debug, Clone, Default, Args)]
pub struct CameraArgs {
    /// Focal length in pixels (principal point at the image centre).
    #[arg(long, conflicts_with_all = ["intrinsics", "camera"])]
    pub focal: Option<f64>,
    /// Intrinsics JSON: {"fx", "fy", "cx", "cy"} or {"K": 3×3}.
    #[arg(long, conflicts_with = "camera")]
    pub intrinsics: Option<std::path::PathBuf>,
    /// Named camera (default: diagonal).
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
}

impl CameraArgs {
    /// The choice the flags make; an intrinsics file is read here.
    pub fn choice(&self) -> anyhow::Result<grouprec_infer::CameraChoice> {
        use grouprec_infer::CameraChoice;
        Ok(match (self.focal, &self.intrinsics, self.camera) {
            (Some(f), _, _) => CameraChoice::Focal(f),
            (None, Some(path), _) => {
                CameraChoice::Intrinsics(grouprec_infer::intrinsics_from_file(path)?)
            }
            (None, None, Some(CameraArg::Jta)) => CameraChoice::Jta,
            (None, None, _) => CameraChoice::Diagonal,
        })
    }
}
