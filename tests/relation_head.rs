//! The relation head (`grouprec-model`): golden parity, strict weight import, export round
//! trips, the official padding behaviour and edge cases of the valid mask.

use burn::prelude::*;
use grouprec_model::decode::decode;
use grouprec_model::{
    GumbelNoise, Prediction, RelationHead, RelationHeadConfig, RelationHeadInput, WeightsError,
};
use grouprec_parity::Golden;
use grouprec_smpl::load::{load_pkl, load_regressor_npy};
use grouprec_smpl::{BodyModel, Smpl};
use grouprec_tests::{Entry, devices, fixture, read_entries, write_entries};
use safetensors::Dtype;

const GOLDEN: &str = "relation_head_golden.safetensors";
const CHECKPOINT: &str = "relation_head_checkpoint.pkl";
const WEIGHTS: &str = "relation_head_weights.safetensors";

fn official_head(device: &Device) -> RelationHead {
    RelationHeadConfig::official().init(device).load_checkpoint(&fixture(CHECKPOINT)).unwrap()
}

fn smpl(device: &Device) -> Smpl {
    let data = load_pkl(&fixture("smpl_synthetic.pkl")).unwrap();
    let halpe = load_regressor_npy(&fixture("J_regressor_halpe.npy"), data.num_vertices).unwrap();
    Smpl::new(&BodyModel { data, halpe: Some(halpe), h36m: None }, device)
}

fn golden_input(device: &Device) -> RelationHeadInput {
    let g = Golden::open(&fixture(GOLDEN)).unwrap();
    let t2 = |k: &str| g.tensor::<2>(k, device).unwrap();
    RelationHeadInput {
        features: g.tensor::<3>("input.features", device).unwrap(),
        slots: grouprec_model::Slots {
            valid: t2("input.valid"),
            center: g.tensor::<3>("input.center", device).unwrap(),
            scale: t2("input.scale"),
            img_h: t2("input.img_h"),
            img_w: t2("input.img_w"),
            focal: t2("input.focal_length"),
        },
    }
}

/// Sample `b` of `input`, keeping its first `n` slots.
fn sample_slots(input: &RelationHeadInput, b: usize, n: usize) -> RelationHeadInput {
    let s2 = |t: &Tensor<2>| t.clone().narrow(0, b, 1).narrow(1, 0, n);
    let s3 = |t: &Tensor<3>| t.clone().narrow(0, b, 1).narrow(1, 0, n);
    RelationHeadInput {
        features: s3(&input.features),
        slots: grouprec_model::Slots {
            valid: s2(&input.slots.valid),
            center: s3(&input.slots.center),
            scale: s2(&input.slots.scale),
            img_h: s2(&input.slots.img_h),
            img_w: s2(&input.slots.img_w),
            focal: s2(&input.slots.focal),
        },
    }
}

