//! The bad-input matrix: every command that reads files from users (`train`, `eval`, `infer`,
//! `annotate`,
//! `weights convert`, `weights inspect`, `smpl convert`, `data stats`) against a missing file, an empty file, a
//! truncated file, a directory where a file belongs, a file of the wrong kind, NaN / inf inside
//! tensors, weights of another architecture, an output that cannot be written (a path under a
//! regular file, a file-size limit standing in for a full disk), and an interrupted checkpoint
//! write. Each must exit non-zero with exactly one `error:` line naming what is wrong, never
//! panic, and leave nothing half-written.
//!
//! The tests run the real binary (`CARGO_BIN_EXE_grouprec`), so they see what a user sees.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_grouprec");

fn fixture(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference");
    grouprec_parity::reference_file(&dir, name).unwrap()
}

/// A fresh scratch directory for one test.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-bad-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN).args(args).current_dir(dir).output().expect("run grouprec")
}

/// Runs `sh -c` with the binary as `$0`... under a file-size limit of `blocks` × 512 bytes:
/// SIGXFSZ is ignored, so a write past the limit fails with EFBIG as it would on a full disk.
fn run_limited(dir: &Path, blocks: u32, args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""))
        .arg(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run grouprec under ulimit")
}

/// Exit code non-zero (and not a panic's 101), no panic message, exactly one `error:` line —
/// the last line of stderr — containing every `needle`. Returns that line.
#[track_caller]
fn assert_fails(out: &Output, needles: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code();
    assert!(code.is_some_and(|c| c != 0 && c != 101), "exit {code:?}; stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "panic:\n{stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "one error line expected:\n{stderr}");
    let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or_default();
    assert_eq!(last, errors[0], "the error line is not the last line:\n{stderr}");
    for needle in needles {
        assert!(errors[0].contains(needle), "{needle:?} not in {:?}", errors[0]);
    }
    errors[0].to_owned()
}

/// Every file under `dir`, relative, sorted (what a failed command left behind).
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            out.push(p.strip_prefix(dir).unwrap().display().to_string());
        }
    }
    out.sort();
    out
}

/// The shared bad files of the matrix, written into `dir`: `empty.*`, `adir/`, `afile`
/// (a regular file, so `afile/...` cannot be created), `picture.png` under wrong names.
fn bad_files(dir: &Path) {
    for name in ["empty.toml", "empty.pkl", "empty.npz", "empty.safetensors", "empty.json"] {
        std::fs::write(dir.join(name), b"").unwrap();
    }
    std::fs::create_dir_all(dir.join("adir")).unwrap();
    std::fs::create_dir_all(dir.join("adir.pkl")).unwrap();
    std::fs::write(dir.join("afile"), b"a regular file").unwrap();
    let png = std::fs::read(fixture("images/gray16.png")).unwrap();
    for name in
        ["picture.toml", "picture.safetensors", "picture.npz", "picture.pkl", "picture.json"]
    {
        std::fs::write(dir.join(name), &png).unwrap();
    }
}

/// The first `n` bytes of `src`, as `dst`.
fn truncated(src: &Path, dst: &Path, n: usize) {
    let bytes = std::fs::read(src).unwrap();
    std::fs::write(dst, &bytes[..n.min(bytes.len() / 2)]).unwrap();
}

/// `bytes` (safetensors) with the first element of tensor `key` (F32) set to `value`.
fn poisoned(bytes: &[u8], key: &str, value: f32) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let start = header[key]["data_offsets"][0].as_u64().unwrap() as usize;
    assert_eq!(header[key]["dtype"], "F32", "{key}");
    let mut out = bytes.to_vec();
    out[8 + n + start..8 + n + start + 4].copy_from_slice(&value.to_le_bytes());
    out
}

