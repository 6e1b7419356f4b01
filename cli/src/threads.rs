//! The worker threads of the command line: how many an address-space limit leaves room for,
//! and their heaps reserved before any memory check counts on them. (Process policy: the
//! library starts no thread of its own choosing.)

/// Has each worker thread make its first allocation, once per process: with glibc that reserves
/// the thread's own heap (64 MiB of address space), which must happen before a check by
/// [`tbn::ensure_memory`], not after it. (A flag, not a `Once`: a worker blocked on a `Once` could
/// not take its part of the broadcast, and batches call this from inside the pool.)
pub(crate) fn touch_worker_heaps() {
    use std::sync::atomic::{AtomicBool, Ordering};
    static WORKER_HEAPS: AtomicBool = AtomicBool::new(false);
    // Claimed before the broadcast: a worker that waits for it takes other jobs meanwhile, and
    // one of those calling this again must not broadcast again (that nested once per file of a
    // batch until the stack overflowed).
    if !WORKER_HEAPS.swap(true, Ordering::Relaxed) {
        rayon::broadcast(|_| drop(std::hint::black_box(Box::new(0u8))));
    }
}

/// The address space each worker thread is given under a limit: its stack, and its own malloc
/// heap (64 MiB reserved with glibc) where the process was not started with one heap for all
/// threads, take up to a third of it; the rest is for its data.
const ADDRESS_SPACE_PER_WORKER: u64 = 192 << 20;

/// How many worker threads to start: `RAYON_NUM_THREADS` or the available cores, at most one
/// per 192 MiB of an address-space limit (at least one). Without the cap a
/// many-core machine under `ulimit -v` spends the whole limit on thread heaps, or cannot start
/// its threads at all.
pub(crate) fn worker_threads() -> usize {
    let wanted = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|value| value.parse::<usize>().ok())
        .filter(|&threads| threads > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    match tbn::address_space_limit() {
        Some(limit) => wanted.min((limit / ADDRESS_SPACE_PER_WORKER).max(1) as usize),
        None => wanted,
    }
}
