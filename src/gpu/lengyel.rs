//! The embeddable GPU core of the lengyel algorithm: three compute pipelines over one descriptor
//! layout. It borrows the caller's device and queue, owns only the pipelines, layouts, pools and
//! buffers it creates, and destroys only those.
//!
//! Pass diagram (one command buffer, one submit):
//!
//! ```text
//! upload ─▶ face_frames (per face) ─▶ resolve_orientation (per face) ─▶ vertex_frames (per vertex) ─▶ download
//!           records = t, orientation   orientations = ±1 / ±2            slots = plus, minus frames
//! ```
//!
//! Then [`crate::lengyel::assemble`] splits the mirror seams on the host, exactly as for the CPU.

use crate::error::{Error, Result};
use crate::lengyel::{assemble, Prepared, Tangents, VertexSlots};
use crate::mesh::Mesh;
use ash::vk;
use std::time::Instant;

/// Windows per logical buffer; `PARTS` in `shaders/common.glsl`.
pub const PARTS: usize = 3;
const WORKGROUP_SIZE: u64 = 64;

const FACE_FRAMES_SPV: &[u8] = include_bytes!("../../shaders/spv/face_frames.spv");
const RESOLVE_SPV: &[u8] = include_bytes!("../../shaders/spv/resolve_orientation.spv");
const VERTEX_FRAMES_SPV: &[u8] = include_bytes!("../../shaders/spv/vertex_frames.spv");

/// The descriptor bindings, in the order of `shaders/common.glsl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Binding {
    Indices = 0,
    Positions,
    Uvs,
    Normals,
    Records,
    Orientations,
    Offsets,
    Corners,
    Slots,
}

const BINDINGS: [Binding; 9] = [
    Binding::Indices,
    Binding::Positions,
    Binding::Uvs,
    Binding::Normals,
    Binding::Records,
    Binding::Orientations,
    Binding::Offsets,
    Binding::Corners,
    Binding::Slots,
];

/// What a window of each binding is counted in.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Unit {
    Vertex,
    Face,
    Corner,
}

impl Binding {
    /// Bytes per unit and the unit.
    fn layout(self) -> (u64, Unit) {
        match self {
            Binding::Indices => (12, Unit::Face),
            Binding::Positions => (12, Unit::Vertex),
            Binding::Uvs => (8, Unit::Vertex),
            Binding::Normals => (12, Unit::Vertex),
            Binding::Records => (16, Unit::Face),
            Binding::Orientations => (4, Unit::Face),
            Binding::Offsets => (4, Unit::Vertex),
            Binding::Corners => (4, Unit::Corner),
            Binding::Slots => (32, Unit::Vertex),
        }
    }
}

/// Push constants; `Params` in `shaders/common.glsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    base: u32,
    count: u32,
    total: u32,
    vertex_part: u32,
    face_part: u32,
    corner_part: u32,
}

/// Limits to use instead of the device's (lower only), to exercise chunking on small meshes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LimitOverrides {
    pub max_storage_buffer_range: Option<u32>,
    pub max_work_group_count: Option<u32>,
    /// Use device-local buffers with staging copies even when memory is host-visible.
    pub force_staging: bool,
    /// Test hook: make one Vulkan call fail, to exercise error paths and teardown.
    pub fault: Option<InjectedFault>,
}

/// Where an [`InjectedFault`] strikes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultPoint {
    /// The `nth` memory allocation of a run (0-based).
    Allocation,
    /// The queue submit.
    Submit,
    /// The fence wait (after the work really finished, so teardown stays valid).
    Wait,
}

/// A Vulkan failure to simulate: `result` (for example `ERROR_DEVICE_LOST` or
/// `ERROR_OUT_OF_DEVICE_MEMORY`) returned at `point`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedFault {
    pub point: FaultPoint,
    pub nth: u32,
    pub result: vk::Result,
}

/// The library error for a failed Vulkan call.
fn vulkan_error(call: &str, result: vk::Result) -> Error {
    match result {
        vk::Result::ERROR_OUT_OF_DEVICE_MEMORY | vk::Result::ERROR_OUT_OF_HOST_MEMORY => {
            Error::GpuOutOfMemory(format!("{call}: {result}"))
        }
        _ => Error::Gpu(format!("{call}: {result}")),
    }
}

