//! Test hooks: lower limits and injected Vulkan failures, so that the tests can reach the paths
//! a real device rarely takes. Hidden from the documentation.

use super::vulkan::vulkan_error;
use crate::error::Result;
use ash::vk;
use std::cell::Cell;

/// Limits to use instead of the device's (lower only), to exercise chunking on small meshes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LimitOverrides {
    /// Use at most this `maxStorageBufferRange` (bytes).
    pub max_storage_buffer_range: Option<u32>,
    /// Use at most this many workgroups per dispatch.
    pub max_work_group_count: Option<u32>,
    /// Standalone path: device-local buffers with staging copies even when memory is host-visible.
    pub force_staging: bool,
    /// Test hook: make one Vulkan call fail, to exercise error paths and teardown.
    #[doc(hidden)]
    pub fault: Option<InjectedFault>,
    /// Test hook: behave like a device with only this many bytes for one run: an allocation
    /// that would pass it fails with `ERROR_OUT_OF_DEVICE_MEMORY` (see [`super::chunks`]).
    #[doc(hidden)]
    pub device_memory: Option<u64>,
    /// Test hook: file each vertex's corners in its adjacency row back to front, the order a
    /// GPU that ran the invocations in reverse would leave, so the sort that follows is tested
    /// even on a device (lavapipe) that leaves the rows in order.
    #[doc(hidden)]
    pub reverse_adjacency_rows: bool,
}

/// Where an [`InjectedFault`] strikes (a test hook).
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultPoint {
    /// The `nth` memory allocation of a run (0-based).
    Allocation,
    /// The queue submit (standalone path).
    Submit,
    /// The fence wait, after the work really finished, so teardown stays valid.
    Wait,
}

/// A Vulkan failure to simulate: `result` (for example `ERROR_DEVICE_LOST` or
/// `ERROR_OUT_OF_DEVICE_MEMORY`) returned at `point` (a test hook).
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedFault {
    /// Which call fails.
    pub point: FaultPoint,
    /// Which occurrence of it (0-based; only allocations have more than one).
    pub nth: u32,
    /// The result it returns.
    pub result: vk::Result,
}

/// The fault plan of one run and how many allocations it has made.
#[derive(Default)]
pub(super) struct Faults {
    pub(super) plan: Option<InjectedFault>,
    pub(super) allocations: Cell<u32>,
    pub(super) budget: Option<u64>,
    pub(super) allocated: Cell<u64>,
}

impl Faults {
    pub(super) fn check(&self, point: FaultPoint, occurrence: u32, call: &str) -> Result<()> {
        match self.plan {
            Some(f) if f.point == point && f.nth == occurrence => {
                Err(vulkan_error(&format!("{call} (injected)"), f.result))
            }
            _ => Ok(()),
        }
    }
}
