//! The `[data]` section of training / evaluation / cache configs (TOML), and opening the
//! datasets it names.
//!
//! ```toml
//! [data]
//! slots = 8          # people per sample N (official 8)
//! workers = 2        # loader threads (0 = on the caller's thread)
//! prefetch = 2       # batches each worker may have ready
//!
//! [[data.datasets]]
//! name = "Panoptic"              # reported name; official_pkl decides the 3D key by it
//! format = "official_pkl"        # official_pkl | panoptic | jta | gigacrowd | coco |
//!                                # crowdpose | detections | synthetic
//! root = "data/datasets/Panoptic"
//! split = "test"                 # train | val | test
//! weight = 1.0                   # mixing proportion (optional; none anywhere = concatenate)
//! sequences = ["160422_haggling1"] # optional: sequences / scenes to read
//! cache_dir = "cache/features"   # optional: backbone feature cache to read features from
//! exif_orientation = true        # apply images' EXIF orientation as cv2.imread (default)
//! image_max_bytes = 4294967296   # decoder memory limit per image (default 4 GiB)
//! ```
//!
//! Every key but `name`, `format` and `root` has a default; unknown keys are errors. The
//! format-specific keys (`cameras`, `joints`, `frame_step`, `images`, `official_joints`,
//! `gt`, `crop`) are documented on [`DatasetConfig`].
//!
//! **Image orientation.** Images are decoded as the official code's `cv2.imread` does
//! ([`grouprec_image::decode`]), which turns a photo by its EXIF orientation tag. Panoptic (HD frames
//! extracted from the videos), JTA (frames of its game-engine videos) and GigaCrowd (stitched
//! gigapixel panoramas) images carry no orientation tag, so the key changes nothing for them
//! and the default reproduces the official pipeline. COCO and CrowdPose annotations, and the
//! `width` / `height` their JSON records, refer to the pixels as stored (they were annotated
//! in browsers that ignored the tag): if some of your images carry a tag other than 1, set
//! `exif_orientation = false` for them — the only case that needs it off. Detections made by
//! a tool that applies the tag (most do) go with the default.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::annotation::{Dataset, JointLayout, Split};
use crate::coco::{CocoKeypoints, CocoOptions, KeypointFormat};
use crate::detections::{Detections, DetectionsOptions};
use crate::gigacrowd::{GigaCrowd, GigaCrowdOptions};
use crate::groups::{CropStyle, GtBranch, SampleOptions};
use crate::jta::{Jta, JtaOptions};
use crate::loader::Source;
use crate::official::{OfficialJoints, OfficialOptions, OfficialPkl, annotation_path};
use crate::panoptic::{Panoptic, PanopticOptions};
use grouprec_image::decode::{Orientation, ReadOptions};

/// On-disk format of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DatasetFormat {
    /// Official GroupRec `annot/{train,test}.pkl` ([`crate::official`]).
    OfficialPkl,
    /// CMU Panoptic toolbox files ([`crate::panoptic`]).
    Panoptic,
    /// JTA `seq_*.json` / `.npy` ([`crate::jta`]).
    Jta,
    /// GigaCrowd / LargeCrowd ([`crate::gigacrowd`]).
    Gigacrowd,
    /// COCO person keypoints ([`crate::coco`]).
    Coco,
    /// CrowdPose ([`crate::coco`]).
    Crowdpose,
    /// Detections in the COCO results format ([`crate::detections`]).
    Detections,
    /// The trainer's synthetic crowd generator (not opened here).
    Synthetic,
}

impl DatasetFormat {
    /// The spelling in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::OfficialPkl => "official_pkl",
            Self::Panoptic => "panoptic",
            Self::Jta => "jta",
            Self::Gigacrowd => "gigacrowd",
            Self::Coco => "coco",
            Self::Crowdpose => "crowdpose",
            Self::Detections => "detections",
            Self::Synthetic => "synthetic",
        }
    }
}

