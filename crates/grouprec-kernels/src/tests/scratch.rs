//! The per-thread scratch buffers are freed on request.

use super::*;

/// A Winograd layer whose schedule ([`crate::winograd::Schedule::TileRows`]) keeps the
/// transformed weights on the calling thread and the tile blocks on the pool's workers.
fn winograd_layer() -> (burn::nn::conv::Conv2d, Tensor<4>) {
    let device = grouprec_device::flex();
    let conv = layer([16, 16], 1, pad(1), false, &device);
    (conv, tensor([4, 16, 32, 32], 5, &device))
}

#[test]
fn release_scratch_frees_the_calling_threads_buffers() {
    let (conv, x) = winograd_layer();
    with_kernels(Kernels::All, || {
        assert_eq!(route(&conv, &x), Route::Winograd);
        let _ = conv2d(&conv, x);
    });
    let held = scratch_bytes();
    // The weights' transform: 16 × 36 × 16 floats at least.
    assert!(held >= 16 * 36 * 16 * 4, "{held} bytes held");
    assert_eq!(release_scratch(), held);
    assert_eq!(scratch_bytes(), 0);
    assert_eq!(release_scratch(), 0);
}

#[test]
fn release_scratch_in_pool_frees_every_workers_buffers() {
    // A pool of its own, so that no other test's kernels refill its workers' buffers.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("a thread pool");
    pool.install(|| {
        let (conv, x) = winograd_layer();
        with_kernels(Kernels::All, || {
            let _ = conv2d(&conv, x);
        });
        // `install` runs this on one of the pool's threads, so the broadcast covers it.
        let held: usize = rayon::broadcast(|_| scratch_bytes()).into_iter().sum();
        assert!(held >= 16 * 36 * 16 * 4, "{held} bytes held");
        assert_eq!(release_scratch_in_pool(), held);
        assert_eq!(rayon::broadcast(|_| scratch_bytes()), vec![0, 0]);
    });
}
