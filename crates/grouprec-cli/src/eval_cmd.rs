//! `grouprec eval`: run a model over a dataset split and write the paper-layout report —
//! [`grouprec_eval::run::EvalRun`] with the options of the command line (the config's layout
//! is documented there).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use grouprec_device::DeviceName;
use grouprec_eval::run::{EvalConfig, EvalEvent, EvalRun};
use grouprec_model::{HeadKind, RelationMode};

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
    pub layout: crate::args::LayoutArgs,
    /// Output directory for report.json and report.md (overrides the config's `output`;
    /// default `output/eval/<protocol>`).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Device (cpu, ndarray, flex, wgpu, cuda); overrides the config's `device`.
    #[arg(long)]
    pub device: Option<DeviceName>,
    /// Relation mode, overriding the config's `[model] relation`: `chunks` (official: samples
    /// of 8 people in the file's order) or `neighbourhoods` (whole frames, each person
    /// reasoning over its 8 nearest).
    #[arg(long, value_name = "MODE")]
    pub relation: Option<RelationMode>,
    #[command(flatten)]
    pub image_limit: crate::args::ImageLimitArgs,
}

/// [`crate::guards::surrogate_warning`] for an evaluation config (`[body_model] path`).
fn surrogate_warning(config: &EvalConfig) -> Option<String> {
    let use_ = crate::guards::BodyModelUse {
        real_datasets: &config.real_datasets(),
        body_model_set: config.body_model.is_some(),
        smpl_head: config.model.model.head_kind() == HeadKind::Smpl,
    };
    crate::guards::surrogate_warning(use_, "[body_model] path", "[body_model] halpe")
}

fn progress(len: u64) -> indicatif::ProgressBar {
    crate::progress::bar(len, "eval {bar:40} {pos}/{len} batches [{elapsed}<{eta}]")
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let mut config = EvalConfig::from_file(&args.config)?;
    if let Some(mode) = args.relation {
        config.model.relation = mode;
    }
    args.image_limit.apply(config.datasets_mut());
    if let Some(warning) = surrogate_warning(&config) {
        eprintln!("{warning}");
    }
    let configured = match &config.device {
        Some(name) => Some(
            name.parse::<DeviceName>()
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("{}: device", args.config.display()))?,
        ),
        None => None,
    };
    let device_name = args.device.or(configured).unwrap_or(DeviceName::Cpu);
    let device = grouprec_device::device(device_name)?;
    let dir = args.output.clone().unwrap_or_else(|| config.output_dir());
    let run = EvalRun {
        config,
        weights: args.weights.as_deref().map(|p| args.layout.spec(p)),
        device_label: device_name.to_string(),
        synthetic: Some(&grouprec_train::SyntheticEvalSplit),
    };
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut bar = None;
    let mut frame_bar: Option<indicatif::ProgressBar> = None;
    let report = run.run(&device, &mut |event| match event {
        EvalEvent::WeightsRead { file, report, head_only: false } => {
            eprintln!("read {}: {report}", file.display());
        }
        EvalEvent::WeightsRead { file, report, head_only: true } => {
            eprintln!("read {} (head only; evaluated on features): {report}", file.display());
        }
        EvalEvent::RandomWeights => {
            eprintln!("warning: no --weights: the model is randomly initialised");
        }
        EvalEvent::Batch { done, total } => {
            bar.get_or_insert_with(|| progress(total as u64)).inc(1);
            if !tty && done % (total / 10).max(1) == 0 {
                eprintln!("eval: batch {done}/{total}");
            }
        }
        EvalEvent::DetectorRead { line } => eprintln!("{line}"),
        EvalEvent::Frame { done, total } => {
            let frames = frame_bar.get_or_insert_with(|| {
                crate::progress::bar(
                    total as u64,
                    "detect {bar:40} {pos}/{len} frames {msg} [{elapsed}<{eta}]",
                )
            });
            frames.set_message("");
            frames.set_position(done as u64);
            if !tty && done > 0 && done % (total / 10).max(1) == 0 {
                eprintln!("eval: frame {done}/{total} detected");
            }
        }
        EvalEvent::Slices { done, total } => {
            if let Some(frames) = &frame_bar {
                frames.set_message(format!("slices {done}/{total}"));
            }
        }
    })?;
    for bar in [bar, frame_bar].into_iter().flatten() {
        bar.finish_and_clear();
    }
    report.write(&dir).with_context(|| format!("writing the report to {}", dir.display()))?;
    println!("{}", report.to_markdown());
    println!("wrote {} and {}", dir.join("report.json").display(), dir.join("report.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(name: &str) -> EvalConfig {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/eval").join(name);
        EvalConfig::from_file(&path).expect("config")
    }

    #[test]
    fn eval_on_a_real_dataset_with_the_surrogate_warns_naming_the_key() {
        // the shipped Panoptic config names SMPL; without it the warning names the key
        let mut panoptic = config("panoptic.toml");
        assert_eq!(surrogate_warning(&panoptic), None);
        panoptic.body_model = None;
        let text = surrogate_warning(&panoptic).expect("a warning");
        assert!(text.contains("`[body_model] path`") && text.contains("(Panoptic)"), "{text}");
        let giga = config("gigacrowd.toml");
        assert!(surrogate_warning(&giga).is_some_and(|t| t.contains("GigaCrowd")));
        // JTA's joint model predicts joints without a body model
        assert_eq!(surrogate_warning(&config("jta.toml")), None);
        // the synthetic demo split is made on the surrogate: nothing to warn about
        assert_eq!(surrogate_warning(&config("demo.toml")), None);
    }
}
