//! `grouprec eval`: run a model over a dataset split and write the paper-layout report.
//!
//! The config (`configs/eval/<dataset>.toml`, strict: unknown keys are errors naming the key):
//!
//! ```toml
//! device = "cpu"            # default; cpu | ndarray | flex | wgpu (--device overrides)
//! noise = "off"             # default; "sampled" = the official stochastic Gumbel noise
//! seed = 0                  # default; Gumbel seed when noise = "sampled"
//! batch_size = 32           # default: the protocol's; samples per model batch
//! output = "output/eval/x"  # default output/eval/<protocol>; --output overrides
//!
//! [body_model]              # optional; default: the bundled surrogate (a warning on real data)
//! path = "SMPL_NEUTRAL.pkl" # .pkl / .npz / .safetensors
//! halpe = "J_regressor_halpe.npy"   # optional extra regressors (.pkl / .npz have none)
//! h36m = "J_regressor_h36m.npy"
//!
//! [model]                   # grouprec_model::ModelConfig (defaults: relation_head, (1,3,5), N = 8)
//! model = "relation_head"
//! relation = "chunks"       # default (official); "neighbourhoods" = whole frames (--relation)
//!
//! [data]                    # where the split comes from
//! source = "synthetic"      # synthetic | dataset
//! name = "synthetic"        # synthetic: default "synthetic"
//! scenes = 64               # synthetic: scenes (images)
//! seed = 7                  # synthetic: generator seed
//! [data.generator]          # synthetic: optional grouprec_train::SyntheticConfig overrides
//! groups = [1, 3]
//! # source = "dataset": one [data.dataset] table = grouprec_data::config::DatasetConfig
//! # (name, format = official_pkl | panoptic | jta | gigacrowd | ..., root, split, ...)
//!
//! [protocol]                # grouprec_eval::ProtocolConfig: a preset and overrides
//! preset = "synthetic"
//! ```

use grouprec_eval::BatchInput;
use grouprec_io::CheckpointSpec;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use burn::prelude::*;
use clap::Args;
use std::sync::Arc;

use grouprec_data::DataError;
use grouprec_data::loader::{CropMode, Loader, LoaderOptions};
use grouprec_data::sample::{Batch, GroupSample, Padding, collate_padded};
use grouprec_device::DeviceName;
use grouprec_eval::{
    EvalError, Evaluator, ModelOutput, NoiseSetting, ProtocolConfig, Report, RunInfo,
};
use grouprec_model::BackboneKind;
use grouprec_model::{GroupRec, GumbelNoise, GumbelRng, HeadKind, ModelConfig, RelationMode};
use grouprec_smpl::{BodyModel, Smpl};
use grouprec_train::{CrowdGenerator, HostRng, SyntheticConfig};
use serde::Deserialize;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Evaluation config (`configs/eval/<dataset>.toml`).
    #[arg(long)]
    pub config: PathBuf,
    /// Weights: an official checkpoint (.pkl/.pth/.pt/.tar), a safetensors export, a burnpack
    /// (.bpk), or a training checkpoint directory (its `model.safetensors`). Without it the
    /// model is randomly initialised and the report says so.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    #[command(flatten)]
    pub layout: crate::layout::LayoutArgs,
    /// Output directory for report.json and report.md (overrides the config's `output`;
    /// default `output/eval/<protocol>`).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Device (cpu, ndarray, flex, wgpu); overrides the config's `device`.
    #[arg(long)]
    pub device: Option<DeviceName>,
    /// Relation mode, overriding the config's `[model] relation`: `chunks` (official: samples
    /// of 8 people in the file's order) or `neighbourhoods` (whole frames, each person
    /// reasoning over its 8 nearest).
    #[arg(long, value_name = "MODE")]
    pub relation: Option<RelationMode>,
    #[command(flatten)]
    pub image_limit: crate::data_cmd::ImageLimitArgs,
}

