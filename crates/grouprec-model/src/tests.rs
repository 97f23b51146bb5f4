//! Unit tests that need no fixtures: parameter counts, configuration errors, incidence
//! weighting, Gumbel modes.
#![allow(clippy::unwrap_used)]

use burn::module::Module;
use burn::prelude::*;

use crate::model::{ModelConfig, ModelConfigError, ModelKind, presets};
use crate::relation::graph::{pair_mask, pairwise_incidence, topk_incidence};
use crate::{
    BackboneKind, ConfigError, GumbelNoise, GumbelRng, HeadKind, RelationHeadConfig,
    RelationHeadInput,
};

/// ResNet-50 without fc (official constructors), added to the head in the paper's Table 5.
const RESNET50: usize = 23_508_032;

fn device() -> Device {
    grouprec_device::flex()
}

#[test]
fn parameter_counts_match_spec_section_11() {
    let d = device();
    let cases = [
        ("official", RelationHeadConfig::official(), 5_669_612),
        ("individual", RelationHeadConfig::individual(), 26_474_188 - RESNET50),
        ("(1)", RelationHeadConfig::pairwise_only(), 27_154_836 - RESNET50),
        ("(1,3)", RelationHeadConfig::scales_1_3(), 28_166_240 - RESNET50),
        ("(1,3,5)", RelationHeadConfig::scales_1_3_5(), 29_177_644 - RESNET50),
        ("(1,2,3,5)", RelationHeadConfig::scales_1_2_3_5(), 30_189_048 - RESNET50),
        ("(1,3,5,11)", RelationHeadConfig::scales_1_3_5_11(), 30_189_048 - RESNET50),
    ];
    for (name, config, expected) in cases {
        assert_eq!(config.init(&d).num_params(), expected, "{name}");
    }
    // Component counts of the official constructors.
    let head = RelationHeadConfig::official().init(&d);
    assert_eq!(head.project.num_params(), 529_414);
    assert_eq!(head.project1.num_params(), 2_102_272);
    assert_eq!(head.head.num_params(), 299_590);
    assert_eq!(head.cam_head.num_params(), 10_258);
    assert_eq!(head.shape_head.as_ref().unwrap().num_params(), 24_622);
    assert_eq!(head.past_encoder.interaction.as_ref().unwrap().num_params(), 680_648);
    for m in &head.past_encoder.interaction_hyper {
        assert_eq!(m.num_params(), 1_011_404);
    }
}

/// A small random input with `valid[b]` people per sample out of `n` slots.
pub(crate) fn random_input(
    valid: &[usize],
    n: usize,
    feature_dim: usize,
    d: &Device,
) -> RelationHeadInput {
    use burn::tensor::Distribution;
    let b = valid.len();
    let mask: Vec<f32> =
        valid.iter().flat_map(|&v| (0..n).map(move |i| if i < v { 1.0 } else { 0.0 })).collect();
    let m2 = Tensor::<1>::from_floats(mask.as_slice(), d).reshape([b, n]);
    let features = Tensor::<3>::random([b, n, feature_dim], Distribution::Uniform(0.0, 1.0), d)
        * m2.clone().reshape([b, n, 1]);
    RelationHeadInput {
        features,
        slots: crate::Slots {
            valid: m2.clone(),
            center: Tensor::<3>::random([b, n, 2], Distribution::Uniform(200.0, 800.0), d)
                * m2.clone().reshape([b, n, 1]),
            scale: m2.clone() * 2.0,
            img_h: m2.clone() * 720.0,
            img_w: m2.clone() * 1280.0,
            focal: m2.clone() * 1468.0 + (m2.ones_like() - m2),
        },
    }
}

#[test]
fn top_k_larger_than_slot_count_is_a_config_error() {
    let d = device();
    let head = RelationHeadConfig::scales_1_3_5_11().init(&d);
    let input = random_input(&[3], 8, 2048, &d);
    let err = head.forward(&input, GumbelNoise::Off, false).unwrap_err();
    assert_eq!(err, ConfigError::ScaleTooLarge { k: 11, slots: 8 });
    assert!(err.to_string().contains("11"), "{err}");
    // With 11 slots the same head runs.
    let input = random_input(&[3], 11, 2048, &d);
    assert!(head.forward(&input, GumbelNoise::Off, false).is_ok());
    assert_eq!(
        RelationHeadConfig::default().with_hyper_scales(vec![0]).check_slots(8),
        Err(ConfigError::ZeroScale)
    );
}

