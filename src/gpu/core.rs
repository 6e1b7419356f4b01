//! The embeddable GPU core of both algorithms. It borrows the caller's device, records into
//! the caller's command buffer, reads the caller's buffers and writes the caller's buffers; it
//! owns (and destroys) only its pipelines, layouts, descriptor pools and scratch buffers.
//!
//! Everything runs on the device, the adjacency and the welding included, so an engine needs no
//! host round trip. Both algorithms start with the adjacency of the input vertices and the unit
//! normals:
//!
//! ```text
//! count_corners ─▶ scan ─▶ scatter_corners ─▶ sort_normals
//!   (per corner)            (per corner)       (per vertex)
//! lengyel:    face_frames ─▶ resolve_orientation ─▶ vertex_frames ─▶ scan ─▶ assemble_vertices
//!             (per face)     (per face)             (per vertex)             + assemble_indices
//! mikktspace: weld_insert ─▶ weld_resolve ─▶ welded adjacency (count, scan, scatter, sort)
//!             (per vertex, hash table)       ─▶ mikk_faces ─▶ mikk_neighbors ─▶ mikk_orientation
//!                                               (per face)    (per face)        (per face)
//!             ─▶ mikk_groups ─▶ mikk_assemble_count ─▶ scan ─▶ mikk_assemble
//!                (per welded vertex)  (per vertex)              (per vertex)
//! ```
//!
//! Each pass mirrors a function of [`crate::lengyel`], [`crate::mikktspace`] or
//! [`crate::mesh::Adjacency`] operation for operation. On lavapipe lengyel is bit-identical to the
//! CPU reference; mikktspace agrees in every split and `w`, and within 0.001 degrees (the GPU's
//! `acos` is not Rust's).
//!
//! # Contract of [`TangentPipelines::record`]
//! - **Before:** the caller's writes to the index, position, UV and normal buffers must be
//!   visible to compute-shader reads: a barrier from the writing stage to
//!   `COMPUTE_SHADER` / `SHADER_READ` (for a transfer upload: `TRANSFER` / `TRANSFER_WRITE` to
//!   `COMPUTE_SHADER` / `SHADER_READ`). tbn does not touch the output buffers before its
//!   passes write them, but any earlier use of them by the caller must be finished (a barrier
//!   to `COMPUTE_SHADER` / `SHADER_WRITE`).
//! - **After:** tbn's last writes to the tangent, index and info buffers are compute-shader
//!   writes: put a barrier from `COMPUTE_SHADER` / `SHADER_WRITE` to the stage that reads them
//!   (`VERTEX_ATTRIBUTE_INPUT` / `VERTEX_ATTRIBUTE_READ`, `INDEX_INPUT` / `INDEX_READ`,
//!   `TRANSFER` / `TRANSFER_READ` or `HOST` / `HOST_READ`).
//! - **Splits:** the output has at most `2 V` vertices (lengyel) or `V + 3 F` (mikktspace; see
//!   [`output_sizes`]). Word 0 of the info buffer is the number of split vertices `s`; the
//!   output vertex count is `V + s`. Vertex `V + k` copies input vertex `info[4 + k]` (copy its
//!   other attributes from there); words 1, 2 and 3 count fallback tangents, degenerate faces
//!   and mirrored faces. Engines that want no split keep the old index buffer and the first `V`
//!   tangents.
//! - **Lifetime:** the returned [`Recording`] owns the scratch buffers the commands use; drop it
//!   only after the command buffer has completed.

use crate::error::{Error, Result};
use crate::lengyel::input_normals;
use crate::mesh::Mesh;
use crate::tangents::{Stats, Tangents};
use crate::Algorithm;
use ash::vk;
use std::cell::Cell;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

/// Windows per binding; `PARTS` in `shaders/common.glsl`.
pub const PARTS: usize = 3;
/// Bindings in the descriptor set layout; `shaders/common.glsl` declares them.
pub const BINDINGS: usize = 9;
const WORKGROUP_SIZE: u64 = 64;
/// Words per scan chunk; `CHUNK` in `shaders/common.glsl`.
const CHUNK: u64 = 256;
/// Words of statistics at the start of the info buffer.
pub const INFO_WORDS: u64 = 4;

/// The passes, in recording order of first use; one SPIR-V module each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    CountCorners,
    ScanChunks,
    ScanTotals,
    ScanAdd,
    ScatterCorners,
    SortNormals,
    FaceFrames,
    ResolveOrientation,
    VertexFrames,
    AssembleVertices,
    AssembleIndices,
    WeldInsert,
    WeldResolve,
    MikkFaces,
    MikkNeighbors,
    MikkOrientation,
    MikkGroups,
    MikkAssembleCount,
    MikkAssemble,
}

impl Pass {
    /// Whether `algorithm` records this pass.
    fn used_by(self, algorithm: Algorithm) -> bool {
        use Pass::*;
        match self {
            CountCorners | ScanChunks | ScanTotals | ScanAdd | ScatterCorners | SortNormals => true,
            FaceFrames | ResolveOrientation | VertexFrames | AssembleVertices | AssembleIndices => {
                algorithm == Algorithm::Lengyel
            }
            WeldInsert | WeldResolve | MikkFaces | MikkNeighbors | MikkOrientation | MikkGroups
            | MikkAssembleCount | MikkAssemble => algorithm == Algorithm::Mikktspace,
        }
    }
}

const PASSES: [(Pass, &[u8]); 19] = [
    (
        Pass::CountCorners,
        include_bytes!("../../shaders/spv/count_corners.spv"),
    ),
    (
        Pass::ScanChunks,
        include_bytes!("../../shaders/spv/scan_chunks.spv"),
    ),
    (
        Pass::ScanTotals,
        include_bytes!("../../shaders/spv/scan_totals.spv"),
    ),
    (
        Pass::ScanAdd,
        include_bytes!("../../shaders/spv/scan_add.spv"),
    ),
    (
        Pass::ScatterCorners,
        include_bytes!("../../shaders/spv/scatter_corners.spv"),
    ),
    (
        Pass::SortNormals,
        include_bytes!("../../shaders/spv/sort_normals.spv"),
    ),
    (
        Pass::FaceFrames,
        include_bytes!("../../shaders/spv/face_frames.spv"),
    ),
    (
        Pass::ResolveOrientation,
        include_bytes!("../../shaders/spv/resolve_orientation.spv"),
    ),
    (
        Pass::VertexFrames,
        include_bytes!("../../shaders/spv/vertex_frames.spv"),
    ),
    (
        Pass::AssembleVertices,
        include_bytes!("../../shaders/spv/assemble_vertices.spv"),
    ),
    (
        Pass::AssembleIndices,
        include_bytes!("../../shaders/spv/assemble_indices.spv"),
    ),
    (
        Pass::WeldInsert,
        include_bytes!("../../shaders/spv/weld_insert.spv"),
    ),
    (
        Pass::WeldResolve,
        include_bytes!("../../shaders/spv/weld_resolve.spv"),
    ),
    (
        Pass::MikkFaces,
        include_bytes!("../../shaders/spv/mikk_faces.spv"),
    ),
    (
        Pass::MikkNeighbors,
        include_bytes!("../../shaders/spv/mikk_neighbors.spv"),
    ),
    (
        Pass::MikkOrientation,
        include_bytes!("../../shaders/spv/mikk_orientation.spv"),
    ),
    (
        Pass::MikkGroups,
        include_bytes!("../../shaders/spv/mikk_groups.spv"),
    ),
    (
        Pass::MikkAssembleCount,
        include_bytes!("../../shaders/spv/mikk_assemble_count.spv"),
    ),
    (
        Pass::MikkAssemble,
        include_bytes!("../../shaders/spv/mikk_assemble.spv"),
    ),
];

