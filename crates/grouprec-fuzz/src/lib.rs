//! Fuzz harnesses: each function feeds arbitrary bytes to one reader of the project and
//! returns normally whatever the bytes are — a panic, a hang or an unbounded allocation is
//! the only failure.
//!
//! The cargo-fuzz targets in `fuzz/` call these functions (see `fuzz/README.md`), and the
//! workspace tests (`tests/fuzz_replay.rs`) replay every file of `fuzz/corpus/<target>/` and
//! `fuzz/regressions/<target>/` through the same function, so a fresh CI machine (stable
//! toolchain, no instrumented build) still checks every input the fuzzer kept and every input
//! that once crashed. Harnesses whose reader takes a path write the bytes to a scratch file
//! of the process ([`scratch`]) first.
//!
//! Each reader family is a feature so that the pickle targets build without burn.

#[cfg(feature = "data")]
pub mod data;
#[cfg(feature = "pickle")]
pub mod pickle;
pub mod scratch;
#[cfg(feature = "smpl")]
pub mod smpl;
#[cfg(feature = "train")]
pub mod train;
#[cfg(feature = "weights")]
pub mod weights;

/// A harness: bytes in, nothing out.
pub type Harness = fn(&[u8]);

/// Every fuzz target (its name in `fuzz/`) with its harness, for the replay tests.
pub fn targets() -> Vec<(&'static str, Harness)> {
    #[allow(unused_mut)]
    let mut targets: Vec<(&'static str, Harness)> = Vec::new();
    #[cfg(feature = "pickle")]
    targets.extend([("pickle_raw", pickle::raw as Harness), ("pickle_grammar", pickle::grammar)]);
    #[cfg(feature = "full")]
    targets.extend([
        ("npy", npy as Harness),
        ("npz", smpl::npz),
        ("safetensors", safetensors),
        ("pkl_layouts", pkl_layouts),
        ("json", data::json),
        ("toml", train::toml),
        ("image", data::image),
        ("torch_checkpoint", weights::torch_checkpoint),
    ]);
    targets
}

/// `.npy` wherever it is read: the first byte picks a body-model regressor (grouprec-smpl) or
/// a dataset file (grouprec-data's own reader).
#[cfg(feature = "full")]
pub fn npy(bytes: &[u8]) {
    let Some((&which, rest)) = bytes.split_first() else { return };
    match which % 2 {
        0 => smpl::npy(rest),
        _ => data::npy(rest),
    }
}

/// Safetensors wherever it is read: the first byte picks the body model, a feature-cache
/// shard or model weights.
#[cfg(feature = "full")]
pub fn safetensors(bytes: &[u8]) {
    let Some((&which, rest)) = bytes.split_first() else { return };
    match which % 3 {
        0 => smpl::body_safetensors(rest),
        1 => data::feature_shard(rest),
        _ => weights::safetensors(rest),
    }
}

/// Pickled layouts: the first byte picks `SMPL_NEUTRAL.pkl` or an official annotation file.
#[cfg(feature = "full")]
pub fn pkl_layouts(bytes: &[u8]) {
    let Some((&which, rest)) = bytes.split_first() else { return };
    match which % 2 {
        0 => smpl::smpl_pkl(rest),
        _ => data::official_pkl(rest),
    }
}
