//! The device memory one mesh's passes work in, owned by the engine and reused mesh after mesh:
//! one buffer (vertex words, then face words) and one descriptor set, so recording a mesh
//! allocates nothing.

use super::final_vertices::{FINAL_BINDINGS, FINAL_SETS};
use super::shared::Shared;
use super::testing::Faults;
use super::vulkan::vulkan_error;
use super::vulkan::{CHUNK, DESCRIPTORS, PARTS};
use crate::error::Result;
use crate::Algorithm;
use ash::vk;
use std::sync::atomic::Ordering;
use std::sync::Arc;

/// The largest mesh a [`Scratch`] serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScratchCapacity {
    /// The algorithm it is sized for (mikktspace needs more face words than lengyel).
    pub algorithm: Algorithm,
    /// Vertices of the largest mesh.
    pub vertices: u32,
    /// Triangles of the largest mesh.
    pub triangles: u32,
}

/// Scratch memory for [`TangentPipelines::record`](super::TangentPipelines::record): one device
/// allocation and one descriptor pool, made once, used by one recorded mesh at a time.
///
/// Recording makes it *pending*; [`Scratch::retire`] (an `unsafe fn`: the engine states that the
/// command buffer has completed) makes it usable again. Recording a pending scratch is an error.
/// Dropping a retired scratch frees its memory; dropping a pending one leaks it, with the
/// pipelines it uses, rather than destroy objects the GPU may still use. `Send` and `Sync`: it
/// can be recorded on one thread and retired and dropped on another.
pub struct Scratch {
    pub(super) shared: Arc<Shared>,
    pub(super) buffer: vk::Buffer,
    memory: vk::DeviceMemory,
    descriptor_pool: vk::DescriptorPool,
    pub(super) set: vk::DescriptorSet,
    /// The final-vertices pass's sets, one per dispatch it can record.
    pub(super) final_sets: Vec<vk::DescriptorSet>,
    /// Words of the vertex region, at offset 0.
    pub(super) vertex_words: u64,
    /// Words of the face region.
    pub(super) face_words: u64,
    /// Byte offset of the face region (aligned for a storage-buffer binding).
    pub(super) face_offset: u64,
    /// Recorded and not yet retired.
    pub(super) pending: bool,
}

impl Scratch {
    /// Allocates the scratch of `capacity` on `shared`'s device.
    pub(super) fn new(
        shared: &Arc<Shared>,
        capacity: ScratchCapacity,
        faults: &Faults,
    ) -> Result<Self> {
        let layout = ScratchLayout::new(
            capacity.algorithm,
            capacity.vertices.max(1) as u64,
            capacity.triangles.max(1) as u64,
        );
        let alignment = shared.limits.min_storage_buffer_offset_alignment.max(4);
        let face_offset = (4 * layout.vertex_words).div_ceil(alignment) * alignment;
        let allocation = shared.allocate(
            face_offset + 4 * layout.face_words,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            vk::MemoryPropertyFlags::DEVICE_LOCAL,
            faults,
        )?;
        let mut scratch = Scratch {
            shared: Arc::clone(shared),
            buffer: allocation.buffer,
            memory: allocation.memory,
            descriptor_pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
            final_sets: Vec::new(),
            vertex_words: layout.vertex_words,
            face_words: layout.face_words,
            face_offset,
            pending: false,
        };
        // On error `scratch` is dropped (not pending) and frees what was made.
        let final_descriptors = (FINAL_SETS * FINAL_BINDINGS * PARTS) as u32;
        let pool_sizes = [vk::DescriptorPoolSize::default()
            .ty(vk::DescriptorType::STORAGE_BUFFER)
            .descriptor_count(DESCRIPTORS + final_descriptors)];
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1 + FINAL_SETS as u32)
            .pool_sizes(&pool_sizes);
        let device = &shared.device;
        // SAFETY: valid create info; the pool is destroyed in Drop.
        scratch.descriptor_pool = unsafe { device.create_descriptor_pool(&pool_info, None) }
            .map_err(|e| vulkan_error("vkCreateDescriptorPool", e))?;
        shared.live_objects.fetch_add(1, Ordering::Relaxed);
        let set_layouts = [shared.set_layout()];
        let set_info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(scratch.descriptor_pool)
            .set_layouts(&set_layouts);
        // SAFETY: the pool was sized for one set of this layout.
        scratch.set = unsafe { device.allocate_descriptor_sets(&set_info) }
            .map_err(|e| vulkan_error("vkAllocateDescriptorSets", e))?[0];
        let final_layouts = [shared.final_pass.set_layout; FINAL_SETS];
        let final_info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(scratch.descriptor_pool)
            .set_layouts(&final_layouts);
        // SAFETY: the pool was sized for these sets as well.
        scratch.final_sets = unsafe { device.allocate_descriptor_sets(&final_info) }
            .map_err(|e| vulkan_error("vkAllocateDescriptorSets", e))?;
        Ok(scratch)
    }

    /// Whether a recording uses it and it has not been retired.
    pub fn is_pending(&self) -> bool {
        self.pending
    }

    /// Marks the scratch free for the next [`TangentPipelines::record`](super::TangentPipelines::record).
    ///
    /// # Safety
    /// Every command buffer recorded with this scratch since it was last retired has completed
    /// execution (a fence or timeline semaphore says so), or will never run (it was reset or
    /// freed without being submitted, or its submission failed).
    pub unsafe fn retire(&mut self) {
        self.pending = false;
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if self.pending {
            // The GPU may still use the buffer, the set and the pipelines: leak them all (the
            // extra reference keeps `Shared` forever) rather than destroy them under it.
            std::mem::forget(Arc::clone(&self.shared));
            return;
        }
        let device = &self.shared.device;
        if self.descriptor_pool != vk::DescriptorPool::null() {
            // SAFETY: the pool is ours and, the scratch being retired, no pending command
            // uses its set.
            unsafe { device.destroy_descriptor_pool(self.descriptor_pool, None) };
            self.shared.live_objects.fetch_sub(1, Ordering::Relaxed);
        }
        self.shared.free(super::memory::Allocation {
            buffer: self.buffer,
            memory: self.memory,
            size: 0,
            mapped: std::ptr::null_mut(),
        });
    }
}

/// Sizes of the two scratch regions, in words; the layout is in `shaders/common.glsl`.
pub(super) struct ScratchLayout {
    pub(super) vertex_words: u64,
    pub(super) face_words: u64,
}

impl ScratchLayout {
    pub(super) fn new(algorithm: Algorithm, vertices: u64, faces: u64) -> Self {
        let chunks = (vertices + 1).div_ceil(CHUNK);
        ScratchLayout {
            // The last 4 words: the input check's reports (`PROBLEMS` in the shaders).
            vertex_words: 14 * vertices + 2 + chunks + 4,
            face_words: algorithm.descriptor().gpu.face_words * faces,
        }
    }
}
