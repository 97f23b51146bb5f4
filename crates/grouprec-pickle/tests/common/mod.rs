//! Shared helpers of the integration tests: locating the reference fixtures.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The reference-fixture directory: `$GROUPREC_REFERENCE_DIR` if set, else
/// `<workspace root>/../shared/fixtures/reference`.
pub fn reference_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("GROUPREC_REFERENCE_DIR") {
        return PathBuf::from(dir);
    }
    let workspace_root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    workspace_root.join("../shared/fixtures/reference")
}

/// The path of fixture `name`; panics with a clear message when it is missing, so that a
/// missing fixture fails the test instead of skipping it.
pub fn fixture_path(name: &str) -> PathBuf {
    let path = reference_dir().join(name);
    assert!(
        path.is_file(),
        "reference fixture {} is missing (set GROUPREC_REFERENCE_DIR to the directory holding \
         the shared reference fixtures)",
        path.display()
    );
    path
}

/// The bytes of fixture `name` (see [`fixture_path`]).
pub fn fixture_bytes(name: &str) -> Vec<u8> {
    let path = fixture_path(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}