/// A training config small enough to train 2 epochs in seconds (synthetic crowds, a narrow
/// head); `hidden` picks the architecture.
fn tiny_train_config(hidden: usize) -> String {
    format!(
        "[run]\nname = \"tiny\"\nseed = 7\nepochs = 2\nbatch_size = 4\ndevice = \"ndarray\"\n\
         mode = \"head_only\"\nscene_pictures = 0\n\n[model]\nmodel = \"relation_head\"\n\
         scales = [1, 3]\nslots = 8\nfeature_dim = 16\nappearance_dim = 16\nhidden_dim = {hidden}\n\n\
         [checkpoint]\nevery = 1\nkeep = 3\n\n[data]\nsource = \"synthetic\"\n\n\
         [data.synthetic]\ntrain_scenes = 8\nval_scenes = 4\ntest_scenes = 4\nseed = 1\n\n\
         [data.synthetic.generator]\nfeature_dim = 16\n"
    )
}

/// The evaluation config matching [`tiny_train_config`].
fn tiny_eval_config(hidden: usize) -> String {
    format!(
        "device = \"ndarray\"\nnoise = \"off\"\nbatch_size = 4\n\n[model]\nmodel = \"relation_head\"\n\
         scales = [1, 3]\nslots = 8\nfeature_dim = 16\nappearance_dim = 16\nhidden_dim = {hidden}\n\n\
         [data]\nsource = \"synthetic\"\nname = \"synthetic\"\nscenes = 4\nseed = 3\n\n\
         [protocol]\npreset = \"synthetic\"\n"
    )
}

