//! `grouprec model info`, `grouprec import-weights`, `grouprec export-weights`: parameter
//! counts of the presets, and official checkpoints ↔ burn records ↔ official safetensors.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use burn::module::Module;
use clap::{Args, Subcommand};
use grouprec_io::{CheckpointError, CheckpointSpec};
use grouprec_model::model::{
    BackboneKind, HRNET_W48_PARAMS, OFFICIAL_SMPL_BUFFER_PARAMS, Preset, RESNET50_PARAMS, presets,
};
use grouprec_model::{
    Backbone, GroupRec, ImportReport, ModelConfig, ModelKind, RelationHead, WeightsError,
};

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Parameter counts of the paper's Table 5 presets and the official heads, beside the
    /// counts of the official PyTorch models.
    #[command(after_help = "Examples:\n  \
        grouprec model info\n  \
        grouprec model info --preset relation_joint\n  \
        grouprec model info --config my_model.toml")]
    Info {
        /// Show only this preset, with its per-module breakdown (individual, 1, 1,3, 1,3,5,
        /// 1,2,3,5, 1,3,5,11, relation_head, relation, relation_joint).
        #[arg(long, conflicts_with = "config")]
        preset: Option<String>,
        /// Show a model config file (TOML, see `ModelConfig`) instead, with its breakdown.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

/// Reads a model config file (TOML, strict: unknown keys are errors) and validates it.
pub fn read_config(path: &Path) -> anyhow::Result<ModelConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config: ModelConfig =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    config.validate().with_context(|| format!("checking {}", path.display()))?;
    Ok(config)
}

/// The `--arch` of the weight commands: a GroupRec model type or a YOLOX detector size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightsModel {
    /// `relation_head`, `relation`, `relation_joint`.
    GroupRec(ModelKind),
    /// `yolox_s`, `yolox_m`, `yolox_l`, `yolox_x`.
    Yolox(crate::detect_cmd::YoloxSize),
}

impl std::str::FromStr for WeightsModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        use crate::detect_cmd::YoloxSize;
        let sizes = [YoloxSize::S, YoloxSize::M, YoloxSize::L, YoloxSize::X];
        if let Some(size) = sizes.into_iter().find(|z| z.name() == s) {
            return Ok(Self::Yolox(size));
        }
        s.parse::<ModelKind>()
            .map(Self::GroupRec)
            .map_err(|e| format!("{e} (or a detector: yolox_s, yolox_m, yolox_l, yolox_x)"))
    }
}

/// Which architecture a weight file is read into (the head, or the full model when the file
/// holds `backbone.*` keys too).
#[derive(Debug, Args)]
pub struct Architecture {
    /// What the file holds: a GroupRec architecture (relation_head, relation, relation_joint:
    /// its head or full model) or a YOLOX detector (yolox_s, yolox_m, yolox_l, yolox_x).
    #[arg(long, alias = "model", default_value = "relation_head")]
    pub arch: WeightsModel,
    /// A named preset instead (e.g. an ablation of Table 5); overrides --arch.
    #[arg(long, conflicts_with = "config")]
    preset: Option<String>,
    /// A model config file (TOML) instead; overrides --arch.
    #[arg(long)]
    config: Option<PathBuf>,
}

impl Architecture {
    /// An architecture for `model` with no preset.
    #[cfg(test)]
    pub fn official(model: ModelKind) -> Self {
        Self { arch: WeightsModel::GroupRec(model), preset: None, config: None }
    }

    /// The model configuration selected.
    pub fn model_config(&self) -> anyhow::Result<ModelConfig> {
        Ok(match (&self.preset, &self.config) {
            (Some(name), _) => ModelConfig::preset(name)?,
            (None, Some(path)) => read_config(path)?,
            (None, None) => match self.arch {
                WeightsModel::GroupRec(kind) => ModelConfig::official(kind),
                WeightsModel::Yolox(size) => {
                    anyhow::bail!("{} is a detector, not a GroupRec model", size.name())
                }
            },
        })
    }

    /// The head configuration selected.
    #[cfg(test)]
    pub fn head_config(&self) -> anyhow::Result<grouprec_model::RelationHeadConfig> {
        Ok(self.model_config()?.relation_head()?)
    }
}

fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn scales(config: &ModelConfig) -> String {
    if config.individual || config.scales.is_empty() {
        "-".to_owned()
    } else {
        config.scales.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
    }
}

/// The backbones' trainable parameters, counted from the `grouprec-backbone` modules.
#[derive(Debug, Clone, Copy)]
struct BackboneCounts {
    resnet50: usize,
    hrnet_w48: usize,
}

