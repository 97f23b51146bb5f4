//! The image backbones: official key layout, parameter counts, golden features on formula
//! weights, strict weight import, output shapes.

use std::collections::BTreeMap;
use std::time::Instant;

use burn::module::Module;
use burn::prelude::*;
use grouprec_backbone::{Hrnet, HrnetConfig, OFFICIAL_PREFIX, Resnet, ResnetConfig};
use grouprec_parity::formula::{ManifestEntry, formula_state_dict, formula_values, read_manifest};
use grouprec_parity::{Golden, ParityRow};
use grouprec_store::{
    KeyMismatch, WeightSource, WeightsError, load_weights, state_dict_shapes,
    trainable_parameter_count,
};
use grouprec_tests::{assert_keys_match_manifest, devices, fixture};

const HRNET_MANIFEST: &str = "relation_hrnet_w48_keys.json";
const RESNET_MANIFEST: &str = "relation_joint_resnet50_keys.json";

/// The manifest's `backbone.*` entries.
fn backbone_entries(manifest: &str) -> Vec<ManifestEntry> {
    read_manifest(&fixture(manifest))
        .unwrap()
        .into_iter()
        .filter(|e| e.key.starts_with(OFFICIAL_PREFIX))
        .collect()
}

fn flex() -> Device {
    grouprec_device::flex()
}

/// Asserts that the model's official keys and PyTorch shapes are exactly the manifest's
/// float entries, and that every other manifest entry is a BatchNorm counter.
fn assert_keys_match<M: Module>(model: &M, manifest: &str) {
    let ours: BTreeMap<String, Vec<usize>> =
        state_dict_shapes(model, OFFICIAL_PREFIX).into_iter().collect();
    assert_keys_match_manifest(&ours, &backbone_entries(manifest), manifest);
}

#[test]
fn hrnet_w48_paths_are_the_official_keys() {
    let model = HrnetConfig::w48().init(&flex());
    assert_keys_match(&model, HRNET_MANIFEST);
    // The `None` slots keep their indices (no contiguous renumbering).
    let keys: Vec<String> =
        state_dict_shapes(&model, OFFICIAL_PREFIX).into_iter().map(|(k, _)| k).collect();
    for key in [
        "backbone.transition2.2.0.0.weight",
        "backbone.transition3.3.0.1.running_var",
        "backbone.stage3.0.fuse_layers.2.0.1.0.weight",
        "backbone.stage4.2.fuse_layers.0.3.1.weight",
        "backbone.layer1.0.downsample.0.weight",
        "backbone.incre_modules.0.0.conv1.weight",
        "backbone.final_layer.1.running_var",
    ] {
        assert!(keys.iter().any(|k| k == key), "{key} missing");
    }
}

#[test]
fn resnet50_paths_are_the_official_keys() {
    let model = ResnetConfig::resnet50_relation_joint().init(&flex());
    assert_keys_match(&model, RESNET_MANIFEST);
}

#[test]
fn parameter_counts_match_the_spec() {
    let device = flex();
    assert_eq!(trainable_parameter_count(&HrnetConfig::w48().init(&device)), 75_420_864);
    assert_eq!(trainable_parameter_count(&ResnetConfig::resnet50().init(&device)), 23_508_032);
    // torchvision's counts minus the fc (512·1000 + 1000, 2048·1000 + 1000).
    assert_eq!(trainable_parameter_count(&ResnetConfig::resnet18().init(&device)), 11_176_512);
    assert_eq!(trainable_parameter_count(&ResnetConfig::resnet34().init(&device)), 21_284_672);
    assert_eq!(trainable_parameter_count(&ResnetConfig::resnet101().init(&device)), 42_500_160);
}

/// The golden's valid crops, `[n_valid, 3, h, w]`, in (B, N) row-major order.
fn valid_crops(golden: &Golden, device: &Device) -> Tensor<4> {
    let img = golden.get("input.img").unwrap();
    let valid = golden.get("input.valid").unwrap();
    let [_, _, c, h, w]: [usize; 5] = img.shape.clone().try_into().unwrap();
    let crop = c * h * w;
    let data: Vec<f32> = valid
        .data
        .iter()
        .enumerate()
        .filter(|(_, v)| **v > 0.5)
        .flat_map(|(slot, _)| img.data[slot * crop..(slot + 1) * crop].iter().copied())
        .collect();
    let n = data.len() / crop;
    Tensor::<1>::from_floats(data.as_slice(), device).reshape([n, c, h, w])
}

fn formula_source(manifest: &str) -> WeightSource {
    WeightSource::SafetensorsBytes(formula_state_dict(&backbone_entries(manifest)).unwrap())
}

