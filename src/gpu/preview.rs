//! Headless previews: renders a mesh with its tangents in a 2 x 2 grid of views (lit with the
//! normal map, tangents as colours, w as colour, split and fallback vertices marked) with a
//! Vulkan graphics pipeline, and returns the pixels. Owns every object it creates for the
//! render and destroys them before returning.

use super::Context;
use crate::error::{Error, Result};
use ash::vk;
use glam::{Mat4, Vec3};

/// One vertex as the preview's vertex stage reads it (`shaders/preview_vertex.vert`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// Position.
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// glTF tangent (xyz, w).
    pub tangent: [f32; 4],
    /// Texture coordinates, v-up.
    pub uv: [f32; 2],
    /// 1 where the vertex is split at a seam (x) or has the fallback tangent (y), else 0.
    pub marker: [f32; 2],
}

/// Push constants of both preview stages.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    view_projection: [f32; 16],
    light: [f32; 4],
    mode: [u32; 4],
}

/// An RGBA8 image (rows top to bottom).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub rgba: Vec<u8>,
}

/// What to render and how.
#[derive(Debug, Clone)]
pub struct PreviewRequest<'a> {
    /// The vertices.
    pub vertices: &'a [Vertex],
    /// Three per triangle.
    pub indices: &'a [u32],
    /// The file's normal map (tangent space, glTF convention), if it has one.
    pub normal_map: Option<&'a Image>,
    /// Size of the whole grid; each view is a quarter.
    pub width: u32,
    /// Size of the whole grid; each view is a quarter.
    pub height: u32,
    /// Camera angle around the vertical axis, degrees.
    pub yaw_degrees: f32,
    /// Camera angle above the horizon, degrees.
    pub pitch_degrees: f32,
}

/// The camera framing the bounds of `vertices` from (yaw, pitch), for a view of `aspect`.
fn camera(vertices: &[Vertex], yaw: f32, pitch: f32, aspect: f32) -> (Mat4, Vec3) {
    let (mut low, mut high) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for v in vertices {
        low = low.min(Vec3::from(v.position));
        high = high.max(Vec3::from(v.position));
    }
    let centre = (low + high) * 0.5;
    let radius = ((high - low).length() * 0.5).max(1e-6);
    let (yaw, pitch) = (yaw.to_radians(), pitch.to_radians());
    let direction = Vec3::new(
        pitch.cos() * yaw.sin(),
        pitch.sin(),
        pitch.cos() * yaw.cos(),
    );
    let fov = 35f32.to_radians();
    let distance = radius / (fov * 0.5).sin() * 1.05;
    let eye = centre + direction * distance;
    let up = if direction.y.abs() > 0.99 {
        Vec3::Z
    } else {
        Vec3::Y
    };
    let view = Mat4::look_at_rh(eye, centre, up);
    let mut projection = Mat4::perspective_rh(
        fov,
        aspect,
        (distance - radius).max(distance * 1e-3),
        distance + radius,
    );
    projection.y_axis.y = -projection.y_axis.y; // Vulkan's y points down
    let light = (direction + up * 0.6 + view.inverse().x_axis.truncate() * -0.4).normalize();
    (projection * view, light)
}

/// Every Vulkan object of one render, destroyed in reverse order of creation.
struct Objects<'a> {
    device: &'a ash::Device,
    buffers: Vec<(vk::Buffer, vk::DeviceMemory)>,
    images: Vec<(vk::Image, vk::DeviceMemory, vk::ImageView)>,
    sampler: vk::Sampler,
    render_pass: vk::RenderPass,
    framebuffer: vk::Framebuffer,
    set_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    pipeline: vk::Pipeline,
    descriptor_pool: vk::DescriptorPool,
    command_pool: vk::CommandPool,
    fence: vk::Fence,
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

