//! `grouprec infer`: photos in; per image the people's JSON, smplx npz, OBJ meshes, one GLB
//! scene, an overlay and a side view written under `--output`.
//!
//! Per image `<stem>` (SMPL models):
//! `<stem>.json` (the `grouprec_infer::schema` record), `<stem>_smpl.npz`,
//! `<stem>/person_NNN.obj`, `<stem>.glb`, `<stem>_overlay.png`, `<stem>_side.png`.
//! The joint model (`relation_joint`, no mesh) writes `<stem>.json`, `<stem>_joints.npz` and
//! `<stem>_skeleton.png`. Every file is written atomically; an unreadable image is reported
//! and skipped, the others go on, and the exit code is non-zero at the end if any failed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use burn::prelude::*;
use clap::{Args, ValueEnum};
use grouprec_data::detections::parse_detections;
use grouprec_device::DeviceName;
use grouprec_image::RgbImage;
use grouprec_image::decode::read_rgb_with;
use grouprec_infer::export::{ResultContext, image_result, joints_npz, smplx_npz};
use grouprec_infer::schema::{CameraInfo, DetectorInfo, ImageInfo, ModelInfo};
use grouprec_infer::{
    CameraChoice, ImageJob, PersonBox, Reconstruction, Reconstructor, joint_names, scene,
};
use grouprec_io::write_atomic;
use grouprec_model::{GroupRec, HeadKind, ModelConfig, ModelKind, RelationMode};
use grouprec_smpl::Smpl;

use crate::detect_cmd::{DetectorArgs, LoadedDetector};

/// Image file extensions a folder is searched for.
pub const IMAGE_EXTENSIONS: [&str; 7] = ["jpg", "jpeg", "png", "webp", "bmp", "tif", "tiff"];

/// Default output root, beside the trainer's `output/`.
pub const DEFAULT_OUTPUT: &str = "output/infer";

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CameraArg {
    /// Focal = image diagonal, principal point at the centre (CLIFF).
    Diagonal,
    /// The official demo's fixed JTA camera (f = 1158, c = (960, 540)).
    Jta,
}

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
    /// burnpack, or a training checkpoint directory. Must hold the backbone.
    #[arg(long, required_unless_present = "random_weights")]
    pub weights: Option<PathBuf>,
    /// Run with random weights (pipeline checks; the people are meaningless).
    #[arg(long, conflicts_with = "weights")]
    pub random_weights: bool,
    #[command(flatten)]
    pub layout: crate::layout::LayoutArgs,
    /// Architecture: relation (HRNet-W48 + SMPL) or relation_joint (ResNet-50, 3D joints).
    #[arg(long, alias = "model", default_value = "relation")]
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
    /// Device (cpu, ndarray, flex, wgpu).
    #[arg(long, default_value = "cpu")]
    pub device: DeviceName,
    /// Focal length in pixels (principal point at the image centre).
    #[arg(long, conflicts_with_all = ["intrinsics", "camera"])]
    pub focal: Option<f64>,
    /// Intrinsics JSON: {"fx", "fy", "cx", "cy"} or {"K": 3×3}.
    #[arg(long, conflicts_with = "camera")]
    pub intrinsics: Option<PathBuf>,
    /// Named camera (default: diagonal).
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
    /// Images whose people share one forward pass.
    #[arg(long, default_value_t = 4)]
    pub batch_images: usize,
    /// Sample the official test-time Gumbel noise with this seed (default: off, deterministic).
    #[arg(long)]
    pub gumbel_seed: Option<u64>,
    /// Skip the PNG pictures (overlay, side view, skeleton).
    #[arg(long)]
    pub no_pictures: bool,
    #[command(flatten)]
    pub image_limit: crate::data_cmd::ImageLimitArgs,
}

/// Where boxes come from.
enum BoxSource {
    Detector(Box<LoadedDetector>),
    File { path: PathBuf, by_name: BTreeMap<String, Vec<PersonBox>> },
}

