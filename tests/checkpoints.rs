//! Checkpoints as people share them: every layout of the interop table, written at test time
//! by `grouprec_io::torch_save` (zip and legacy, fp16) for a tiny head, imports to identical
//! tensors; DataParallel prefixes, named keys and explicit prefixes are reported; a file of
//! another architecture or a partial dict gets a hint. No Python at test time.

use burn::prelude::*;
use burn::tensor::f16;
use grouprec_io::torch_save::{Dtype, Tensor, TorchFormat, Value, save};
use grouprec_io::{CheckpointError, CheckpointSpec};
use grouprec_model::{RelationHead, RelationHeadConfig, WeightsError};
use grouprec_tests::{Entry, entries_of};

fn tiny_config() -> RelationHeadConfig {
    RelationHeadConfig { feature_dim: 24, hidden_dim: 16, appearance_dim: 20, ..Default::default() }
}

/// A tiny head whose weights are all exact in f16 (so an fp16 file imports to the same f32
/// tensors), and its official-key entries.
fn tiny_head(device: &Device, test: &str) -> (RelationHead, Vec<Entry>) {
    let dir = grouprec_tests::scratch("ckpt", &format!("{test}-base"));
    let random = tiny_config().init(device);
    let path = dir.join("random.safetensors");
    random.save_safetensors(&path).unwrap();
    let rounded: Vec<Entry> = entries_of(&std::fs::read(&path).unwrap())
        .into_iter()
        .map(|(k, d, s, b)| {
            let b = b
                .chunks_exact(4)
                .flat_map(|c| {
                    let x = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                    f16::from_f32(x).to_f32().to_le_bytes()
                })
                .collect();
            (k, d, s, b)
        })
        .collect();
    grouprec_tests::write_entries(&path, &rounded);
    let head = tiny_config().init(device).load_safetensors(&path).unwrap();
    (head, rounded)
}

