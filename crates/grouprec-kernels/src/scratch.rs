//! Scratch buffers reused across calls, one set per thread.
//!
//! Every buffer the kernels take from here is fully overwritten before it is read, so a
//! reused one needs no zeroing — what a fresh `vec!` of tens of MB would cost in page faults
//! and memset on every layer. A buffer keeps the size of the largest layer its thread has
//! run until [`release_scratch`] (this thread) or [`release_scratch_in_pool`] (every thread
//! of the rayon pool) frees it: the calling thread holds the largest buffers (the whole
//! transformed input or weights of a layer), each worker its cache-sized blocks.

use std::cell::RefCell;
use std::thread::LocalKey;

type Buffer = RefCell<Vec<f32>>;

/// Runs `f` on this thread's buffer `key`, grown to at least `len` elements.
///
/// The buffer is out of its slot while `f` runs, so a release during `f` (a rayon job this
/// thread runs while it waits) finds the slot empty and the buffer survives the call.
pub(crate) fn with_scratch<R>(
    key: &'static LocalKey<Buffer>,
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
    pub(crate) static COLUMNS: Buffer = const { RefCell::new(Vec::new()) };
    /// Transformed Winograd weights.
    pub(crate) static WEIGHTS: Buffer = const { RefCell::new(Vec::new()) };
    /// Transformed Winograd input tiles.
    pub(crate) static INPUT: Buffer = const { RefCell::new(Vec::new()) };
    /// Per-thread Winograd products.
    pub(crate) static PRODUCTS: Buffer = const { RefCell::new(Vec::new()) };
}

/// Every buffer of a thread.
const BUFFERS: [&LocalKey<Buffer>; 4] = [&COLUMNS, &WEIGHTS, &INPUT, &PRODUCTS];

/// The bytes of scratch memory the calling thread holds (allocated capacity).
pub fn scratch_bytes() -> usize {
    BUFFERS.iter().map(|key| key.with(|b| b.borrow().capacity())).sum::<usize>() * size_of::<f32>()
}

/// Frees the calling thread's scratch buffers and returns the bytes freed. The next kernel
/// on this thread allocates them again.
pub fn release_scratch() -> usize {
    let freed = scratch_bytes();
    for key in BUFFERS {
        key.with(|b| *b.borrow_mut() = Vec::new());
    }
    freed
}

/// [`release_scratch`] on the calling thread and on every thread of the current rayon pool
/// (the global pool, or the one whose `install` this runs in) — where the kernels' workers
/// keep theirs; returns the bytes freed in all. Blocks until every thread of the pool has
/// run it, so call it between kernels, not from inside one.
pub fn release_scratch_in_pool() -> usize {
    let here = release_scratch();
    // The calling thread may be one of the pool's own: it then runs its share once more,
    // freeing nothing the second time.
    here + rayon::broadcast(|_| release_scratch()).into_iter().sum::<usize>()
}
