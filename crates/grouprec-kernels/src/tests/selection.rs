//! The [`Kernels`] selection: spellings, scopes, threads.

use super::*;

#[test]
fn every_selection_is_spelled_as_the_environment_variable_takes_it() {
    for kernels in Kernels::SETTINGS {
        assert_eq!(Kernels::parse(kernels.as_str()), Some(kernels));
        assert_eq!(kernels.to_string(), kernels.as_str());
    }
    assert_eq!(Kernels::parse(" burn\n"), Some(Kernels::BurnOnly));
    assert_eq!(Kernels::parse("winograd"), Some(Kernels::WinogradOnly));
    assert_eq!(Kernels::parse("Burn"), None);
    assert_eq!(Kernels::parse(""), None);
    assert_eq!(ENV_VAR, "GROUPREC_KERNELS");
    assert_eq!(
        Fallback::Disabled(Kernels::BurnOnly).to_string(),
        "host kernel off under the `burn` kernel selection"
    );
}

#[test]
fn scopes_nest_and_restore_the_selection_even_on_a_panic() {
    let outside = kernels();
    assert_eq!(outside, default_kernels());
    with_kernels(Kernels::BurnOnly, || {
        assert_eq!(kernels(), Kernels::BurnOnly);
        with_kernels(Kernels::Unfused, || assert_eq!(kernels(), Kernels::Unfused));
        assert_eq!(kernels(), Kernels::BurnOnly);
        let unwound = std::panic::catch_unwind(|| {
            with_kernels(Kernels::WinogradOnly, || panic!("inside the scope"));
        });
        assert!(unwound.is_err());
        assert_eq!(kernels(), Kernels::BurnOnly);
    });
    assert_eq!(kernels(), outside);
}

#[test]
fn a_scope_belongs_to_its_thread() {
    let device = grouprec_device::flex();
    let conv = layer([16, 16], 1, pad(1), false, &device);
    let x = tensor([1, 16, 8, 8], 5, &device);
    with_kernels(Kernels::BurnOnly, || {
        assert_eq!(route(&conv, &x), disabled(Kernels::BurnOnly));
        // Another thread has its own selection (the process default, here overridden again
        // so that the test does not depend on the environment).
        std::thread::scope(|s| {
            let other = s.spawn(|| {
                let unscoped = kernels();
                (unscoped, with_kernels(Kernels::All, || route(&conv, &x)))
            });
            let (unscoped, routed) = other.join().expect("the thread returns");
            assert_eq!(unscoped, default_kernels());
            assert_eq!(routed, Route::Winograd);
        });
        assert_eq!(kernels(), Kernels::BurnOnly);
    });
}