/// Gumbel noise as the config writes it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum NoiseMode {
    #[default]
    Off,
    Sampled,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct BodyModelSection {
    path: PathBuf,
    #[serde(default)]
    halpe: Option<PathBuf>,
    #[serde(default)]
    h36m: Option<PathBuf>,
}

fn default_data_name() -> String {
    "synthetic".to_owned()
}

/// Where the evaluated split comes from.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case", deny_unknown_fields)]
enum DataSection {
    /// The embedded synthetic crowds of `grouprec_train::CrowdGenerator`.
    Synthetic {
        #[serde(default = "default_data_name")]
        name: String,
        scenes: usize,
        seed: u64,
        /// `SyntheticConfig` overrides (strict).
        #[serde(default)]
        generator: Option<serde_json::Value>,
    },
    /// One dataset read by `grouprec_data` (official annotation pkl or a native reader),
    /// configured as a `[data.dataset]` table (`grouprec_data::config::DatasetConfig`).
    Dataset { dataset: grouprec_data::config::DatasetConfig },
}

/// The whole eval config file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct EvalConfig {
    #[serde(default)]
    device: Option<DeviceName>,
    #[serde(default)]
    noise: NoiseMode,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    batch_size: Option<usize>,
    #[serde(default)]
    output: Option<PathBuf>,
    #[serde(default)]
    body_model: Option<BodyModelSection>,
    #[serde(default)]
    model: ModelConfig,
    data: DataSection,
    protocol: serde_json::Value,
}

/// A parsed, checked eval config.
#[derive(Debug, Clone)]
struct Resolved {
    config: EvalConfig,
    protocol: ProtocolConfig,
}

/// [`crate::guards::surrogate_warning`] for an evaluation config (`[body_model] path`).
fn eval_surrogate_warning(config: &EvalConfig) -> Option<String> {
    let real = match &config.data {
        DataSection::Dataset { dataset }
            if dataset.format != grouprec_data::config::DatasetFormat::Synthetic =>
        {
            vec![dataset.name.as_str()]
        }
        _ => Vec::new(),
    };
    let use_ = crate::guards::BodyModelUse {
        real_datasets: &real,
        body_model_set: config.body_model.is_some(),
        smpl_head: config.model.model.head_kind() == HeadKind::Smpl,
    };
    crate::guards::surrogate_warning(use_, "[body_model] path", "[body_model] halpe")
}

fn read_config(path: &Path) -> anyhow::Result<Resolved> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    if text.trim().is_empty() {
        bail!("{}: the config file is empty", path.display());
    }
    parse_config(&text).with_context(|| format!("parsing {}", path.display()))
}

fn parse_config(text: &str) -> anyhow::Result<Resolved> {
    let config: EvalConfig = toml::from_str(text)?;
    config.model.validate().context("[model]")?;
    let protocol = ProtocolConfig::from_value(config.protocol.clone()).context("[protocol]")?;
    if config.batch_size == Some(0) {
        bail!("batch_size must be ≥ 1");
    }
    Ok(Resolved { config, protocol })
}

/// `SyntheticConfig::default()` (its feature width = the model's) with the given keys
/// replaced; unknown keys are errors.
fn synthetic_config(
    overrides: Option<&serde_json::Value>,
    feature_dim: usize,
) -> anyhow::Result<SyntheticConfig> {
    let base = serde_json::to_value(SyntheticConfig { feature_dim, ..SyntheticConfig::default() })?;
    let (serde_json::Value::Object(mut map), Some(over)) = (base.clone(), overrides) else {
        return Ok(serde_json::from_value(base)?);
    };
    let serde_json::Value::Object(over) = over else {
        bail!("[data.generator] must be a table");
    };
    for (k, v) in over {
        if !map.contains_key(k) {
            let known: Vec<&String> = map.keys().collect();
            bail!("[data.generator]: unknown key `{k}` (known: {known:?})");
        }
        map.insert(k.clone(), v.clone());
    }
    serde_json::from_value(serde_json::Value::Object(map)).context("[data.generator]")
}

