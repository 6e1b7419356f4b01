//! Host memory: checks that turn "the system refused memory" into [`Error::OutOfMemory`] before
//! a step starts, instead of an abort halfway through it, and the address-space limit
//! (`ulimit -v`) the Vulkan context checks before it loads a driver.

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

/// The address space one new thread takes before any of its own code runs: its stack (2 MiB,
/// Rust's default and rayon's, with a guard page) and the signal stack the standard library
/// maps inside the new thread, with room to spare. That second mapping, refused, aborts the
/// process (the thread cannot even unwind), and under an address-space limit the first one can
/// fit where the second no longer does.
const THREAD_ADDRESS_SPACE: usize = (2 << 20) + (256 << 10);

/// Under an address-space limit, checks that `threads` more threads can start by reserving and
/// releasing 2.25 MiB for each (its 2 MiB stack and the signal stack the standard library maps
/// inside the new thread, a mapping whose refusal aborts the process), so that a limit too
/// tight for them gives [`Error::OutOfMemory`] (naming `what`) instead of an abort. Without a
/// limit, `Ok`. A check, not a reservation: nothing else may allocate between it and the start.
pub fn ensure_room_for_threads(threads: usize, what: &str) -> Result<()> {
    if address_space_limit().is_none() {
        return Ok(());
    }
    let mut probe: Vec<u8> = Vec::new();
    probe
        .try_reserve_exact(threads.saturating_mul(THREAD_ADDRESS_SPACE))
        .map_err(|_| Error::OutOfMemory(format!("no room to start {what}")))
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