#[test]
fn pairwise_incidence_has_the_official_weighting() {
    let d = device();
    // N = 3, slots 0 and 1 valid.
    let valid = [1.0, 1.0, 0.0];
    let h: Vec<f32> = pairwise_incidence(&valid, 1, 3, &d).into_data().iter::<f32>().collect();
    let row = |i: usize, j: usize| &h[(i * 3 + j) * 3..(i * 3 + j) * 3 + 3];
    assert_eq!(row(0, 0), [2.0, 0.0, 0.0]); // self-pair: 2·v_i
    assert_eq!(row(0, 1), [1.0, 1.0, 0.0]); // receiver 1, sender 0
    assert_eq!(row(2, 1), [0.0, 1.0, 0.0]); // padding sender: only the receiver
    assert_eq!(row(1, 2), [0.0, 0.0, 0.0]); // padding receiver: empty edge
    assert_eq!(row(2, 2), [0.0, 0.0, 0.0]);
}

#[test]
fn topk_incidence_ranks_all_slots_then_masks_padding() {
    let d = device();
    // Node 1 is anti-correlated with node 0; padding slot 2 has affinity 0 and wins K = 2.
    let v = Tensor::<1>::from_floats([1.0, 0.0, -1.0, 0.1, 0.0, 0.0], &d).reshape([1, 3, 2]);
    let valid = [1.0, 1.0, 0.0];
    let h: Vec<f32> =
        topk_incidence(v, pair_mask(&valid, 1, 3, &d), 2).into_data().iter::<f32>().collect();
    assert_eq!(&h[0..3], [1.0, 0.0, 0.0]); // node 0 picked {0, 2}; 2 is masked away
    assert_eq!(&h[6..9], [0.0, 0.0, 0.0]); // padding hyperedge is empty
}

#[test]
fn gumbel_off_is_deterministic_and_sampled_reproduces_with_its_seed() {
    let d = device();
    let head = RelationHeadConfig::official().init(&d);
    let input = random_input(&[4, 2], 8, 2048, &d);
    let run = |noise: GumbelNoise<'_>| -> Vec<f32> {
        head.forward(&input, noise, false).unwrap().pose6d.into_data().iter::<f32>().collect()
    };
    assert_eq!(run(GumbelNoise::Off), run(GumbelNoise::Off));
    let mut a = GumbelRng::seeded(7);
    let mut b = GumbelRng::seeded(7);
    let first = run(GumbelNoise::Sampled(&mut a));
    assert_eq!(first, run(GumbelNoise::Sampled(&mut b)));
    assert_eq!(a, b);
    // The saved state continues the same stream.
    let mut resumed = GumbelRng::seeded(a.state());
    assert_eq!(run(GumbelNoise::Sampled(&mut a)), run(GumbelNoise::Sampled(&mut resumed)));
    assert_ne!(first, run(GumbelNoise::Off));
    let mut other = GumbelRng::seeded(8);
    assert_ne!(first, run(GumbelNoise::Sampled(&mut other)));
}

/// Sampled noise is part of every checkpointed run: these words were printed by the generator
/// before it moved onto `grouprec-rng`, and must never change.
#[test]
fn gumbel_stream_is_pinned() {
    let mut rng = GumbelRng::seeded(42);
    assert_eq!(rng.next_u64(), 0xBDD7_3226_2FEB_6E95);
    assert_eq!(rng.uniform_f32().to_bits(), 0x3E23_BF8C);
    let g: Vec<u32> = (0..3).map(|_| rng.gumbel().to_bits()).collect();
    assert_eq!(g, [0xBE7B_29AF, 0xBD83_F81D, 0xBF97_A0F2]);
    assert_eq!(rng.state(), 0x1715_609F_7C74_6C93);
}

#[test]
fn gumbel_samples_follow_the_official_transform() {
    let mut rng = GumbelRng::seeded(1);
    let n = 20_000;
    let mean = (0..n).map(|_| f64::from(rng.gumbel())).sum::<f64>() / n as f64;
    // E[Gumbel(0, 1)] = Euler–Mascheroni γ ≈ 0.5772.
    assert!((mean - 0.5772).abs() < 0.03, "{mean}");
}

#[test]
fn injected_noise_of_the_wrong_shape_or_count_is_an_error() {
    let d = device();
    let head = RelationHeadConfig::official().init(&d);
    let input = random_input(&[2], 5, 2048, &d);
    let g0 = Tensor::<3>::zeros([1, 25, 6], &d);
    let g = Tensor::<3>::zeros([1, 5, 10], &d);
    let ok = GumbelNoise::Injected(vec![g0.clone(), g.clone(), g.clone()]);
    assert!(head.forward(&input, ok, false).is_ok());
    let short = GumbelNoise::Injected(vec![g0.clone(), g.clone()]);
    assert!(matches!(head.forward(&input, short, false), Err(ConfigError::Noise(_))));
    let long = GumbelNoise::Injected(vec![g0.clone(), g.clone(), g.clone(), g.clone()]);
    assert!(matches!(head.forward(&input, long, false), Err(ConfigError::Noise(_))));
    let wrong = GumbelNoise::Injected(vec![g.clone(), g.clone(), g]);
    assert!(matches!(head.forward(&input, wrong, false), Err(ConfigError::Noise(_))));
}