/// Where the time went, in milliseconds. Pass times come from timestamp queries when the queue
/// has them, else they are `None` and only `total` (host clock) is known.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GpuTimings {
    pub upload: f64,
    pub face_pass: Option<f64>,
    pub resolve_pass: Option<f64>,
    pub vertex_pass: Option<f64>,
    pub download: f64,
    pub total: f64,
    /// Number of dispatches recorded (more than 3 when the dispatch was chunked).
    pub dispatches: u32,
    /// Largest number of windows any binding needed.
    pub windows: u32,
}

/// The Vulkan version the core needs on the device. The shaders use no optional feature: large
/// buffers are split into windows selected with constant indices, and sums need no atomics.
pub const REQUIRED_API_VERSION: u32 = vk::API_VERSION_1_2;

/// Storage buffers one shader stage binds: `PARTS` windows for each binding.
pub const REQUIRED_STORAGE_BUFFERS: u32 = (PARTS * BINDINGS.len()) as u32;

/// Fails with a clear message when the device is older than [`REQUIRED_API_VERSION`] or cannot
/// bind [`REQUIRED_STORAGE_BUFFERS`] storage buffers per stage.
pub fn check_support(
    info: &super::DeviceInfo,
    properties: &vk::PhysicalDeviceProperties,
) -> Result<()> {
    if properties.api_version < REQUIRED_API_VERSION {
        return Err(Error::Gpu(format!(
            "{} supports Vulkan {}, tbn needs 1.2",
            info.name, info.api_version
        )));
    }
    let storage_buffers = properties.limits.max_per_stage_descriptor_storage_buffers;
    if storage_buffers < REQUIRED_STORAGE_BUFFERS {
        return Err(Error::Gpu(format!(
            "{} binds {storage_buffers} storage buffers per stage, tbn needs {REQUIRED_STORAGE_BUFFERS}",
            info.name
        )));
    }
    Ok(())
}

/// The compiled pipelines. Create once per device, run on any number of meshes.
pub struct LengyelPipelines {
    device: ash::Device,
    memory_properties: vk::PhysicalDeviceMemoryProperties,
    limits: vk::PhysicalDeviceLimits,
    set_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    /// face_frames, resolve_orientation, vertex_frames.
    pipelines: [vk::Pipeline; 3],
}