/// The bindings of `shaders/common.glsl`, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Binding {
    IndexIn = 0,
    PositionIn,
    UvIn,
    NormalIn,
    VertexScratch,
    FaceScratch,
    TangentOut,
    IndexOut,
    InfoOut,
}

/// Push constants; `Params` in `shaders/common.glsl`. Offsets and strides are in 32-bit words.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    base: u32,
    count: u32,
    vertices: u32,
    faces: u32,
    window: [u32; 9],
    index_offset: u32,
    position_offset: u32,
    position_stride: u32,
    uv_offset: u32,
    uv_stride: u32,
    normal_offset: u32,
    normal_stride: u32,
    tangent_offset: u32,
    index_out_offset: u32,
    info_offset: u32,
    which: u32,
    reverse_rows: u32,
}

/// Sizes of the two scratch buffers, in words; the layout is in `shaders/common.glsl`.
struct ScratchLayout {
    vertex_words: u64,
    face_words: u64,
}

impl ScratchLayout {
    fn new(algorithm: Algorithm, vertices: u64, faces: u64) -> Self {
        let chunks = (vertices + 1).div_ceil(CHUNK);
        ScratchLayout {
            vertex_words: 14 * vertices + 2 + chunks,
            face_words: match algorithm {
                Algorithm::Lengyel => 8 * faces,
                Algorithm::Mikktspace => 29 * faces,
            },
        }
    }
}

/// A range of a buffer. Its offset and size must be multiples of 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferRange {
    /// The buffer (not owned by tbn).
    pub buffer: vk::Buffer,
    /// Start of the range, in bytes.
    pub offset: vk::DeviceSize,
    /// Length of the range, in bytes.
    pub size: vk::DeviceSize,
}

/// One vertex attribute: floats at `offset` bytes into `range`, `stride` bytes per vertex
/// (both multiples of 4). Interleaved layouts use the same range with different offsets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VertexStream {
    /// The buffer range holding the stream.
    pub range: BufferRange,
    /// Bytes from the start of the range to the first vertex's value.
    pub offset: vk::DeviceSize,
    /// Bytes from one vertex's value to the next.
    pub stride: vk::DeviceSize,
}

/// What [`TangentPipelines::record`] reads: `u32` indices (3 per triangle), `vec3` positions,
/// `vec2` UVs (v-up, as everywhere in tbn) and `vec3` normals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshInput {
    /// Vertices `V`.
    pub vertex_count: u32,
    /// Triangles `F`.
    pub triangle_count: u32,
    /// `3 F` `u32` indices, counter-clockwise.
    pub indices: BufferRange,
    /// `vec3` positions.
    pub positions: VertexStream,
    /// `vec2` texture coordinates, v-up.
    pub uvs: VertexStream,
    /// `vec3` normals (normalised by tbn; zero ones replaced).
    pub normals: VertexStream,
}

/// What [`TangentPipelines::record`] writes (sizes from [`output_sizes`]): glTF `TANGENT`s
/// (`vec4`, up to `2 V`), the new `u32` index buffer, and the info words (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshOutput {
    /// Up to `2 V` `vec4` tangents: the `V` input vertices, then the split copies.
    pub tangents: BufferRange,
    /// `3 F` `u32` indices into the output vertices.
    pub indices: BufferRange,
    /// `4 + V` `u32` words: split count, fallbacks, degenerate faces, mirrored faces, then the source vertex of each split copy.
    pub info: BufferRange,
}

/// Byte sizes of the three output ranges for a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputSizes {
    /// Bytes for [`MeshOutput::tangents`].
    pub tangents: u64,
    /// Bytes for [`MeshOutput::indices`].
    pub indices: u64,
    /// Bytes for [`MeshOutput::info`].
    pub info: u64,
}

/// The output sizes a mesh of `vertices` and `triangles` needs: room for `2 V` output vertices
/// with lengyel, `V + 3 F` with mikktspace (each corner can start a group of its own).
pub fn output_sizes(algorithm: Algorithm, vertices: u32, triangles: u32) -> OutputSizes {
    let extra = match algorithm {
        Algorithm::Lengyel => vertices as u64,
        Algorithm::Mikktspace => 3 * triangles as u64,
    };
    OutputSizes {
        tangents: (vertices as u64 + extra) * 16,
        indices: 3 * triangles as u64 * 4,
        info: (INFO_WORDS + extra) * 4,
    }
}

/// What the core needs from the device and the caller's buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Requirements {
    /// Minimum device API version.
    pub api_version: u32,
    /// Optional device features and extensions: none.
    pub device_extensions: &'static [&'static str],
    /// Storage-buffer descriptors one compute stage binds.
    pub storage_buffers_per_stage: u32,
    /// Usage every input and output buffer needs.
    pub buffer_usage: vk::BufferUsageFlags,
    /// Alignment in bytes of every offset, size and stride the caller passes.
    pub alignment: u64,
    /// The queue must support compute.
    pub queue_flags: vk::QueueFlags,
}

/// The requirements of this version of the core.
pub const REQUIREMENTS: Requirements = Requirements {
    api_version: vk::API_VERSION_1_2,
    device_extensions: &[],
    storage_buffers_per_stage: (PARTS * BINDINGS) as u32,
    buffer_usage: vk::BufferUsageFlags::STORAGE_BUFFER,
    alignment: 4,
    queue_flags: vk::QueueFlags::COMPUTE,
};

