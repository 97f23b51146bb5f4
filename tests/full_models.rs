//! The full official models (`grouprec_model::GroupRec`): official key manifests, strict import
//! of full checkpoints (safetensors and torch zip), export round trip, the two full-model
//! goldens end to end, and the valid-crops-only backbone.

use std::collections::BTreeMap;

use burn::prelude::*;
use burn::tensor::Distribution;
use grouprec_model::{
    Appearance, GroupRec, GroupRecInput, GumbelNoise, ModelKind, RelationHeadInput, WeightsError,
};
use grouprec_parity::formula::{ManifestEntry, formula_state_dict, read_manifest};
use grouprec_parity::{FULL_MODEL_TOLERANCE, Golden, ParityRow, formula_model, manifest};
use grouprec_store::WeightSource;
use grouprec_tests::{
    Entry, assert_export_matches_manifest, assert_keys_match_manifest, devices, entries_of,
    fixture, reference_dir, serialize_entries,
};
use safetensors::Dtype;

const HRNET_GOLDEN: &str = "relation_hrnet_w48_golden";
const RESNET_GOLDEN: &str = "relation_joint_resnet50_golden";

fn flex() -> Device {
    grouprec_device::flex()
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn manifest_entries(kind: ModelKind) -> Vec<ManifestEntry> {
    read_manifest(&fixture(manifest(kind).unwrap())).unwrap()
}

/// Exported entries equal the official manifest: keys, shapes and dtypes.
fn assert_matches_official_manifest(written: &[Entry], kind: ModelKind) {
    assert_export_matches_manifest(written, &manifest_entries(kind), &kind.to_string());
}

#[test]
fn exports_are_the_official_state_dicts() {
    let device = flex();
    for kind in [ModelKind::RelationJoint, ModelKind::Relation] {
        let bytes = GroupRec::official(kind, &device).to_safetensors_bytes().unwrap();
        assert_matches_official_manifest(&entries_of(&bytes), kind);
    }
}

#[test]
fn full_model_keys_and_shapes_are_precisely_the_official_manifests() {
    let device = flex();
    for kind in [ModelKind::RelationJoint, ModelKind::Relation] {
        let model = GroupRec::official(kind, &device);
        let ours: BTreeMap<String, Vec<usize>> =
            model.official_shapes().unwrap().into_iter().collect();
        let entries = manifest_entries(kind);
        assert_keys_match_manifest(&ours, &entries, &kind.to_string());
        let counters = entries.iter().filter(|e| e.dtype != "float32").count();
        let backbone = ours.keys().filter(|k| k.starts_with("backbone.")).count();
        println!("{kind}: {} keys ({backbone} backbone.*), {counters} counters", ours.len());
    }
}

#[test]
fn parameter_counts_are_the_spec_totals() {
    let device = flex();
    let joint = GroupRec::official(ModelKind::RelationJoint, &device);
    assert_eq!(joint.backbone_params(), 23_508_032);
    assert_eq!(joint.backbone_params() + joint.head_params(), 28_943_718);
    let relation = GroupRec::official(ModelKind::Relation, &device);
    assert_eq!(relation.backbone_params(), 75_420_864);
    assert_eq!(relation.backbone_params() + relation.head_params(), 81_090_476);
    let head = GroupRec::official(ModelKind::RelationHead, &device);
    assert!(head.backbone.is_none());
    assert_eq!(head.backbone_params(), 0);
}

/// `valid` people out of `n` slots of one sample, random crops (zero padding) and boxes.
fn random_input(kind: ModelKind, valid: usize, n: usize, device: &Device) -> GroupRecInput {
    let hw = ModelKind::official_backbone(kind).unwrap().input_hw();
    let mask: Vec<f32> = (0..n).map(|i| if i < valid { 1.0 } else { 0.0 }).collect();
    let m = Tensor::<1>::from_floats(mask.as_slice(), device).reshape([1, n]);
    let m5 = m.clone().reshape([1, n, 1, 1, 1]);
    let crops =
        Tensor::<5>::random([1, n, 3, hw[0], hw[1]], Distribution::Normal(0.0, 1.0), device) * m5;
    let m3 = m.clone().reshape([1, n, 1]);
    GroupRecInput {
        appearance: Appearance::Crops(crops),
        slots: grouprec_model::Slots {
            valid: m.clone(),
            center: Tensor::<3>::random([1, n, 2], Distribution::Uniform(300.0, 900.0), device)
                * m3,
            scale: Tensor::<2>::random([1, n], Distribution::Uniform(0.5, 2.0), device) * m.clone(),
            img_h: m.clone() * 1080.0,
            img_w: m.clone() * 1920.0,
            focal: m.clone() * 2202.9 + (m.ones_like() - m),
        },
    }
}

fn joint_outputs(model: &GroupRec, input: &GroupRecInput) -> (Vec<f32>, Vec<f32>) {
    let p = model.predict_joints(input, GumbelNoise::Off).unwrap();
    (values(p.pred_joints), values(p.pred_cam_t))
}

#[test]
fn relation_joint_export_then_strict_import_gives_identical_outputs() {
    let device = flex();
    let dir = grouprec_tests::scratch("full-models", "roundtrip");
    let model = GroupRec::official(ModelKind::RelationJoint, &device);
    let input = random_input(ModelKind::RelationJoint, 2, 8, &device);
    let reference = joint_outputs(&model, &input);
    let path = dir.join("relation_joint.safetensors");
    model.save_safetensors(&path).unwrap();
    // The file is the official state dict: every key of the manifest with its shape and dtype
    // (the BatchNorm counters as int64 zeros), nothing else.
    let written = entries_of(&std::fs::read(&path).unwrap());
    assert_matches_official_manifest(&written, ModelKind::RelationJoint);
    let floats: Vec<String> = manifest_entries(ModelKind::RelationJoint)
        .into_iter()
        .filter(|e| e.dtype == "float32")
        .map(|e| e.key)
        .collect();
    assert_eq!(model.to_safetensors_bytes().unwrap().len(), std::fs::read(&path).unwrap().len());
    // A fresh architecture differs until the import.
    let arch = GroupRec::official(ModelKind::RelationJoint, &device);
    assert_ne!(joint_outputs(&arch, &input), reference);
    let (back, report) = arch.import(&path).unwrap();
    assert_eq!(report.applied, floats.len());
    assert!(report.ignored.iter().all(|k| k.ends_with(".num_batches_tracked")), "{report}");
    assert_eq!(joint_outputs(&back, &input), reference);
    // burnpack round trip too.
    let bpk = dir.join("relation_joint.bpk");
    model.save_burnpack(&bpk).unwrap();
    assert_eq!(joint_outputs(&arch.import(&bpk).unwrap().0, &input), reference);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn full_import_is_strict_and_names_official_keys() {
    let device = flex();
    let arch = GroupRec::official(ModelKind::RelationJoint, &device);
    let manifest = manifest_entries(ModelKind::RelationJoint);
    let base = entries_of(&formula_state_dict(&manifest).unwrap());
    let load = |entries: &[Entry]| {
        arch.import_source(WeightSource::SafetensorsBytes(serialize_entries(entries)))
    };
    // The full formula state dict with the counters and the smpl.* buffers: accepted, and
    // only those are ignored.
    let mut full = base.clone();
    full.push(("smpl.pose".into(), Dtype::F32, vec![72], vec![0; 288]));
    full.push(("smpl.shape".into(), Dtype::F32, vec![10], vec![0; 40]));
    let (_, report) = load(&full).unwrap();
    let counters = manifest.iter().filter(|e| e.dtype == "int64").count();
    assert_eq!(report.applied, manifest.len() - counters);
    assert_eq!(report.ignored.len(), counters + 2);
    assert!(
        report
            .ignored
            .iter()
            .all(|k| k.ends_with(".num_batches_tracked") || k.starts_with("smpl."))
    );
    // A missing backbone BN weight and a missing head weight: named as the file names them.
    let missing: Vec<Entry> = base
        .iter()
        .filter(|e| e.0 != "backbone.layer1.0.bn1.weight" && e.0 != "cam_head.1.bias")
        .cloned()
        .collect();
    let err = load(&missing).unwrap_err();
    assert!(matches!(err, WeightsError::Missing(_)), "{err}");
    let text = err.to_string();
    // (In-memory bytes skip the resolver's key check: the strict verdict after the load
    // still names every key as the file spells it.)
    assert!(
        text.contains("backbone.layer1.0.bn1.weight") && text.contains("cam_head.1.bias"),
        "{text}"
    );
    // An unknown key (the torchvision fc the official model does not have).
    let mut extra = base.clone();
    extra.push(("backbone.fc.weight".into(), Dtype::F32, vec![1], vec![0; 4]));
    let err = load(&extra).unwrap_err();
    assert!(matches!(err, WeightsError::Unexpected(_)), "{err}");
    assert!(err.to_string().contains("backbone.fc.weight"), "{err}");
    // A wrong shape.
    let mut wrong = base.clone();
    let conv1 = wrong.iter_mut().find(|e| e.0 == "backbone.conv1.weight").unwrap();
    conv1.2 = vec![64, 3, 7 * 7];
    let err = load(&wrong).unwrap_err();
    assert!(matches!(err, WeightsError::Mismatch(_)), "{err}");
    assert!(err.to_string().contains("conv1.weight"), "{err}");
    // The other model's checkpoint does not fit (no HRNet keys, wrong head width).
    let err = GroupRec::official(ModelKind::Relation, &device)
        .import_source(WeightSource::SafetensorsBytes(serialize_entries(&base)))
        .unwrap_err();
    assert!(err.to_string().contains("head"), "{err}");
}

/// A torch zip checkpoint `{'model': state_dict}` goes through the same import (when
/// python3 with torch is available to write one; the relation-head tests cover torch zip
/// reading without python).
#[test]
fn full_torch_checkpoint_imports_like_safetensors() {
    let has_torch = std::process::Command::new("python3")
        .args(["-c", "import numpy, torch"])
        .status()
        .is_ok_and(|s| s.success());
    if !has_torch {
        eprintln!("skipped: python3 with torch not available");
        return;
    }
    let device = flex();
    let dir = grouprec_tests::scratch("full-models", "torch");
    let model = GroupRec::official(ModelKind::RelationJoint, &device);
    let st = dir.join("w.safetensors");
    model.save_safetensors(&st).unwrap();
    let pkl = dir.join("relation_joint_checkpoint.pkl");
    // Reads the safetensors with numpy only (header + raw f32), adds the counters and the
    // smpl buffers, saves as the official trainer does.
    let script = format!(
        r#"
import json, struct, numpy as np, torch
b = open({st:?}, 'rb').read(); n = struct.unpack('<Q', b[:8])[0]; h = json.loads(b[8:8 + n])
sd = {{}}
for k, v in h.items():
    if k == '__metadata__' or v['dtype'] != 'F32': continue
    s, e = v['data_offsets']
    sd[k] = torch.from_numpy(np.frombuffer(b[8 + n + s:8 + n + e], dtype=np.float32).reshape(v['shape']).copy())
for k in list(sd):
    if k.endswith('running_var'): sd[k[:-len('running_var')] + 'num_batches_tracked'] = torch.tensor(7)
sd['smpl.pose'] = torch.zeros(72); sd['smpl.shape'] = torch.zeros(10)
torch.save({{'model': sd, 'optimizer': {{}}}}, {pkl:?})
"#,
        st = st.display().to_string(),
        pkl = pkl.display().to_string()
    );
    let status = std::process::Command::new("python3").args(["-c", &script]).status().unwrap();
    assert!(status.success());
    let arch = GroupRec::official(ModelKind::RelationJoint, &device);
    let (back, report) = arch.import(&pkl).unwrap();
    assert!(report.ignored.contains(&"smpl.pose".to_owned()), "{report}");
    assert!(report.ignored.iter().any(|k| k.ends_with("num_batches_tracked")), "{report}");
    assert_eq!(
        entries_of(&back.to_safetensors_bytes().unwrap()),
        entries_of(&std::fs::read(&st).unwrap())
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn golden_input(golden: &Golden, device: &Device) -> GroupRecInput {
    let t2 = |key: &str| golden.tensor::<2>(key, device).unwrap();
    GroupRecInput {
        appearance: Appearance::Crops(golden.tensor::<5>("input.img", device).unwrap()),
        slots: grouprec_model::Slots {
            valid: t2("input.valid"),
            center: golden.tensor::<3>("input.center", device).unwrap(),
            scale: t2("input.scale"),
            img_h: t2("input.img_h"),
            img_w: t2("input.img_w"),
            focal: t2("input.focal_length"),
        },
    }
}

fn golden_noise(golden: &Golden, device: &Device) -> Vec<Tensor<3>> {
    (0..3).map(|i| golden.tensor::<3>(&format!("gumbel.{i}"), device).unwrap()).collect()
}

/// The public `predict_joints` (crops in, decoded joints out) on formula weights against the
/// golden's `noisy.*`, on each CPU backend (ResNet-50: cheap).
#[test]
fn relation_joint_predict_matches_the_golden_on_each_cpu_backend() {
    let golden = Golden::open(&fixture(&format!("{RESNET_GOLDEN}.safetensors"))).unwrap();
    for (name, device) in devices() {
        let model = formula_model(ModelKind::RelationJoint, &reference_dir(), &device).unwrap();
        let input = golden_input(&golden, &device);
        let p = model
            .predict_joints(&input, GumbelNoise::Injected(golden_noise(&golden, &device)))
            .unwrap();
        for (key, ours) in
            [("noisy.pred_joints", p.pred_joints), ("noisy.pred_keypoints_2d", p.pred_keypoints_2d)]
        {
            let row = ParityRow::compare(
                RESNET_GOLDEN,
                key,
                ours,
                golden.get(key).unwrap(),
                FULL_MODEL_TOLERANCE,
            );
            assert!(row.pass(), "{name}: {row:?}");
        }
        let row = ParityRow::compare(
            RESNET_GOLDEN,
            "noisy.pred_cam_t",
            p.pred_cam_t,
            golden.get("noisy.pred_cam_t").unwrap(),
            FULL_MODEL_TOLERANCE,
        );
        assert!(row.pass(), "{name}: {row:?}");
    }
}

/// The HRNet model's golden through the parity entry point, on flex only (the parity test
/// runs it on both backends): every `noisy.*` / `zero.*` key of the file is a passing row.
#[test]
fn relation_hrnet_golden_checks_every_output_key_on_flex() {
    let dir = grouprec_tests::scratch("full-models", "hrnet-golden");
    let file = format!("{HRNET_GOLDEN}.safetensors");
    std::os::unix::fs::symlink(fixture(&file), dir.join(&file)).unwrap();
    let report = grouprec_parity::run(&dir, &flex()).unwrap();
    let golden = Golden::open(&fixture(&file)).unwrap();
    let outputs: Vec<&str> =
        golden.keys().filter(|k| k.starts_with("noisy.") || k.starts_with("zero.")).collect();
    assert_eq!(report.rows.len(), outputs.len(), "{report}");
    assert!(outputs.iter().all(|k| report.rows.iter().any(|r| r.key == *k)), "{report}");
    assert!(report.all_pass(), "{report}");
    assert!(report.rows.iter().all(|r| r.tolerance == FULL_MODEL_TOLERANCE));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The backbone sees the valid crops only: whatever the padding crops hold (here NaN) the
/// outputs are those of zero padding, and padding slots get zero features.
#[test]
fn padding_crops_never_reach_the_backbone() {
    let device = flex();
    let model = GroupRec::official(ModelKind::RelationJoint, &device);
    let input = random_input(ModelKind::RelationJoint, 2, 8, &device);
    let reference = joint_outputs(&model, &input);
    let Appearance::Crops(crops) = &input.appearance else { unreachable!() };
    let nan_padding = crops.clone().slice_assign(
        [0..1, 2..8, 0..3, 0..224, 0..224],
        Tensor::<5>::full([1, 6, 3, 224, 224], f32::NAN, &device),
    );
    let poisoned = GroupRecInput { appearance: Appearance::Crops(nan_padding), ..input.clone() };
    assert_eq!(joint_outputs(&model, &poisoned), reference);
    let prepared = model.prepare(&poisoned).unwrap();
    assert_eq!(prepared.backbone_features.dims(), [2, 2048]);
    let features = values(prepared.head_input.features.clone());
    assert!(features[2 * 2048..].iter().all(|&v| v == 0.0));
    assert!(features[..2 * 2048].iter().all(|v| v.is_finite()));
    // The same features fed to the head directly give the same outputs.
    let head_input: RelationHeadInput = prepared.head_input;
    let direct = model.head.predict_joints(&head_input, GumbelNoise::Off).unwrap();
    assert_eq!((values(direct.pred_joints), values(direct.pred_cam_t)), reference);
    // Nobody valid: empty outputs, no backbone run.
    let none = random_input(ModelKind::RelationJoint, 0, 8, &device);
    let p = model.predict_joints(&none, GumbelNoise::Off).unwrap();
    assert_eq!(p.pred_joints.dims()[0], 0);
}

#[test]
fn inputs_that_do_not_fit_the_model_are_errors() {
    let device = flex();
    let joint = GroupRec::official(ModelKind::RelationJoint, &device);
    // HRNet-sized crops into the ResNet model.
    let wrong = random_input(ModelKind::Relation, 1, 2, &device);
    let err = joint.prepare(&wrong).unwrap_err().to_string();
    assert!(err.contains("224"), "{err}");
    // Features into a backbone model, crops into the feature model.
    let features = GroupRecInput {
        appearance: Appearance::Features(Tensor::zeros([1, 2, 2048], &device)),
        ..wrong.clone()
    };
    assert!(joint.prepare(&features).unwrap_err().to_string().contains("crops"));
    let head_only = GroupRec::official(ModelKind::RelationHead, &device);
    assert!(head_only.prepare(&wrong).unwrap_err().to_string().contains("features"));
    let prepared = head_only.prepare(&features).unwrap();
    assert_eq!(prepared.backbone_features.dims(), [1, 2048]);
    // The SMPL call on the joint model is refused.
    let err = joint
        .forward(&random_input(ModelKind::RelationJoint, 1, 8, &device), GumbelNoise::Off, false)
        .unwrap_err();
    assert!(matches!(err, grouprec_model::ConfigError::WrongHeadKind { .. }), "{err}");
}

/// Backbone-only start for end-to-end training (the official trainer's `pretrain_dir`): a
/// torchvision-layout ResNet-50 state dict (bare keys, its `fc.*` classifier included, random
/// weights, written as `torch.save` does) loads into `backbone.*`, the classifier is dropped
/// and reported, and the head keeps its weights.
#[test]
fn imagenet_backbone_checkpoints_load_into_the_backbone_alone() {
    use grouprec_io::torch_save::{Dtype as TorchDtype, Tensor as TorchTensor, TorchFormat, Value};
    let device = flex();
    let dir = grouprec_tests::scratch("full-models", "imagenet");
    let donor = GroupRec::official(ModelKind::RelationJoint, &device);
    let backbone = entries_of(&grouprec_store::export_safetensors(&donor.backbone, "").unwrap());
    let mut sd: Vec<(String, Value)> = backbone
        .iter()
        .map(|(k, d, s, b)| {
            let dtype = if *d == Dtype::I64 { TorchDtype::I64 } else { TorchDtype::F32 };
            (k.clone(), Value::Tensor(TorchTensor { dtype, shape: s.clone(), data: b.clone() }))
        })
        .collect();
    sd.push(("fc.weight".into(), Value::Tensor(TorchTensor::f32(vec![3, 2048], &[0.5; 3 * 2048]))));
    sd.push(("fc.bias".into(), Value::Tensor(TorchTensor::f32(vec![3], &[0.0; 3]))));
    let path = dir.join("resnet50-imagenet.pth");
    grouprec_io::torch_save::save(&path, &Value::OrderedDict(sd), TorchFormat::Zip).unwrap();

    let arch = GroupRec::official(ModelKind::RelationJoint, &device);
    let spec = grouprec_io::CheckpointSpec::new(&path);
    let (back, report) = arch.import_backbone_checkpoint(&spec).unwrap();
    assert_eq!(report.ignored, ["fc.bias", "fc.weight"], "{report}");
    assert!(
        report.to_string().contains("bare state dict")
            && report.to_string().contains("backbone only"),
        "{report}"
    );
    let exported =
        |m: &GroupRec| entries_of(&grouprec_store::export_safetensors(&m.backbone, "").unwrap());
    assert_eq!(exported(&back), backbone, "backbone = the file's");
    let head = |m: &GroupRec| {
        let p = dir.join("head.safetensors");
        m.head.save_safetensors(&p).unwrap();
        entries_of(&std::fs::read(&p).unwrap())
    };
    assert_eq!(head(&back), head(&arch), "the head keeps its weights");
    // Strict for the backbone: a missing backbone tensor is an error with the hint.
    let partial = dir.join("partial.pth");
    let sd: Vec<(String, Value)> = backbone
        .iter()
        .filter(|e| e.0 != "layer4.2.conv3.weight")
        .map(|(k, _, s, b)| {
            (
                k.clone(),
                Value::Tensor(TorchTensor {
                    dtype: if b.len() == 8 && s.is_empty() {
                        TorchDtype::I64
                    } else {
                        TorchDtype::F32
                    },
                    shape: s.clone(),
                    data: b.clone(),
                }),
            )
        })
        .collect();
    grouprec_io::torch_save::save(&partial, &Value::OrderedDict(sd), TorchFormat::Zip).unwrap();
    let err =
        arch.import_backbone_checkpoint(&grouprec_io::CheckpointSpec::new(&partial)).unwrap_err();
    assert!(err.to_string().contains("missing: layer4.2.conv3.weight"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
