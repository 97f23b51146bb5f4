//! `grouprec annotate`: pseudo ground truth for photos of crowds (paper §4) — the people's 2D
//! keypoints in, the trained network fine-tuned onto them image by image
//! ([`grouprec_train::annotate_images`]), the official annotation pkl, the `infer` JSON with
//! the fit and a review sheet out; resumable, with rejections applied on every run.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use grouprec_data::annotation::Split;
use grouprec_data::keypoint_file::KeypointFile;
use grouprec_device::DeviceName;
use grouprec_infer::schema::ModelInfo;
use grouprec_model::full::GroupRec;
use grouprec_model::{ModelConfig, ModelKind, RelationMode};
use grouprec_smpl::Smpl;
use grouprec_smpl::load::BodyModelSpec;
use grouprec_train::annotate::{FineTune, FitSettings};
use grouprec_train::annotate_images::{
    AnnotateOptions, AnnotateSetup, ImageAnnotator, Rejections, RunProgress, check_inputs,
    run as annotate,
};

/// Default output folder.
pub const DEFAULT_OUTPUT: &str = "output/annotate";

/// `--fine-tune`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FineTuneArg {
    /// Every parameter, backbone included (CrowdRec, EFT).
    Full,
    /// Only the relation head, on the pretrained backbone's features computed once (faster on
    /// the CPU; a departure from the released annotator).
    Head,
}

/// `--split`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SplitArg {
    /// `annot/train.pkl`.
    Train,
    /// `annot/test.pkl`.
    Test,
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
    grouprec annotate crowd/ --keypoints alphapose-results.json --weights relation_common_group8.pkl --body-model SMPL_NEUTRAL.pkl --halpe J_regressor_halpe.npy --output output/annotate\n  \
    grouprec annotate crowd/ --keypoints alphapose-results.json --weights … --fine-tune head   # large crowds on the CPU\n  \
    grouprec annotate crowd/ --keypoints alphapose-results.json --weights … --reject rejected.json   # after review: rewrites annot/train.pkl")]
pub struct AnnotateArgs {
    /// Images, or folders searched (not recursively) for .jpg/.jpeg/.png/.webp/.bmp/.tif.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// The people's 2D keypoints: AlphaPose results (Halpe-26 / Halpe-136 / COCO-17 /
    /// CrowdPose-14; `image_id` = file name) or a COCO / CrowdPose keypoint annotation file.
    #[arg(long)]
    pub keypoints: PathBuf,
    /// People of `--keypoints` with a lower detection score are left out.
    #[arg(long, default_value_t = 0.0)]
    pub min_score: f64,
    /// The trained GroupRec weights to fine-tune: official checkpoint (.pkl/.pth/.tar),
    /// official-key safetensors, burnpack, or a training checkpoint directory.
    #[arg(long, required_unless_present = "random_weights")]
    pub weights: Option<PathBuf>,
    /// Random weights (a check of the pipeline; the fits are meaningless).
    #[arg(long, conflicts_with = "weights")]
    pub random_weights: bool,
    #[command(flatten)]
    pub layout: crate::args::LayoutArgs,
    /// A TOML file whose `[model]` section is the model (a training config, e.g. of a model
    /// trained end to end); default: the run's config when `--weights` is a training
    /// checkpoint, else the official `relation` (HRNet-W48).
    #[arg(long)]
    pub model_config: Option<PathBuf>,
    /// Who reasons with whom (with the official model): `chunks` of 8 in box order, or
    /// `neighbourhoods` (the whole crowd, each person over its 8 nearest).
    #[arg(long, value_name = "MODE", default_value = "chunks", conflicts_with = "model_config")]
    pub relation: RelationMode,
    /// Body model (.pkl as distributed, .npz, .safetensors); default: the licence-free
    /// surrogate (not SMPL).
    #[arg(long)]
    pub body_model: Option<PathBuf>,
    /// Halpe-26 regressor (`J_regressor_halpe.npy`) for a body model that lacks one.
    #[arg(long)]
    pub halpe: Option<PathBuf>,
    /// Output folder; a rerun into it resumes at the first image not yet written.
    #[arg(long, default_value = DEFAULT_OUTPUT)]
    pub output: PathBuf,
    /// The split `annot/<split>.pkl` is written as.
    #[arg(long, value_enum, default_value = "train")]
    pub split: SplitArg,
    /// What is fine-tuned.
    #[arg(long, value_enum, default_value = "full")]
    pub fine_tune: FineTuneArg,
    /// A JSON dict of image (file name or stem) → indices of people to leave out of
    /// `annot/<split>.pkl`, as the review sheets number them.
    #[arg(long)]
    pub reject: Option<PathBuf>,
    /// Forward passes of an image's first fit batch before the stopping rule applies
    /// (CrowdRec's GigaCrowd run: 260; its demo: 100).
    #[arg(long, default_value_t = 260)]
    pub first_iterations: usize,
    /// The same for the image's later fit batches (100; the demo: 50).
    #[arg(long, default_value_t = 100)]
    pub later_iterations: usize,
    /// Most forward passes of one fit batch (the released loop has no cap).
    #[arg(long, default_value_t = 2000)]
    pub max_iterations: usize,
    /// Most people fitted together; larger crowds are fitted in consecutive batches.
    #[arg(long, default_value_t = 50)]
    pub max_people: usize,
    /// AdamW's base learning rate.
    #[arg(long, default_value_t = 1e-5)]
    pub lr: f64,
    /// Leave out the crowd term (the people's pelvis heights along the mean up direction).
    #[arg(long)]
    pub no_crowd_term: bool,
    #[command(flatten)]
    pub camera: crate::args::CameraArgs,
    /// No review sheets.
    #[arg(long)]
    pub no_review: bool,
    /// Longest side of a review sheet's panels in pixels; 0 = the photo's size.
    #[arg(long, value_name = "PX", default_value_t = 2048)]
    pub review_max_side: u32,
    /// Device (cpu, ndarray, flex, wgpu, cuda).
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    #[command(flatten)]
    pub image_limit: crate::args::ImageLimitArgs,
}