/// Trains the tiny config into `dir/run` (once per test that needs a checkpoint).
fn trained(dir: &Path) -> PathBuf {
    std::fs::write(dir.join("tiny.toml"), tiny_train_config(16)).unwrap();
    let out = run_in(dir, &["train", "--config", "tiny.toml", "--output", "run"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    dir.join("run")
}

/// Every tensor of a safetensors file (name, dtype, shape, bytes), sorted: the file's bytes
/// also hold burn's metadata map, whose order varies from run to run.
fn tensors(path: &Path) -> Vec<(String, String, Vec<usize>, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut out: Vec<_> = st
        .tensors()
        .into_iter()
        .map(|(name, t)| (name, format!("{:?}", t.dtype()), t.shape().to_vec(), t.data().to_vec()))
        .collect();
    out.sort();
    out
}

/// Copies a checkpoint directory.
fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap().flatten() {
        std::fs::copy(e.path(), dst.join(e.file_name())).unwrap();
    }
}

/// `--config` of `train`, `eval` and `data stats`: missing, empty, truncated, a directory, a
/// picture.
#[test]
fn config_files() {
    let dir = scratch("config");
    bad_files(&dir);
    std::fs::write(dir.join("truncated.toml"), &tiny_train_config(16)[..200]).unwrap();
    for command in [&["train"][..], &["eval"], &["data", "stats"]] {
        let with = |config: &str| {
            let mut args = command.to_vec();
            args.extend(["--config", config]);
            run_in(&dir, &args)
        };
        assert_fails(&with("missing.toml"), &["missing.toml", "No such file"]);
        assert_fails(&with("empty.toml"), &["empty.toml", "the config file is empty"]);
        assert_fails(&with("truncated.toml"), &["truncated.toml", "TOML parse error at line 15"]);
        assert_fails(&with("adir"), &["adir", "directory"]);
        assert_fails(&with("picture.toml"), &["picture.toml", "UTF-8"]);
    }
    // Nothing was written anywhere.
    let left: Vec<String> = tree(&dir).into_iter().filter(|p| !p.starts_with("adir")).collect();
    assert!(left.iter().all(|p| !p.starts_with("output")), "{left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `weights convert` (and `weights inspect`, which reads the same way): every kind of bad
/// input file, weights of another architecture, NaN / inf, an output that cannot be created or
/// written.
#[test]
fn weights_convert() {
    let dir = scratch("import");
    bad_files(&dir);
    truncated(
        &fixture("relation_head_weights.safetensors"),
        &dir.join("truncated.safetensors"),
        5000,
    );
    truncated(&fixture("relation_head_checkpoint.pkl"), &dir.join("truncated.pkl"), 5000);
    let import = |input: &str, extra: &[&str]| {
        let mut args = vec!["weights", "convert", input, "--output", "w/x.bpk"];
        args.extend(extra);
        run_in(&dir, &args)
    };
    let inspect = |input: &str| run_in(&dir, &["weights", "inspect", input]);
    assert_fails(&import("missing.pkl", &[]), &["missing.pkl", "No such file"]);
    assert_fails(&import("empty.pkl", &[]), &["empty.pkl", "empty file"]);
    assert_fails(&import("empty.safetensors", &[]), &["empty.safetensors", "empty file"]);
    assert_fails(&import("truncated.safetensors", &[]), &["truncated.safetensors", "header"]);
    assert_fails(&import("truncated.pkl", &[]), &["truncated.pkl", "zip"]);
    assert_fails(&import("adir.pkl", &[]), &["adir.pkl", "directory"]);
    assert_fails(&import("picture.safetensors", &[]), &["picture.safetensors", "header"]);
    assert_fails(&import("picture.pkl", &[]), &["picture.pkl"]);
    assert_fails(&inspect("missing.pkl"), &["missing.pkl", "No such file"]);
    assert_fails(&inspect("truncated.safetensors"), &["truncated.safetensors", "header"]);
    assert_fails(&inspect("adir.pkl"), &["adir.pkl", "directory"]);
    let official = fixture("relation_head_checkpoint.pkl");
    let official = official.to_str().unwrap();
    assert_fails(
        &import(official, &["--arch", "relation_joint"]),
        &["relation_head_checkpoint.pkl", "do not match"],
    );
    let out = run_in(
        &dir,
        &["weights", "convert", official, "--arch", "yolox_s", "--output", "w/y.safetensors"],
    );
    assert_fails(&out, &["not a YOLOX"]);
    // A format the output's name contradicts.
    assert_fails(&import(official, &["--format", "safetensors"]), &["--format", ".bpk"]);
    assert!(tree(&dir.join("w")).is_empty(), "{:?}", tree(&dir.join("w")));
    // An output that cannot be created: a path under a regular file.
    let out = run_in(&dir, &["weights", "convert", official, "--output", "afile/x.bpk"]);
    assert_fails(&out, &["afile"]);
    // A full disk: the write fails part-way; nothing is left under the output name, and no
    // temporary either.
    std::fs::create_dir_all(dir.join("full")).unwrap();
    let out = run_limited(&dir, 64, &["weights", "convert", official, "--output", "full/x.bpk"]);
    assert_fails(&out, &["full/x.bpk", "too large"]);
    assert!(tree(&dir.join("full")).is_empty(), "{:?}", tree(&dir.join("full")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Weights holding NaN or inf are refused by tensor name (import and eval).
#[test]
fn non_finite_weights() {
    let dir = scratch("nan");
    let weights = std::fs::read(fixture("relation_head_weights.safetensors")).unwrap();
    std::fs::write(
        dir.join("inf.safetensors"),
        poisoned(&weights, "cam_head.0.bias", f32::INFINITY),
    )
    .unwrap();
    let out = run_in(&dir, &["weights", "convert", "inf.safetensors", "--output", "w/x.bpk"]);
    assert_fails(&out, &["inf.safetensors", "cam_head.0.bias"]);
    assert!(!dir.join("w/x.bpk").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `smpl convert`: bad body-model files and an output that cannot be written.
#[test]
fn smpl_convert() {
    let dir = scratch("smpl");
    bad_files(&dir);
    truncated(&fixture("smpl_synthetic.npz"), &dir.join("truncated.npz"), 20_000);
    truncated(&fixture("smpl_synthetic.pkl"), &dir.join("truncated.pkl"), 20_000);
    let convert = |input: &str, output: &str| {
        run_in(&dir, &["smpl", "convert", "--body-model", input, "--output", output])
    };
    assert_fails(&convert("missing.npz", "s/x.safetensors"), &["missing.npz", "No such file"]);
    assert_fails(&convert("empty.npz", "s/x.safetensors"), &["empty.npz", "zip"]);
    assert_fails(&convert("empty.pkl", "s/x.safetensors"), &["empty.pkl", "STOP"]);
    assert_fails(&convert("truncated.npz", "s/x.safetensors"), &["truncated.npz", "zip"]);
    assert_fails(&convert("truncated.pkl", "s/x.safetensors"), &["truncated.pkl"]);
    assert_fails(&convert("adir.pkl", "s/x.safetensors"), &["adir.pkl", "directory"]);
    assert_fails(&convert("picture.npz", "s/x.safetensors"), &["picture.npz", "zip"]);
    assert_fails(&convert("picture.pkl", "s/x.safetensors"), &["picture.pkl"]);
    // A body model with a NaN (the project's own layout): refused naming the field.
    let npz = fixture("smpl_synthetic.npz");
    let ok = convert(npz.to_str().unwrap(), "good.safetensors");
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let good = std::fs::read(dir.join("good.safetensors")).unwrap();
    let header_n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&good[8..8 + header_n]).unwrap();
    let start = header["v_template"]["data_offsets"][0].as_u64().unwrap() as usize;
    let mut bad = good.clone();
    bad[8 + header_n + start..8 + header_n + start + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    std::fs::write(dir.join("nan.safetensors"), bad).unwrap();
    assert_fails(
        &convert("nan.safetensors", "s/x.safetensors"),
        &["nan.safetensors", "non-finite"],
    );
    assert!(tree(&dir.join("s")).is_empty(), "{:?}", tree(&dir.join("s")));
    // Outputs that cannot be written.
    assert_fails(&convert(npz.to_str().unwrap(), "afile/x.safetensors"), &["afile"]);
    std::fs::create_dir_all(dir.join("full")).unwrap();
    let out = run_limited(
        &dir,
        64,
        &[
            "smpl",
            "convert",
            "--body-model",
            npz.to_str().unwrap(),
            "--output",
            "full/x.safetensors",
        ],
    );
    assert_fails(&out, &["full/x.safetensors", "too large"]);
    assert!(tree(&dir.join("full")).is_empty(), "{:?}", tree(&dir.join("full")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `data stats`: a dataset whose annotation file is missing, empty, truncated, a directory or
/// a picture.
#[test]
fn data_stats_datasets() {
    let dir = scratch("data");
    bad_files(&dir);
    std::fs::write(dir.join("truncated.json"), br#"[{"image_id": "a.png", "bbox": [1, 2"#).unwrap();
    for (root, needles) in [
        ("missing.json", &["missing.json", "No such file"][..]),
        ("empty.json", &["empty.json", "JSON"]),
        ("truncated.json", &["truncated.json", "JSON"]),
        ("adir", &["adir"]),
        ("picture.json", &["picture.json", "JSON"]),
    ] {
        let config = format!(
            "[data]\n[[data.datasets]]\nname = \"d\"\nformat = \"detections\"\nroot = \"{root}\"\n"
        );
        std::fs::write(dir.join("stats.toml"), config).unwrap();
        assert_fails(&run_in(&dir, &["data", "stats", "--config", "stats.toml"]), needles);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `eval --weights`: missing, empty, a directory without a checkpoint, truncated, NaN, another
/// architecture; an output that cannot be created.
#[test]
fn eval_weights() {
    let dir = scratch("eval");
    bad_files(&dir);
    let run = trained(&dir);
    let best = run.join("checkpoints/best");
    std::fs::write(dir.join("eval.toml"), tiny_eval_config(16)).unwrap();
    std::fs::write(dir.join("other.toml"), tiny_eval_config(24)).unwrap();
    copy_dir(&best, &dir.join("ck_truncated"));
    truncated(&best.join("model.safetensors"), &dir.join("ck_truncated/model.safetensors"), 100);
    let eval = |config: &str, weights: &str, output: &str| {
        run_in(&dir, &["eval", "--config", config, "--weights", weights, "--output", output])
    };
    assert_fails(&eval("eval.toml", "missing.safetensors", "e"), &["missing.safetensors"]);
    assert_fails(
        &eval("eval.toml", "empty.safetensors", "e"),
        &["empty.safetensors", "empty file"],
    );
    assert_fails(&eval("eval.toml", "adir", "e"), &["adir"]);
    assert_fails(&eval("eval.toml", "ck_truncated", "e"), &["ck_truncated/model.safetensors"]);
    assert_fails(&eval("eval.toml", "picture.safetensors", "e"), &["picture.safetensors"]);
    copy_dir(&best, &dir.join("ck_nan"));
    let model = std::fs::read(best.join("model.safetensors")).unwrap();
    let nan = poisoned(&model, "cam_head.0.bias", f32::NAN);
    std::fs::write(dir.join("ck_nan/model.safetensors"), nan).unwrap();
    assert_fails(&eval("eval.toml", "ck_nan", "e"), &["ck_nan", "cam_head.0.bias", "non-finite"]);
    let best_s = best.to_str().unwrap();
    assert_fails(&eval("other.toml", best_s, "e"), &["model.safetensors", "cam_head.0.bias"]);
    assert!(tree(&dir.join("e")).is_empty(), "{:?}", tree(&dir.join("e")));
    assert_fails(&eval("eval.toml", best_s, "afile/e"), &["afile"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `train --resume` from bad checkpoints, and an output directory that cannot be created.
#[test]
fn train_resume_and_output() {
    let dir = scratch("train");
    bad_files(&dir);
    let run = trained(&dir);
    let epoch1 = run.join("checkpoints/epoch_0001");
    copy_dir(&epoch1, &dir.join("ck_truncated"));
    truncated(&epoch1.join("model.safetensors"), &dir.join("ck_truncated/model.safetensors"), 100);
    copy_dir(&epoch1, &dir.join("ck_nan"));
    let model = std::fs::read(epoch1.join("model.safetensors")).unwrap();
    std::fs::write(
        dir.join("ck_nan/model.safetensors"),
        poisoned(&model, "cam_head.0.bias", f32::NAN),
    )
    .unwrap();
    std::fs::write(dir.join("other.toml"), tiny_train_config(24)).unwrap();
    let resume = |config: &str, from: &str, output: &str| {
        run_in(&dir, &["train", "--config", config, "--resume", from, "--output", output])
    };
    assert_fails(&resume("tiny.toml", "missing", "r"), &["missing"]);
    assert_fails(&resume("tiny.toml", "adir", "r"), &["adir"]);
    assert_fails(
        &resume("tiny.toml", "ck_truncated", "r"),
        &["ck_truncated", "model.safetensors", "header"],
    );
    assert_fails(
        &resume("tiny.toml", "ck_nan", "r"),
        &["model.safetensors", "cam_head.0.bias", "non-finite"],
    );
    let epoch1_s = epoch1.to_str().unwrap();
    assert_fails(&resume("other.toml", epoch1_s, "r"), &["[model]"]);
    assert!(!dir.join("r/checkpoints").exists(), "{:?}", tree(&dir.join("r")));
    let out = run_in(&dir, &["train", "--config", "tiny.toml", "--output", "afile/run"]);
    assert_fails(&out, &["afile"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A training run stopped between writing a checkpoint's temporary directory and its rename:
/// the previous checkpoint survives intact, resuming works, and the stale temporary is gone
/// after the next start.
#[test]
fn interrupted_checkpoint_write() {
    let dir = scratch("interrupt");
    std::fs::write(dir.join("tiny.toml"), tiny_train_config(16)).unwrap();
    let out = Command::new(BIN)
        .args(["train", "--config", "tiny.toml", "--output", "run"])
        .env("GROUPREC_TEST_INTERRUPT_CHECKPOINT", "epoch_0002")
        .current_dir(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(75), "{}", String::from_utf8_lossy(&out.stderr));
    let checkpoints = dir.join("run/checkpoints");
    assert_eq!(
        tree(&checkpoints).iter().filter(|p| !p.contains('/')).collect::<Vec<_>>(),
        [".epoch_0002.tmp", "best", "epoch_0001"]
    );
    let epoch1 = tensors(&checkpoints.join("epoch_0001/model.safetensors"));
    let out =
        run_in(&dir, &["train", "--config", "tiny.toml", "--output", "run", "--resume", "run"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let names: Vec<String> = tree(&checkpoints).into_iter().filter(|p| !p.contains('/')).collect();
    assert_eq!(names, ["best", "epoch_0001", "epoch_0002"]);
    assert!(
        tensors(&checkpoints.join("epoch_0001/model.safetensors")) == epoch1,
        "epoch 1 changed"
    );
    // The resumed run equals an uninterrupted one, tensor for tensor.
    let straight = run_in(&dir, &["train", "--config", "tiny.toml", "--output", "straight"]);
    assert!(straight.status.success());
    for file in ["model.safetensors", "optimizer.safetensors"] {
        let resumed = tensors(&checkpoints.join("epoch_0002").join(file));
        let uninterrupted = tensors(&dir.join("straight/checkpoints/epoch_0002").join(file));
        assert!(!resumed.is_empty() && resumed == uninterrupted, "{file} differs");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `infer`: bad photos, bad weights, bad detection files, an output that cannot be created.
/// Random weights keep it fast; every case fails before the model would run.
#[test]
fn infer_inputs() {
    let dir = scratch("infer");
    bad_files(&dir);
    std::fs::copy(fixture("crop_source.png"), dir.join("photo.png")).unwrap();
    truncated(&fixture("crop_source.png"), &dir.join("truncated.png"), 3000);
    std::fs::write(dir.join("empty.png"), b"").unwrap();
    std::fs::write(dir.join("config.png"), tiny_train_config(16)).unwrap();
    std::fs::create_dir_all(dir.join("no_images")).unwrap();
    std::fs::write(
        dir.join("boxes.json"),
        br#"[{"image_id": "photo.png", "bbox": [1, 2, 20, 30], "score": 0.9, "category_id": 1}]"#,
    )
    .unwrap();
    std::fs::write(dir.join("truncated.json"), br#"[{"image_id": "photo.png", "bbox": [1, 2"#)
        .unwrap();
    let infer = |photo: &str, extra: &[&str]| {
        let mut args = vec!["infer", photo, "--output", "out"];
        args.extend(extra);
        run_in(&dir, &args)
    };
    let random = ["--random-weights", "--boxes", "boxes.json"];
    assert_fails(&infer("missing.png", &random), &["missing.png", "No such file"]);
    assert_fails(&infer("empty.png", &random), &["empty.png", "cannot decode"]);
    assert_fails(&infer("truncated.png", &random), &["truncated.png", "cannot decode"]);
    assert_fails(&infer("config.png", &random), &["config.png", "cannot decode"]);
    // A truncated JPEG: the photo named once, the decoder's cause once.
    truncated(&fixture("images/rgb.jpg"), &dir.join("truncated.jpg"), 2000);
    std::fs::write(
        dir.join("jpeg_boxes.json"),
        br#"[{"image_id": "truncated.jpg", "bbox": [1, 2, 20, 30], "score": 0.9}]"#,
    )
    .unwrap();
    let out = infer("truncated.jpg", &["--random-weights", "--boxes", "jpeg_boxes.json"]);
    let line = assert_fails(&out, &["truncated.jpg", "cannot decode image"]);
    assert_eq!(line.matches("truncated.jpg").count(), 1, "{line}");
    let cause = "the file ends before its EOI marker (truncated)";
    assert_eq!(line.matches(cause).count(), 1, "{line}");
    assert_eq!(
        line,
        format!("error: truncated.jpg: cannot decode image: Format error decoding Jpeg: {cause}")
    );
    // The summary on stdout names it the same way.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(&format!("  failed: {}", &line["error: ".len()..])), "{stdout}");
    assert_fails(&infer("no_images", &random), &["no_images", "no images"]);
    assert_fails(
        &infer("photo.png", &["--weights", "missing.pkl", "--boxes", "boxes.json"]),
        &["missing.pkl"],
    );
    assert_fails(
        &infer("photo.png", &["--weights", "empty.safetensors", "--boxes", "boxes.json"]),
        &["empty.safetensors"],
    );
    assert_fails(
        &infer("photo.png", &["--weights", "picture.pkl", "--boxes", "boxes.json"]),
        &["picture.pkl"],
    );
    // The official relation head alone: no backbone, so not weights for the full model.
    let head = fixture("relation_head_checkpoint.pkl");
    let head = head.to_str().unwrap();
    assert_fails(&infer("photo.png", &["--weights", head, "--boxes", "boxes.json"]), &["backbone"]);
    assert_fails(
        &infer("photo.png", &["--random-weights", "--boxes", "missing.json"]),
        &["missing.json"],
    );
    assert_fails(
        &infer("photo.png", &["--random-weights", "--boxes", "empty.json"]),
        &["empty.json"],
    );
    assert_fails(
        &infer("photo.png", &["--random-weights", "--boxes", "truncated.json"]),
        &["truncated.json"],
    );
    assert_fails(&infer("photo.png", &["--random-weights", "--boxes", "adir"]), &["adir"]);
    // Given boxes mean no detector to tile; out-of-range tile options fail before any load.
    assert_fails(
        &infer("photo.png", &["--random-weights", "--boxes", "boxes.json", "--tiles", "auto"]),
        &["--tiles", "--boxes", "give one of them"],
    );
    assert_fails(
        &infer(
            "photo.png",
            &[
                "--random-weights",
                "--detector-weights",
                "missing.pth",
                "--tiles",
                "512",
                "--tile-overlap",
                "1",
            ],
        ),
        &["tiled detection: overlap height ratio 1"],
    );
    assert!(tree(&dir.join("out")).is_empty(), "{:?}", tree(&dir.join("out")));
    let out = run_in(
        &dir,
        &[
            "infer",
            "photo.png",
            "--random-weights",
            "--boxes",
            "boxes.json",
            "--output",
            "afile/out",
        ],
    );
    assert_fails(&out, &["afile"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `annotate`: bad keypoint files, a keypoint file for other photos, bad rejection files, a
/// model that cannot annotate. Every case fails before any fit.
#[test]
fn annotate_inputs() {
    let dir = scratch("annotate");
    bad_files(&dir);
    std::fs::copy(fixture("crop_source.png"), dir.join("photo.png")).unwrap();
    let kp: Vec<String> = (0..26).map(|j| format!("{}, {}, 0.9", 10 + j, 20 + j)).collect();
    let entry = |image: &str, values: &str| {
        format!(r#"[{{"image_id": "{image}", "keypoints": [{values}], "box": [5, 5, 40, 60]}}]"#)
    };
    std::fs::write(dir.join("keypoints.json"), entry("photo.png", &kp.join(", "))).unwrap();
    std::fs::write(dir.join("others.json"), entry("other.png", &kp.join(", "))).unwrap();
    std::fs::write(dir.join("count.json"), entry("photo.png", "1, 2, 3, 4")).unwrap();
    std::fs::write(dir.join("top.json"), br#"{"people": []}"#).unwrap();
    std::fs::write(dir.join("truncated.json"), br#"[{"image_id": "photo.png", "keyp"#).unwrap();
    std::fs::write(dir.join("reject_names.json"), br#"{"nobody.png": [0]}"#).unwrap();
    std::fs::write(dir.join("reject_list.json"), br#"[0, 1]"#).unwrap();
    let annotate = |keypoints: &str, extra: &[&str]| {
        let mut args = vec![
            "annotate",
            "photo.png",
            "--keypoints",
            keypoints,
            "--random-weights",
            "--output",
            "out",
        ];
        args.extend(extra);
        run_in(&dir, &args)
    };
    assert_fails(&annotate("missing.json", &[]), &["missing.json"]);
    assert_fails(&annotate("empty.json", &[]), &["empty.json"]);
    assert_fails(&annotate("picture.json", &[]), &["picture.json"]);
    assert_fails(&annotate("truncated.json", &[]), &["truncated.json"]);
    assert_fails(&annotate("adir", &[]), &["adir"]);
    assert_fails(&annotate("top.json", &[]), &["top.json", "top level"]);
    assert_fails(&annotate("count.json", &[]), &["count.json", "entry 0", "4 values"]);
    assert_fails(
        &annotate("others.json", &[]),
        &["others.json", "no entry for any of the 1 images"],
    );
    assert_fails(
        &annotate("keypoints.json", &["--reject", "reject_names.json"]),
        &["reject_names.json", "none of the images"],
    );
    assert_fails(
        &annotate("keypoints.json", &["--reject", "reject_list.json"]),
        &["reject_list.json", "dict of image name"],
    );
    assert_fails(&annotate("keypoints.json", &["--reject", "missing.json"]), &["missing.json"]);
    assert_fails(
        &annotate("keypoints.json", &["--model-config", "empty.toml"]),
        &["empty.toml", "no [model]"],
    );
    std::fs::write(dir.join("joint.toml"), "[model]\nmodel = \"relation_joint\"\n").unwrap();
    assert_fails(
        &annotate("keypoints.json", &["--model-config", "joint.toml"]),
        &["relation_joint", "SMPL"],
    );
    assert!(tree(&dir.join("out")).is_empty(), "{:?}", tree(&dir.join("out")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--image-max-bytes`: a photo over the flag's limit is refused naming the file (the default
/// 4 GiB would decode it), and `train` hands the limit to every dataset of every split.
#[test]
fn image_max_bytes_flag() {
    let dir = scratch("image-max-bytes");
    std::fs::copy(fixture("crop_source.png"), dir.join("photo.png")).unwrap();
    std::fs::write(
        dir.join("boxes.json"),
        br#"[{"image_id": "photo.png", "bbox": [1, 2, 20, 30], "score": 0.9, "category_id": 1}]"#,
    )
    .unwrap();
    let infer = ["infer", "photo.png", "--random-weights", "--boxes", "boxes.json"];
    let out =
        run_in(&dir, &[&infer[..], &["--output", "out", "--image-max-bytes", "1000"]].concat());
    assert_fails(&out, &["photo.png", "limit"]);
    assert!(tree(&dir.join("out")).is_empty(), "{:?}", tree(&dir.join("out")));
    let dataset = |split: &str, extra: &str| {
        format!(
            "[[data.{split}.datasets]]\nname = \"{split}\"\nformat = \"coco\"\n\
             root = \"{split}.json\"\n{extra}"
        )
    };
    let config = format!(
        "[run]\nmode = \"end_to_end\"\n[model]\nmodel = \"relation_joint\"\n[data]\nsource = \"datasets\"\n{}{}{}",
        dataset("train", "image_max_bytes = 1000\n"),
        dataset("val", ""),
        dataset("test", "")
    );
    std::fs::write(dir.join("train.toml"), config).unwrap();
    let print = |extra: &[&str]| {
        let out =
            run_in(&dir, &[&["train", "--config", "train.toml", "--print-config"], extra].concat());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let mut limits: Vec<String> = text
            .lines()
            .filter_map(|l| l.strip_prefix("image_max_bytes = "))
            .map(|v| v.replace('_', ""))
            .collect();
        limits.sort();
        limits
    };
    assert_eq!(print(&[]), ["1000", "4294967296", "4294967296"]);
    assert_eq!(print(&["--image-max-bytes", "8589934592"]), ["8589934592"; 3]);
    let _ = std::fs::remove_dir_all(&dir);
}