#[test]
fn individual_ablation_keeps_head_input_2051_and_runs() {
    let d = device();
    let head = RelationHeadConfig::individual().init(&d);
    assert!(head.past_encoder.interaction.is_none());
    assert!(head.past_encoder.interaction_hyper.is_empty());
    let input = random_input(&[3, 1], 8, 2048, &d);
    let out = head.forward(&input, GumbelNoise::Off, true).unwrap();
    assert_eq!(out.pose6d.dims(), [4, 144]);
    let trace = out.trace.unwrap();
    assert_eq!(trace.past_encoder.dims(), [16, 1024]);
    // Slots 1..4 of the relation feature are zero.
    let rest = trace.past_encoder.narrow(1, 256, 768).abs().sum().into_scalar::<f32>();
    assert_eq!(rest, 0.0);
}

#[test]
fn relation_joint_head_has_the_spec_parameter_count_and_no_shape_head() {
    let d = device();
    let head = RelationHeadConfig::relation_joint().init(&d);
    assert_eq!(head.num_params(), 5_435_686);
    assert!(head.shape_head.is_none());
    assert_eq!(head.head.num_params(), 2 * 2051 + 2051 * 42 + 42);
    assert_eq!(head.head.fc.weight.dims(), [2051, 42]);
}

#[test]
fn every_preset_builds_the_spec_head_count() {
    let d = device();
    let all = presets();
    assert_eq!(all.len(), 9);
    for p in all {
        let head = p.config.relation_head().unwrap().init(&d);
        assert_eq!(head.num_params(), p.spec_head_params, "{}", p.name);
        if let Some((backbone, total)) = p.spec_total {
            assert_eq!(head.num_params() + backbone.spec_num_params(), total, "{}", p.name);
        }
        assert_eq!(ModelConfig::preset(p.name).unwrap(), p.config);
    }
    assert!(matches!(ModelConfig::preset("1,3,7"), Err(ModelConfigError::UnknownName { .. })));
}

