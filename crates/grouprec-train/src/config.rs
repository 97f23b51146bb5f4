//! The training config file (TOML): a strict schema — unknown keys are errors naming the key,
//! every key has the default written here — and the command-line overrides users expect.
//!
//! ```toml
//! [run]          # name, output, seed, epochs, batch_size, device, mode, noise, body_model,
//!                # halpe, h36m
//! [model]        # grouprec_model::ModelConfig (model, scales, slots, feature_dim, …)
//! [losses]       # preset = "official" | "paper" | "none", [losses.weights] overrides
//! [optimizer]    # AdamW: lr, beta_1, beta_2, epsilon, weight_decay, clip_grad_norm
//! [schedule]     # kind = "sgdr" | "constant", restart_period, t_mult, min_lr
//! [checkpoint]   # every, keep, best_metric
//! [data]         # source = "synthetic" (+ [data.synthetic]) | "datasets" (+ [data.train] …)
//! ```

use std::path::{Path, PathBuf};

use grouprec_data::config::DataConfig;
use grouprec_losses::LossWeights;
use grouprec_model::ModelConfig;
use serde::{Deserialize, Serialize};

use crate::synthetic::SyntheticConfig;

/// Why a config cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a value of the wrong type (toml names the key, line
    /// and column).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message.
        message: String,
    },
    /// Values that parse but cannot be used together.
    #[error("{path}: {message}")]
    Invalid {
        /// The file (or `<overrides>`).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Which parameters train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainMode {
    /// The relation head on precomputed backbone features (what the official trainer does).
    HeadOnly,
    /// Backbone and head together on person crops (as the paper describes).
    EndToEnd,
}

/// Gumbel noise of the hyperedge selection during training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseMode {
    /// Sampled from the run's host RNG (the official code always samples).
    Sampled,
    /// Off (deterministic soft-max selection).
    Off,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Run name (used in logs). Default `"run"`.
    pub name: String,
    /// Output directory (logs, plots, checkpoints). Default `output/<name>`.
    pub output: Option<PathBuf>,
    /// Seed of the parameter initialisation, shuffling and Gumbel noise. Default 7 (the
    /// official `set_seed(7)`).
    pub seed: u64,
    /// Epochs to train. Default 20.
    pub epochs: usize,
    /// Samples (≤ N-person chunks, or whole frames in the `[model] relation =
    /// "neighbourhoods"` mode) per batch. Default 32 (official).
    pub batch_size: usize,
    /// Cut every training epoch into exactly this many batches of near-equal size instead of
    /// `batch_size` samples each (validation and test keep `batch_size`); the schedule then
    /// counts these steps. For comparing runs whose samples differ in size — chunks of 8
    /// people against whole crowds — at the same number of optimizer steps. Default unset.
    pub steps_per_epoch: Option<usize>,
    /// Device: `cpu`, `ndarray`, `flex` or `wgpu`. Default `cpu`.
    pub device: String,
    /// Default `head_only`.
    pub mode: TrainMode,
    /// Default `sampled`.
    pub noise: NoiseMode,
    /// SMPL body-model file (pkl / npz / safetensors); default: the bundled surrogate model.
    pub body_model: Option<PathBuf>,
    /// Halpe-26 regressor (`J_regressor_halpe.npy`) added to `body_model`, whose `.pkl` /
    /// `.npz` carry none; the same key as `[body_model] halpe` of an evaluation config.
    pub halpe: Option<PathBuf>,
    /// H36M-17 regressor (`J_regressor_h36m.npy`) added to `body_model` (the Panoptic
    /// validation joints); the same key as `[body_model] h36m` of an evaluation config.
    pub h36m: Option<PathBuf>,
    /// Plain progress lines per epoch when stderr is not a terminal. Default 4.
    pub progress_lines: usize,
    /// Held-out samples drawn into `<output>/scenes/scene_NN.png` after training (ground
    /// truth beside prediction, camera and top view; test split, else validation). Default 4;
    /// 0 = none.
    pub scene_pictures: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            name: "run".into(),
            output: None,
            seed: 7,
            epochs: 20,
            batch_size: 32,
            steps_per_epoch: None,
            device: "cpu".into(),
            mode: TrainMode::HeadOnly,
            noise: NoiseMode::Sampled,
            body_model: None,
            halpe: None,
            h36m: None,
            progress_lines: 4,
            scene_pictures: crate::scenes::DEFAULT_SCENES,
        }
    }
}

