//! Linear read-out floors of the synthetic crowds: what a person's own feature can tell, and
//! what its group adds, measured with the trained models' own test metrics.
//!
//! Two ridge regressions (closed form, f64) from the same inputs the relation head sees —
//! the person's feature and its CLIFF `bbox_info` — to the SMPL parameters and the camera
//! translation:
//! - [`ProbeKind::Own`]: the person's own feature and box;
//! - [`ProbeKind::Group`]: the same plus the mean feature of the person's group mates (the
//!   other people of its synthetic group, an oracle membership the network never gets) and
//!   a flag for having any.
//!
//! Targets are the 24 joint rotations in the model's 6D form (the first two rows of each
//! matrix, the `RowsPytorch3d` convention the head decodes), the 10 betas and the translation
//! (metres); inputs are standardised on the training split. The ridge strength is chosen on
//! the validation split (mean squared error of the standardised targets) from
//! [`RIDGE_LAMBDAS`]. Test predictions are decoded like the head's — Gram–Schmidt, SMPL with
//! zero translation — and scored by [`Scores`] over the same test batches as the trained
//! model, so the numbers compare one to one with the training report.
//!
//! The individual model (projections and heads, no graph) is close to a linear read-out of
//! the feature (LayerNorm → Linear), so it should reach [`ProbeKind::Own`]; the relational
//! models can use the group mates and should close the gap to [`ProbeKind::Group`].

use burn::prelude::*;
use grouprec_geometry::{BboxInfoMode, CameraBatch, Rot6dConvention, bbox_info, rot6d_to_matrix};
use grouprec_smpl::BodyModel;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::config::{DataSourceKind, TrainConfig};
use crate::step::{EvalBody, EvalSummary, Scores};
use crate::synthetic::{SyntheticPerson, SyntheticScene, axis_angle_to_matrix};
use crate::trainer::{TrainData, padding, synthetic_scenes};

/// Ridge strengths tried (per standardised input dimension and training person).
pub const RIDGE_LAMBDAS: [f64; 9] = [1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0];

/// Joint rotations in a pose.
const JOINTS: usize = 24;
/// Regression targets: 24 × 6D rotation, 10 betas, 3 translation.
const TARGETS: usize = JOINTS * 6 + 10 + 3;

/// Which inputs a probe reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbeKind {
    /// The person's own feature and box descriptor.
    Own,
    /// Own inputs plus the mean feature of the person's group mates (oracle groups).
    Group,
}

impl ProbeKind {
    /// Both probes.
    pub const ALL: [Self; 2] = [Self::Own, Self::Group];

    /// The row label of a report.
    pub fn label(self) -> &'static str {
        match self {
            Self::Own => "probe: own feature (ridge)",
            Self::Group => "probe: + group mates' mean (ridge, oracle groups)",
        }
    }
}

/// One fitted probe on the test split.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProbeResult {
    /// Which inputs.
    pub kind: ProbeKind,
    /// The ridge strength chosen on the validation split.
    pub lambda: f64,
    /// Test metrics, as the trained model's.
    pub test: EvalSummary,
    /// Mean camera-translation error on the test split, metres.
    pub translation_error_m: f64,
}

/// Design rows of one split: inputs of both probes and the targets, people in scene order.
struct Design {
    own: Vec<Vec<f64>>,
    group: Vec<Vec<f64>>,
    targets: Vec<[f64; TARGETS]>,
}

/// `bbox_info` of every person of `scenes` (CLIFF constants), through the head's own function.
fn box_descriptors(scenes: &[SyntheticScene], device: &Device) -> Vec<[f64; 3]> {
    let people: Vec<(&SyntheticScene, &SyntheticPerson)> =
        scenes.iter().flat_map(|s| s.people.iter().map(move |p| (s, p))).collect();
    if people.is_empty() {
        return Vec::new();
    }
    let n = people.len();
    let center: Vec<f32> = people.iter().flat_map(|(_, p)| p.center).collect();
    let scale: Vec<f32> = people.iter().map(|(_, p)| p.scale).collect();
    let hw: Vec<f32> =
        people.iter().flat_map(|(s, _)| [s.image_h as f32, s.image_w as f32]).collect();
    let focal: Vec<f32> = people.iter().map(|(s, _)| s.focal).collect();
    let camera = CameraBatch {
        center: Tensor::<1>::from_floats(center.as_slice(), device).reshape([n, 2]),
        scale: Tensor::<1>::from_floats(scale.as_slice(), device),
        img_hw: Tensor::<1>::from_floats(hw.as_slice(), device).reshape([n, 2]),
        focal: Tensor::<1>::from_floats(focal.as_slice(), device),
    };
    let values: Vec<f32> = bbox_info(&camera, BboxInfoMode::Cliff).into_data().iter().collect();
    values.chunks_exact(3).map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])]).collect()
}

