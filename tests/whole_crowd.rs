//! The whole-crowd relation mode (`RelationMode::Neighbourhoods`, issue 13): order
//! independence, neighbourhood isolation, crowd sizes around the slot count and at 1,000. Its
//! golden parity (`relation_head_golden[neighbourhoods]`) runs with the other goldens in
//! `relation_head::relation_head_golden_passes_on_each_cpu_backend`.

use burn::prelude::*;
use grouprec_model::{
    GumbelNoise, RelationHead, RelationHeadConfig, RelationHeadInput, RelationMode,
};
use grouprec_parity::relative_l2;
use grouprec_rng::SplitMix64;
use grouprec_tests::{devices, fixture};

/// One person of a synthetic image.
#[derive(Debug, Clone)]
struct Person {
    feature: Vec<f32>,
    center: [f32; 2],
    side: f32,
}

fn uniform(rng: &mut SplitMix64) -> f32 {
    grouprec_rng::unit_f32(rng.next_u64())
}

/// `n` people scattered over a 4000 × 3000 image with boxes of 50–300 px.
fn people(n: usize, feature_dim: usize, seed: u64) -> Vec<Person> {
    let mut rng = SplitMix64(seed);
    (0..n)
        .map(|_| Person {
            feature: (0..feature_dim).map(|_| uniform(&mut rng) * 2.0 - 1.0).collect(),
            center: [4000.0 * uniform(&mut rng), 3000.0 * uniform(&mut rng)],
            side: 50.0 + 250.0 * uniform(&mut rng),
        })
        .collect()
}

/// `images[b]` as a `[B, N]` input padded to the largest image (official padding values).
fn input(images: &[Vec<Person>], slots: usize, device: &Device) -> RelationHeadInput {
    let b = images.len();
    let d = images.iter().flatten().next().map_or(1, |p| p.feature.len());
    let (mut f, mut valid, mut center, mut scale) = (
        vec![0.0; b * slots * d],
        vec![0.0; b * slots],
        vec![0.0; b * slots * 2],
        vec![0.0; b * slots],
    );
    let (mut img_h, mut img_w, mut focal) =
        (vec![0.0; b * slots], vec![0.0; b * slots], vec![1.0; b * slots]);
    for (i, image) in images.iter().enumerate() {
        assert!(image.len() <= slots);
        for (s, p) in image.iter().enumerate() {
            let r = i * slots + s;
            f[r * d..(r + 1) * d].copy_from_slice(&p.feature);
            valid[r] = 1.0;
            center[2 * r..2 * r + 2].copy_from_slice(&p.center);
            scale[r] = p.side / 200.0;
            img_h[r] = 3000.0;
            img_w[r] = 4000.0;
            focal[r] = 5000.0;
        }
    }
    let t2 = |v: Vec<f32>| Tensor::<1>::from_floats(v.as_slice(), device).reshape([b, slots]);
    RelationHeadInput {
        features: Tensor::<1>::from_floats(f.as_slice(), device).reshape([b, slots, d]),
        slots: grouprec_model::Slots {
            valid: t2(valid),
            center: Tensor::<1>::from_floats(center.as_slice(), device).reshape([b, slots, 2]),
            scale: t2(scale),
            img_h: t2(img_h),
            img_w: t2(img_w),
            focal: t2(focal),
        },
    }
}

/// The official head (checkpoint weights) in `mode` with 8 slots.
fn official_head(mode: RelationMode, device: &Device) -> RelationHead {
    let mut head = RelationHeadConfig::official()
        .init(device)
        .load_checkpoint(&fixture("relation_head_checkpoint.pkl"))
        .unwrap();
    head.config = head.config.clone().with_relation(mode, 8);
    head
}

/// Per-person outputs `[pose6d | betas | cam]` of the valid people, in input order.
fn outputs(head: &RelationHead, input: &RelationHeadInput) -> Vec<Vec<f32>> {
    let raw = head.forward(input, GumbelNoise::Off, false).unwrap();
    let cat = Tensor::cat(vec![raw.pose6d, raw.betas, raw.cam], 1);
    let [n, w] = cat.dims();
    let v: Vec<f32> = cat.into_data().iter::<f32>().collect();
    (0..n).map(|i| v[i * w..(i + 1) * w].to_vec()).collect()
}