/// Loss-weight preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossPreset {
    /// [`LossWeights::official`].
    Official,
    /// [`LossWeights::paper`].
    Paper,
    /// Every weight 0; list the terms in `[losses.weights]`.
    None,
}

/// Per-term overrides of the preset (each key optional).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossOverrides {
    /// Rotation-matrix MSE.
    pub pose: Option<f64>,
    /// Betas MSE.
    pub betas: Option<f64>,
    /// 2D reprojection.
    pub keypoints_2d: Option<f64>,
    /// Vertex L1.
    pub vertices: Option<f64>,
    /// Pelvis-centred 3D joints.
    pub joints_3d: Option<f64>,
    /// Camera-frame 3D joints.
    pub joints_abs: Option<f64>,
    /// Bone-length symmetry.
    pub skeleton: Option<f64>,
    /// Mean ‖β‖.
    pub shape_reg: Option<f64>,
    /// The official crowd term (`Plane_Loss`).
    pub crowd_code: Option<f64>,
    /// The paper's crowd term (Eq. 12–13).
    pub crowd_paper: Option<f64>,
}

/// `[losses]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossesConfig {
    /// Default `official`.
    pub preset: LossPreset,
    /// Overrides on top of the preset.
    pub weights: LossOverrides,
}

impl Default for LossesConfig {
    fn default() -> Self {
        Self { preset: LossPreset::Official, weights: LossOverrides::default() }
    }
}

impl LossesConfig {
    /// The effective weights.
    pub fn weights(&self) -> LossWeights {
        let mut w = match self.preset {
            LossPreset::Official => LossWeights::official(),
            LossPreset::Paper => LossWeights::paper(),
            LossPreset::None => LossWeights::none(),
        };
        let o = &self.weights;
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut w.pose, o.pose);
        set(&mut w.betas, o.betas);
        set(&mut w.keypoints_2d, o.keypoints_2d);
        set(&mut w.vertices, o.vertices);
        set(&mut w.joints_3d, o.joints_3d);
        set(&mut w.joints_abs, o.joints_abs);
        set(&mut w.skeleton, o.skeleton);
        set(&mut w.shape_reg, o.shape_reg);
        set(&mut w.crowd_code, o.crowd_code);
        set(&mut w.crowd_paper, o.crowd_paper);
        w
    }
}

/// `[optimizer]`: AdamW (official: lr 1e-4, betas 0.9 / 0.999, ε 1e-8, weight decay 0.01).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizerConfig {
    /// Peak learning rate. Default 1e-4.
    pub lr: f64,
    /// Default 0.9.
    pub beta_1: f64,
    /// Default 0.999.
    pub beta_2: f64,
    /// Default 1e-8.
    pub epsilon: f64,
    /// Initial weight decay (the SGDR schedule rescales it per batch). Default 0.01.
    pub weight_decay: f64,
    /// Clip the global gradient norm to this value; absent = no clipping (official).
    pub clip_grad_norm: Option<f64>,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
            weight_decay: 0.01,
            clip_grad_norm: None,
        }
    }
}

/// Learning-rate schedule kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScheduleKind {
    /// The official `CyclicLRWithRestarts` (cosine, warm restarts, weight decay rescaled).
    Sgdr,
    /// Constant lr and weight decay.
    Constant,
}

/// `[schedule]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScheduleSection {
    /// Default `sgdr`.
    pub kind: ScheduleKind,
    /// First restart period in epochs. Default 10.
    pub restart_period: f64,
    /// Period multiplier at each restart. Default 2.
    pub t_mult: f64,
    /// Floor of the learning rate. Default 1e-7.
    pub min_lr: f64,
}

impl Default for ScheduleSection {
    fn default() -> Self {
        Self { kind: ScheduleKind::Sgdr, restart_period: 10.0, t_mult: 2.0, min_lr: 1e-7 }
    }
}

