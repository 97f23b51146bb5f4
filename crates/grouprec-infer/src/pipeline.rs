//! Photos in, files out: the whole inference run as one type — [`Pipeline::load`] reads the
//! detector (or takes given boxes), the model and the body model once; [`Pipeline::run`] (or
//! [`Pipeline::run_images`] and [`Pipeline::write_outputs`] one batch at a time) decodes,
//! detects, reconstructs and writes every image's files.
//!
//! Per image `<stem>` (SMPL models): `<stem>.json` (the [`crate::schema`] record),
//! `<stem>_smpl.npz`, `<stem>/person_NNN.obj`, `<stem>.glb`, `<stem>_overlay.png`,
//! `<stem>_side.png`, `<stem>_top.png`. The joint model (`relation_joint`, no mesh) writes `<stem>.json`,
//! `<stem>_joints.npz` and `<stem>_skeleton.png`. Every file is written atomically, each as
//! soon as it is encoded (a crowd of 1,000 has 1,000 OBJ files: they are never all held at
//! once). An image that cannot be read, detected or written fails alone, with an error naming
//! it once; the others go on.
//!
//! **Memory.** Images share forward passes in batches of up to `batch_images`, but a batch
//! also closes when its decoded pixels would pass [`BATCH_IMAGE_BYTES`], so a gigapixel frame
//! (1.2 GB as RGB) is always alone in its batch; its crops are cut per backbone pass
//! ([`crate::reconstruct`]) and its pictures drawn at most [`scene::DEFAULT_PICTURE_MAX_SIDE`]
//! on a side.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use grouprec_image::RgbImage;
use grouprec_image::decode::{ReadOptions, read_rgb_with};
use grouprec_io::{CheckpointSpec, write_atomic};
use grouprec_model::{GroupRec, HeadKind, ImportReport, ModelConfig, ModelKind, RelationMode};
use grouprec_smpl::Smpl;
use grouprec_smpl::load::BodyModelSpec;

use crate::InferError;
use crate::camera::{CameraChoice, ImageCamera};
use crate::export::{ResultContext, image_result, joints_npz, smplx_npz};
pub use crate::finder::BoxSource;
use crate::finder::{BoxFinder, FoundBoxes};
use crate::reconstruct::{
    ImageJob, PersonBox, Progress, Reconstruction, Reconstructor, joint_names,
};
use crate::scene;
use crate::schema::{CameraInfo, DetectorInfo, ImageInfo, ImageResult, ModelInfo, TileCounts};

/// Image file extensions a folder is searched for.
pub const IMAGE_EXTENSIONS: [&str; 7] = ["jpg", "jpeg", "png", "webp", "bmp", "tif", "tiff"];

/// Where the model's weights come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelWeights {
    /// Random initialisation (pipeline checks; the people are meaningless).
    Random,
    /// A checkpoint in any layout the resolver finds, a burnpack, or a training checkpoint
    /// directory (its [`grouprec_io::CHECKPOINT_WEIGHTS`]); it must hold the backbone.
    Checkpoint(CheckpointSpec),
}

/// Everything a run is configured by.
#[derive(Debug, Clone)]
pub struct PipelineOptions {
    /// The model's weights.
    pub weights: ModelWeights,
    /// Architecture: `relation` (HRNet-W48 + SMPL) or `relation_joint` (ResNet-50, 3D joints).
    pub arch: ModelKind,
    /// Who reasons with whom.
    pub relation: RelationMode,
    /// Where boxes come from.
    pub boxes: BoxSource,
    /// The body model the SMPL models decode with (needs a Halpe-26 regressor).
    pub body: BodyModelSpec,
    /// The camera of every image.
    pub camera: CameraChoice,
    /// `Some(seed)`: the official test-time Gumbel noise; `None`: deterministic.
    pub gumbel_seed: Option<u64>,
    /// How photos are decoded.
    pub read: ReadOptions,
    /// Whether the PNG pictures (overlay, side view, skeleton) are written.
    pub pictures: bool,
    /// Most group samples per forward pass (the memory bound).
    pub samples_per_forward: usize,
    /// Longest side of the pictures (`None`: the photo's own size); larger photos are drawn
    /// on downscaled ([`scene::picture_frame`]).
    pub picture_max_side: Option<u32>,
}