impl BoxSource {
    fn info(&self, min_score: f64) -> DetectorInfo {
        match self {
            Self::Detector(d) => DetectorInfo {
                source: d.describe(),
                weights: d.weights.clone(),
                min_score: f64::from(grouprec_detect::postprocess::DEMO_LOW_SCORE),
            },
            Self::File { path, .. } => DetectorInfo {
                source: "boxes".into(),
                weights: Some(path.display().to_string()),
                min_score,
            },
        }
    }

    fn boxes(&self, path: &Path, image: &RgbImage) -> anyhow::Result<Vec<PersonBox>> {
        match self {
            Self::Detector(d) => d.detect(image),
            Self::File { by_name, .. } => {
                let name = file_name(path);
                Ok(by_name.get(&name).cloned().unwrap_or_default())
            }
        }
    }
}

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// A detections file's boxes per image file name, sorted by score (descending, stable) and
/// filtered by `min_score`. Boxes are matched to photos by file name, so the file may live
/// anywhere.
fn read_boxes(path: &Path, min_score: f64) -> anyhow::Result<BTreeMap<String, Vec<PersonBox>>> {
    let mut by_name: BTreeMap<String, Vec<PersonBox>> = BTreeMap::new();
    for image in parse_detections(path)? {
        let name = file_name(Path::new(&image.file_name));
        let entry = by_name.entry(name).or_default();
        for p in image.people {
            let (Some(bbox), score) = (p.bbox, p.score.unwrap_or(1.0)) else { continue };
            if score >= min_score {
                entry.push(PersonBox { bbox, score });
            }
        }
    }
    for boxes in by_name.values_mut() {
        boxes.sort_by(|a, b| b.score.total_cmp(&a.score));
    }
    Ok(by_name)
}

/// Every image named by `inputs` (folders listed, sorted by name).
pub fn list_images(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("listing {}", input.display()))?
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
                eprintln!("warning: {}: no images found", input.display());
            }
            out.extend(found);
        } else {
            // Missing files are reported per image, as unreadable ones are.
            out.push(input.clone());
        }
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

fn load_model(args: &InferArgs, device: &Device) -> anyhow::Result<(GroupRec, Option<String>)> {
    let config = ModelConfig { relation: args.relation, ..ModelConfig::official(args.arch) };
    let model = GroupRec::new(&config, device)?;
    if model.backbone.is_none() {
        bail!(
            "--arch {}: inference from photos needs a model with an image backbone (relation or \
             relation_joint)",
            args.arch
        );
    }
    let Some(path) = &args.weights else {
        eprintln!("warning: --random-weights: the model is randomly initialised");
        return Ok((model, None));
    };
    let file =
        if path.is_dir() { path.join(crate::eval_cmd::CHECKPOINT_WEIGHTS) } else { path.clone() };
    if !file.is_file() {
        bail!("weights {}: no such file", file.display());
    }
    let (model, report) = model
        .import_checkpoint(&args.layout.spec(&file))
        .with_context(|| format!("importing {} as {}", file.display(), args.arch))?;
    eprintln!("read {}: {report}", file.display());
    Ok((model, Some(file.display().to_string())))
}

fn camera_choice(args: &InferArgs) -> anyhow::Result<CameraChoice> {
    if let Some(f) = args.focal {
        return Ok(CameraChoice::Focal(f));
    }
    if let Some(path) = &args.intrinsics {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading intrinsics {}", path.display()))?;
        let k = grouprec_infer::intrinsics_from_json(&text)
            .map_err(|e| anyhow::anyhow!("intrinsics {}: {e}", path.display()))?;
        return Ok(CameraChoice::Intrinsics(k));
    }
    Ok(match args.camera {
        Some(CameraArg::Jta) => CameraChoice::Jta,
        Some(CameraArg::Diagonal) | None => CameraChoice::Diagonal,
    })
}

