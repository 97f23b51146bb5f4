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
use grouprec_train::Trainer;
use grouprec_train::annotate::{Annotator, FitSettings, ImageFit, image_batches};
use grouprec_train::annotate_eval::{
    KeypointNoise, Score, noisy_targets, pseudo_samples, score_annotation, score_fits,
    score_network,
};
use grouprec_train::checkpoint;
use grouprec_train::config::TrainConfig;
use grouprec_train::step::EvalBody;
use grouprec_train::trainer::{SampleSet, TrainData, body_model, padding, synthetic_unlabelled};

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
    /// Instead of the test-split table: annotate this many fresh scenes of the config's
    /// generator (none of its splits), then train a fresh model on their pseudo labels and
    /// one on their true labels, with the config's recipe, and print both test errors.
    #[arg(long, value_name = "SCENES")]
    pub retrain: Option<usize>,
    /// Where `--retrain` keeps the fits (reused when it exists) and the two runs.
    #[arg(long, default_value = "output/annotate-retrain")]
    pub retrain_output: PathBuf,
    /// The training seeds of `--retrain` (default: the config's); each trains both models.
    #[arg(long, value_delimiter = ',')]
    pub retrain_seeds: Vec<u64>,
    /// Instead of the test-split table: time `grouprec annotate` on one photo of this many
    /// people (comma-separated) with the official `relation` model (HRNet-W48, random
    /// weights), fine-tuning the head and the full network.
    #[arg(long, value_delimiter = ',', value_name = "PEOPLE")]
    pub time_modes: Vec<usize>,
    /// With --time-modes, the largest crowd the full mode is timed on (its activations for
    /// the backward pass grow with the people).
    #[arg(long, default_value_t = 8)]
    pub full_max_people: usize,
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
    if !args.time_modes.is_empty() {
        return time_modes(args);
    }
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
    if let Some(scenes) = args.retrain {
        return retrain(args, &config, &data, &model, settings, (scenes, noise), &body);
    }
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
    print_scores(&rows);
    Ok(())
}

fn print_scores(rows: &[(&str, Score)]) {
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
}

