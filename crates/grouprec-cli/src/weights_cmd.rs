//! `grouprec weights convert` and `grouprec weights inspect`: a weight file of a GroupRec
//! model or a YOLOX detector read strictly and written as a burnpack or official-key
//! safetensors (one path for both families), or listed with the architectures it fits.

use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::{Args, Subcommand};
use grouprec_detect::{Yolox, YoloxSize};
use grouprec_model::convert::{Weights, fits};
use grouprec_model::{ModelConfig, ModelKind};
use grouprec_store::{WeightFile, WeightFileFormat};

use crate::args::LayoutArgs;
use crate::output::thousands;

#[derive(Debug, Subcommand)]
pub enum WeightsCommand {
    /// Read a checkpoint strictly (official .pkl/.pth/.tar in any layout, safetensors, a
    /// burnpack) and write it as burn's native record (.bpk) or as safetensors with the
    /// official keys and PyTorch layouts (what PyTorch's strict `load_state_dict` takes).
    #[command(after_help = "Examples:\n  \
        grouprec weights convert relation_head_checkpoint.pkl --output output/weights/head.bpk\n  \
        grouprec weights convert output/weights/head.bpk --format safetensors\n  \
        grouprec weights convert relation_joint.pkl --arch relation_joint\n  \
        grouprec weights convert bytetrack_x_mot17.pth.tar --arch yolox_x --output output/weights/yolox_x.safetensors")]
    Convert(ConvertArgs),
    /// List a weight file's tensors (key, dtype, shape), how it was read, and which
    /// architectures it fits (keys and shapes only; no tensor data is read).
    #[command(after_help = "Examples:\n  \
        grouprec weights inspect relation_head_checkpoint.pkl\n  \
        grouprec weights inspect bytetrack_x_mot17.pth.tar --arch yolox_x")]
    Inspect(InspectArgs),
}

/// The `--arch` of the weight commands: a GroupRec model type or a YOLOX detector size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightsModel {
    /// `relation_head`, `relation`, `relation_joint`.
    GroupRec(ModelKind),
    /// `yolox_s`, `yolox_m`, `yolox_l`, `yolox_x`.
    Yolox(YoloxSize),
}

impl std::str::FromStr for WeightsModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if let Some(size) = YoloxSize::ALL.into_iter().find(|z| z.name() == s) {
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
    #[arg(long, default_value = "relation_head")]
    pub arch: WeightsModel,
    /// A named preset instead (e.g. an ablation of Table 5); overrides --arch.
    #[arg(long, conflicts_with = "config")]
    pub preset: Option<String>,
    /// A model config file (TOML) instead; overrides --arch.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// What a file is read into.
enum Target {
    GroupRec(Box<ModelConfig>),
    Yolox(YoloxSize),
}

impl Architecture {
    fn target(&self) -> anyhow::Result<Target> {
        Ok(match (&self.preset, &self.config, self.arch) {
            (Some(name), _, _) => Target::GroupRec(Box::new(ModelConfig::preset(name)?)),
            (None, Some(path), _) => {
                Target::GroupRec(Box::new(crate::args::read_model_config(path)?))
            }
            (None, None, WeightsModel::GroupRec(kind)) => {
                Target::GroupRec(Box::new(ModelConfig::official(kind)))
            }
            (None, None, WeightsModel::Yolox(size)) => Target::Yolox(size),
        })
    }
}

#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input: official checkpoint (.pkl/.pth/.pt/.tar), official-key .safetensors, or a
    /// burnpack .bpk.
    pub input: PathBuf,
    /// Output file (written atomically); default `output/weights/<input name>.<format>`.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Output format (bpk or safetensors); default: the output's extension, else the other
    /// format than the input's (a burnpack becomes safetensors, anything else a burnpack).
    #[arg(long, value_name = "FORMAT")]
    pub format: Option<WeightFileFormat>,
    #[command(flatten)]
    pub arch: Architecture,
    #[command(flatten)]
    pub layout: LayoutArgs,
}

impl ConvertArgs {
    /// The output format and file.
    pub fn output(&self) -> anyhow::Result<(WeightFileFormat, PathBuf)> {
        let named = self.output.as_deref().and_then(WeightFileFormat::from_path);
        let format = match (self.format, named) {
            (Some(f), Some(n)) if f != n => bail!(
                "--format {f}, but the output {} is named .{n}",
                self.output.as_deref().map_or_else(String::new, |p| p.display().to_string())
            ),
            (Some(f), _) | (None, Some(f)) => f,
            (None, None) => match WeightFileFormat::from_path(&self.input) {
                Some(WeightFileFormat::Burnpack) => WeightFileFormat::Safetensors,
                _ => WeightFileFormat::Burnpack,
            },
        };
        let output = self.output.clone().unwrap_or_else(|| {
            let name = format!("{}.{}", crate::output::bare_stem(&self.input), format.extension());
            crate::output::default_path(&["weights", &name])
        });
        Ok((format, output))
    }
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The weight file.
    pub input: PathBuf,
    /// Check this architecture only (a GroupRec architecture or a YOLOX size); default: every
    /// one.
    #[arg(long)]
    pub arch: Option<WeightsModel>,
    #[command(flatten)]
    pub layout: LayoutArgs,
}

