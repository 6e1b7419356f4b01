//! A minimal "engine" in plain ash, for examples/embed.rs and tests/embedding.rs: its own
//! instance (optionally with validation), device, queue, device-local buffers filled through
//! staging copies, one-shot command buffers and fences. tbn borrows all of it.
#![allow(dead_code)]

use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

pub struct Buffer {
    pub buffer: vk::Buffer,
    pub memory: vk::DeviceMemory,
    pub size: u64,
}

pub struct Engine {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    pub messages: Arc<Mutex<Vec<String>>>,
    pub physical_device: vk::PhysicalDevice,
    pub device: ash::Device,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pool: vk::CommandPool,
    memory: vk::PhysicalDeviceMemoryProperties,
}

unsafe extern "system" fn on_message(
    _severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: valid for the call; user_data is the engine's Arc<Mutex>, alive while the messenger is.
    unsafe {
        let text = CStr::from_ptr((*data).p_message)
            .to_string_lossy()
            .into_owned();
        (*(user_data as *const Mutex<Vec<String>>))
            .lock()
            .unwrap()
            .push(text);
    }
    vk::FALSE
}

impl Engine {
    /// `validation`: None, Some(false) core validation, Some(true) with synchronization validation.
    pub fn new(validation: Option<bool>) -> Result<Self, String> {
        Self::with_api_version(validation, vk::API_VERSION_1_2)
    }

    /// [`Engine::new`] with an instance of `api_version`.
    pub fn with_api_version(validation: Option<bool>, api_version: u32) -> Result<Self, String> {
        // SAFETY: example code; the loader is kept alive in the struct.
        unsafe {
            let entry = ash::Entry::load().map_err(|e| format!("no Vulkan loader: {e}"))?;
            let app = vk::ApplicationInfo::default().api_version(api_version);
            let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
            let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
            let sync = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
            let mut features =
                vk::ValidationFeaturesEXT::default().enabled_validation_features(&sync);
            let mut info = vk::InstanceCreateInfo::default().application_info(&app);
            if validation.is_some() {
                info = info
                    .enabled_layer_names(&layers)
                    .enabled_extension_names(&extensions);
            }
            if validation == Some(true) {
                info = info.push_next(&mut features);
            }
            let instance = entry
                .create_instance(&info, None)
                .map_err(|e| format!("vkCreateInstance: {e}"))?;
            let messages: Arc<Mutex<Vec<String>>> = Arc::default();
            let debug = if validation.is_some() {
                let debug = ash::ext::debug_utils::Instance::new(&entry, &instance);
                let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                    .message_severity(
                        vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                            | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                    )
                    .message_type(
                        vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                            | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                            | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                    )
                    .pfn_user_callback(Some(on_message))
                    .user_data(Arc::as_ptr(&messages) as *mut c_void);
                let messenger = debug
                    .create_debug_utils_messenger(&info, None)
                    .map_err(|e| format!("messenger: {e}"))?;
                Some((debug, messenger))
            } else {
                None
            };
            let physical_device = *instance
                .enumerate_physical_devices()
                .map_err(|e| e.to_string())?
                .first()
                .ok_or("no Vulkan device")?;
            let queue_family = instance
                .get_physical_device_queue_family_properties(physical_device)
                .iter()
                .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
                .ok_or("no compute queue")? as u32;
            let priorities = [1.0];
            let queues = [vk::DeviceQueueCreateInfo::default()
                .queue_family_index(queue_family)
                .queue_priorities(&priorities)];
            let device = instance
                .create_device(
                    physical_device,
                    &vk::DeviceCreateInfo::default().queue_create_infos(&queues),
                    None,
                )
                .map_err(|e| format!("vkCreateDevice: {e}"))?;
            let queue = device.get_device_queue(queue_family, 0);
            let pool = device
                .create_command_pool(
                    &vk::CommandPoolCreateInfo::default().queue_family_index(queue_family),
                    None,
                )
                .map_err(|e| e.to_string())?;
            let memory = instance.get_physical_device_memory_properties(physical_device);
            Ok(Engine {
                entry,
                instance,
                debug,
                messages,
                physical_device,
                device,
                queue,
                queue_family,
                pool,
                memory,
            })
        }
    }

    fn memory_type(&self, bits: u32, flags: vk::MemoryPropertyFlags) -> u32 {
        // The first allowed type with every flag: types are ordered by preference.
        (0..self.memory.memory_type_count)
            .find(|&i| {
                bits & (1 << i) != 0
                    && self.memory.memory_types[i as usize]
                        .property_flags
                        .contains(flags)
            })
            .expect("memory type")
    }

