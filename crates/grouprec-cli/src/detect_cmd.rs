//! The person detector as the commands use it: `infer --detector-weights …` and
//! `import-weights --arch yolox_*`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use burn::prelude::*;
use clap::{Args, ValueEnum};
use grouprec_detect::{Detector, DetectorImport, DetectorOptions, Preprocessing, YoloxConfig};
use grouprec_image::RgbImage;
use grouprec_infer::PersonBox;

/// YOLOX sizes (depth / width multipliers of the official exps).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum YoloxSize {
    /// 0.33 / 0.50.
    S,
    /// 0.67 / 0.75.
    M,
    /// 1.0 / 1.0.
    L,
    /// 1.33 / 1.25 (the official demo's ByteTrack weights).
    X,
}

impl YoloxSize {
    /// The configuration with `num_classes`.
    pub fn config(self, num_classes: usize) -> YoloxConfig {
        let c = match self {
            Self::S => YoloxConfig::yolox_s(),
            Self::M => YoloxConfig::yolox_m(),
            Self::L => YoloxConfig::yolox_l(),
            Self::X => YoloxConfig::yolox_x(),
        };
        c.with_num_classes(num_classes)
    }

    /// `yolox_s` … `yolox_x`.
    pub fn name(self) -> &'static str {
        match self {
            Self::S => "yolox_s",
            Self::M => "yolox_m",
            Self::L => "yolox_l",
            Self::X => "yolox_x",
        }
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

/// An input size `HxW`, e.g. `800x1440`.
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

/// The detector's options on the command line.
#[derive(Debug, Clone, Args)]
pub struct DetectorArgs {
    /// YOLOX checkpoint: ByteTrack's `bytetrack_x_mot17.pth.tar` (the official demo's), a COCO
    /// YOLOX `.pth` (80 classes, person = class 0), a bare state dict or official-key
    /// safetensors. The size (S/M/L/X) and classes are read from the file.
    #[arg(long)]
    pub detector_weights: Option<PathBuf>,
    /// Detector input size HxW (multiples of 32); the official demo's is 800x1440.
    #[arg(long, default_value = "800x1440")]
    pub detector_size: InputSize,
    /// Detector preprocessing.
    #[arg(long, value_enum, default_value = "auto")]
    pub detector_preprocessing: PreprocessingArg,
    #[command(flatten)]
    pub detector_layout: crate::layout::DetectorLayoutArgs,
}

/// A detector read from its checkpoint.
#[derive(Debug)]
pub struct LoadedDetector {
    /// The network and its settings.
    pub detector: Detector,
    /// What the import found.
    pub import: DetectorImport,
    /// The checkpoint.
    pub weights: Option<String>,
}

impl LoadedDetector {
    /// Reads `args.detector_weights` strictly.
    pub fn load(args: &DetectorArgs, device: &Device) -> anyhow::Result<Self> {
        let Some(path) = &args.detector_weights else { bail!("no --detector-weights given") };
        let options = DetectorOptions {
            preprocessing: match args.detector_preprocessing {
                PreprocessingArg::Auto => None,
                PreprocessingArg::Legacy => Some(Preprocessing::Legacy),
                PreprocessingArg::Raw => Some(Preprocessing::Raw),
            },
            input_hw: Some(args.detector_size.0),
        };
        let spec = args.detector_layout.spec(path);
        let (detector, import) = Detector::from_spec(&spec, options, device)
            .with_context(|| format!("detector weights {}", path.display()))?;
        let loaded = Self { detector, import, weights: Some(path.display().to_string()) };
        eprintln!("read {}: {}", path.display(), loaded.describe());
        Ok(loaded)
    }

    /// One line: size, classes, family, preprocessing, input size, import counts.
    pub fn describe(&self) -> String {
        let c = &self.import.config;
        let [h, w] = self.detector.input_hw;
        format!(
            "yolox (depth {}, width {}, {} classes; {:?}), {:?} preprocessing{}, input {h}x{w}; \
             {} tensors imported",
            c.depth,
            c.width,
            c.num_classes,
            self.import.kind,
            self.detector.preprocessing,
            if self.import.preprocessing_overridden { " (overridden)" } else { "" },
            self.import.weights.applied
        )
    }

