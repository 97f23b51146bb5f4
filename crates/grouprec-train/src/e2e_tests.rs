//! The pieces together: synthetic batch → relation head → official losses → AdamW step under
//! the schedule, reproducible from a seed and resumable from serialised state.

use burn::optim::GradientsParams;
use burn::prelude::*;
use grouprec_losses::{LossWeights, compute};
use grouprec_model::{GumbelNoise, RelationHead, RelationHeadConfig};
use grouprec_smpl::{BodyModel, Smpl};

use crate::adamw::{AdamW, AdamWConfig, AdamWSnapshot};
use crate::rng::{HostRng, HostRngState};
use crate::schedule::{CyclicLrWithRestarts, ScheduleConfig};
use crate::synthetic::{
    CrowdGenerator, LossPredictions, SyntheticBatch, SyntheticConfig, SyntheticScene, collate,
};

const FEATURES: usize = 64;

fn batch(seed: u64) -> SyntheticBatch {
    let cfg = SyntheticConfig { feature_dim: FEATURES, group_size: (2, 4), ..Default::default() };
    let g = CrowdGenerator::surrogate(cfg, &grouprec_device::flex()).expect("generator");
    let mut rng = HostRng::seeded(seed);
    let samples: Vec<SyntheticScene> =
        (0..2).flat_map(|_| g.scene(&mut rng).chunks(8)).take(2).collect();
    collate(&samples, 8).expect("collate")
}

struct Run {
    head: RelationHead,
    opt: AdamW,
    sched: CyclicLrWithRestarts,
    rng: HostRng,
}

fn start(device: &Device) -> Run {
    let config = RelationHeadConfig { feature_dim: FEATURES, ..RelationHeadConfig::official() };
    // burn's initialisers draw from the device's seeded generator
    device.seed(3);
    let head = RelationHead::new(&config, device);
    let mut sched = CyclicLrWithRestarts::new(ScheduleConfig {
        base_lr: 3e-4,
        epoch_size: 2,
        batch_size: 1,
        ..ScheduleConfig::official(2)
    });
    sched.start_epoch();
    Run { head, opt: AdamW::new(AdamWConfig::default()), sched, rng: HostRng::seeded(11) }
}

/// One optimizer step on `batch`; returns the loss before the step.
fn step(run: &mut Run, batch: &SyntheticBatch, smpl: &Smpl, device: &Device) -> f32 {
    let input = batch.head_input(device);
    let mut gumbel = run.rng.gumbel_rng();
    let pred = run.head.predict(&input, GumbelNoise::Sampled(&mut gumbel), smpl).expect("forward");
    let loss_in = batch.targets(device).into_loss_input(LossPredictions::from_prediction(&pred));
    let total = compute(&loss_in, &LossWeights::official()).total;
    let value: f32 = total.clone().into_scalar();
    let grads = GradientsParams::from_grads(total.backward(), &run.head);
    let params = run.sched.current().expect("started");
    let head = run.head.clone();
    let (head, report) = run.opt.step(params, head, grads);
    assert!(report.updated > 10 && report.grad_norm.is_finite());
    run.head = head;
    run.sched.batch_step().expect("within the epoch");
    if run.sched.epoch_done() {
        run.sched.start_epoch();
    }
    value
}

fn params_host(head: &RelationHead) -> Vec<f32> {
    let w = head.cam_head.fc.weight.val();
    w.into_data().iter::<f32>().collect()
}

#[test]
fn training_steps_reduce_the_loss_and_resume_bit_for_bit() {
    let device = grouprec_device::flex().autodiff();
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let b = batch(1);

    // Straight run: 4 steps.
    let mut a = start(&device);
    let losses: Vec<f32> = (0..8).map(|_| step(&mut a, &b, &smpl, &device)).collect();
    assert!(losses.iter().all(|l| l.is_finite()));
    eprintln!("losses {losses:?}");
    assert!(losses[6] < losses[0] && losses[7] < losses[0], "loss did not drop: {losses:?}");

    // Interrupted run: 2 steps, serialise optimizer / schedule / RNG, restore, 2 more steps.
    let mut r = start(&device);
    let first: Vec<f32> = (0..2).map(|_| step(&mut r, &b, &smpl, &device)).collect();
    assert_eq!(first, losses[..2]);
    let opt_bytes = r.opt.snapshot().to_safetensors().expect("ser");
    let sched_json = serde_json::to_string(&r.sched).expect("ser");
    let rng_json = serde_json::to_string(&r.rng.state()).expect("ser");
    let snap = AdamWSnapshot::from_safetensors(&opt_bytes).expect("de");
    let rng_state: HostRngState = serde_json::from_str(&rng_json).expect("de");
    let mut resumed = Run {
        // The model is carried over in memory here; a file checkpoint is the trainer's job.
        head: r.head.clone(),
        opt: AdamW::from_snapshot(&snap, &device).expect("restore"),
        sched: serde_json::from_str(&sched_json).expect("de"),
        rng: HostRng::from_state(rng_state),
    };
    drop(r);
    let rest: Vec<f32> = (0..6).map(|_| step(&mut resumed, &b, &smpl, &device)).collect();
    assert_eq!(rest, losses[2..], "resumed losses differ");
    assert_eq!(params_host(&resumed.head), params_host(&a.head));
    assert_eq!(resumed.opt.snapshot(), a.opt.snapshot());
    assert_eq!(resumed.sched, a.sched);
    // 8 steps of 2-batch epochs: epochs 0..=3 done, epoch 4 started.
    assert_eq!(a.sched.last_epoch(), 4);
    assert_eq!(a.opt.steps(), 8);
}