impl LengyelPipelines {
    /// Builds the pipelines on `device` (created from `instance` / `physical_device` with the
    /// Vulkan 1.2). The device is borrowed: the caller destroys it, after this.
    pub fn new(
        instance: &ash::Instance,
        physical_device: vk::PhysicalDevice,
        device: &ash::Device,
    ) -> Result<Self> {
        // SAFETY: the physical device belongs to `instance`.
        let (memory_properties, properties) = unsafe {
            (
                instance.get_physical_device_memory_properties(physical_device),
                instance.get_physical_device_properties(physical_device),
            )
        };
        let mut pipelines = LengyelPipelines {
            device: device.clone(),
            memory_properties,
            limits: properties.limits,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            pipelines: [vk::Pipeline::null(); 3],
        };
        // On error `pipelines` is dropped and destroys whatever was already created.
        let layout_bindings: Vec<vk::DescriptorSetLayoutBinding> = BINDINGS
            .iter()
            .map(|&b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b as u32)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(PARTS as u32)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let set_info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings);
        // SAFETY: valid create info; the layout is destroyed in Drop.
        pipelines.set_layout = unsafe { device.create_descriptor_set_layout(&set_info, None) }
            .map_err(|e| Error::Gpu(format!("vkCreateDescriptorSetLayout: {e}")))?;
        let push = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(std::mem::size_of::<Params>() as u32)];
        let set_layouts = [pipelines.set_layout];
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&set_layouts)
            .push_constant_ranges(&push);
        // SAFETY: valid create info referring to the layout just created.
        pipelines.pipeline_layout = unsafe { device.create_pipeline_layout(&layout_info, None) }
            .map_err(|e| Error::Gpu(format!("vkCreatePipelineLayout: {e}")))?;
        for (slot, spv) in [FACE_FRAMES_SPV, RESOLVE_SPV, VERTEX_FRAMES_SPV]
            .into_iter()
            .enumerate()
        {
            let code = ash::util::read_spv(&mut std::io::Cursor::new(spv))
                .map_err(|e| Error::Gpu(format!("embedded SPIR-V: {e}")))?;
            let module_info = vk::ShaderModuleCreateInfo::default().code(&code);
            // SAFETY: the code is SPIR-V compiled from shaders/ (tests/shaders.rs proves it).
            let module = unsafe { device.create_shader_module(&module_info, None) }
                .map_err(|e| Error::Gpu(format!("vkCreateShaderModule: {e}")))?;
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(c"main");
            let info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(pipelines.pipeline_layout)];
            // SAFETY: valid create info; the module may be destroyed once the pipeline exists.
            let created =
                unsafe { device.create_compute_pipelines(vk::PipelineCache::null(), &info, None) };
            // SAFETY: the module is not used after pipeline creation.
            unsafe { device.destroy_shader_module(module, None) };
            pipelines.pipelines[slot] =
                created.map_err(|(_, e)| Error::Gpu(format!("vkCreateComputePipelines: {e}")))?[0];
        }
        Ok(pipelines)
    }

    /// Runs the three passes on a validated, prepared mesh and assembles the result.
    pub fn run(
        &self,
        queue: vk::Queue,
        queue_family: u32,
        timestamp_period: Option<f32>,
        mesh: &Mesh,
        prepared: &Prepared,
        overrides: &LimitOverrides,
    ) -> Result<(Tangents, GpuTimings)> {
        let started = Instant::now();
        let mut run = Run::new(self, queue_family, mesh, overrides)?;
        run.timestamps_supported = timestamp_period.is_some();
        let upload_started = Instant::now();
        run.upload(mesh, prepared)?;
        let host_upload = upload_started.elapsed().as_secs_f64() * 1e3;
        let dispatches = run.record_and_submit(queue)?;
        let download_started = Instant::now();
        let (orientations, slots) = run.download()?;
        let host_download = download_started.elapsed().as_secs_f64() * 1e3;
        let ticks = run.timestamps()?;
        let windows = run.windows;
        drop(run);
        let tangents = assemble(&mesh.indices, &orientations, &slots);
        let ms = |a: usize, b: usize| {
            ticks
                .as_ref()
                .zip(timestamp_period)
                .map(|(t, period)| t[b].wrapping_sub(t[a]) as f64 * period as f64 / 1e6)
        };
        Ok((
            tangents,
            GpuTimings {
                upload: host_upload + ms(0, 1).unwrap_or(0.0),
                face_pass: ms(1, 2),
                resolve_pass: ms(2, 3),
                vertex_pass: ms(3, 4),
                download: host_download + ms(4, 5).unwrap_or(0.0),
                total: started.elapsed().as_secs_f64() * 1e3,
                dispatches,
                windows,
            },
        ))
    }
}