impl BackboneCounts {
    fn count(device: &burn::prelude::Device) -> Self {
        let n = |kind| Backbone::new(kind, device).trainable_params();
        Self { resnet50: n(BackboneKind::Resnet50), hrnet_w48: n(BackboneKind::HrnetW48) }
    }

    fn of(self, kind: BackboneKind) -> usize {
        match kind {
            BackboneKind::Resnet50 => self.resnet50,
            BackboneKind::HrnetW48 => self.hrnet_w48,
        }
    }
}

/// One table row: our count of the preset's head beside the official model's.
fn row(p: &Preset, head: &RelationHead, backbones: BackboneCounts) -> String {
    let ours = head.num_params();
    let ok = |a: usize, b: usize| if a == b { "ok" } else { "DIFFERS" };
    // A config file that equals no preset has no reference count (0).
    let (spec_head, head_ok) = match p.spec_head_params {
        0 => ("-".to_owned(), "-"),
        n => (thousands(n), ok(ours, n)),
    };
    let spec_total = p.spec_total.map_or("-".to_owned(), |(b, n)| {
        let ours_total = ours + backbones.of(b);
        format!("{} ({}, {})", thousands(n), b.name(), ok(ours_total, n))
    });
    let paper = p.paper_millions.map_or("-".to_owned(), |m| format!("{m:.2}M"));
    let backbone = p.config.backbone().ok().flatten().map_or("none", |b| b.name());
    format!(
        "{:<15} {:<15} {:<10} {:<9} {:>11} {:>15} {:<7} {:>12} {:>12}  {:<32} {:>7}",
        p.name,
        p.config.model.name(),
        backbone,
        scales(&p.config),
        thousands(ours),
        spec_head,
        head_ok,
        thousands(ours + backbones.resnet50),
        thousands(ours + backbones.hrnet_w48),
        spec_total,
        paper,
    )
}

fn breakdown(head: &RelationHead) {
    let line = |name: &str, n: usize| println!("  {name:<40} {:>11}", thousands(n));
    line("project", head.project.num_params());
    line("project1", head.project1.num_params());
    if let Some(m) = &head.past_encoder.interaction {
        line("past_encoder.interaction (1)", m.num_params());
    }
    for (i, m) in head.past_encoder.interaction_hyper.iter().enumerate() {
        let k = head.config.active_scales().get(i).copied().unwrap_or(0);
        let name =
            format!("past_encoder.{} (K = {k})", grouprec_model::weights::hyper_module_name(i));
        line(&name, m.num_params());
    }
    let [_, d_out] = head.head.fc.weight.dims();
    line(&format!("head (-> {d_out})"), head.head.num_params());
    if let Some(m) = &head.shape_head {
        line("shape_head (-> 10)", m.num_params());
    }
    line("cam_head (-> 3)", head.cam_head.num_params());
    line("total", head.num_params());
}

fn info(preset: Option<&str>, config: Option<&Path>) -> anyhow::Result<()> {
    let device = grouprec_device::flex();
    let mut all = presets();
    if let Some(path) = config {
        let config = read_config(path)?;
        // A config file is compared with the preset it equals, if any (else no reference).
        let reference = all.iter().find(|p| p.config == config).cloned();
        all = vec![Preset {
            name: "(config file)",
            description: "model config file",
            config,
            ..reference.unwrap_or(Preset {
                name: "",
                description: "",
                config: ModelConfig::default(),
                spec_head_params: 0,
                spec_total: None,
                paper_millions: None,
            })
        }];
    }
    let selected: Vec<&Preset> = match preset {
        Some(name) => {
            let p = all.iter().find(|p| p.name == name).with_context(|| {
                let names: Vec<&str> = all.iter().map(|p| p.name).collect();
                format!("unknown preset {name:?}; known: {}", names.join(", "))
            })?;
            vec![p]
        }
        None => all.iter().collect(),
    };
    let backbones = BackboneCounts::count(&device);
    let ok = |a: usize, b: usize| if a == b { "ok" } else { "DIFFERS" };
    println!(
        "parameter counts: ours = counted from the burn modules; official = counted from the \
         official PyTorch model constructors"
    );
    println!(
        "backbones counted from the grouprec-backbone modules (BN running statistics excluded): \
         ResNet-50 {} (no fc; official {}, {}), HRNet-W48 {} (no classifier; official {}, {})",
        thousands(backbones.resnet50),
        thousands(RESNET50_PARAMS),
        ok(backbones.resnet50, RESNET50_PARAMS),
        thousands(backbones.hrnet_w48),
        thousands(HRNET_W48_PARAMS),
        ok(backbones.hrnet_w48, HRNET_W48_PARAMS),
    );
    println!(
        "the official SMPL-kind checkpoints also register smpl.pose/smpl.shape ({} values, no \
         weights), not counted here\n",
        OFFICIAL_SMPL_BUFFER_PARAMS
    );
    println!(
        "{:<15} {:<15} {:<10} {:<9} {:>11} {:>15} {:<7} {:>12} {:>12}  {:<32} {:>7}",
        "preset",
        "model",
        "backbone",
        "scales",
        "head (ours)",
        "head (official)",
        "match",
        "+ ResNet-50",
        "+ HRNet-W48",
        "official total (backbone, match)",
        "paper"
    );
    for p in &selected {
        let head = p.config.relation_head()?.init(&device);
        println!("{}", row(p, &head, backbones));
    }
    if let [p] = selected.as_slice() {
        println!("\n{}: {}", p.name, p.description);
        breakdown(&p.config.relation_head()?.init(&device));
    }
    println!(
        "\npaper = Table 5 (GigaCrowd, ResNet-50); its 29.17M for (1,3) is read as a typo for \
         28.17M, the official model's count for that configuration"
    );
    Ok(())
}

