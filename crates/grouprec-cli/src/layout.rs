//! Checkpoint layout options: where a file's state dict sits and how its keys are renamed,
//! turned into the checkpoint resolver's [`CheckpointSpec`] (one per checkpoint a command
//! reads).

use std::path::Path;

use clap::Args;
use grouprec_io::CheckpointSpec;

/// Layout of the checkpoint a command reads (`--weights`, `--init`, `import-weights IN`).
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
