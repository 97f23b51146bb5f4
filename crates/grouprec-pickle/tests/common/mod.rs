//! Shared helpers of the integration tests: locating the reference fixtures.

#![allow(dead_code)]

use std::path::PathBuf;

/// The path of fixture `name` (rebuilt when the clone does not carry it); panics with a clear
/// message when it is missing, so that a missing fixture fails the test instead of skipping it.
pub fn fixture_path(name: &str) -> PathBuf {
    let dir = grouprec_reference::reference_dir();
    let path = grouprec_reference::reference_file(&dir, name)
        .unwrap_or_else(|e| panic!("reference fixture {name}: {e}"));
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