impl PipelineOptions {
    /// The defaults of `grouprec infer` for `arch` with `weights` and `boxes`: official
    /// chunks, the surrogate body model, the diagonal camera, no noise, pictures on.
    pub fn new(arch: ModelKind, weights: ModelWeights, boxes: BoxSource) -> Self {
        Self {
            weights,
            arch,
            relation: RelationMode::Chunks,
            boxes,
            body: BodyModelSpec::default(),
            camera: CameraChoice::Diagonal,
            gumbel_seed: None,
            read: ReadOptions::default(),
            pictures: true,
            samples_per_forward: 4,
            picture_max_side: Some(scene::DEFAULT_PICTURE_MAX_SIDE),
        }
    }
}

/// Decoded bytes (RGB8) past which a batch of images closes: 256 MiB, about 40 full-HD
/// photos — a batch of four gigapixel frames would hold 4.8 GB.
pub const BATCH_IMAGE_BYTES: u64 = 256 << 20;

/// Where a run's progress goes ([`Pipeline::set_progress`]).
struct ProgressHook(Box<dyn Fn(Progress)>);

impl std::fmt::Debug for ProgressHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressHook")
    }
}

/// One photo decoded, detected and given its camera.
struct Prepared {
    image: RgbImage,
    boxes: Vec<PersonBox>,
    camera: ImageCamera,
    tiles: Option<TileCounts>,
}

/// A loaded inference pipeline: detector, model and body model, read once.
#[derive(Debug)]
pub struct Pipeline {
    model: GroupRec,
    smpl: Smpl,
    /// The body model's host arrays (the rigs of a clip's animation files).
    body: grouprec_smpl::SmplData,
    boxes: BoxFinder,
    model_info: ModelInfo,
    joint_names: Vec<String>,
    camera: CameraChoice,
    read: ReadOptions,
    pictures: bool,
    picture_max_side: Option<u32>,
    samples_per_forward: usize,
    noise_seed: Option<u64>,
    device: Device,
    loaded: Vec<String>,
    progress: Option<ProgressHook>,
}

/// One image's reconstruction with what its files are made of.
#[derive(Debug, Clone)]
pub struct ImageOutput {
    /// The photo's path.
    pub path: PathBuf,
    /// The decoded photo.
    pub image: RgbImage,
    /// The people.
    pub reconstruction: Reconstruction,
    /// The schema record (`<stem>.json`).
    pub result: ImageResult,
}

/// What [`Pipeline::run`] did.
#[derive(Debug, Default)]
pub struct InferSummary {
    /// Images whose files were written.
    pub written: usize,
    /// Images that failed, each error naming its image.
    pub failed: Vec<(PathBuf, InferError)>,
    /// People reconstructed over the written images.
    pub people: usize,
}

/// The images named by inputs: files as given (a missing one fails when it is read), folders
/// listed (not recursively) for [`IMAGE_EXTENSIONS`], sorted by name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ImageList {
    /// Every image, in input order.
    pub images: Vec<PathBuf>,
    /// Folders in which no image was found.
    pub empty_folders: Vec<PathBuf>,
}

/// Lists the images of `inputs` (see [`ImageList`]).
pub fn list_images(inputs: &[PathBuf]) -> Result<ImageList, InferError> {
    let mut out = ImageList::default();
    for input in inputs {
        if !input.is_dir() {
            out.images.push(input.clone());
            continue;
        }
        let entries = std::fs::read_dir(input).map_err(|e| InferError::io(input, "listing", e))?;
        let mut found: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.is_file()
                    && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                    })
            })
            .collect();
        found.sort();
        if found.is_empty() {
            out.empty_folders.push(input.clone());
        }
        out.images.extend(found);
    }
    Ok(out)
}

/// Output stems, made unique when two inputs share a file stem (`a/x.jpg`, `b/x.png` →
/// `x`, `x_1`).
pub fn unique_stems(images: &[PathBuf]) -> Vec<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    images
        .iter()
        .map(|p| {
            let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let n = seen.entry(stem.clone()).or_insert(0);
            let out = if *n == 0 { stem } else { format!("{stem}_{n}") };
            *n += 1;
            out
        })
        .collect()
}

/// The name boxes are matched to photos by.
pub fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// The official relation description of the results' `model.relation`.
fn relation_text(config: &ModelConfig) -> String {
    match config.relation {
        RelationMode::Chunks => format!("chunks of {} in detection order (official)", config.slots),
        RelationMode::Neighbourhoods => format!(
            "neighbourhoods: the whole crowd in one sample, each person over its {} nearest",
            config.slots
        ),
    }
}

