//! Golden comparisons against the official PyTorch implementation: one row per golden file and
//! output key, relative L2 error against its tolerance — the code behind both
//! `grouprec parity` and the test suite, so the two can never disagree.
#![warn(missing_docs)]

mod check_bytetrack;
mod check_crops;
mod check_full_models;
mod check_geometry;
mod check_images;
mod check_losses;
mod check_metrics;
mod check_relation_head;
mod check_sahi;
mod check_smpl;
mod check_training;
mod check_yolox;
pub mod formula;
mod golden;
mod report;

pub use check_bytetrack::{BYTETRACK_TOLERANCE, golden_detections};
pub use check_full_models::{FULL_MODEL_TOLERANCE, formula_model, manifest};
pub use check_images::IMAGE_TOLERANCE;
pub use check_sahi::{SAHI_TOLERANCE, golden_boxes};
pub use check_yolox::{
    YOLOX_MANIFEST, YOLOX_NETWORK_TOLERANCE, YOLOX_NMS_TOLERANCE, YOLOX_PREPROC_TOLERANCE,
    yolox_formula_model,
};

use std::path::{Path, PathBuf};

use burn::prelude::Device;
use grouprec_device::FloatPrecision;

pub use golden::{Golden, GoldenTensor};
pub use report::{ParityReport, ParityRow, precision_floor, relative_l2};

pub use grouprec_reference::{
    REFERENCE_DIR_ENV, ReferenceError, reference_dir, reference_file, workspace_reference_dir,
};

/// What can stop a parity run before it produces rows.
#[derive(Debug, thiserror::Error)]
pub enum ParityError {
    /// The directory does not exist or cannot be listed.
    #[error("{path}: {source}")]
    Io {
        /// Directory or file concerned.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The fixture directory itself is missing: the usual case of an installed binary whose
    /// compile-time default no longer exists.
    #[error(
        "reference fixtures not found at {path}: pass `--reference DIR` or set \
         GROUPREC_REFERENCE_DIR to a copy of the source tree's tests/fixtures/reference"
    )]
    NoReference {
        /// The directory that was looked for.
        path: PathBuf,
    },
    /// A golden file is malformed or lacks a key.
    #[error("{file}: {reason}")]
    Golden {
        /// Golden file.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// A body-model file the golden needs could not be loaded.
    #[error(transparent)]
    Smpl(#[from] grouprec_smpl::SmplError),
    /// A fixture the clone does not carry could not be rebuilt.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The device cannot be made (not compiled in, no driver, precision unsupported).
    #[error("{0}")]
    Device(String),
}

/// A golden this crate knows how to check, by file stem.
struct Check {
    stem: &'static str,
    run: fn(&Golden, &Path, &Device) -> Result<Vec<ParityRow>, ParityError>,
}

const CHECKS: [Check; 13] = [
    Check { stem: "smpl_golden", run: check_smpl::check },
    Check { stem: "geometry_golden", run: check_geometry::check },
    Check { stem: "losses_golden", run: check_losses::check },
    Check { stem: "relation_head_golden", run: check_relation_head::check },
    Check { stem: "relation_hrnet_w48_golden", run: check_full_models::check_relation },
    Check { stem: "relation_joint_resnet50_golden", run: check_full_models::check_relation_joint },
    Check { stem: "metrics_golden", run: check_metrics::check },
    Check { stem: "crops_golden", run: check_crops::check },
    Check { stem: "yolox_golden", run: check_yolox::check },
    Check { stem: "sahi_golden", run: check_sahi::check },
    Check { stem: "image_decode_golden", run: check_images::check },
    Check { stem: "training_golden", run: check_training::check },
    Check { stem: "bytetrack_golden", run: check_bytetrack::check },
];

/// Runs every known golden present in `dir`, and in its immediate subfolders, on `device`.
///
/// A golden in a subfolder (e.g. `images/image_decode_golden.safetensors`) is checked against
/// the files of that subfolder. Body-model files (`smpl_synthetic.pkl`, `.npz`, the
/// regressors) are taken from the golden's folder when present, else from [`reference_dir`];
/// the ones a clone does not carry are rebuilt ([`reference_file`]).
/// Golden files (`*_golden.safetensors`) that are not known yet are listed in
/// [`ParityReport::skipped`] (with their subfolder).
pub fn run(dir: &Path, device: &Device) -> Result<ParityReport, ParityError> {
    run_in(dir, device, &RunOptions::default())
}

/// What [`run_in`] checks and how.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunOptions {
    /// The float type `device` computes in ([`grouprec_device::device_in`]).
    pub precision: FloatPrecision,
    /// Only these goldens (file stems, e.g. `smpl_golden`); empty: every golden.
    pub only: Vec<String>,
}

