//! `grouprec parity` and the tests share this entry point: every known golden passes.

use grouprec_tests::{devices, reference_dir};

#[test]
fn every_known_golden_passes_on_each_cpu_backend() {
    for (name, device) in devices() {
        let report = grouprec_parity::run(&reference_dir(), &device).unwrap();
        assert_every_golden_passes(&name.to_string(), &report);
    }
}

fn assert_every_golden_passes(name: &str, report: &grouprec_parity::ParityReport) {
    println!("{name}:\n{report}");
    let expected = [
        "smpl_golden[pkl]",
        "smpl_golden[npz]",
        "geometry_golden",
        "training_golden",
        "sahi_golden",
    ];
    for golden in expected {
        assert!(report.rows.iter().any(|r| r.golden == golden), "{name}: no rows for {golden}");
    }
    assert!(report.all_pass(), "{name}: failures {:?}", report.failures());
}

#[test]
fn every_known_golden_passes_under_the_burn_fallback() {
    // burn's operations everywhere, the host kernels off: the goldens hold for the fallback
    // every tracked, non-flex or unusual-shaped input takes. On ndarray the rule leaves the
    // host kernels off already, so flex is the run that differs from the one above.
    let device = grouprec_device::flex();
    let report = grouprec_kernels::with_kernels(grouprec_kernels::Kernels::BurnOnly, || {
        grouprec_parity::run(&reference_dir(), &device).unwrap()
    });
    assert_every_golden_passes("flex, burn's operations", &report);
}

#[test]
fn missing_directory_is_an_error() {
    let (_, device) = devices().into_iter().next().unwrap();
    let err = grouprec_parity::run(std::path::Path::new("/nonexistent/dir"), &device).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/dir"), "{err}");
}
