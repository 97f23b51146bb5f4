//! The prepared GPU check's scripts (`scripts/gpu-check.sh`, `scripts/gpu-bundle.sh`,
//! docs/gpu.md): they parse, refuse a bad command line, and refuse to run without the binaries
//! they measure — with the fix in the message. Running the check itself takes the release
//! binaries and minutes; its CPU half and its GPU half on lavapipe were run by hand (see the
//! issue's note), not here.

use std::path::{Path, PathBuf};
use std::process::Command;

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts").join(name)
}

fn has_bash() -> bool {
    Command::new("bash").arg("--version").output().is_ok_and(|o| o.status.success())
}

#[test]
fn gpu_scripts_parse_and_refuse_what_they_cannot_run() {
    assert!(has_bash(), "bash is needed to run the GPU check");
    for name in ["gpu-check.sh", "gpu-bundle.sh"] {
        let out = Command::new("bash").arg("-n").arg(script(name)).output().unwrap();
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
    }
    // no output folder, or an unknown flag: the usage, exit 2
    for args in [vec![], vec!["out", "--fast"]] {
        let out = Command::new("bash").arg(script("gpu-check.sh")).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).starts_with("usage: "), "{args:?}");
    }
    // from a source tree whose release binaries are not built: exit 2, naming the fix
    let empty = grouprec_tests::scratch("gpu-check", "no-binaries");
    let out = Command::new("bash")
        .arg(script("gpu-check.sh"))
        .arg(empty.join("out"))
        .env("CARGO_TARGET_DIR", &empty)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("missing") && stderr.contains("scripts/gpu-bundle.sh"), "{stderr}");
    std::fs::remove_dir_all(&empty).unwrap();
}
