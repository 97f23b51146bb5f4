//! `grouprec infer`: photos in; per image the people's JSON, smplx npz, OBJ meshes, one GLB
//! scene, an overlay and a side view written under `--output` — [`grouprec_infer::Pipeline`]
//! with the options of the command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use clap::{Args, ValueEnum};
use grouprec_device::DeviceName;
use grouprec_infer::{
    BoxSource, ClipOptions, ModelWeights, Pipeline, PipelineOptions, Progress, Smoothing, video,
};
use grouprec_model::{ModelKind, RelationMode};
use grouprec_smpl::load::BodyModelSpec;
use grouprec_track::TrackerConfig;
use grouprec_track::smooth::OneEuro;

use crate::args::DetectorArgs;

/// Default output root, beside the trainer's `output/`.
pub const DEFAULT_OUTPUT: &str = "output/infer";

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
    grouprec infer photos/ --weights relation_common_group8.pkl --detector-weights bytetrack_x_mot17.pth.tar --body-model SMPL_NEUTRAL.pkl --halpe J_regressor_halpe.npy --output output/infer\n  \
    grouprec infer img.jpg --arch relation_joint --weights relation_joint.pkl --boxes detections.json\n  \
    grouprec infer img.jpg --random-weights --boxes detections.json   # try the pipeline without downloads")]
pub struct InferArgs {
    /// Images, or folders searched (not recursively) for .jpg/.jpeg/.png/.webp/.bmp/.tif.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// GroupRec weights: official checkpoint (.pkl/.pth/.tar), official-key safetensors,
    /// burnpack, or a training checkpoint directory (whose `config.toml` then gives the
    /// architecture, e.g. of a model trained end to end). Must hold the backbone.
    #[arg(long, required_unless_present = "random_weights")]
    pub weights: Option<PathBuf>,
    /// Run with random weights (pipeline checks; the people are meaningless).
    #[arg(long, conflicts_with = "weights")]
    pub random_weights: bool,
    #[command(flatten)]
    pub layout: crate::args::LayoutArgs,
    /// Architecture: relation (HRNet-W48 + SMPL) or relation_joint (ResNet-50, 3D joints).
    #[arg(long, default_value = "relation")]
    pub arch: ModelKind,
    /// Who reasons with whom: `chunks` (official: samples of 8 people in detection order;
    /// people of different samples never interact) or `neighbourhoods` (the whole crowd of an
    /// image at once, each person over its 8 nearest boxes; the same output for ≤ 8 people).
    #[arg(long, value_name = "MODE", default_value = "chunks")]
    pub relation: RelationMode,
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// A detections file (COCO results JSON: image_id = file name, bbox = [x, y, w, h],
    /// score) instead of the detector.
    #[arg(long, conflicts_with = "detector_weights")]
    pub boxes: Option<PathBuf>,
    /// Boxes of `--boxes` with a lower score are dropped.
    #[arg(long, default_value_t = 0.0)]
    pub min_score: f64,
    /// Body model (.pkl as distributed, .npz, .safetensors); default: the licence-free
    /// surrogate (not SMPL; every output says so).
    #[arg(long)]
    pub body_model: Option<PathBuf>,
    /// Halpe-26 regressor (`J_regressor_halpe.npy`) for a body model that lacks one.
    #[arg(long)]
    pub halpe: Option<PathBuf>,
    /// Output folder (default `output/infer`).
    #[arg(long, default_value = DEFAULT_OUTPUT)]
    pub output: PathBuf,
    /// Device (cpu, ndarray, flex, wgpu, cuda).
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    #[command(flatten)]
    pub camera: crate::args::CameraArgs,
    /// Images whose people share one forward pass.
    #[arg(long, default_value_t = 4)]
    pub batch_images: usize,
    /// Sample the official test-time Gumbel noise with this seed (default: off, deterministic).
    #[arg(long)]
    pub gumbel_seed: Option<u64>,
    /// Skip the PNG pictures (overlay, side view, skeleton).
    #[arg(long)]
    pub no_pictures: bool,
    /// Longest side of the pictures in pixels: a larger photo (a gigapixel frame) is drawn on
    /// downscaled, its camera scaled alike; 0 = the photo's own size. JSON, npz, OBJ and GLB
    /// are never scaled.
    #[arg(long, value_name = "PX", default_value_t = grouprec_infer::scene::DEFAULT_PICTURE_MAX_SIDE)]
    pub picture_max_side: u32,
    #[command(flatten)]
    pub image_limit: crate::args::ImageLimitArgs,
    #[command(flatten)]
    pub clip: ClipArgs,
}

/// `--smooth`: how each track's motion is smoothed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SmoothArg {
    /// The One-Euro filter (rotations on the sphere, translation, joints).
    OneEuro,
    /// As predicted.
    Off,
}