fn design(scenes: &[SyntheticScene], device: &Device) -> Design {
    let boxes = box_descriptors(scenes, device);
    let mut out = Design { own: Vec::new(), group: Vec::new(), targets: Vec::new() };
    let mut k = 0;
    for scene in scenes {
        for (i, p) in scene.people.iter().enumerate() {
            let mut own: Vec<f64> = p.feature.iter().map(|&v| f64::from(v)).collect();
            own.extend(boxes[k]);
            k += 1;
            let mates: Vec<&SyntheticPerson> = scene
                .people
                .iter()
                .enumerate()
                .filter(|(j, q)| *j != i && q.group == p.group)
                .map(|(_, q)| q)
                .collect();
            let mut mean = vec![0.0; p.feature.len()];
            for q in &mates {
                for (m, v) in mean.iter_mut().zip(&q.feature) {
                    *m += f64::from(*v) / mates.len() as f64;
                }
            }
            let mut group = own.clone();
            group.extend(mean);
            group.push(if mates.is_empty() { 0.0 } else { 1.0 });
            let mut t = [0.0; TARGETS];
            for j in 0..JOINTS {
                let aa = [
                    f64::from(p.pose[3 * j]),
                    f64::from(p.pose[3 * j + 1]),
                    f64::from(p.pose[3 * j + 2]),
                ];
                let r = axis_angle_to_matrix(&aa);
                t[6 * j..6 * j + 3].copy_from_slice(&r[0]);
                t[6 * j + 3..6 * j + 6].copy_from_slice(&r[1]);
            }
            for (b, v) in t[JOINTS * 6..JOINTS * 6 + 10].iter_mut().zip(&p.betas) {
                *b = f64::from(*v);
            }
            for (c, v) in t[JOINTS * 6 + 10..].iter_mut().zip(p.translation) {
                *c = f64::from(v);
            }
            out.own.push(own);
            out.group.push(group);
            out.targets.push(t);
        }
    }
    out
}

/// Column means and standard deviations (1 where a column is constant).
fn moments(rows: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let d = rows.first().map_or(0, Vec::len);
    let n = rows.len().max(1) as f64;
    let mut mean = vec![0.0; d];
    for r in rows {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += v / n;
        }
    }
    let mut std = vec![0.0; d];
    for r in rows {
        for ((s, v), m) in std.iter_mut().zip(r).zip(&mean) {
            *s += (v - m) * (v - m) / n;
        }
    }
    (mean, std.into_iter().map(|s| if s > 1e-12 { s.sqrt() } else { 1.0 }).collect())
}

fn standardised(rows: &[Vec<f64>], mean: &[f64], std: &[f64]) -> DMatrix<f64> {
    let d = mean.len();
    DMatrix::from_fn(rows.len(), d, |i, j| (rows[i][j] - mean[j]) / std[j])
}

/// A fitted ridge read-out: standardised inputs → targets.
struct Ridge {
    in_mean: Vec<f64>,
    in_std: Vec<f64>,
    out_mean: DVector<f64>,
    weights: DMatrix<f64>,
}

impl Ridge {
    /// `W = (XᵀX + λ·n·I)⁻¹ XᵀY` on standardised inputs and centred targets.
    fn fit(inputs: &[Vec<f64>], targets: &[[f64; TARGETS]], lambda: f64) -> Option<Self> {
        let (in_mean, in_std) = moments(inputs);
        let x = standardised(inputs, &in_mean, &in_std);
        let n = targets.len();
        let y = DMatrix::from_fn(n, TARGETS, |i, j| targets[i][j]);
        let out_mean = DVector::from_fn(TARGETS, |j, _| y.column(j).mean());
        let yc = DMatrix::from_fn(n, TARGETS, |i, j| y[(i, j)] - out_mean[j]);
        let d = in_mean.len();
        let gram = x.transpose() * &x + DMatrix::identity(d, d) * (lambda * n as f64);
        let weights = gram.cholesky()?.solve(&(x.transpose() * yc));
        Some(Self { in_mean, in_std, out_mean, weights })
    }

    fn predict(&self, inputs: &[Vec<f64>]) -> DMatrix<f64> {
        let x = standardised(inputs, &self.in_mean, &self.in_std);
        let mut y = x * &self.weights;
        for mut row in y.row_iter_mut() {
            row += self.out_mean.transpose();
        }
        y
    }
}

/// Mean squared error of `pred` against `targets`, each target column scaled by `std`.
fn scaled_mse(pred: &DMatrix<f64>, targets: &[[f64; TARGETS]], std: &[f64]) -> f64 {
    let n = targets.len().max(1) as f64;
    let mut sum = 0.0;
    for (i, t) in targets.iter().enumerate() {
        for j in 0..TARGETS {
            let e = (pred[(i, j)] - t[j]) / std[j];
            sum += e * e;
        }
    }
    sum / (n * TARGETS as f64)
}

