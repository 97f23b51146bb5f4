//! `grouprec data stats`, `grouprec data cache-features` and `grouprec data render`: dataset
//! statistics, the backbone feature cache, and the rendered crowds.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use grouprec_data::annotation::{FrameAnnotation, PersonAnnotation, Split};
use grouprec_data::config::{DataConfig, DatasetConfig, DatasetFormat, open_dataset};
use grouprec_data::features::{CacheJob, CacheProgress, write_feature_cache};
use grouprec_data::groups::CropStyle;
use grouprec_data::stats::dataset_stats;
use grouprec_model::full::GroupRec;
use grouprec_model::model::{ModelConfig, ModelKind};
use grouprec_train::config::DataSourceKind;
use grouprec_train::features::backbone_extractor;
use serde::Deserialize;

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Per-dataset counts (frames, people, people-per-frame histogram) of a config's datasets.
    #[command(after_help = "Examples:\n  \
        grouprec data stats --config configs/data/official_pkl.toml\n  \
        grouprec data stats --config configs/official_relation_head.toml")]
    Stats {
        /// Training or evaluation config (TOML).
        #[arg(long)]
        config: PathBuf,
    },
    /// Run a backbone over every person crop of a dataset and write sharded feature files
    /// (resumable: finished shards are kept).
    #[command(after_help = "Examples:\n  \
        grouprec data cache-features --config configs/data/cache_features.toml\n  \
        grouprec data cache-features --config configs/data/cache_features.toml --output output/features")]
    CacheFeatures(CacheFeaturesArgs),
    /// Draw a training config's synthetic crowds as photos with their ground truth in the
    /// official annotation layout (`<output>/{train,val,test}/`), as `[data] source =
    /// "rendered"` does at its first run.
    #[command(after_help = "Examples:\n  \
        grouprec data render --config configs/rendered_demo.toml\n  \
        grouprec data render --config configs/rendered_demo.toml --output output/rendered-b")]
    Render {
        /// Training config: its `[data.synthetic]` scenes and `[data.rendered]` look.
        #[arg(long)]
        config: PathBuf,
        /// Where the set is written (default: `[data.rendered] cache`).
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

#[derive(Debug, Args)]
pub struct CacheFeaturesArgs {
    /// Config naming the datasets, the backbone and the cache directory (TOML).
    #[arg(long)]
    pub config: PathBuf,
    /// Cache root for every dataset (`<output>/<dataset>/<split>/shard-*.safetensors`),
    /// replacing the config's `cache_dir`s; default: each dataset's `cache_dir`, else
    /// `[features] cache_dir`, else `output/features`.
    #[arg(long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub image_limit: crate::args::ImageLimitArgs,
}

pub fn run(command: DataCommand) -> anyhow::Result<()> {
    match command {
        DataCommand::Stats { config } => {
            print!("{}", stats(&config)?);
            Ok(())
        }
        DataCommand::CacheFeatures(args) => cache_features(&args),
        DataCommand::Render { config, output } => render(&config, output),
    }
}

/// Statistics of whatever datasets a config names: a `[data]` section of datasets, a training
/// config (`[data] source = "synthetic"` or `"datasets"` with `[data.train|val|test]`), or an
/// evaluation config (`[data] source = "dataset"` with `[data.dataset]`).
fn stats(path: &Path) -> anyhow::Result<String> {
    let mut out = String::new();
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    if text.trim().is_empty() {
        bail!("{}: the config file is empty", path.display());
    }
    let doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let data = doc.get("data").and_then(toml::Value::as_table);
    let source = data.and_then(|d| d.get("source")).and_then(toml::Value::as_str);
    let training = doc.contains_key("run")
        || data.is_some_and(|d| d.contains_key("synthetic") || d.contains_key("train"))
        || source == Some("datasets");
    if source == Some("dataset") {
        let dataset = data.and_then(|d| d.get("dataset")).cloned().with_context(|| {
            format!("{}: [data] source = \"dataset\" without [data.dataset]", path.display())
        })?;
        let dataset =
            dataset.try_into().with_context(|| format!("{}: [data.dataset]", path.display()))?;
        let config = DataConfig { datasets: vec![dataset], ..DataConfig::default() };
        dataset_section_stats(&config, path, &mut out)?;
    } else if training {
        let config = grouprec_train::TrainConfig::from_toml(&text, path)?;
        match config.data.source {
            // The rendered set draws the synthetic scenes (before leaving out the people
            // too hidden to annotate).
            DataSourceKind::Synthetic | DataSourceKind::Rendered => {
                synthetic_stats(&config, &mut out)?
            }
            DataSourceKind::Datasets => {
                for (split, d) in [
                    ("train", &config.data.train),
                    ("val", &config.data.val),
                    ("test", &config.data.test),
                ] {
                    if !d.datasets.is_empty() {
                        out.push_str(&format!("[data.{split}]\n"));
                        dataset_section_stats(d, path, &mut out)?;
                    }
                }
            }
        }
    } else if let Some(other) = source {
        bail!(
            "{}: [data] source = {other:?} of an evaluation config: its synthetic split is \
             generated at evaluation time (its size is its `scenes`)",
            path.display()
        );
    } else {
        dataset_section_stats(&DataConfig::from_toml(&text, path)?, path, &mut out)?;
    }
    Ok(out)
}

fn dataset_section_stats(config: &DataConfig, path: &Path, out: &mut String) -> anyhow::Result<()> {
    if config.datasets.is_empty() {
        out.push_str(&format!("{}: no [[data.datasets]]\n", path.display()));
    }
    let (mut frames, mut people, mut samples) = (0, 0, 0);
    for d in &config.datasets {
        if d.format == DatasetFormat::Synthetic {
            out.push_str(&format!(
                "{} (synthetic): generated by the trainer; give the training config itself to \
                 count its scenes\n",
                d.name
            ));
            continue;
        }
        let dataset = open_dataset(d).with_context(|| format!("opening dataset {}", d.name))?;
        let s = dataset_stats(dataset.as_ref(), config.slots)?;
        out.push_str(&s.to_string());
        frames += s.frames;
        people += s.people;
        samples += s.samples;
    }
    if config.datasets.len() > 1 {
        out.push_str(&format!("total: {frames} frames, {people} people, {samples} samples\n"));
    }
    Ok(())
}

/// The synthetic splits of a training config, generated as the trainer does, counted like a
/// dataset (a scene is a frame).
fn synthetic_stats(config: &grouprec_train::TrainConfig, out: &mut String) -> anyhow::Result<()> {
    let device = grouprec_device::flex();
    let body = grouprec_train::trainer::body_model(config)?;
    for (name, scenes) in grouprec_train::trainer::synthetic_scenes(config, &body, &device)? {
        let frames = scenes
            .iter()
            .enumerate()
            .map(|(i, sc)| FrameAnnotation {
                dataset: name.to_owned(),
                frame: i.to_string(),
                width: sc.image_w,
                height: sc.image_h,
                people: sc
                    .people
                    .iter()
                    .map(|p| PersonAnnotation { occluded: p.occlusion > 0.5, ..Default::default() })
                    .collect(),
                ..Default::default()
            })
            .collect();
        let split = if name.ends_with("train") {
            Split::Train
        } else if name.ends_with("val") {
            Split::Val
        } else {
            Split::Test
        };
        let memory = grouprec_data::memory::InMemory::new(name, split, frames);
        out.push_str(&dataset_stats(&memory, config.model.slots)?.to_string());
    }
    Ok(())
}

/// The `[features]` section of a `data cache-features` config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FeaturesConfig {
    /// `relation` (HRNet-W48 on CLIFF crops) or `relation_joint` (ResNet-50 on SPIN crops).
    #[serde(default = "default_model")]
    model: ModelKind,
    /// Official full checkpoint (or safetensors / burnpack) holding `backbone.*`.
    weights: PathBuf,
    /// Device name (`cpu`, `ndarray`, `flex`, `wgpu`).
    #[serde(default = "default_device")]
    device: String,
    /// Cache root for datasets without their own `cache_dir`.
    #[serde(default)]
    cache_dir: Option<PathBuf>,
    /// Frames per shard.
    #[serde(default = "default_shard_frames")]
    shard_frames: usize,
    /// Crops per backbone call.
    #[serde(default = "default_batch")]
    batch: usize,
}