/// Fails with a clear message when the device does not meet [`REQUIREMENTS`].
pub fn check_support(
    info: &super::DeviceInfo,
    properties: &vk::PhysicalDeviceProperties,
) -> Result<()> {
    if properties.api_version < REQUIREMENTS.api_version {
        return Err(Error::Gpu(format!(
            "{} supports Vulkan {}, tbn needs 1.2",
            info.name, info.api_version
        )));
    }
    let storage_buffers = properties.limits.max_per_stage_descriptor_storage_buffers;
    if storage_buffers < REQUIREMENTS.storage_buffers_per_stage {
        return Err(Error::Gpu(format!(
            "{} binds {storage_buffers} storage buffers per stage, tbn needs {}",
            info.name, REQUIREMENTS.storage_buffers_per_stage
        )));
    }
    Ok(())
}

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
    pub fault: Option<InjectedFault>,
    /// Test hook: behave like a device with only this many bytes for one run: an allocation
    /// that would pass it fails with `ERROR_OUT_OF_DEVICE_MEMORY` (see [`super::chunks`]).
    pub device_memory: Option<u64>,
    /// Test hook: file each vertex's corners in its adjacency row back to front, the order a
    /// GPU that ran the invocations in reverse would leave, so the sort that follows is tested
    /// even on a device (lavapipe) that leaves the rows in order.
    pub reverse_adjacency_rows: bool,
}

/// Where an [`InjectedFault`] strikes.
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
/// `ERROR_OUT_OF_DEVICE_MEMORY`) returned at `point`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedFault {
    /// Which call fails.
    pub point: FaultPoint,
    /// Which occurrence of it (0-based; only allocations have more than one).
    pub nth: u32,
    /// The result it returns.
    pub result: vk::Result,
}

/// Where the time went, in milliseconds. Pass times come from timestamp queries when the queue
/// has them, else they are `None`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GpuTimings {
    /// Writing the inputs (host copy, plus the staging copy on the device).
    pub upload: f64,
    /// Adjacency (count, scan, scatter, sort) and unit normals.
    pub adjacency_pass: Option<f64>,
    /// Per-face frames.
    pub face_pass: Option<f64>,
    /// Orientation of degenerate faces.
    pub resolve_pass: Option<f64>,
    /// Per-vertex frames.
    pub vertex_pass: Option<f64>,
    /// Split scan and output assembly.
    pub assemble_pass: Option<f64>,
    /// Reading the outputs back.
    pub download: f64,
    /// The whole run on the host clock.
    pub total: f64,
    /// Dispatches recorded (more than one per pass when the dispatch was chunked).
    pub dispatches: u32,
    /// Largest number of windows any binding needed.
    pub windows: u32,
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

/// The fault plan of one run and how many allocations it has made.
#[derive(Default)]
struct Faults {
    plan: Option<InjectedFault>,
    allocations: Cell<u32>,
    budget: Option<u64>,
    allocated: Cell<u64>,
}

impl Faults {
    fn check(&self, point: FaultPoint, occurrence: u32, call: &str) -> Result<()> {
        match self.plan {
            Some(f) if f.point == point && f.nth == occurrence => {
                Err(vulkan_error(&format!("{call} (injected)"), f.result))
            }
            _ => Ok(()),
        }
    }
}

/// The compiled pipelines. Create once per device, record any number of meshes.
pub struct TangentPipelines {
    device: ash::Device,
    memory_properties: vk::PhysicalDeviceMemoryProperties,
    limits: vk::PhysicalDeviceLimits,
    set_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    /// The algorithms the pipelines were built for.
    algorithms: Vec<Algorithm>,
    /// One pipeline per pass (null for passes of other algorithms), specialised for bindings of
    /// one window each: every mesh whose buffers fit `maxStorageBufferRange`.
    pipelines: Vec<vk::Pipeline>,
    /// The same for other window counts per binding, each set built the first time a mesh needs
    /// it (the window arithmetic on every word costs lavapipe most of its time, so each binding
    /// is compiled with only the windows it has).
    windowed_pipelines: Mutex<HashMap<WindowCounts, Vec<vk::Pipeline>>>,
}

/// Windows of each binding, the shaders' `WINDOWS_0` to `WINDOWS_8` specialisation constants.
type WindowCounts = [u32; BINDINGS];

impl TangentPipelines {
    /// Builds the pipelines of both algorithms on `device`, created from `instance` and
    /// `physical_device` (Vulkan 1.2, see [`REQUIREMENTS`]). The device is borrowed: the caller
    /// destroys it, after this.
    pub fn new(
        instance: &ash::Instance,
        physical_device: vk::PhysicalDevice,
        device: &ash::Device,
    ) -> Result<Self> {
        Self::for_algorithms(
            instance,
            physical_device,
            device,
            &[Algorithm::Mikktspace, Algorithm::Lengyel],
        )
    }