/// The `[model]` table of the training run that wrote `weights`, when they are a training
/// checkpoint (a directory holding `model.safetensors` and the run's `config.toml`, or that
/// `model.safetensors`): such weights are the run's architecture, not an official one.
pub fn trained_model_config(weights: &Path) -> Result<Option<ModelConfig>, InferError> {
    let dir = if weights.is_dir() {
        weights
    } else if weights.file_name().is_some_and(|n| n == "model.safetensors") {
        weights.parent().unwrap_or(Path::new("."))
    } else {
        return Ok(None);
    };
    let file = dir.join("config.toml");
    if !file.is_file() || !dir.join("model.safetensors").is_file() {
        return Ok(None);
    }
    read_model_config(&file).map(Some)
}

/// The `[model]` table of a TOML config (a training config, or a checkpoint's `config.toml`):
/// only that table is read, the rest of a training config (its data) is not inference's.
pub fn read_model_config(file: &Path) -> Result<ModelConfig, InferError> {
    let bad = |e: String| InferError::Options(format!("{}: {e}", file.display()));
    let text = std::fs::read_to_string(file).map_err(|e| bad(e.to_string()))?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|e: toml::de::Error| bad(e.message().trim().into()))?;
    let model = table.get("model").ok_or_else(|| bad("no [model] section".into()))?;
    model
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| bad(format!("[model]: {}", e.message().trim())))
}

/// Builds the model and reads its weights strictly; the file read and its report.
fn load_model(
    options: &PipelineOptions,
    device: &Device,
) -> Result<(GroupRec, Option<(PathBuf, ImportReport)>), InferError> {
    let trained = match &options.weights {
        ModelWeights::Checkpoint(spec) => trained_model_config(&spec.path)?,
        ModelWeights::Random => None,
    };
    let base = trained.unwrap_or_else(|| ModelConfig::official(options.arch));
    let config = ModelConfig { relation: options.relation, ..base };
    let model = GroupRec::new(&config, device).map_err(|e| InferError::Options(e.to_string()))?;
    if model.backbone.is_none() {
        return Err(InferError::Options(format!(
            "{}: inference from photos needs a model with an image backbone (relation or \
             relation_joint)",
            config.model
        )));
    }
    let spec = match &options.weights {
        ModelWeights::Random => return Ok((model, None)),
        ModelWeights::Checkpoint(spec) => spec,
    };
    let file = grouprec_io::weights_file(&spec.path);
    if !file.is_file() {
        return Err(InferError::NoWeights { path: file });
    }
    let spec = CheckpointSpec { path: file.clone(), ..spec.clone() };
    let (model, report) = model
        .import_checkpoint(&spec)
        .map_err(|source| InferError::Weights { arch: config.model, source })?;
    Ok((model, Some((file, report))))
}

impl Pipeline {
    /// Loads the model, the body model and the detector once. Fails on anything that would
    /// fail every image: weights that do not fit, a body model without the Halpe regressor an
    /// SMPL model needs, a detector checkpoint that does not read.
    pub fn load(options: PipelineOptions, device: &Device) -> Result<Self, InferError> {
        let mut loaded = Vec::new();
        let (model, weights) = load_model(&options, device)?;
        let weights_name = weights.map(|(file, report)| {
            loaded.push(format!("read {}: {report}", file.display()));
            file.display().to_string()
        });
        let head = model.head.config.head_kind;
        let body = options.body.load()?;
        let body_name = options.body.name();
        let smpl = Smpl::new(&body, device);
        if head == HeadKind::Smpl && !smpl.has_halpe() {
            return Err(InferError::Options(format!(
                "body model {body_name} has no Halpe-26 regressor: give J_regressor_halpe.npy \
                 with it"
            )));
        }
        let boxes = BoxFinder::load(options.boxes, device)?;
        loaded.extend(boxes.loaded().map(str::to_owned));
        let model_info = ModelInfo {
            kind: model.config.model.to_string(),
            weights: weights_name,
            body_model: (head == HeadKind::Smpl).then_some(body_name),
            relation: relation_text(&model.config),
            gumbel_noise: options
                .gumbel_seed
                .map_or_else(|| "off".into(), |s| format!("sampled, seed {s}")),
        };
        Ok(Self {
            joint_names: joint_names(head).into_iter().map(str::to_owned).collect(),
            model,
            smpl,
            body: body.data,
            boxes,
            model_info,
            camera: options.camera,
            read: options.read,
            pictures: options.pictures,
            picture_max_side: options.picture_max_side,
            samples_per_forward: options.samples_per_forward.max(1),
            noise_seed: options.gumbel_seed,
            device: device.clone(),
            loaded,
            progress: None,
        })
    }