fn check_golden(
    stem: &str,
    device_name: &str,
    crops: Tensor<4>,
    forward: impl Fn(Tensor<4>) -> Tensor<2>,
) {
    let golden = Golden::open(&fixture(&format!("{stem}.safetensors"))).unwrap();
    let n = crops.dims()[0];
    let start = Instant::now();
    let features = forward(crops);
    let reference = golden.get("zero.backbone_features").unwrap();
    let row = ParityRow::compare(stem, "zero.backbone_features", features, reference, 1e-3);
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{stem} on {device_name}: rel. L2 {:.3e}, {n} crops in {secs:.2} s ({:.2} crops/s)",
        row.error,
        n as f64 / secs
    );
    assert!(row.pass(), "{device_name}: {row:?}");
}

/// Flex only: the same forward takes ~55 s on ndarray here (vs ~10 s on flex), and
/// `parity::every_known_golden_passes_on_each_cpu_backend` already runs this golden on both.
#[test]
fn hrnet_w48_features_match_the_golden() {
    let stem = "relation_hrnet_w48_golden";
    let golden = Golden::open(&fixture(&format!("{stem}.safetensors"))).unwrap();
    let device = flex();
    let mut model = HrnetConfig::w48().init(&device);
    let report = load_weights(&mut model, formula_source(HRNET_MANIFEST), OFFICIAL_PREFIX).unwrap();
    assert_eq!(report.outside_prefix, 0);
    assert!(report.ignored > 0, "num_batches_tracked counters are present and ignored");
    check_golden(stem, "flex", valid_crops(&golden, &device), |x| model.forward(x));
}

#[test]
fn resnet50_features_match_the_golden() {
    let stem = "relation_joint_resnet50_golden";
    let golden = Golden::open(&fixture(&format!("{stem}.safetensors"))).unwrap();
    // Import from a full-model dict: the head's keys lie outside the prefix and are ignored.
    let all = read_manifest(&fixture(RESNET_MANIFEST)).unwrap();
    let bytes = formula_state_dict(&all).unwrap();
    for (name, device) in devices() {
        let mut model = ResnetConfig::resnet50_relation_joint().init(&device);
        let source = WeightSource::SafetensorsBytes(bytes.clone());
        let report = load_weights(&mut model, source, OFFICIAL_PREFIX).unwrap();
        assert_eq!(
            report.outside_prefix,
            all.iter().filter(|e| !e.key.starts_with("backbone.")).count()
        );
        check_golden(stem, name.as_str(), valid_crops(&golden, &device), |x| model.forward(x));
    }
}

#[test]
fn imported_values_are_the_formula_in_burn_layout() {
    let device = flex();
    let mut model = ResnetConfig::resnet50_relation_joint().init(&device);
    load_weights(&mut model, formula_source(RESNET_MANIFEST), OFFICIAL_PREFIX).unwrap();
    let values = |t: Tensor<1>| -> Vec<f32> { t.into_data().iter::<f32>().collect() };
    let conv: Vec<f32> = model.conv1.weight.val().into_data().iter::<f32>().collect();
    assert_eq!(conv, formula_values("backbone.conv1.weight", &[64, 3, 7, 7]));
    assert_eq!(values(model.bn1.gamma.val()), formula_values("backbone.bn1.weight", &[64]));
    assert_eq!(values(model.bn1.beta.val()), formula_values("backbone.bn1.bias", &[64]));
    assert_eq!(
        values(model.bn1.running_var.value()),
        formula_values("backbone.bn1.running_var", &[64])
    );
}

/// A backbone-only dict of ResNet-18 (cheap) in the official layout, counters included.
fn resnet18_entries() -> Vec<ManifestEntry> {
    let model = ResnetConfig::resnet18().init(&flex());
    let mut entries = Vec::new();
    for (key, shape) in state_dict_shapes(&model, OFFICIAL_PREFIX) {
        if let Some(bn) = key.strip_suffix("running_var") {
            entries.push(ManifestEntry {
                key: format!("{bn}num_batches_tracked"),
                shape: vec![],
                dtype: "int64".into(),
            });
        }
        entries.push(ManifestEntry { key, shape, dtype: "float32".into() });
    }
    entries
}

fn import_resnet18(entries: &[ManifestEntry], prefix: &str) -> Result<usize, WeightsError> {
    let mut model = ResnetConfig::resnet18().init(&flex());
    let bytes = formula_state_dict(entries).unwrap();
    load_weights(&mut model, WeightSource::SafetensorsBytes(bytes), prefix).map(|r| r.applied)
}

fn mismatch(result: Result<usize, WeightsError>) -> KeyMismatch {
    match result {
        Err(WeightsError::Mismatch(m)) => *m,
        other => panic!("expected a key mismatch, got {other:?}"),
    }
}