/// Weights read strictly, whichever family: what `convert` writes and reports.
trait Convertible {
    /// E.g. `relation_joint full model`, `yolox_x detector (1 class)`.
    fn what(&self) -> String;
    /// Trainable parameters.
    fn params(&self) -> usize;
    /// Tensors an official-key safetensors export holds (BatchNorm counters included).
    fn official_keys(&self) -> anyhow::Result<usize>;
    /// Writes the weights as `format`, atomically.
    fn save(&self, path: &Path, format: WeightFileFormat) -> anyhow::Result<()>;
}

struct GroupRecWeights(Weights, ModelKind);

impl Convertible for GroupRecWeights {
    fn what(&self) -> String {
        format!("{} {}", self.1, self.0.what())
    }
    fn params(&self) -> usize {
        self.0.num_params()
    }
    fn official_keys(&self) -> anyhow::Result<usize> {
        Ok(self.0.official_key_count()?)
    }
    fn save(&self, path: &Path, format: WeightFileFormat) -> anyhow::Result<()> {
        Ok(self.0.save(path, format)?)
    }
}

struct YoloxWeights(Yolox, YoloxSize);

impl Convertible for YoloxWeights {
    fn what(&self) -> String {
        let n = self.0.num_classes();
        format!("{} detector ({n} class{})", self.1, if n == 1 { "" } else { "es" })
    }
    fn params(&self) -> usize {
        burn::module::Module::num_params(&self.0)
    }
    fn official_keys(&self) -> anyhow::Result<usize> {
        let shapes = self.0.state_dict_shapes();
        Ok(shapes.len() + shapes.iter().filter(|(k, _)| k.ends_with(".running_var")).count())
    }
    fn save(&self, path: &Path, format: WeightFileFormat) -> anyhow::Result<()> {
        match format {
            WeightFileFormat::Burnpack => Ok(self.0.save_burnpack(path)?),
            WeightFileFormat::Safetensors => {
                Ok(grouprec_io::write_atomic(path, &self.0.export_safetensors()?)?)
            }
        }
    }
}

/// `grouprec weights convert`.
pub fn convert(args: &ConvertArgs) -> anyhow::Result<()> {
    let (format, output) = args.output()?;
    let spec = args.layout.spec(&args.input);
    let device = grouprec_device::flex();
    let (weights, report): (Box<dyn Convertible>, String) = match args.arch.target()? {
        Target::GroupRec(config) => {
            let (w, report) = Weights::read(&spec, &config, &device)?;
            (Box::new(GroupRecWeights(w, config.model)), report.to_string())
        }
        Target::Yolox(size) => {
            let (model, read) = Yolox::read_sized(&spec, size, &device)?;
            (Box::new(YoloxWeights(model, size)), read.weights.to_string())
        }
    };
    println!("read {}: {report}", args.input.display());
    crate::output::create_parent(&output)?;
    weights.save(&output, format)?;
    let contents = match format {
        WeightFileFormat::Burnpack => {
            format!("burnpack, {}, {} parameters", weights.what(), thousands(weights.params()))
        }
        WeightFileFormat::Safetensors => format!(
            "safetensors, {}, {} official keys, PyTorch layouts",
            weights.what(),
            weights.official_keys()?
        ),
    };
    println!("wrote {} ({contents})", output.display());
    Ok(())
}