fn default_split() -> Split {
    Split::Train
}
fn default_slots() -> usize {
    8
}
fn default_workers() -> usize {
    2
}
fn default_prefetch() -> usize {
    2
}
fn default_exif_orientation() -> bool {
    true
}
fn default_image_max_bytes() -> u64 {
    grouprec_image::DECODE_MAX_ALLOC
}

/// One dataset of a config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    /// Name used in reports, sample sources and the feature cache (`official_pkl`: also
    /// decides the 3D key, `Panoptic` / `JTA` exactly as the official loader).
    pub name: String,
    /// File format.
    pub format: DatasetFormat,
    /// Dataset directory (or, for `coco` / `crowdpose` / `detections`, the JSON file).
    pub root: PathBuf,
    /// Split (default `train`).
    #[serde(default = "default_split")]
    pub split: Split,
    /// Mixing proportion; unset everywhere = the official concatenation (default unset).
    #[serde(default)]
    pub weight: Option<f64>,
    /// Sequences (Panoptic, JTA) or scenes (GigaCrowd); default: the format's protocol (the
    /// four Panoptic evaluation sequences, every JTA / GigaCrowd file of the split).
    #[serde(default)]
    pub sequences: Option<Vec<String>>,
    /// Feature cache directory to take features from (default none: the file's own).
    #[serde(default)]
    pub cache_dir: Option<PathBuf>,
    /// Panoptic HD cameras (default `["00_16", "00_30"]`).
    #[serde(default)]
    pub cameras: Option<Vec<String>>,
    /// Panoptic 3D joint layout: `bev14` (default), `lsp14` or `panoptic_coco19`
    /// (`h36m17` is only in the official pkl).
    #[serde(default)]
    pub joints: Option<JointLayout>,
    /// JTA: keep frames whose number is a multiple of this (default: test 10, others 1).
    #[serde(default)]
    pub frame_step: Option<usize>,
    /// COCO / CrowdPose / detections image directory (default: the format's layout).
    #[serde(default)]
    pub images: Option<PathBuf>,
    /// `official_pkl`: which 3D key to read (default `auto` = by name, as officially).
    #[serde(default)]
    pub official_joints: OfficialJoints,
    /// Ground-truth branch of the samples (default: `smpl` / `joints` for `official_pkl` by
    /// its 3D key, `auto` for native formats).
    #[serde(default)]
    pub gt: Option<GtBranch>,
    /// Crop window of people without a stored one (default `cliff`; `spin` for the joint
    /// model).
    #[serde(default)]
    pub crop: CropStyle,
    /// Apply each image's EXIF orientation tag when decoding, as `cv2.imread` does (default
    /// `true`); `false` keeps the pixels as stored, for annotations made on them (see the
    /// module docs for which datasets that concerns).
    #[serde(default = "default_exif_orientation")]
    pub exif_orientation: bool,
    /// Most bytes the image decoder may allocate for one image (default 4 GiB,
    /// [`grouprec_image::DECODE_MAX_ALLOC`]: a gigapixel Panda image fits; a file whose header
    /// declares more is refused before decoding).
    #[serde(default = "default_image_max_bytes")]
    pub image_max_bytes: u64,
}

impl DatasetConfig {
    /// How this dataset's images are decoded (`exif_orientation`, `image_max_bytes`).
    pub fn read_options(&self) -> ReadOptions {
        ReadOptions {
            orientation: Orientation::from_flag(self.exif_orientation),
            max_alloc: self.image_max_bytes,
        }
    }
}

/// The `[data]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// The datasets (default none).
    #[serde(default)]
    pub datasets: Vec<DatasetConfig>,
    /// People per sample `N` (default 8, official).
    #[serde(default = "default_slots")]
    pub slots: usize,
    /// Loader worker threads (default 2; 0 = on the caller's thread).
    #[serde(default = "default_workers")]
    pub workers: usize,
    /// Batches each worker may have ready (default 2).
    #[serde(default = "default_prefetch")]
    pub prefetch: usize,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            datasets: Vec::new(),
            slots: default_slots(),
            workers: default_workers(),
            prefetch: default_prefetch(),
        }
    }
}