/// Validation metric that picks the best checkpoint (lower is better).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BestMetric {
    /// MPJPE (LSP-14, hip-aligned), mm.
    Mpjpe,
    /// PA-MPJPE, mm.
    PaMpjpe,
    /// Mean training-step loss of the epoch (when there is no validation split).
    TrainLoss,
}

/// `[checkpoint]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Write a checkpoint every this many epochs (the last epoch always). Default 1.
    pub every: usize,
    /// Keep the newest this many epoch checkpoints (0 = all; `best/` is kept apart). Default 3.
    pub keep: usize,
    /// Default `mpjpe`.
    pub best_metric: BestMetric,
}

impl Default for CheckpointConfig {
    fn default() -> Self {
        Self { every: 1, keep: 3, best_metric: BestMetric::Mpjpe }
    }
}

/// `[data.synthetic]`: the embedded synthetic crowds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticData {
    /// Training scenes. Default 300.
    pub train_scenes: usize,
    /// Validation scenes (best-checkpoint metric). Default 30.
    pub val_scenes: usize,
    /// Held-out test scenes (final table). Default 60.
    pub test_scenes: usize,
    /// Seed of the scenes (independent of `run.seed`, so models see the same data). Default 1.
    pub seed: u64,
    /// The generator (`[data.synthetic.generator]`).
    pub generator: SyntheticConfig,
}

impl Default for SyntheticData {
    fn default() -> Self {
        Self {
            train_scenes: 300,
            val_scenes: 30,
            test_scenes: 60,
            seed: 1,
            generator: SyntheticConfig::default(),
        }
    }
}

/// Where the samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DataSourceKind {
    /// `[data.synthetic]`.
    Synthetic,
    /// Dataset readers (`[data.train]`, `[data.val]`, `[data.test]`).
    Datasets,
    /// The synthetic crowds (`[data.synthetic]`) rendered as photos (`[data.rendered]`),
    /// read back as official annotation files: end-to-end training from pixels.
    Rendered,
}

/// `[data]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataSection {
    /// Default `synthetic`.
    pub source: DataSourceKind,
    /// The synthetic crowds.
    pub synthetic: SyntheticData,
    /// How `source = "rendered"` draws them.
    pub rendered: crate::rendered::RenderedData,
    /// Training datasets (`[data.train]` + `[[data.train.datasets]]`, the data crate's
    /// schema: format, root, split, weight, cache_dir, …), shuffled (mixed by weight).
    pub train: DataConfig,
    /// Validation datasets (best checkpoint), in order.
    pub val: DataConfig,
    /// Test datasets (final table), in order.
    pub test: DataConfig,
}

impl Default for DataSection {
    fn default() -> Self {
        Self {
            source: DataSourceKind::Synthetic,
            synthetic: SyntheticData::default(),
            rendered: crate::rendered::RenderedData::default(),
            train: DataConfig::default(),
            val: DataConfig::default(),
            test: DataConfig::default(),
        }
    }
}

/// A whole training config.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// `[run]`.
    pub run: RunConfig,
    /// `[model]`.
    pub model: ModelConfig,
    /// `[losses]`.
    pub losses: LossesConfig,
    /// `[optimizer]`.
    pub optimizer: OptimizerConfig,
    /// `[schedule]`.
    pub schedule: ScheduleSection,
    /// `[checkpoint]`.
    pub checkpoint: CheckpointConfig,
    /// `[data]`.
    pub data: DataSection,
}

/// Command-line values that replace the file's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// `--output DIR`.
    pub output: Option<PathBuf>,
    /// `--device NAME`.
    pub device: Option<String>,
    /// `--epochs N`.
    pub epochs: Option<usize>,
    /// `--seed N`.
    pub seed: Option<u64>,
    /// `--ablation individual`: the no-graph model of Table 5 on the same data.
    pub individual: bool,
}

