//! The training golden: K steps of the official trainer replayed through `Trainer`. The real
//! golden passes (on both CPU backends, in `parity.rs` too); these tests check what the rows
//! cover and that a trainer or golden that departs fails them.

use std::path::PathBuf;

use grouprec_parity::{ParityReport, run};
use grouprec_tests::{Entry, devices, fixture, read_entries, write_entries};

const GOLDEN: &str = "training_golden.safetensors";

fn training_rows(report: &ParityReport) -> Vec<&grouprec_parity::ParityRow> {
    report.rows.iter().filter(|r| r.golden == "training_golden").collect()
}

/// A folder holding only a copy of the training golden with `edit` applied (the body model
/// and the checkpoint come from the reference folder).
fn edited_golden(label: &str, edit: impl Fn(&mut Vec<Entry>)) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-training-golden-{label}"));
    std::fs::create_dir_all(&dir).unwrap();
    let mut entries = read_entries(&fixture(GOLDEN));
    edit(&mut entries);
    write_entries(&dir.join(GOLDEN), &entries);
    dir
}

fn set_scalar(entries: &mut [Entry], key: &str, value: f32) {
    let e = entries.iter_mut().find(|e| e.0 == key).unwrap_or_else(|| panic!("no {key}"));
    e.3 = value.to_le_bytes().to_vec();
}

#[test]
fn every_step_term_gradient_and_delta_is_compared() {
    let (_, device) = devices().into_iter().next().unwrap();
    let dir = edited_golden("copy", |_| {});
    let report = run(&dir, &device).unwrap();
    let rows = training_rows(&report);
    let count = |prefix: &str| rows.iter().filter(|r| r.key.starts_with(prefix)).count();
    // 3 steps × (7 loss values + lr + weight decay); 196 parameters with a gradient (norm and
    // head each); 216 network tensors, 20 of them without gradient (one exact row each).
    assert_eq!(count("step"), 3 * 9);
    assert_eq!(count("grad0.norm."), 196);
    assert_eq!(count("grad0.head."), 196);
    assert_eq!(count("delta.norm."), 196);
    assert_eq!(count("delta.head."), 196);
    assert_eq!(count("delta.max_abs."), 20);
    assert_eq!(count("final."), 6);
    assert_eq!(count("gt.verts"), 1);
    assert!(report.all_pass(), "{:?}", report.failures());
    // The first step and every gradient keep the README's tolerances; an untouched parameter
    // must not move at all.
    for r in &rows {
        if r.key.starts_with("step0.") || r.key.ends_with(".lr") || r.key.ends_with(".weight_decay")
        {
            assert_eq!(r.tolerance, 1e-4, "{}", r.key);
        }
        if r.key.starts_with("grad0.") && !r.key.starts_with("grad0.unused") {
            assert_eq!(r.tolerance, 1e-3, "{}", r.key);
        }
        if r.key.starts_with("delta.max_abs.") {
            assert_eq!((r.error, r.tolerance), (0.0, 0.0), "{}", r.key);
        }
    }
}

#[test]
fn a_different_learning_rate_fails_the_schedule_and_the_losses() {
    let (_, device) = devices().into_iter().next().unwrap();
    // The run is read from the golden: a doubled lr drives the trainer at 2e-4 while the
    // recorded steps were taken at 1e-4.
    let dir = edited_golden("lr", |e| set_scalar(e, "config.lr", 2e-4));
    let report = run(&dir, &device).unwrap();
    let failed: Vec<&str> = report.failures().iter().map(|r| r.key.as_str()).collect();
    for key in ["step0.lr", "step1.lr", "step2.lr", "step1.loss.total", "step2.loss.total"] {
        assert!(failed.contains(&key), "{key} passes with a doubled lr: {failed:?}");
    }
    assert!(failed.iter().any(|k| k.starts_with("delta.norm.")), "{failed:?}");
}

#[test]
fn a_recorded_value_off_by_one_percent_fails_its_row() {
    let (_, device) = devices().into_iter().next().unwrap();
    let golden = read_entries(&fixture(GOLDEN));
    let value = |key: &str| {
        let e = golden.iter().find(|e| e.0 == key).unwrap();
        f32::from_le_bytes(e.3[..4].try_into().unwrap())
    };
    // The crowd term of the last step has the widest measured noise floor of the losses.
    let key = "step2.loss.plane_loss";
    let dir = edited_golden("plane", |e| set_scalar(e, key, value(key) * 1.01));
    let report = run(&dir, &device).unwrap();
    let row = report.rows.iter().find(|r| r.key == key).unwrap();
    assert!(!row.pass(), "{row:?}");
    assert_eq!(report.failures().len(), 1, "{:?}", report.failures());
}

#[test]
fn a_golden_with_another_set_of_gradient_less_parameters_is_an_error() {
    let (_, device) = devices().into_iter().next().unwrap();
    let dir = edited_golden("unused", |e| {
        let mut extra = e.iter().find(|e| e.0.starts_with("grad0.unused.")).unwrap().clone();
        extra.0 = "grad0.unused.head.1.weight".into();
        e.push(extra);
        e.sort_by(|a, b| a.0.cmp(&b.0));
    });
    let err = run(&dir, &device).unwrap_err().to_string();
    assert!(err.contains("head.1.weight") && err.contains("without gradient"), "{err}");
}