#[test]
fn model_config_reads_strictly_and_builds_the_head_config() {
    let c: ModelConfig = serde_json::from_str(
        r#"{"model": "relation_joint", "scales": [1, 3, 5], "slots": 8, "individual": false,
            "rot6d": "columns_spin", "bbox_info": "plain"}"#,
    )
    .unwrap();
    assert_eq!(c.model, ModelKind::RelationJoint);
    assert_eq!(c.backbone().unwrap(), Some(BackboneKind::Resnet50));
    let h = c.relation_head().unwrap();
    assert_eq!(h.head_kind, HeadKind::Joints);
    assert!(h.pairwise);
    assert_eq!(h.hyper_scales, vec![3, 5]);
    assert_eq!(h.rot6d, grouprec_geometry::Rot6dConvention::ColumnsSpin);
    assert_eq!(h.bbox_info, grouprec_geometry::BboxInfoMode::Plain);
    // Missing keys take the defaults, which are the released relation_head.
    let d: ModelConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(d, ModelConfig::default());
    assert_eq!(d.relation_head().unwrap(), RelationHeadConfig::official());
    assert_eq!(d.backbone().unwrap(), None);
    // Round trip.
    let text = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<ModelConfig>(&text).unwrap(), c);
    // Unknown keys and names are errors.
    let e = serde_json::from_str::<ModelConfig>(r#"{"model": "relation", "scale": [1]}"#);
    assert!(e.unwrap_err().to_string().contains("scale"));
    assert!(serde_json::from_str::<ModelConfig>(r#"{"model": "relation_hrnet"}"#).is_err());
    assert_eq!("relation_joint".parse::<ModelKind>().unwrap(), ModelKind::RelationJoint);
}

#[test]
fn model_config_rejects_inconsistent_settings() {
    let base = ModelConfig::default();
    let bad = |c: ModelConfig| c.validate().unwrap_err();
    assert_eq!(
        bad(ModelConfig { scales: vec![1, 3, 3], ..base.clone() }),
        ModelConfigError::BadScales(vec![1, 3, 3])
    );
    assert!(matches!(
        bad(ModelConfig { scales: vec![0], ..base.clone() }),
        ModelConfigError::BadScales(_)
    ));
    assert_eq!(
        bad(ModelConfig { scales: vec![1, 3, 5, 11], ..base.clone() }),
        ModelConfigError::ScaleTooLarge { k: 11, slots: 8 }
    );
    assert!(matches!(
        bad(ModelConfig { individual: true, ..base.clone() }),
        ModelConfigError::IndividualWithScales(_)
    ));
    assert_eq!(bad(ModelConfig { slots: 0, ..base.clone() }), ModelConfigError::NoSlots);
    assert_eq!(bad(ModelConfig { hidden_dim: 0, ..base.clone() }), ModelConfigError::ZeroWidth);
    assert_eq!(
        bad(ModelConfig { model: ModelKind::Relation, feature_dim: 64, ..base.clone() }),
        ModelConfigError::FeatureDim { backbone: "hrnet_w48", expected: 2048, got: 64 }
    );
    let small = ModelConfig { feature_dim: 64, appearance_dim: 32, hidden_dim: 16, ..base.clone() };
    let head = small.relation_head().expect("small head");
    assert_eq!((head.feature_dim, head.appearance_dim, head.hidden_dim), (64, 32, 16));
    let head_with_backbone = ModelConfig { backbone: Some(BackboneKind::Resnet50), ..base.clone() };
    assert!(matches!(bad(head_with_backbone), ModelConfigError::Backbone { .. }));
    let joint_on_hrnet = ModelConfig {
        model: ModelKind::RelationJoint,
        backbone: Some(BackboneKind::HrnetW48),
        ..base.clone()
    };
    assert!(matches!(bad(joint_on_hrnet), ModelConfigError::Backbone { .. }));
    // relation on ResNet-50 is the paper's (and the 2023 code's) setting.
    let relation_r50 =
        ModelConfig { model: ModelKind::Relation, backbone: Some(BackboneKind::Resnet50), ..base };
    assert_eq!(relation_r50.backbone().unwrap(), Some(BackboneKind::Resnet50));
}

#[test]
fn heads_refuse_the_other_kind_of_forward() {
    let d = device();
    let input = random_input(&[2], 5, 2048, &d);
    let smpl = RelationHeadConfig::official().init(&d);
    let joint = RelationHeadConfig::relation_joint().init(&d);
    let err = smpl.forward_joints(&input, GumbelNoise::Off, false).unwrap_err();
    assert_eq!(
        err,
        ConfigError::WrongHeadKind { expected: HeadKind::Joints, found: HeadKind::Smpl }
    );
    let err = joint.forward(&input, GumbelNoise::Off, false).unwrap_err();
    assert_eq!(
        err,
        ConfigError::WrongHeadKind { expected: HeadKind::Smpl, found: HeadKind::Joints }
    );
    let out = joint.forward_joints(&input, GumbelNoise::Off, true).unwrap();
    assert_eq!(out.joints.dims(), [2, 42]);
    assert_eq!(out.cam.dims(), [2, 3]);
    assert_eq!(out.rows, vec![0, 1]);
    assert!(out.trace.is_some());
}

#[test]
fn factored_edge_aggregation_equals_the_per_edge_messages() {
    use crate::relation::graph::{GraphModule, Incidence};
    use crate::relation::sparse::{
        Crowd, CrowdPerson, EdgeTensors, affinities, neighbourhoods, pairwise_edges, topk_edges,
    };
    use burn::tensor::Distribution;
    let device = device();
    let people: Vec<CrowdPerson> = (0..20)
        .map(|i| CrowdPerson {
            row: i,
            image: 0,
            slot: i,
            center: [(i * 37 % 11) as f32 * 30.0, (i * 17 % 7) as f32 * 40.0],
            side: 50.0 + i as f32,
        })
        .collect();
    let crowd = Crowd { images: 1, slots: 20, people };
    let graphs = neighbourhoods(&crowd, 8).unwrap();
    let h = Tensor::<2>::random([20, 32], Distribution::Normal(0.0, 1.0), &device);
    for (incidence, types) in [(Incidence::Pairwise, 6), (Incidence::TopK(5), 10)] {
        let list = match incidence {
            Incidence::Pairwise => pairwise_edges(&graphs, false),
            Incidence::TopK(k) => topk_edges(&graphs, &affinities(&h, &graphs), k, false),
        };
        let edges = EdgeTensors::new(&list, &device).unwrap();
        let m = GraphModule::new(32, types, incidence, &device);
        let edge =
            Tensor::<2>::random([edges.edges, types], Distribution::Uniform(0.0, 1.0), &device);
        let direct = m.aggregate_per_edge(&h, &edges, edge.clone(), edges.weights.clone());
        let factored = m.aggregate_factored(&h, &edges, edge).unwrap();
        let (a, b): (Vec<f32>, Vec<f32>) = (
            direct.into_data().iter::<f32>().collect(),
            factored.into_data().iter::<f32>().collect(),
        );
        let num: f32 = a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum();
        let den: f32 = a.iter().map(|x| x * x).sum();
        assert!((num / den).sqrt() < 1e-5, "{incidence:?}: {}", (num / den).sqrt());
    }
}