/// A parity run on a named device, as `grouprec parity` prints it.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedRun {
    /// `parity against DIR on DEVICE [in PRECISION (every tolerance at least FLOOR)]`.
    pub heading: String,
    /// The rows, tolerances already raised to the precision's floor ([`precision_floor`]).
    pub report: ParityReport,
}

/// [`run_in`] on the device `name` made in `options.precision`
/// ([`grouprec_device::device_in`]), with the precision's tolerance floor applied — the whole
/// of `grouprec parity` (and of `grouprec-bench parity`, which the GPU bundle carries).
pub fn run_named(
    dir: &Path,
    name: grouprec_device::DeviceName,
    options: &RunOptions,
) -> Result<NamedRun, ParityError> {
    let device = grouprec_device::device_in(name, options.precision)
        .map_err(|e| ParityError::Device(e.to_string()))?;
    let floor = precision_floor(options.precision);
    let report = run_in(dir, &device, options)?.with_tolerance_floor(floor);
    let heading = match options.precision {
        FloatPrecision::F32 => format!("parity against {} on {name}", dir.display()),
        float => format!(
            "parity against {} on {name} in {float} (every tolerance at least {floor:.1e})",
            dir.display()
        ),
    };
    Ok(NamedRun { heading, report })
}

/// Why a golden is not checked in a precision below f32, if it is not.
fn unchecked_in(stem: &str, precision: FloatPrecision) -> Option<&'static str> {
    (precision != FloatPrecision::F32 && stem == "training_golden").then_some(
        "training in half precision is not supported: without loss scaling the official \
         losses (60 × five terms) overflow it — the first gradient norm is inf",
    )
}

/// [`run`] with options: a `device` that computes in a lower precision (the caller widens the
/// tolerances: [`ParityReport::with_tolerance_floor`], [`precision_floor`]; below f32 the
/// training golden is listed as skipped, with the reason), or a subset of the goldens (an
/// unknown name in `only` is an error naming the known ones).
pub fn run_in(
    dir: &Path,
    device: &Device,
    options: &RunOptions,
) -> Result<ParityReport, ParityError> {
    if let Some(unknown) = options.only.iter().find(|s| !CHECKS.iter().any(|c| c.stem == **s)) {
        let known: Vec<&str> = CHECKS.iter().map(|c| c.stem).collect();
        return Err(ParityError::Golden {
            file: unknown.clone(),
            reason: format!("no such golden (known: {})", known.join(", ")),
        });
    }
    let list = |dir: &Path| {
        std::fs::read_dir(dir)
            .map(|entries| entries.flatten().collect::<Vec<_>>())
            .map_err(|source| ParityError::Io { path: dir.to_owned(), source })
    };
    if !dir.exists() {
        return Err(ParityError::NoReference { path: dir.to_owned() });
    }
    let mut report = ParityReport::default();
    let entries = list(dir)?;
    run_folder(dir, "", &entries, device, options, &mut report)?;
    let mut folders: Vec<PathBuf> =
        entries.iter().map(std::fs::DirEntry::path).filter(|p| p.is_dir()).collect();
    folders.sort();
    for folder in folders {
        let prefix = folder.file_name().map(|n| n.to_string_lossy().into_owned());
        let prefix = format!("{}/", prefix.unwrap_or_default());
        run_folder(&folder, &prefix, &list(&folder)?, device, options, &mut report)?;
    }
    Ok(report)
}