impl DataConfig {
    /// Parses the `[data]` table of a TOML document (other tables are ignored: the section
    /// lives inside training and evaluation configs); a document without `[data]` is the
    /// default config.
    pub fn from_toml(text: &str, source: &Path) -> Result<Self, DataError> {
        let doc: toml::Table = toml::from_str(text)
            .map_err(|e| DataError::Config(format!("{}: {e}", source.display())))?;
        match doc.get("data") {
            None => Ok(Self::default()),
            Some(v) => v
                .clone()
                .try_into()
                .map_err(|e| DataError::Config(format!("{}: [data]: {e}", source.display()))),
        }
    }

    /// Reads the `[data]` section of a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, DataError> {
        let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
        Self::from_toml(&text, path)
    }
}

/// The split name an official file has (`Val` is refused by [`annotation_path`]).
fn official_file(config: &DatasetConfig) -> Result<(PathBuf, PathBuf), DataError> {
    if config.root.extension().and_then(|e| e.to_str()) == Some("pkl") {
        // A file given directly: images relative to the dataset directory above `annot/`.
        let dir =
            config.root.parent().and_then(Path::parent).map_or_else(PathBuf::new, Path::to_owned);
        Ok((config.root.clone(), dir))
    } else {
        Ok((annotation_path(&config.root, config.split)?, config.root.clone()))
    }
}

/// Opens one configured dataset (the native feature cache is applied by [`open_source`]).
pub fn open_dataset(config: &DatasetConfig) -> Result<Arc<dyn Dataset>, DataError> {
    let name = config.name.clone();
    let split = config.split;
    Ok(match config.format {
        DatasetFormat::OfficialPkl => {
            let (file, image_root) = official_file(config)?;
            Arc::new(OfficialPkl::open(&OfficialOptions {
                name,
                split,
                file,
                image_root,
                joints: config.official_joints,
            })?)
        }
        DatasetFormat::Panoptic => Arc::new(Panoptic::open(&PanopticOptions {
            name,
            root: config.root.clone(),
            split,
            sequences: config.sequences.clone(),
            cameras: config.cameras.clone(),
            joints: config.joints.unwrap_or(JointLayout::Bev14),
            visibility: Default::default(),
        })?),
        DatasetFormat::Jta => Arc::new(Jta::open(&JtaOptions {
            name,
            root: config.root.clone(),
            split,
            sequences: config.sequences.clone(),
            frame_step: config.frame_step,
            protocol: None,
        })?),
        DatasetFormat::Gigacrowd => Arc::new(GigaCrowd::open(&GigaCrowdOptions {
            name,
            root: config.root.clone(),
            split,
            scenes: config.sequences.clone(),
        })?),
        DatasetFormat::Coco | DatasetFormat::Crowdpose => {
            Arc::new(CocoKeypoints::open(&CocoOptions {
                name,
                root: config.root.clone(),
                split,
                format: if config.format == DatasetFormat::Coco {
                    KeypointFormat::Coco
                } else {
                    KeypointFormat::CrowdPose
                },
                images: config.images.clone(),
            })?)
        }
        DatasetFormat::Detections => Arc::new(Detections::open(&DetectionsOptions {
            name,
            file: config.root.clone(),
            images: config.images.clone(),
            split,
        })?),
        DatasetFormat::Synthetic => {
            return Err(DataError::Config(format!(
                "{}: the synthetic format is generated by the trainer (grouprec-train), not read from disk",
                config.name
            )));
        }
    })
}

/// The sample options a configured dataset implies (chunks of `slots`; a loader with
/// `whole_frames` sets [`SampleOptions::whole_frames`] itself).
pub fn sample_options(config: &DatasetConfig, slots: usize, features: bool) -> SampleOptions {
    let branch = config.gt.unwrap_or(match config.format {
        DatasetFormat::OfficialPkl => match config.official_joints.resolve(&config.name) {
            OfficialJoints::H36m | OfficialJoints::Halpe => GtBranch::Joints,
            OfficialJoints::Smpl | OfficialJoints::Auto => GtBranch::Smpl,
        },
        _ => GtBranch::Auto,
    });
    SampleOptions {
        slots,
        whole_frames: false,
        branch,
        crop: config.crop,
        features,
        image: config.read_options(),
    }
}