/// Both probes fitted on `config`'s synthetic train split and scored on its test split;
/// `None` when the config does not train on synthetic crowds (only they carry group labels)
/// or has no test or validation scenes.
pub fn synthetic_probes(
    config: &TrainConfig,
    body: &BodyModel,
    device: &Device,
) -> Result<Option<Vec<ProbeResult>>, TrainError> {
    let d = &config.data.synthetic;
    if config.data.source != DataSourceKind::Synthetic
        || d.test_scenes == 0
        || d.val_scenes == 0
        || d.train_scenes == 0
    {
        return Ok(None);
    }
    let [(_, train), (_, val), (_, test)] = synthetic_scenes(config, body, device)?;
    let (train, val, test) = (design(&train, device), design(&val, device), design(&test, device));
    let target_rows: Vec<Vec<f64>> = train.targets.iter().map(|t| t.to_vec()).collect();
    let (_, target_std) = moments(&target_rows);
    let data = TrainData::synthetic(config, body, device)?;
    let eval_body = EvalBody::new(body, device);
    let mut results = Vec::new();
    for kind in ProbeKind::ALL {
        let pick = |d: &Design| -> Vec<Vec<f64>> {
            match kind {
                ProbeKind::Own => d.own.clone(),
                ProbeKind::Group => d.group.clone(),
            }
        };
        let (train_x, val_x, test_x) = (pick(&train), pick(&val), pick(&test));
        let mut best: Option<(f64, f64, Ridge)> = None;
        for lambda in RIDGE_LAMBDAS {
            let Some(ridge) = Ridge::fit(&train_x, &train.targets, lambda) else { continue };
            let err = scaled_mse(&ridge.predict(&val_x), &val.targets, &target_std);
            if best.as_ref().is_none_or(|(e, _, _)| err < *e) {
                best = Some((err, lambda, ridge));
            }
        }
        let Some((_, lambda, ridge)) = best else { continue };
        let pred = ridge.predict(&test_x);
        let translation_error_m = (0..test.targets.len())
            .map(|i| {
                (0..3)
                    .map(|c| {
                        let j = JOINTS * 6 + 10 + c;
                        (pred[(i, j)] - test.targets[i][j]).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt()
            })
            .sum::<f64>()
            / test.targets.len().max(1) as f64;
        let test_summary = score(&pred, &data, config, &eval_body, device)?;
        results.push(ProbeResult { kind, lambda, test: test_summary, translation_error_m });
    }
    Ok(Some(results))
}

/// Decodes probe predictions (people in scene order) through SMPL and scores them over the
/// test batches the trained model is scored on (same batch size and padding, in order).
fn score(
    pred: &DMatrix<f64>,
    data: &TrainData,
    config: &TrainConfig,
    body: &EvalBody,
    device: &Device,
) -> Result<EvalSummary, TrainError> {
    let mut scores = Scores::default();
    let (_, batches) = data.test.batches(None, config.run.batch_size, padding(config));
    let mut next = 0;
    for batch in batches {
        let batch = batch?;
        let n = batch.num_people();
        if n == 0 {
            continue;
        }
        let rows = next..next + n;
        next += n;
        let d6: Vec<f32> =
            rows.clone().flat_map(|i| (0..JOINTS * 6).map(move |j| pred[(i, j)] as f32)).collect();
        let betas: Vec<f32> =
            rows.flat_map(|i| (0..10).map(move |j| pred[(i, JOINTS * 6 + j)] as f32)).collect();
        let d6 = Tensor::<1>::from_floats(d6.as_slice(), device).reshape([n * JOINTS, 6]);
        let rotmats =
            rot6d_to_matrix(d6, Rot6dConvention::RowsPytorch3d).reshape([n, JOINTS, 3, 3]);
        let betas = Tensor::<1>::from_floats(betas.as_slice(), device).reshape([n, 10]);
        scores.add_smpl(&batch, rotmats, betas, body, device)?;
    }
    Ok(scores.summary())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::HostRng;
    use crate::synthetic::{CrowdGenerator, SyntheticConfig};

    #[test]
    fn ridge_recovers_an_exact_linear_map() {
        // y = W x + b for 40 points in 5 dimensions: a vanishing ridge gives it back.
        let mut rng = HostRng::seeded(3);
        let w: Vec<f64> = (0..TARGETS * 5).map(|_| rng.normal()).collect();
        let b: Vec<f64> = (0..TARGETS).map(|_| rng.normal()).collect();
        let inputs: Vec<Vec<f64>> =
            (0..40).map(|_| (0..5).map(|_| rng.normal() * 3.0 + 1.0).collect()).collect();
        let targets: Vec<[f64; TARGETS]> = inputs
            .iter()
            .map(|x| {
                let mut t = [0.0; TARGETS];
                for (j, v) in t.iter_mut().enumerate() {
                    *v = b[j] + (0..5).map(|k| w[j * 5 + k] * x[k]).sum::<f64>();
                }
                t
            })
            .collect();
        let ridge = Ridge::fit(&inputs, &targets, 1e-12).expect("positive definite");
        let pred = ridge.predict(&inputs);
        for (i, t) in targets.iter().enumerate() {
            for j in 0..TARGETS {
                assert!((pred[(i, j)] - t[j]).abs() < 1e-6, "({i}, {j})");
            }
        }
        // A strong ridge shrinks towards the targets' mean.
        let flat = Ridge::fit(&inputs, &targets, 1e6).expect("positive definite").predict(&inputs);
        let mean0 = targets.iter().map(|t| t[0]).sum::<f64>() / 40.0;
        assert!((flat[(0, 0)] - mean0).abs() < 1e-3 * (1.0 + mean0.abs()));
    }

    #[test]
    fn design_rows_hold_the_group_mates_mean_and_the_rotation_rows() {
        let device = grouprec_device::flex();
        let config = SyntheticConfig {
            feature_dim: 16,
            groups: (2, 3),
            group_size: (1, 4),
            ..Default::default()
        };
        let g = CrowdGenerator::surrogate(config, &device).expect("generator");
        let mut rng = HostRng::seeded(17);
        let scenes: Vec<SyntheticScene> = (0..3).map(|_| g.scene(&mut rng)).collect();
        let d = design(&scenes, &device);
        let people: Vec<&SyntheticPerson> = scenes.iter().flat_map(|s| &s.people).collect();
        assert_eq!(d.own.len(), people.len());
        let mut k = 0;
        let (mut with_mates, mut alone) = (0, 0);
        for s in &scenes {
            for (i, p) in s.people.iter().enumerate() {
                let (own, group, t) = (&d.own[k], &d.group[k], &d.targets[k]);
                k += 1;
                assert_eq!(own.len(), 16 + 3);
                assert_eq!(&group[..19], own.as_slice());
                let mates: Vec<_> = s
                    .people
                    .iter()
                    .enumerate()
                    .filter(|(j, q)| *j != i && q.group == p.group)
                    .collect();
                assert_eq!(group[19 + 16], if mates.is_empty() { 0.0 } else { 1.0 });
                if mates.is_empty() {
                    alone += 1;
                    assert!(group[19..35].iter().all(|v| *v == 0.0));
                } else {
                    with_mates += 1;
                    let mean0 = mates.iter().map(|(_, q)| f64::from(q.feature[0])).sum::<f64>()
                        / mates.len() as f64;
                    assert!((group[19] - mean0).abs() < 1e-9);
                }
                // The root rotation's first two rows, then the betas and the translation.
                let r = axis_angle_to_matrix(&[
                    f64::from(p.pose[0]),
                    f64::from(p.pose[1]),
                    f64::from(p.pose[2]),
                ]);
                assert_eq!(&t[..3], &r[0]);
                assert_eq!(&t[3..6], &r[1]);
                assert_eq!(t[JOINTS * 6], f64::from(p.betas[0]));
                assert_eq!(t[TARGETS - 1], f64::from(p.translation[2]));
            }
        }
        assert!(with_mates > 0 && alone + with_mates == people.len());
    }

    #[test]
    fn probes_are_scored_over_every_test_person_and_only_for_synthetic_data() {
        let device = grouprec_device::flex();
        let mut config = TrainConfig::default();
        config.model.feature_dim = 64;
        config.data.synthetic.generator.feature_dim = 64;
        config.data.synthetic.train_scenes = 40;
        config.data.synthetic.val_scenes = 6;
        config.data.synthetic.test_scenes = 6;
        let body = BodyModel::surrogate();
        let probes = synthetic_probes(&config, &body, &device).expect("probes").expect("synthetic");
        let test_people: usize = TrainData::synthetic(&config, &body, &device)
            .expect("data")
            .test
            .batches(None, config.run.batch_size, padding(&config))
            .1
            .map(|b| b.expect("batch").num_people())
            .sum();
        assert_eq!(probes.len(), 2);
        for p in &probes {
            assert_eq!(p.test.people, test_people, "{:?}", p.kind);
            let mpjpe = p.test.mpjpe.expect("mpjpe");
            // Far below predicting nothing useful, far above exact.
            assert!(mpjpe.is_finite() && mpjpe > 1.0 && mpjpe < 400.0, "{p:?}");
            assert!(p.translation_error_m.is_finite() && RIDGE_LAMBDAS.contains(&p.lambda));
        }
        config.data.source = DataSourceKind::Datasets;
        assert!(synthetic_probes(&config, &body, &device).expect("no probes").is_none());
    }
}