fn default_model() -> ModelKind {
    ModelKind::Relation
}
fn default_device() -> String {
    "cpu".to_owned()
}
fn default_shard_frames() -> usize {
    256
}
fn default_batch() -> usize {
    8
}

fn read_features_config(path: &Path) -> anyhow::Result<FeaturesConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let section = doc
        .get("features")
        .with_context(|| format!("{}: no [features] section", path.display()))?;
    section.clone().try_into().with_context(|| format!("{}: [features]", path.display()))
}

/// Where a dataset's shards go: `--output`, else the dataset's `cache_dir` (where training
/// reads them), else `[features] cache_dir`, else `output/features`.
fn cache_root(
    output: Option<&Path>,
    dataset: &DatasetConfig,
    features: &FeaturesConfig,
) -> PathBuf {
    output
        .map(Path::to_path_buf)
        .or_else(|| dataset.cache_dir.clone())
        .or_else(|| features.cache_dir.clone())
        .unwrap_or_else(|| crate::output::default_path(&["features"]))
}

pub fn cache_features(args: &CacheFeaturesArgs) -> anyhow::Result<()> {
    let mut data = DataConfig::from_file(&args.config)?;
    args.image_limit.apply(&mut data.datasets);
    let features = read_features_config(&args.config)?;
    let crop = match features.model {
        ModelKind::Relation => CropStyle::Cliff,
        ModelKind::RelationJoint => CropStyle::Spin,
        ModelKind::RelationHead => {
            bail!("[features] model must be relation or relation_joint (a model with a backbone)")
        }
    };
    let device = grouprec_device::device(features.device.parse()?)?;
    let template = GroupRec::new(&ModelConfig::official(features.model), &device)?;
    let (model, report) = template
        .import(&features.weights)
        .with_context(|| format!("importing {}", features.weights.display()))?;
    println!("read {}: {report}", features.weights.display());
    let backbone = model.backbone.context("the model has no backbone")?;
    let description = format!("{} from {}", backbone.kind().name(), features.weights.display());
    let mut extract = backbone_extractor(&backbone, &device);
    for d in &data.datasets {
        if d.format == DatasetFormat::Synthetic {
            println!("{}: synthetic, skipped", d.name);
            continue;
        }
        let cache_dir = cache_root(args.output.as_deref(), d, &features);
        let dataset = open_dataset(d).with_context(|| format!("opening dataset {}", d.name))?;
        let job = CacheJob {
            cache_dir: cache_dir.clone(),
            shard_frames: features.shard_frames,
            batch: features.batch,
            crop,
            backbone: description.clone(),
            image: d.read_options(),
        };
        let shards = dataset.len().div_ceil(job.shard_frames.max(1)) as u64;
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(shards);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:40}] {pos}/{len} shards {msg} ({eta})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar.set_prefix(d.name.clone());
            bar
        });
        let mut people = 0usize;
        let mut progress = |p: &CacheProgress| {
            people += p.people;
            match &bar {
                Some(bar) => {
                    bar.set_position((p.shard + 1) as u64);
                    bar.set_message(format!("{people} people"));
                }
                None => println!(
                    "{} shard {}/{}: {}",
                    d.name,
                    p.shard + 1,
                    p.shards,
                    if p.skipped {
                        "exists, skipped".to_owned()
                    } else {
                        format!("{} people", p.people)
                    }
                ),
            }
        };
        let report = write_feature_cache(dataset.as_ref(), &job, &mut extract, &mut progress)?;
        if let Some(bar) = bar {
            bar.finish();
        }
        println!(
            "{}: {} shards written, {} skipped, {} people → {}",
            d.name,
            report.written,
            report.skipped,
            report.people,
            grouprec_data::features::shard_dir(&cache_dir, &d.name, d.split).display()
        );
    }
    Ok(())
}