/// The synthetic split as group samples: one frame per scene, chunks of ≤ `slots` people
/// (`SyntheticScene::to_samples`) or the whole scene in the neighbourhood mode, scenes
/// without people skipped (a sample needs one).
fn synthetic_samples(
    name: &str,
    scenes: usize,
    seed: u64,
    generator: Option<&serde_json::Value>,
    model: &ModelConfig,
    device: &Device,
    body: &BodyModel,
) -> anyhow::Result<Vec<GroupSample>> {
    let config = synthetic_config(generator, model.feature_dim)?;
    let slots = model.slots;
    let whole = model.relation.whole_frames();
    let generator = CrowdGenerator::new(config, body, device)?;
    let mut rng = HostRng::seeded(seed);
    let mut out = Vec::new();
    for s in 0..scenes {
        let scene = generator.scene(&mut rng);
        let per = if whole { scene.people.len().max(1) } else { slots };
        out.extend(scene.to_samples(per, name, &format!("{s:06}")));
    }
    Ok(out)
}

/// Every group sample of a configured dataset (chunks of `slots`, or whole frames), frames in
/// the reader's order, with backbone features (from the file or its `cache_dir`) — the input
/// of `relation_head`.
fn dataset_samples(
    config: &grouprec_data::config::DatasetConfig,
    (slots, whole_frames): (usize, bool),
    body: &BodyModel,
    device: &Device,
) -> anyhow::Result<Vec<GroupSample>> {
    let mut source = grouprec_data::config::open_source(config, slots, true)?;
    source.sample.whole_frames = whole_frames;
    // The SMPL branch needs Halpe joints of the GT bodies; joint datasets do not.
    let smpl = body
        .halpe
        .is_some()
        .then(|| grouprec_data::groups::SmplHalpe::new(body, device))
        .transpose()?;
    let joints = smpl.as_ref().map(|s| s as &dyn grouprec_data::groups::SmplJoints);
    let mut out = Vec::new();
    for i in 0..source.dataset.len() {
        let frame = source.dataset.frame(i)?;
        out.extend(grouprec_data::groups::build_samples(&frame, &source.sample, joints)?);
    }
    Ok(out)
}

/// A loader over a configured dataset that cuts each person's crop (CLIFF for HRNet-W48, SPIN
/// for ResNet-50) for a model with a backbone, in the reader's order.
fn dataset_crop_loader(
    config: &grouprec_data::config::DatasetConfig,
    (slots, whole_frames): (usize, bool),
    batch_size: usize,
    backbone: BackboneKind,
    body: &BodyModel,
    device: &Device,
) -> anyhow::Result<Loader> {
    let source = grouprec_data::config::open_source(config, slots, false)?;
    let smpl: Option<Arc<dyn grouprec_data::groups::SmplJoints>> = match body.halpe {
        Some(_) => Some(Arc::new(grouprec_data::groups::SmplHalpe::new(body, device)?)),
        None => None,
    };
    let options = LoaderOptions {
        batch_size,
        slots,
        whole_frames,
        shuffle: false,
        crops: match backbone {
            BackboneKind::HrnetW48 => CropMode::Cliff,
            BackboneKind::Resnet50 => CropMode::Spin,
        },
        ..LoaderOptions::default()
    };
    Ok(Loader::new(vec![source], options, smpl)?)
}

fn load_body(section: Option<&BodyModelSection>) -> anyhow::Result<(BodyModel, String)> {
    match section {
        None => load_body_files(None, None, None),
        Some(s) => load_body_files(Some(&s.path), s.halpe.as_deref(), s.h36m.as_deref()),
    }
}

