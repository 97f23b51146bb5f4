//! `grouprec bench train`: head-only training throughput (samples / s) — the official head
//! (2048-d features, scales 1, 3, 5), batch 32 samples × 8 people, official losses, AdamW
//! under the SGDR schedule, one full step (forward, SMPL decode, losses, backward, update).

use std::path::PathBuf;
use std::time::Instant;

use grouprec_data::sample::{GroupSample, collate};
use grouprec_device::DeviceName;
use grouprec_train::config::TrainConfig;
use grouprec_train::trainer::body_model;
use grouprec_train::{CrowdGenerator, HostRng, SyntheticConfig, Trainer};

const SAMPLES: usize = 32;
const PEOPLE: usize = 8;

/// Mean seconds of one training step on `name` after one warm-up step; `body`: the body
/// model file and Halpe regressor (default: the bundled surrogate).
pub(crate) fn step_seconds(
    iters: usize,
    name: DeviceName,
    body: Option<(PathBuf, PathBuf)>,
) -> anyhow::Result<f64> {
    let device = grouprec_device::device(name)?;
    let mut config = TrainConfig::default();
    config.run.batch_size = SAMPLES;
    if let Some((model, halpe)) = body {
        config.run.body_model = Some(model);
        config.run.halpe = Some(halpe);
    }
    config.data.synthetic.generator.feature_dim = config.model.feature_dim;
    let body = body_model(&config)?;
    // Scenes of exactly 8 people (2 groups of 4): every sample fills its 8 slots.
    let gen_config = SyntheticConfig {
        groups: (2, 2),
        group_size: (4, 4),
        feature_dim: config.model.feature_dim,
        ..SyntheticConfig::default()
    };
    let generator = CrowdGenerator::new(gen_config, &body, &device)?;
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
    let mut trainer = Trainer::new(config, &device, SAMPLES * (iters + 2))?;
    trainer.quiet = true;
    trainer.start_epoch();
    trainer.step(&batch)?; // warm-up
    let t0 = Instant::now();
    for _ in 0..iters {
        trainer.step(&batch)?;
    }
    Ok(t0.elapsed().as_secs_f64() / iters.max(1) as f64)
}

pub fn run(iters: usize, devices: &[DeviceName]) -> anyhow::Result<()> {
    println!("| device | step (ms) | samples / s | people / s |");
    println!("|---|---:|---:|---:|");
    for &name in devices {
        let ms = step_seconds(iters, name, None)? * 1e3;
        println!(
            "| {name} | {ms:.1} | {:.1} | {:.1} |",
            SAMPLES as f64 * 1e3 / ms,
            (SAMPLES * PEOPLE) as f64 * 1e3 / ms
        );
    }
    println!(
        "\nReference: the official PyTorch head step in the same run: `grouprec bench all --torch \
         --rows train`."
    );
    Ok(())
}