/// `grouprec weights inspect`.
pub fn inspect(args: &InspectArgs) -> anyhow::Result<()> {
    let file = WeightFile::open(&args.layout.spec(&args.input))?;
    let entries = file.entries();
    let mut dtypes: std::collections::BTreeMap<&str, usize> = Default::default();
    for e in &entries {
        *dtypes.entry(e.dtype.as_str()).or_default() += 1;
    }
    let dtypes: Vec<String> = dtypes.iter().map(|(d, n)| format!("{n} {d}")).collect();
    println!("file     {}", args.input.display());
    println!("read as  {}", file.describe());
    println!("tensors  {} ({})", entries.len(), dtypes.join(", "));
    let width = entries.iter().map(|e| e.key.len()).max().unwrap_or(3).max(3);
    println!("\n  {:<width$}  {:<5}  shape", "key", "dtype");
    for e in &entries {
        println!("  {:<width$}  {:<5}  {:?}", e.key, e.dtype, e.shape);
    }
    let device = grouprec_device::flex();
    let (kinds, yolox): (Vec<ModelKind>, Option<Option<YoloxSize>>) = match args.arch {
        None => (ModelKind::ALL.to_vec(), Some(None)),
        Some(WeightsModel::GroupRec(kind)) => (vec![kind], None),
        Some(WeightsModel::Yolox(size)) => (Vec::new(), Some(Some(size))),
    };
    let verdict = |v: &Result<usize, String>| match v {
        Ok(n) => format!("fits ({n} tensors)"),
        Err(why) => format!("no: {why}"),
    };
    println!("\narchitectures (keys and shapes; no tensor data read):");
    for fit in fits(&file, &kinds, &device)? {
        let name = format!("{} {}", fit.kind, fit.part);
        println!("  {name:<26}  {}", verdict(&fit.verdict));
    }
    if let Some(wanted) = yolox {
        let line = match grouprec_detect::fits(&file, &device) {
            Ok((config, v)) => {
                let size = YoloxSize::of(&config);
                let name = size.map_or_else(
                    || format!("yolox (depth {}, width {})", config.depth, config.width),
                    |s| s.name().to_owned(),
                );
                let classes = format!("{name}, {} classes", config.num_classes);
                match (wanted, size) {
                    (Some(w), s) if s != Some(w) => format!("{w}: no: the file holds {classes}"),
                    _ => format!("{classes}: {}", verdict(&v)),
                }
            }
            Err(why) => {
                let name = wanted.map_or("yolox", YoloxSize::name);
                format!("{name}: no: {why}")
            }
        };
        println!("  {line}");
    }
    Ok(())
}