/// The body model at `path` (`.pkl` / `.npz` / `.safetensors`) with optional extra regressors,
/// or the surrogate when `path` is `None`; with the name every report prints.
pub(crate) fn load_body_files(
    path: Option<&Path>,
    halpe: Option<&Path>,
    h36m: Option<&Path>,
) -> anyhow::Result<(BodyModel, String)> {
    let Some(path) = path else {
        if halpe.is_some() || h36m.is_some() {
            bail!("a regressor was given without a body model file (the surrogate has its own)");
        }
        return Ok((BodyModel::surrogate(), "surrogate (licence-free; not SMPL)".to_owned()));
    };
    let mut body = grouprec_smpl::load::load_body_model(path)
        .with_context(|| format!("body model {}", path.display()))?;
    let nv = body.data.num_vertices;
    if let Some(p) = halpe {
        body.halpe = Some(grouprec_smpl::load::load_regressor_npy(p, nv)?);
    }
    if let Some(p) = h36m {
        body.h36m = Some(grouprec_smpl::load::load_regressor_npy(p, nv)?);
    }
    Ok((body, path.display().to_string()))
}

/// The weight file inside a training checkpoint directory.
pub const CHECKPOINT_WEIGHTS: &str = "model.safetensors";

/// Builds the model and reads `weights` strictly: the full model's keys, or — for a model
/// with a backbone evaluated on features — the head's alone.
fn load_model(
    config: &ModelConfig,
    weights: Option<&CheckpointSpec>,
    device: &Device,
) -> anyhow::Result<(GroupRec, Option<String>)> {
    let model = GroupRec::new(config, device)?;
    let Some(spec) = weights else { return Ok((model, None)) };
    let path = &spec.path;
    let file = if path.is_dir() { path.join(CHECKPOINT_WEIGHTS) } else { path.to_owned() };
    if !file.is_file() {
        bail!("weights {}: no such file", file.display());
    }
    let spec = CheckpointSpec { path: file.clone(), ..spec.clone() };
    let name = Some(file.display().to_string());
    match model.import_checkpoint(&spec) {
        Ok((m, report)) => {
            eprintln!("read {}: {report}", file.display());
            Ok((m, name))
        }
        Err(full) if model.backbone.is_some() => {
            let (head, report) = model.head.import_checkpoint(&spec).with_context(|| {
                format!(
                    "{}: neither the full {} model ({full}) nor its head",
                    file.display(),
                    config.model
                )
            })?;
            eprintln!("read {} (head only; evaluated on features): {report}", file.display());
            Ok((GroupRec { head, ..model }, name))
        }
        Err(e) => Err(e).with_context(|| format!("importing {}", file.display())),
    }
}

/// One batch through the model: crops through the full model, features through the head.
fn predict(
    model: &GroupRec,
    batch: &grouprec_data::sample::Batch,
    smpl: &Smpl,
    device: &Device,
    rng: Option<&mut GumbelRng>,
) -> Result<ModelOutput, EvalError> {
    let noise = match rng {
        Some(r) => GumbelNoise::Sampled(r),
        None => GumbelNoise::Off,
    };
    let joints = model.head.config.head_kind == HeadKind::Joints;
    if batch.crops.is_some() {
        let input = batch.model_input(device);
        if joints {
            model.predict_joints(&input, noise).map(Into::into).map_err(EvalError::model)
        } else {
            model.predict(&input, noise, smpl).map(Into::into).map_err(EvalError::model)
        }
    } else {
        let input = batch.head_input(device);
        if joints {
            model.head.predict_joints(&input, noise).map(Into::into).map_err(EvalError::model)
        } else {
            model.head.predict(&input, noise, smpl).map(Into::into).map_err(EvalError::model)
        }
    }
}

fn describe(config: &ModelConfig) -> String {
    let scales = if config.individual || config.scales.is_empty() {
        "individual".to_owned()
    } else {
        config.scales.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
    };
    let relation = match config.relation {
        RelationMode::Chunks => format!("chunks of {}", config.slots),
        RelationMode::Neighbourhoods => {
            format!("whole frames, neighbourhoods of {}", config.slots)
        }
    };
    format!("{} (scales {scales}, N = {}; {relation})", config.model, config.slots)
}