pub fn run(command: ModelCommand) -> anyhow::Result<()> {
    match command {
        ModelCommand::Info { preset, config } => info(preset.as_deref(), config.as_deref()),
    }
}

/// Weights read by the two weight commands: a head-only file, or a full model (backbone +
/// head) for the models that have a backbone.
#[derive(Debug)]
pub enum Loaded {
    /// The relation head alone.
    Head(Box<RelationHead>),
    /// A full `relation` / `relation_joint` model.
    Full(Box<GroupRec>),
}

impl Loaded {
    fn num_params(&self) -> usize {
        match self {
            Self::Head(h) => h.num_params(),
            Self::Full(m) => m.num_params(),
        }
    }

    fn save_burnpack(&self, out: &Path) -> Result<(), WeightsError> {
        match self {
            Self::Head(h) => h.save_burnpack(out),
            Self::Full(m) => m.save_burnpack(out),
        }
    }

    fn save_safetensors(&self, out: &Path) -> Result<(), WeightsError> {
        match self {
            Self::Head(h) => h.save_safetensors(out),
            Self::Full(m) => m.save_safetensors(out),
        }
    }

    fn official_key_count(&self) -> Result<usize, WeightsError> {
        match self {
            Self::Head(h) => Ok(grouprec_model::weights::official_keys(h)?.len()),
            // The parameters and buffers, plus the BatchNorm counters the export adds.
            Self::Full(m) => {
                let shapes = m.official_shapes()?;
                let counters = shapes.iter().filter(|(k, _)| k.ends_with(".running_var")).count();
                Ok(shapes.len() + counters)
            }
        }
    }

    fn what(&self) -> &'static str {
        match self {
            Self::Head(_) => "head",
            Self::Full(_) => "full model",
        }
    }
}

/// Reads `spec` (any layout the checkpoint resolver finds, or a burnpack) strictly: into the
/// selected head architecture, or — when the file holds a full model and the selected model
/// has a backbone — into the full model (`backbone.*` + head keys).
pub fn read_weights(
    spec: &CheckpointSpec,
    arch: &Architecture,
) -> anyhow::Result<(Loaded, ImportReport)> {
    let input = spec.path.as_path();
    let device = grouprec_device::flex();
    let config = arch.model_config()?;
    let head = config.relation_head()?.init(&device);
    let head_error = match head.import_checkpoint(spec) {
        Ok((head, report)) => return Ok((Loaded::Head(Box::new(head)), report)),
        Err(e) => e,
    };
    let unexpected: &[String] = match &head_error {
        WeightsError::Unexpected(keys) => keys,
        WeightsError::Checkpoint(CheckpointError::Mismatch { mismatch, .. }) => {
            &mismatch.unexpected
        }
        _ => &[],
    };
    let backbone_keys = unexpected.iter().filter(|k| k.starts_with("backbone.")).count();
    // A full model: official files name `backbone.*` keys; a full burnpack fails the head
    // import in other ways, so the full model is tried whenever the model has a backbone.
    if config.backbone()?.is_some() {
        let full = GroupRec::new(&config, &device)?;
        match full.import_checkpoint(spec) {
            Ok((model, report)) => return Ok((Loaded::Full(Box::new(model)), report)),
            Err(full_error) if backbone_keys > 0 => bail!(
                "the file holds a full model ({backbone_keys} backbone.* keys) that does not \
                 import as the full {} model: {full_error}",
                config.model
            ),
            Err(_) => {}
        }
    } else if backbone_keys > 0 {
        bail!(
            "{}: the file holds a full model ({backbone_keys} backbone.* keys), but {} has no \
             backbone — choose --arch relation or relation_joint",
            input.display(),
            config.model
        );
    }
    Err(head_error.into())
}