impl Drop for LengyelPipelines {
    fn drop(&mut self) {
        // SAFETY: these objects were created by this struct on this device and no command
        // buffer using them is pending (every run waits for its fence).
        unsafe {
            for pipeline in self.pipelines {
                self.device.destroy_pipeline(pipeline, None);
            }
            self.device
                .destroy_pipeline_layout(self.pipeline_layout, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// One buffer with its memory, optionally persistently mapped.
#[derive(Clone, Copy)]
struct Allocation {
    buffer: vk::Buffer,
    memory: vk::DeviceMemory,
    size: u64,
    mapped: *mut u8,
}

/// Everything one run creates; destroyed in `Drop` whatever happens.
struct Run<'a> {
    owner: &'a LengyelPipelines,
    /// Device buffers, one per binding.
    buffers: Vec<Allocation>,
    /// Host-visible staging buffers (staging path only), one per binding.
    staging: Vec<Option<Allocation>>,
    direct: bool,
    pool: vk::CommandPool,
    descriptor_pool: vk::DescriptorPool,
    query_pool: vk::QueryPool,
    fence: vk::Fence,
    params: Params,
    faces: u64,
    vertices: u64,
    max_groups: u64,
    windows: u32,
    timestamps_supported: bool,
    fault: Option<InjectedFault>,
    allocations: std::cell::Cell<u32>,
}

impl<'a> Run<'a> {
    fn new(
        owner: &'a LengyelPipelines,
        queue_family: u32,
        mesh: &Mesh,
        overrides: &LimitOverrides,
    ) -> Result<Self> {
        let device = &owner.device;
        let faces = mesh.triangle_count() as u64;
        let vertices = mesh.vertex_count() as u64;
        let corners = faces * 3;
        let range = overrides
            .max_storage_buffer_range
            .map_or(owner.limits.max_storage_buffer_range, |r| {
                r.min(owner.limits.max_storage_buffer_range)
            }) as u64;
        let max_groups = overrides
            .max_work_group_count
            .map_or(owner.limits.max_compute_work_group_count[0], |g| {
                g.min(owner.limits.max_compute_work_group_count[0])
            })
            .max(1) as u64;
        // Units per window: the largest element of each unit decides, rounded down to a
        // multiple of 64 so every window offset is a multiple of 256 bytes (the largest
        // minStorageBufferOffsetAlignment the spec allows).
        let per_window = |unit: Unit| -> u64 {
            let widest = BINDINGS
                .iter()
                .map(|b| b.layout())
                .filter(|(_, u)| *u == unit)
                .map(|(s, _)| s)
                .max()
                .unwrap_or(4);
            (range / widest) / 64 * 64
        };
        let (vertex_part, face_part, corner_part) = (
            per_window(Unit::Vertex),
            per_window(Unit::Face),
            per_window(Unit::Corner),
        );
        if vertex_part == 0 || face_part == 0 || corner_part == 0 {
            return Err(Error::Gpu(format!(
                "maxStorageBufferRange {range} is too small"
            )));
        }
        let units = |unit: Unit| match unit {
            Unit::Vertex => (vertices + 1, vertex_part),
            Unit::Face => (faces, face_part),
            Unit::Corner => (corners, corner_part),
        };
        let windows = [Unit::Vertex, Unit::Face, Unit::Corner]
            .iter()
            .map(|&u| {
                let (count, per) = units(u);
                count.div_ceil(per)
            })
            .max()
            .unwrap_or(1);
        if windows > PARTS as u64 {
            return Err(Error::Gpu(format!(
                "the mesh needs {windows} windows of maxStorageBufferRange ({range} bytes), more than {PARTS}; use --backend cpu"
            )));
        }
        let direct_type = (!overrides.force_staging)
            .then(|| {
                owner.memory_type(
                    vk::MemoryPropertyFlags::DEVICE_LOCAL
                        | vk::MemoryPropertyFlags::HOST_VISIBLE
                        | vk::MemoryPropertyFlags::HOST_COHERENT,
                )
            })
            .flatten();
        let mut run = Run {
            owner,
            buffers: Vec::new(),
            staging: Vec::new(),
            direct: direct_type.is_some(),
            pool: vk::CommandPool::null(),
            descriptor_pool: vk::DescriptorPool::null(),
            query_pool: vk::QueryPool::null(),
            fence: vk::Fence::null(),
            params: Params {
                base: 0,
                count: 0,
                total: 0,
                vertex_part: vertex_part as u32,
                face_part: face_part as u32,
                corner_part: corner_part as u32,
            },
            faces,
            vertices,
            max_groups,
            windows: windows as u32,
            timestamps_supported: false,
            fault: overrides.fault,
            allocations: std::cell::Cell::new(0),
        };
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::TRANSFER_SRC;
        for binding in BINDINGS {
            let (bytes, unit) = binding.layout();
            let size = (units(unit).0 * bytes).max(16);
            let allocation = match direct_type {
                Some(_) => run.allocate(
                    size,
                    usage,
                    vk::MemoryPropertyFlags::DEVICE_LOCAL
                        | vk::MemoryPropertyFlags::HOST_VISIBLE
                        | vk::MemoryPropertyFlags::HOST_COHERENT,
                )?,
                None => run.allocate(size, usage, vk::MemoryPropertyFlags::DEVICE_LOCAL)?,
            };
            run.buffers.push(allocation);
            let staged = !run.direct && binding != Binding::Records;
            let staging = if staged {
                Some(run.allocate(
                    size,
                    vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST,
                    vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT,
                )?)
            } else {
                None
            };
            run.staging.push(staging);
        }
        let pool_info = vk::CommandPoolCreateInfo::default().queue_family_index(queue_family);
        let pool_sizes = [vk::DescriptorPoolSize::default()
            .ty(vk::DescriptorType::STORAGE_BUFFER)
            .descriptor_count((PARTS * BINDINGS.len()) as u32)];
        let descriptor_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&pool_sizes);
        let query_info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(6);
        // SAFETY: valid create infos; every object is destroyed in Drop.
        unsafe {
            run.pool = device
                .create_command_pool(&pool_info, None)
                .map_err(|e| Error::Gpu(format!("vkCreateCommandPool: {e}")))?;
            run.descriptor_pool = device
                .create_descriptor_pool(&descriptor_info, None)
                .map_err(|e| Error::Gpu(format!("vkCreateDescriptorPool: {e}")))?;
            run.query_pool = device
                .create_query_pool(&query_info, None)
                .map_err(|e| Error::Gpu(format!("vkCreateQueryPool: {e}")))?;
            run.fence = device
                .create_fence(&vk::FenceCreateInfo::default(), None)
                .map_err(|e| Error::Gpu(format!("vkCreateFence: {e}")))?;
        }
        Ok(run)
    }

    /// The injected result for this occurrence of `point`, if the plan says so.
    fn injected(&self, point: FaultPoint, occurrence: u32) -> Option<vk::Result> {
        self.fault
            .filter(|f| f.point == point && f.nth == occurrence)
            .map(|f| f.result)
    }

    fn allocate(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
        flags: vk::MemoryPropertyFlags,
    ) -> Result<Allocation> {
        let device = &self.owner.device;
        let occurrence = self.allocations.get();
        self.allocations.set(occurrence + 1);
        if let Some(result) = self.injected(FaultPoint::Allocation, occurrence) {
            return Err(vulkan_error("vkAllocateMemory (injected)", result));
        }
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid create info; the buffer is destroyed by `free` (or in Drop via `buffers`).
        let buffer = unsafe { device.create_buffer(&info, None) }
            .map_err(|e| Error::Gpu(format!("vkCreateBuffer ({size} bytes): {e}")))?;
        let mut allocation = Allocation {
            buffer,
            memory: vk::DeviceMemory::null(),
            size,
            mapped: std::ptr::null_mut(),
        };
        let result = (|| {
            // SAFETY: the buffer was just created on this device.
            let requirements = unsafe { device.get_buffer_memory_requirements(buffer) };
            let type_index = self
                .owner
                .memory_type_for(requirements.memory_type_bits, flags)
                .ok_or_else(|| Error::Gpu(format!("no memory type with {flags:?}")))?;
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
            // SAFETY: the memory satisfies the buffer's requirements and is bound once.
            unsafe { device.bind_buffer_memory(buffer, allocation.memory, 0) }
                .map_err(|e| Error::Gpu(format!("vkBindBufferMemory: {e}")))?;
            if flags.contains(vk::MemoryPropertyFlags::HOST_VISIBLE) {
                // SAFETY: host-visible memory, mapped once for its whole life and unmapped by
                // vkFreeMemory.
                allocation.mapped = unsafe {
                    device.map_memory(
                        allocation.memory,
                        0,
                        vk::WHOLE_SIZE,
                        vk::MemoryMapFlags::empty(),
                    )
                }
                .map_err(|e| Error::Gpu(format!("vkMapMemory: {e}")))?
                    as *mut u8;
            }
            Ok(())
        })();
        match result {
            Ok(()) => Ok(allocation),
            Err(e) => {
                free(device, allocation);
                Err(e)
            }
        }
    }

    /// The mapped memory an input is written to or an output read from.
    fn host_side(&self, binding: Binding) -> Allocation {
        match self.staging[binding as usize] {
            Some(staging) => staging,
            None => self.buffers[binding as usize],
        }
    }

    fn upload(&mut self, mesh: &Mesh, prepared: &Prepared) -> Result<()> {
        let inputs: [(Binding, &[u8]); 6] = [
            (Binding::Indices, bytemuck::cast_slice(&mesh.indices)),
            (Binding::Positions, bytemuck::cast_slice(&mesh.positions)),
            (Binding::Uvs, bytemuck::cast_slice(&mesh.uvs)),
            (Binding::Normals, bytemuck::cast_slice(&prepared.normals)),
            (
                Binding::Offsets,
                bytemuck::cast_slice(&prepared.adjacency.offsets),
            ),
            (
                Binding::Corners,
                bytemuck::cast_slice(&prepared.adjacency.corners),
            ),
        ];
        for (binding, bytes) in inputs {
            let target = self.host_side(binding);
            assert!(
                bytes.len() as u64 <= target.size,
                "buffer sized for its input"
            );
            // SAFETY: `mapped` covers `size` bytes of host-coherent memory not in use by the
            // device (nothing is submitted yet), and the source does not overlap it.
            unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), target.mapped, bytes.len()) };
        }
        Ok(())
    }

    fn record_and_submit(&mut self, queue: vk::Queue) -> Result<u32> {
        let device = &self.owner.device;
        let allocate_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool is ours; the command buffer is freed with the pool.
        let command_buffer = unsafe { device.allocate_command_buffers(&allocate_info) }
            .map_err(|e| Error::Gpu(format!("vkAllocateCommandBuffers: {e}")))?[0];
        let set_layouts = [self.owner.set_layout];
        let set_info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(self.descriptor_pool)
            .set_layouts(&set_layouts);
        // SAFETY: the pool was sized for one set of this layout.
        let set = unsafe { device.allocate_descriptor_sets(&set_info) }
            .map_err(|e| Error::Gpu(format!("vkAllocateDescriptorSets: {e}")))?[0];
        self.write_descriptors(set);

        let compute_stage = vk::PipelineStageFlags::COMPUTE_SHADER;
        let barrier = |src: vk::AccessFlags, dst: vk::AccessFlags| {
            [vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst)]
        };
        let mut dispatches = 0u32;
        // SAFETY: recording into a command buffer we own, with objects that live until the
        // fence below has signalled; every barrier states the hazard it resolves.
        unsafe {
            device
                .begin_command_buffer(
                    command_buffer,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .map_err(|e| Error::Gpu(format!("vkBeginCommandBuffer: {e}")))?;
            if self.timestamps_supported {
                device.cmd_reset_query_pool(command_buffer, self.query_pool, 0, 6);
            }
            self.timestamp(command_buffer, vk::PipelineStageFlags::TOP_OF_PIPE, 0);
            if !self.direct {
                for (binding, staging) in BINDINGS.iter().zip(&self.staging) {
                    if let (Some(staging), true) = (staging, is_input(*binding)) {
                        let region = [vk::BufferCopy::default().size(staging.size)];
                        device.cmd_copy_buffer(
                            command_buffer,
                            staging.buffer,
                            self.buffers[*binding as usize].buffer,
                            &region,
                        );
                    }
                }
                // Barrier: the staging copies must land before the passes read the inputs.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    vk::PipelineStageFlags::TRANSFER,
                    compute_stage,
                    vk::DependencyFlags::empty(),
                    &barrier(
                        vk::AccessFlags::TRANSFER_WRITE,
                        vk::AccessFlags::SHADER_READ,
                    ),
                    &[],
                    &[],
                );
            }
            // Direct path: host writes to coherent memory before vkQueueSubmit are visible to
            // the device without a barrier (the submit's implicit host-write ordering).
            self.timestamp(command_buffer, vk::PipelineStageFlags::BOTTOM_OF_PIPE, 1);
            device.cmd_bind_descriptor_sets(
                command_buffer,
                vk::PipelineBindPoint::COMPUTE,
                self.owner.pipeline_layout,
                0,
                &[set],
                &[],
            );

            dispatches += self.dispatch(command_buffer, 0, self.faces);
            self.timestamp(command_buffer, vk::PipelineStageFlags::BOTTOM_OF_PIPE, 2);
            // Barrier: pass 1 writes the face records that the resolve pass reads (any face's).
            device.cmd_pipeline_barrier(
                command_buffer,
                compute_stage,
                compute_stage,
                vk::DependencyFlags::empty(),
                &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::SHADER_READ),
                &[],
                &[],
            );

            dispatches += self.dispatch(command_buffer, 1, self.faces);
            self.timestamp(command_buffer, vk::PipelineStageFlags::BOTTOM_OF_PIPE, 3);
            // Barrier: the resolve pass writes the orientations that the vertex pass reads.
            device.cmd_pipeline_barrier(
                command_buffer,
                compute_stage,
                compute_stage,
                vk::DependencyFlags::empty(),
                &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::SHADER_READ),
                &[],
                &[],
            );

            dispatches += self.dispatch(command_buffer, 2, self.vertices);
            self.timestamp(command_buffer, vk::PipelineStageFlags::BOTTOM_OF_PIPE, 4);
            if self.direct {
                // Barrier: make the shader writes of orientations and slots visible to host reads
                // after the fence.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute_stage,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::HOST_READ),
                    &[],
                    &[],
                );
            } else {
                // Barrier: the shader writes must land before the copies back to staging read them.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute_stage,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::DependencyFlags::empty(),
                    &barrier(
                        vk::AccessFlags::SHADER_WRITE,
                        vk::AccessFlags::TRANSFER_READ,
                    ),
                    &[],
                    &[],
                );
                for binding in [Binding::Orientations, Binding::Slots] {
                    let staging =
                        self.staging[binding as usize].expect("outputs have staging buffers");
                    let region = [vk::BufferCopy::default().size(staging.size)];
                    device.cmd_copy_buffer(
                        command_buffer,
                        self.buffers[binding as usize].buffer,
                        staging.buffer,
                        &region,
                    );
                }
                // Barrier: the copies into staging must be visible to host reads after the fence.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::TRANSFER_WRITE, vk::AccessFlags::HOST_READ),
                    &[],
                    &[],
                );
            }
            self.timestamp(command_buffer, vk::PipelineStageFlags::BOTTOM_OF_PIPE, 5);
            device
                .end_command_buffer(command_buffer)
                .map_err(|e| Error::Gpu(format!("vkEndCommandBuffer: {e}")))?;
            let command_buffers = [command_buffer];
            let submit = [vk::SubmitInfo::default().command_buffers(&command_buffers)];
            if let Some(result) = self.injected(FaultPoint::Submit, 0) {
                return Err(vulkan_error("vkQueueSubmit (injected)", result));
            }
            device
                .queue_submit(queue, &submit, self.fence)
                .map_err(|e| vulkan_error("vkQueueSubmit", e))?;
            device
                .wait_for_fences(&[self.fence], true, u64::MAX)
                .map_err(|e| vulkan_error("vkWaitForFences", e))?;
            if let Some(result) = self.injected(FaultPoint::Wait, 0) {
                return Err(vulkan_error("vkWaitForFences (injected)", result));
            }
        }
        Ok(dispatches)
    }

    /// Records pass `pipeline` over `items` items in dispatches of at most `max_groups`
    /// workgroups; the dispatches write disjoint items, so they need no barrier between them.
    ///
    /// # Safety
    /// `command_buffer` must be recording, with the descriptor set bound.
    unsafe fn dispatch(
        &self,
        command_buffer: vk::CommandBuffer,
        pipeline: usize,
        items: u64,
    ) -> u32 {
        let device = &self.owner.device;
        let per_dispatch = self.max_groups * WORKGROUP_SIZE;
        let mut count = 0;
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
            device.cmd_bind_pipeline(
                command_buffer,
                vk::PipelineBindPoint::COMPUTE,
                self.owner.pipelines[pipeline],
            );
            let mut base = 0u64;
            while base < items {
                let n = (items - base).min(per_dispatch);
                let params = Params {
                    base: base as u32,
                    count: n as u32,
                    total: items as u32,
                    ..self.params
                };
                device.cmd_push_constants(
                    command_buffer,
                    self.owner.pipeline_layout,
                    vk::ShaderStageFlags::COMPUTE,
                    0,
                    bytemuck::bytes_of(&params),
                );
                device.cmd_dispatch(command_buffer, n.div_ceil(WORKGROUP_SIZE) as u32, 1, 1);
                base += n;
                count += 1;
            }
        }
        count
    }

    /// Writes timestamp `query` when the queue supports timestamps.
    ///
    /// # Safety
    /// `command_buffer` must be recording.
    unsafe fn timestamp(
        &self,
        command_buffer: vk::CommandBuffer,
        stage: vk::PipelineStageFlags,
        query: u32,
    ) {
        if self.timestamps_supported {
            // SAFETY: guaranteed by the caller; the query was reset at the start of the buffer.
            unsafe {
                self.owner
                    .device
                    .cmd_write_timestamp(command_buffer, stage, self.query_pool, query)
            };
        }
    }

    fn write_descriptors(&self, set: vk::DescriptorSet) {
        let device = &self.owner.device;
        let infos: Vec<Vec<vk::DescriptorBufferInfo>> = BINDINGS
            .iter()
            .map(|&binding| {
                let (bytes, unit) = binding.layout();
                let per = match unit {
                    Unit::Vertex => self.params.vertex_part,
                    Unit::Face => self.params.face_part,
                    Unit::Corner => self.params.corner_part,
                } as u64;
                let window = per * bytes;
                let buffer = self.buffers[binding as usize];
                let last = (buffer.size - 1) / window;
                (0..PARTS as u64)
                    .map(|p| {
                        // Windows past the end repeat the last one: bound but never read.
                        let offset = p.min(last) * window;
                        vk::DescriptorBufferInfo::default()
                            .buffer(buffer.buffer)
                            .offset(offset)
                            .range(window.min(buffer.size - offset))
                    })
                    .collect()
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = BINDINGS
            .iter()
            .zip(&infos)
            .map(|(&binding, info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(binding as u32)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .buffer_info(info)
            })
            .collect();
        // SAFETY: the set and buffers are ours and no command using the set is pending.
        unsafe { device.update_descriptor_sets(&writes, &[]) };
    }

    fn download(&self) -> Result<(Vec<f32>, Vec<VertexSlots>)> {
        let orientations = self.host_side(Binding::Orientations);
        let slots = self.host_side(Binding::Slots);
        // SAFETY: the fence has signalled and the barriers made the writes host-visible; the
        // mapped ranges hold at least `faces` floats and `vertices` slots.
        unsafe {
            let mut o = vec![0f32; self.faces as usize];
            std::ptr::copy_nonoverlapping(
                orientations.mapped,
                o.as_mut_ptr() as *mut u8,
                o.len() * 4,
            );
            let mut s = vec![
                VertexSlots {
                    plus: [0.0; 4],
                    minus: [0.0; 4]
                };
                self.vertices as usize
            ];
            std::ptr::copy_nonoverlapping(slots.mapped, s.as_mut_ptr() as *mut u8, s.len() * 32);
            Ok((o, s))
        }
    }

    /// The six timestamps, or `None` when the queue does not support them.
    fn timestamps(&self) -> Result<Option<[u64; 6]>> {
        if !self.timestamps_supported {
            return Ok(None);
        }
        let mut ticks = [0u64; 6];
        // SAFETY: the queries were reset and written in the submitted command buffer, which
        // has completed.
        let result = unsafe {
            self.owner.device.get_query_pool_results(
                self.query_pool,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64,
            )
        };
        Ok(result.ok().map(|_| ticks))
    }
}

fn is_input(binding: Binding) -> bool {
    !matches!(
        binding,
        Binding::Records | Binding::Orientations | Binding::Slots
    )
}

fn free(device: &ash::Device, allocation: Allocation) {
    // SAFETY: the buffer and memory were created on this device by `Run::allocate` and no
    // pending work uses them (runs wait for their fence before dropping).
    unsafe {
        device.destroy_buffer(allocation.buffer, None);
        if allocation.memory != vk::DeviceMemory::null() {
            device.free_memory(allocation.memory, None);
        }
    }
}

impl Drop for Run<'_> {
    fn drop(&mut self) {
        let device = &self.owner.device;
        // SAFETY: the objects are ours; if a submit happened we waited on its fence, and if
        // waiting failed (device lost) the device is idle by definition.
        unsafe {
            if self.fence != vk::Fence::null() {
                device.destroy_fence(self.fence, None);
            }
            device.destroy_query_pool(self.query_pool, None);
            device.destroy_descriptor_pool(self.descriptor_pool, None);
            device.destroy_command_pool(self.pool, None);
        }
        for allocation in self
            .buffers
            .drain(..)
            .chain(self.staging.drain(..).flatten())
        {
            free(device, allocation);
        }
    }
}

impl LengyelPipelines {
    fn memory_type(&self, flags: vk::MemoryPropertyFlags) -> Option<u32> {
        self.memory_type_for(u32::MAX, flags)
    }

    fn memory_type_for(&self, type_bits: u32, flags: vk::MemoryPropertyFlags) -> Option<u32> {
        (0..self.memory_properties.memory_type_count).find(|&i| {
            type_bits & (1 << i) != 0
                && self.memory_properties.memory_types[i as usize]
                    .property_flags
                    .contains(flags)
        })
    }
}
