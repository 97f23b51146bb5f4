//! The mean-person floor: the rotation mean's projection, the means themselves, and scores
//! that vanish when every person is the mean and grow when they are not.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::*;
use crate::config::TrainConfig;
use crate::trainer::{TrainData, padding};
use grouprec_smpl::BodyModel;

fn rz(t: f64) -> Matrix3<f64> {
    Matrix3::new(t.cos(), -t.sin(), 0.0, t.sin(), t.cos(), 0.0, 0.0, 0.0, 1.0)
}

#[test]
fn the_projection_keeps_rotations_and_finds_the_mean_of_opposite_turns() {
    let r = rz(0.7)
        * Matrix3::new(
            1.0,
            0.0,
            0.0,
            0.0,
            0.6f64.cos(),
            -0.6f64.sin(),
            0.0,
            0.6f64.sin(),
            0.6f64.cos(),
        );
    assert!((project_to_rotation(&r) - r).norm() < 1e-12);
    assert!((project_to_rotation(&(r * 0.3)) - r).norm() < 1e-12);
    // The chordal mean of turns by ±0.5 about one axis is no turn.
    let mean = (rz(0.5) + rz(-0.5)) / 2.0;
    assert!((project_to_rotation(&mean) - Matrix3::identity()).norm() < 1e-12);
    // A reflection is mapped onto a proper rotation.
    let reflected = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.9);
    let p = project_to_rotation(&reflected);
    assert!(
        (p.determinant() - 1.0).abs() < 1e-12
            && (p * p.transpose() - Matrix3::identity()).norm() < 1e-12
    );
}

fn small_config() -> TrainConfig {
    let mut config = TrainConfig::default();
    config.model.feature_dim = 16;
    config.data.synthetic.generator.feature_dim = 16;
    config.data.synthetic.train_scenes = 12;
    config.data.synthetic.val_scenes = 2;
    config.data.synthetic.test_scenes = 4;
    config
}

#[test]
fn the_mean_is_the_training_peoples_and_scores_zero_when_everyone_is_it() {
    let device = grouprec_device::flex();
    let body = BodyModel::surrogate();
    let config = small_config();
    let mut data = TrainData::synthetic(&config, &body, &device).expect("data");
    let eval_body = EvalBody::new(&body, &device);
    let (bs, pad) = (config.run.batch_size, padding(&config));
    let train: Vec<_> =
        data.train.memory_mut().unwrap().iter().flat_map(|s| s.people.clone()).collect();
    let mean = MeanPerson::of(data.train.batches(None, bs, pad).1).unwrap().unwrap();
    assert_eq!(mean.people, train.len());
    let n = train.len() as f64;
    for k in 0..10 {
        let want = train.iter().map(|p| f64::from(p.betas[k])).sum::<f64>() / n;
        assert!((mean.betas[k] - want).abs() < 1e-6, "beta {k}");
    }
    let depth = train.iter().map(|p| f64::from(p.cam_t[2])).sum::<f64>() / n;
    assert!((mean.translation[2] - depth).abs() < 1e-5);
    let base =
        mean_baseline(&data.train, &data.test, bs, pad, &eval_body, &device).unwrap().unwrap();
    let test_people: usize =
        data.test.batches(None, bs, pad).1.map(|b| b.unwrap().num_people()).sum();
    assert_eq!(base.test.people, test_people);
    // Groups face every way: the mean person is far from most of them.
    assert!(base.test.mpjpe.unwrap() > 50.0 && base.test.pve.unwrap() > 50.0, "{:?}", base.test);
    assert!(base.test.translation.unwrap() > 100.0, "{:?}", base.test);
    // Everyone made the first training person: the mean is that person, the floor zero.
    let first = train[0].clone();
    for set in [&mut data.train, &mut data.test] {
        for s in set.memory_mut().unwrap() {
            for p in &mut s.people {
                (p.pose, p.betas, p.cam_t) = (first.pose.clone(), first.betas.clone(), first.cam_t);
                p.joints_3d = first.joints_3d.clone();
            }
        }
    }
    let same =
        mean_baseline(&data.train, &data.test, bs, pad, &eval_body, &device).unwrap().unwrap();
    for (what, v) in
        [("mpjpe", same.test.mpjpe), ("pve", same.test.pve), ("translation", same.test.translation)]
    {
        assert!(v.unwrap() < 0.05, "{what}: {:?}", same.test);
    }
}