/// A loader source for a configured dataset: the dataset (with features from its
/// `cache_dir` when set), its sample options and weight. `features`: whether samples carry
/// backbone features (head-only training) or not (crop batches).
pub fn open_source(
    config: &DatasetConfig,
    slots: usize,
    features: bool,
) -> Result<Source, DataError> {
    let mut dataset = open_dataset(config)?;
    if let Some(dir) = &config.cache_dir {
        let cache = crate::features::FeatureCache::open(dir, &config.name, config.split)?;
        dataset = Arc::new(crate::features::WithFeatures::new(dataset, Arc::new(cache)));
    }
    Ok(Source { dataset, sample: sample_options(config, slots, features), weight: config.weight })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_data_section_is_strict_and_every_default_is_written_out() {
        let text = r#"
            [train]
            epochs = 3
            [data]
            [[data.datasets]]
            name = "Panoptic"
            format = "official_pkl"
            root = "data/datasets/Panoptic"
        "#;
        let c = DataConfig::from_toml(text, Path::new("x.toml")).expect("parses");
        assert_eq!((c.slots, c.workers, c.prefetch), (8, 2, 2));
        let d = &c.datasets[0];
        assert_eq!(
            (d.split, d.weight, d.crop, d.official_joints),
            (Split::Train, None, CropStyle::Cliff, OfficialJoints::Auto)
        );
        assert!(d.exif_orientation);
        assert_eq!(sample_options(d, 8, true).image.orientation, Orientation::Apply);
        let stored = "[data]\n[[data.datasets]]\nname = \"c\"\nformat = \"coco\"\n\
                      root = \"c.json\"\nexif_orientation = false\n";
        let stored = DataConfig::from_toml(stored, Path::new("s.toml")).expect("parses");
        assert_eq!(stored.datasets[0].read_options().orientation, Orientation::Ignore);
        assert_eq!(d.read_options().max_alloc, grouprec_image::DECODE_MAX_ALLOC);
        let capped = "[data]\n[[data.datasets]]\nname = \"c\"\nformat = \"coco\"\n\
                      root = \"c.json\"\nimage_max_bytes = 1000\n";
        let capped = DataConfig::from_toml(capped, Path::new("s.toml")).expect("parses");
        assert_eq!(capped.datasets[0].read_options().max_alloc, 1000);
        assert_eq!(sample_options(d, 8, true).branch, GtBranch::Joints);
        let unknown = "[data]\nslot = 4\n";
        let err = DataConfig::from_toml(unknown, Path::new("y.toml"))
            .expect_err("unknown key")
            .to_string();
        assert!(err.contains("y.toml") && err.contains("slot"), "{err}");
        let bad = "[data]\n[[data.datasets]]\nname = \"a\"\nformat = \"csv\"\nroot = \".\"\n";
        assert!(DataConfig::from_toml(bad, Path::new("z.toml")).is_err());
        assert_eq!(
            DataConfig::from_toml("", Path::new("e.toml")).expect("empty"),
            DataConfig::default()
        );
        // Round trip through TOML.
        let back: toml::Table =
            toml::from_str(&toml::to_string(&c).expect("serialise")).expect("toml");
        let again: DataConfig = back.try_into().expect("deserialise");
        assert_eq!(again, c);
        let synthetic = DatasetConfig { format: DatasetFormat::Synthetic, ..d.clone() };
        // The example configs of every format parse.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/data");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).expect("configs/data") {
            let path = entry.expect("entry").path();
            let c = DataConfig::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(!c.datasets.is_empty(), "{}", path.display());
            n += 1;
        }
        assert!(n >= 7);
        assert!(matches!(open_dataset(&synthetic), Err(DataError::Config(_))));
    }
}