/// `--track` and its settings: the inputs as the frames of one clip.
#[derive(Debug, Clone, Args)]
pub struct ClipArgs {
    /// The inputs are one clip: a video file (decoded by FFmpeg, found on the PATH), an image
    /// sequence (`frames/img_%04d.png`), or its frames in order (a folder: its images sorted by
    /// name). People are tracked through it
    /// (ByteTrack), each track's motion smoothed; `tracks/<id>.npz`, `.bvh`, `clip.glb`,
    /// `clip.json` and `clip_overlay.mp4` (with FFmpeg) are written beside the frames' files.
    #[arg(long)]
    pub track: bool,
    /// Frames per second of the clip (default: the video's, else 30).
    #[arg(long, requires = "track")]
    pub fps: Option<f64>,
    /// With --track, no `clip_overlay.mp4`.
    #[arg(long, requires = "track")]
    pub no_mp4: bool,
    /// ByteTrack's `track_thresh`: detections above it are confident; new tracks need 0.1 more.
    #[arg(long, default_value_t = 0.5, requires = "track")]
    pub track_thresh: f64,
    /// ByteTrack's `track_buffer`: frames (at 30 fps) a lost track is kept.
    #[arg(long, default_value_t = 30, requires = "track")]
    pub track_buffer: usize,
    /// ByteTrack's `match_thresh`: cost limit (1 − IoU · score) of the first association.
    #[arg(long, default_value_t = 0.8, requires = "track")]
    pub match_thresh: f64,
    /// How each track's motion is smoothed.
    #[arg(long, value_enum, default_value = "one-euro", requires = "track")]
    pub smooth: SmoothArg,
    /// One-Euro cutoff at rest, Hz (lower: smoother, more lag).
    #[arg(long, default_value_t = 1.0, requires = "track")]
    pub smooth_min_cutoff: f64,
    /// One-Euro cutoff increase per unit of speed (higher: less lag in fast motion).
    #[arg(long, default_value_t = 0.5, requires = "track")]
    pub smooth_beta: f64,
    /// Tracks seen on fewer frames are written as predicted and reported.
    #[arg(long, default_value_t = 5, requires = "track")]
    pub min_track_frames: usize,
}

impl ClipArgs {
    /// The clip run's options; `fps` is the clip's own rate when `--fps` is not given (a
    /// video's), else 30.
    pub fn options(&self, fps: Option<f64>) -> ClipOptions {
        ClipOptions {
            tracker: TrackerConfig {
                track_thresh: self.track_thresh,
                track_buffer: self.track_buffer,
                match_thresh: self.match_thresh,
                mot20: false,
                frame_rate: self.fps.or(fps).unwrap_or(30.0),
            },
            smoothing: match self.smooth {
                SmoothArg::Off => Smoothing::Off,
                SmoothArg::OneEuro => Smoothing::OneEuro(OneEuro {
                    min_cutoff: self.smooth_min_cutoff,
                    beta: self.smooth_beta,
                    ..OneEuro::default()
                }),
            },
            min_track_frames: self.min_track_frames,
            mp4: !self.no_mp4,
        }
    }
}

impl InferArgs {
    /// The pipeline's options; the boxes file and the intrinsics file are read here.
    pub(crate) fn options(&self) -> anyhow::Result<PipelineOptions> {
        if self.boxes.is_some() && self.detector.tiles.is_some() {
            bail!(
                "--tiles slices the photos for the detector, and --boxes replaces the detector \
                 with given boxes: give one of them"
            );
        }
        let weights = match &self.weights {
            Some(path) => ModelWeights::Checkpoint(self.layout.spec(path)),
            None => ModelWeights::Random,
        };
        let boxes = match (&self.boxes, &self.detector.detector_weights) {
            (Some(path), _) => BoxSource::Given {
                origin: path.display().to_string(),
                min_score: self.min_score,
                by_name: grouprec_data::detections::person_boxes_by_file_name(
                    path,
                    self.min_score,
                )?,
            },
            (None, Some(path)) => BoxSource::Detector {
                spec: self.detector.detector_layout.spec(path),
                options: self.detector.options(),
                tiles: self.detector.tiles()?,
            },
            (None, None) => {
                bail!("give --detector-weights (YOLOX checkpoint) or --boxes (detections file)")
            }
        };
        let camera = self.camera.choice()?;
        Ok(PipelineOptions {
            weights,
            arch: self.arch,
            relation: self.relation,
            boxes,
            body: BodyModelSpec {
                body_model: self.body_model.clone(),
                halpe: self.halpe.clone(),
                h36m: None,
            },
            camera,
            gumbel_seed: self.gumbel_seed,
            read: self.image_limit.read_options(),
            pictures: !self.no_pictures,
            samples_per_forward: 4,
            picture_max_side: (self.picture_max_side > 0).then_some(self.picture_max_side),
        })
    }
}

/// The note after a run whose images hold more people than a sample of `chunks` has slots:
/// those people were reconstructed in samples that never interact. `None` when no image was
/// that crowded or the relation is not `chunks`.
pub(crate) fn crowd_note(relation: RelationMode, slots: usize, crowded: usize) -> Option<String> {
    (relation == RelationMode::Chunks && crowded > 0).then(|| {
        format!(
            "note: {crowded} image(s) have more than {slots} people, reconstructed in samples of \
             {slots} in detection order that never interact; --relation neighbourhoods reasons \
             over the whole crowd, each person with their {slots} nearest"
        )
    })
}