/// The files of one image's result, by name relative to the output folder.
pub fn result_files(
    stem: &str,
    result: &grouprec_infer::ImageResult,
    rec: &Reconstruction,
    image: &RgbImage,
    faces: &[[u32; 3]],
    pictures: bool,
) -> anyhow::Result<Vec<(PathBuf, Vec<u8>)>> {
    // NaN would be written as JSON `null` and break every reader of the schema.
    if let Some(i) = rec.people.iter().position(|p| !p.is_finite()) {
        bail!("the model predicted non-finite values for person {i} (broken weights?)");
    }
    let named = |suffix: &str| PathBuf::from(format!("{stem}{suffix}"));
    let mut files = vec![(named(".json"), serde_json::to_vec_pretty(result)?)];
    let camera = result.camera.camera();
    if result.model.body_model.is_some() {
        files.push((named("_smpl.npz"), smplx_npz(rec)?));
        for (i, p) in rec.people.iter().enumerate() {
            if let Some(v) = &p.vertices {
                let obj = scene::obj(v, faces)?;
                files.push((Path::new(stem).join(format!("person_{i:03}.obj")), obj));
            }
        }
        files.push((named(".glb"), scene::glb(rec, faces)?));
        if pictures {
            files.push((
                named("_overlay.png"),
                scene::png(&scene::overlay(image, rec, faces, camera)?)?,
            ));
            files.push((
                named("_side.png"),
                scene::png(&scene::side_view(image, rec, faces, camera)?)?,
            ));
        }
    } else {
        files.push((named("_joints.npz"), joints_npz(rec)?));
        if pictures {
            let names: Vec<&str> = result.joint_names.iter().map(String::as_str).collect();
            files.push((
                named("_skeleton.png"),
                scene::png(&scene::skeleton_overlay(image, rec, &names)?)?,
            ));
        }
    }
    Ok(files)
}

pub fn write_files(root: &Path, files: &[(PathBuf, Vec<u8>)]) -> anyhow::Result<()> {
    for (rel, bytes) in files {
        let path = root.join(rel);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        write_atomic(&path, bytes)?;
    }
    Ok(())
}

fn progress(len: u64) -> indicatif::ProgressBar {
    crate::progress::bar(len, "infer {bar:40} {pos}/{len} images [{elapsed}<{eta}] {msg}")
}

/// What `infer` did.
#[derive(Debug, Default)]
pub struct InferSummary {
    /// Images written.
    pub written: usize,
    /// Images that failed, with the error.
    pub failed: Vec<(PathBuf, String)>,
    /// People reconstructed over all images.
    pub people: usize,
}