fn print_report(input: &Path, report: &ImportReport) {
    println!("read {}: {report}", input.display());
}

/// `grouprec import-weights IN --output OUT.bpk`: official file → burn's native record.
pub fn import_weights(
    spec: &CheckpointSpec,
    out: &Path,
    arch: &Architecture,
) -> anyhow::Result<ImportReport> {
    let (model, report) = read_weights(spec, arch)?;
    print_report(&spec.path, &report);
    crate::output::create_parent(out)?;
    model.save_burnpack(out).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} ({}, {} parameters)",
        out.display(),
        model.what(),
        thousands(model.num_params())
    );
    Ok(report)
}

/// `grouprec export-weights IN --output OUT.safetensors`: `.bpk` (or official file) → safetensors
/// with the official key names and PyTorch layouts, written atomically.
pub fn export_weights(
    spec: &CheckpointSpec,
    out: &Path,
    arch: &Architecture,
) -> anyhow::Result<ImportReport> {
    let (model, report) = read_weights(spec, arch)?;
    print_report(&spec.path, &report);
    crate::output::create_parent(out)?;
    model.save_safetensors(out).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} ({}, {} official keys, PyTorch layouts)",
        out.display(),
        model.what(),
        model.official_key_count()?
    );
    Ok(report)
}

/// Arguments shared by the two weight commands.
#[derive(Debug, Args)]
pub struct WeightsArgs {
    /// Input: official checkpoint (.pkl/.pth/.pt/.tar with top-level `model`), official
    /// .safetensors, or a burnpack .bpk.
    pub input: PathBuf,
    /// Output file; default `output/weights/<input name>.bpk` (import) or `.safetensors`
    /// (export, and a detector either way).
    #[arg(long, alias = "out")]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub arch: Architecture,
    #[command(flatten)]
    pub layout: crate::layout::LayoutArgs,
}

/// Which of the two weight commands runs (they differ in what they write).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightsCommand {
    /// `import-weights`: a burnpack (a detector: safetensors).
    Import,
    /// `export-weights`: official-key safetensors.
    Export,
}