    /// Hears how far each image has got: detector slices with `--tiles`, people through the
    /// backbone (for a progress bar inside one large image).
    pub fn set_progress(&mut self, hook: impl Fn(Progress) + 'static) {
        self.progress = Some(ProgressHook(Box::new(hook)));
    }

    fn tell(&self, progress: Progress) {
        if let Some(hook) = &self.progress {
            (hook.0)(progress);
        }
    }

    /// What loading read, one line per file (`read <file>: <import report>`).
    pub fn loaded(&self) -> &[String] {
        &self.loaded
    }

    /// Whether the PNG pictures are written.
    pub fn pictures(&self) -> bool {
        self.pictures
    }

    /// The body model's arrays (what the SMPL models decode with).
    pub fn body_model(&self) -> &grouprec_smpl::SmplData {
        &self.body
    }

    /// The loaded model.
    pub fn model(&self) -> &GroupRec {
        &self.model
    }

    /// The results' `model` record.
    pub fn model_info(&self) -> &ModelInfo {
        &self.model_info
    }

    /// Decodes, detects and cameras one photo.
    fn prepare(&self, path: &Path) -> Result<Prepared, InferError> {
        let image = read_rgb_with(path, &self.read)?;
        let in_image = |source: InferError| InferError::InImage {
            path: path.to_owned(),
            source: Box::new(source),
        };
        let on_slices = &mut |done, total| self.tell(Progress::Slices { done, total });
        let FoundBoxes { boxes, tiles } =
            self.boxes.find(&image, path, on_slices).map_err(in_image)?;
        let camera = self.camera.resolve(image.width(), image.height()).map_err(in_image)?;
        Ok(Prepared { image, boxes, camera, tiles })
    }

    /// Reconstructs the people of several photos, their samples sharing forward passes. Each
    /// image's result or its own failure (decoding, detection), in input order; the outer
    /// error is a failure of the model itself, which would fail every image.
    pub fn run_images(
        &self,
        paths: &[PathBuf],
    ) -> Result<Vec<Result<ImageOutput, InferError>>, InferError> {
        let prepared: Vec<_> = paths.iter().map(|p| self.prepare(p)).collect();
        let jobs: Vec<ImageJob<'_>> = prepared
            .iter()
            .filter_map(|p| p.as_ref().ok())
            .map(|p| ImageJob { image: &p.image, boxes: &p.boxes, camera: p.camera })
            .collect();
        let tell = |p: Progress| self.tell(p);
        let reconstructor = Reconstructor {
            model: &self.model,
            smpl: &self.smpl,
            device: self.device.clone(),
            samples_per_forward: self.samples_per_forward,
            noise_seed: self.noise_seed,
            progress: Some(&tell),
        };
        let mut recs = reconstructor.reconstruct(&jobs)?.into_iter();
        drop(jobs);
        let mut out = Vec::with_capacity(paths.len());
        for (path, prepared) in paths.iter().zip(prepared) {
            out.push(prepared.map(|p| {
                let reconstruction = recs.next().unwrap_or_default();
                let context = self.context(path, &p.image, p.camera, p.tiles);
                let result = image_result(context, &reconstruction);
                ImageOutput { path: path.clone(), image: p.image, reconstruction, result }
            }));
        }
        Ok(out)
    }

    /// [`Self::run_images`] of one photo.
    pub fn run_image(&self, path: &Path) -> Result<ImageOutput, InferError> {
        let mut out = self.run_images(&[path.to_owned()])?;
        out.pop().unwrap_or_else(|| Err(InferError::Model("no result".into())))
    }