/// A crowd in the official chunks of 8, in the given order.
fn chunked(crowd: &[Person], device: &Device) -> RelationHeadInput {
    let images: Vec<Vec<Person>> = crowd.chunks(8).map(<[Person]>::to_vec).collect();
    input(&images, 8, device)
}

/// Relative L2 between the outputs of the original order and those of the permuted order
/// mapped back (`permuted[i]` is person `order[i]`).
fn permutation_error(original: &[Vec<f32>], permuted: &[Vec<f32>], order: &[usize]) -> f64 {
    let mut ours = Vec::new();
    let mut reference = Vec::new();
    for (i, &p) in order.iter().enumerate() {
        ours.extend_from_slice(&permuted[i]);
        reference.extend_from_slice(&original[p]);
    }
    relative_l2(&ours, &reference)
}

#[test]
fn neighbourhoods_are_order_independent_and_chunks_are_not() {
    let (_, device) = devices().into_iter().next().unwrap();
    let crowd = people(30, 2048, 7);
    // A fixed shuffle: reversed, then every third moved to the front.
    let mut order: Vec<usize> = (0..30).rev().collect();
    order.sort_by_key(|&i| i % 3 != 0);
    let permuted: Vec<Person> = order.iter().map(|&i| crowd[i].clone()).collect();

    let sparse = official_head(RelationMode::Neighbourhoods, &device);
    let a = outputs(&sparse, &input(std::slice::from_ref(&crowd), 30, &device));
    let b = outputs(&sparse, &input(std::slice::from_ref(&permuted), 30, &device));
    let error = permutation_error(&a, &b, &order);
    assert!(error <= 1e-5, "neighbourhoods: relative L2 {error:e} under a permutation");

    let chunks = official_head(RelationMode::Chunks, &device);
    let a = outputs(&chunks, &chunked(&crowd, &device));
    let b = outputs(&chunks, &chunked(&permuted, &device));
    let error = permutation_error(&a, &b, &order);
    assert!(error > 1e-3, "chunks of 8 should depend on the order, relative L2 {error:e}");
}

#[test]
fn groups_far_apart_never_exchange_messages() {
    let (_, device) = devices().into_iter().next().unwrap();
    // Two groups of 10 (k = 8 < 10), 3000 px apart, people 60 px apart in each.
    let mut crowd = people(20, 2048, 11);
    for (i, p) in crowd.iter_mut().enumerate() {
        let (group, j) = (i / 10, i % 10);
        p.center = [300.0 + 3000.0 * group as f32 + 60.0 * j as f32, 1500.0];
        p.side = 200.0;
    }
    let head = official_head(RelationMode::Neighbourhoods, &device);
    let before = outputs(&head, &input(&[crowd.clone()], 20, &device));
    for p in &mut crowd[..10] {
        for v in &mut p.feature {
            *v = -*v * 0.5 + 0.1;
        }
    }
    let after = outputs(&head, &input(&[crowd], 20, &device));
    assert!((0..10).all(|i| before[i] != after[i]), "the changed group's outputs changed");
    for i in 10..20 {
        assert_eq!(before[i], after[i], "person {i} of the other group must be bit-identical");
    }
}

#[test]
fn crowds_of_1_k_k_plus_1_and_1000_give_finite_outputs() {
    let (_, device) = devices().into_iter().next().unwrap();
    let head = official_head(RelationMode::Neighbourhoods, &device);
    for n in [1, 8, 9, 1000] {
        let crowd = people(n, 2048, n as u64);
        let out = outputs(&head, &input(&[crowd], n, &device));
        assert_eq!(out.len(), n);
        assert!(out.iter().flatten().all(|v| v.is_finite()), "N = {n}");
    }
    // Several images of different sizes in one batch, padded to the largest.
    let images = vec![people(3, 2048, 1), people(12, 2048, 2), people(1, 2048, 3)];
    let batch = outputs(&head, &input(&images, 12, &device));
    assert_eq!(batch.len(), 16);
    // Each image alone gives the same outputs as in the batch.
    let mut row = 0;
    for image in &images {
        let alone = outputs(&head, &input(std::slice::from_ref(image), image.len(), &device));
        for o in alone {
            let error = relative_l2(&batch[row], &o);
            assert!(error <= 1e-5, "row {row}: {error:e}");
            row += 1;
        }
    }
}