fn vk_error(call: &str) -> impl Fn(vk::Result) -> Error + '_ {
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
        (0..properties.memory_type_count)
            .find(|&i| {
                bits & (1 << i) != 0
                    && properties.memory_types[i as usize]
                        .property_flags
                        .contains(flags)
            })
            .ok_or_else(|| Error::Gpu(format!("no memory type with {flags:?}")))
    }

    /// A host-visible buffer holding `bytes` (or `size` zero bytes when `bytes` is empty).
    fn host_buffer(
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
    fn image(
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

fn subresource(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default()
        .aspect_mask(aspect)
        .level_count(1)
        .layer_count(1)
}

/// A layout transition of the whole colour image `image`: (access, layout) before and after.
fn texture_transition(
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

fn shader_module(device: &ash::Device, spv: &[u8]) -> Result<vk::ShaderModule> {
    let code = ash::util::read_spv(&mut std::io::Cursor::new(spv))
        .map_err(|e| Error::Gpu(format!("embedded SPIR-V: {e}")))?;
    // SAFETY: the code is SPIR-V compiled from shaders/ (tests/shaders.rs proves it).
    unsafe { device.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None) }
        .map_err(vk_error("vkCreateShaderModule"))
}

/// Renders the 2 x 2 grid (top left: lit with the normal map; top right: tangents as colours;
/// bottom left: w; bottom right: split and fallback vertices) on `context`'s device, which
/// needs a graphics queue ([`super::ContextOptions::graphics`]).
pub fn render(context: &Context, request: &PreviewRequest) -> Result<Image> {
    let (width, height) = (request.width.max(2), request.height.max(2));
    if request.vertices.is_empty() || request.indices.is_empty() {
        return Err(Error::Usage("preview: nothing to draw".into()));
    }
    let d = context.device();
    let mut o = Objects {
        device: d,
        buffers: Vec::new(),
        images: Vec::new(),
        sampler: vk::Sampler::null(),
        render_pass: vk::RenderPass::null(),
        framebuffer: vk::Framebuffer::null(),
        set_layout: vk::DescriptorSetLayout::null(),
        pipeline_layout: vk::PipelineLayout::null(),
        pipeline: vk::Pipeline::null(),
        descriptor_pool: vk::DescriptorPool::null(),
        command_pool: vk::CommandPool::null(),
        fence: vk::Fence::null(),
    };
    let extent = vk::Extent2D { width, height };
    let colour_format = vk::Format::R8G8B8A8_UNORM;
    let depth_format = vk::Format::D32_SFLOAT;
    let (colour, colour_view) = o.image(
        context,
        colour_format,
        extent,
        vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
        vk::ImageAspectFlags::COLOR,
    )?;
    let (_, depth_view) = o.image(
        context,
        depth_format,
        extent,
        vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        vk::ImageAspectFlags::DEPTH,
    )?;
    let flat = Image {
        width: 1,
        height: 1,
        rgba: vec![128, 128, 255, 255],
    };
    let map = request.normal_map.unwrap_or(&flat);
    let map_extent = vk::Extent2D {
        width: map.width,
        height: map.height,
    };
    let (texture, texture_view) = o.image(
        context,
        vk::Format::R8G8B8A8_UNORM,
        map_extent,
        vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
        vk::ImageAspectFlags::COLOR,
    )?;
    let (texels, _) = o.host_buffer(context, vk::BufferUsageFlags::TRANSFER_SRC, &map.rgba, 0)?;
    let (vertex_buffer, _) = o.host_buffer(
        context,
        vk::BufferUsageFlags::VERTEX_BUFFER,
        bytemuck::cast_slice(request.vertices),
        0,
    )?;
    let (index_buffer, _) = o.host_buffer(
        context,
        vk::BufferUsageFlags::INDEX_BUFFER,
        bytemuck::cast_slice(request.indices),
        0,
    )?;
    let pixel_bytes = width as u64 * height as u64 * 4;
    let (readback, readback_mapped) = o.host_buffer(
        context,
        vk::BufferUsageFlags::TRANSFER_DST,
        &[],
        pixel_bytes,
    )?;

    let attachments = [
        vk::AttachmentDescription::default()
            .format(colour_format)
            .samples(vk::SampleCountFlags::TYPE_1)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .initial_layout(vk::ImageLayout::UNDEFINED)
            .final_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL),
        vk::AttachmentDescription::default()
            .format(depth_format)
            .samples(vk::SampleCountFlags::TYPE_1)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::DONT_CARE)
            .initial_layout(vk::ImageLayout::UNDEFINED)
            .final_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL),
    ];
    let colour_ref = [vk::AttachmentReference::default()
        .attachment(0)
        .layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)];
    let depth_ref = vk::AttachmentReference::default()
        .attachment(1)
        .layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL);
    let subpass = [vk::SubpassDescription::default()
        .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)
        .color_attachments(&colour_ref)
        .depth_stencil_attachment(&depth_ref)];
    let attachment_stages = vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT
        | vk::PipelineStageFlags::EARLY_FRAGMENT_TESTS
        | vk::PipelineStageFlags::LATE_FRAGMENT_TESTS;
    let dependencies = [
        // Barrier (render pass dependency): the texture upload's transition (fragment shader
        // read) and the attachments' first use come after what was recorded before the pass.
        vk::SubpassDependency::default()
            .src_subpass(vk::SUBPASS_EXTERNAL)
            .dst_subpass(0)
            .src_stage_mask(attachment_stages | vk::PipelineStageFlags::FRAGMENT_SHADER)
            .dst_stage_mask(attachment_stages)
            .src_access_mask(vk::AccessFlags::empty())
            .dst_access_mask(
                vk::AccessFlags::COLOR_ATTACHMENT_WRITE
                    | vk::AccessFlags::DEPTH_STENCIL_ATTACHMENT_WRITE
                    | vk::AccessFlags::DEPTH_STENCIL_ATTACHMENT_READ,
            ),
        // Barrier (render pass dependency): the colour writes land before the copy to the
        // readback buffer reads the image.
        vk::SubpassDependency::default()
            .src_subpass(0)
            .dst_subpass(vk::SUBPASS_EXTERNAL)
            .src_stage_mask(vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT)
            .dst_stage_mask(vk::PipelineStageFlags::TRANSFER)
            .src_access_mask(vk::AccessFlags::COLOR_ATTACHMENT_WRITE)
            .dst_access_mask(vk::AccessFlags::TRANSFER_READ),
    ];
    let pass_info = vk::RenderPassCreateInfo::default()
        .attachments(&attachments)
        .subpasses(&subpass)
        .dependencies(&dependencies);
    // SAFETY: valid create infos on this device; each object is destroyed in Drop.
    unsafe {
        o.render_pass = d
            .create_render_pass(&pass_info, None)
            .map_err(vk_error("vkCreateRenderPass"))?;
        let views = [colour_view, depth_view];
        o.framebuffer = d
            .create_framebuffer(
                &vk::FramebufferCreateInfo::default()
                    .render_pass(o.render_pass)
                    .attachments(&views)
                    .width(width)
                    .height(height)
                    .layers(1),
                None,
            )
            .map_err(vk_error("vkCreateFramebuffer"))?;
        o.sampler = d
            .create_sampler(
                &vk::SamplerCreateInfo::default()
                    .mag_filter(vk::Filter::LINEAR)
                    .min_filter(vk::Filter::LINEAR)
                    .address_mode_u(vk::SamplerAddressMode::REPEAT)
                    .address_mode_v(vk::SamplerAddressMode::REPEAT)
                    .address_mode_w(vk::SamplerAddressMode::REPEAT),
                None,
            )
            .map_err(vk_error("vkCreateSampler"))?;
        let bindings = [vk::DescriptorSetLayoutBinding::default()
            .binding(0)
            .descriptor_type(vk::DescriptorType::COMBINED_IMAGE_SAMPLER)
            .descriptor_count(1)
            .stage_flags(vk::ShaderStageFlags::FRAGMENT)];
        o.set_layout = d
            .create_descriptor_set_layout(
                &vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings),
                None,
            )
            .map_err(vk_error("vkCreateDescriptorSetLayout"))?;
        let push = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT)
            .size(std::mem::size_of::<Push>() as u32)];
        let set_layouts = [o.set_layout];
        o.pipeline_layout = d
            .create_pipeline_layout(
                &vk::PipelineLayoutCreateInfo::default()
                    .set_layouts(&set_layouts)
                    .push_constant_ranges(&push),
                None,
            )
            .map_err(vk_error("vkCreatePipelineLayout"))?;
    }
    let vertex_module = shader_module(d, include_bytes!("../../shaders/spv/preview_vertex.spv"))?;
    let fragment_module =
        shader_module(d, include_bytes!("../../shaders/spv/preview_fragment.spv"));
    let fragment_module = match fragment_module {
        Ok(m) => m,
        Err(e) => {
            // SAFETY: the module is ours and unused.
            unsafe { d.destroy_shader_module(vertex_module, None) };
            return Err(e);
        }
    };
    let stages = [
        vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::VERTEX)
            .module(vertex_module)
            .name(c"main"),
        vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::FRAGMENT)
            .module(fragment_module)
            .name(c"main"),
    ];
    let vertex_bindings = [vk::VertexInputBindingDescription::default()
        .binding(0)
        .stride(std::mem::size_of::<Vertex>() as u32)
        .input_rate(vk::VertexInputRate::VERTEX)];
    let attribute = |location: u32, format: vk::Format, offset: usize| {
        vk::VertexInputAttributeDescription::default()
            .location(location)
            .binding(0)
            .format(format)
            .offset(offset as u32)
    };
    let vertex_attributes = [
        attribute(0, vk::Format::R32G32B32_SFLOAT, 0),
        attribute(1, vk::Format::R32G32B32_SFLOAT, 12),
        attribute(2, vk::Format::R32G32B32A32_SFLOAT, 24),
        attribute(3, vk::Format::R32G32_SFLOAT, 40),
        attribute(4, vk::Format::R32G32_SFLOAT, 48),
    ];
    let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
        .vertex_binding_descriptions(&vertex_bindings)
        .vertex_attribute_descriptions(&vertex_attributes);
    let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
        .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
    let viewport_state = vk::PipelineViewportStateCreateInfo::default()
        .viewport_count(1)
        .scissor_count(1);
    let raster = vk::PipelineRasterizationStateCreateInfo::default()
        .polygon_mode(vk::PolygonMode::FILL)
        .cull_mode(vk::CullModeFlags::NONE)
        .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
        .line_width(1.0);
    let multisample = vk::PipelineMultisampleStateCreateInfo::default()
        .rasterization_samples(vk::SampleCountFlags::TYPE_1);
    let depth = vk::PipelineDepthStencilStateCreateInfo::default()
        .depth_test_enable(true)
        .depth_write_enable(true)
        .depth_compare_op(vk::CompareOp::LESS);
    let blend_attachments = [vk::PipelineColorBlendAttachmentState::default()
        .color_write_mask(vk::ColorComponentFlags::RGBA)];
    let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
    let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
    let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
    let pipeline_info = [vk::GraphicsPipelineCreateInfo::default()
        .stages(&stages)
        .vertex_input_state(&vertex_input)
        .input_assembly_state(&assembly)
        .viewport_state(&viewport_state)
        .rasterization_state(&raster)
        .multisample_state(&multisample)
        .depth_stencil_state(&depth)
        .color_blend_state(&blend)
        .dynamic_state(&dynamic)
        .layout(o.pipeline_layout)
        .render_pass(o.render_pass)
        .subpass(0)];
    // SAFETY: valid create info referring to live objects; the modules are destroyed right
    // after, which pipeline creation allows.
    let created =
        unsafe { d.create_graphics_pipelines(vk::PipelineCache::null(), &pipeline_info, None) };
    // SAFETY: the modules are not used after pipeline creation.
    unsafe {
        d.destroy_shader_module(vertex_module, None);
        d.destroy_shader_module(fragment_module, None);
    }
    o.pipeline =
        created.map_err(|(_, e)| Error::Gpu(format!("vkCreateGraphicsPipelines: {e}")))?[0];

    let pool_sizes = [vk::DescriptorPoolSize::default()
        .ty(vk::DescriptorType::COMBINED_IMAGE_SAMPLER)
        .descriptor_count(1)];
    // SAFETY: valid create infos; the pool, command pool and fence are destroyed in Drop, the
    // set and command buffer with their pools.
    let (set, command_buffer) = unsafe {
        o.descriptor_pool = d
            .create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default()
                    .max_sets(1)
                    .pool_sizes(&pool_sizes),
                None,
            )
            .map_err(vk_error("vkCreateDescriptorPool"))?;
        let set_layouts = [o.set_layout];
        let set = d
            .allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(o.descriptor_pool)
                    .set_layouts(&set_layouts),
            )
            .map_err(vk_error("vkAllocateDescriptorSets"))?[0];
        let image_info = [vk::DescriptorImageInfo::default()
            .sampler(o.sampler)
            .image_view(texture_view)
            .image_layout(vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL)];
        d.update_descriptor_sets(
            &[vk::WriteDescriptorSet::default()
                .dst_set(set)
                .dst_binding(0)
                .descriptor_type(vk::DescriptorType::COMBINED_IMAGE_SAMPLER)
                .image_info(&image_info)],
            &[],
        );
        o.command_pool = d
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(context.queue_family()),
                None,
            )
            .map_err(vk_error("vkCreateCommandPool"))?;
        o.fence = d
            .create_fence(&vk::FenceCreateInfo::default(), None)
            .map_err(vk_error("vkCreateFence"))?;
        let command_buffer = d
            .allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(o.command_pool)
                    .level(vk::CommandBufferLevel::PRIMARY)
                    .command_buffer_count(1),
            )
            .map_err(vk_error("vkAllocateCommandBuffers"))?[0];
        (set, command_buffer)
    };

    let aspect = width as f32 / 2.0 / (height as f32 / 2.0);
    let (view_projection, light) = camera(
        request.vertices,
        request.yaw_degrees,
        request.pitch_degrees,
        aspect,
    );
    let (half_w, half_h) = (width / 2, height / 2);
    // SAFETY: recording into our own command buffer with objects that live until the fence
    // wait below; every barrier states its hazard.
    unsafe {
        d.begin_command_buffer(
            command_buffer,
            &vk::CommandBufferBeginInfo::default()
                .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
        )
        .map_err(vk_error("vkBeginCommandBuffer"))?;
        let to_transfer = [texture_transition(
            texture,
            (vk::AccessFlags::empty(), vk::ImageLayout::UNDEFINED),
            (
                vk::AccessFlags::TRANSFER_WRITE,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            ),
        )];
        // Barrier: the texture leaves UNDEFINED for TRANSFER_DST before the upload copy writes it.
        d.cmd_pipeline_barrier(
            command_buffer,
            vk::PipelineStageFlags::TOP_OF_PIPE,
            vk::PipelineStageFlags::TRANSFER,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &to_transfer,
        );
        let layers = vk::ImageSubresourceLayers::default()
            .aspect_mask(vk::ImageAspectFlags::COLOR)
            .layer_count(1);
        d.cmd_copy_buffer_to_image(
            command_buffer,
            texels,
            texture,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &[vk::BufferImageCopy::default()
                .image_subresource(layers)
                .image_extent(map_extent.into())],
        );
        let to_shader = [texture_transition(
            texture,
            (
                vk::AccessFlags::TRANSFER_WRITE,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            ),
            (
                vk::AccessFlags::SHADER_READ,
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            ),
        )];
        // Barrier: the upload lands (and the layout changes) before the fragment shader samples.
        d.cmd_pipeline_barrier(
            command_buffer,
            vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::FRAGMENT_SHADER,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &to_shader,
        );
        let clear = [
            vk::ClearValue {
                color: vk::ClearColorValue {
                    float32: [0.12, 0.12, 0.14, 1.0],
                },
            },
            vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 1.0,
                    stencil: 0,
                },
            },
        ];
        d.cmd_begin_render_pass(
            command_buffer,
            &vk::RenderPassBeginInfo::default()
                .render_pass(o.render_pass)
                .framebuffer(o.framebuffer)
                .render_area(extent.into())
                .clear_values(&clear),
            vk::SubpassContents::INLINE,
        );
        d.cmd_bind_pipeline(command_buffer, vk::PipelineBindPoint::GRAPHICS, o.pipeline);
        d.cmd_bind_descriptor_sets(
            command_buffer,
            vk::PipelineBindPoint::GRAPHICS,
            o.pipeline_layout,
            0,
            &[set],
            &[],
        );
        d.cmd_bind_vertex_buffers(command_buffer, 0, &[vertex_buffer], &[0]);
        d.cmd_bind_index_buffer(command_buffer, index_buffer, 0, vk::IndexType::UINT32);
        for mode in 0..4u32 {
            let (x, y) = ((mode % 2) * half_w, (mode / 2) * half_h);
            d.cmd_set_viewport(
                command_buffer,
                0,
                &[vk::Viewport {
                    x: x as f32,
                    y: y as f32,
                    width: half_w as f32,
                    height: half_h as f32,
                    min_depth: 0.0,
                    max_depth: 1.0,
                }],
            );
            d.cmd_set_scissor(
                command_buffer,
                0,
                &[vk::Rect2D {
                    offset: vk::Offset2D {
                        x: x as i32,
                        y: y as i32,
                    },
                    extent: vk::Extent2D {
                        width: half_w,
                        height: half_h,
                    },
                }],
            );
            let push = Push {
                view_projection: view_projection.to_cols_array(),
                light: light.extend(0.0).to_array(),
                mode: [mode, u32::from(request.normal_map.is_some()), 0, 0],
            };
            d.cmd_push_constants(
                command_buffer,
                o.pipeline_layout,
                vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
                0,
                bytemuck::bytes_of(&push),
            );
            d.cmd_draw_indexed(command_buffer, request.indices.len() as u32, 1, 0, 0, 0);
        }
        d.cmd_end_render_pass(command_buffer);
        d.cmd_copy_image_to_buffer(
            command_buffer,
            colour,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            readback,
            &[vk::BufferImageCopy::default()
                .image_subresource(layers)
                .image_extent(extent.into())],
        );
        // Barrier: the copy's writes to the readback buffer are visible to the host after the
        // fence.
        d.cmd_pipeline_barrier(
            command_buffer,
            vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::HOST,
            vk::DependencyFlags::empty(),
            &[vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::HOST_READ)],
            &[],
            &[],
        );
        d.end_command_buffer(command_buffer)
            .map_err(vk_error("vkEndCommandBuffer"))?;
        let command_buffers = [command_buffer];
        d.queue_submit(
            context.queue(),
            &[vk::SubmitInfo::default().command_buffers(&command_buffers)],
            o.fence,
        )
        .map_err(vk_error("vkQueueSubmit"))?;
        d.wait_for_fences(&[o.fence], true, u64::MAX)
            .map_err(vk_error("vkWaitForFences"))?;
    }
    let mut rgba = vec![0u8; pixel_bytes as usize];
    // SAFETY: the fence has signalled and the barrier made the copy host-visible; the mapping
    // holds `pixel_bytes` bytes.
    unsafe { std::ptr::copy_nonoverlapping(readback_mapped, rgba.as_mut_ptr(), rgba.len()) };
    Ok(Image {
        width,
        height,
        rgba,
    })
}

/// The preview vertices of one computed mesh: every output vertex with its source's position,
/// unit normal and UV, its tangent, and markers for split vertices (their source has more than
/// one output vertex) and fallback tangents ([`crate::Tangents::fallback`]).
pub fn vertices(mesh: &crate::Mesh, tangents: &crate::Tangents) -> Vec<Vertex> {
    let adjacency = crate::mesh::Adjacency::build(&mesh.indices, mesh.vertex_count());
    let normals = crate::normals::unit_normals(mesh, &adjacency);
    let mut copies = vec![0u32; mesh.vertex_count()];
    for &s in &tangents.source {
        copies[s as usize] += 1;
    }
    tangents
        .tangents
        .iter()
        .zip(&tangents.source)
        .enumerate()
        .map(|(o, (t, &s))| {
            let s = s as usize;
            let fallback = tangents.fallback.get(o).copied().unwrap_or(false);
            Vertex {
                position: mesh.positions[s],
                normal: normals[s],
                tangent: *t,
                uv: mesh.uvs[s],
                marker: [
                    f32::from(u8::from(copies[s] > 1)),
                    f32::from(u8::from(fallback)),
                ],
            }
        })
        .collect()
}
