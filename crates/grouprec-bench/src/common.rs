//! What several workloads share: timing, the synthetic inputs (a 1920×1080 photo with crowd
//! boxes, random SMPL parameters, a full head input), the reference body model, and the
//! head-only training step.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use burn::prelude::*;
use burn::tensor::Distribution;
use grouprec_data::sample::{GroupSample, collate};
use grouprec_image::crops::RgbImage;
use grouprec_infer::export::ResultContext;
use grouprec_infer::schema::{CameraInfo, DetectorInfo, ImageInfo, ModelInfo};
use grouprec_infer::{ImageCamera, joint_names};
use grouprec_model::HeadKind;
use grouprec_model::RelationHeadInput;
use grouprec_smpl::load::BodyModelSpec;
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};
use grouprec_train::config::TrainConfig;
use grouprec_train::trainer::body_model;
use grouprec_train::{CrowdGenerator, HostRng, SyntheticConfig, Trainer};

/// Samples and people per sample of the head and training rows.
pub const SAMPLES: usize = 32;
/// See [`SAMPLES`].
pub const PEOPLE: usize = 8;

/// The results' record of a benchmark's `relation` run: randomly initialised, the surrogate
/// body, no noise, the diagonal `camera`, the given `relation` text and box source.
pub fn surrogate_context(
    image: ImageInfo,
    camera: ImageCamera,
    relation: &str,
    detector: DetectorInfo,
    head: HeadKind,
) -> ResultContext {
    ResultContext {
        image,
        camera: CameraInfo {
            source: "diagonal".into(),
            focal: camera.focal,
            principal_point: camera.principal_point,
        },
        model: ModelInfo {
            kind: "relation".into(),
            weights: None,
            body_model: Some("surrogate (licence-free; not SMPL)".into()),
            relation: relation.into(),
            gumbel_noise: "off".into(),
        },
        detector,
        joint_names: joint_names(head).into_iter().map(str::to_owned).collect(),
    }
}

/// Mean seconds per call of `step` over `iters` calls, after one warm-up call.
pub fn time_it(iters: usize, mut step: impl FnMut()) -> f64 {
    step();
    let start = Instant::now();
    for _ in 0..iters {
        step();
    }
    start.elapsed().as_secs_f64() / iters.max(1) as f64
}

/// What the device's allocator holds now, MiB (its pools keep what the peak needed, so after
/// a workload this is its device-memory peak); `None` on backends that do not report it (the
/// CPU ones).
pub fn device_reserved_mib(device: &Device) -> Option<f64> {
    device.memory_pool_usage().map(|u| u.bytes_reserved as f64 / (1024.0 * 1024.0))
}

/// A deterministic 1920×1080 test image (smooth gradients plus a checker, so that the
/// interpolation reads varied values).
pub fn image() -> RgbImage {
    RgbImage::from_fn(1920, 1080, |x, y| {
        let checker = if (x / 16 + y / 16) % 2 == 0 { 40 } else { 0 };
        grouprec_image::Rgb([
            ((x / 8) % 216 + checker) as u8,
            ((y / 5) % 216 + checker) as u8,
            ((x + y) % 256) as u8,
        ])
    })
}

/// `n` person boxes of crowd-like sizes (40–400 px tall) spread over the image, a few of
/// them leaving it.
pub fn boxes(n: usize) -> Vec<[f64; 4]> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            let h = 40.0 + (t * 37.0) % 360.0;
            let w = h * (0.35 + 0.1 * ((t * 0.7).sin() + 1.0));
            let cx = (t * 263.0) % 2000.0 - 40.0;
            let cy = 200.0 + (t * 149.0) % 800.0;
            [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]
        })
        .collect()
}

/// Random SMPL inputs for a benchmark batch: betas ~ N(0, 1), axis-angle pose ~ N(0, 0.3).
pub fn smpl_inputs(smpl: &Smpl, batch: usize, device: &Device) -> (Tensor<2>, Tensor<2>) {
    let betas =
        Tensor::<2>::random([batch, smpl.num_betas()], Distribution::Normal(0.0, 1.0), device);
    let pose = Tensor::<2>::random([batch, 72], Distribution::Normal(0.0, 0.3), device);
    (betas, pose)
}

