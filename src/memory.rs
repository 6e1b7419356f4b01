//! Host memory: checks that turn "the system refused memory" into [`Error::OutOfMemory`] before
//! a step starts, instead of an abort halfway through it, and the worker-thread count an
//! address-space limit (`ulimit -v`) leaves room for.

use crate::error::{Error, Result};

/// Checks that `bytes` of memory (an estimate of what a step allocates) can be had now, by
/// reserving and releasing them with headroom, so that a step too large for the address space
/// or the memory left fails with [`Error::OutOfMemory`] (naming `what`) before it starts.
///
/// The probe asks for three times the estimate, at most twice plus 8 MiB: estimates count a
/// step's arrays, not the per-thread pieces, the vectors that grow or the allocator's
/// fragmentation around them.
pub fn ensure_memory(bytes: usize, what: &str) -> Result<()> {
    let probe_bytes = bytes.saturating_mul(2).saturating_add(bytes.min(8 << 20));
    let mut probe: Vec<u8> = Vec::new();
    probe.try_reserve_exact(probe_bytes).map_err(|_| {
        Error::OutOfMemory(format!(
            "{what} needs about {} MiB, which the system refused",
            bytes.div_ceil(1 << 20)
        ))
    })
}

/// Has each worker thread make its first allocation, once per process: with glibc that reserves
/// the thread's own heap (64 MiB of address space), which must happen before a check by
/// [`ensure_memory`], not after it. (A flag, not a `Once`: a worker blocked on a `Once` could
/// not take its part of the broadcast, and batches call this from inside the pool.)
pub fn touch_worker_heaps() {
    #[cfg(feature = "parallel")]
    {
        use std::sync::atomic::{AtomicBool, Ordering};
        static WORKER_HEAPS: AtomicBool = AtomicBool::new(false);
        // Claimed before the broadcast: a worker that waits for it takes other jobs meanwhile,
        // and one of those calling this again must not broadcast again (that nested once per
        // file of a batch until the stack overflowed).
        if !WORKER_HEAPS.swap(true, Ordering::Relaxed) {
            rayon::broadcast(|_| drop(std::hint::black_box(Box::new(0u8))));
        }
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
pub fn worker_threads() -> usize {
    let wanted = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|value| value.parse::<usize>().ok())
        .filter(|&threads| threads > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    match address_space_limit() {
        Some(limit) => wanted.min((limit / ADDRESS_SPACE_PER_WORKER).max(1) as usize),
        None => wanted,
    }
}

/// This process's address-space limit (`ulimit -v`) in bytes, if it has one, from
/// `/proc/self/limits` (`Max address space  <soft>  <hard>  bytes`).
pub fn address_space_limit() -> Option<u64> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    line["Max address space".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_probe_names_the_step_and_its_estimate() {
        let error = ensure_memory(usize::MAX / 2, "the step").unwrap_err();
        assert!(matches!(error, Error::OutOfMemory(_)));
        let text = error.to_string();
        assert!(text.contains("the step needs about "), "{text}");
        assert!(ensure_memory(1 << 20, "a small step").is_ok());
    }
}