    fn context(
        &self,
        path: &Path,
        image: &RgbImage,
        camera: ImageCamera,
        tiles: Option<TileCounts>,
    ) -> ResultContext {
        ResultContext {
            image: ImageInfo {
                path: path.display().to_string(),
                width: image.width(),
                height: image.height(),
            },
            camera: CameraInfo {
                source: self.camera.name().into(),
                focal: camera.focal,
                principal_point: camera.principal_point,
            },
            model: self.model_info.clone(),
            detector: DetectorInfo { tiles, ..self.boxes.info().clone() },
            joint_names: self.joint_names.clone(),
        }
    }

    /// The files of one image's result (names relative to the output folder) and their bytes.
    pub fn output_files(
        &self,
        output: &ImageOutput,
        stem: &str,
    ) -> Result<Vec<(PathBuf, Vec<u8>)>, InferError> {
        self.files_of(output, stem).collect()
    }

    fn files_of<'a>(&'a self, output: &'a ImageOutput, stem: &'a str) -> ResultFiles<'a> {
        ResultFiles {
            stem,
            result: &output.result,
            rec: &output.reconstruction,
            image: &output.image,
            faces: self.smpl.faces(),
            pictures: self.pictures.then_some(self.picture_max_side),
        }
    }

    /// Writes one image's files under `dir` as `<stem>…`, each as soon as it is encoded; an
    /// error names the image and the file.
    pub fn write_outputs(
        &self,
        output: &ImageOutput,
        dir: &Path,
        stem: &str,
    ) -> Result<(), InferError> {
        self.files_of(output, stem).each(&mut |name, bytes| write_file(dir, &name, &bytes)).map_err(
            |source| InferError::InImage { path: output.path.clone(), source: Box::new(source) },
        )
    }

    /// Runs every image, `batch_images` per forward pass, and writes their files under `dir`
    /// (created if missing). `on_image` hears of each image once it is done: its people, or
    /// its error. A failure of the model itself stops the run.
    pub fn run(
        &self,
        images: &[PathBuf],
        dir: &Path,
        batch_images: usize,
        mut on_image: impl FnMut(&Path, Result<usize, &InferError>),
    ) -> Result<InferSummary, InferError> {
        std::fs::create_dir_all(dir).map_err(|e| InferError::io(dir, "creating", e))?;
        let stems = unique_stems(images);
        let mut summary = InferSummary::default();
        for batch in image_batches(images, batch_images) {
            let paths: Vec<PathBuf> = batch.clone().map(|i| images[i].clone()).collect();
            for (i, outcome) in batch.zip(self.run_images(&paths)?) {
                let written = outcome.and_then(|output| {
                    self.write_outputs(&output, dir, &stems[i])?;
                    Ok(output.reconstruction.people.len())
                });
                match written {
                    Ok(people) => {
                        on_image(&images[i], Ok(people));
                        summary.written += 1;
                        summary.people += people;
                    }
                    Err(e) => {
                        on_image(&images[i], Err(&e));
                        summary.failed.push((images[i].clone(), e));
                    }
                }
            }
        }
        Ok(summary)
    }
}

/// `images` cut into consecutive batches of at most `batch_images`, each closed early when
/// its decoded RGB bytes (from the files' headers) would pass [`BATCH_IMAGE_BYTES`]; an image
/// larger than that alone is a batch of its own.
pub fn image_batches(images: &[PathBuf], batch_images: usize) -> Vec<std::ops::Range<usize>> {
    let bytes = |p: &PathBuf| {
        grouprec_image::stored_dimensions(p).map_or(0, |(w, h)| 3 * u64::from(w) * u64::from(h))
    };
    let mut out = Vec::new();
    let (mut start, mut held) = (0, 0u64);
    for (i, path) in images.iter().enumerate() {
        let b = bytes(path);
        if i > start && (i - start >= batch_images.max(1) || held + b > BATCH_IMAGE_BYTES) {
            out.push(start..i);
            (start, held) = (i, 0);
        }
        held += b;
    }
    if start < images.len() {
        out.push(start..images.len());
    }
    out
}

/// What one image's files are made of ([`ResultFiles::each`]).
#[derive(Debug, Clone, Copy)]
pub struct ResultFiles<'a> {
    /// Output stem: `<stem>.json`, `<stem>/person_NNN.obj`, …
    pub stem: &'a str,
    /// The schema record.
    pub result: &'a ImageResult,
    /// The people.
    pub rec: &'a Reconstruction,
    /// The decoded photo (the pictures' background).
    pub image: &'a RgbImage,
    /// The body model's faces (meshes).
    pub faces: &'a [[u32; 3]],
    /// `None`: no pictures; `Some(max_side)`: the PNGs, drawn at most `max_side` on a side
    /// (`Some(None)`: the photo's size).
    pub pictures: Option<Option<u32>>,
}

