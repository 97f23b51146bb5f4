//! Shared helpers of the integration tests: locating the reference fixtures.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The reference-fixture directory: `$GROUPREC_REFERENCE_DIR` if set and non-empty, else the
/// committed copy `<workspace root>/tests/fixtures/reference`. The same rule as
/// `grouprec_parity::reference_dir`, restated because this crate sits below the parity crate.
pub fn reference_dir() -> PathBuf {
    match std::env::var_os("GROUPREC_REFERENCE_DIR") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference"),
    }
}

/// The path of fixture `name`; panics with a clear message when it is missing, so that a
/// missing fixture fails the test instead of skipping it.
pub fn fixture_path(name: &str) -> PathBuf {
    let path = reference_dir().join(name);
    assert!(
        path.is_file(),
        "reference fixture {} is missing (the workspace's tests/fixtures/reference, or \
         $GROUPREC_REFERENCE_DIR when set)",
        path.display()
    );
    path
}

/// The bytes of fixture `name` (see [`fixture_path`]).
pub fn fixture_bytes(name: &str) -> Vec<u8> {
    let path = fixture_path(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}