/// `--retrain`: pseudo labels of fresh scenes, and a fresh model trained on them against one
/// trained on their truth.
fn retrain(
    args: &AnnotateArgs,
    config: &TrainConfig,
    data: &TrainData,
    model: &GroupRec,
    settings: FitSettings,
    (scenes, noise): (usize, KeypointNoise),
    body: &grouprec_smpl::BodyModel,
) -> anyhow::Result<()> {
    let plain = grouprec_device::flex();
    let ad = plain.clone().autodiff();
    let unlabelled = synthetic_unlabelled(config, body, &plain, scenes)?;
    // Its own noise stream, so the test-split table's draws are not shifted.
    let mut rng = SplitMix64(noise.seed ^ 0x005e_ed0f_u64);
    let images: Vec<Vec<_>> = image_batches(&unlabelled, padding(config), settings.max_people)?
        .iter()
        .map(|batches| batches.iter().map(|b| noisy_targets(b, &noise, &mut rng)).collect())
        .collect();
    let people: usize = images.iter().flatten().map(|fb| fb.batch.num_people()).sum();
    let out = &args.retrain_output;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let cache = out.join("fits.json");
    let body_eval = EvalBody::new(body, &plain);
    let (fits, seconds): (Vec<ImageFit>, f64) = match std::fs::read(&cache) {
        Ok(bytes) => {
            let fits: Vec<ImageFit> = serde_json::from_slice(&bytes)
                .with_context(|| format!("{}: not a fits file", cache.display()))?;
            if fits.len() != images.len() {
                bail!(
                    "{}: {} images, the run has {}; remove it to annotate again",
                    cache.display(),
                    fits.len(),
                    images.len()
                );
            }
            eprintln!("fits of {} images read from {}", fits.len(), cache.display());
            (fits, f64::NAN)
        }
        Err(_) => {
            eprintln!("annotating {} fresh scenes ({people} people) …", images.len());
            let smpl = Smpl::new(body, &ad);
            let annotator = Annotator::new(model, &smpl, ad.clone(), settings);
            let started = std::time::Instant::now();
            let mut fits = Vec::with_capacity(images.len());
            for (i, image) in images.iter().enumerate() {
                fits.push(annotator.fit_image(image)?);
                if (i + 1) % 10 == 0 || i + 1 == images.len() {
                    eprintln!(
                        "  {}/{} images, {:.0} s",
                        i + 1,
                        images.len(),
                        started.elapsed().as_secs_f64()
                    );
                }
            }
            grouprec_io::write_atomic(&cache, &serde_json::to_vec(&fits)?)
                .with_context(|| format!("writing {}", cache.display()))?;
            (fits, started.elapsed().as_secs_f64())
        }
    };
    let annotation = score_fits(&images, &fits, &body_eval, &plain, seconds);
    let network = score_network(&model.valid(), &images, &body_eval, &plain)?;
    println!(
        "Pseudo labels of {} fresh scenes ({people} people) against their truth:\n",
        images.len()
    );
    print_scores(&[("network (no fine-tuning)", network), ("annotation, crowd term", annotation)]);
    let pseudo = pseudo_samples(&unlabelled, &images, &fits, &body_eval.smpl, &plain)?;
    let seeds = if args.retrain_seeds.is_empty() {
        vec![config.run.seed]
    } else {
        args.retrain_seeds.clone()
    };
    let mut rows: Vec<(&str, u64, grouprec_train::step::EvalSummary)> = Vec::new();
    for &seed in &seeds {
        for (name, slug, train) in
            [("true labels", "true", &unlabelled), ("pseudo labels", "pseudo", &pseudo)]
        {
            let mut run = config.clone();
            run.run.seed = seed;
            run.run.name = format!("{}-{slug}-{seed}", config.run.name);
            run.run.output = Some(out.join(format!("{slug}-{seed}")));
            let split = TrainData {
                train: SampleSet::Memory(train.clone()),
                val: data.val.clone(),
                test: data.test.clone(),
            };
            eprintln!("training on the {name}, seed {seed} …");
            let mut trainer = Trainer::new(run, &plain, split.train.len())?;
            let report = trainer.fit(&split)?;
            rows.push((name, seed, report.test_last.unwrap_or_default()));
        }
    }
    println!(
        "\nA fresh model ({}, {} epochs) trained on the fresh scenes, on the test split:\n",
        config.run.name, config.run.epochs
    );
    println!("| trained on | seed | MPJPE (mm) | PA-MPJPE (mm) | PVE (mm) |");
    println!("|---|---:|---:|---:|---:|");
    let f = |v: Option<f64>| v.map_or("–".to_owned(), |v| format!("{v:.1}"));
    for (name, seed, s) in &rows {
        println!("| {name} | {seed} | {} | {} | {} |", f(s.mpjpe), f(s.pa_mpjpe), f(s.pve));
    }
    if seeds.len() > 1 {
        // Paired over seeds: pseudo − true, mean ± standard error.
        let metric = |s: &grouprec_train::step::EvalSummary, k: usize| {
            [s.mpjpe, s.pa_mpjpe, s.pve][k].unwrap_or(f64::NAN)
        };
        println!(
            "\n| pseudo − true (paired over {} seeds) | MPJPE | PA-MPJPE | PVE |",
            seeds.len()
        );
        println!("|---|---:|---:|---:|");
        let cells: Vec<String> = (0..3)
            .map(|k| {
                let d: Vec<f64> = rows
                    .chunks(2)
                    .map(|pair| metric(&pair[1].2, k) - metric(&pair[0].2, k))
                    .collect();
                let n = d.len() as f64;
                let mean = d.iter().sum::<f64>() / n;
                let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
                format!("{mean:+.1} ± {:.1}", sd / n.sqrt())
            })
            .collect();
        println!("| | {} |", cells.join(" | "));
    }
    Ok(())
}

/// A photo-sized canvas with `n` people standing in rows, and their boxes and Halpe-26
/// keypoints (a stick figure inside each box).
fn crowd_photo(
    n: usize,
) -> (grouprec_image::RgbImage, Vec<grouprec_data::annotation::PersonAnnotation>) {
    use grouprec_data::annotation::{JointLayout, Keypoints2d, PersonAnnotation};
    let (w, h) = (1920u32, 1080u32);
    let image = grouprec_image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, ((x + y) % 256) as u8])
    });
    let per_row = 10usize;
    let people = (0..n)
        .map(|i| {
            let (col, row) = ((i % per_row) as f64, (i / per_row) as f64);
            let (x, y) = (60.0 + 180.0 * col, 80.0 + 190.0 * (row % 5.0));
            let (bw, bh) = (70.0, 170.0);
            let points = (0..26)
                .map(|j| {
                    let t = j as f64 / 25.0;
                    [x + bw * (0.3 + 0.4 * ((j % 3) as f64 / 2.0)), y + bh * t, 0.9]
                })
                .collect();
            PersonAnnotation {
                id: i.to_string(),
                bbox: Some([x, y, x + bw, y + bh]),
                keypoints_2d: Some(Keypoints2d { layout: JointLayout::Halpe26, points }),
                ..Default::default()
            }
        })
        .collect();
    (image, people)
}