impl AnnotateArgs {
    fn settings(&self) -> FitSettings {
        FitSettings {
            lr: self.lr,
            first_iterations: self.first_iterations,
            later_iterations: self.later_iterations,
            max_iterations: self.max_iterations,
            max_people: self.max_people.max(1),
            weights: if self.no_crowd_term {
                grouprec_losses::FitWeights::without_crowd()
            } else {
                grouprec_losses::FitWeights::crowdrec()
            },
            fine_tune: match self.fine_tune {
                FineTuneArg::Full => FineTune::Full,
                FineTuneArg::Head => FineTune::Head,
            },
            ..FitSettings::default()
        }
    }

    fn model_config(&self) -> anyhow::Result<ModelConfig> {
        if let Some(path) = &self.model_config {
            return Ok(grouprec_infer::pipeline::read_model_config(path)?);
        }
        // A training checkpoint carries its run's architecture.
        let trained = match &self.weights {
            Some(w) => grouprec_infer::pipeline::trained_model_config(w)?,
            None => None,
        };
        match trained {
            Some(trained) => Ok(ModelConfig { relation: self.relation, ..trained }),
            None => Ok(ModelConfig {
                relation: self.relation,
                ..ModelConfig::official(ModelKind::Relation)
            }),
        }
    }
}