/// `grouprec data render`.
fn render(path: &Path, output: Option<PathBuf>) -> anyhow::Result<()> {
    let config = grouprec_train::TrainConfig::from_file(path)?;
    let mut rendered = config.data.rendered.clone();
    if let Some(dir) = output {
        rendered.cache = dir;
    }
    let body = grouprec_train::trainer::body_model(&config)?;
    let device = grouprec_device::flex();
    let d = &config.data.synthetic;
    let total = d.train_scenes + d.val_scenes + d.test_scenes;
    let bar =
        crate::progress::bar(total as u64, "render {bar:40} {pos}/{len} scenes [{elapsed}<{eta}]");
    let summary =
        grouprec_train::rendered::write_rendered(d, &rendered, &body, &device, &mut |done, _| {
            bar.set_position(done as u64);
        })?;
    bar.finish_and_clear();
    let [(tf, tp), (vf, vp), (sf, sp)] = summary.counts;
    println!(
        "{} {}: train {tf} photos / {tp} people, val {vf} / {vp}, test {sf} / {sp}",
        if summary.rendered { "rendered into" } else { "already rendered in" },
        rendered.cache.display()
    );
    println!(
        "boxes for grouprec infer --boxes: {}/{{train,val,test}}/{}",
        rendered.cache.display(),
        grouprec_train::rendered::BOXES_FILE
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_reads_a_config_of_native_fixtures() {
        let dir = std::env::temp_dir().join(format!("grouprec-data-cmd-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let coco = grouprec_data::fixtures::example_coco(&dir, false).expect("coco");
        let config = dir.join("data.toml");
        let text = format!(
            "[data]\nslots = 8\n[[data.datasets]]\nname = \"coco\"\nformat = \"coco\"\nroot = {:?}\nsplit = \"val\"\n\
             [[data.datasets]]\nname = \"synth\"\nformat = \"synthetic\"\nroot = \".\"\n",
            coco.display().to_string()
        );
        std::fs::write(&config, text).expect("config");
        let text = stats(&config).expect("stats");
        assert!(text.contains("coco (val)") && text.contains("synth (synthetic)"), "{text}");
        // a training config: the synthetic splits are generated and counted
        let train = dir.join("train.toml");
        std::fs::write(
            &train,
            "[model]\nfeature_dim = 16\n[data.synthetic]\ntrain_scenes = 3\nval_scenes = 1\n\
             test_scenes = 2\n[data.synthetic.generator]\nfeature_dim = 16\n",
        )
        .expect("train config");
        let text = stats(&train).expect("stats");
        assert!(
            text.contains("synthetic-train (train)") && text.contains("synthetic-test (test)"),
            "{text}"
        );
        assert!(text.contains("frames   3 ") && text.contains("frames   2 "), "{text}");
        let features = "[features]\nweights = \"w.pkl\"\nbogus = 1\n";
        std::fs::write(&config, features).expect("config");
        assert!(read_features_config(&config).is_err());
        std::fs::write(&config, "[features]\nweights = \"w.pkl\"\n").expect("config");
        let f = read_features_config(&config).expect("features");
        assert_eq!(
            (f.model, f.device.as_str(), f.shard_frames, f.batch),
            (ModelKind::Relation, "cpu", 256, 8)
        );
    }
}
