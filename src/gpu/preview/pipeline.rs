//! The preview's render pass, layouts, graphics pipeline and the recording of one frame.

use super::objects::{shader_module, texture_transition, vk_error, Objects};
use super::{camera, Context, PreviewRequest, Push, Vertex};
use crate::error::{Error, Result};
use ash::vk;

impl Objects<'_> {
    /// The render pass (colour and depth, the colour left for the copy to the read-back buffer),
    /// the framebuffer over `views` (colour, depth) of `extent`, the normal map's sampler and
    /// the layouts.
    pub(super) fn create_pass_and_layouts(
        &mut self,
        formats: (vk::Format, vk::Format),
        views: [vk::ImageView; 2],
        extent: vk::Extent2D,
    ) -> Result<()> {
        let (d, o) = (self.device, self);
        let (colour_format, depth_format) = formats;
        let vk::Extent2D { width, height } = extent;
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
        Ok(())
    }

    /// The graphics pipeline: the preview's two shaders over [`Vertex`]es, depth-tested, viewport
    /// and scissor dynamic (one per view of the grid).
    pub(super) fn create_pipeline(&mut self) -> Result<()> {
        let (d, o) = (self.device, self);
        let vertex_module =
            shader_module(d, include_bytes!("../../../shaders/spv/preview_vertex.spv"))?;
        let fragment_module = shader_module(
            d,
            include_bytes!("../../../shaders/spv/preview_fragment.spv"),
        );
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
            attribute(5, vk::Format::R32G32_SFLOAT, 56),
            attribute(6, vk::Format::R32G32B32A32_SFLOAT, 64),
            attribute(7, vk::Format::R32G32_SFLOAT, 80),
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
        let blend =
            vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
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
        Ok(())
    }

    /// The normal map's descriptor set (sampling `texture_view`), the command pool and buffer and
    /// the fence of the one submission.
    pub(super) fn create_set_and_commands(
        &mut self,
        context: &Context,
        texture_view: vk::ImageView,
    ) -> Result<(vk::DescriptorSet, vk::CommandBuffer)> {
        let (d, o) = (self.device, self);
        let pool_sizes = [vk::DescriptorPoolSize::default()
            .ty(vk::DescriptorType::COMBINED_IMAGE_SAMPLER)
            .descriptor_count(1)];
        // SAFETY: valid create infos; the pool, command pool and fence are destroyed in Drop, the
        // set and command buffer with their pools.
        let created = unsafe {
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
                    &vk::CommandPoolCreateInfo::default()
                        .queue_family_index(context.queue_family()),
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
        Ok(created)
    }

    /// Records the texture upload, the four views and the copy to the read-back buffer into
    /// `frame.command_buffer`, submits it and waits for the fence.
    pub(super) fn draw(
        &self,
        context: &Context,
        request: &PreviewRequest,
        frame: &Frame,
    ) -> Result<()> {
        let d = self.device;
        let command_buffer = frame.command_buffer;
        // SAFETY: recording into our own command buffer with objects that live until the fence
        // wait below; every barrier states its hazard (in the functions called).
        unsafe {
            d.begin_command_buffer(
                command_buffer,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
            .map_err(vk_error("vkBeginCommandBuffer"))?;
            self.record_upload(frame);
            self.record_views(request, frame);
            self.record_read_back(frame);
            d.end_command_buffer(command_buffer)
                .map_err(vk_error("vkEndCommandBuffer"))?;
            let command_buffers = [command_buffer];
            d.queue_submit(
                context.queue(),
                &[vk::SubmitInfo::default().command_buffers(&command_buffers)],
                self.fence,
            )
            .map_err(vk_error("vkQueueSubmit"))?;
            d.wait_for_fences(&[self.fence], true, u64::MAX)
                .map_err(vk_error("vkWaitForFences"))?;
        }
        Ok(())
    }

    /// Records the normal map's upload: `frame.texels` copied into `frame.texture`, between the
    /// layout transitions it needs.
    ///
    /// # Safety
    /// `frame.command_buffer` is recording; the objects live until its fence has signalled.
    unsafe fn record_upload(&self, frame: &Frame) {
        let d = self.device;
        let Frame {
            command_buffer,
            texture,
            texels,
            map_extent,
            ..
        } = *frame;
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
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
            let layers = colour_layers();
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
        }
    }

    /// Records the render pass: the four views of the grid, one draw each with its mode.
    ///
    /// # Safety
    /// As for [`Objects::record_upload`].
    unsafe fn record_views(&self, request: &PreviewRequest, frame: &Frame) {
        let (d, o) = (self.device, self);
        let Frame {
            command_buffer,
            set,
            extent,
            vertex_buffer,
            index_buffer,
            ..
        } = *frame;
        let vk::Extent2D { width, height } = extent;
        let aspect = width as f32 / 2.0 / (height as f32 / 2.0);
        let (view_projection, light) = camera(
            request.vertices,
            request.yaw_degrees,
            request.pitch_degrees,
            aspect,
        );
        let (half_w, half_h) = (width / 2, height / 2);
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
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
                    mode: [mode, 0, 0, 0],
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
        }
    }

    /// Records the copy of the colour image into the read-back buffer, visible to the host after
    /// the fence.
    ///
    /// # Safety
    /// As for [`Objects::record_upload`].
    unsafe fn record_read_back(&self, frame: &Frame) {
        let d = self.device;
        let Frame {
            command_buffer,
            colour,
            extent,
            readback,
            ..
        } = *frame;
        let layers = colour_layers();
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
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
        }
    }
}

/// The handles [`Objects::draw`] records with.
#[derive(Clone, Copy)]
pub(super) struct Frame {
    pub(super) command_buffer: vk::CommandBuffer,
    pub(super) set: vk::DescriptorSet,
    pub(super) texture: vk::Image,
    pub(super) texels: vk::Buffer,
    pub(super) map_extent: vk::Extent2D,
    pub(super) colour: vk::Image,
    pub(super) extent: vk::Extent2D,
    pub(super) readback: vk::Buffer,
    pub(super) vertex_buffer: vk::Buffer,
    pub(super) index_buffer: vk::Buffer,
}

/// The one colour layer of the preview's images.
fn colour_layers() -> vk::ImageSubresourceLayers {
    vk::ImageSubresourceLayers::default()
        .aspect_mask(vk::ImageAspectFlags::COLOR)
        .layer_count(1)
}
