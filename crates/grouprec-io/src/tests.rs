//! Every layout of the interop table written by [`torch_save`] and resolved back; the error
//! cases and their hints; NaN refusal; PyTorch itself reading what is written (opt-in).

use std::path::{Path, PathBuf};

use crate::checkpoint::{Location, count_non_finite};
use crate::torch_save::{Dtype, Tensor, TorchFormat, Value, save};
use crate::*;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-io-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A tiny state dict: conv weight, BN with its counter, a linear layer.
fn state_dict(prefix: &str) -> Vec<(String, Value)> {
    // Multiples of 1/64: exact in f16, so the fp16 copies hold the same values.
    let w: Vec<f32> = (0..2 * 3 * 3 * 3).map(|i| (i as f32 - 27.0) / 64.0).collect();
    vec![
        (format!("{prefix}conv.weight"), Value::Tensor(Tensor::f32(vec![2, 3, 3, 3], &w))),
        (format!("{prefix}bn.weight"), Value::Tensor(Tensor::f32(vec![2], &[1.0, 0.5]))),
        (format!("{prefix}bn.running_var"), Value::Tensor(Tensor::f32(vec![2], &[0.9, 1.1]))),
        (format!("{prefix}bn.num_batches_tracked"), Value::Tensor(Tensor::i64(vec![], &[7]))),
        (format!("{prefix}fc.weight"), Value::Tensor(Tensor::f32(vec![4, 2], &[0.25; 8]))),
    ]
}

fn expected_keys() -> Vec<(String, Vec<usize>)> {
    vec![
        ("bn.running_var".into(), vec![2]),
        ("bn.weight".into(), vec![2]),
        ("conv.weight".into(), vec![2, 3, 3, 3]),
        ("fc.weight".into(), vec![4, 2]),
    ]
}

fn counters(k: &str) -> bool {
    k.ends_with("num_batches_tracked")
}

fn check(resolved: &Resolved) -> Result<KeyCheck, CheckpointError> {
    let shapes = expected_keys();
    resolved.check_keys(&Expected { shapes: &shapes, ignorable: &counters, scope: None })
}

fn write(dir: &Path, name: &str, value: &Value, format: TorchFormat) -> PathBuf {
    let path = dir.join(name);
    save(&path, value, format).expect("torch_save");
    path
}

fn to_f16(values: &[(String, Value)]) -> Vec<(String, Value)> {
    values
        .iter()
        .map(|(k, v)| match v {
            Value::Tensor(t) if t.dtype == Dtype::F32 => {
                let data = t
                    .data
                    .chunks_exact(4)
                    .flat_map(|c| {
                        half_bits(f32::from_le_bytes([c[0], c[1], c[2], c[3]])).to_le_bytes()
                    })
                    .collect();
                (
                    k.clone(),
                    Value::Tensor(Tensor { dtype: Dtype::F16, shape: t.shape.clone(), data }),
                )
            }
            other => (k.clone(), other.clone()),
        })
        .collect()
}

/// f32 → f16 bits for the zero and normal, exactly representable values these tests use.
fn half_bits(x: f32) -> u16 {
    if x == 0.0 {
        return 0;
    }
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32 - 127 + 15;
    let mantissa = ((b >> 13) & 0x3ff) as u16;
    sign | ((exp as u16) << 10) | mantissa
}

