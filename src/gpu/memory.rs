//! Device memory: the memory-type search and tbn's own allocations (scratch, staging).

use super::shared::Shared;
use super::testing::{FaultPoint, Faults};
use super::vulkan::vulkan_error;
use crate::error::{Error, Result};
use ash::vk;
use std::sync::atomic::Ordering;

/// One buffer with its memory, optionally persistently mapped.
#[derive(Clone, Copy)]
pub(super) struct Allocation {
    pub(super) buffer: vk::Buffer,
    pub(super) memory: vk::DeviceMemory,
    pub(super) size: u64,
    pub(super) mapped: *mut u8,
}

/// The first memory type of `properties` allowed by `type_bits` (a resource's
/// `VkMemoryRequirements::memoryTypeBits`) that has all of `flags`: the search the Vulkan
/// specification recommends (types are ordered by preference). tbn's allocations use it.
pub(crate) fn find_memory_type(
    properties: &vk::PhysicalDeviceMemoryProperties,
    type_bits: u32,
    flags: vk::MemoryPropertyFlags,
) -> Option<u32> {
    (0..properties
        .memory_type_count
        .min(vk::MAX_MEMORY_TYPES as u32))
        .find(|&i| {
            type_bits & (1 << i) != 0
                && properties.memory_types[i as usize]
                    .property_flags
                    .contains(flags)
        })
}

impl Shared {
    pub(super) fn memory_type(
        &self,
        type_bits: u32,
        flags: vk::MemoryPropertyFlags,
    ) -> Option<u32> {
        find_memory_type(&self.memory_properties, type_bits, flags)
    }

    /// A buffer of `size` bytes with its own memory of `flags`, mapped if host-visible; freed
    /// with [`Shared::free`].
    pub(super) fn allocate(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
        flags: vk::MemoryPropertyFlags,
        faults: &Faults,
    ) -> Result<Allocation> {
        let occurrence = faults.allocations.get();
        faults.allocations.set(occurrence + 1);
        faults.check(FaultPoint::Allocation, occurrence, "vkAllocateMemory")?;
        let allocated = faults.allocated.get() + size;
        if faults.budget.is_some_and(|budget| allocated > budget) {
            return Err(vulkan_error(
                &format!("vkAllocateMemory ({size} bytes, past the simulated device memory)"),
                vk::Result::ERROR_OUT_OF_DEVICE_MEMORY,
            ));
        }
        faults.allocated.set(allocated);
        let device = &self.device;
        let info = vk::BufferCreateInfo::default()
            .size(size.max(16))
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid create info; the buffer is destroyed by `free`.
        let buffer = unsafe { device.create_buffer(&info, None) }
            .map_err(|e| vulkan_error(&format!("vkCreateBuffer ({size} bytes)"), e))?;
        let mut allocation = Allocation {
            buffer,
            memory: vk::DeviceMemory::null(),
            size: size.max(16),
            mapped: std::ptr::null_mut(),
        };
        let result = (|| {
            // SAFETY: the buffer was just created on this device.
            let requirements = unsafe { device.get_buffer_memory_requirements(buffer) };
            let type_index = self
                .memory_type(requirements.memory_type_bits, flags)
                .ok_or_else(|| Error::Unsupported(format!("no memory type with {flags:?}")))?;
            let alloc_info = vk::MemoryAllocateInfo::default()
                .allocation_size(requirements.size)
                .memory_type_index(type_index);
            // SAFETY: valid allocation info; the memory is freed in `free`.
            allocation.memory =
                unsafe { device.allocate_memory(&alloc_info, None) }.map_err(|e| {
                    vulkan_error(
                        &format!("vkAllocateMemory ({} bytes)", requirements.size),
                        e,
                    )
                })?;
            self.live_objects.fetch_add(1, Ordering::Relaxed);
            // SAFETY: the memory satisfies the buffer's requirements and is bound once.
            unsafe { device.bind_buffer_memory(buffer, allocation.memory, 0) }
                .map_err(|e| vulkan_error("vkBindBufferMemory", e))?;
            if flags.contains(vk::MemoryPropertyFlags::HOST_VISIBLE) {
                // SAFETY: host-visible memory, mapped once for its life; vkFreeMemory unmaps it.
                allocation.mapped = unsafe {
                    device.map_memory(
                        allocation.memory,
                        0,
                        vk::WHOLE_SIZE,
                        vk::MemoryMapFlags::empty(),
                    )
                }
                .map_err(|e| vulkan_error("vkMapMemory", e))?
                    as *mut u8;
            }
            Ok(())
        })();
        match result {
            Ok(()) => Ok(allocation),
            Err(e) => {
                self.free(allocation);
                Err(e)
            }
        }
    }

    /// Destroys a buffer and frees its memory.
    pub(super) fn free(&self, allocation: Allocation) {
        // SAFETY: the buffer and memory were created on this device by `allocate` and no
        // pending work uses them (each owner's contract).
        unsafe {
            self.device.destroy_buffer(allocation.buffer, None);
            if allocation.memory != vk::DeviceMemory::null() {
                self.device.free_memory(allocation.memory, None);
                self.live_objects.fetch_sub(1, Ordering::Relaxed);
            }
        }
    }
}