/// Runs the whole evaluation and returns the report (without writing it).
fn evaluate(
    resolved: &Resolved,
    weights: Option<&CheckpointSpec>,
    device_name: DeviceName,
) -> anyhow::Result<Report> {
    let Resolved { config, protocol } = resolved;
    let device = grouprec_device::device(device_name)?;
    let (body, body_name) = load_body(config.body_model.as_ref())?;
    let smpl = Smpl::new(&body, &device);
    let slots = config.model.slots;
    let grouping = (slots, config.model.relation.whole_frames());
    let batch_size = config.batch_size.unwrap_or(protocol.batch_size);
    let mut crop_loader = None;
    let (samples, dataset) = match &config.data {
        DataSection::Synthetic { name, scenes, seed, generator } => (
            synthetic_samples(
                name,
                *scenes,
                *seed,
                generator.as_ref(),
                &config.model,
                &device,
                &body,
            )?,
            format!("{name} (synthetic, {scenes} scenes, seed {seed})"),
        ),
        DataSection::Dataset { dataset } => (
            // A model with a backbone sees crops cut from the images; `relation_head` reads
            // the features of the file (or of its cache_dir).
            match config.model.backbone()? {
                Some(backbone) => {
                    crop_loader = Some(dataset_crop_loader(
                        dataset, grouping, batch_size, backbone, &body, &device,
                    )?);
                    Vec::new()
                }
                None => dataset_samples(dataset, grouping, &body, &device)?,
            },
            format!(
                "{} ({:?}, {}, {})",
                dataset.name,
                dataset.format,
                dataset.split,
                dataset.root.display()
            ),
        ),
    };
    let (model, weights_name) = load_model(&config.model, weights, &device)?;
    if weights_name.is_none() {
        eprintln!("warning: no --weights: the model is randomly initialised");
    }
    let mut rng = (config.noise == NoiseMode::Sampled).then(|| GumbelRng::seeded(config.seed));
    let noise = match config.noise {
        NoiseMode::Off => NoiseSetting::Off,
        NoiseMode::Sampled => NoiseSetting::Sampled { seed: config.seed },
    };
    let (count, batches): (usize, Box<dyn Iterator<Item = Result<Batch, DataError>>>) =
        match &crop_loader {
            Some(loader) => {
                let plan = loader.plan_seeded(0, 0); // unshuffled: the reader's order
                (loader.num_batches(plan.len()), Box::new(loader.batches(plan)))
            }
            None => {
                let padding = Padding::for_samples(grouping.1, slots);
                let chunks: Vec<&[GroupSample]> = samples.chunks(batch_size).collect();
                (
                    chunks.len(),
                    Box::new(chunks.into_iter().map(move |c| collate_padded(c, padding))),
                )
            }
        };
    let bar = progress(count as u64);
    let mut evaluator = Evaluator::new(protocol.clone(), &body, &device)?;
    // Ground truth the batches do not carry (JTA's evaluation skeleton, GigaCrowd's HVIP
    // depth, annotated frames without people) comes from the dataset's own frames.
    if let DataSection::Dataset { dataset } = &config.data {
        let ds = grouprec_data::config::open_dataset(dataset)?;
        evaluator.add_annotations(&*ds)?;
    }
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    for (i, batch) in batches.enumerate() {
        let batch = batch?;
        let out = predict(&model, &batch, &smpl, &device, rng.as_mut())?;
        evaluator.add_batch(&batch, &out, &smpl)?;
        bar.inc(1);
        if !tty && (i + 1) % (count / 10).max(1) == 0 {
            eprintln!("eval: batch {}/{count}", i + 1);
        }
    }
    bar.finish_and_clear();
    let run = RunInfo {
        model: describe(&config.model),
        weights: weights_name,
        body_model: body_name,
        noise,
        dataset,
        device: device_name.to_string(),
    };
    Ok(evaluator.finish(run)?)
}