    /// [`TangentPipelines::new`] for some algorithms only: fewer pipelines to compile (on
    /// lavapipe, compiling is most of a small mesh's time). Recording another algorithm fails.
    pub fn for_algorithms(
        instance: &ash::Instance,
        physical_device: vk::PhysicalDevice,
        device: &ash::Device,
        algorithms: &[Algorithm],
    ) -> Result<Self> {
        // SAFETY: the physical device belongs to `instance`.
        let (memory_properties, properties) = unsafe {
            (
                instance.get_physical_device_memory_properties(physical_device),
                instance.get_physical_device_properties(physical_device),
            )
        };
        let mut core = TangentPipelines {
            device: device.clone(),
            memory_properties,
            limits: properties.limits,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            algorithms: algorithms.to_vec(),
            pipelines: Vec::new(),
            windowed_pipelines: Mutex::new(HashMap::new()),
        };
        // On error `core` is dropped and destroys whatever was already created.
        let layout_bindings: Vec<vk::DescriptorSetLayoutBinding> = (0..BINDINGS as u32)
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(PARTS as u32)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let set_info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings);
        // SAFETY: valid create info; the layout is destroyed in Drop.
        core.set_layout = unsafe { device.create_descriptor_set_layout(&set_info, None) }
            .map_err(|e| vulkan_error("vkCreateDescriptorSetLayout", e))?;
        let push = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(std::mem::size_of::<Params>() as u32)];
        let set_layouts = [core.set_layout];
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&set_layouts)
            .push_constant_ranges(&push);
        // SAFETY: valid create info referring to the layout just created.
        core.pipeline_layout = unsafe { device.create_pipeline_layout(&layout_info, None) }
            .map_err(|e| vulkan_error("vkCreatePipelineLayout", e))?;
        core.pipelines = core.build_pipelines(&[1; BINDINGS])?;
        Ok(core)
    }

    /// One pipeline per pass of `self.algorithms` (null for the others), specialised for
    /// `windows`. On error, the pipelines built so far are destroyed.
    fn build_pipelines(&self, windows: &WindowCounts) -> Result<Vec<vk::Pipeline>> {
        let mut pipelines = Vec::new();
        let built = self.build_pipelines_into(windows, &mut pipelines);
        if built.is_err() {
            for pipeline in pipelines.drain(..) {
                // SAFETY: built just now on this device and never recorded.
                unsafe { self.device.destroy_pipeline(pipeline, None) };
            }
        }
        built.map(|()| pipelines)
    }

    /// [`TangentPipelines::build_pipelines`]' work: pushes each pipeline as it is built.
    fn build_pipelines_into(
        &self,
        windows: &WindowCounts,
        pipelines: &mut Vec<vk::Pipeline>,
    ) -> Result<()> {
        let device = &self.device;
        let word = std::mem::size_of::<u32>();
        let entries: Vec<vk::SpecializationMapEntry> = (0..BINDINGS)
            .map(|b| {
                vk::SpecializationMapEntry::default()
                    .constant_id(b as u32)
                    .offset((b * word) as u32)
                    .size(word)
            })
            .collect();
        let data: &[u8] = bytemuck::cast_slice(windows);
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(data);
        for (pass, spv) in PASSES {
            if !self.algorithms.iter().any(|&a| pass.used_by(a)) {
                pipelines.push(vk::Pipeline::null());
                continue;
            }
            let code = ash::util::read_spv(&mut std::io::Cursor::new(spv))
                .map_err(|e| Error::Gpu(format!("embedded SPIR-V: {e}")))?;
            let module_info = vk::ShaderModuleCreateInfo::default().code(&code);
            // SAFETY: the code is SPIR-V compiled from shaders/ (tests/shaders.rs proves it).
            let module = unsafe { device.create_shader_module(&module_info, None) }
                .map_err(|e| vulkan_error("vkCreateShaderModule", e))?;
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(c"main")
                .specialization_info(&specialization);
            let info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(self.pipeline_layout)];
            // SAFETY: valid create info; the module may be destroyed once the pipeline exists.
            let created =
                unsafe { device.create_compute_pipelines(vk::PipelineCache::null(), &info, None) };
            // SAFETY: the module is not used after pipeline creation.
            unsafe { device.destroy_shader_module(module, None) };
            pipelines
                .push(created.map_err(|(_, e)| vulkan_error("vkCreateComputePipelines", e))?[0]);
        }
        Ok(())
    }

    /// The pipelines for bindings of `windows` windows: the single-window set, or a windowed
    /// set, built now if no mesh has needed it yet.
    fn pipelines_for(&self, windows: &WindowCounts) -> Result<Vec<vk::Pipeline>> {
        if windows.iter().all(|&w| w == 1) {
            return Ok(self.pipelines.clone());
        }
        let mut sets = self
            .windowed_pipelines
            .lock()
            .map_err(|_| Error::Gpu("tbn::gpu: a thread panicked building pipelines".into()))?;
        if let Some(set) = sets.get(windows) {
            return Ok(set.clone());
        }
        let set = self.build_pipelines(windows)?;
        sets.insert(*windows, set.clone());
        Ok(set)
    }

    /// [`TangentPipelines::new`] for C and C++ hosts, from raw handles and the loader's
    /// `vkGetInstanceProcAddr`.
    ///
    /// # Safety
    /// The handles must be valid and related (the device created from the physical device of
    /// the instance), `get_instance_proc_addr` must be the loader's (or the layer chain's), and
    /// all must outlive the returned value. tbn destroys none of them.
    pub unsafe fn from_raw(
        get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
        instance: vk::Instance,
        physical_device: vk::PhysicalDevice,
        device: vk::Device,
    ) -> Result<Self> {
        let static_fn = ash::StaticFn {
            get_instance_proc_addr,
        };
        // SAFETY: guaranteed by the caller (see above); loading function pointers does not
        // take ownership of the handles.
        let (instance, device) = unsafe {
            let instance = ash::Instance::load(&static_fn, instance);
            let device = ash::Device::load(instance.fp_v1_0(), device);
            (instance, device)
        };
        Self::new(&instance, physical_device, &device)
    }

    /// Bytes of device memory one [`TangentPipelines::record`] allocates for scratch.
    pub fn scratch_size(algorithm: Algorithm, vertices: u32, triangles: u32) -> u64 {
        let layout = ScratchLayout::new(algorithm, vertices as u64, triangles as u64);
        4 * (layout.vertex_words + layout.face_words)
    }

    /// Records every pass for one mesh into `command_buffer` (which must be recording, on a
    /// queue with compute). See the module documentation for the barriers the caller owes
    /// before and after, and for how the splits are reported. The first mesh whose buffers need
    /// several `maxStorageBufferRange` windows in some binding also builds the pipelines for
    /// that combination of windows (as long as [`TangentPipelines::new`] takes; once per
    /// combination).
    ///
    /// # Safety
    /// The buffers must be valid, created with [`Requirements::buffer_usage`], bound to memory,
    /// and large enough; the command buffer must belong to the device the pipelines were made
    /// on; the returned [`Recording`] must outlive the command buffer's execution.
    pub unsafe fn record(
        &self,
        command_buffer: vk::CommandBuffer,
        algorithm: Algorithm,
        input: &MeshInput,
        output: &MeshOutput,
    ) -> Result<Recording<'_>> {
        // SAFETY: guaranteed by the caller.
        unsafe {
            self.record_with(
                command_buffer,
                algorithm,
                input,
                output,
                &LimitOverrides::default(),
                &Faults::default(),
                None,
            )
        }
    }

    /// [`TangentPipelines::record`] with limit overrides, fault injection and timestamps.
    ///
    /// # Safety
    /// As for [`TangentPipelines::record`]; `timestamps`, if given, is a pool of at least
    /// `first + 6` timestamp queries, reset before this command buffer runs.
    #[allow(clippy::too_many_arguments)]
    unsafe fn record_with(
        &self,
        command_buffer: vk::CommandBuffer,
        algorithm: Algorithm,
        input: &MeshInput,
        output: &MeshOutput,
        overrides: &LimitOverrides,
        faults: &Faults,
        timestamps: Option<(vk::QueryPool, u32)>,
    ) -> Result<Recording<'_>> {
        let vertices = input.vertex_count as u64;
        let faces = input.triangle_count as u64;
        if vertices == 0 || faces == 0 {
            return Err(Error::Usage(
                "tbn::gpu: a mesh needs at least one triangle".into(),
            ));
        }
        let max_range = overrides
            .max_storage_buffer_range
            .map_or(self.limits.max_storage_buffer_range, |r| {
                r.min(self.limits.max_storage_buffer_range)
            }) as u64;
        let alignment = self.limits.min_storage_buffer_offset_alignment.max(4);
        let window_bytes = max_range / 256 * 256;
        if window_bytes == 0 {
            return Err(Error::Gpu(format!(
                "maxStorageBufferRange {max_range} is too small"
            )));
        }
        let max_groups = overrides
            .max_work_group_count
            .map_or(self.limits.max_compute_work_group_count[0], |g| {
                g.min(self.limits.max_compute_work_group_count[0])
            })
            .max(1) as u64;
        if PASSES.iter().any(|(pass, _)| {
            pass.used_by(algorithm) && self.pipelines[*pass as usize] == vk::Pipeline::null()
        }) {
            return Err(Error::Usage(format!(
                "tbn::gpu: these pipelines were built without {}",
                algorithm.name()
            )));
        }
        if algorithm == Algorithm::Mikktspace && 3 * faces > crate::mikktspace::GROUP_ID as u64 {
            return Err(Error::Usage(format!(
                "tbn::gpu: mikktspace handles at most {} corners per mesh",
                crate::mikktspace::GROUP_ID
            )));
        }
        let layout = ScratchLayout::new(algorithm, vertices, faces);
        let mut recording = Recording {
            owner: self,
            scratch: Vec::new(),
            descriptor_pool: vk::DescriptorPool::null(),
            dispatches: 0,
            windows: 1,
        };
        let device_local = vk::MemoryPropertyFlags::DEVICE_LOCAL;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST;
        for words in [layout.vertex_words, layout.face_words] {
            let allocation = self.allocate(4 * words, usage, device_local, faults)?;
            recording.scratch.push(allocation);
        }
        let scratch_range = |a: &Allocation| BufferRange {
            buffer: a.buffer,
            offset: 0,
            size: a.size,
        };
        let vertex_scratch = scratch_range(&recording.scratch[0]);
        let face_scratch = scratch_range(&recording.scratch[1]);

        // Each binding: a range, the word offset of its data inside the bound range, and the
        // bytes that must be reachable.
        let stream_end =
            |s: &VertexStream, words: u64| s.offset + (vertices - 1) * s.stride + 4 * words;
        let sizes = output_sizes(algorithm, input.vertex_count, input.triangle_count);
        let bindings: [(Binding, BufferRange, u64, &str); BINDINGS] = [
            (Binding::IndexIn, input.indices, 12 * faces, "indices"),
            (
                Binding::PositionIn,
                input.positions.range,
                stream_end(&input.positions, 3),
                "positions",
            ),
            (
                Binding::UvIn,
                input.uvs.range,
                stream_end(&input.uvs, 2),
                "uvs",
            ),
            (
                Binding::NormalIn,
                input.normals.range,
                stream_end(&input.normals, 3),
                "normals",
            ),
            (
                Binding::VertexScratch,
                vertex_scratch,
                4 * layout.vertex_words,
                "scratch",
            ),
            (
                Binding::FaceScratch,
                face_scratch,
                4 * layout.face_words,
                "scratch",
            ),
            (
                Binding::TangentOut,
                output.tangents,
                sizes.tangents,
                "tangents",
            ),
            (
                Binding::IndexOut,
                output.indices,
                sizes.indices,
                "output indices",
            ),
            (Binding::InfoOut, output.info, sizes.info, "info"),
        ];
        for stream in [&input.positions, &input.uvs, &input.normals] {
            if stream.offset % 4 != 0 || stream.stride % 4 != 0 || stream.stride == 0 {
                return Err(Error::Usage(
                    "tbn::gpu: vertex stream offsets and strides must be non-zero multiples of 4"
                        .into(),
                ));
            }
        }
        let mut params = Params {
            vertices: vertices as u32,
            faces: faces as u32,
            position_stride: (input.positions.stride / 4) as u32,
            uv_stride: (input.uvs.stride / 4) as u32,
            normal_stride: (input.normals.stride / 4) as u32,
            reverse_rows: u32::from(overrides.reverse_adjacency_rows),
            ..Params::default()
        };
        let mut infos: Vec<[vk::DescriptorBufferInfo; PARTS]> = Vec::new();
        let mut window_counts: WindowCounts = [1; BINDINGS];
        for (binding, range, needed, name) in bindings {
            if range.offset % 4 != 0 || range.size < needed {
                return Err(Error::Usage(format!(
                    "tbn::gpu: the {name} range holds {} bytes at offset {}, {needed} needed (offsets multiples of 4)",
                    range.size, range.offset
                )));
            }
            // Bind from the aligned offset below the range; the data starts `lead` bytes in.
            let bind_offset = range.offset / alignment * alignment;
            let lead = range.offset - bind_offset;
            let reach = lead + needed;
            let windows = reach.div_ceil(window_bytes);
            if windows > PARTS as u64 {
                return Err(Error::Gpu(format!(
                    "the {name} binding needs {windows} windows of maxStorageBufferRange ({window_bytes} bytes), more than {PARTS}; use --backend cpu"
                )));
            }
            recording.windows = recording.windows.max(windows as u32);
            window_counts[binding as usize] = windows as u32;
            let end = bind_offset + reach;
            infos.push(std::array::from_fn(|p| {
                let offset = bind_offset + (p as u64).min(windows - 1) * window_bytes;
                vk::DescriptorBufferInfo::default()
                    .buffer(range.buffer)
                    .offset(offset)
                    .range(window_bytes.min(end - offset))
            }));
            params.window[binding as usize] = (window_bytes / 4) as u32;
            let lead_words = (lead / 4) as u32;
            match binding {
                Binding::IndexIn => params.index_offset = lead_words,
                Binding::PositionIn => {
                    params.position_offset = lead_words + (input.positions.offset / 4) as u32
                }
                Binding::UvIn => params.uv_offset = lead_words + (input.uvs.offset / 4) as u32,
                Binding::NormalIn => {
                    params.normal_offset = lead_words + (input.normals.offset / 4) as u32
                }
                Binding::TangentOut => params.tangent_offset = lead_words,
                Binding::IndexOut => params.index_out_offset = lead_words,
                Binding::InfoOut => params.info_offset = lead_words,
                Binding::VertexScratch | Binding::FaceScratch => {}
            }
        }

        let pipelines = self.pipelines_for(&window_counts)?;

        let device = &self.device;
        let pool_sizes = [vk::DescriptorPoolSize::default()
            .ty(vk::DescriptorType::STORAGE_BUFFER)
            .descriptor_count((PARTS * BINDINGS) as u32)];
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&pool_sizes);
        // SAFETY: valid create info; the pool is destroyed with the recording.
        recording.descriptor_pool = unsafe { device.create_descriptor_pool(&pool_info, None) }
            .map_err(|e| vulkan_error("vkCreateDescriptorPool", e))?;
        let set_layouts = [self.set_layout];
        let set_info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(recording.descriptor_pool)
            .set_layouts(&set_layouts);
        // SAFETY: the pool was sized for one set of this layout.
        let set = unsafe { device.allocate_descriptor_sets(&set_info) }
            .map_err(|e| vulkan_error("vkAllocateDescriptorSets", e))?[0];
        let writes: Vec<vk::WriteDescriptorSet> = infos
            .iter()
            .enumerate()
            .map(|(b, info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(b as u32)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .buffer_info(info)
            })
            .collect();
        // SAFETY: the set is ours and not in use; the buffers are valid (caller's contract).
        unsafe { device.update_descriptor_sets(&writes, &[]) };

        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        let barrier = |src: vk::AccessFlags, dst: vk::AccessFlags| {
            [vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst)]
        };
        let shader_rw = vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE;
        let timestamp = |query: u32| {
            if let Some((pool, first)) = timestamps {
                // SAFETY: the command buffer is recording and the query was reset (caller).
                unsafe {
                    device.cmd_write_timestamp(
                        command_buffer,
                        vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                        pool,
                        first + query,
                    )
                };
            }
        };
        let chunks = (vertices + 1).div_ceil(CHUNK);
        let mut dispatches = 0u32;
        // SAFETY: recording into the caller's command buffer with objects that live as long as
        // the returned recording (caller's contract); every barrier states its hazard.
        unsafe {
            // Barrier: earlier work of the caller on tbn's fresh scratch cannot exist, but the
            // fill below must land before the passes accumulate into the zeroed counters.
            device.cmd_fill_buffer(command_buffer, vertex_scratch.buffer, 0, vk::WHOLE_SIZE, 0);
            device.cmd_pipeline_barrier(
                command_buffer,
                vk::PipelineStageFlags::TRANSFER,
                compute,
                vk::DependencyFlags::empty(),
                &barrier(vk::AccessFlags::TRANSFER_WRITE, shader_rw),
                &[],
                &[],
            );
            device.cmd_bind_descriptor_sets(
                command_buffer,
                vk::PipelineBindPoint::COMPUTE,
                self.pipeline_layout,
                0,
                &[set],
                &[],
            );
            timestamp(0);
            let mut pass = |pass: Pass, items: u64, which: u32| {
                dispatches += self.dispatch(
                    command_buffer,
                    pipelines[pass as usize],
                    items,
                    max_groups,
                    Params { which, ..params },
                );
                // Barrier: each pass reads (or atomically updates) what the previous one wrote.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute,
                    compute,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::SHADER_WRITE, shader_rw),
                    &[],
                    &[],
                );
            };
            let scan = |pass: &mut dyn FnMut(Pass, u64, u32), which: u32| {
                pass(Pass::ScanChunks, chunks, which);
                pass(Pass::ScanTotals, 1, which);
                pass(Pass::ScanAdd, chunks, which);
            };
            pass(Pass::CountCorners, 3 * faces, 0);
            scan(&mut pass, 0);
            pass(Pass::ScatterCorners, 3 * faces, 0);
            pass(Pass::SortNormals, vertices, 0);
            let last = match algorithm {
                Algorithm::Lengyel => {
                    timestamp(1);
                    pass(Pass::FaceFrames, faces, 0);
                    timestamp(2);
                    pass(Pass::ResolveOrientation, faces, 0);
                    timestamp(3);
                    pass(Pass::VertexFrames, vertices, 0);
                    timestamp(4);
                    scan(&mut pass, 1);
                    pass(Pass::AssembleVertices, vertices, 0);
                    (Pass::AssembleIndices, 3 * faces)
                }
                Algorithm::Mikktspace => {
                    pass(Pass::WeldInsert, vertices, 0);
                    pass(Pass::WeldResolve, vertices, 0);
                    pass(Pass::CountCorners, 3 * faces, 2);
                    scan(&mut pass, 2);
                    pass(Pass::ScatterCorners, 3 * faces, 2);
                    pass(Pass::SortNormals, vertices, 2);
                    timestamp(1);
                    pass(Pass::MikkFaces, faces, 0);
                    pass(Pass::MikkNeighbors, faces, 0);
                    timestamp(2);
                    pass(Pass::MikkOrientation, faces, 0);
                    timestamp(3);
                    pass(Pass::MikkGroups, vertices, 0);
                    timestamp(4);
                    pass(Pass::MikkAssembleCount, vertices, 0);
                    scan(&mut pass, 1);
                    (Pass::MikkAssemble, vertices)
                }
            };
            // No barrier after the last pass: the caller's barrier follows (see the contract).
            dispatches += self.dispatch(
                command_buffer,
                pipelines[last.0 as usize],
                last.1,
                max_groups,
                params,
            );
            timestamp(5);
        }
        recording.dispatches = dispatches;
        Ok(recording)
    }

    /// Records a pass (its `pipeline`) over `items` items in dispatches of at most `max_groups`
    /// workgroups; the dispatches of one pass touch disjoint items, so they need no barrier
    /// between them.
    ///
    /// # Safety
    /// `command_buffer` must be recording, with the descriptor set bound.
    unsafe fn dispatch(
        &self,
        command_buffer: vk::CommandBuffer,
        pipeline: vk::Pipeline,
        items: u64,
        max_groups: u64,
        params: Params,
    ) -> u32 {
        let per_dispatch = max_groups * WORKGROUP_SIZE;
        let mut count = 0;
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
            self.device
                .cmd_bind_pipeline(command_buffer, vk::PipelineBindPoint::COMPUTE, pipeline);
            let mut base = 0u64;
            while base < items {
                let n = (items - base).min(per_dispatch);
                let params = Params {
                    base: base as u32,
                    count: n as u32,
                    ..params
                };
                self.device.cmd_push_constants(
                    command_buffer,
                    self.pipeline_layout,
                    vk::ShaderStageFlags::COMPUTE,
                    0,
                    bytemuck::bytes_of(&params),
                );
                self.device
                    .cmd_dispatch(command_buffer, n.div_ceil(WORKGROUP_SIZE) as u32, 1, 1);
                base += n;
                count += 1;
            }
        }
        count
    }

    fn memory_type(&self, type_bits: u32, flags: vk::MemoryPropertyFlags) -> Option<u32> {
        (0..self.memory_properties.memory_type_count).find(|&i| {
            type_bits & (1 << i) != 0
                && self.memory_properties.memory_types[i as usize]
                    .property_flags
                    .contains(flags)
        })
    }

    fn allocate(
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
                free(device, allocation);
                Err(e)
            }
        }
    }
}