impl ResultFiles<'_> {
    /// Encodes the files one by one (the module docs' layout), handing each to `sink` with its
    /// name relative to the output folder before the next is encoded.
    pub fn each(
        &self,
        sink: &mut dyn FnMut(PathBuf, Vec<u8>) -> Result<(), InferError>,
    ) -> Result<(), InferError> {
        let (stem, result, rec, faces) = (self.stem, self.result, self.rec, self.faces);
        // NaN would be written as JSON `null` and break every reader of the schema.
        if let Some(i) = rec.people.iter().position(|p| !p.is_finite()) {
            return Err(InferError::Model(format!(
                "the model predicted non-finite values for person {i} (broken weights?)"
            )));
        }
        let named = |suffix: &str| PathBuf::from(format!("{stem}{suffix}"));
        let json =
            serde_json::to_vec_pretty(result).map_err(|e| InferError::Encode(e.to_string()))?;
        sink(named(".json"), json)?;
        let camera = result.camera.camera();
        let frame = self.pictures.map(|side| scene::picture_frame(self.image, camera, side));
        if result.model.body_model.is_some() {
            sink(named("_smpl.npz"), smplx_npz(rec)?)?;
            for (i, p) in rec.people.iter().enumerate() {
                if let Some(v) = &p.vertices {
                    sink(
                        Path::new(stem).join(format!("person_{i:03}.obj")),
                        scene::obj(v, faces)?,
                    )?;
                }
            }
            sink(named(".glb"), scene::glb(rec, faces)?)?;
            if let Some(f) = &frame {
                let overlay = scene::overlay(&f.background, rec, faces, f.camera)?;
                sink(named("_overlay.png"), scene::png(&overlay)?)?;
                drop(overlay);
                let side = scene::side_view(&f.background, rec, faces, f.camera)?;
                sink(named("_side.png"), scene::png(&side)?)?;
                drop(side);
                let top = scene::top_view(&f.background, rec, faces, f.camera)?;
                sink(named("_top.png"), scene::png(&top)?)?;
            }
        } else {
            sink(named("_joints.npz"), joints_npz(rec)?)?;
            if let Some(f) = &frame {
                let names: Vec<&str> = result.joint_names.iter().map(String::as_str).collect();
                let skeleton = scene::skeleton_overlay(&f.background, rec, &names, f.scale)?;
                sink(named("_skeleton.png"), scene::png(&skeleton)?)?;
            }
        }
        Ok(())
    }

    /// [`Self::each`] collected: every file's name and bytes.
    pub fn collect(&self) -> Result<Vec<(PathBuf, Vec<u8>)>, InferError> {
        let mut files = Vec::new();
        self.each(&mut |name, bytes| {
            files.push((name, bytes));
            Ok(())
        })?;
        Ok(files)
    }
}

/// The files of one image's result, by name relative to the output folder (the module docs'
/// layout): the JSON record, the npz, meshes and, with `pictures`, the PNGs at the photo's
/// size — [`ResultFiles::collect`].
pub fn result_files(
    stem: &str,
    result: &ImageResult,
    rec: &Reconstruction,
    image: &RgbImage,
    faces: &[[u32; 3]],
    pictures: bool,
) -> Result<Vec<(PathBuf, Vec<u8>)>, InferError> {
    ResultFiles { stem, result, rec, image, faces, pictures: pictures.then_some(None) }.collect()
}

/// Writes `files` (names relative to `root`) atomically, creating their folders.
pub fn write_files(root: &Path, files: &[(PathBuf, Vec<u8>)]) -> Result<(), InferError> {
    files.iter().try_for_each(|(rel, bytes)| write_file(root, rel, bytes))
}

/// Writes one file (`rel` relative to `root`) atomically, creating its folder.
pub fn write_file(root: &Path, rel: &Path, bytes: &[u8]) -> Result<(), InferError> {
    let path = root.join(rel);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| InferError::io(dir, "creating", e))?;
    }
    write_atomic(&path, bytes).map_err(|e| InferError::Io {
        path: e.path,
        what: "writing",
        source: e.source,
    })
}
