//! Where the reference fixtures are, and the ones the clone does not carry because they are
//! other fixtures' bytes again: each is rebuilt byte for byte from its source and checked
//! against the SHA-256 of the file the official code wrote, so a rebuilt file is as good as
//! the committed one was.
//!
//! | rebuilt | from | how |
//! |---|---|---|
//! | `smpl_synthetic.pkl` | `smpl_synthetic.npz` | the same model in the layout of the distributed `SMPL_NEUTRAL.pkl`, pickled as CPython did ([`smpl_pkl`]) |
//! | `relation_head_weights.safetensors` | `relation_head_checkpoint.pkl` | the checkpoint's `model` tensors but `smpl.*`, serialized as the `safetensors` package does ([`relation_head_safetensors`]) |
//!
//! [`reference_file`] is the path every reader takes: the file itself where the folder has it
//! (a full copy such as `$GROUPREC_REFERENCE_DIR`), else the rebuilt one, written once into
//! a cache folder and checked against its hash every time a process first asks for it.
#![warn(missing_docs)]

mod smpl;
mod weights;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use sha2::{Digest, Sha256};

pub use smpl::smpl_pkl;
pub use weights::relation_head_safetensors;

/// Environment variable that overrides the reference-fixture directory everywhere.
pub const REFERENCE_DIR_ENV: &str = "GROUPREC_REFERENCE_DIR";

/// Environment variable naming the folder rebuilt fixtures are written to (default:
/// `grouprec-reference` under the system's temporary folder).
pub const CACHE_DIR_ENV: &str = "GROUPREC_FIXTURE_CACHE";

/// A fixture rebuilt from another one.
#[derive(Debug, Clone, Copy)]
pub struct Rebuilt {
    /// Its file name in the reference folder.
    pub name: &'static str,
    /// The fixture it is rebuilt from, in the same folder.
    pub source: &'static str,
    /// SHA-256 of the file the official code wrote (lowercase hex).
    pub sha256: &'static str,
    build: fn(&Path) -> Result<Vec<u8>, ReferenceError>,
}

/// Every rebuilt fixture, with the hash of the original file.
pub const REBUILT: [Rebuilt; 2] = [
    Rebuilt {
        name: "smpl_synthetic.pkl",
        source: "smpl_synthetic.npz",
        sha256: "b2b1ad80589fa54e5e9983be5ddc0a77b79cb2dc6f39eab00deb2c1676a7c41f",
        build: smpl_pkl,
    },
    Rebuilt {
        name: "relation_head_weights.safetensors",
        source: "relation_head_checkpoint.pkl",
        sha256: "44290d9efd3681b122f122e31be771e44446490ad4d0861eb871be9346aa7a9e",
        build: relation_head_safetensors,
    },
];

/// Why a reference file cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The source of a rebuilt fixture does not hold what the rebuild needs.
    #[error("{}: {reason}", path.display())]
    Source {
        /// The source file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The rebuilt bytes are not the original file's.
    #[error(
        "{name} rebuilt from {} has SHA-256 {actual}, the original file {expected}",
        from.display()
    )]
    Mismatch {
        /// The fixture.
        name: &'static str,
        /// The file it was rebuilt from.
        from: PathBuf,
        /// SHA-256 of the original.
        expected: &'static str,
        /// SHA-256 of the rebuilt bytes.
        actual: String,
    },
    /// The rebuilt file could not be written.
    #[error(transparent)]
    Write(#[from] grouprec_io::AtomicWriteError),
}

/// The reference fixtures: `$GROUPREC_REFERENCE_DIR` when set and non-empty, else
/// [`workspace_reference_dir`].
pub fn reference_dir() -> PathBuf {
    match std::env::var_os(REFERENCE_DIR_ENV) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => workspace_reference_dir(),
    }
}

/// The copy of the fixtures committed with the sources, `tests/fixtures/reference` under the
/// workspace root this crate was compiled in. The path is fixed at compile time, so a binary
/// installed from elsewhere (a registry, a deleted clone) points at a folder that may not exist.
pub fn workspace_reference_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference");
    std::fs::canonicalize(&dir).unwrap_or(dir)
}

/// `dir/name` when it exists; for a [`REBUILT`] fixture that `dir` lacks, the rebuilt file
/// ([`rebuilt`], from the source in `dir`); otherwise `dir/name` all the same, so that the
/// caller's error names the missing file.
pub fn reference_file(dir: &Path, name: &str) -> Result<PathBuf, ReferenceError> {
    let path = dir.join(name);
    if path.exists() {
        return Ok(path);
    }
    match REBUILT.iter().find(|r| r.name == name) {
        Some(fixture) => rebuilt(fixture, dir),
        None => Ok(path),
    }
}

/// The folder rebuilt fixtures go to: `$GROUPREC_FIXTURE_CACHE`, else
/// `grouprec-reference` in the temporary folder.
pub fn cache_dir() -> PathBuf {
    match std::env::var_os(CACHE_DIR_ENV) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => std::env::temp_dir().join("grouprec-reference"),
    }
}

/// SHA-256 of `bytes`, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// The path of `fixture` rebuilt from its source in `dir`: a file in [`cache_dir`] named after
/// the hash, taken when its bytes have that hash and otherwise (absent, truncated, edited)
/// rebuilt, checked and written atomically. Once per process and file; later calls return the
/// checked path.
pub fn rebuilt(fixture: &Rebuilt, dir: &Path) -> Result<PathBuf, ReferenceError> {
    static CHECKED: OnceLock<Mutex<HashMap<PathBuf, PathBuf>>> = OnceLock::new();
    let source = dir.join(fixture.source);
    let checked = CHECKED.get_or_init(Default::default);
    // One thread rebuilds while the others wait for its file (the atomic write's temporary
    // name is per process, not per thread).
    let mut checked = checked.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let key = cache_dir().join(format!("{}-{}", &fixture.sha256[..16], fixture.name));
    if let Some(path) = checked.get(&key) {
        return Ok(path.clone());
    }
    let path = ensure(fixture, &source, &key)?;
    checked.insert(key, path.clone());
    Ok(path)
}

/// [`rebuilt`] without the per-process memo: checks `path`, rebuilds it when wrong.
fn ensure(fixture: &Rebuilt, source: &Path, path: &Path) -> Result<PathBuf, ReferenceError> {
    if let Ok(bytes) = std::fs::read(path)
        && sha256_hex(&bytes) == fixture.sha256
    {
        return Ok(path.to_owned());
    }
    let bytes = build(fixture, source)?;
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|source| ReferenceError::Io { path: parent.to_owned(), source })?;
    }
    grouprec_io::write_atomic(path, &bytes)?;
    Ok(path.to_owned())
}

/// The bytes of `fixture` rebuilt from `source`, refused unless their hash is the original's.
pub fn build(fixture: &Rebuilt, source: &Path) -> Result<Vec<u8>, ReferenceError> {
    let bytes = (fixture.build)(source)?;
    let actual = sha256_hex(&bytes);
    if actual != fixture.sha256 {
        return Err(ReferenceError::Mismatch {
            name: fixture.name,
            from: source.to_owned(),
            expected: fixture.sha256,
            actual,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests;