#[test]
fn import_is_strict_and_names_keys() {
    let entries = resnet18_entries();
    let float_count = entries.iter().filter(|e| e.dtype == "float32").count();
    assert_eq!(import_resnet18(&entries, OFFICIAL_PREFIX).unwrap(), float_count);

    // Missing key.
    let key = "backbone.layer1.0.bn1.running_var";
    let fewer: Vec<_> = entries.iter().filter(|e| e.key != key).cloned().collect();
    let m = mismatch(import_resnet18(&fewer, OFFICIAL_PREFIX));
    assert_eq!(m.missing, vec![key.to_owned()]);
    assert!(m.wrong_shape.is_empty() && m.unexpected.is_empty(), "{m}");
    let m = mismatch(import_resnet18(
        &entries.iter().filter(|e| e.key != "backbone.bn1.weight").cloned().collect::<Vec<_>>(),
        OFFICIAL_PREFIX,
    ));
    assert_eq!(m.missing, vec!["backbone.bn1.weight".to_owned()], "BN names are official");

    // Wrong shape.
    let mut bad = entries.clone();
    let conv = bad.iter_mut().find(|e| e.key == "backbone.conv1.weight").unwrap();
    conv.shape = vec![64, 3, 3, 3];
    let m = mismatch(import_resnet18(&bad, OFFICIAL_PREFIX));
    assert_eq!(m.wrong_shape.len(), 1, "{m}");
    assert_eq!(m.wrong_shape[0].key, "backbone.conv1.weight");
    assert_eq!(m.wrong_shape[0].expected, vec![64, 3, 7, 7]);
    assert_eq!(m.wrong_shape[0].found, vec![64, 3, 3, 3]);

    // Extra key inside the prefix.
    let mut extra = entries.clone();
    extra.push(ManifestEntry {
        key: "backbone.layer1.0.extra.weight".into(),
        shape: vec![4],
        dtype: "float32".into(),
    });
    let m = mismatch(import_resnet18(&extra, OFFICIAL_PREFIX));
    assert_eq!(m.unexpected, vec!["backbone.layer1.0.extra.weight".to_owned()]);
    let err = WeightsError::Mismatch(Box::new(m)).to_string();
    assert!(err.contains("backbone.layer1.0.extra.weight"), "{err}");

    // Outside the prefix: ignored with a prefix, an error without one.
    let mut head = entries.clone();
    head.push(ManifestEntry {
        key: "head.weight".into(),
        shape: vec![2, 3],
        dtype: "float32".into(),
    });
    assert_eq!(import_resnet18(&head, OFFICIAL_PREFIX).unwrap(), float_count);
    let stripped: Vec<_> = head
        .iter()
        .map(|e| ManifestEntry {
            key: e.key.trim_start_matches(OFFICIAL_PREFIX).to_owned(),
            ..e.clone()
        })
        .collect();
    let m = mismatch(import_resnet18(&stripped, ""));
    assert_eq!(m.unexpected, vec!["head.weight".to_owned()]);
    let without_head: Vec<_> = stripped.into_iter().filter(|e| e.key != "head.weight").collect();
    assert_eq!(import_resnet18(&without_head, "").unwrap(), float_count);
}

#[test]
fn pytorch_checkpoints_are_read_through_the_same_path() {
    // The official trainer's checkpoint format (`{'model': …}`), found by the resolver; it
    // holds a head only, so every backbone key is reported missing before any data is read,
    // nothing is unexpected (the head's keys lie outside `backbone.`), and the hint says so.
    let mut model = ResnetConfig::resnet18().init(&flex());
    let spec = grouprec_io::CheckpointSpec::new(fixture("relation_head_checkpoint.pkl"));
    let source = WeightSource::resolve(&spec).unwrap();
    match load_weights(&mut model, source, OFFICIAL_PREFIX) {
        Err(WeightsError::Checkpoint(grouprec_io::CheckpointError::Mismatch {
            mismatch, ..
        })) => {
            assert!(mismatch.missing.contains(&"backbone.conv1.weight".to_owned()), "{mismatch}");
            assert!(mismatch.unexpected.is_empty() && mismatch.wrong_shape.is_empty());
            let cause = mismatch.cause.as_deref().unwrap_or_default();
            assert!(cause.contains("only part of the model (0 of its"), "{cause}");
        }
        other => panic!("expected a key mismatch, got {other:?}"),
    }
}

#[test]
fn output_shapes() {
    for (name, device) in devices() {
        let hrnet: Hrnet = HrnetConfig::w48().init(&device);
        let x = Tensor::<4>::zeros([1, 3, 256, 192], &device);
        assert_eq!(hrnet.forward(x).dims(), [1, 2048], "{name}");
        let joint: Resnet = ResnetConfig::resnet50_relation_joint().init(&device);
        let x = Tensor::<4>::zeros([2, 3, 224, 224], &device);
        assert_eq!(joint.forward(x).dims(), [2, 2048], "{name}");
        let global = ResnetConfig::resnet50().init(&device);
        let x = Tensor::<4>::zeros([1, 3, 256, 192], &device);
        assert_eq!(global.forward(x).dims(), [1, 2048], "{name}");
        let small = ResnetConfig::resnet18().init(&device);
        let x = Tensor::<4>::zeros([1, 3, 224, 224], &device);
        assert_eq!(small.forward(x).dims(), [1, 512], "{name}");
    }
}
