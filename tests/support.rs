//! Shared helpers of the integration tests: fixture paths and device lists.
#![allow(missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use grouprec_parity::reference_dir;

/// A fixture file (rebuilt when it is one the clone does not carry,
/// `grouprec_parity::reference_file`); panics with a clear message when the reference directory
/// is missing, so a machine without fixtures fails loudly instead of skipping silently.
pub fn fixture(name: &str) -> PathBuf {
    let path = grouprec_parity::reference_file(&reference_dir(), name)
        .unwrap_or_else(|e| panic!("reference fixture {name}: {e}"));
    assert!(
        path.exists(),
        "reference fixture {} not found (the workspace's tests/fixtures/reference, or ${} when set)",
        path.display(),
        grouprec_parity::REFERENCE_DIR_ENV
    );
    path
}

/// A fresh, empty directory under the system temp dir for one test: `grouprec-GROUP-PID-NAME`,
/// unique to this process, emptied first if a test of this process made it before.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-{group}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}

/// The CPU devices every numeric test runs on.
pub fn devices() -> [(grouprec_device::DeviceName, burn::prelude::Device); 2] {
    grouprec_device::cpu_test_devices()
}

/// One tensor of a safetensors file: key, dtype, shape, raw bytes.
pub type Entry = (String, safetensors::Dtype, Vec<usize>, Vec<u8>);

/// Every tensor of safetensors bytes, sorted by key (for byte-level comparisons and for
/// writing deliberately broken variants of a weights file).
pub fn entries_of(bytes: &[u8]) -> Vec<Entry> {
    let st = safetensors::SafeTensors::deserialize(bytes).expect("parse safetensors bytes");
    let mut out: Vec<Entry> = st
        .tensors()
        .into_iter()
        .map(|(k, v)| (k, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// Tensors as safetensors bytes.
pub fn serialize_entries(entries: &[Entry]) -> Vec<u8> {
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = entries
        .iter()
        .map(|(k, d, s, b)| {
            let view = safetensors::tensor::TensorView::new(*d, s.clone(), b).expect("tensor view");
            (k.clone(), view)
        })
        .collect();
    safetensors::serialize(views, None).expect("serialize safetensors")
}

/// [`entries_of`] a file.
pub fn read_entries(path: &Path) -> Vec<Entry> {
    entries_of(&std::fs::read(path).expect("read safetensors file"))
}

/// Writes [`serialize_entries`] to a file.
pub fn write_entries(path: &Path, entries: &[Entry]) {
    std::fs::write(path, serialize_entries(entries)).expect("write safetensors file");
}

/// Asserts that `ours` (official key → PyTorch shape) is exactly the float entries of a key
/// manifest, and that every other entry is the `num_batches_tracked` counter of one of our
/// BatchNorms. `label` names the manifest in the messages.
pub fn assert_keys_match_manifest(
    ours: &BTreeMap<String, Vec<usize>>,
    entries: &[grouprec_parity::formula::ManifestEntry],
    label: &str,
) {
    let (floats, counters): (Vec<_>, Vec<_>) = entries.iter().partition(|e| e.dtype == "float32");
    for c in &counters {
        assert!(c.key.ends_with(".num_batches_tracked") && c.dtype == "int64", "{c:?}");
        let bn = c.key.trim_end_matches("num_batches_tracked");
        assert!(ours.contains_key(&format!("{bn}running_var")), "counter without BN: {}", c.key);
    }
    let theirs: BTreeMap<String, Vec<usize>> =
        floats.iter().map(|e| (e.key.clone(), e.shape.clone())).collect();
    let only_ours: Vec<_> = ours.keys().filter(|k| !theirs.contains_key(*k)).collect();
    let only_theirs: Vec<_> = theirs.keys().filter(|k| !ours.contains_key(*k)).collect();
    assert!(
        only_ours.is_empty() && only_theirs.is_empty(),
        "{label}: only in the model {only_ours:?}\nonly in the manifest {only_theirs:?}"
    );
    for (key, shape) in &theirs {
        assert_eq!(&ours[key], shape, "{label}: shape of {key}");
    }
}

/// Asserts that exported safetensors entries are exactly an official state dict as its key
/// manifest lists it — every key with its shape and dtype, the BatchNorm counters as int64
/// zeros — so PyTorch's strict `load_state_dict` accepts the file.
pub fn assert_export_matches_manifest(
    written: &[Entry],
    entries: &[grouprec_parity::formula::ManifestEntry],
    label: &str,
) {
    let dtype = |d: safetensors::Dtype| match d {
        safetensors::Dtype::F32 => "float32",
        safetensors::Dtype::I64 => "int64",
        other => panic!("{label}: unexpected dtype {other:?}"),
    };
    let ours: BTreeMap<&str, (&[usize], &str)> =
        written.iter().map(|e| (e.0.as_str(), (e.2.as_slice(), dtype(e.1)))).collect();
    let official: BTreeMap<&str, (&[usize], &str)> =
        entries.iter().map(|e| (e.key.as_str(), (e.shape.as_slice(), e.dtype.as_str()))).collect();
    let only_ours: Vec<_> = ours.keys().filter(|k| !official.contains_key(*k)).collect();
    assert!(only_ours.is_empty(), "{label}: exported but not official: {only_ours:?}");
    for (key, entry) in &official {
        assert_eq!(ours.get(key), Some(entry), "{label}: `{key}`");
    }
    for e in written.iter().filter(|e| e.1 == safetensors::Dtype::I64) {
        assert_eq!(e.3, [0u8; 8], "{label}: counter `{}` is not zero", e.0);
    }
}
