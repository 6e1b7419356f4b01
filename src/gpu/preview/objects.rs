//! The Vulkan objects of one preview render, each created by a method of [`Objects`] and all
//! destroyed together when it drops.

use super::Context;
use crate::error::{Error, Result};
use ash::vk;

/// Every Vulkan object of one render, destroyed in reverse order of creation.
pub(super) struct Objects<'a> {
    pub(super) device: &'a ash::Device,
    pub(super) buffers: Vec<(vk::Buffer, vk::DeviceMemory)>,
    pub(super) images: Vec<(vk::Image, vk::DeviceMemory, vk::ImageView)>,
    pub(super) sampler: vk::Sampler,
    pub(super) render_pass: vk::RenderPass,
    pub(super) framebuffer: vk::Framebuffer,
    pub(super) set_layout: vk::DescriptorSetLayout,
    pub(super) pipeline_layout: vk::PipelineLayout,
    pub(super) pipeline: vk::Pipeline,
    pub(super) descriptor_pool: vk::DescriptorPool,
    pub(super) command_pool: vk::CommandPool,
    pub(super) fence: vk::Fence,
}

impl Drop for Objects<'_> {
    fn drop(&mut self) {
        let d = self.device;
        // SAFETY: every object was created on this device by `render`, which waited for its
        // fence (or never submitted) before dropping; null handles are ignored by Vulkan.
        unsafe {
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.command_pool, None);
            d.destroy_descriptor_pool(self.descriptor_pool, None);
            d.destroy_pipeline(self.pipeline, None);
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
            d.destroy_framebuffer(self.framebuffer, None);
            d.destroy_render_pass(self.render_pass, None);
            d.destroy_sampler(self.sampler, None);
            for (image, memory, view) in self.images.drain(..).rev() {
                d.destroy_image_view(view, None);
                d.destroy_image(image, None);
                d.free_memory(memory, None);
            }
            for (buffer, memory) in self.buffers.drain(..).rev() {
                d.destroy_buffer(buffer, None);
                d.free_memory(memory, None);
            }
        }
    }
}

pub(super) fn vk_error(call: &str) -> impl Fn(vk::Result) -> Error + '_ {
    move |e| Error::Gpu(format!("{call}: {e}"))
}

impl Objects<'_> {
    fn memory_type(
        &self,
        context: &Context,
        bits: u32,
        flags: vk::MemoryPropertyFlags,
    ) -> Result<u32> {
        // SAFETY: the physical device belongs to the context's instance.
        let properties = unsafe {
            context
                .instance()
                .get_physical_device_memory_properties(context.physical_device())
        };
        crate::gpu::find_memory_type(&properties, bits, flags)
            .ok_or_else(|| Error::Gpu(format!("no memory type with {flags:?}")))
    }

    /// A host-visible buffer holding `bytes` (or `size` zero bytes when `bytes` is empty).
    pub(super) fn host_buffer(
        &mut self,
        context: &Context,
        usage: vk::BufferUsageFlags,
        bytes: &[u8],
        size: u64,
    ) -> Result<(vk::Buffer, *mut u8)> {
        let d = self.device;
        let size = size.max(bytes.len() as u64).max(16);
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid create info; the buffer is destroyed in Drop.
        let buffer = unsafe { d.create_buffer(&info, None) }.map_err(vk_error("vkCreateBuffer"))?;
        self.buffers.push((buffer, vk::DeviceMemory::null()));
        // SAFETY: the buffer was just created on this device.
        let requirements = unsafe { d.get_buffer_memory_requirements(buffer) };
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(requirements.size)
            .memory_type_index(self.memory_type(context, requirements.memory_type_bits, host)?);
        // SAFETY: valid allocation info; the memory is freed in Drop.
        let memory =
            unsafe { d.allocate_memory(&alloc, None) }.map_err(vk_error("vkAllocateMemory"))?;
        self.buffers.last_mut().expect("just pushed").1 = memory;
        // SAFETY: the memory fits the buffer and is bound once; it is host-visible, mapped
        // once for its life (vkFreeMemory unmaps it), and nothing on the device uses it yet.
        let mapped = unsafe {
            d.bind_buffer_memory(buffer, memory, 0)
                .map_err(vk_error("vkBindBufferMemory"))?;
            let mapped = d
                .map_memory(memory, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty())
                .map_err(vk_error("vkMapMemory"))? as *mut u8;
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), mapped, bytes.len());
            mapped
        };
        Ok((buffer, mapped))
    }

    /// A device-local 2D image with a view.
    pub(super) fn image(
        &mut self,
        context: &Context,
        format: vk::Format,
        extent: vk::Extent2D,
        usage: vk::ImageUsageFlags,
        aspect: vk::ImageAspectFlags,
    ) -> Result<(vk::Image, vk::ImageView)> {
        let d = self.device;
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(extent.into())
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(usage)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: valid create info; the image is destroyed in Drop.
        let image = unsafe { d.create_image(&info, None) }.map_err(vk_error("vkCreateImage"))?;
        self.images
            .push((image, vk::DeviceMemory::null(), vk::ImageView::null()));
        // SAFETY: the image was just created on this device.
        let requirements = unsafe { d.get_image_memory_requirements(image) };
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(requirements.size)
            .memory_type_index(self.memory_type(
                context,
                requirements.memory_type_bits,
                vk::MemoryPropertyFlags::DEVICE_LOCAL,
            )?);
        // SAFETY: valid allocation info; freed in Drop.
        let memory =
            unsafe { d.allocate_memory(&alloc, None) }.map_err(vk_error("vkAllocateMemory"))?;
        self.images.last_mut().expect("just pushed").1 = memory;
        // SAFETY: the memory satisfies the image's requirements and is bound once.
        unsafe { d.bind_image_memory(image, memory, 0) }.map_err(vk_error("vkBindImageMemory"))?;
        let view_info = vk::ImageViewCreateInfo::default()
            .image(image)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(format)
            .subresource_range(subresource(aspect));
        // SAFETY: the image is bound to memory; the view is destroyed in Drop.
        let view = unsafe { d.create_image_view(&view_info, None) }
            .map_err(vk_error("vkCreateImageView"))?;
        self.images.last_mut().expect("just pushed").2 = view;
        Ok((image, view))
    }
}

pub(super) fn subresource(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default()
        .aspect_mask(aspect)
        .level_count(1)
        .layer_count(1)
}

/// A layout transition of the whole colour image `image`: (access, layout) before and after.
pub(super) fn texture_transition(
    image: vk::Image,
    (src_access, old_layout): (vk::AccessFlags, vk::ImageLayout),
    (dst_access, new_layout): (vk::AccessFlags, vk::ImageLayout),
) -> vk::ImageMemoryBarrier<'static> {
    vk::ImageMemoryBarrier::default()
        .src_access_mask(src_access)
        .dst_access_mask(dst_access)
        .old_layout(old_layout)
        .new_layout(new_layout)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(subresource(vk::ImageAspectFlags::COLOR))
}

pub(super) fn shader_module(device: &ash::Device, spv: &[u8]) -> Result<vk::ShaderModule> {
    let code = ash::util::read_spv(&mut std::io::Cursor::new(spv))
        .map_err(|e| Error::Gpu(format!("embedded SPIR-V: {e}")))?;
    // SAFETY: the code is SPIR-V compiled from shaders/ (tests/shaders.rs proves it).
    unsafe { device.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None) }
        .map_err(vk_error("vkCreateShaderModule"))
}