fn progress(len: u64) -> indicatif::ProgressBar {
    crate::progress::bar(len, "infer {bar:40} {pos}/{len} images [{elapsed}<{eta}] {msg}")
}

/// `grouprec infer …`: an image that fails is reported and skipped, the others go on, and the
/// exit code is non-zero at the end if any failed.
pub fn run(args: &InferArgs) -> anyhow::Result<ExitCode> {
    let videos: Vec<&PathBuf> = args.inputs.iter().filter(|p| video::is_video(p)).collect();
    let mut video_fps = None;
    let sequence = match args.inputs.as_slice() {
        [one] if args.clip.track => video::sequence_frames(one).transpose()?,
        _ => None,
    };
    let inputs = match (videos.as_slice(), args.clip.track) {
        _ if sequence.is_some() => grouprec_infer::ImageList {
            images: sequence.unwrap_or_default(),
            empty_folders: Vec::new(),
        },
        ([], _) => grouprec_infer::list_images(&args.inputs)?,
        ([video], true) if args.inputs.len() == 1 => {
            let dir = args.output.join("frames");
            eprintln!("decoding {} into {} (ffmpeg)", video.display(), dir.display());
            let decoded = video::extract_frames(video, &dir)?;
            video_fps = decoded.fps;
            grouprec_infer::ImageList { images: decoded.frames, empty_folders: Vec::new() }
        }
        (_, true) => bail!("--track takes one video file, or the frames of one clip"),
        ([video, ..], false) => bail!(
            "{} is a video: add --track to reconstruct it as a clip (people tracked through it)",
            video.display()
        ),
    };
    let device = grouprec_device::device(args.device)?;
    for folder in &inputs.empty_folders {
        eprintln!("warning: {}: no images found", folder.display());
    }
    if inputs.images.is_empty() {
        bail!("no images to process in {:?}", args.inputs);
    }
    let mut pipeline = Pipeline::load(args.options()?, &device)?;
    if args.weights.is_none() {
        eprintln!("warning: --random-weights: the model is randomly initialised");
    }
    for line in pipeline.loaded() {
        eprintln!("{line}");
    }
    if args.body_model.is_none() && pipeline.model_info().body_model.is_some() {
        eprintln!("note: no --body-model: meshes use the licence-free surrogate (not SMPL)");
    }
    let bar = progress(inputs.images.len() as u64);
    // Inside one image: the slices of a tiled detection, then the people through the backbone.
    let inner = bar.clone();
    pipeline.set_progress(move |p| match p {
        Progress::Slices { done, total } => inner.set_message(format!("slices {done}/{total}")),
        Progress::People { done, total } => inner.set_message(format!("people {done}/{total}")),
    });
    let config = &pipeline.model().config;
    let (relation, slots) = (config.relation, config.slots);
    if args.clip.track {
        return run_clip(args, &pipeline, &inputs.images, video_fps, &bar);
    }
    let mut crowded = 0;
    let summary = pipeline.run(&inputs.images, &args.output, args.batch_images, |_, outcome| {
        match outcome {
            Ok(people) if people > slots => crowded += 1,
            Ok(_) => {}
            Err(e) => bar.suspend(|| eprintln!("error: {}", crate::error_line::one_line(e))),
        }
        bar.set_message("");
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    if let Some(note) = crowd_note(relation, slots, crowded) {
        eprintln!("{note}");
    }
    println!(
        "{} image(s) written to {} ({} people), {} failed",
        summary.written,
        args.output.display(),
        summary.people,
        summary.failed.len()
    );
    for (_, e) in &summary.failed {
        println!("  failed: {}", crate::error_line::one_line(e));
    }
    Ok(if summary.failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// `infer --track`: the frames of one clip, tracked.
fn run_clip(
    args: &InferArgs,
    pipeline: &Pipeline,
    frames: &[PathBuf],
    video_fps: Option<f64>,
    bar: &indicatif::ProgressBar,
) -> anyhow::Result<ExitCode> {
    let options = args.clip.options(video_fps);
    let summary =
        pipeline.run_clip(frames, &args.output, args.batch_images, &options, |_, r| {
            if let Err(e) = r {
                bar.suspend(|| eprintln!("error: {}", crate::error_line::one_line(e)));
            }
            bar.set_message("");
            bar.inc(1);
        })?;
    bar.finish_and_clear();
    if !summary.short.is_empty() {
        eprintln!(
            "note: {} track(s) seen on fewer than {} frames were not smoothed: {:?}",
            summary.short.len(),
            options.min_track_frames,
            summary.short
        );
    }
    if let Some(why) = &summary.mp4_skipped {
        eprintln!("note: no clip_overlay.mp4: {why}");
    }
    println!(
        "{} frame(s) written to {} ({} tracks, clip.json, tracks/<id>.npz), {} failed",
        summary.written,
        args.output.display(),
        summary.tracks.len(),
        summary.failed.len()
    );
    for (_, e) in &summary.failed {
        println!("  failed: {}", crate::error_line::one_line(e));
    }
    Ok(if summary.failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
