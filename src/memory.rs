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
