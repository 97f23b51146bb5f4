//! `grouprec train`: the config-driven training loop.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use grouprec_device::DeviceName;
use grouprec_io::write_atomic;
use grouprec_train::trainer::{body_model, report_table};
use grouprec_train::{Overrides, TrainConfig, TrainData, Trainer, checkpoint};

/// Ablations of the paper's Table 5 that reuse a config's data and schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Ablation {
    /// No relational module: projections and heads only ("Individual").
    Individual,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training config (TOML; see configs/).
    #[arg(long)]
    pub config: PathBuf,
    /// Output directory (logs, plot, checkpoints, report); default `[run] output`, else
    /// `output/<run name>`.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Device (cpu, ndarray, flex, wgpu, cuda); default `[run] device`.
    #[arg(long)]
    pub device: Option<DeviceName>,
    /// Epochs to train (a resumed run continues up to this many).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed of initialisation, shuffling and Gumbel noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue from a checkpoint directory, or from the newest checkpoint of an output
    /// directory.
    #[arg(long, conflicts_with = "init")]
    pub resume: Option<PathBuf>,
    /// Start from these weights (fine-tuning; overrides `[model.init]`): an official
    /// checkpoint in any layout (`--key`, `--strip-prefix`, `--add-prefix`), official-key
    /// safetensors, a burnpack, or a training checkpoint / output directory. Every network key
    /// is imported strictly; optimizer and schedule start fresh (unlike `--resume`).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// With `--init`: load the backbone alone — ImageNet weights (torchvision ResNet-50,
    /// HRNet-W48-C; classifier dropped) or a full checkpoint's `backbone.*` (`into = "backbone"`).
    #[arg(long, requires = "init")]
    pub init_backbone_only: bool,
    #[command(flatten)]
    pub layout: crate::args::LayoutArgs,
    /// Train an ablation instead of the configured model.
    #[arg(long, value_enum)]
    pub ablation: Option<Ablation>,
    #[command(flatten)]
    pub image_limit: crate::args::ImageLimitArgs,
    /// Print the effective config (every default filled in) and exit.
    #[arg(long)]
    pub print_config: bool,
}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut config = TrainConfig::from_file(&args.config)?;
    config.apply(&Overrides {
        output: args.output.clone(),
        device: args.device.map(|d| d.as_str().to_owned()),
        epochs: args.epochs,
        seed: args.seed,
        individual: args.ablation == Some(Ablation::Individual),
    })?;
    let data = &mut config.data;
    args.image_limit.apply(
        [&mut data.train, &mut data.val, &mut data.test].into_iter().flat_map(|d| &mut d.datasets),
    );
    if let Some(path) = &args.init {
        let into = args.init_backbone_only.then(|| "backbone".to_owned());
        config.model.init = Some(grouprec_io::CheckpointSpec { into, ..args.layout.spec(path) });
    } else if args.layout != crate::args::LayoutArgs::default() {
        anyhow::bail!(
            "--key / --strip-prefix / --add-prefix describe the --init checkpoint: give --init"
        );
    }
    if args.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    if let Some(warning) = crate::guards::train_surrogate_warning(&config) {
        eprintln!("{warning}");
    }
    let device_name: DeviceName = config.run.device.parse().map_err(anyhow::Error::msg)?;
    let device = grouprec_device::device(device_name)?;
    let output = config.output_dir();
    let body = body_model(&config)?;
    let data = TrainData::from_config(&config, &body, &device).context("opening the data")?;
    eprintln!(
        "{}: {} model ({} head parameters) on {device_name}; {} train / {} val / {} test samples; \
         output {}",
        config.run.name,
        if config.model.individual {
            "individual (no graph)".to_owned()
        } else {
            format!("scales {:?}, relation {}", config.model.scales, config.model.relation)
        },
        grouprec_model::full::GroupRec::new(&config.model, &device)?.head_params(),
        data.train.len(),
        data.val.len(),
        data.test.len(),
        output.display()
    );
    let mut trainer = match &args.resume {
        Some(p) => {
            let dir = checkpoint::resolve(p)?;
            eprintln!("resuming from {}", dir.display());
            Trainer::resume(config.clone(), &dir, &device)?
        }
        None => Trainer::new(config.clone(), &device, data.train.len())?,
    };
    if let Some(report) = trainer.init_report() {
        eprintln!("initialised from {report}");
    }
    let report = trainer.fit(&data)?;
    // The floor the test numbers are measured against: linear read-outs of the same features.
    let probes = grouprec_train::probe::synthetic_probes(&config, &body, &device)?;
    // And the floor of any model: every test person predicted as the training split's mean.
    let mean = grouprec_train::baseline::mean_baseline(
        &data.train,
        &data.test,
        config.run.batch_size,
        trainer.padding(),
        trainer.eval_body(),
        trainer.eval_device(),
    )?;
    let mut extra_rows: Vec<(&str, _)> =
        probes.iter().flatten().map(|p| (p.kind.label(), p.test)).collect();
    if let Some(m) = &mean {
        extra_rows.push((grouprec_train::baseline::LABEL, m.test));
    }
    let table = report_table(&config.run.name, &report, &extra_rows);
    let wall = started.elapsed().as_secs_f64();
    let probe_note = if probes.is_some() {
        "\nThe probe rows are ridge read-outs of the same test features (the person's own, and \
         with the mean of its group mates under oracle group membership) decoded and scored as \
         the model is: an individual model should reach the first, relational reasoning can \
         close the gap to the second.\n"
    } else {
        ""
    };
    let mean_note = if mean.is_some() {
        "\nThe mean row predicts every test person as the training split's mean person (each \
         joint's mean rotation, the mean shape, the mean camera translation): the floor a model \
         that learned anything from its input lies well below.\n"
    } else {
        ""
    };
    let step = grouprec_train::log::StepSeconds::mean(
        report.history.iter().flat_map(|e| std::iter::repeat_n(&e.step_seconds, e.steps)),
    );
    let md = format!(
        "# {} — training report\n\n{table}{probe_note}{mean_note}\nTime per training step \
         (mean of {} steps): {:.3} s — data {:.3} s, forward {:.3} s, backward {:.3} s, \
         optimizer {:.3} s.\n\nBest validation epoch: {}. Wall time {wall:.1} s. Config: {}.\n",
        config.run.name,
        report.history.iter().map(|e| e.steps).sum::<usize>(),
        step.total(),
        step.data,
        step.forward,
        step.backward,
        step.optimizer,
        report.best.map_or("n/a".to_owned(), |b| format!("{} ({:.1})", b.epoch + 1, b.value)),
        args.config.display()
    );
    write_atomic(&output.join("report.md"), md.as_bytes())?;
    let json = serde_json::json!({
        "name": config.run.name,
        "history": report.history,
        "best": report.best,
        "test_last": report.test_last,
        "test_best": report.test_best,
        "probes": probes,
        "mean_baseline": mean,
        "step_seconds": step,
        "wall_seconds": wall,
    });
    write_atomic(&output.join("report.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    println!("{table}");
    println!(
        "wrote {}/{{report.md, report.json, loss_curves.png, steps.jsonl, epochs.jsonl, checkpoints/, \
         scenes/ ({} pictures)}} in {wall:.1} s",
        output.display(),
        report.scenes.len()
    );
    Ok(())
}