/// `input` with only its first `keep` slots of every sample valid, the rest set to the
/// official padding values.
fn keep_first(input: &RelationHeadInput, keep: usize) -> RelationHeadInput {
    let [b, n] = input.batch_slots();
    let device = input.features.device();
    let mask: Vec<f32> = (0..b * n).map(|i| if i % n < keep { 1.0 } else { 0.0 }).collect();
    let m = Tensor::<1>::from_floats(mask.as_slice(), &device).reshape([b, n]);
    let m3 = m.clone().reshape([b, n, 1]);
    RelationHeadInput {
        features: input.features.clone() * m3.clone(),
        slots: grouprec_model::Slots {
            valid: m.clone(),
            center: input.slots.center.clone() * m3,
            scale: input.slots.scale.clone() * m.clone(),
            img_h: input.slots.img_h.clone() * m.clone(),
            img_w: input.slots.img_w.clone() * m.clone(),
            focal: input.slots.focal.clone() * m.clone() + (m.ones_like() - m),
        },
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn all_finite(p: &Prediction) -> bool {
    [
        values(p.pred_pose.clone()),
        values(p.pred_shape.clone()),
        values(p.pred_cam_t.clone()),
        values(p.pred_rotmat.clone()),
        values(p.pred_verts.clone()),
        values(p.pred_joints.clone()),
        values(p.pred_keypoints_2d.clone()),
    ]
    .iter()
    .all(|v| v.iter().all(|x| x.is_finite()))
}

#[test]
fn relation_head_golden_passes_on_each_cpu_backend() {
    let dir = grouprec_tests::scratch("relation-head", "golden");
    std::fs::copy(fixture(GOLDEN), dir.join(GOLDEN)).unwrap();
    for (name, device) in devices() {
        let report = grouprec_parity::run(&dir, &device).unwrap();
        println!("{name}:\n{report}");
        // 8 outputs × {noisy, zero} + 3 heads + 3 graph modules + project, project1,
        // past_encoder; then the same but project and project1 through the whole-crowd path.
        assert_eq!(report.rows.len(), 25 + 23, "{name}");
        assert!(
            report.rows.iter().any(|r| r.golden == "relation_head_golden[neighbourhoods]"
                && r.key == "noisy.pred_verts")
        );
        assert!(report.rows.iter().any(|r| r.key == "zero.hook.past_encoder.interaction_hyper2"));
        assert!(report.all_pass(), "{name}: failures {:?}", report.failures());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The key mismatch of a failed import (found by the checkpoint resolver's key check).
fn mismatch_of(err: &WeightsError) -> &grouprec_io::Mismatch {
    match err {
        WeightsError::Checkpoint(grouprec_io::CheckpointError::Mismatch { mismatch, .. }) => {
            mismatch
        }
        other => panic!("expected a key mismatch, got {other}"),
    }
}

#[test]
fn import_is_strict_and_names_the_offending_keys() {
    let (_, device) = devices().into_iter().next().unwrap();
    let arch = RelationHeadConfig::official().init(&device);
    let dir = grouprec_tests::scratch("relation-head", "strict");
    let base = read_entries(&fixture(WEIGHTS));
    assert_eq!(base.len(), 216);
    let try_load = |name: &str, entries: &[Entry]| {
        let path = dir.join(name);
        write_entries(&path, entries);
        arch.load_safetensors(&path)
    };

    // Every mismatch is found from the keys before any data is read, named as the file
    // spells it, with the closest key and the likely cause.
    let missing: Vec<Entry> = base.iter().filter(|e| e.0 != "head.1.bias").cloned().collect();
    let err = try_load("missing.safetensors", &missing).unwrap_err();
    assert_eq!(mismatch_of(&err).missing, ["head.1.bias"], "{err}");
    assert!(err.to_string().contains("head.1.bias (closest in the file: head.0.bias)"), "{err}");
    assert!(err.to_string().contains("only part of the model (215 of its 216 keys)"), "{err}");

    let mut wrong = base.clone();
    let e = wrong.iter_mut().find(|e| e.0 == "shape_head.1.bias").unwrap();
    e.2 = vec![11];
    e.3.extend_from_slice(&0f32.to_le_bytes());
    let err = try_load("shape.safetensors", &wrong).unwrap_err();
    let w = &mismatch_of(&err).wrong_shape;
    assert_eq!(
        (w[0].key.as_str(), &w[0].model, &w[0].file),
        ("shape_head.1.bias", &vec![10], &vec![11])
    );
    assert!(err.to_string().contains("same keys, other sizes"), "{err}");

    let mut extra = base.clone();
    extra.push(("past_encoder.bogus.weight".into(), Dtype::F32, vec![1], vec![0; 4]));
    let err = try_load("extra.safetensors", &extra).unwrap_err();
    assert_eq!(mismatch_of(&err).unexpected, ["past_encoder.bogus.weight"], "{err}");

    let mut ignored = base.clone();
    ignored.push(("smpl.pose".into(), Dtype::F32, vec![72], vec![0; 288]));
    ignored.push(("smpl.shape".into(), Dtype::F32, vec![10], vec![0; 40]));
    ignored.push(("backbone.bn1.num_batches_tracked".into(), Dtype::I64, vec![], vec![0; 8]));
    try_load("ignored.safetensors", &ignored).unwrap();

    // The hyper-only and individual architectures reject the official file (extra keys).
    let err = RelationHeadConfig::individual()
        .init(&device)
        .load_safetensors(&fixture(WEIGHTS))
        .unwrap_err();
    assert!(err.to_string().contains("past_encoder.interaction"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pkl_and_safetensors_imports_give_identical_parameters_and_export_is_official() {
    let (_, device) = devices().into_iter().next().unwrap();
    let dir = grouprec_tests::scratch("relation-head", "export");
    let arch = RelationHeadConfig::official().init(&device);
    let from_pkl = arch.load_checkpoint(&fixture(CHECKPOINT)).unwrap();
    let from_st = arch.load_safetensors(&fixture(WEIGHTS)).unwrap();
    from_pkl.save_safetensors(&dir.join("pkl.safetensors")).unwrap();
    from_st.save_safetensors(&dir.join("st.safetensors")).unwrap();
    let official = read_entries(&fixture(WEIGHTS));
    let pkl = read_entries(&dir.join("pkl.safetensors"));
    let st = read_entries(&dir.join("st.safetensors"));
    // Official names, PyTorch layouts, bit-identical values.
    assert_eq!(pkl, official);
    assert_eq!(st, official);
    assert_eq!(
        grouprec_model::weights::official_keys(&from_pkl).unwrap(),
        official.iter().map(|e| e.0.clone()).collect::<Vec<_>>()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn export_then_import_gives_identical_outputs() {
    for (name, device) in devices() {
        let dir = grouprec_tests::scratch("relation-head", &format!("roundtrip-{name}"));
        let head = official_head(&device);
        let input = golden_input(&device);
        let reference = values(head.forward(&input, GumbelNoise::Off, false).unwrap().pose6d);
        let st = dir.join("head.safetensors");
        head.save_safetensors(&st).unwrap();
        head.save_safetensors(&st).unwrap(); // overwriting is fine
        let arch = RelationHeadConfig::official().init(&device);
        let back = arch.load_safetensors(&st).unwrap();
        assert_eq!(
            values(back.forward(&input, GumbelNoise::Off, false).unwrap().pose6d),
            reference
        );
        let bpk = dir.join("head.bpk");
        head.save_burnpack(&bpk).unwrap();
        let back = arch.load_burnpack(&bpk).unwrap();
        assert_eq!(
            values(back.forward(&input, GumbelNoise::Off, false).unwrap().pose6d),
            reference
        );
        let leftovers: Vec<_> =
            std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name()).collect();
        assert_eq!(leftovers.len(), 2, "{name}: temporary files left: {leftovers:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn padding_slots_change_valid_outputs_as_in_the_official_code() {
    for (name, device) in devices() {
        let head = official_head(&device);
        let input = golden_input(&device);
        let valid = values(input.slots.valid.clone().narrow(0, 0, 1));
        let people = valid.iter().filter(|v| **v > 0.5).count();
        let [_, n] = input.batch_slots();
        let fewer = (people + 1).max(5).min(n - 1); // keeps every valid person and K = 5 legal
        assert!(fewer < n);
        let run = |i: &RelationHeadInput| {
            values(head.forward(i, GumbelNoise::Off, false).unwrap().pose6d)
        };
        let a = run(&sample_slots(&input, 0, n));
        let b = run(&sample_slots(&input, 0, fewer));
        assert_eq!(a.len(), b.len());
        let diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(diff > 1e-4, "{name}: N = {n} vs {fewer} slots differ by only {diff}");
    }
}

#[test]
fn zero_and_one_valid_people_run_without_nan() {
    for (name, device) in devices() {
        let head = official_head(&device);
        let smpl = smpl(&device);
        let input = golden_input(&device);
        let [b, n] = input.batch_slots();

        let none = keep_first(&input, 0);
        let raw = head.forward(&none, GumbelNoise::Off, true).unwrap();
        assert_eq!(raw.pose6d.dims(), [0, 144], "{name}");
        let trace = raw.trace.clone().unwrap();
        assert!(values(trace.past_encoder).iter().all(|x| x.is_finite()), "{name}");
        let p = decode(&raw, &none, &smpl, head.config.rot6d).unwrap();
        assert_eq!(p.pred_verts.dims()[0], 0);
        assert!(all_finite(&p));

        let one = keep_first(&input, 1);
        let raw = head.forward(&one, GumbelNoise::Off, true).unwrap();
        assert_eq!(raw.rows, (0..b).map(|s| s * n).collect::<Vec<_>>(), "{name}");
        let p = decode(&raw, &one, &smpl, head.config.rot6d).unwrap();
        assert_eq!(p.pred_joints.dims(), [b, 26, 3]);
        assert!(all_finite(&p), "{name}");
        let q = head.predict(&one, GumbelNoise::Off, &smpl).unwrap();
        assert_eq!(values(q.pred_pose), values(p.pred_pose), "{name}");
    }
}

#[test]
fn valid_rows_are_gathered_by_the_mask_not_by_prefix() {
    let (_, device) = devices().into_iter().next().unwrap();
    let head = official_head(&device);
    let input = golden_input(&device);
    let [b, n] = input.batch_slots();
    // Reverse the slot order of every sample: the same people, valid entries now a suffix.
    let rev: Vec<i32> = (0..n as i32).rev().collect();
    let idx = Tensor::<1, Int>::from_ints(rev.as_slice(), &device);
    let flip2 = |t: &Tensor<2>| t.clone().select(1, idx.clone());
    let flip3 = |t: &Tensor<3>| t.clone().select(1, idx.clone());
    let flipped = RelationHeadInput {
        features: flip3(&input.features),
        slots: grouprec_model::Slots {
            valid: flip2(&input.slots.valid),
            center: flip3(&input.slots.center),
            scale: flip2(&input.slots.scale),
            img_h: flip2(&input.slots.img_h),
            img_w: flip2(&input.slots.img_w),
            focal: flip2(&input.slots.focal),
        },
    };
    let a = head.forward(&input, GumbelNoise::Off, false).unwrap();
    let f = head.forward(&flipped, GumbelNoise::Off, false).unwrap();
    assert_eq!(a.rows.len(), f.rows.len());
    assert!(f.rows.iter().all(|r| r % n >= n - 5), "rows {:?} (B = {b})", f.rows);
    // Relabelling the slots only permutes the edges; every sum is order-free, so each person
    // gets the same output (up to float reassociation), found through the mask.
    let pa = values(a.pose6d);
    let pf = values(f.pose6d);
    for (fi, &r) in f.rows.iter().enumerate() {
        let original = (r / n) * n + (n - 1 - r % n);
        let ai = a.rows.iter().position(|&x| x == original).unwrap();
        let (x, y) = (&pa[ai * 144..(ai + 1) * 144], &pf[fi * 144..(fi + 1) * 144]);
        let err = x.iter().zip(y).map(|(p, q)| (p - q).powi(2)).sum::<f32>().sqrt()
            / x.iter().map(|p| p * p).sum::<f32>().sqrt();
        assert!(err < 1e-4, "row {r}: relative error {err}");
    }
}

/// Fine-tuning start: `[model.init]` pointing at the official checkpoint gives a trainer whose
/// network reproduces the golden noise-off outputs (`zero.*`) and whose optimizer has taken no
/// step; the report line says where the weights came from.
#[test]
fn training_init_from_the_official_checkpoint_reproduces_the_zero_outputs() {
    let (_, device) = devices().into_iter().next().unwrap();
    let toml = format!(
        "[run]\nname = \"init\"\nepochs = 1\n[model]\nmodel = \"relation_head\"\n\
         [model.init]\npath = {:?}\n[data]\nsource = \"synthetic\"\n\
         [data.synthetic.generator]\nfeature_dim = 2048\n",
        fixture(CHECKPOINT).display().to_string()
    );
    let config =
        grouprec_train::TrainConfig::from_toml(&toml, std::path::Path::new("init.toml")).unwrap();
    assert!(config.to_toml().contains("[model.init]"), "the run's config records the weights");
    let trainer = grouprec_train::Trainer::new(config, &device, 8).unwrap();
    assert_eq!(trainer.optimizer_steps(), 0);
    let line = trainer.init_report().unwrap();
    assert!(line.contains("state dict under `model`; 216 tensors applied"), "{line}");
    let head = trainer.model().head.valid();
    let input = golden_input(&device);
    let raw = head.forward(&input, GumbelNoise::Off, false).unwrap();
    let zero = decode(&raw, &input, &smpl(&device), head.config.rot6d).unwrap();
    let golden = Golden::open(&fixture(GOLDEN)).unwrap();
    for (key, ours) in [
        ("zero.pred_pose", values(zero.pred_pose)),
        ("zero.pred_shape", values(zero.pred_shape)),
        ("zero.pred_cam_t", values(zero.pred_cam_t)),
        ("zero.pred_verts", values(zero.pred_verts)),
    ] {
        let theirs = &golden.get(key).unwrap().data;
        assert_eq!(ours.len(), theirs.len(), "{key}");
        let num: f32 = ours.iter().zip(theirs).map(|(a, b)| (a - b) * (a - b)).sum();
        let den: f32 = theirs.iter().map(|b| b * b).sum();
        assert!((num / den).sqrt() < 1e-4, "{key}: relative L2 {}", (num / den).sqrt());
    }
}