fn state_dict(entries: &[Entry], prefix: &str, half: bool) -> Value {
    Value::OrderedDict(
        entries
            .iter()
            .map(|(k, _, shape, bytes)| {
                let t = if half {
                    let data = bytes
                        .chunks_exact(4)
                        .flat_map(|c| {
                            f16::from_f32(f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                                .to_le_bytes()
                        })
                        .collect();
                    Tensor { dtype: Dtype::F16, shape: shape.clone(), data }
                } else {
                    Tensor { dtype: Dtype::F32, shape: shape.clone(), data: bytes.clone() }
                };
                (format!("{prefix}{k}"), Value::Tensor(t))
            })
            .collect(),
    )
}

fn wrap(key: &str, sd: Value) -> Value {
    Value::Dict(vec![
        (key.into(), sd),
        ("optimizer".into(), Value::Dict(vec![("lr".into(), Value::Float(1e-4))])),
        ("epoch".into(), Value::Int(3)),
    ])
}

#[test]
fn every_layout_of_the_table_imports_to_identical_tensors() {
    let device = grouprec_device::flex();
    let dir = grouprec_tests::scratch("ckpt", "layouts");
    let (reference, entries) = tiny_head(&device, "layouts");
    let arch = tiny_config().init(&device);
    assert_ne!(export(&arch), entries, "a fresh head differs until the import");
    let sd = |prefix: &str, half: bool| state_dict(&entries, prefix, half);
    // (file, object, container, what the report line must say)
    let cases: Vec<(&str, Value, TorchFormat, &str)> = vec![
        (
            "official.pth",
            wrap("model", sd("", false)),
            TorchFormat::Zip,
            "torch zip, state dict under `model`",
        ),
        (
            "legacy.pth",
            wrap("model", sd("", false)),
            TorchFormat::Legacy,
            "torch legacy, state dict under `model`",
        ),
        ("fp16.pth", wrap("model", sd("", true)), TorchFormat::Zip, "F16 tensors converted to f32"),
        ("bare.pth", sd("", false), TorchFormat::Zip, "torch zip, bare state dict"),
        (
            "bare_legacy_fp16.pth",
            sd("", true),
            TorchFormat::Legacy,
            "torch legacy, bare state dict",
        ),
        (
            "lightning.ckpt",
            wrap("state_dict", sd("", false)),
            TorchFormat::Zip,
            "state dict under `state_dict`",
        ),
        (
            "tutorial.pt",
            wrap("model_state_dict", sd("", false)),
            TorchFormat::Zip,
            "state dict under `model_state_dict`",
        ),
        (
            "dataparallel.pth",
            wrap("model", sd("module.", false)),
            TorchFormat::Zip,
            "DataParallel prefix `module.` stripped",
        ),
        (
            "dataparallel_bare.pth",
            sd("module.", false),
            TorchFormat::Legacy,
            "DataParallel prefix `module.` stripped",
        ),
    ];
    for (name, value, format, line) in cases {
        let path = dir.join(name);
        save(&path, &value, format).unwrap();
        let (head, report) = arch.import(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(report.to_string().contains(line), "{name}: {report}");
        assert_eq!(report.applied, entries.len(), "{name}");
        assert_eq!(export(&head), entries, "{name}: imported tensors differ");
    }
    assert_eq!(export(&reference), entries);
}

fn export(head: &RelationHead) -> Vec<Entry> {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = grouprec_tests::scratch("ckpt", &format!("export-{n}"));
    let path = dir.join("h.safetensors");
    head.save_safetensors(&path).unwrap();
    let entries = entries_of(&std::fs::read(&path).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
    entries
}

#[test]
fn named_keys_and_explicit_prefixes() {
    let device = grouprec_device::flex();
    let dir = grouprec_tests::scratch("ckpt", "named");
    let (_, entries) = tiny_head(&device, "named");
    let arch = tiny_config().init(&device);
    let path = dir.join("ema.pth");
    let value = Value::Dict(vec![
        ("model".into(), state_dict(&entries, "", false)),
        ("ema".into(), state_dict(&entries, "net.", false)),
    ]);
    save(&path, &value, TorchFormat::Zip).unwrap();
    let spec = CheckpointSpec {
        key: Some("ema".into()),
        strip_prefix: Some("net.".into()),
        ..CheckpointSpec::new(&path)
    };
    let (head, report) = arch.import_checkpoint(&spec).unwrap();
    let line = report.to_string();
    assert!(line.contains("state dict under `ema` (as asked)"), "{line}");
    assert!(line.contains("prefix `net.` stripped from"), "{line}");
    assert_eq!(export(&head), entries);
    // Without the strip the keys do not fit, and the hint says which prefix to strip.
    let spec = CheckpointSpec { key: Some("ema".into()), ..CheckpointSpec::new(&path) };
    let err = arch.import_checkpoint(&spec).unwrap_err().to_string();
    assert!(err.contains("--strip-prefix net."), "{err}");
}

#[test]
fn wrong_architecture_and_partial_dicts_get_a_hint() {
    let device = grouprec_device::flex();
    let dir = grouprec_tests::scratch("ckpt", "hints");
    let (_, entries) = tiny_head(&device, "hints");
    // The official-width head cannot take the tiny one's weights: same keys, other sizes.
    let path = dir.join("tiny.pth");
    save(&path, &wrap("model", state_dict(&entries, "", false)), TorchFormat::Zip).unwrap();
    let err = RelationHeadConfig::official().init(&device).import(&path).unwrap_err();
    assert!(matches!(err, WeightsError::Checkpoint(CheckpointError::Mismatch { .. })), "{err}");
    assert!(err.to_string().contains("same keys, other sizes"), "{err}");
    // A partial dict (the camera head missing).
    let partial: Vec<Entry> =
        entries.iter().filter(|e| !e.0.starts_with("cam_head.")).cloned().collect();
    let path = dir.join("partial.pth");
    save(&path, &state_dict(&partial, "", false), TorchFormat::Zip).unwrap();
    let err = tiny_config().init(&device).import(&path).unwrap_err().to_string();
    assert!(err.contains("a partial state dict"), "{err}");
    assert!(err.contains("missing: cam_head.0.bias"), "{err}");
    // NaN in a tensor: refused by name before anything is applied.
    let mut poisoned = entries.clone();
    poisoned[0].3[..4].copy_from_slice(&f32::NAN.to_le_bytes());
    let path = dir.join("nan.pth");
    save(&path, &state_dict(&poisoned, "", false), TorchFormat::Zip).unwrap();
    let err = tiny_config().init(&device).import(&path).unwrap_err().to_string();
    assert!(
        err.contains(&format!("tensor `{}` holds 1 non-finite values", poisoned[0].0)),
        "{err}"
    );
}