/// One timed SMPL forward (vertices and, when the model has it, the Halpe regressor).
pub fn smpl_forward_once(smpl: &Smpl, betas: &Tensor<2>, pose: &Tensor<2>) {
    let out = smpl.forward(SmplInput {
        betas: betas.clone(),
        pose: Pose::AxisAngle(pose.clone()),
        translation: None,
    });
    // Reading a scalar back forces the (possibly lazy) computation to finish.
    let mut total = out.vertices.sum();
    if let Some(h) = out.halpe {
        total = total + h.sum();
    }
    let _: f32 = total.into_scalar();
}

/// The SMPL-sized synthetic body model of the reference fixtures (6890 vertices, pose
/// correctives) with the Halpe regressor — the body of the SMPL, head and training rows on
/// both sides: its files, and the model.
pub fn reference_body() -> anyhow::Result<(PathBuf, PathBuf, BodyModel)> {
    let dir = grouprec_parity::reference_dir();
    let pkl = grouprec_parity::reference_file(&dir, "smpl_synthetic.pkl")?;
    let halpe = dir.join("J_regressor_halpe.npy");
    let spec =
        BodyModelSpec { body_model: Some(pkl.clone()), halpe: Some(halpe.clone()), h36m: None };
    let body = spec.load().context("the reference body model")?;
    Ok((pkl, halpe, body))
}

/// The head input of the head rows: [`SAMPLES`] × [`PEOPLE`], every slot a person.
pub fn head_input(device: &Device) -> RelationHeadInput {
    let (b, n) = (SAMPLES, PEOPLE);
    let ones = Tensor::<2>::ones([b, n], device);
    RelationHeadInput {
        features: Tensor::random([b, n, 2048], Distribution::Uniform(0.0, 2.0), device),
        slots: grouprec_model::Slots {
            valid: ones.clone(),
            center: Tensor::random([b, n, 2], Distribution::Uniform(300.0, 900.0), device),
            scale: Tensor::random([b, n], Distribution::Uniform(0.5, 2.0), device),
            img_h: ones.clone() * 1080.0,
            img_w: ones.clone() * 1920.0,
            focal: ones * 2202.9,
        },
    }
}

/// Mean seconds of one head-only training step — the official head (2048-d features, scales
/// 1, 3, 5), batch [`SAMPLES`] × [`PEOPLE`], official losses, AdamW under the SGDR schedule,
/// forward, SMPL decode, losses, backward, update — on `device` after one warm-up step;
/// `body`: the body model file and Halpe regressor.
pub fn train_step_seconds(
    iters: usize,
    device: &Device,
    (model, halpe): (PathBuf, PathBuf),
) -> anyhow::Result<f64> {
    let mut config = TrainConfig::default();
    config.run.batch_size = SAMPLES;
    config.run.body_model = Some(model);
    config.run.halpe = Some(halpe);
    config.data.synthetic.generator.feature_dim = config.model.feature_dim;
    let body = body_model(&config)?;
    // Scenes of exactly 8 people (2 groups of 4): every sample fills its 8 slots.
    let gen_config = SyntheticConfig {
        groups: (2, 2),
        group_size: (4, 4),
        feature_dim: config.model.feature_dim,
        ..SyntheticConfig::default()
    };
    let generator = CrowdGenerator::new(gen_config, &body, device)?;
    let mut rng = HostRng::seeded(1);
    let samples: Vec<GroupSample> = (0..SAMPLES)
        .flat_map(|i| generator.scene(&mut rng).to_samples(PEOPLE, "bench", &i.to_string()))
        .take(SAMPLES)
        .collect();
    let batch = collate(&samples, PEOPLE)?;
    anyhow::ensure!(
        batch.num_people() == SAMPLES * PEOPLE,
        "batch of {} people",
        batch.num_people()
    );
    let mut trainer = Trainer::new(config, device, SAMPLES * (iters + 2))?;
    trainer.quiet = true;
    trainer.start_epoch();
    trainer.step(&batch)?; // warm-up
    let t0 = Instant::now();
    for _ in 0..iters {
        trainer.step(&batch)?;
    }
    Ok(t0.elapsed().as_secs_f64() / iters.max(1) as f64)
}