    pub fn buffer(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
        flags: vk::MemoryPropertyFlags,
    ) -> Buffer {
        // SAFETY: plain buffer creation; destroyed by `destroy`.
        unsafe {
            let buffer = self
                .device
                .create_buffer(
                    &vk::BufferCreateInfo::default().size(size).usage(usage),
                    None,
                )
                .unwrap();
            let requirements = self.device.get_buffer_memory_requirements(buffer);
            let info = vk::MemoryAllocateInfo::default()
                .allocation_size(requirements.size)
                .memory_type_index(self.memory_type(requirements.memory_type_bits, flags));
            let memory = self.device.allocate_memory(&info, None).unwrap();
            self.device.bind_buffer_memory(buffer, memory, 0).unwrap();
            Buffer {
                buffer,
                memory,
                size,
            }
        }
    }

    pub fn destroy(&self, buffer: Buffer) {
        // SAFETY: the engine only destroys buffers after the work using them has finished.
        unsafe {
            self.device.destroy_buffer(buffer.buffer, None);
            self.device.free_memory(buffer.memory, None);
        }
    }

    /// A device-local buffer filled with `bytes` through a staging copy, with `usage` added.
    pub fn device_buffer(&self, bytes: &[u8], usage: vk::BufferUsageFlags) -> Buffer {
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let staging = self.buffer(bytes.len() as u64, vk::BufferUsageFlags::TRANSFER_SRC, host);
        let target = self.buffer(
            bytes.len() as u64,
            usage | vk::BufferUsageFlags::TRANSFER_DST | vk::BufferUsageFlags::TRANSFER_SRC,
            vk::MemoryPropertyFlags::DEVICE_LOCAL,
        );
        // SAFETY: mapping host-visible memory of the right size; the copy completes before return.
        unsafe {
            let ptr = self
                .device
                .map_memory(
                    staging.memory,
                    0,
                    vk::WHOLE_SIZE,
                    vk::MemoryMapFlags::empty(),
                )
                .unwrap();
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), ptr as *mut u8, bytes.len());
            self.device.unmap_memory(staging.memory);
            self.submit(|cb| {
                self.device.cmd_copy_buffer(
                    cb,
                    staging.buffer,
                    target.buffer,
                    &[vk::BufferCopy::default().size(bytes.len() as u64)],
                );
            });
        }
        self.destroy(staging);
        target
    }

    /// Reads `size` bytes of a device-local buffer back through a staging copy.
    pub fn read(&self, buffer: &Buffer, offset: u64, size: u64) -> Vec<u8> {
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let staging = self.buffer(size.max(4), vk::BufferUsageFlags::TRANSFER_DST, host);
        let mut out = vec![0u8; size as usize];
        // SAFETY: the copy finishes (fence) before the host reads; barrier below.
        unsafe {
            self.submit(|cb| {
                self.device.cmd_copy_buffer(
                    cb,
                    buffer.buffer,
                    staging.buffer,
                    &[vk::BufferCopy::default()
                        .src_offset(offset)
                        .size(size.max(4))],
                );
                // Barrier: the copy must be visible to the host read after the fence.
                let barrier = [vk::MemoryBarrier::default()
                    .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                    .dst_access_mask(vk::AccessFlags::HOST_READ)];
                self.device.cmd_pipeline_barrier(
                    cb,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier,
                    &[],
                    &[],
                );
            });
            let ptr = self
                .device
                .map_memory(
                    staging.memory,
                    0,
                    vk::WHOLE_SIZE,
                    vk::MemoryMapFlags::empty(),
                )
                .unwrap();
            std::ptr::copy_nonoverlapping(ptr as *const u8, out.as_mut_ptr(), size as usize);
            self.device.unmap_memory(staging.memory);
        }
        self.destroy(staging);
        out
    }

    /// Records with `f` into a fresh command buffer, submits it and waits on a fence.
    pub fn submit(&self, f: impl FnOnce(vk::CommandBuffer)) {
        // SAFETY: one-shot command buffer from the engine's pool, waited on before freeing.
        unsafe {
            let info = vk::CommandBufferAllocateInfo::default()
                .command_pool(self.pool)
                .command_buffer_count(1);
            let cb = self.device.allocate_command_buffers(&info).unwrap()[0];
            self.device
                .begin_command_buffer(cb, &vk::CommandBufferBeginInfo::default())
                .unwrap();
            f(cb);
            self.device.end_command_buffer(cb).unwrap();
            let fence = self
                .device
                .create_fence(&vk::FenceCreateInfo::default(), None)
                .unwrap();
            let cbs = [cb];
            self.device
                .queue_submit(
                    self.queue,
                    &[vk::SubmitInfo::default().command_buffers(&cbs)],
                    fence,
                )
                .unwrap();
            self.device
                .wait_for_fences(&[fence], true, u64::MAX)
                .unwrap();
            self.device.destroy_fence(fence, None);
            self.device.free_command_buffers(self.pool, &cbs);
        }
    }

    /// Records with `f` into a fresh command buffer and frees it without submitting it.
    pub fn record_only(&self, f: impl FnOnce(vk::CommandBuffer)) {
        // SAFETY: a command buffer of the engine's pool, never submitted, freed at once.
        unsafe {
            let info = vk::CommandBufferAllocateInfo::default()
                .command_pool(self.pool)
                .command_buffer_count(1);
            let cb = self.device.allocate_command_buffers(&info).unwrap()[0];
            self.device
                .begin_command_buffer(cb, &vk::CommandBufferBeginInfo::default())
                .unwrap();
            f(cb);
            self.device.end_command_buffer(cb).unwrap();
            self.device.free_command_buffers(self.pool, &[cb]);
        }
    }

    /// Destroys the device and instance; returns every validation message seen, teardown included.
    pub fn close(mut self) -> Vec<String> {
        // SAFETY: the caller has dropped everything created on the device.
        unsafe {
            self.device.device_wait_idle().unwrap();
            self.device.destroy_command_pool(self.pool, None);
            self.device.destroy_device(None);
            if let Some((debug, messenger)) = self.debug.take() {
                debug.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
        }
        let messages = self.messages.lock().unwrap().clone();
        messages
    }
}