/// The goldens of one folder (not its subfolders) into `report`.
fn run_folder(
    dir: &Path,
    prefix: &str,
    entries: &[std::fs::DirEntry],
    device: &Device,
    options: &RunOptions,
    report: &mut ParityReport,
) -> Result<(), ParityError> {
    let precision = options.precision;
    let mut stems: Vec<String> = entries
        .iter()
        .filter(|e| !e.path().is_dir())
        .filter_map(|e| e.file_name().to_str().map(str::to_owned))
        .filter_map(|n| n.strip_suffix(".safetensors").map(str::to_owned))
        .filter(|n| n.ends_with("_golden"))
        .filter(|n| options.only.is_empty() || options.only.contains(n))
        .collect();
    stems.sort();
    for stem in stems {
        match (CHECKS.iter().find(|c| c.stem == stem), unchecked_in(&stem, precision)) {
            (Some(_), Some(why)) => {
                report.skipped.push(format!("{prefix}{stem} (in {precision}: {why})"));
            }
            (Some(check), None) => {
                let golden = Golden::open(&dir.join(format!("{stem}.safetensors")))?;
                report.rows.extend((check.run)(&golden, dir, device)?);
            }
            (None, _) => report.skipped.push(format!("{prefix}{stem} (not implemented yet)")),
        }
    }
    Ok(())
}

/// Finds a body-model side file: in `dir` if present, else in the default reference dir; a
/// fixture rebuilt from another ([`grouprec_reference::REBUILT`]) is rebuilt from the folder
/// that has its source.
pub(crate) fn side_file(dir: &Path, name: &str) -> Result<PathBuf, ParityError> {
    let source = grouprec_reference::REBUILT.iter().find(|r| r.name == name).map(|r| r.source);
    let here = dir.join(name).exists() || source.is_some_and(|s| dir.join(s).exists());
    let from = if here { dir.to_owned() } else { reference_dir() };
    Ok(reference_file(&from, name)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed fixtures are found with nothing beside the clone and no variable set: a
    /// clone alone passes its tests.
    #[test]
    fn the_default_is_the_committed_copy_in_the_workspace() {
        let dir = workspace_reference_dir();
        let root = std::fs::canonicalize(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
            .expect("the workspace root exists");
        assert_eq!(dir, root.join("tests/fixtures/reference"));
        assert!(dir.join("smpl_golden.safetensors").is_file(), "{}", dir.display());
        assert!(dir.join("images/image_decode_golden.safetensors").is_file(), "{}", dir.display());
        if std::env::var_os(REFERENCE_DIR_ENV).is_none_or(|v| v.is_empty()) {
            assert_eq!(reference_dir(), dir);
        }
    }

    /// `only` selects goldens by stem; a name that is no golden is refused with the list.
    #[test]
    fn only_runs_the_named_goldens() {
        let dir = workspace_reference_dir();
        let only = |names: &[&str]| RunOptions {
            only: names.iter().map(|s| (*s).to_owned()).collect(),
            ..RunOptions::default()
        };
        let report = run_in(&dir, &Device::flex(), &only(&["geometry_golden"])).expect("geometry");
        assert!(!report.rows.is_empty() && report.all_pass());
        assert!(report.rows.iter().all(|r| r.golden.starts_with("geometry_golden")));
        let err = run_in(&dir, &Device::flex(), &only(&["smpl"])).err().map(|e| e.to_string());
        assert!(
            err.as_deref()
                .is_some_and(|e| e.starts_with("smpl: no such golden (known: smpl_golden, ")),
            "{err:?}"
        );
    }

    #[test]
    fn a_missing_directory_names_the_flag_and_the_variable() {
        let missing = std::env::temp_dir().join("grouprec-parity-no-such-reference-dir");
        let Err(err) = run(&missing, &Device::flex()) else { panic!("a missing folder must fail") };
        let text = err.to_string();
        assert!(matches!(err, ParityError::NoReference { .. }), "{text}");
        assert!(text.contains(&missing.display().to_string()), "{text}");
        assert!(text.contains("--reference DIR") && text.contains(REFERENCE_DIR_ENV), "{text}");
    }
}