pub fn run(command: &WeightsCommand) -> anyhow::Result<()> {
    match command {
        WeightsCommand::Convert(args) => convert(args),
        WeightsCommand::Inspect(args) => inspect(args),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use grouprec_io::CheckpointSpec;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("grouprec-weights-{}-{name}", std::process::id()));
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

    fn args(input: &Path, output: &Path, arch: &str) -> ConvertArgs {
        ConvertArgs {
            input: input.to_owned(),
            output: Some(output.to_owned()),
            format: None,
            arch: Architecture { arch: arch.parse().unwrap(), preset: None, config: None },
            layout: LayoutArgs::default(),
        }
    }

    #[test]
    fn convert_to_bpk_and_back_reproduces_the_official_safetensors() {
        let reference = grouprec_parity::reference_dir();
        let checkpoint = reference.join("relation_head_checkpoint.pkl");
        let official =
            grouprec_parity::reference_file(&reference, "relation_head_weights.safetensors")
                .unwrap();
        let dir = scratch("roundtrip");
        convert(&args(&checkpoint, &dir.join("head.bpk"), "relation_head")).unwrap();
        convert(&args(&dir.join("head.bpk"), &dir.join("head.safetensors"), "relation_head"))
            .unwrap();
        assert_eq!(entries(&dir.join("head.safetensors")), entries(&official));
        // The joint head rejects the SMPL head's file, naming the file.
        let err = convert(&args(&official, &dir.join("joint.bpk"), "relation_joint")).unwrap_err();
        assert!(format!("{err:#}").contains("relation_head_weights.safetensors"), "{err:#}");
        // The format: --format, else the output's extension, else the other than the input's.
        let mut a = args(&checkpoint, &dir.join("x.bpk"), "relation_head");
        assert_eq!(a.output().unwrap().0, WeightFileFormat::Burnpack);
        a.format = Some(WeightFileFormat::Safetensors);
        assert!(a.output().unwrap_err().to_string().contains("named .bpk"));
        a.output = None;
        assert_eq!(
            a.output().unwrap(),
            (
                WeightFileFormat::Safetensors,
                PathBuf::from("output/weights/relation_head_checkpoint.safetensors")
            )
        );
        a.format = None;
        assert_eq!(a.output().unwrap().1, Path::new("output/weights/relation_head_checkpoint.bpk"));
        a.input = dir.join("head.bpk");
        assert_eq!(a.output().unwrap().1, Path::new("output/weights/head.safetensors"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn full_checkpoints_are_read_as_full_models() {
        let dir = scratch("full");
        let device = grouprec_device::flex();
        let joint = ModelConfig::official(ModelKind::RelationJoint);
        let head = joint.relation_head().unwrap().init(&device);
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
            convert(&args(&broken, &dir.join("x.bpk"), "relation_joint")).unwrap_err()
        );
        assert!(err.contains("broken.safetensors") && err.contains("1 backbone.* keys"), "{err}");
        assert!(err.contains("backbone.conv1.weight"), "{err}");
        // The head-only file still reads as a head.
        let (w, report) = Weights::read(&CheckpointSpec::new(&head_only), &joint, &device).unwrap();
        assert_eq!((w.what(), report.applied), ("head", 212));
        // A real full model: official safetensors → .bpk → official safetensors, identical.
        let model = grouprec_model::GroupRec::official(ModelKind::RelationJoint, &device);
        let full = dir.join("full.safetensors");
        model.save_safetensors(&full).unwrap();
        let (w, report) = Weights::read(&CheckpointSpec::new(&full), &joint, &device).unwrap();
        assert_eq!(
            (w.what(), report.applied),
            ("full model", model.official_shapes().unwrap().len())
        );
        convert(&args(&full, &dir.join("full.bpk"), "relation_joint")).unwrap();
        convert(&args(&dir.join("full.bpk"), &dir.join("again.safetensors"), "relation_joint"))
            .unwrap();
        assert_eq!(entries(&dir.join("again.safetensors")), entries(&full));
        // The feature-input model has no backbone to put a full SMPL-kind model in (here
        // Table 5's (1,3,5) on ResNet-50, whose head is relation_head's).
        let table5 =
            grouprec_model::GroupRec::new(&ModelConfig::preset("1,3,5").unwrap(), &device).unwrap();
        let smpl_full = dir.join("table5.safetensors");
        table5.save_safetensors(&smpl_full).unwrap();
        let err = convert(&args(&smpl_full, &dir.join("y.bpk"), "relation_head")).unwrap_err();
        let err = format!("{err:#}");
        assert!(err.contains("backbone.* keys") && err.contains("no backbone"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn yolox_goes_the_same_way_in_both_formats() {
        assert_eq!("yolox_x".parse::<WeightsModel>().unwrap(), WeightsModel::Yolox(YoloxSize::X));
        assert!(matches!("relation".parse::<WeightsModel>().unwrap(), WeightsModel::GroupRec(_)));
        assert!("yolox_q".parse::<WeightsModel>().unwrap_err().contains("yolox_s"));
        let dir = scratch("yolox");
        let device = grouprec_device::flex();
        let small = grouprec_detect::Detector::random(&YoloxSize::S.config(80), &device);
        let input = dir.join("yolox_s_coco.safetensors");
        std::fs::write(&input, small.model.export_safetensors().unwrap()).unwrap();
        // safetensors → bpk → safetensors: the official keys back, BatchNorm counters included.
        convert(&args(&input, &dir.join("s.bpk"), "yolox_s")).unwrap();
        convert(&args(&dir.join("s.bpk"), &dir.join("s.safetensors"), "yolox_s")).unwrap();
        assert_eq!(entries(&dir.join("s.safetensors")), entries(&input));
        let shapes = small.model.state_dict_shapes();
        let counters = shapes.iter().filter(|(k, _)| k.ends_with(".running_var")).count();
        assert_eq!((entries(&input).len(), counters), (shapes.len() + counters, 74));
        let err = convert(&args(&input, &dir.join("x.bpk"), "yolox_x")).unwrap_err().to_string();
        assert!(err.contains("not yolox_x"), "{err}");
        // The detector reads the record as it reads the checkpoint.
        let (det, _) = grouprec_detect::Detector::from_checkpoint(
            &dir.join("s.bpk"),
            Default::default(),
            &device,
        )
        .unwrap();
        assert_eq!(det.preprocessing, grouprec_detect::Preprocessing::Raw);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn inspect_names_the_architectures_a_file_fits() {
        let reference = grouprec_parity::reference_dir();
        let file =
            WeightFile::open(&CheckpointSpec::new(reference.join("relation_head_checkpoint.pkl")))
                .unwrap();
        let device = grouprec_device::flex();
        let found = fits(&file, &ModelKind::ALL, &device).unwrap();
        let verdicts: Vec<(String, bool)> =
            found.iter().map(|f| (format!("{} {}", f.kind, f.part), f.verdict.is_ok())).collect();
        assert_eq!(
            verdicts,
            [
                ("relation_head head".to_owned(), true),
                ("relation head".to_owned(), true),
                ("relation_joint head".to_owned(), false),
            ],
            "no backbone keys: no full model is compared"
        );
        assert!(grouprec_detect::fits(&file, &device).is_err(), "not a YOLOX");
        assert!(file.describe().contains("state dict under `model`"), "{}", file.describe());
    }
}