impl WeightsArgs {
    /// `--output`, or `output/weights/<input name>.<bpk|safetensors>`.
    pub fn output_path(&self, command: WeightsCommand) -> PathBuf {
        if let Some(p) = &self.output {
            return p.clone();
        }
        let ext = match (command, self.arch.arch) {
            (WeightsCommand::Import, WeightsModel::GroupRec(_)) => "bpk",
            _ => "safetensors",
        };
        let name = format!("{}.{ext}", crate::output::bare_stem(&self.input));
        crate::output::default_path(&["weights", &name])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("grouprec-cli-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn entries(path: &Path) -> Vec<(String, Vec<usize>, Vec<u8>)> {
        let bytes = std::fs::read(path).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let mut out: Vec<_> = st
            .tensors()
            .into_iter()
            .map(|(k, v)| (k, v.shape().to_vec(), v.data().to_vec()))
            .collect();
        out.sort();
        out
    }

    #[test]
    fn import_then_export_reproduces_the_official_safetensors() {
        let reference = grouprec_parity::reference_dir();
        let checkpoint = reference.join("relation_head_checkpoint.pkl");
        let official =
            grouprec_parity::reference_file(&reference, "relation_head_weights.safetensors")
                .unwrap();
        assert!(checkpoint.exists(), "fixture {} missing", checkpoint.display());
        let dir = scratch("roundtrip");
        let arch = Architecture::official(ModelKind::RelationHead);
        let report =
            import_weights(&CheckpointSpec::new(&checkpoint), &dir.join("head.bpk"), &arch)
                .unwrap();
        assert_eq!(report.applied, 216);
        assert_eq!(report.ignored, vec!["smpl.name", "smpl.pose", "smpl.shape"]);
        export_weights(
            &CheckpointSpec::new(dir.join("head.bpk")),
            &dir.join("head.safetensors"),
            &arch,
        )
        .unwrap();
        assert_eq!(entries(&dir.join("head.safetensors")), entries(&official));
        // The joint head rejects the SMPL head's file, naming the file.
        let joint = Architecture::official(ModelKind::RelationJoint);
        let err = import_weights(&CheckpointSpec::new(&official), &dir.join("joint.bpk"), &joint)
            .unwrap_err();
        assert!(format!("{err:#}").contains("relation_head_weights.safetensors"), "{err:#}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn full_checkpoints_are_read_as_full_models() {
        let dir = scratch("full");
        let joint = Architecture::official(ModelKind::RelationJoint);
        let device = grouprec_device::flex();
        let head = joint.head_config().unwrap().init(&device);
        let head_only = dir.join("head.safetensors");
        head.save_safetensors(&head_only).unwrap();
        // The head's file plus one bogus backbone tensor: named as a broken full model.
        let bytes = std::fs::read(&head_only).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let extra = [0u8; 4];
        let mut views: Vec<(String, safetensors::tensor::TensorView<'_>)> =
            st.tensors().into_iter().collect();
        views.push((
            "backbone.conv1.weight".into(),
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![1], &extra).unwrap(),
        ));
        let broken = dir.join("broken.safetensors");
        std::fs::write(&broken, safetensors::serialize(views, None).unwrap()).unwrap();
        let err = format!(
            "{:#}",
            import_weights(&CheckpointSpec::new(&broken), &dir.join("x.bpk"), &joint).unwrap_err()
        );
        assert!(err.contains("broken.safetensors") && err.contains("1 backbone.* keys"), "{err}");
        assert!(err.contains("backbone.conv1.weight"), "{err}");
        // The head-only file still reads as a head.
        let report =
            import_weights(&CheckpointSpec::new(&head_only), &dir.join("x.bpk"), &joint).unwrap();
        assert_eq!(report.applied, 212);
        // A real full model: official safetensors → .bpk → official safetensors, identical.
        let model = GroupRec::official(ModelKind::RelationJoint, &device);
        let full = dir.join("full.safetensors");
        model.save_safetensors(&full).unwrap();
        let report =
            import_weights(&CheckpointSpec::new(&full), &dir.join("full.bpk"), &joint).unwrap();
        assert_eq!(report.applied, model.official_shapes().unwrap().len());
        export_weights(
            &CheckpointSpec::new(dir.join("full.bpk")),
            &dir.join("again.safetensors"),
            &joint,
        )
        .unwrap();
        assert_eq!(entries(&dir.join("again.safetensors")), entries(&full));
        // The feature-input model has no backbone to put a full SMPL-kind model in (here
        // Table 5's (1,3,5) on ResNet-50, whose head is relation_head's).
        let table5 = GroupRec::new(&ModelConfig::preset("1,3,5").unwrap(), &device).unwrap();
        let smpl_full = dir.join("table5.safetensors");
        table5.save_safetensors(&smpl_full).unwrap();
        let head_arch = Architecture::official(ModelKind::RelationHead);
        let err = import_weights(&CheckpointSpec::new(&smpl_full), &dir.join("y.bpk"), &head_arch)
            .unwrap_err();
        let err = format!("{err:#}");
        assert!(err.contains("backbone.* keys") && err.contains("no backbone"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn config_files_are_read_strictly() {
        let dir = scratch("config");
        let path = dir.join("joint.toml");
        std::fs::write(&path, "model = \"relation_joint\"\nscales = [1, 3, 5]\nslots = 8\n")
            .unwrap();
        let config = read_config(&path).unwrap();
        assert_eq!(config, ModelConfig::official(ModelKind::RelationJoint));
        let arch = Architecture {
            arch: WeightsModel::GroupRec(ModelKind::RelationHead),
            preset: None,
            config: Some(path),
        };
        assert_eq!(
            arch.head_config().unwrap(),
            grouprec_model::RelationHeadConfig::relation_joint()
        );
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, "model = \"relation\"\nbackbone_weights = \"x\"\n").unwrap();
        let err = format!("{:#}", read_config(&bad).unwrap_err());
        assert!(err.contains("bad.toml") && err.contains("backbone_weights"), "{err}");
        let big = dir.join("big.toml");
        std::fs::write(&big, "scales = [1, 3, 5, 11]\n").unwrap();
        let err = format!("{:#}", read_config(&big).unwrap_err());
        assert!(err.contains("big.toml") && err.contains("11"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_preset_matches_its_spec_head_count() {
        let device = grouprec_device::flex();
        let backbones = BackboneCounts::count(&device);
        assert_eq!(backbones.resnet50, RESNET50_PARAMS);
        assert_eq!(backbones.hrnet_w48, HRNET_W48_PARAMS);
        for p in presets() {
            let head = p.config.relation_head().unwrap().init(&device);
            let line = row(&p, &head, backbones);
            assert!(!line.contains("DIFFERS"), "{line}");
        }
        assert_eq!(thousands(5_435_686), "5,435,686");
        assert_eq!(thousands(999), "999");
    }
}