#[test]
fn every_shared_layout_resolves_to_the_same_state_dict() {
    let dir = scratch("layouts");
    let sd = Value::OrderedDict(state_dict(""));
    let dp = Value::OrderedDict(state_dict("module."));
    let wrap =
        |k: &str, v: Value| Value::Dict(vec![(k.into(), v), ("epoch".into(), Value::Int(3))]);
    let cases: Vec<(&str, Value, TorchFormat, Location, &str)> = vec![
        (
            "trainer.pth",
            Value::Dict(vec![
                ("model".into(), sd.clone()),
                ("optimizer".into(), Value::Dict(vec![])),
            ]),
            TorchFormat::Zip,
            Location::Found("model".into()),
            "torch zip, state dict under `model`",
        ),
        (
            "legacy.pth",
            wrap("model", sd.clone()),
            TorchFormat::Legacy,
            Location::Found("model".into()),
            "torch legacy, state dict under `model`",
        ),
        ("bare.pth", sd.clone(), TorchFormat::Zip, Location::Root, "torch zip, bare state dict"),
        (
            "bare_legacy.pth",
            sd.clone(),
            TorchFormat::Legacy,
            Location::Root,
            "torch legacy, bare state dict",
        ),
        (
            "lightning.ckpt",
            wrap("state_dict", sd.clone()),
            TorchFormat::Zip,
            Location::Found("state_dict".into()),
            "state dict under `state_dict`",
        ),
        (
            "tutorial.pt",
            wrap("model_state_dict", sd.clone()),
            TorchFormat::Zip,
            Location::Found("model_state_dict".into()),
            "state dict under `model_state_dict`",
        ),
        (
            "dp.pth",
            wrap("model", dp),
            TorchFormat::Zip,
            Location::Found("model".into()),
            "DataParallel prefix `module.` stripped from 5 keys",
        ),
        (
            "fp16.pth",
            wrap("model", Value::OrderedDict(to_f16(&state_dict("")))),
            TorchFormat::Zip,
            Location::Found("model".into()),
            "4 F16 tensors converted to f32",
        ),
    ];
    for (name, value, format, location, line) in cases {
        let path = write(&dir, name, &value, format);
        let r = resolve(&CheckpointSpec::new(&path)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(r.location, location, "{name}");
        assert!(r.describe().contains(line), "{name}: {:?} lacks {line:?}", r.describe());
        let keys: Vec<&String> = r.tensors.keys().collect();
        assert_eq!(
            keys,
            ["bn.num_batches_tracked", "bn.running_var", "bn.weight", "conv.weight", "fc.weight"],
            "{name}"
        );
        assert_eq!(r.tensors["conv.weight"].shape, [2, 3, 3, 3], "{name}");
        assert_eq!(r.tensors["bn.num_batches_tracked"].shape, Vec::<usize>::new(), "{name}");
        assert_eq!(r.tensors["bn.num_batches_tracked"].dtype, "I64", "{name}");
        let c = check(&r).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(c.matched, 4, "{name}");
        assert_eq!(c.ignored, ["bn.num_batches_tracked"], "{name}");
        r.check_finite().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn written_tensors_read_back_bit_exactly() {
    let dir = scratch("bits");
    for format in [TorchFormat::Zip, TorchFormat::Legacy] {
        let path = write(&dir, "sd.pth", &Value::OrderedDict(state_dict("")), format);
        let reader = pytorch_reader::PytorchReader::new(&path).expect("pytorch-reader opens it");
        let conv = reader.get("conv.weight").expect("conv.weight").read().expect("data");
        let expected: Vec<u8> =
            (0..54).flat_map(|i| ((i as f32 - 27.0) / 64.0).to_le_bytes()).collect();
        assert_eq!(conv, expected, "{format:?}");
        let counter = reader.get("bn.num_batches_tracked").expect("counter").read().expect("data");
        assert_eq!(counter, 7i64.to_le_bytes(), "{format:?}");
    }
}

#[test]
fn a_named_key_picks_another_dict_and_a_wrong_one_lists_the_keys() {
    let dir = scratch("named");
    let value = Value::Dict(vec![
        ("model".into(), Value::OrderedDict(state_dict(""))),
        ("ema".into(), Value::OrderedDict(state_dict(""))),
        ("epoch".into(), Value::Int(12)),
    ]);
    let path = write(&dir, "ema.pth", &value, TorchFormat::Zip);
    let spec = CheckpointSpec { key: Some("ema".into()), ..CheckpointSpec::new(&path) };
    let r = resolve(&spec).expect("ema");
    assert_eq!(r.location, Location::Named("ema".into()));
    assert_eq!(r.top_level_key(), Some("ema"));

    let spec = CheckpointSpec { key: Some("teacher".into()), ..CheckpointSpec::new(&path) };
    let e = resolve(&spec).expect_err("no such key").to_string();
    assert!(e.contains("no top-level key `teacher`"), "{e}");
    assert!(e.contains("ema (dict of 5 entries with tensors)") && e.contains("epoch (int)"), "{e}");

    let spec = CheckpointSpec { key: Some("epoch".into()), ..CheckpointSpec::new(&path) };
    let e = resolve(&spec).expect_err("not a dict").to_string();
    assert!(e.contains("`epoch` holds a int, not a state dict"), "{e}");
}

#[test]
fn a_file_without_a_state_dict_says_what_it_holds() {
    let dir = scratch("nostate");
    let value = Value::Dict(vec![
        ("weights".into(), Value::OrderedDict(state_dict(""))),
        ("note".into(), Value::Str("hi".into())),
    ]);
    let path = write(&dir, "odd.pth", &value, TorchFormat::Zip);
    let e = resolve(&CheckpointSpec::new(&path)).expect_err("no known key").to_string();
    assert!(e.contains("odd.pth"), "{e}");
    assert!(e.contains("weights (dict of 5 entries with tensors)"), "{e}");
    assert!(e.contains("--key K"), "{e}");
}

#[test]
fn prefixes_are_stripped_and_added_and_the_rules_say_so() {
    let dir = scratch("prefix");
    let path = write(&dir, "net.pth", &Value::OrderedDict(state_dict("net.")), TorchFormat::Zip);
    let spec = CheckpointSpec {
        strip_prefix: Some("net.".into()),
        add_prefix: Some("backbone.".into()),
        ..CheckpointSpec::new(&path)
    };
    let r = resolve(&spec).expect("renamed");
    assert!(r.tensors.contains_key("backbone.conv.weight"));
    assert_eq!(r.tensors["backbone.conv.weight"].file_key, "net.conv.weight");
    assert_eq!(
        r.rename_rules(),
        [("^net\\.".to_owned(), String::new()), ("^".to_owned(), "backbone.".to_owned())]
    );
    assert!(r.describe().contains("prefix `net.` stripped from 5 keys, prefix `backbone.` added"));

    let spec =
        CheckpointSpec { strip_prefix: Some("module.".into()), ..CheckpointSpec::new(&path) };
    let e = resolve(&spec).expect_err("no key has it").to_string();
    assert!(e.contains("strip prefix `module.`: no key starts with it"), "{e}");
}

#[test]
fn stripping_into_a_collision_is_an_error() {
    let dir = scratch("collide");
    let mut sd = state_dict("a.");
    sd.push(("fc.weight".into(), Value::Tensor(Tensor::f32(vec![1], &[0.0]))));
    let path = write(&dir, "c.pth", &Value::OrderedDict(sd), TorchFormat::Zip);
    let spec = CheckpointSpec { strip_prefix: Some("a.".into()), ..CheckpointSpec::new(&path) };
    let e = resolve(&spec).expect_err("collision").to_string();
    assert!(e.contains("two tensors the key `fc.weight`"), "{e}");
}

#[test]
fn mismatch_hints_name_the_cause() {
    let dir = scratch("hints");
    let shapes = expected_keys();
    let expect = |r: &Resolved| {
        r.check_keys(&Expected { shapes: &shapes, ignorable: &counters, scope: None })
            .expect_err("mismatch")
            .to_string()
    };
    // A wrapper prefix that is not `module.` (not every key has it → not automatic).
    let mut sd = state_dict("net.");
    sd.push(("extra.scale".into(), Value::Tensor(Tensor::f32(vec![1], &[1.0]))));
    let path = write(&dir, "net.pth", &Value::OrderedDict(sd), TorchFormat::Zip);
    let e = expect(&resolve(&CheckpointSpec::new(&path)).expect("resolve"));
    assert!(e.contains("4 of its 4 keys missing, 5 unexpected"), "{e}");
    assert!(e.contains("--strip-prefix net."), "{e}");
    assert!(e.contains("conv.weight (closest in the file: net.conv.weight)"), "{e}");
    assert!(e.contains("net.bn.running_var (closest in the model: bn.running_var)"), "{e}");

    // The model's keys under a sub-module the file lacks.
    let prefixed: Vec<(String, Vec<usize>)> =
        shapes.iter().map(|(k, s)| (format!("backbone.{k}"), s.clone())).collect();
    let path = write(&dir, "bare.pth", &Value::OrderedDict(state_dict("")), TorchFormat::Zip);
    let r = resolve(&CheckpointSpec::new(&path)).expect("resolve");
    let e = r
        .check_keys(&Expected { shapes: &prefixed, ignorable: &counters, scope: None })
        .expect_err("prefix")
        .to_string();
    assert!(e.contains("--add-prefix backbone."), "{e}");

    // A partial dict: the file lacks the linear layer.
    let sd: Vec<(String, Value)> =
        state_dict("").into_iter().filter(|(k, _)| !k.starts_with("fc.")).collect();
    let path = write(&dir, "partial.pth", &Value::OrderedDict(sd), TorchFormat::Zip);
    let e = expect(&resolve(&CheckpointSpec::new(&path)).expect("resolve"));
    assert!(e.contains("only part of the model (3 of its 4 keys)"), "{e}");
    assert!(e.contains("missing: fc.weight"), "{e}");

    // Another size: same keys, the linear layer wider.
    let sd: Vec<(String, Value)> = state_dict("")
        .into_iter()
        .map(|(k, v)| {
            if k == "fc.weight" {
                (k, Value::Tensor(Tensor::f32(vec![8, 2], &[0.0; 16])))
            } else {
                (k, v)
            }
        })
        .collect();
    let path = write(&dir, "wide.pth", &Value::OrderedDict(sd), TorchFormat::Zip);
    let e = expect(&resolve(&CheckpointSpec::new(&path)).expect("resolve"));
    assert!(e.contains("same keys, other sizes"), "{e}");
    assert!(e.contains("fc.weight: model [4, 2], file [8, 2]"), "{e}");

    // Extra keys and other shapes, nothing missing: another kind of the model.
    let mut sd = state_dict("");
    sd.push(("shape_head.weight".into(), Value::Tensor(Tensor::f32(vec![1], &[0.0]))));
    sd[4] = ("fc.weight".into(), Value::Tensor(Tensor::f32(vec![8, 2], &[0.0; 16])));
    let path = write(&dir, "kind.pth", &Value::OrderedDict(sd), TorchFormat::Zip);
    let e = expect(&resolve(&CheckpointSpec::new(&path)).expect("resolve"));
    assert!(e.contains("the file has 1 keys the model lacks and 1 keys of other shapes"), "{e}");

    // Another architecture: nothing in common.
    let other = vec![
        ("layer4.0.conv1.weight".to_owned(), Value::Tensor(Tensor::f32(vec![1], &[0.0]))),
        ("stem.weight".to_owned(), Value::Tensor(Tensor::f32(vec![1], &[0.0]))),
        ("head.bias".to_owned(), Value::Tensor(Tensor::f32(vec![1], &[0.0]))),
    ];
    let path = write(&dir, "other.pth", &Value::OrderedDict(other), TorchFormat::Zip);
    let e = expect(&resolve(&CheckpointSpec::new(&path)).expect("resolve"));
    assert!(e.contains("only 0 of the model's 4 keys"), "{e}");
}

#[test]
fn scope_skips_keys_outside_it() {
    let dir = scratch("scope");
    let mut sd = state_dict("backbone.");
    sd.push(("head.fc.weight".into(), Value::Tensor(Tensor::f32(vec![1], &[0.0]))));
    let path = write(&dir, "full.pth", &Value::OrderedDict(sd), TorchFormat::Zip);
    let r = resolve(&CheckpointSpec::new(&path)).expect("resolve");
    let shapes: Vec<(String, Vec<usize>)> =
        expected_keys().into_iter().map(|(k, s)| (format!("backbone.{k}"), s)).collect();
    let c = r
        .check_keys(&Expected { shapes: &shapes, ignorable: &counters, scope: Some("backbone.") })
        .expect("backbone keys all there");
    assert_eq!((c.matched, c.outside_scope), (4, 1));
}

#[test]
fn non_finite_tensors_are_refused_by_name() {
    let dir = scratch("nan");
    let mut sd = state_dict("");
    sd[4] = (
        "fc.weight".into(),
        Value::Tensor(Tensor::f32(
            vec![4, 2],
            &[0.0, f32::NAN, 1.0, f32::INFINITY, 0.0, 0.0, 0.0, 0.0],
        )),
    );
    let path = write(
        &dir,
        "nan.pth",
        &Value::Dict(vec![("model".into(), Value::OrderedDict(sd.clone()))]),
        TorchFormat::Zip,
    );
    let e = resolve(&CheckpointSpec::new(&path)).expect("resolve").check_finite().expect_err("NaN");
    assert!(e.to_string().contains("tensor `fc.weight` holds 2 non-finite values"), "{e}");
    // Half precision: 0x7c00 is +inf, 0x7e00 a NaN, 0x3c00 is 1.0.
    assert_eq!(count_non_finite("F16", &[0x00, 0x7c, 0x00, 0x7e, 0x00, 0x3c]), 2);
    assert_eq!(count_non_finite("BF16", &[0x80, 0x7f, 0x80, 0x3f]), 1);
    assert_eq!(count_non_finite("I64", &[0xff; 8]), 0);
    // The same through safetensors.
    let nan = f32::NAN.to_le_bytes();
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![1], &nan).expect("view");
    let bytes = safetensors::serialize([("w".to_owned(), view)], None).expect("serialize");
    let st = dir.join("nan.safetensors");
    std::fs::write(&st, bytes).expect("write");
    let e = resolve(&CheckpointSpec::new(&st)).expect("resolve").check_finite().expect_err("NaN");
    assert!(e.to_string().contains("tensor `w` holds 1 non-finite values"), "{e}");
}

#[test]
fn safetensors_headers_are_checked_against_the_file() {
    let dir = scratch("st");
    let data = [0u8; 8];
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &data)
        .expect("view");
    let bytes = safetensors::serialize([("module.w".to_owned(), view)], None).expect("serialize");
    let good = dir.join("w.safetensors");
    std::fs::write(&good, &bytes).expect("write");
    let r = resolve(&CheckpointSpec::new(&good)).expect("resolve");
    assert_eq!(r.container, Container::Safetensors);
    assert_eq!(r.tensors["w"].shape, [2], "module. stripped from safetensors too");

    let truncated = dir.join("t.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() - 4]).expect("write");
    let e = resolve(&CheckpointSpec::new(&truncated)).expect_err("truncated").to_string();
    assert!(e.contains("t.safetensors") && e.contains("offsets 0..8"), "{e}");

    let spec = CheckpointSpec { key: Some("model".into()), ..CheckpointSpec::new(&good) };
    assert!(resolve(&spec).expect_err("key").to_string().contains("has no dictionaries"));
}

#[test]
fn files_that_are_not_checkpoints_are_named_with_the_reason() {
    let dir = scratch("bad");
    let empty = dir.join("empty.pth");
    std::fs::write(&empty, b"").expect("write");
    assert!(
        resolve(&CheckpointSpec::new(&empty))
            .expect_err("empty")
            .to_string()
            .ends_with("empty.pth: empty file")
    );
    let e = resolve(&CheckpointSpec::new(&dir)).expect_err("dir").to_string();
    assert!(e.contains("is a directory"), "{e}");
    let text = dir.join("notes.pth");
    std::fs::write(&text, b"these are not weights").expect("write");
    let e = resolve(&CheckpointSpec::new(&text)).expect_err("text").to_string();
    assert!(
        e.contains("notes.pth: neither a safetensors file nor a readable torch.save file"),
        "{e}"
    );
    let missing = dir.join("missing.pth");
    assert!(
        resolve(&CheckpointSpec::new(&missing))
            .expect_err("missing")
            .to_string()
            .contains("missing.pth")
    );
    // A zip truncated in the middle.
    let full = crate::torch_save::to_bytes(&Value::OrderedDict(state_dict("")), TorchFormat::Zip)
        .expect("bytes");
    let cut = dir.join("cut.pth");
    std::fs::write(&cut, &full[..full.len() / 2]).expect("write");
    assert!(resolve(&CheckpointSpec::new(&cut)).is_err());
}

#[test]
fn the_spec_is_what_a_config_table_deserialises_into() {
    let spec: CheckpointSpec =
        toml::from_str("path = \"w.pth\"\nkey = \"ema\"\nadd_prefix = \"backbone.\"")
            .expect("toml");
    assert_eq!(spec.path, PathBuf::from("w.pth"));
    assert_eq!(spec.key.as_deref(), Some("ema"));
    assert_eq!(spec.strip_prefix, None);
    assert_eq!(spec.add_prefix.as_deref(), Some("backbone."));
    let e =
        toml::from_str::<CheckpointSpec>("path = \"w.pth\"\nprefix = \"x\"").expect_err("unknown");
    assert!(e.to_string().contains("unknown field `prefix`"), "{e}");
}

#[test]
fn atomic_writes_leave_no_temporary_and_keep_the_old_file_on_failure() {
    let dir = scratch("atomic");
    let path = dir.join("out.bin");
    write_atomic(&path, b"first").expect("write");
    write_atomic(&path, b"second").expect("overwrite");
    assert_eq!(std::fs::read(&path).expect("read"), b"second");
    assert_eq!(std::fs::read_dir(&dir).expect("list").count(), 1, "no temporary left");
    let e = write_atomic_with(&path, |_| Err(std::io::Error::other("disk on fire")))
        .expect_err("fails");
    assert!(e.to_string().contains("out.bin") && e.to_string().contains("disk on fire"), "{e}");
    assert_eq!(std::fs::read(&path).expect("read"), b"second", "previous file intact");
    assert_eq!(std::fs::read_dir(&dir).expect("list").count(), 1, "temporary removed");
    let e = write_atomic(&dir.join("no/such/dir/x"), b"x").expect_err("no dir").to_string();
    assert!(e.contains("no/such/dir/x"), "{e}");
}

/// PyTorch itself loads what [`torch_save`] writes (`weights_only=True`, both containers) with
/// the same values. Opt-in: runs only where `python3 -c "import torch"` works.
#[test]
fn pytorch_loads_what_is_written() {
    let has_torch = std::process::Command::new("python3")
        .args(["-c", "import torch"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_torch {
        eprintln!("skipped: python3 with torch not available");
        return;
    }
    let dir = scratch("torch");
    let value = Value::Dict(vec![
        ("model".into(), Value::OrderedDict(to_f16(&state_dict("")))),
        ("epoch".into(), Value::Int(3)),
        ("lr".into(), Value::Float(0.5)),
        ("name".into(), Value::Str("x".into())),
        ("flag".into(), Value::Bool(true)),
        ("nothing".into(), Value::None),
    ]);
    for format in [TorchFormat::Zip, TorchFormat::Legacy] {
        let path = write(&dir, "w.pth", &value, format);
        let script = "import sys, torch\n\
            ck = torch.load(sys.argv[1], weights_only=True)\n\
            sd = ck['model']\n\
            assert type(sd).__name__ == 'OrderedDict', type(sd)\n\
            w = sd['conv.weight']\n\
            assert w.dtype == torch.float16 and tuple(w.shape) == (2, 3, 3, 3)\n\
            ref = ((torch.arange(54, dtype=torch.float32) - 27) / 64).half().reshape(2, 3, 3, 3)\n\
            assert torch.equal(w, ref), (w - ref).abs().max()\n\
            assert w.stride() == (27, 9, 3, 1)\n\
            assert sd['bn.num_batches_tracked'].item() == 7 and sd['bn.num_batches_tracked'].dtype == torch.int64\n\
            assert ck['epoch'] == 3 and ck['lr'] == 0.5 and ck['name'] == 'x' and ck['flag'] is True and ck['nothing'] is None\n\
            print('ok')";
        let out = std::process::Command::new("python3")
            .args(["-c", script])
            .arg(&path)
            .output()
            .expect("run python3");
        assert!(out.status.success(), "{format:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

/// What CPython's pickler (protocol 2, `fast = True`) writes for the object `torch.save` pickles
/// here: `{'model': OrderedDict([('conv.weight', <f32 (2, 3)>), ('bn.num_batches_tracked',
/// <i64 ()>), ('fc.bias', <f32 (2,)>)]), 'epoch': 3, 'lr': 0.5, 'name': 'x', 'flag': True,
/// 'nothing': None}`, each tensor reduced to `torch._utils._rebuild_tensor_v2` and each storage a
/// persistent id, as `torch.save` does (stand-in `torch` modules, so no PyTorch was needed).
#[test]
fn the_pickles_are_what_cpython_writes() {
    let sd = vec![
        ("conv.weight".to_owned(), Value::Tensor(Tensor::f32(vec![2, 3], &[0.5; 6]))),
        ("bn.num_batches_tracked".to_owned(), Value::Tensor(Tensor::i64(vec![], &[7]))),
        ("fc.bias".to_owned(), Value::Tensor(Tensor::f32(vec![2], &[1.0, 2.0]))),
    ];
    let value = Value::Dict(vec![
        ("model".into(), Value::OrderedDict(sd)),
        ("epoch".into(), Value::Int(3)),
        ("lr".into(), Value::Float(0.5)),
        ("name".into(), Value::Str("x".into())),
        ("flag".into(), Value::Bool(true)),
        ("nothing".into(), Value::None),
    ]);
    let hex = |lines: &[&str]| -> Vec<u8> {
        let text = lines.concat();
        (0..text.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&text[i..i + 2], 16).expect("hex"))
            .collect()
    };
    let (zip_object, storages) =
        crate::torch_save::object_pickle(&value, TorchFormat::Zip).expect("pickles");
    assert_eq!(zip_object, hex(ZIP_OBJECT));
    assert_eq!(storages.len(), 3);
    let legacy = crate::torch_save::to_bytes(&value, TorchFormat::Legacy).expect("legacy");
    let mut expected = hex(LEGACY_HEADER);
    expected.extend(hex(LEGACY_OBJECT));
    expected.extend(hex(LEGACY_KEYS));
    for t in &storages {
        expected.extend((t.data.len() / t.dtype.size()).to_le_bytes());
        expected.extend(&t.data);
    }
    assert_eq!(legacy, expected);
}

const ZIP_OBJECT: &[&str] = &[
    "80027d2858050000006d6f64656c63636f6c6c656374696f6e730a4f726465726564446963740a295228580b0000",
    "00636f6e762e77656967687463746f7263682e5f7574696c730a5f72656275696c645f74656e736f725f76320a28",
    "28580700000073746f7261676563746f7263680a466c6f617453746f726167650a58010000003058030000006370",
    "754b0674514b004b024b03864b034b01868963636f6c6c656374696f6e730a4f726465726564446963740a295274",
    "525816000000626e2e6e756d5f626174636865735f747261636b656463746f7263682e5f7574696c730a5f726562",
    "75696c645f74656e736f725f76320a2828580700000073746f7261676563746f7263680a4c6f6e6753746f726167",
    "650a58010000003158030000006370754b0174514b0029298963636f6c6c656374696f6e730a4f72646572656444",
    "6963740a29527452580700000066632e6269617363746f7263682e5f7574696c730a5f72656275696c645f74656e",
    "736f725f76320a2828580700000073746f7261676563746f7263680a466c6f617453746f726167650a5801000000",
    "3258030000006370754b0274514b004b02854b01858963636f6c6c656374696f6e730a4f72646572656444696374",
    "0a2952745275580500000065706f63684b0358020000006c72473fe000000000000058040000006e616d65580100",
    "0000785804000000666c61678858070000006e6f7468696e674e752e",
];
const LEGACY_OBJECT: &[&str] = &[
    "80027d2858050000006d6f64656c63636f6c6c656374696f6e730a4f726465726564446963740a295228580b0000",
    "00636f6e762e77656967687463746f7263682e5f7574696c730a5f72656275696c645f74656e736f725f76320a28",
    "28580700000073746f7261676563746f7263680a466c6f617453746f726167650a58010000003058030000006370",
    "754b064e74514b004b024b03864b034b01868963636f6c6c656374696f6e730a4f726465726564446963740a2952",
    "74525816000000626e2e6e756d5f626174636865735f747261636b656463746f7263682e5f7574696c730a5f7265",
    "6275696c645f74656e736f725f76320a2828580700000073746f7261676563746f7263680a4c6f6e6753746f7261",
    "67650a58010000003158030000006370754b014e74514b0029298963636f6c6c656374696f6e730a4f7264657265",
    "64446963740a29527452580700000066632e6269617363746f7263682e5f7574696c730a5f72656275696c645f74",
    "656e736f725f76320a2828580700000073746f7261676563746f7263680a466c6f617453746f726167650a580100",
    "00003258030000006370754b024e74514b004b02854b01858963636f6c6c656374696f6e730a4f72646572656444",
    "6963740a2952745275580500000065706f63684b0358020000006c72473fe000000000000058040000006e616d65",
    "5801000000785804000000666c61678858070000006e6f7468696e674e752e",
];
/// Magic number, protocol version, `sys_info`.
const LEGACY_HEADER: &[&str] = &[
    "80028a0a6cfc9c46f9206aa850192e80024de9032e80027d28581000000070726f746f636f6c5f76657273696f6e",
    "4de903580d0000006c6974746c655f656e6469616e88580a000000747970655f73697a65737d2858050000007368",
    "6f72744b025803000000696e744b0458040000006c6f6e674b0475752e",
];
/// `['0', '1', '2']`.
const LEGACY_KEYS: &[&str] = &["80025d28580100000030580100000031580100000032652e"];