/// Runs `infer`; the summary lists failures (the command turns them into the exit code).
pub fn infer(args: &InferArgs) -> anyhow::Result<InferSummary> {
    let device = grouprec_device::device(args.device)?;
    let images = list_images(&args.inputs)?;
    if images.is_empty() {
        bail!("no images to process in {:?}", args.inputs);
    }
    let (model, weights) = load_model(args, &device)?;
    let head = model.head.config.head_kind;
    let (body, body_name) =
        crate::eval_cmd::load_body_files(args.body_model.as_deref(), args.halpe.as_deref(), None)?;
    if args.body_model.is_none() && head == HeadKind::Smpl {
        eprintln!("note: no --body-model: meshes use the licence-free surrogate (not SMPL)");
    }
    let smpl = Smpl::new(&body, &device);
    if head == HeadKind::Smpl && !smpl.has_halpe() {
        bail!(
            "body model {body_name} has no Halpe-26 regressor: pass --halpe J_regressor_halpe.npy"
        );
    }
    let source = match (&args.boxes, &args.detector.detector_weights) {
        (Some(path), _) => {
            BoxSource::File { path: path.clone(), by_name: read_boxes(path, args.min_score)? }
        }
        (None, Some(_)) => {
            BoxSource::Detector(Box::new(LoadedDetector::load(&args.detector, &device)?))
        }
        (None, None) => {
            bail!("give --detector-weights (YOLOX checkpoint) or --boxes (detections file)")
        }
    };
    let camera = camera_choice(args)?;
    let reconstructor = Reconstructor {
        model: &model,
        smpl: &smpl,
        device: device.clone(),
        samples_per_forward: 4,
        noise_seed: args.gumbel_seed,
    };
    let model_info = ModelInfo {
        kind: args.arch.to_string(),
        weights,
        body_model: (head == HeadKind::Smpl).then(|| body_name.clone()),
        relation: match model.config.relation {
            RelationMode::Chunks => {
                format!("chunks of {} in detection order (official)", model.config.slots)
            }
            RelationMode::Neighbourhoods => format!(
                "neighbourhoods: the whole crowd in one sample, each person over its {} nearest",
                model.config.slots
            ),
        },
        gumbel_noise: args
            .gumbel_seed
            .map_or_else(|| "off".into(), |s| format!("sampled, seed {s}")),
    };
    let names: Vec<String> = joint_names(head).into_iter().map(str::to_owned).collect();
    let stems = unique_stems(&images);
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let read = args.image_limit.read_options();
    let bar = progress(images.len() as u64);
    let mut summary = InferSummary::default();
    let indices: Vec<usize> = (0..images.len()).collect();
    for batch in indices.chunks(args.batch_images.max(1)) {
        // Decode and detect; failures are recorded and the image leaves the batch.
        let mut ready: Vec<(usize, RgbImage, Vec<PersonBox>, grouprec_infer::ImageCamera)> =
            Vec::new();
        for &i in batch {
            let path = &images[i];
            let prepared = (|| -> anyhow::Result<_> {
                let image = read_rgb_with(path, &read)?;
                let boxes = source.boxes(path, &image)?;
                let cam = camera.resolve(image.width(), image.height())?;
                Ok((image, boxes, cam))
            })();
            match prepared {
                Ok((image, boxes, cam)) => ready.push((i, image, boxes, cam)),
                Err(e) => {
                    bar.suspend(|| eprintln!("error: {}: {e:#}", path.display()));
                    summary.failed.push((path.clone(), format!("{e:#}")));
                    bar.inc(1);
                }
            }
        }
        let jobs: Vec<ImageJob<'_>> = ready
            .iter()
            .map(|(_, image, boxes, camera)| ImageJob { image, boxes, camera: *camera })
            .collect();
        let recs = reconstructor.reconstruct(&jobs)?;
        for ((i, image, _, cam), rec) in ready.iter().zip(&recs) {
            let path = &images[*i];
            let context = ResultContext {
                image: ImageInfo {
                    path: path.display().to_string(),
                    width: image.width(),
                    height: image.height(),
                },
                camera: CameraInfo {
                    source: camera.name().into(),
                    focal: cam.focal,
                    principal_point: cam.principal_point,
                },
                model: model_info.clone(),
                detector: source.info(args.min_score),
                joint_names: names.clone(),
            };
            let result = image_result(context, rec);
            let written =
                result_files(&stems[*i], &result, rec, image, smpl.faces(), !args.no_pictures)
                    .and_then(|files| write_files(&args.output, &files));
            match written {
                Ok(()) => {
                    summary.written += 1;
                    summary.people += rec.people.len();
                }
                Err(e) => {
                    bar.suspend(|| eprintln!("error: {}: {e:#}", path.display()));
                    summary.failed.push((path.clone(), format!("{e:#}")));
                }
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    Ok(summary)
}

/// `grouprec infer …`.
pub fn run(args: &InferArgs) -> anyhow::Result<ExitCode> {
    let summary = infer(args)?;
    println!(
        "{} image(s) written to {} ({} people), {} failed",
        summary.written,
        args.output.display(),
        summary.people,
        summary.failed.len()
    );
    for (path, e) in &summary.failed {
        println!("  failed: {}: {e}", path.display());
    }
    Ok(if summary.failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use grouprec_infer::ImageResult;
    use grouprec_infer::schema::SCHEMA_VERSION;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("grouprec-infer-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn write_photo(path: &Path, w: u32, h: u32) {
        let img = RgbImage::from_fn(w, h, |x, y| {
            grouprec_image::Rgb([(x % 200) as u8 + 30, (y % 180) as u8 + 40, ((x + y) % 97) as u8])
        });
        img.save(path).unwrap();
    }

    /// COCO-results records `[x, y, w, h]` for `file`.
    fn records(file: &str, boxes: &[[f64; 4]]) -> Vec<serde_json::Value> {
        boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                serde_json::json!({"image_id": file, "category_id": 1, "bbox": b, "score": 0.5 + 0.01 * i as f64})
            })
            .collect()
    }

    fn args(inputs: Vec<PathBuf>, boxes: PathBuf, model: ModelKind, output: PathBuf) -> InferArgs {
        InferArgs {
            inputs,
            weights: None,
            random_weights: true,
            layout: Default::default(),
            arch: model,
            relation: RelationMode::Chunks,
            detector: DetectorArgs {
                detector_weights: None,
                detector_size: crate::detect_cmd::InputSize([800, 1440]),
                detector_preprocessing: crate::detect_cmd::PreprocessingArg::Auto,
                detector_layout: Default::default(),
            },
            boxes: Some(boxes),
            min_score: 0.0,
            body_model: None,
            halpe: None,
            output,
            device: DeviceName::Flex,
            focal: None,
            intrinsics: None,
            camera: None,
            batch_images: 2,
            gumbel_seed: None,
            no_pictures: false,
            image_limit: Default::default(),
        }
    }

    fn read_result(path: &Path) -> ImageResult {
        serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
    }

    #[test]
    fn a_folder_with_an_unreadable_image_reports_it_and_writes_the_others() {
        let dir = scratch("folder");
        let photos = dir.join("photos");
        std::fs::create_dir_all(&photos).unwrap();
        write_photo(&photos.join("a.png"), 320, 240);
        write_photo(&photos.join("b.jpg"), 300, 200);
        std::fs::write(photos.join("broken.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        std::fs::write(photos.join("notes.txt"), b"not an image").unwrap();
        let boxes = dir.join("boxes.json");
        let mut recs = records("a.png", &[[20.0, 30.0, 60.0, 150.0], [150.0, 40.0, 70.0, 160.0]]);
        recs.extend(records("broken.png", &[[0.0, 0.0, 10.0, 10.0]]));
        std::fs::write(&boxes, serde_json::to_vec(&recs).unwrap()).unwrap();
        let out = dir.join("out");
        let a = args(vec![photos.clone()], boxes, ModelKind::RelationJoint, out.clone());
        let summary = infer(&a).unwrap();
        assert_eq!(summary.written, 2, "{summary:?}");
        assert_eq!(summary.failed.len(), 1);
        assert!(summary.failed[0].0.ends_with("broken.png"));
        assert!(summary.failed[0].1.contains("broken.png"), "{}", summary.failed[0].1);
        assert_eq!(summary.people, 2);
        assert_eq!(run(&a).unwrap(), ExitCode::FAILURE, "any failure makes the exit code non-zero");
        // a.png: two people, sorted by score (the second record scores higher).
        let ra = read_result(&out.join("a.json"));
        assert_eq!(ra.schema_version, SCHEMA_VERSION);
        assert_eq!((ra.image.width, ra.image.height), (320, 240));
        assert_eq!(ra.people.len(), 2);
        assert_eq!(ra.people[0].bbox, [150.0, 40.0, 220.0, 200.0]);
        assert!(ra.people.iter().all(|p| p.smpl.is_none() && p.joints_3d.len() == 14));
        assert_eq!(ra.joint_names.len(), 14);
        assert!((ra.camera.focal - 400.0).abs() < 1e-9, "diagonal of 320×240");
        for p in &ra.people {
            for (kp, j) in p.keypoints_2d.iter().zip(&p.joints_3d) {
                assert_eq!(*kp, ra.camera.camera().project(*j));
            }
        }
        assert!(out.join("a_joints.npz").is_file() && out.join("a_skeleton.png").is_file());
        // b.jpg: no boxes → an empty result, not an error.
        let rb = read_result(&out.join("b.json"));
        assert!(rb.people.is_empty());
        assert!(!out.join("broken.json").exists());
        // Nothing half-written is left behind.
        let leftovers: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn smpl_outputs_hold_every_person_of_a_crowd_larger_than_the_slots() {
        let dir = scratch("smpl");
        let photo = dir.join("crowd.png");
        write_photo(&photo, 640, 360);
        let boxes: Vec<[f64; 4]> =
            (0..9).map(|i| [10.0 + 68.0 * i as f64, 60.0 + 4.0 * i as f64, 56.0, 200.0]).collect();
        let file = dir.join("boxes.json");
        std::fs::write(&file, serde_json::to_vec(&records("crowd.png", &boxes)).unwrap()).unwrap();
        let out = dir.join("out");
        let summary = infer(&args(vec![photo], file, ModelKind::Relation, out.clone())).unwrap();
        assert_eq!((summary.written, summary.people, summary.failed.len()), (1, 9, 0));
        let r = read_result(&out.join("crowd.json"));
        assert_eq!(r.people.len(), 9);
        assert_eq!(r.people[8].group.sample, 1, "the ninth person is in the second sample");
        assert!(r.model.body_model.as_deref().is_some_and(|b| b.contains("surrogate")));
        assert_eq!(r.model.gumbel_noise, "off");
        for (i, p) in r.people.iter().enumerate() {
            let smpl = p.smpl.as_ref().unwrap();
            assert_eq!((smpl.pose.len(), smpl.betas.len(), p.joints_3d.len()), (72, 10, 26));
            // The OBJ is the camera-frame mesh: its vertices average near the translation.
            let obj =
                std::fs::read_to_string(out.join(format!("crowd/person_{i:03}.obj"))).unwrap();
            let v: Vec<[f32; 3]> = obj
                .lines()
                .filter_map(|l| l.strip_prefix("v "))
                .map(|l| {
                    let c: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                    [c[0], c[1], c[2]]
                })
                .collect();
            assert_eq!(v.len(), grouprec_smpl::BodyModel::surrogate().data.num_vertices);
            assert!(obj.lines().any(|l| l.starts_with("f ")));
            let mean_z = v.iter().map(|p| p[2]).sum::<f32>() / v.len() as f32;
            assert!(
                (mean_z - p.translation[2]).abs() < 1.0,
                "person {i}: {mean_z} vs {:?}",
                p.translation
            );
        }
        let glb = std::fs::read(out.join("crowd.glb")).unwrap();
        let gltf = gltf::Gltf::from_slice(&glb).unwrap();
        assert_eq!(gltf.meshes().count(), 9);
        assert_eq!(gltf.nodes().filter(|n| n.mesh().is_some()).count(), 9);
        for name in ["crowd_smpl.npz", "crowd_overlay.png", "crowd_side.png"] {
            assert!(out.join(name).is_file(), "{name}");
        }
        let overlay = image::open(out.join("crowd_overlay.png")).unwrap();
        assert_eq!((overlay.width(), overlay.height()), (640, 360));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn stems_stay_unique_and_folders_list_images_only() {
        let stems = unique_stems(&[
            PathBuf::from("a/x.jpg"),
            PathBuf::from("b/x.png"),
            PathBuf::from("y.png"),
        ]);
        assert_eq!(stems, ["x", "x_1", "y"]);
        let dir = scratch("list");
        for f in ["b.PNG", "a.jpg", "c.txt"] {
            std::fs::write(dir.join(f), b"").unwrap();
        }
        let found = list_images(std::slice::from_ref(&dir)).unwrap();
        assert_eq!(found, [dir.join("a.jpg"), dir.join("b.PNG")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
