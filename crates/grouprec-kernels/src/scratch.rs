//! Scratch buffers reused across calls, one set per thread.
//!
//! Every buffer the kernels take from here is fully overwritten before it is read, so a
//! reused one needs no zeroing — what a fresh `vec!` of tens of MB would cost in page faults
//! and memset on every layer. A buffer keeps the size of the largest layer its thread has
//! run (for YOLOX-X at 800×1440 about 110 MB on the calling thread, 1 MB per worker).

/// Runs `f` on this thread's buffer `key`, grown to at least `len` elements.
pub(crate) fn with_scratch<R>(
    key: &'static std::thread::LocalKey<std::cell::RefCell<Vec<f32>>>,
    len: usize,
    f: impl FnOnce(&mut [f32]) -> R,
) -> R {
    let mut buf = key.with(|b| std::mem::take(&mut *b.borrow_mut()));
    if buf.len() < len {
        buf.resize(len, 0.0);
    }
    let result = f(&mut buf[..len]);
    key.with(|b| *b.borrow_mut() = buf);
    result
}

thread_local! {
    /// Columns of the im2col path.
    pub(crate) static COLUMNS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Transformed Winograd weights.
    pub(crate) static WEIGHTS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Transformed Winograd input tiles.
    pub(crate) static INPUT: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Per-thread Winograd products.
    pub(crate) static PRODUCTS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}