    /// The demo's person boxes of one image.
    pub fn detect(&self, image: &RgbImage) -> anyhow::Result<Vec<PersonBox>> {
        Ok(self.detector.detect(image)?)
    }
}

/// `import-weights --arch yolox_*`: strict import into the size the file has (the flag must
/// agree), written as official-key safetensors.
pub fn import_detector(
    input: &Path,
    layout: &crate::layout::LayoutArgs,
    out: &Path,
    size: YoloxSize,
) -> anyhow::Result<()> {
    if out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        bail!(
            "{}: a detector is written as official-key .safetensors (what --detector-weights \
             reads fastest); name the output *.safetensors",
            out.display()
        );
    }
    let device = grouprec_device::flex();
    let args = DetectorArgs {
        detector_weights: Some(input.to_owned()),
        detector_size: InputSize(grouprec_detect::DEMO_INPUT_HW),
        detector_preprocessing: PreprocessingArg::Auto,
        detector_layout: crate::layout::DetectorLayoutArgs {
            detector_key: layout.key.clone(),
            detector_strip_prefix: layout.strip_prefix.clone(),
            detector_add_prefix: layout.add_prefix.clone(),
        },
    };
    let loaded = LoadedDetector::load(&args, &device)?;
    let found = loaded.import.config;
    let wanted = size.config(found.num_classes);
    if (found.depth, found.width) != (wanted.depth, wanted.width) {
        bail!(
            "{}: the file holds a YOLOX of depth {} / width {}, not {} ({} / {})",
            input.display(),
            found.depth,
            found.width,
            size.name(),
            wanted.depth,
            wanted.width
        );
    }
    let bytes = loaded.detector.model.export_safetensors()?;
    crate::output::create_parent(out)?;
    grouprec_io::write_atomic(out, &bytes)?;
    let shapes = loaded.detector.model.state_dict_shapes();
    let counters = shapes.iter().filter(|(k, _)| k.ends_with(".running_var")).count();
    println!(
        "wrote {} ({} official keys, {counters} of them BatchNorm counters)",
        out.display(),
        shapes.len() + counters
    );
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model_cmd::WeightsModel;

    #[test]
    fn import_weights_routes_yolox_names_to_the_detector_and_checks_the_size() {
        assert_eq!("yolox_x".parse::<WeightsModel>().unwrap(), WeightsModel::Yolox(YoloxSize::X));
        assert!(matches!("relation".parse::<WeightsModel>().unwrap(), WeightsModel::GroupRec(_)));
        let err = "yolox_q".parse::<WeightsModel>().unwrap_err();
        assert!(err.contains("yolox_s"), "{err}");
        assert_eq!("800x1440".parse::<InputSize>().unwrap(), InputSize([800, 1440]));
        assert!("800".parse::<InputSize>().is_err());

        let dir = std::env::temp_dir().join(format!("grouprec-detect-cmd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let device = grouprec_device::flex();
        let small = Detector::random(&YoloxSize::S.config(80), &device);
        let input = dir.join("yolox_s_coco.safetensors");
        std::fs::write(&input, small.model.export_safetensors().unwrap()).unwrap();
        let out = dir.join("out.safetensors");
        import_detector(&input, &Default::default(), &out, YoloxSize::S).unwrap();
        let written = std::fs::read(&out).unwrap();
        let st = safetensors::SafeTensors::deserialize(&written).unwrap();
        // Every state-dict entry plus one `num_batches_tracked` per BatchNorm.
        let shapes = small.model.state_dict_shapes();
        let counters = shapes.iter().filter(|(k, _)| k.ends_with(".running_var")).count();
        assert_eq!(st.len(), shapes.len() + counters);
        assert_eq!(counters, 74);
        let err = import_detector(&input, &Default::default(), &out, YoloxSize::X)
            .unwrap_err()
            .to_string();
        assert!(err.contains("not yolox_x"), "{err}");
        let err = import_detector(&input, &Default::default(), &dir.join("out.bpk"), YoloxSize::S)
            .unwrap_err();
        assert!(err.to_string().contains(".safetensors"), "{err}");
        // The family follows the classes: 80 → Megvii COCO, raw BGR preprocessing.
        let args = DetectorArgs {
            detector_weights: Some(input.clone()),
            detector_size: InputSize([64, 96]),
            detector_preprocessing: PreprocessingArg::Auto,
            detector_layout: Default::default(),
        };
        let loaded = LoadedDetector::load(&args, &device).unwrap();
        assert_eq!(loaded.detector.preprocessing, Preprocessing::Raw);
        assert_eq!(loaded.detector.input_hw, [64, 96]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