impl TrainConfig {
    /// Parses a config from TOML text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string() })?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Reads and parses a config file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { path: path.to_owned(), source })?;
        // Every key has a default, so an empty file would start the default run; a config
        // file with nothing in it is a failed copy or download, not a request for defaults.
        if text.trim().is_empty() {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                message: "the config file is empty (write at least a [run] table)".to_owned(),
            });
        }
        Self::from_toml(&text, path)
    }

    /// The config as TOML (what a checkpoint records).
    pub fn to_toml(&self) -> String {
        // Every field is a plain value, a table or an Option; serialisation cannot fail.
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# unserialisable config: {e}"))
    }

    /// Applies command-line overrides and validates again (unchanged on error).
    pub fn apply(&mut self, o: &Overrides) -> Result<(), ConfigError> {
        let mut next = self.clone();
        next.apply_unchecked(o);
        next.validate(Path::new("<command line>"))?;
        *self = next;
        Ok(())
    }

    fn apply_unchecked(&mut self, o: &Overrides) {
        if let Some(v) = &o.output {
            self.run.output = Some(v.clone());
        }
        if let Some(v) = &o.device {
            self.run.device = v.clone();
        }
        if let Some(v) = o.epochs {
            self.run.epochs = v;
        }
        if let Some(v) = o.seed {
            self.run.seed = v;
        }
        if o.individual {
            self.model.individual = true;
            self.model.scales.clear();
            self.run.name = format!("{}-individual", self.run.name);
            if let Some(out) = &self.run.output
                && o.output.is_none()
            {
                let mut s = out.clone().into_os_string();
                s.push("-individual");
                self.run.output = Some(s.into());
            }
        }
    }

    /// The output directory.
    pub fn output_dir(&self) -> PathBuf {
        self.run.output.clone().unwrap_or_else(|| Path::new("output").join(&self.run.name))
    }

    /// Checks values that parse but cannot work together.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |message: String| Err(ConfigError::Invalid { path: path.to_owned(), message });
        if let Err(e) = self.model.validate() {
            return bad(format!("[model]: {e}"));
        }
        if self.run.batch_size == 0 {
            return bad("[run] batch_size must be ≥ 1".into());
        }
        if self.run.steps_per_epoch == Some(0) {
            return bad(
                "[run] steps_per_epoch must be ≥ 1 (omit it for batches of batch_size)".into()
            );
        }
        if self.run.body_model.is_none() && (self.run.halpe.is_some() || self.run.h36m.is_some()) {
            return bad("[run] halpe / h36m need [run] body_model: they are added to that file \
                 (the bundled surrogate has its own regressors)"
                .into());
        }
        if self.run.device.parse::<grouprec_device::DeviceName>().is_err() {
            return bad(format!(
                "[run] device = {:?}: expected cpu, ndarray, flex, wgpu or cuda",
                self.run.device
            ));
        }
        let o = &self.optimizer;
        if !(o.lr > 0.0 && o.lr.is_finite() && (0.0..1.0).contains(&o.beta_1)) {
            return bad(format!("[optimizer] lr = {} / beta_1 = {} out of range", o.lr, o.beta_1));
        }
        if !(0.0..1.0).contains(&o.beta_2) || o.epsilon <= 0.0 || o.weight_decay < 0.0 {
            return bad("[optimizer] beta_2 in [0, 1), epsilon > 0, weight_decay ≥ 0".into());
        }
        if o.clip_grad_norm.is_some_and(|c| c <= 0.0) {
            return bad("[optimizer] clip_grad_norm must be > 0 (omit it for no clipping)".into());
        }
        let s = &self.schedule;
        if s.restart_period <= 0.0 || s.t_mult < 1.0 || s.min_lr < 0.0 || s.min_lr > o.lr {
            return bad(format!(
                "[schedule] restart_period > 0, t_mult ≥ 1, 0 ≤ min_lr ≤ lr (got {}, {}, {})",
                s.restart_period, s.t_mult, s.min_lr
            ));
        }
        if self.checkpoint.every == 0 {
            return bad("[checkpoint] every must be ≥ 1".into());
        }
        match self.data.source {
            DataSourceKind::Synthetic => {
                let d = &self.data.synthetic;
                if d.generator.feature_dim != self.model.feature_dim {
                    return bad(format!(
                        "[data.synthetic.generator] feature_dim = {} but [model] feature_dim = {}",
                        d.generator.feature_dim, self.model.feature_dim
                    ));
                }
                if d.train_scenes == 0 {
                    return bad("[data.synthetic] train_scenes must be ≥ 1".into());
                }
                if self.run.mode == TrainMode::EndToEnd {
                    return bad(
                        "[run] mode = \"end_to_end\" needs images: the synthetic source gives \
                         features only"
                            .into(),
                    );
                }
            }
            DataSourceKind::Rendered => {
                if self.data.synthetic.train_scenes == 0 {
                    return bad("[data.synthetic] train_scenes must be ≥ 1".into());
                }
                if self.run.mode == TrainMode::HeadOnly {
                    return bad(
                        "[data] source = \"rendered\" gives photos, not features: use [run] \
                         mode = \"end_to_end\""
                            .into(),
                    );
                }
                if !(1..=8).contains(&self.data.rendered.ssaa) {
                    return bad("[data.rendered] ssaa must be in 1..=8".into());
                }
            }
            DataSourceKind::Datasets => {
                if self.data.train.datasets.is_empty() {
                    return bad("[data] source = \"datasets\" needs [[data.train.datasets]]".into());
                }
                for (name, d) in [
                    ("train", &self.data.train),
                    ("val", &self.data.val),
                    ("test", &self.data.test),
                ] {
                    // Chunks: the loader's chunk size is the model's graph size. Whole
                    // frames (neighbourhoods): the loader does not cut, the model's `slots`
                    // is the neighbourhood size — a different `[data] slots` would mean
                    // nothing, so it is refused too.
                    if !d.datasets.is_empty() && d.slots != self.model.slots {
                        return bad(format!(
                            "[data.{name}] slots = {} but [model] slots = {} ({})",
                            d.slots,
                            self.model.slots,
                            if self.model.relation.whole_frames() {
                                "relation = \"neighbourhoods\": samples are whole frames and \
                                 slots is the neighbourhood size; leave [data] slots at it"
                            } else {
                                "the loader's chunks are the model's graphs"
                            }
                        ));
                    }
                }
                if self.run.mode == TrainMode::HeadOnly && self.model.feature_dim != 2048 {
                    return bad(format!(
                        "[model] feature_dim = {}: dataset features are the backbones' 2048-d",
                        self.model.feature_dim
                    ));
                }
            }
        }
        if self.run.mode == TrainMode::EndToEnd && self.model.backbone().ok().flatten().is_none() {
            return bad("[run] mode = \"end_to_end\" trains a backbone: use model = \"relation\" \
                 (HRNet-W48 or backbone = \"resnet50\") or \"relation_joint\""
                .into());
        }
        if self.run.mode == TrainMode::HeadOnly && self.model.backbone().ok().flatten().is_some() {
            return bad(format!(
                "[run] mode = \"head_only\" trains on features, but model {} has a backbone \
                 (use model = \"relation_head\" or mode = \"end_to_end\")",
                self.model.model
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<TrainConfig, ConfigError> {
        TrainConfig::from_toml(text, Path::new("t.toml"))
    }

    const SMALL: &str = "[model]\nfeature_dim = 64\n[data.synthetic.generator]\nfeature_dim = 64\n";

    #[test]
    fn defaults_are_the_official_setting() {
        let c = parse("[model]\nfeature_dim = 2048\n").expect("defaults");
        assert_eq!(c.run.seed, 7);
        assert_eq!(c.run.batch_size, 32);
        assert_eq!(c.optimizer, OptimizerConfig::default());
        assert_eq!((c.optimizer.lr, c.optimizer.weight_decay), (1e-4, 0.01));
        assert_eq!(
            (c.schedule.restart_period, c.schedule.t_mult, c.schedule.min_lr),
            (10.0, 2.0, 1e-7)
        );
        assert_eq!(c.losses.weights(), LossWeights::official());
        assert_eq!(c.output_dir(), Path::new("output/run"));
    }

    #[test]
    fn unknown_keys_and_wrong_types_name_the_key() {
        let e = parse("[run]\nepoch = 3\n").expect_err("unknown").to_string();
        assert!(e.contains("t.toml") && e.contains("epoch"), "{e}");
        let e = parse("[optimizer]\nlr = \"fast\"\n").expect_err("type").to_string();
        assert!(e.contains("lr") || e.contains("string"), "{e}");
        let e = parse("[losses.weights]\nvertex = 1.0\n").expect_err("unknown term").to_string();
        assert!(e.contains("vertex"), "{e}");
        let e = parse("[model]\nscales = [1, 9]\n").expect_err("invalid").to_string();
        assert!(e.contains("[model]") && e.contains('9'), "{e}");
        let e = parse("[run]\ndevice = \"tpu\"\n").expect_err("device").to_string();
        assert!(e.contains("tpu"), "{e}");
        let e = TrainConfig::from_file(Path::new("/nonexistent/x.toml")).expect_err("missing");
        assert!(e.to_string().contains("/nonexistent/x.toml"), "{e}");
        // the synthetic features must match the head's input width
        let e = parse("[model]\nfeature_dim = 64\n").expect_err("dims").to_string();
        assert!(e.contains("feature_dim = 2048") && e.contains("64"), "{e}");
    }

    #[test]
    fn overrides_and_loss_presets() {
        let mut c = parse(&format!(
            "{SMALL}[run]\nname = \"demo\"\noutput = \"out/demo\"\n[losses]\npreset = \"paper\"\n[losses.weights]\nvertices = 2.5\n"
        ))
        .expect("parse");
        let w = c.losses.weights();
        assert_eq!(w.vertices, 2.5);
        assert_eq!(w.keypoints_2d, LossWeights::paper().keypoints_2d);
        c.apply(&Overrides {
            epochs: Some(3),
            seed: Some(9),
            individual: true,
            ..Default::default()
        })
        .expect("apply");
        assert_eq!((c.run.epochs, c.run.seed), (3, 9));
        assert!(c.model.individual && c.model.scales.is_empty());
        assert_eq!(c.output_dir(), Path::new("out/demo-individual"));
        // round trip through the TOML a checkpoint records
        let back = TrainConfig::from_toml(&c.to_toml(), Path::new("x")).expect("round trip");
        assert_eq!(back, c);
        let before = c.clone();
        let e = c
            .apply(&Overrides { device: Some("gpu0".into()), ..Default::default() })
            .expect_err("bad device");
        assert!(e.to_string().contains("gpu0"));
        assert_eq!(c, before, "a failed override leaves the config unchanged");
    }

    #[test]
    fn the_relation_mode_round_trips_and_keeps_the_slot_check() {
        let c = parse(&format!(
            "{SMALL}[run]\nsteps_per_epoch = 7\n[model]\nrelation = \"neighbourhoods\"\n"
        ));
        // [model] twice is a TOML error: write the table once
        assert!(c.is_err());
        let text = "[run]\nsteps_per_epoch = 7\n[model]\nfeature_dim = 64\n\
                    relation = \"neighbourhoods\"\n[data.synthetic.generator]\nfeature_dim = 64\n";
        let c = parse(text).expect("neighbourhoods");
        assert_eq!(c.model.relation, grouprec_model::RelationMode::Neighbourhoods);
        assert_eq!(c.run.steps_per_epoch, Some(7));
        let back = TrainConfig::from_toml(&c.to_toml(), Path::new("x")).expect("round trip");
        assert_eq!(back, c);
        assert!(c.to_toml().contains("relation = \"neighbourhoods\""), "{}", c.to_toml());
        let default = parse(SMALL).expect("default");
        assert_eq!(default.model.relation, grouprec_model::RelationMode::Chunks);
        assert!(TrainConfig::from_toml(&default.to_toml(), Path::new("x")).is_ok());
        let e = parse(&text.replace("\"neighbourhoods\"", "\"clusters\"")).expect_err("bad mode");
        assert!(e.to_string().contains("clusters"), "{e}");
        let e = parse(&text.replace("= 7", "= 0")).expect_err("zero steps").to_string();
        assert!(e.contains("steps_per_epoch"), "{e}");
        // [data] slots must still be [model] slots in both modes (datasets)
        let datasets = |relation: &str| {
            format!(
                "[model]\nrelation = \"{relation}\"\n[data]\nsource = \"datasets\"\n\
                 [data.train]\nslots = 4\n[[data.train.datasets]]\nname = \"a\"\n\
                 format = \"coco\"\nroot = \"a.json\"\n"
            )
        };
        for relation in ["chunks", "neighbourhoods"] {
            let e = parse(&datasets(relation)).expect_err("slots").to_string();
            assert!(e.contains("[data.train] slots = 4 but [model] slots = 8"), "{e}");
        }
    }

    #[test]
    fn the_shipped_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let demo = TrainConfig::from_file(&dir.join("demo.toml")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(demo.data.source, DataSourceKind::Synthetic);
        let official = TrainConfig::from_file(&dir.join("official_relation_head.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(official.data.train.datasets.len(), 5);
        assert_eq!(official.model, ModelConfig { ..official.model.clone() });
        assert_eq!(official.losses.weights(), LossWeights::official());
        let paper = TrainConfig::from_file(&dir.join("paper_resnet50_e2e.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(paper.run.mode, TrainMode::EndToEnd);
        assert_eq!(paper.losses.weights(), LossWeights::paper());
        let rendered = TrainConfig::from_file(&dir.join("rendered_demo.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rendered.data.source, DataSourceKind::Rendered);
        assert_eq!(
            rendered.model.backbone().ok().flatten(),
            Some(grouprec_model::BackboneKind::Resnet18)
        );
        // One cosine cycle over the whole run: the learning rate anneals to its floor at the
        // last epoch, which is where the rendered demo's descent happens.
        assert_eq!(rendered.schedule.restart_period, rendered.run.epochs as f64);
    }

    #[test]
    fn the_body_model_takes_the_eval_configs_regressor_keys() {
        let c = parse(&format!(
            "{SMALL}[run]\nbody_model = \"SMPL_NEUTRAL.pkl\"\nhalpe = \"J_regressor_halpe.npy\"\n\
             h36m = \"J_regressor_h36m.npy\"\n"
        ))
        .expect("regressors");
        assert_eq!(c.run.halpe.as_deref(), Some(Path::new("J_regressor_halpe.npy")));
        assert_eq!(c.run.h36m.as_deref(), Some(Path::new("J_regressor_h36m.npy")));
        // what a checkpoint records reads back the same
        assert_eq!(TrainConfig::from_toml(&c.to_toml(), Path::new("x")).expect("round trip"), c);
        let e = parse(&format!("{SMALL}[run]\nhalpe = \"J_regressor_halpe.npy\"\n"))
            .expect_err("a regressor without a body model")
            .to_string();
        assert!(e.contains("t.toml") && e.contains("[run] body_model"), "{e}");
    }

    #[test]
    fn the_training_body_model_carries_the_configured_regressors() {
        let dir = std::env::temp_dir().join(format!("grouprec-train-regs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        // A body-model file without regressors, as SMPL's .pkl is, and a Halpe regressor whose
        // joint j is vertex j (a weight the surrogate's own regressor does not have).
        let mut bare = grouprec_smpl::BodyModel::surrogate();
        let nv = bare.data.num_vertices;
        let own_halpe = bare.halpe.take().expect("the surrogate has a Halpe regressor");
        bare.h36m = None;
        let body_path = dir.join("bare.safetensors");
        grouprec_smpl::load::save_safetensors(&bare, &body_path).expect("save");
        let mut weights = vec![0f32; 26 * nv];
        for j in 0..26 {
            weights[j * nv + j] = 1.0;
        }
        let halpe_path = dir.join("halpe.npy");
        grouprec_data::fixtures::write_npy_f32(&halpe_path, &[26, nv as u64], &weights)
            .expect("npy");
        let mut c = parse(SMALL).expect("config");
        c.run.body_model = Some(body_path.clone());
        let body = crate::trainer::body_model(&c).expect("body");
        assert!(body.halpe.is_none() && body.h36m.is_none());
        c.run.halpe = Some(halpe_path);
        let body = crate::trainer::body_model(&c).expect("body");
        let halpe = body.halpe.expect("the [run] halpe regressor is loaded");
        assert_eq!((halpe.num_joints, halpe.num_vertices), (26, nv));
        assert_eq!(halpe.weights[3 * nv + 3], 1.0);
        assert_ne!(halpe.weights, own_halpe.weights);
        // a regressor of the wrong width names its file
        let wrong = dir.join("wrong.npy");
        grouprec_data::fixtures::write_npy_f32(&wrong, &[17, 10], &[0.0; 170]).expect("npy");
        c.run.h36m = Some(wrong);
        let e = crate::trainer::body_model(&c).expect_err("shape").to_string();
        assert!(e.contains("wrong.npy"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
