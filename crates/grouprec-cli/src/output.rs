//! Where commands write: one default root for every command, so a user finds every result
//! under `output/` unless `--output` says otherwise.

use std::path::{Path, PathBuf};

use anyhow::Context;

/// The default root: `output/<run>` (train), `output/eval/<protocol>`, `output/infer`,
/// `output/weights/`, `output/smpl/`, `output/features/`.
pub const OUTPUT_ROOT: &str = "output";

/// `output/<parts…>`.
pub fn default_path(parts: &[&str]) -> PathBuf {
    parts.iter().fold(PathBuf::from(OUTPUT_ROOT), |p, part| p.join(part))
}

/// A file's name without the extensions weight and body-model files carry (`x.pth.tar` → `x`),
/// so a default output beside it reads `x.bpk` rather than `x.pth.bpk`.
pub fn bare_stem(path: &Path) -> String {
    const KNOWN: [&str; 8] = ["tar", "pth", "pt", "pkl", "bpk", "safetensors", "npz", "npy"];
    let mut name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    while let Some((stem, ext)) = name.rsplit_once('.') {
        if stem.is_empty() || !KNOWN.contains(&ext.to_ascii_lowercase().as_str()) {
            break;
        }
        name = stem.to_owned();
    }
    if name.is_empty() { "out".to_owned() } else { name }
}

/// Creates the folder a file is about to be written into (the defaults live in folders that
/// a fresh clone does not have).
pub fn create_parent(path: &Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

/// `n` with thousands separators (`5,435,686`).
pub fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bare_stems_drop_every_weight_extension() {
        assert_eq!(bare_stem(Path::new("data/bytetrack_x_mot17.pth.tar")), "bytetrack_x_mot17");
        assert_eq!(bare_stem(Path::new("relation_joint.pkl")), "relation_joint");
        assert_eq!(bare_stem(Path::new("a.b/head.v2.bpk")), "head.v2");
        assert_eq!(bare_stem(Path::new(".pkl")), ".pkl");
        assert_eq!(default_path(&["weights", "x.bpk"]), Path::new("output/weights/x.bpk"));
        assert_eq!((thousands(5_435_686), thousands(999)), ("5,435,686".into(), "999".into()));
    }
}
