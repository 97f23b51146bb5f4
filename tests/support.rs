//! Shared helpers of the integration tests: fixture paths and device lists.
#![allow(missing_docs)]

use std::path::PathBuf;

pub use grouprec_parity::reference_dir;

/// A fixture file; panics with a clear message when the reference directory is missing, so a
/// machine without fixtures fails loudly instead of skipping silently.
pub fn fixture(name: &str) -> PathBuf {
    let path = reference_dir().join(name);
    assert!(
        path.exists(),
        "reference fixture {} not found (set {} or lay out ../shared/fixtures/reference beside the workspace)",
        path.display(),
        grouprec_parity::REFERENCE_DIR_ENV
    );
    path
}

/// The CPU devices every numeric test runs on.
pub fn devices() -> [(grouprec_device::DeviceName, burn::prelude::Device); 2] {
    grouprec_device::cpu_test_devices()
}
