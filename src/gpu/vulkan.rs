//! Vulkan helpers every pass file uses: the error for a failed call, the binding constants the
//! shaders share (`shaders/common.glsl`), the layouts, a compute pipeline from embedded SPIR-V,
//! and the chunked dispatch. A leaf: it knows no device state.

use crate::error::{Error, Result};
use ash::vk;

/// The library error for a failed Vulkan call.
pub(super) fn vulkan_error(call: &str, result: vk::Result) -> Error {
    Error::Vulkan {
        call: call.to_string(),
        result,
    }
}

/// Windows per binding; `PARTS` in `shaders/common.glsl`.
pub(crate) const PARTS: usize = 3;

/// Bindings in the descriptor set layout; `shaders/common.glsl` declares them.
pub(crate) const BINDINGS: usize = 9;

pub(super) const WORKGROUP_SIZE: u64 = 64;

/// Words per scan chunk; `CHUNK` in `shaders/common.glsl`.
pub(super) const CHUNK: u64 = 256;

/// Storage-buffer descriptors of one set.
pub(super) const DESCRIPTORS: u32 = (PARTS * BINDINGS) as u32;

/// The layouts every tbn compute pass uses: `bindings` storage-buffer bindings of
/// `descriptors` descriptors each, and `push_bytes` of push constants. The caller destroys them.
pub(super) fn compute_layouts(
    device: &ash::Device,
    bindings: u32,
    descriptors: u32,
    push_bytes: u32,
) -> Result<(vk::DescriptorSetLayout, vk::PipelineLayout)> {
    let layout_bindings: Vec<vk::DescriptorSetLayoutBinding> = (0..bindings)
        .map(|b| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(b)
                .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                .descriptor_count(descriptors)
                .stage_flags(vk::ShaderStageFlags::COMPUTE)
        })
        .collect();
    let set_info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings);
    // SAFETY: valid create info; the caller destroys the layout.
    let set_layout = unsafe { device.create_descriptor_set_layout(&set_info, None) }
        .map_err(|e| vulkan_error("vkCreateDescriptorSetLayout", e))?;
    let push = [vk::PushConstantRange::default()
        .stage_flags(vk::ShaderStageFlags::COMPUTE)
        .size(push_bytes)];
    let set_layouts = [set_layout];
    let layout_info = vk::PipelineLayoutCreateInfo::default()
        .set_layouts(&set_layouts)
        .push_constant_ranges(&push);
    // SAFETY: valid create info referring to the layout just created.
    match unsafe { device.create_pipeline_layout(&layout_info, None) } {
        Ok(pipeline_layout) => Ok((set_layout, pipeline_layout)),
        Err(e) => {
            // SAFETY: made just now and used by nothing.
            unsafe { device.destroy_descriptor_set_layout(set_layout, None) };
            Err(vulkan_error("vkCreatePipelineLayout", e))
        }
    }
}

/// Dispatches `items` items of the bound pipeline in dispatches of at most `max_groups`
/// workgroups, each with the push constants `params(base, count)` gives (every pass's `Params`
/// starts with those two words). Returns the dispatches recorded.
///
/// # Safety
/// `command_buffer` is recording, with a pipeline of `layout` and its descriptor set bound.
pub(super) unsafe fn dispatch_in_chunks<P: bytemuck::Pod>(
    device: &ash::Device,
    command_buffer: vk::CommandBuffer,
    layout: vk::PipelineLayout,
    items: u64,
    max_groups: u64,
    params: impl Fn(u32, u32) -> P,
) -> u32 {
    let per_dispatch = max_groups * WORKGROUP_SIZE;
    let mut dispatches = 0;
    let mut base = 0u64;
    while base < items {
        let n = (items - base).min(per_dispatch);
        let constants = params(base as u32, n as u32);
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
            device.cmd_push_constants(
                command_buffer,
                layout,
                vk::ShaderStageFlags::COMPUTE,
                0,
                bytemuck::bytes_of(&constants),
            );
            device.cmd_dispatch(command_buffer, n.div_ceil(WORKGROUP_SIZE) as u32, 1, 1);
        }
        base += n;
        dispatches += 1;
    }
    dispatches
}

/// One compute pipeline of the embedded SPIR-V `spv` (entry point `main`) on `layout`.
///
/// # Safety
/// `spv` is SPIR-V compiled from shaders/ (tests/shaders.rs proves it) whose interface
/// matches `layout`; `cache` is null or a valid pipeline cache of `device`.
pub(super) unsafe fn compute_pipeline(
    device: &ash::Device,
    spv: &[u8],
    layout: vk::PipelineLayout,
    cache: vk::PipelineCache,
    specialization: Option<&vk::SpecializationInfo>,
) -> Result<vk::Pipeline> {
    let code = ash::util::read_spv(&mut std::io::Cursor::new(spv))
        .map_err(|e| Error::Gpu(format!("embedded SPIR-V: {e}")))?;
    let module_info = vk::ShaderModuleCreateInfo::default().code(&code);
    // SAFETY: tbn's own SPIR-V (the caller's contract).
    let module = unsafe { device.create_shader_module(&module_info, None) }
        .map_err(|e| vulkan_error("vkCreateShaderModule", e))?;
    let mut stage = vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::COMPUTE)
        .module(module)
        .name(c"main");
    if let Some(specialization) = specialization {
        stage = stage.specialization_info(specialization);
    }
    let info = [vk::ComputePipelineCreateInfo::default()
        .stage(stage)
        .layout(layout)];
    // SAFETY: valid create info; the cache is valid (the caller's contract); the module may be
    // destroyed once the pipeline exists.
    let created = unsafe { device.create_compute_pipelines(cache, &info, None) };
    // SAFETY: the module is not used after pipeline creation.
    unsafe { device.destroy_shader_module(module, None) };
    Ok(created.map_err(|(_, e)| vulkan_error("vkCreateComputePipelines", e))?[0])
}

/// The specialisation constants a pipeline set is built for: the windows of each binding (the
/// shaders' `WINDOWS_0` to `WINDOWS_8`), then the input flags (`INPUT_FLAGS`).
pub(super) type WindowCounts = [u32; BINDINGS + 1];

/// Every binding in one window, u32 indices, v-up uvs: the set built up front.
pub(super) const USUAL: WindowCounts = {
    let mut key = [1; BINDINGS + 1];
    key[BINDINGS] = 0;
    key
};