/// `grouprec annotate …`.
pub fn run(args: &AnnotateArgs) -> anyhow::Result<()> {
    let inputs = grouprec_infer::list_images(&args.inputs)?;
    for folder in &inputs.empty_folders {
        eprintln!("warning: {}: no images found", folder.display());
    }
    if inputs.images.is_empty() {
        bail!("no images to annotate in {:?}", args.inputs);
    }
    let keypoints = KeypointFile::read(&args.keypoints, args.min_score)?;
    let reject = match &args.reject {
        Some(path) => Rejections::read(path)?,
        None => Rejections::default(),
    };
    // What needs no model fails before the model is built.
    check_inputs(&inputs.images, &keypoints, &reject)?;
    let plain = grouprec_device::device(args.device)?;
    let ad = plain.clone().autodiff();
    let config = args.model_config()?;
    let mut model = GroupRec::new(&config, &ad)?;
    let weights = match &args.weights {
        Some(path) => {
            let file = grouprec_io::weights_file(path);
            let (loaded, report) = model
                .import_checkpoint(&args.layout.spec(&file))
                .with_context(|| format!("weights {}", file.display()))?;
            eprintln!("read {}: {report}", file.display());
            model = loaded;
            Some(file.display().to_string())
        }
        None => {
            eprintln!("warning: --random-weights: the model is randomly initialised");
            None
        }
    };
    let spec = BodyModelSpec {
        body_model: args.body_model.clone(),
        halpe: args.halpe.clone(),
        h36m: None,
    };
    let body = spec.load()?;
    if args.body_model.is_none() {
        eprintln!("note: no --body-model: the fits use the licence-free surrogate (not SMPL)");
    }
    let smpl = Smpl::new(&body, &ad);
    let body_plain = Smpl::new(&body, &plain);
    if !smpl.has_halpe() {
        bail!("body model {} has no Halpe-26 regressor: give --halpe", spec.name());
    }
    let settings = args.settings();
    let annotator = ImageAnnotator::new(AnnotateSetup {
        model: &model,
        smpl: &smpl,
        body: &body_plain,
        plain: plain.clone(),
        device: ad,
        settings,
        model_info: ModelInfo {
            kind: config.model.to_string(),
            weights: weights.clone(),
            body_model: Some(spec.name()),
            relation: format!("{} of {}", config.relation, config.slots),
            gumbel_noise: "off".into(),
        },
    })?;
    let options = AnnotateOptions {
        output: args.output.clone(),
        split: match args.split {
            SplitArg::Train => Split::Train,
            SplitArg::Test => Split::Test,
        },
        camera: args.camera.choice()?,
        read: args.image_limit.read_options(),
        review_sheets: !args.no_review,
        sheet_max_side: (args.review_max_side > 0).then_some(args.review_max_side),
        reject,
        weights: weights.unwrap_or_else(|| "random".into()),
    };
    eprintln!(
        "annotating {} image(s) from {} ({}): {} fine-tuning, {}+ iterations per image, output {}",
        inputs.images.len(),
        keypoints.path.display(),
        keypoints.format,
        settings.fine_tune,
        settings.first_iterations,
        args.output.display()
    );
    let bar = crate::progress::bar(
        inputs.images.len() as u64,
        "annotate {bar:30} {pos}/{len} images [{elapsed}<{eta}] {msg}",
    );
    let started = std::time::Instant::now();
    let summary = annotate(&annotator, &inputs.images, &keypoints, &options, &mut |p| match p {
        RunProgress::Image { index, path, people, resumed, .. } => {
            bar.set_position(index as u64);
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            if resumed {
                bar.set_message(format!("{name}: done before"));
            } else {
                bar.set_message(format!("{name}: {people} people"));
                if bar.is_hidden() {
                    eprintln!(
                        "image {}/{}: {} ({people} people)",
                        index + 1,
                        inputs.images.len(),
                        path.display()
                    );
                }
            }
        }
        RunProgress::Fit(f) => {
            if f.iteration % 5 == 0 {
                bar.set_message(format!(
                    "batch {}/{} iteration {} loss {:.4}",
                    f.batch + 1,
                    f.batches,
                    f.iteration,
                    f.loss
                ));
            }
        }
    })?;
    bar.finish_and_clear();
    for path in &summary.without_keypoints {
        eprintln!(
            "warning: {}: no entry in {}; annotated with no people",
            path.display(),
            keypoints.path.display()
        );
    }
    println!(
        "{} image(s) annotated in {:.0} s, {} done before; {} people written to {} ({} rejected); \
         review sheets in {}",
        summary.annotated,
        started.elapsed().as_secs_f64(),
        summary.resumed,
        summary.people_written,
        summary.annotation.display(),
        summary.people_rejected,
        args.output.join("review").display()
    );
    Ok(())
}