impl Drop for TangentPipelines {
    fn drop(&mut self) {
        // SAFETY: these objects were created by this struct on this device; the caller's
        // contract (and every standalone run's fence) ensures no command using them is pending.
        unsafe {
            let windowed = self
                .windowed_pipelines
                .get_mut()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            for &pipeline in self.pipelines.iter().chain(windowed.values().flatten()) {
                self.device.destroy_pipeline(pipeline, None);
            }
            self.device
                .destroy_pipeline_layout(self.pipeline_layout, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// The scratch buffers and descriptor pool of one recorded mesh. Keep it until the command
/// buffer has completed; dropping it destroys them.
pub struct Recording<'a> {
    owner: &'a TangentPipelines,
    scratch: Vec<Allocation>,
    descriptor_pool: vk::DescriptorPool,
    dispatches: u32,
    windows: u32,
}

impl Recording<'_> {
    /// Dispatches recorded.
    pub fn dispatches(&self) -> u32 {
        self.dispatches
    }
}

impl Drop for Recording<'_> {
    fn drop(&mut self) {
        // SAFETY: the objects are ours; the caller's contract says the commands that use them
        // have completed.
        unsafe {
            self.owner
                .device
                .destroy_descriptor_pool(self.descriptor_pool, None)
        };
        for allocation in self.scratch.drain(..) {
            free(&self.owner.device, allocation);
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

fn free(device: &ash::Device, allocation: Allocation) {
    // SAFETY: the buffer and memory were created on this device by `allocate` and no pending
    // work uses them.
    unsafe {
        device.destroy_buffer(allocation.buffer, None);
        if allocation.memory != vk::DeviceMemory::null() {
            device.free_memory(allocation.memory, None);
        }
    }
}

/// The standalone path's own buffers, pools and fence for one run; destroyed in `Drop`.
struct Standalone<'a> {
    owner: &'a TangentPipelines,
    /// (device buffer, staging buffer if any): indices, positions, uvs, normals, then
    /// tangents, indices out, info.
    buffers: Vec<(Allocation, Option<Allocation>)>,
    pool: vk::CommandPool,
    query_pool: vk::QueryPool,
    fence: vk::Fence,
}

impl Drop for Standalone<'_> {
    fn drop(&mut self) {
        let device = &self.owner.device;
        // SAFETY: the objects are ours; the run waited for its fence (or never submitted).
        unsafe {
            device.destroy_fence(self.fence, None);
            device.destroy_query_pool(self.query_pool, None);
            device.destroy_command_pool(self.pool, None);
        }
        for (buffer, staging) in self.buffers.drain(..) {
            free(device, buffer);
            if let Some(staging) = staging {
                free(device, staging);
            }
        }
    }
}

impl TangentPipelines {
    /// The standalone path: uploads a validated mesh into tbn's own buffers, records the passes
    /// with [`TangentPipelines::record`]'s machinery, submits on `queue`, waits, and downloads
    /// the result. `timestamp_period` is `None` when the queue has no timestamps.
    pub fn run(
        &self,
        algorithm: Algorithm,
        queue: vk::Queue,
        queue_family: u32,
        timestamp_period: Option<f32>,
        mesh: &Mesh,
        overrides: &LimitOverrides,
    ) -> Result<(Tangents, GpuTimings)> {
        let started = Instant::now();
        let device = &self.device;
        let faults = Faults {
            plan: overrides.fault,
            budget: overrides.device_memory,
            ..Faults::default()
        };
        let vertices = mesh.vertex_count() as u32;
        let triangles = mesh.triangle_count() as u32;
        let normals = input_normals(mesh);
        let inputs: [&[u8]; 4] = [
            bytemuck::cast_slice(&mesh.indices),
            bytemuck::cast_slice(&mesh.positions),
            bytemuck::cast_slice(&mesh.uvs),
            bytemuck::cast_slice(&normals),
        ];
        let sizes = output_sizes(algorithm, vertices, triangles);
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let direct = !overrides.force_staging
            && self
                .memory_type(u32::MAX, vk::MemoryPropertyFlags::DEVICE_LOCAL | host)
                .is_some();
        let mut run = Standalone {
            owner: self,
            buffers: Vec::new(),
            pool: vk::CommandPool::null(),
            query_pool: vk::QueryPool::null(),
            fence: vk::Fence::null(),
        };
        let usage = REQUIREMENTS.buffer_usage
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::TRANSFER_SRC;
        for size in
            inputs
                .iter()
                .map(|b| b.len() as u64)
                .chain([sizes.tangents, sizes.indices, sizes.info])
        {
            let pair = if direct {
                (
                    self.allocate(
                        size,
                        usage,
                        vk::MemoryPropertyFlags::DEVICE_LOCAL | host,
                        &faults,
                    )?,
                    None,
                )
            } else {
                let device_buffer =
                    self.allocate(size, usage, vk::MemoryPropertyFlags::DEVICE_LOCAL, &faults)?;
                run.buffers.push((device_buffer, None));
                let staging = self.allocate(
                    size,
                    vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST,
                    host,
                    &faults,
                )?;
                let (device_buffer, _) = run.buffers.pop().expect("just pushed");
                (device_buffer, Some(staging))
            };
            run.buffers.push(pair);
        }
        let host_side = |i: usize| run.buffers[i].1.unwrap_or(run.buffers[i].0);
        let upload_started = Instant::now();
        for (i, bytes) in inputs.iter().enumerate() {
            // SAFETY: `mapped` covers at least `bytes.len()` bytes of host-coherent memory that
            // the device is not using (nothing is submitted yet).
            unsafe {
                std::ptr::copy_nonoverlapping(bytes.as_ptr(), host_side(i).mapped, bytes.len())
            };
        }
        let host_upload = upload_started.elapsed().as_secs_f64() * 1e3;

        let pool_info = vk::CommandPoolCreateInfo::default().queue_family_index(queue_family);
        let query_info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(8);
        // SAFETY: valid create infos; the objects are destroyed with `run`.
        unsafe {
            run.pool = device
                .create_command_pool(&pool_info, None)
                .map_err(|e| vulkan_error("vkCreateCommandPool", e))?;
            run.query_pool = device
                .create_query_pool(&query_info, None)
                .map_err(|e| vulkan_error("vkCreateQueryPool", e))?;
            run.fence = device
                .create_fence(&vk::FenceCreateInfo::default(), None)
                .map_err(|e| vulkan_error("vkCreateFence", e))?;
        }
        let allocate_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(run.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool is ours; the command buffer is freed with it.
        let command_buffer = unsafe { device.allocate_command_buffers(&allocate_info) }
            .map_err(|e| vulkan_error("vkAllocateCommandBuffers", e))?[0];
        let range = |i: usize| BufferRange {
            buffer: run.buffers[i].0.buffer,
            offset: 0,
            size: run.buffers[i].0.size,
        };
        let stream = |i: usize, floats: u64| VertexStream {
            range: range(i),
            offset: 0,
            stride: 4 * floats,
        };
        let input = MeshInput {
            vertex_count: vertices,
            triangle_count: triangles,
            indices: range(0),
            positions: stream(1, 3),
            uvs: stream(2, 2),
            normals: stream(3, 3),
        };
        let output = MeshOutput {
            tangents: range(4),
            indices: range(5),
            info: range(6),
        };
        let timestamps = timestamp_period.map(|_| (run.query_pool, 1));
        let barrier = |src: vk::AccessFlags, dst: vk::AccessFlags| {
            [vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst)]
        };
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        let recording;
        // SAFETY: recording into our own command buffer; every object lives until the fence
        // has signalled (`recording` and `run` are dropped after the wait).
        unsafe {
            device
                .begin_command_buffer(
                    command_buffer,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .map_err(|e| vulkan_error("vkBeginCommandBuffer", e))?;
            if timestamp_period.is_some() {
                device.cmd_reset_query_pool(command_buffer, run.query_pool, 0, 8);
                device.cmd_write_timestamp(
                    command_buffer,
                    vk::PipelineStageFlags::TOP_OF_PIPE,
                    run.query_pool,
                    0,
                );
            }
            if direct {
                // Host writes to coherent memory before vkQueueSubmit are visible to the device
                // without a barrier (the submit's implicit host-write ordering).
            } else {
                for (device_buffer, staging) in &run.buffers[..4] {
                    let staging = staging.expect("staging path");
                    device.cmd_copy_buffer(
                        command_buffer,
                        staging.buffer,
                        device_buffer.buffer,
                        &[vk::BufferCopy::default().size(staging.size)],
                    );
                }
                // Barrier: the staging copies must land before the passes read the inputs.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    vk::PipelineStageFlags::TRANSFER,
                    compute,
                    vk::DependencyFlags::empty(),
                    &barrier(
                        vk::AccessFlags::TRANSFER_WRITE,
                        vk::AccessFlags::SHADER_READ,
                    ),
                    &[],
                    &[],
                );
            }
            recording = self.record_with(
                command_buffer,
                algorithm,
                &input,
                &output,
                overrides,
                &faults,
                timestamps,
            )?;
            if direct {
                // Barrier: the passes' writes to the outputs must be visible to host reads after the fence.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::HOST_READ),
                    &[],
                    &[],
                );
            } else {
                // Barrier: the passes' writes must land before the copies back to staging read them.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::DependencyFlags::empty(),
                    &barrier(
                        vk::AccessFlags::SHADER_WRITE,
                        vk::AccessFlags::TRANSFER_READ,
                    ),
                    &[],
                    &[],
                );
                for (device_buffer, staging) in &run.buffers[4..] {
                    let staging = staging.expect("staging path");
                    device.cmd_copy_buffer(
                        command_buffer,
                        device_buffer.buffer,
                        staging.buffer,
                        &[vk::BufferCopy::default().size(staging.size)],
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
            if timestamp_period.is_some() {
                device.cmd_write_timestamp(
                    command_buffer,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    run.query_pool,
                    7,
                );
            }
            device
                .end_command_buffer(command_buffer)
                .map_err(|e| vulkan_error("vkEndCommandBuffer", e))?;
            faults.check(FaultPoint::Submit, 0, "vkQueueSubmit")?;
            let command_buffers = [command_buffer];
            let submit = [vk::SubmitInfo::default().command_buffers(&command_buffers)];
            device
                .queue_submit(queue, &submit, run.fence)
                .map_err(|e| vulkan_error("vkQueueSubmit", e))?;
            device
                .wait_for_fences(&[run.fence], true, u64::MAX)
                .map_err(|e| vulkan_error("vkWaitForFences", e))?;
        }
        faults.check(FaultPoint::Wait, 0, "vkWaitForFences")?;

        let download_started = Instant::now();
        // The first `count` items of a mapped buffer, straight into their final type.
        fn read<T: bytemuck::Pod>(buffer: &Allocation, count: usize) -> Vec<T> {
            let mut out = vec![T::zeroed(); count];
            let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
            // SAFETY: the fence has signalled and the barriers made the writes host-visible;
            // the mapping holds at least `count` items.
            unsafe {
                std::ptr::copy_nonoverlapping(buffer.mapped, bytes.as_mut_ptr(), bytes.len())
            };
            out
        }
        let read_words = |i: usize, words: usize| -> Vec<u32> { read(&host_side(i), words) };
        let header = read_words(6, INFO_WORDS as usize);
        let splits = header[0] as usize;
        // The tangents, the source map and the indices read back.
        crate::ensure_memory(
            4 * (5 * (vertices as usize + splits) + 3 * triangles as usize),
            "reading the results back from the device",
        )?;
        let info = read_words(6, INFO_WORDS as usize + splits);
        let tangents: Vec<[f32; 4]> = read(&host_side(4), vertices as usize + splits);
        let indices = read_words(5, 3 * triangles as usize);
        let host_download = download_started.elapsed().as_secs_f64() * 1e3;
        let ticks = match timestamp_period {
            Some(_) => {
                let mut ticks = [0u64; 8];
                // SAFETY: the queries were reset and written in the completed command buffer.
                unsafe {
                    device.get_query_pool_results(
                        run.query_pool,
                        0,
                        &mut ticks,
                        vk::QueryResultFlags::TYPE_64,
                    )
                }
                .ok()
                .map(|_| ticks)
            }
            None => None,
        };
        let (dispatches, windows) = (recording.dispatches, recording.windows);
        drop(recording);
        drop(run);

        let mut source: Vec<u32> = (0..vertices).collect();
        source.extend_from_slice(&info[INFO_WORDS as usize..INFO_WORDS as usize + splits]);
        let ms = |a: usize, b: usize| {
            ticks
                .zip(timestamp_period)
                .map(|(t, period)| t[b].wrapping_sub(t[a]) as f64 * period as f64 / 1e6)
        };
        let stats = Stats {
            triangles: triangles as usize,
            vertices_in: vertices as usize,
            vertices_out: vertices as usize + splits,
            split_vertices: splits,
            degenerate_faces: info[2] as usize,
            mirrored_faces: info[3] as usize,
            fallback_vertices: info[1] as usize,
        };
        Ok((
            Tangents {
                tangents,
                indices,
                source,
                fallback: Vec::new(),
                stats,
            },
            GpuTimings {
                upload: host_upload + ms(0, 1).unwrap_or(0.0),
                adjacency_pass: ms(1, 2),
                face_pass: ms(2, 3),
                resolve_pass: ms(3, 4),
                vertex_pass: ms(4, 5),
                assemble_pass: ms(5, 6),
                download: host_download + ms(6, 7).unwrap_or(0.0),
                total: started.elapsed().as_secs_f64() * 1e3,
                dispatches,
                windows,
            },
        ))
    }
}
