//! Each rebuilt fixture against the original file (where a full copy has it) and against its
//! committed hash; a wrong cache file is rebuilt, a wrong rebuild is an error naming both
//! hashes.

use super::*;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("grouprec-reference-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn source_dir() -> PathBuf {
    reference_dir()
}

/// Byte for byte the file the official code wrote: its SHA-256, and the file itself when the
/// reference folder is a full copy.
#[test]
fn every_rebuilt_fixture_is_the_original_file() {
    for fixture in &REBUILT {
        let bytes = build(fixture, &source_dir().join(fixture.source))
            .unwrap_or_else(|e| panic!("{}: {e}", fixture.name));
        assert_eq!(sha256_hex(&bytes), fixture.sha256, "{}", fixture.name);
        if let Ok(original) = std::fs::read(source_dir().join(fixture.name)) {
            assert!(original == bytes, "{} differs from the original", fixture.name);
        }
    }
}

#[test]
fn the_hashes_are_sha256() {
    // FIPS 180-2's example.
    assert_eq!(
        sha256_hex(b"abc"),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
}

#[test]
fn a_wrong_cache_file_is_rebuilt() {
    let dir = scratch("cache");
    let fixture = &REBUILT[1];
    let source = source_dir().join(fixture.source);
    let path = dir.join(fixture.name);
    for wrong in [b"not the weights".to_vec(), Vec::new()] {
        std::fs::write(&path, &wrong).expect("write");
        assert_eq!(ensure(fixture, &source, &path).expect("rebuilt"), path);
        let bytes = std::fs::read(&path).expect("read");
        assert_eq!(sha256_hex(&bytes), fixture.sha256);
    }
    // Absent: written.
    std::fs::remove_file(&path).expect("remove");
    ensure(fixture, &source, &path).expect("rebuilt");
    assert_eq!(sha256_hex(&std::fs::read(&path).expect("read")), fixture.sha256);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rebuild_that_is_not_the_original_is_an_error_naming_both_hashes() {
    let wrong = Rebuilt { sha256: "00ff", ..REBUILT[1] };
    let source = source_dir().join(wrong.source);
    let err = build(&wrong, &source).expect_err("a different hash must fail");
    let text = err.to_string();
    assert!(matches!(err, ReferenceError::Mismatch { .. }), "{text}");
    assert!(text.contains("00ff") && text.contains(REBUILT[1].sha256), "{text}");
    assert!(text.contains(wrong.name) && text.contains(&source.display().to_string()), "{text}");
    // Nothing is written under a wrong hash.
    let dir = scratch("mismatch");
    let path = dir.join(wrong.name);
    assert!(ensure(&wrong, &source, &path).is_err());
    assert!(!path.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// (A valid cache file needs no source: it is named after the hash it is checked against.)
#[test]
fn a_missing_source_is_an_error_naming_it() {
    let dir = scratch("no-source");
    let fixture = &REBUILT[0];
    let err = ensure(fixture, &dir.join(fixture.source), &dir.join(fixture.name))
        .expect_err("no npz there");
    assert!(err.to_string().contains("smpl_synthetic.npz"), "{err}");
    // A file that is not rebuilt comes back as its path, for the caller to report.
    assert_eq!(reference_file(&dir, "other.bin").expect("path"), dir.join("other.bin"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_present_file_is_taken_as_it_is() {
    let dir = scratch("present");
    std::fs::write(dir.join("smpl_synthetic.pkl"), b"x").expect("write");
    assert_eq!(
        reference_file(&dir, "smpl_synthetic.pkl").expect("path"),
        dir.join("smpl_synthetic.pkl")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn rebuilt_files_land_in_the_cache_under_their_hash() {
    let path = rebuilt(&REBUILT[0], &source_dir()).expect("rebuilt");
    assert!(path.starts_with(cache_dir()), "{}", path.display());
    assert!(path.to_string_lossy().ends_with("-smpl_synthetic.pkl"), "{}", path.display());
    assert_eq!(sha256_hex(&std::fs::read(&path).expect("read")), REBUILT[0].sha256);
    assert_eq!(rebuilt(&REBUILT[0], &source_dir()).expect("again"), path);
}