/// How the engine lays out its vertex data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// One buffer, 16 bytes of header, then position, normal, uv and a pad per vertex (36 bytes).
    Interleaved,
    /// One buffer per attribute, tightly packed.
    Separate,
}

/// A mesh in device-local engine buffers, described for tbn.
pub struct Uploaded {
    pub buffers: Vec<Buffer>,
    pub input: tbn::gpu::MeshInput,
}

const STORAGE: vk::BufferUsageFlags = tbn::gpu::REQUIREMENTS.buffer_usage;

fn whole(buffer: &Buffer) -> tbn::gpu::BufferRange {
    tbn::gpu::BufferRange {
        buffer: buffer.buffer,
        offset: 0,
        size: buffer.size,
    }
}

pub fn upload(engine: &Engine, mesh: &tbn::Mesh, layout: Layout) -> Uploaded {
    let normals = tbn::normals::input_normals(mesh);
    let vertices = mesh.vertex_count() as u32;
    let index_buffer = engine.device_buffer(
        bytemuck::cast_slice(&mesh.indices),
        STORAGE | vk::BufferUsageFlags::INDEX_BUFFER,
    );
    let stream = |buffer: &Buffer, offset: u64, stride: u64| tbn::gpu::VertexStream {
        range: whole(buffer),
        offset,
        stride,
    };
    match layout {
        Layout::Interleaved => {
            let mut words: Vec<f32> = vec![0.0; 4];
            for v in 0..mesh.vertex_count() {
                words.extend_from_slice(&mesh.positions[v]);
                words.extend_from_slice(&normals[v]);
                words.extend_from_slice(&mesh.uvs[v]);
                words.push(0.0);
            }
            let vertex_buffer = engine.device_buffer(
                bytemuck::cast_slice(&words),
                STORAGE | vk::BufferUsageFlags::VERTEX_BUFFER,
            );
            let input = tbn::gpu::MeshInput {
                vertex_count: vertices,
                triangle_count: mesh.triangle_count() as u32,
                indices: whole(&index_buffer),
                positions: stream(&vertex_buffer, 16, 36),
                normals: stream(&vertex_buffer, 28, 36),
                uvs: stream(&vertex_buffer, 40, 36),
                index_type: tbn::gpu::IndexType::U32,
                uvs_v_down: false,
            };
            Uploaded {
                buffers: vec![index_buffer, vertex_buffer],
                input,
            }
        }
        Layout::Separate => {
            let usage = STORAGE | vk::BufferUsageFlags::VERTEX_BUFFER;
            let positions = engine.device_buffer(bytemuck::cast_slice(&mesh.positions), usage);
            let uvs = engine.device_buffer(bytemuck::cast_slice(&mesh.uvs), usage);
            let normal_buffer = engine.device_buffer(bytemuck::cast_slice(&normals), usage);
            let input = tbn::gpu::MeshInput {
                vertex_count: vertices,
                triangle_count: mesh.triangle_count() as u32,
                indices: whole(&index_buffer),
                positions: stream(&positions, 0, 12),
                uvs: stream(&uvs, 0, 8),
                normals: stream(&normal_buffer, 0, 12),
                index_type: tbn::gpu::IndexType::U32,
                uvs_v_down: false,
            };
            Uploaded {
                buffers: vec![index_buffer, positions, uvs, normal_buffer],
                input,
            }
        }
    }
}

