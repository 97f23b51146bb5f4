//! `annotate`: pseudo ground truth (`grouprec_train::annotate`, CrowdRec's per-image
//! fine-tuning) on the synthetic crowds' test split, where the 3D truth is known: the
//! network's own prediction, annotation without the crowd term, and with it, scored on
//! MPJPE / PA-MPJPE / PVE and PCOD, with the reprojection error against the noisy keypoints
//! the fits see and the time per image (`grouprec_train::annotate_eval`).
//!
//! The model is a trained one (`grouprec train --config configs/demo.toml` writes it); its
//! relation head is fine-tuned on synthetic features, which is the `--fine-tune head` mode of
//! real images (features computed once).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use burn::prelude::*;
use clap::Args;
use grouprec_model::full::GroupRec;
use grouprec_rng::SplitMix64;
use grouprec_smpl::Smpl;
use grouprec_train::annotate::{Annotator, FitSettings, image_batches};
use grouprec_train::annotate_eval::{
    KeypointNoise, Score, noisy_targets, score_annotation, score_network,
};
use grouprec_train::checkpoint;
use grouprec_train::config::TrainConfig;
use grouprec_train::step::EvalBody;
use grouprec_train::trainer::{SampleSet, TrainData, body_model, padding};

/// `grouprec-bench annotate` options.
#[derive(Debug, Args)]
pub struct AnnotateArgs {
    /// The training config of the model (its synthetic data and model sections).
    #[arg(long, default_value = "configs/demo.toml")]
    pub config: PathBuf,
    /// The trained weights: a `model.safetensors`, or a training output / checkpoint directory
    /// (its newest epoch).
    #[arg(long, default_value = "output/demo")]
    pub weights: PathBuf,
    /// Test images to annotate (the first N; default all).
    #[arg(long)]
    pub images: Option<usize>,
    /// Keypoint noise, px (1 σ).
    #[arg(long, default_value_t = 3.0)]
    pub noise_px: f64,
    /// Fraction of keypoints treated as occluded (larger noise, low confidence).
    #[arg(long, default_value_t = 0.2)]
    pub occluded: f64,
    /// `N` of an image's first fit batch (CrowdRec's GigaCrowd run: 260; its demo: 100).
    #[arg(long, default_value_t = 260)]
    pub first_iterations: usize,
    /// `N` of the image's later fit batches (100; the demo: 50).
    #[arg(long, default_value_t = 100)]
    pub later_iterations: usize,
    /// AdamW's base learning rate.
    #[arg(long, default_value_t = 1e-5)]
    pub lr: f64,
}

fn weights_file(path: &Path) -> anyhow::Result<PathBuf> {
    if path.is_file() {
        return Ok(path.to_owned());
    }
    let dir = checkpoint::resolve(path).with_context(|| format!("weights {}", path.display()))?;
    Ok(dir.join(checkpoint::MODEL_FILE))
}

/// Runs the study and prints its table.
pub fn run(args: &AnnotateArgs) -> anyhow::Result<()> {
    let config = TrainConfig::from_file(&args.config)?;
    let body = body_model(&config)?;
    let plain = grouprec_device::flex();
    let data = TrainData::synthetic(&config, &body, &plain)?;
    let SampleSet::Memory(samples) = &data.test else {
        bail!("{}: annotate needs a synthetic test split", args.config.display());
    };
    let ad = plain.clone().autodiff();
    let file = weights_file(&args.weights)?;
    let (model, report) = GroupRec::new(&config.model, &ad)?
        .import(&file)
        .with_context(|| format!("weights {}", file.display()))?;
    eprintln!("weights {}: {report}", file.display());
    let settings = FitSettings {
        lr: args.lr,
        first_iterations: args.first_iterations,
        later_iterations: args.later_iterations,
        ..FitSettings::default()
    };
    let noise = KeypointNoise {
        sigma_px: args.noise_px,
        occluded_fraction: args.occluded,
        ..KeypointNoise::default()
    };
    let mut rng = SplitMix64(noise.seed);
    let mut images = image_batches(samples, padding(&config), settings.max_people)?;
    if let Some(n) = args.images {
        images.truncate(n);
    }
    let images: Vec<_> = images
        .iter()
        .map(|batches| {
            batches.iter().map(|b| noisy_targets(b, &noise, &mut rng)).collect::<Vec<_>>()
        })
        .collect();
    let people: usize = images.iter().flatten().map(|fb| fb.batch.num_people()).sum();
    eprintln!(
        "{} test images, {people} people; keypoints ±{} px, {:.0} % occluded (±{} px, confidence {})",
        images.len(),
        noise.sigma_px,
        100.0 * noise.occluded_fraction,
        noise.occluded_sigma_px,
        noise.occluded_conf
    );
    let body_eval = EvalBody::new(&body, &plain);
    let smpl = Smpl::new(&body, &ad);
    let mut rows: Vec<(&str, Score)> = Vec::new();
    rows.push((
        "network (no fine-tuning)",
        score_network(&model.valid(), &images, &body_eval, &plain)?,
    ));
    for (name, weights) in [
        ("annotation, no crowd term", grouprec_losses::FitWeights::without_crowd()),
        ("annotation, crowd term (CrowdRec)", grouprec_losses::FitWeights::crowdrec()),
    ] {
        let annotator =
            Annotator::new(&model, &smpl, ad.clone(), FitSettings { weights, ..settings });
        eprintln!("{name} …");
        rows.push((name, score_annotation(&annotator, &images, &body_eval, &plain)?));
    }
    println!(
        "| | MPJPE (mm) | PA-MPJPE (mm) | PVE (mm) | PCOD (%) | reprojection (px) | iterations / image | s / image |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let f = |v: Option<f64>| v.map_or("–".to_owned(), |v| format!("{v:.1}"));
    for (name, s) in rows {
        println!(
            "| {name} | {} | {} | {} | {} | {:.2} | {:.0} | {:.2} |",
            f(s.summary.mpjpe),
            f(s.summary.pa_mpjpe),
            f(s.summary.pve),
            f(s.pcod),
            s.reprojection_px,
            s.iterations_per_image,
            s.seconds_per_image
        );
    }
    Ok(())
}