fn progress(len: u64) -> indicatif::ProgressBar {
    crate::progress::bar(len, "eval {bar:40} {pos}/{len} batches [{elapsed}<{eta}]")
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let mut resolved = read_config(&args.config)?;
    if let Some(mode) = args.relation {
        resolved.config.model.relation = mode;
    }
    if let DataSection::Dataset { dataset } = &mut resolved.config.data {
        args.image_limit.apply([dataset]);
    }
    if let Some(warning) = eval_surrogate_warning(&resolved.config) {
        eprintln!("{warning}");
    }
    let device = args.device.or(resolved.config.device).unwrap_or(DeviceName::Cpu);
    let weights = args.weights.as_deref().map(|p| args.layout.spec(p));
    let report = evaluate(&resolved, weights.as_ref(), device)?;
    let dir = args
        .output
        .clone()
        .or_else(|| resolved.config.output.clone())
        .unwrap_or_else(|| crate::output::default_path(&["eval", &resolved.protocol.name]));
    report.write(&dir).with_context(|| format!("writing the report to {}", dir.display()))?;
    println!("{}", report.to_markdown());
    println!("wrote {} and {}", dir.join("report.json").display(), dir.join("report.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SYNTHETIC: &str = include_str!("../../../configs/eval/synthetic.toml");

    #[test]
    fn eval_cmd_configs_parse_strictly() {
        for text in [
            SYNTHETIC,
            include_str!("../../../configs/eval/panoptic.toml"),
            include_str!("../../../configs/eval/jta.toml"),
            include_str!("../../../configs/eval/gigacrowd.toml"),
            include_str!("../../../configs/eval/gigacrowd_whole_crowd.toml"),
            include_str!("../../../configs/eval/demo.toml"),
        ] {
            parse_config(text).expect("config parses");
        }
        // the two GigaCrowd configs differ in the relation mode (and the output) only
        let mode = |text: &str| parse_config(text).expect("parses").config.model.relation;
        assert_eq!(
            mode(include_str!("../../../configs/eval/gigacrowd.toml")),
            RelationMode::Chunks
        );
        assert_eq!(
            mode(include_str!("../../../configs/eval/gigacrowd_whole_crowd.toml")),
            RelationMode::Neighbourhoods
        );
        let err = parse_config(&format!("{SYNTHETIC}\nbogus = 1\n")).expect_err("unknown key");
        assert!(format!("{err:#}").contains("bogus"), "{err:#}");
        let err = parse_config(
            &SYNTHETIC.replace("preset = \"synthetic\"", "preset = \"synthetic\"\nbatch_sise = 3"),
        )
        .expect_err("protocol key");
        assert!(format!("{err:#}").contains("batch_sise"), "{err:#}");
        let err =
            synthetic_config(Some(&serde_json::json!({"grops": [1, 2]})), 2048).expect_err("key");
        assert!(err.to_string().contains("grops"), "{err}");
        let c = synthetic_config(Some(&serde_json::json!({"groups": [1, 2]})), 64).expect("ok");
        assert_eq!((c.groups, c.feature_dim), ((1, 2), 64));
    }

    #[test]
    fn eval_on_a_real_dataset_with_the_surrogate_warns_naming_the_key() {
        let config = |text: &str| parse_config(text).expect("config").config;
        // the shipped Panoptic config names SMPL; without it the warning names the key
        let mut panoptic = config(include_str!("../../../configs/eval/panoptic.toml"));
        assert_eq!(eval_surrogate_warning(&panoptic), None);
        panoptic.body_model = None;
        let text = eval_surrogate_warning(&panoptic).expect("a warning");
        assert!(text.contains("`[body_model] path`") && text.contains("(Panoptic)"), "{text}");
        let giga = config(include_str!("../../../configs/eval/gigacrowd.toml"));
        assert!(eval_surrogate_warning(&giga).is_some_and(|t| t.contains("GigaCrowd")));
        // JTA's joint model predicts joints without a body model
        assert_eq!(
            eval_surrogate_warning(&config(include_str!("../../../configs/eval/jta.toml"))),
            None
        );
        // the synthetic demo split is made on the surrogate: nothing to warn about
        assert_eq!(
            eval_surrogate_warning(&config(include_str!("../../../configs/eval/demo.toml"))),
            None
        );
    }

    #[test]
    fn eval_cmd_runs_on_the_synthetic_split() {
        // Tiny split, random weights: the run completes, counts add up, numbers are finite.
        let text = SYNTHETIC
            .replace("scenes = 16", "scenes = 2")
            .replace("batch_size = 8", "batch_size = 2");
        let resolved = parse_config(&text).expect("config");
        let report = evaluate(&resolved, None, DeviceName::Flex).expect("evaluate");
        assert_eq!(
            report.counts.frames,
            report.counts.frames - report.counts.frames_without_people
        );
        assert!(report.counts.gt_people > 0);
        assert_eq!(report.counts.matched, report.counts.gt_people);
        for k in ["mpjpe_lsp", "pa_mpjpe_lsp", "pve"] {
            assert!(report.value(k).is_some_and(f64::is_finite), "{k}");
        }
        assert!(report.to_markdown().contains("RANDOM INITIALISATION"));
        // The whole-crowd mode (as --relation neighbourhoods sets it): one sample per scene,
        // the same people scored, the mode named in the report.
        let mut whole = resolved.clone();
        whole.config.model.relation = RelationMode::Neighbourhoods;
        let w = evaluate(&whole, None, DeviceName::Flex).expect("evaluate whole frames");
        assert_eq!(
            (w.counts.gt_people, w.counts.matched),
            (report.counts.gt_people, report.counts.gt_people)
        );
        assert!(w.value("mpjpe_lsp").is_some_and(f64::is_finite));
        assert!(
            w.to_markdown().contains("whole frames, neighbourhoods of 8"),
            "{}",
            w.to_markdown()
        );
        // A training checkpoint directory: its model.safetensors is read strictly.
        let dir = std::env::temp_dir().join(format!("grouprec-eval-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let device = grouprec_device::flex();
        let model = GroupRec::new(&resolved.config.model, &device).expect("model");
        model.save_safetensors(&dir.join(CHECKPOINT_WEIGHTS)).expect("save");
        let (_, name) =
            load_model(&resolved.config.model, Some(&CheckpointSpec::new(&dir)), &device)
                .expect("load");
        assert!(name.is_some_and(|n| n.ends_with(CHECKPOINT_WEIGHTS)));
        assert!(
            load_model(
                &resolved.config.model,
                Some(&CheckpointSpec::new(dir.join("nope"))),
                &device
            )
            .is_err()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn eval_cmd_runs_a_backbone_model_on_crops_cut_from_the_images() {
        // An official-format dataset with images: the full model (ResNet-50 + head, random
        // weights) sees SPIN crops through the loader, every person is scored.
        let dir = std::env::temp_dir().join(format!("grouprec-eval-crops-{}", std::process::id()));
        let root = grouprec_data::fixtures::example_official(&dir, "COCO").expect("fixture");
        let text = format!(
            "batch_size = 4\n[model]\nmodel = \"relation\"\nbackbone = \"resnet50\"\n\
             scales = [1, 3]\nslots = 4\nappearance_dim = 32\nhidden_dim = 16\n\
             [data]\nsource = \"dataset\"\n[data.dataset]\nname = \"COCO\"\n\
             format = \"official_pkl\"\nroot = \"{}\"\nsplit = \"test\"\n\
             [protocol]\npreset = \"synthetic\"\n",
            root.display()
        );
        let resolved = parse_config(&text).expect("config");
        let report = evaluate(&resolved, None, DeviceName::Flex).expect("evaluate");
        // 3 + 0 + 10 + 1 people in the fixture's four frames
        assert_eq!((report.counts.gt_people, report.counts.matched), (14, 14));
        assert!(report.value("mpjpe_lsp").is_some_and(f64::is_finite));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
