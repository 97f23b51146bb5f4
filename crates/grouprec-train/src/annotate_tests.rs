//! The annotator on tiny synthetic crowds: the fit lowers the objective and the reprojection
//! error, images are independent of their order (weights reloaded), later batches of an image
//! continue from its tuned weights, and the stopping rule and cap are the released loop's.

use std::path::Path;

use grouprec_smpl::Smpl;

use super::*;
use crate::config::TrainConfig;
use crate::e2e_tests::run_lock;
use crate::trainer::{SampleSet, TrainData, Trainer, body_model, padding};

const TINY: &str = r#"
[run]
name = "tiny-annotate"
batch_size = 3
seed = 11

[model]
scales = [1, 3]
slots = 4
feature_dim = 32
appearance_dim = 32
hidden_dim = 16

[data.synthetic]
train_scenes = 1
val_scenes = 1
test_scenes = 4
seed = 3

[data.synthetic.generator]
feature_dim = 32
groups = [2, 3]
group_size = [2, 3]
"#;

struct Fixture {
    model: GroupRec,
    smpl: Smpl,
    device: Device,
    images: Vec<Vec<Batch>>,
}

fn fixture(max_people: usize) -> Fixture {
    let c = TrainConfig::from_toml(TINY, Path::new("tiny-annotate.toml")).expect("config");
    let body = body_model(&c).expect("body");
    let plain = grouprec_device::flex();
    let d = TrainData::synthetic(&c, &body, &plain).expect("data");
    let _run = run_lock();
    let t = Trainer::new(c.clone(), &plain, d.train.len()).expect("trainer");
    let device = plain.autodiff();
    let SampleSet::Memory(samples) = &d.test else { panic!("synthetic samples are in memory") };
    let images = image_batches(samples, padding(&c), max_people).expect("batches");
    Fixture { model: t.model().clone(), smpl: Smpl::new(&body, &device), device, images }
}

/// A quick recipe: a larger learning rate and few iterations, so that a test fit moves.
fn quick() -> FitSettings {
    FitSettings { lr: 1e-3, first_iterations: 12, later_iterations: 6, ..FitSettings::default() }
}