#[test]
fn for_at_most_k_people_neighbourhoods_equal_chunks() {
    let (_, device) = devices().into_iter().next().unwrap();
    let images = vec![people(5, 2048, 21), people(8, 2048, 22), people(1, 2048, 23)];
    let x = input(&images, 8, &device);
    let a = outputs(&official_head(RelationMode::Chunks, &device), &x);
    let b = outputs(&official_head(RelationMode::Neighbourhoods, &device), &x);
    let error = relative_l2(&b.concat(), &a.concat());
    assert!(error <= 1e-5, "{error:e}");
}

#[test]
fn recorded_noise_needs_official_chunks_and_sampled_noise_runs_on_any_crowd() {
    let (_, device) = devices().into_iter().next().unwrap();
    let head = official_head(RelationMode::Neighbourhoods, &device);
    let x = input(&[people(12, 2048, 5)], 12, &device);
    let noise = vec![
        Tensor::<3>::zeros([1, 64, 6], &device),
        Tensor::<3>::zeros([1, 8, 10], &device),
        Tensor::<3>::zeros([1, 8, 10], &device),
    ];
    let err = head.forward(&x, GumbelNoise::Injected(noise), false).unwrap_err().to_string();
    assert!(err.contains("more people than slots"), "{err}");
    let mut rng = grouprec_model::GumbelRng::seeded(3);
    let raw = head.forward(&x, GumbelNoise::Sampled(&mut rng), false).unwrap();
    let values: Vec<f32> = raw.pose6d.into_data().iter::<f32>().collect();
    assert_eq!(values.len(), 12 * 144);
    assert!(values.iter().all(|v| v.is_finite()));
}

#[test]
fn gradients_through_the_edge_lists_match_finite_differences() {
    let (_, base) = devices().into_iter().next().unwrap();
    let crowd = people(12, 2048, 31);
    let mut rng = SplitMix64(32);
    let direction: Vec<f32> = (0..12 * 2048).map(|_| uniform(&mut rng) - 0.5).collect();
    let weights: Vec<f32> = (0..12 * 157).map(|_| uniform(&mut rng) - 0.5).collect();
    // Σ weights · [pose6d | betas | cam] of every person.
    let objective = |head: &RelationHead, x: &RelationHeadInput, device: &Device| {
        let raw = head.forward(x, GumbelNoise::Off, false).unwrap();
        let out = Tensor::cat(vec![raw.pose6d, raw.betas, raw.cam], 1);
        (out * Tensor::<1>::from_floats(weights.as_slice(), device).reshape([12, 157])).sum()
    };

    let device = base.clone().autodiff();
    let head = official_head(RelationMode::Neighbourhoods, &device);
    let mut x = input(std::slice::from_ref(&crowd), 12, &device);
    x.features = x.features.require_grad();
    let grads = objective(&head, &x, &device).backward();
    let g: Vec<f32> = x.features.grad(&grads).unwrap().into_data().iter::<f32>().collect();
    let analytic: f64 = g.iter().zip(&direction).map(|(a, b)| f64::from(*a) * f64::from(*b)).sum();

    let plain = official_head(RelationMode::Neighbourhoods, &base);
    let at = |t: f32| {
        let mut x = input(std::slice::from_ref(&crowd), 12, &base);
        let d = Tensor::<1>::from_floats(direction.as_slice(), &base).reshape([1, 12, 2048]);
        x.features = x.features + d * t;
        f64::from(objective(&plain, &x, &base).into_scalar::<f32>())
    };
    // A small step: the top-K incidence is piecewise constant in the features, and a large
    // step can cross one of its switches (here 1e-2 does).
    let eps = 1e-3;
    let numeric = (at(eps) - at(-eps)) / (2.0 * f64::from(eps));
    let error = (analytic - numeric).abs() / numeric.abs().max(1e-6);
    assert!(analytic.abs() > 1e-3, "no gradient reached the features: {analytic}");
    assert!(error < 1e-2, "directional derivative {analytic} vs finite difference {numeric}");
}
