//! Scratch files for readers that only take a path.

use std::path::PathBuf;

/// Writes `bytes` to `name` in a directory of this process's own (one per process, so the
/// replay tests and parallel fuzz jobs never share a file) and returns its path. Memory-backed
/// `/dev/shm` when it exists: the fuzzer rewrites the file on every input.
///
/// # Panics
/// If the scratch directory cannot be written: the harness cannot run at all then.
pub fn file(name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir().join(name);
    #[allow(clippy::expect_used)]
    std::fs::write(&path, bytes).expect("write a fuzz scratch file");
    path
}

/// This process's scratch directory, created on first use.
///
/// # Panics
/// If it cannot be created.
pub fn dir() -> PathBuf {
    let shm = PathBuf::from("/dev/shm");
    let base = if shm.is_dir() { shm } else { std::env::temp_dir() };
    let dir = base.join(format!("grouprec-fuzz-{}", std::process::id()));
    #[allow(clippy::expect_used)]
    std::fs::create_dir_all(&dir).expect("create the fuzz scratch directory");
    dir
}