fn fit(f: &Fixture, settings: FitSettings, batches: &[Batch]) -> ImageFit {
    let _run = run_lock();
    let fbs: Vec<FitBatch> = batches.iter().cloned().map(FitBatch::from_ground_truth).collect();
    Annotator::new(&f.model, &f.smpl, f.device.clone(), settings).fit_image(&fbs).expect("fit")
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

#[test]
fn fitting_lowers_the_objective_and_the_reprojection_error() {
    let f = fixture(50);
    let image = &f.images[0];
    let out = fit(&f, quick(), image);
    let b = &out.batches[0];
    assert_eq!(b.people, image.iter().map(Batch::num_people).sum::<usize>());
    assert_eq!(out.people.len(), b.people);
    assert!(b.iterations >= 12 + 2, "at least N + 2 forward passes: {}", b.iterations);
    assert!(!b.capped);
    assert!(b.final_loss < 0.7 * b.initial_loss, "{} → {}", b.initial_loss, b.final_loss);
    let before = mean(out.people.iter().map(|p| p.initial_reprojection_px));
    let after = mean(out.people.iter().map(|p| p.reprojection_px));
    assert!(after < before, "reprojection {before:.2} → {after:.2} px");
    for p in &out.people {
        assert_eq!((p.pose.len(), p.betas.len()), (72, 10));
        assert!(p.trans.iter().all(|t| t.is_finite()));
    }
}

#[test]
fn images_are_fitted_from_the_pretrained_weights_whatever_their_order() {
    let f = fixture(50);
    let (a, b) = (&f.images[0], &f.images[1]);
    let a_first = [fit(&f, quick(), a), fit(&f, quick(), b)];
    let b_first = [fit(&f, quick(), b), fit(&f, quick(), a)];
    assert_eq!(a_first[0], b_first[1], "image A");
    assert_eq!(a_first[1], b_first[0], "image B");
}

#[test]
fn later_batches_of_an_image_continue_from_its_tuned_weights() {
    // One person per batch: every image with more than one person has later batches.
    let f = fixture(1);
    let image = f.images.iter().find(|i| i.len() >= 2).expect("an image of several samples");
    let whole = fit(&f, quick(), image);
    assert!(whole.batches[1].iterations >= 6 + 2, "later batches use later_iterations");
    let alone = fit(&f, quick(), &image[1..2]);
    let first_of_second = whole.batches[0].people;
    assert_ne!(
        whole.people[first_of_second], alone.people[0],
        "the second batch starts from the weights the first one tuned"
    );
}

#[test]
fn the_stopping_rule_and_the_cap() {
    assert_eq!(fifth_lowest(&[3.0, 1.0, 2.0]), 3.0);
    assert_eq!(fifth_lowest(&[9.0, 1.0, 8.0, 2.0, 7.0, 3.0, 6.0]), 7.0);
    let f = fixture(50);
    let capped = fit(&f, FitSettings { max_iterations: 5, ..quick() }, &f.images[0]);
    assert_eq!((capped.batches[0].iterations, capped.batches[0].capped), (5, true));
}

#[test]
fn ground_truth_keypoints_become_box_units() {
    let f = fixture(50);
    let batch = f.images[0][0].clone();
    let fb = FitBatch::from_ground_truth(batch.clone());
    let raw = batch.gather(&batch.gt_keypoints_2d, 78);
    let scale = batch.gather(&batch.scale, 1)[0];
    let k = 5 * 3; // person 0, joint 5
    assert!((fb.keypoints[k] - raw[k] * 256.0 / (200.0 * scale)).abs() < 1e-6);
    assert_eq!(fb.keypoints[k + 2], raw[k + 2], "confidence unchanged");
}

#[test]
fn keypoint_noise_moves_and_downweights_as_configured() {
    use crate::annotate_eval::{KeypointNoise, noisy_targets};
    let f = fixture(50);
    let batch = f.images[0][0].clone();
    let exact = FitBatch::from_ground_truth(batch.clone());
    let mut rng = grouprec_rng::SplitMix64(9);
    let none = KeypointNoise { sigma_px: 0.0, occluded_fraction: 0.0, ..KeypointNoise::default() };
    assert_eq!(noisy_targets(&batch, &none, &mut rng).keypoints, exact.keypoints);
    let all = KeypointNoise { occluded_fraction: 1.0, ..KeypointNoise::default() };
    let noisy = noisy_targets(&batch, &all, &mut rng).keypoints;
    let scales = batch.gather(&batch.scale, 1);
    let mut moved = Vec::new();
    for (k, (n, e)) in noisy.chunks(3).zip(exact.keypoints.chunks(3)).enumerate() {
        if e[2] > 0.0 {
            assert_eq!(n[2], 0.2, "an occluded keypoint's confidence");
            let b = 200.0 * scales[k / 26];
            moved.push(f64::from((n[0] - e[0]) * b));
        } else {
            assert_eq!(n, e, "a keypoint of confidence 0 stays");
        }
    }
    let rms = (moved.iter().map(|d| d * d).sum::<f64>() / moved.len() as f64).sqrt();
    assert!((rms - 15.0).abs() < 4.0, "x offsets of σ = 15 px: rms {rms:.1}");
}

/// A fit with no visible keypoint (NaN error) survives a JSON round trip (the cache of
/// `grouprec-bench annotate --retrain`).
#[test]
fn fits_round_trip_through_json_with_nan() {
    let fit = ImageFit {
        people: vec![PersonFit {
            pose: vec![0.5; 72],
            betas: vec![0.1; 10],
            trans: [0.0, 1.0, 5.0],
            reprojection_px: f64::NAN,
            initial_reprojection_px: 2.5,
        }],
        batches: vec![BatchReport {
            people: 1,
            iterations: 3,
            initial_loss: 1.0,
            final_loss: f64::NAN,
            capped: false,
        }],
    };
    let text = serde_json::to_string(&fit).expect("json");
    let back: ImageFit = serde_json::from_str(&text).expect("read back");
    assert!(back.people[0].reprojection_px.is_nan() && back.batches[0].final_loss.is_nan());
    assert_eq!(back.people[0].initial_reprojection_px, 2.5);
    assert_eq!(back.people[0].pose, fit.people[0].pose);
}