/// One device-local output buffer holding the three output ranges, each at a 256-byte boundary.
pub struct Outputs {
    pub buffer: Buffer,
    pub output: tbn::gpu::MeshOutput,
    pub vertex_count: u32,
}

/// Sized for mikktspace (room for `V + 3F` output vertices; lengyel needs less).
pub fn outputs(engine: &Engine, input: &tbn::gpu::MeshInput) -> Outputs {
    let sizes = tbn::gpu::output_sizes(
        tbn::Algorithm::Mikktspace,
        input.vertex_count,
        input.triangle_count,
    );
    let align = |x: u64| x.next_multiple_of(256);
    let (t, i) = (0, align(sizes.tangents));
    let info = i + align(sizes.indices);
    let buffer = engine.buffer(
        info + sizes.info,
        STORAGE
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::VERTEX_BUFFER
            | vk::BufferUsageFlags::INDEX_BUFFER,
        vk::MemoryPropertyFlags::DEVICE_LOCAL,
    );
    let range = |offset: u64, size: u64| tbn::gpu::BufferRange {
        buffer: buffer.buffer,
        offset,
        size,
    };
    let output = tbn::gpu::MeshOutput {
        tangents: range(t, sizes.tangents),
        indices: range(i, sizes.indices),
        info: range(info, sizes.info),
        vertices: None,
    };
    Outputs {
        buffer,
        output,
        vertex_count: input.vertex_count,
    }
}

/// The info header the passes wrote.
pub fn read_header(engine: &Engine, outputs: &Outputs) -> tbn::gpu::InfoHeader {
    let o = &outputs.output;
    let words: Vec<u32> = bytemuck::pod_collect_to_vec(&engine.read(
        &outputs.buffer,
        o.info.offset,
        4 * tbn::gpu::INFO_WORDS as u64,
    ));
    tbn::gpu::InfoHeader::decode(&words.try_into().unwrap(), outputs.vertex_count)
}

/// Reads the results back: tangents (V + splits), indices, and the source of every vertex.
pub fn read_back(engine: &Engine, outputs: &Outputs) -> (Vec<[f32; 4]>, Vec<u32>, Vec<u32>) {
    let o = &outputs.output;
    let info: Vec<u32> =
        bytemuck::pod_collect_to_vec(&engine.read(&outputs.buffer, o.info.offset, o.info.size));
    let vertices = outputs.vertex_count as usize;
    let header = tbn::gpu::InfoHeader::decode(
        info[..tbn::gpu::INFO_WORDS].try_into().unwrap(),
        outputs.vertex_count,
    );
    let splits = header.split_vertices as usize;
    let tangent_bytes = engine.read(
        &outputs.buffer,
        o.tangents.offset,
        16 * (vertices + splits) as u64,
    );
    let tangents: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec::<u8, f32>(&tangent_bytes)
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    let indices = bytemuck::pod_collect_to_vec(&engine.read(
        &outputs.buffer,
        o.indices.offset,
        o.indices.size,
    ));
    let mut source: Vec<u32> = (0..vertices as u32).collect();
    let first = tbn::gpu::INFO_WORDS;
    source.extend_from_slice(&info[first..first + splits]);
    (tangents, indices, source)
}

/// The barrier tbn's contract asks for after its passes, before the engine reads the outputs
/// (here: transfer reads for the read-back, and vertex/index fetch for drawing).
pub fn after_tbn(engine: &Engine, command_buffer: vk::CommandBuffer) {
    let barrier = [vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE)
        .dst_access_mask(
            vk::AccessFlags::TRANSFER_READ
                | vk::AccessFlags::VERTEX_ATTRIBUTE_READ
                | vk::AccessFlags::INDEX_READ,
        )];
    // SAFETY: recording into the engine's command buffer.
    unsafe {
        engine.device.cmd_pipeline_barrier(
            command_buffer,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::VERTEX_INPUT,
            vk::DependencyFlags::empty(),
            &barrier,
            &[],
            &[],
        )
    };
}

/// The barrier tbn's contract asks for before its passes: the engine's uploads (transfer
/// writes) visible to compute-shader reads.
pub fn before_tbn(engine: &Engine, command_buffer: vk::CommandBuffer) {
    let barrier = [vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
        .dst_access_mask(vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE)];
    // SAFETY: recording into the engine's command buffer.
    unsafe {
        engine.device.cmd_pipeline_barrier(
            command_buffer,
            vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::DependencyFlags::empty(),
            &barrier,
            &[],
            &[],
        )
    };
}