/// The official `relation` model (random weights) and the surrogate body, on both devices.
struct Timing {
    model: GroupRec,
    smpl: Smpl,
    body: Smpl,
    plain: Device,
    ad: Device,
}

impl Timing {
    /// One fit of `photo` in `mode` stopped at `passes` forward passes: (passes per fit
    /// batch, wall seconds).
    fn fit(
        &self,
        mode: grouprec_train::annotate::FineTune,
        photo: &(grouprec_image::RgbImage, Vec<grouprec_data::annotation::PersonAnnotation>),
        passes: usize,
    ) -> anyhow::Result<(f64, f64)> {
        use grouprec_train::annotate_images::{AnnotateJob, AnnotateSetup, ImageAnnotator};
        let annotator = ImageAnnotator::new(AnnotateSetup {
            model: &self.model,
            smpl: &self.smpl,
            body: &self.body,
            plain: self.plain.clone(),
            device: self.ad.clone(),
            settings: FitSettings {
                // N + 2 passes at least; the cap stops it there.
                first_iterations: passes - 2,
                later_iterations: passes - 2,
                max_iterations: passes,
                fine_tune: mode,
                ..FitSettings::default()
            },
            model_info: grouprec_infer::schema::ModelInfo {
                kind: "relation".into(),
                weights: None,
                body_model: None,
                relation: "chunks of 8".into(),
                gumbel_noise: "off".into(),
            },
        })?;
        let (image, people) = photo;
        let camera =
            grouprec_infer::CameraChoice::Diagonal.resolve(image.width(), image.height())?;
        let job = AnnotateJob {
            path: Path::new("crowd.png"),
            image,
            people,
            camera,
            camera_source: "diagonal",
            keypoints: Path::new("keypoints.json"),
        };
        let started = std::time::Instant::now();
        let done = annotator.annotate(&job, &mut |_| {})?;
        let total: usize = done.fit.batches.iter().map(|b| b.iterations).sum();
        let batches = done.fit.batches.len().max(1);
        Ok((total as f64 / batches as f64, started.elapsed().as_secs_f64()))
    }
}

/// `--time-modes`: seconds per forward pass and per photo of both fine-tuning modes, from two
/// fits of one photo of 2 and 42 (head) or 2 and 6 (full) forward passes (slope = one pass
/// with its backward and update; intercept = crops, backbone features, results), projected to
/// CrowdRec's 262 passes of an image's first fit batch.
fn time_modes(args: &AnnotateArgs) -> anyhow::Result<()> {
    use grouprec_train::annotate::FineTune;
    let plain = grouprec_device::flex();
    let ad = plain.clone().autodiff();
    let body = grouprec_smpl::BodyModel::surrogate();
    let t = Timing {
        model: GroupRec::official(grouprec_model::ModelKind::Relation, &ad),
        smpl: Smpl::new(&body, &ad),
        body: Smpl::new(&body, &plain),
        plain,
        ad,
    };
    // burn initialises parameters at their first use: one throwaway fit per mode, so that no
    // row pays for it.
    let one = crowd_photo(1);
    for mode in [FineTune::Head, FineTune::Full] {
        t.fit(mode, &one, 2)?;
    }
    println!(
        "| mode | people | s / forward pass (with backward and update) | s fixed per photo | s per photo at 262 passes |"
    );
    println!("|---|---:|---:|---:|---:|");
    for mode in [FineTune::Head, FineTune::Full] {
        for &n in &args.time_modes {
            if mode == FineTune::Full && n > args.full_max_people {
                continue;
            }
            let photo = crowd_photo(n);
            // Head passes are cheap: more of them, so the slope stands out of the fixed cost.
            let [few, many] = if mode == FineTune::Head { [2usize, 42] } else { [2, 6] };
            let (p0, t0) = t.fit(mode, &photo, few)?;
            let (p1, t1) = t.fit(mode, &photo, many)?;
            let slope = (t1 - t0) / (p1 - p0);
            let fixed = t0 - slope * p0;
            println!("| {mode} | {n} | {slope:.2} | {fixed:.1} | {:.0} |", fixed + 262.0 * slope);
        }
    }
    Ok(())
}
