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
//! The whole contract, in one place (the `# Safety` section of `record` lists what the caller
//! must guarantee; everything else tbn checks and refuses with an error before recording):
//! - **Device:** Vulkan 1.0 or later with at least 27 storage buffers per compute stage
//!   ([`REQUIREMENTS`], checked by [`TangentPipelines::new`]); no extension or feature. The
//!   command buffer's queue family supports compute.
//! - **Buffers:** every input and output buffer was created with `STORAGE_BUFFER` usage.
//!   Ranges, offsets and strides are multiples of 4; outputs overlap neither each other nor
//!   the inputs. Sizes come from [`output_sizes`].
//! - **Input:** [`MeshInput`]: `u32` or `u16` indices, `vec3` positions, `vec2` uvs (v-up, or
//!   v-down as glTF stores them with [`MeshInput::uvs_v_down`]), `vec3` normals. Bad values
//!   are safe: an index at or past `vertex_count` reads as vertex 0 and a non-finite vector as
//!   zero, nothing is read or written out of bounds, and the info header reports the first
//!   problem as the CPU's validation would ([`InfoHeader::decode`]).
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
//! - **State left behind:** the compute pipeline binding, descriptor set 0 of the compute bind
//!   point and the compute push constants are tbn's after `record`; rebind yours. Nothing of
//!   the graphics state is touched.
//! - **Splits:** the output has at most `2 V` vertices (lengyel) or `V + 3 F` (mikktspace; see
//!   [`output_sizes`]). The info buffer starts with [`INFO_WORDS`] header words
//!   ([`InfoHeader`]); the output vertex count is `V + s` with `s` its split count, and vertex
//!   `V + k` copies input vertex `info[INFO_WORDS + k]` (copy its other attributes from
//!   there). Every output index is below `V + s`. Engines that want no split keep the old
//!   index buffer and the first `V` tangents.
//! - **Lifetime:** recording makes the [`Scratch`] pending until the engine retires it
//!   ([`Scratch::retire`], after the command buffer completed); keep it, the buffers and the
//!   device alive until then. Dropping a pending scratch leaks it instead of freeing memory the
//!   GPU may use. Everything is `Send` and `Sync`.

use super::final_vertices::{FinalPass, FinalPlan};
pub use super::final_vertices::{FinalVertices, VertexCopy};
pub use super::info::{InfoHeader, INFO_WORDS};
pub use super::scratch::{Scratch, ScratchCapacity};
use crate::error::{Error, Result};
use crate::Algorithm;
use ash::vk;
use std::cell::Cell;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Windows per binding; `PARTS` in `shaders/common.glsl`.
pub const PARTS: usize = 3;
/// Bindings in the descriptor set layout; `shaders/common.glsl` declares them.
pub const BINDINGS: usize = 9;
const WORKGROUP_SIZE: u64 = 64;
/// Words per scan chunk; `CHUNK` in `shaders/common.glsl`.
const CHUNK: u64 = 256;
/// Storage-buffer descriptors of one set.
pub(super) const DESCRIPTORS: u32 = (PARTS * BINDINGS) as u32;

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

/// Input flags, the shaders' `INPUT_FLAGS` specialisation constant (`FLAG_*` in
/// `shaders/common.glsl`): compiled in, so the usual u32, v-up input pays for neither branch.
const FLAG_UV_V_DOWN: u32 = 1;
const FLAG_INDICES_U16: u32 = 2;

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

/// What [`TangentPipelines::record`] reads: indices (3 per triangle), `vec3` positions,
/// `vec2` UVs and `vec3` normals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshInput {
    /// Vertices `V`.
    pub vertex_count: u32,
    /// Triangles `F`.
    pub triangle_count: u32,
    /// `3 F` indices, counter-clockwise, of [`MeshInput::index_type`].
    pub indices: BufferRange,
    /// `u32` or `u16` indices (two per word, the first in the low half).
    pub index_type: IndexType,
    /// The uvs' v axis points down, as glTF stores it (tbn computes with `1 - v`, as its glTF
    /// loader does); false: v-up, as OBJ and tbn's own meshes.
    pub uvs_v_down: bool,
    /// `vec3` positions.
    pub positions: VertexStream,
    /// `vec2` texture coordinates, v-up.
    pub uvs: VertexStream,
    /// `vec3` normals (normalised by tbn; zero ones replaced).
    pub normals: VertexStream,
}

/// The index types [`MeshInput::indices`] may hold.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum IndexType {
    /// 32-bit indices.
    #[default]
    U32,
    /// 16-bit indices.
    U16,
}

/// What [`TangentPipelines::record`] writes (sizes from [`output_sizes`]): glTF `TANGENT`s
/// (`vec4`), the new `u32` index buffer, and the info words (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshOutput {
    /// `vec4` tangents: the `V` input vertices, then the split copies (at most `2 V` with
    /// lengyel, `V + 3 F` with mikktspace).
    pub tangents: BufferRange,
    /// `3 F` `u32` indices into the output vertices.
    pub indices: BufferRange,
    /// [`INFO_WORDS`] header words ([`InfoHeader`]), then the source vertex of each split copy
    /// (at most `V` with lengyel, `3 F` with mikktspace).
    pub info: BufferRange,
    /// Optionally, the engine's final vertex buffer and indirect draw, written on the GPU after
    /// the passes ([`FinalVertices`]): no read-back needed.
    pub vertices: Option<FinalVertices>,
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
        info: (INFO_WORDS as u64 + extra) * 4,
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

/// The requirements of this version of the core (its SPIR-V is 1.0).
pub const REQUIREMENTS: Requirements = Requirements {
    api_version: vk::API_VERSION_1_0,
    device_extensions: &[],
    storage_buffers_per_stage: (PARTS * BINDINGS) as u32,
    buffer_usage: vk::BufferUsageFlags::STORAGE_BUFFER,
    alignment: 4,
    queue_flags: vk::QueueFlags::COMPUTE,
};

/// Fails with an [`Error::Unsupported`] naming what is missing when the device does not meet
/// [`REQUIREMENTS`] or lacks a limit the passes rely on.
pub fn check_support(properties: &vk::PhysicalDeviceProperties) -> Result<()> {
    let name = properties
        .device_name_as_c_str()
        .map_or("the device".into(), |n| n.to_string_lossy().into_owned());
    let limits = &properties.limits;
    let version = properties.api_version;
    let missing = if vk::api_version_major(version) == 0 && vk::api_version_minor(version) == 0 {
        Some(format!("reports API version {version:#x}"))
    } else if limits.max_per_stage_descriptor_storage_buffers
        < REQUIREMENTS.storage_buffers_per_stage
    {
        Some(format!(
            "binds {} storage buffers per stage, tbn needs {}",
            limits.max_per_stage_descriptor_storage_buffers, REQUIREMENTS.storage_buffers_per_stage
        ))
    } else if limits.max_descriptor_set_storage_buffers < REQUIREMENTS.storage_buffers_per_stage {
        Some(format!(
            "allows {} storage buffers per descriptor set, tbn needs {}",
            limits.max_descriptor_set_storage_buffers, REQUIREMENTS.storage_buffers_per_stage
        ))
    } else if limits.max_compute_work_group_size[0] < WORKGROUP_SIZE as u32
        || limits.max_compute_work_group_invocations < WORKGROUP_SIZE as u32
    {
        Some(format!(
            "runs fewer than {WORKGROUP_SIZE} invocations per workgroup"
        ))
    } else if (limits.max_push_constants_size as usize) < std::mem::size_of::<Params>() {
        Some(format!(
            "has {} bytes of push constants, tbn needs {}",
            limits.max_push_constants_size,
            std::mem::size_of::<Params>()
        ))
    } else if limits.max_storage_buffer_range < 256 {
        Some(format!(
            "has maxStorageBufferRange {}",
            limits.max_storage_buffer_range
        ))
    } else {
        None
    };
    match missing {
        Some(what) => Err(Error::Unsupported(format!("{name} {what}"))),
        None => Ok(()),
    }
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

/// Where the time went, in milliseconds. Stage times come from timestamp queries when the queue
/// has them; without them [`GpuTimings::stages`] is empty.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GpuTimings {
    /// Writing the inputs (host copy, plus the staging copy on the device).
    pub upload: f64,
    /// The algorithm's stages in the order they ran ([`stage_names`]).
    pub stages: Vec<StageTime>,
    /// Reading the outputs back.
    pub download: f64,
    /// The whole run on the host clock.
    pub total: f64,
    /// Dispatches recorded (more than one per pass when the dispatch was chunked).
    pub dispatches: u32,
    /// Largest number of windows any binding needed.
    pub windows: u32,
}

/// The time of one stage of an algorithm's passes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageTime {
    /// The stage, one of [`stage_names`] of the algorithm that ran.
    pub name: &'static str,
    /// Milliseconds on the device's clock.
    pub milliseconds: f64,
}

impl GpuTimings {
    /// The time of the stage named `name`, if it was measured.
    pub fn stage(&self, name: &str) -> Option<f64> {
        self.stages
            .iter()
            .find(|s| s.name == name)
            .map(|s| s.milliseconds)
    }

    /// Adds `other`'s times (of the same algorithm) to these, as for the primitives of one file.
    /// Stages add by name; one measured on only one side keeps that side's time.
    pub fn add(&mut self, other: &GpuTimings) {
        self.upload += other.upload;
        self.download += other.download;
        self.total += other.total;
        self.dispatches += other.dispatches;
        self.windows = self.windows.max(other.windows);
        for stage in &other.stages {
            match self.stages.iter_mut().find(|s| s.name == stage.name) {
                Some(mine) => mine.milliseconds += stage.milliseconds,
                None => self.stages.push(*stage),
            }
        }
    }
}

/// The stages [`GpuTimings`] times for `algorithm`, in the order they run: five for each (the
/// shared adjacency first, the assembly last), named after what their passes do.
pub fn stage_names(algorithm: Algorithm) -> [&'static str; 5] {
    match algorithm {
        Algorithm::Lengyel => [
            "adjacency",
            "face_frames",
            "resolve_orientation",
            "vertex_frames",
            "assemble",
        ],
        Algorithm::Mikktspace => [
            "adjacency_and_weld",
            "faces_and_neighbors",
            "orientation",
            "groups",
            "assemble",
        ],
    }
}

/// The library error for a failed Vulkan call.
pub(super) fn vulkan_error(call: &str, result: vk::Result) -> Error {
    Error::Vulkan {
        call: call.to_string(),
        result,
    }
}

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

/// What [`TangentPipelines::new`] builds.
#[derive(Debug, Clone, Copy)]
pub struct PipelineOptions<'a> {
    /// The algorithms to build pipelines for: fewer pipelines compile faster (on lavapipe,
    /// compiling is most of a small mesh's time). Recording another algorithm is an error.
    pub algorithms: &'a [Algorithm],
    /// The engine's pipeline cache, used while `new` compiles (null: none). tbn neither keeps
    /// nor destroys it.
    pub pipeline_cache: vk::PipelineCache,
}

impl Default for PipelineOptions<'_> {
    fn default() -> Self {
        PipelineOptions {
            algorithms: &[Algorithm::Mikktspace, Algorithm::Lengyel],
            pipeline_cache: vk::PipelineCache::null(),
        }
    }
}

/// The compiled pipelines. Create once per device, record any number of meshes, each with a
/// [`Scratch`]. `Send` and `Sync`: one value can serve every loader thread.
pub struct TangentPipelines {
    pub(super) shared: Arc<Shared>,
}

/// What the pipelines and every [`Scratch`] made from them share. It is destroyed when the last
/// of them goes, so a scratch that is still pending (and therefore never freed) also keeps the
/// pipelines its commands use.
pub(super) struct Shared {
    pub(super) device: ash::Device,
    pub(super) memory_properties: vk::PhysicalDeviceMemoryProperties,
    pub(super) limits: vk::PhysicalDeviceLimits,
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
    /// Device memory allocations and descriptor pools tbn holds now, on this device.
    pub(super) live_objects: AtomicU64,
    /// The optional pass that writes the engine's final vertices.
    pub(super) final_pass: FinalPass,
}

/// The specialisation constants a pipeline set is built for: the windows of each binding (the
/// shaders' `WINDOWS_0` to `WINDOWS_8`), then the input flags (`INPUT_FLAGS`).
pub(super) type WindowCounts = [u32; BINDINGS + 1];

/// Every binding in one window, u32 indices, v-up uvs: the set built up front.
const USUAL: WindowCounts = {
    let mut key = [1; BINDINGS + 1];
    key[BINDINGS] = 0;
    key
};

impl TangentPipelines {
    /// Builds the pipelines on `device`, created from `instance` and `physical_device`, after
    /// checking the device against [`REQUIREMENTS`] (an [`Error::Unsupported`] names what is
    /// missing).
    ///
    /// # Safety
    /// `physical_device` belongs to `instance` and `device` was created from it. The device
    /// must outlive the returned value and every [`Scratch`] made from it: destroy the device
    /// only after they are dropped (a scratch still pending when dropped is leaked, with the
    /// pipelines, and never touches the device again).
    pub unsafe fn new(
        instance: &ash::Instance,
        physical_device: vk::PhysicalDevice,
        device: &ash::Device,
        options: &PipelineOptions,
    ) -> Result<Self> {
        // SAFETY: the physical device belongs to `instance` (caller's contract).
        let (memory_properties, properties) = unsafe {
            (
                instance.get_physical_device_memory_properties(physical_device),
                instance.get_physical_device_properties(physical_device),
            )
        };
        check_support(&properties)?;
        let mut shared = Shared {
            device: device.clone(),
            memory_properties,
            limits: properties.limits,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            algorithms: options.algorithms.to_vec(),
            pipelines: Vec::new(),
            windowed_pipelines: Mutex::new(HashMap::new()),
            live_objects: AtomicU64::new(0),
            final_pass: FinalPass {
                set_layout: vk::DescriptorSetLayout::null(),
                pipeline_layout: vk::PipelineLayout::null(),
                pipeline: vk::Pipeline::null(),
            },
        };
        // On error `shared` is dropped and destroys whatever was already created.
        (shared.set_layout, shared.pipeline_layout) = compute_layouts(
            device,
            BINDINGS as u32,
            PARTS as u32,
            std::mem::size_of::<Params>() as u32,
        )?;
        shared.pipelines = shared.build_pipelines(&USUAL, options.pipeline_cache)?;
        shared.final_pass = FinalPass::new(device, options.pipeline_cache)?;
        Ok(TangentPipelines {
            shared: Arc::new(shared),
        })
    }

    /// [`TangentPipelines::new`] for C and C++ hosts, from raw handles and the loader's
    /// `vkGetInstanceProcAddr`.
    ///
    /// # Safety
    /// The handles must be valid and related (the device created from the physical device of
    /// the instance), `get_instance_proc_addr` must be the loader's (or the layer chain's), and
    /// the device must outlive the returned value as [`TangentPipelines::new`] says. tbn
    /// destroys none of them.
    pub unsafe fn from_raw(
        get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
        instance: vk::Instance,
        physical_device: vk::PhysicalDevice,
        device: vk::Device,
        options: &PipelineOptions,
    ) -> Result<Self> {
        let static_fn = ash::StaticFn {
            get_instance_proc_addr,
        };
        // SAFETY: guaranteed by the caller (see above); loading function pointers does not
        // take ownership of the handles.
        unsafe {
            let instance = ash::Instance::load(&static_fn, instance);
            let device = ash::Device::load(instance.fp_v1_0(), device);
            Self::new(&instance, physical_device, &device, options)
        }
    }

    /// Device memory allocations and descriptor pools tbn holds on this device now: two per
    /// live [`Scratch`] (one allocation, one pool), none per recorded mesh. For budgeting
    /// `maxMemoryAllocationCount`.
    pub fn live_objects(&self) -> u64 {
        self.shared.live_objects.load(Ordering::Relaxed)
    }

    /// Records every pass for one mesh into `command_buffer`, using `scratch` (which becomes
    /// pending: see [`Scratch::retire`]). See the module documentation for the barriers the
    /// caller owes before and after, the state left bound, and how the splits and input
    /// problems are reported. Allocates nothing on the device; the first mesh whose buffers
    /// need several `maxStorageBufferRange` windows in some binding builds the pipelines for
    /// that combination of windows (once per combination).
    ///
    /// Fails, recording nothing, when the scratch is pending, belongs to other pipelines or is
    /// too small, when a range is too small for the mesh, not a multiple of 4, or ends past the
    /// buffer's memory requirements, or when these pipelines lack `algorithm`.
    ///
    /// # Safety
    /// - `command_buffer` belongs to the pipelines' device, is in the recording state, and
    ///   its pool's queue family supports compute ([`Requirements::queue_flags`]).
    /// - Every buffer in `input` and `output` is a valid buffer of that device, bound to
    ///   memory, created with [`Requirements::buffer_usage`], and holds its range.
    /// - The output ranges do not overlap each other or any input range.
    /// - The input vertex streams hold `vertex_count` vertices at their stride; the index range
    ///   holds `3 * triangle_count` indices. Indices at or past `vertex_count` and non-finite
    ///   values are safe (the GPU clamps and reports them, see [`InfoHeader`]).
    /// - The buffers and `scratch` stay alive until the command buffer has completed, and
    ///   `scratch` is retired only then.
    pub unsafe fn record(
        &self,
        command_buffer: vk::CommandBuffer,
        scratch: &mut Scratch,
        algorithm: Algorithm,
        input: &MeshInput,
        output: &MeshOutput,
    ) -> Result<Recorded> {
        // SAFETY: guaranteed by the caller.
        unsafe {
            self.shared.record_with(
                command_buffer,
                scratch,
                algorithm,
                input,
                output,
                &LimitOverrides::default(),
                None,
            )
        }
    }

    /// A scratch object for meshes of at most `capacity`, made of one device allocation and
    /// one descriptor pool. Reuse it for every mesh that fits (one at a time: retire it between
    /// meshes), or keep one per mesh in flight.
    pub fn create_scratch(&self, capacity: ScratchCapacity) -> Result<Scratch> {
        Scratch::new(&self.shared, capacity, &Faults::default())
    }

    /// Bytes of device memory a [`Scratch`] of `capacity` holds (before alignment padding).
    pub fn scratch_size(capacity: ScratchCapacity) -> u64 {
        let layout = ScratchLayout::new(
            capacity.algorithm,
            capacity.vertices as u64,
            capacity.triangles as u64,
        );
        4 * (layout.vertex_words + layout.face_words)
    }
}

/// What one [`TangentPipelines::record`] recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// Dispatches recorded (more than one per pass when a pass exceeds
    /// `maxComputeWorkGroupCount`).
    pub dispatches: u32,
    /// The largest number of `maxStorageBufferRange` windows a binding needed.
    pub windows: u32,
}

impl Shared {
    /// One pipeline per pass of `self.algorithms` (null for the others), specialised for
    /// `windows`. On error, the pipelines built so far are destroyed.
    fn build_pipelines(
        &self,
        windows: &WindowCounts,
        cache: vk::PipelineCache,
    ) -> Result<Vec<vk::Pipeline>> {
        let mut pipelines = Vec::new();
        let built = self.build_pipelines_into(windows, cache, &mut pipelines);
        if built.is_err() {
            for pipeline in pipelines.drain(..) {
                // SAFETY: built just now on this device and never recorded.
                unsafe { self.device.destroy_pipeline(pipeline, None) };
            }
        }
        built.map(|()| pipelines)
    }

    /// [`Shared::build_pipelines`]' work: pushes each pipeline as it is built.
    fn build_pipelines_into(
        &self,
        windows: &WindowCounts,
        cache: vk::PipelineCache,
        pipelines: &mut Vec<vk::Pipeline>,
    ) -> Result<()> {
        let device = &self.device;
        let word = std::mem::size_of::<u32>();
        let entries: Vec<vk::SpecializationMapEntry> = (0..BINDINGS + 1)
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
            // SAFETY: the pass's own SPIR-V on the layout of common.glsl's bindings; the
            // cache, if any, is the caller's and valid during `new` (its contract).
            pipelines.push(unsafe {
                compute_pipeline(
                    device,
                    spv,
                    self.pipeline_layout,
                    cache,
                    Some(&specialization),
                )
            }?);
        }
        Ok(())
    }

    /// The pipelines for bindings of `windows` windows and the input flags: the usual set, or
    /// another, built now if no mesh has needed it yet.
    fn pipelines_for(&self, windows: &WindowCounts) -> Result<Vec<vk::Pipeline>> {
        if *windows == USUAL {
            return Ok(self.pipelines.clone());
        }
        let mut sets = self
            .windowed_pipelines
            .lock()
            .map_err(|_| Error::Gpu("a thread panicked building pipelines".into()))?;
        if let Some(set) = sets.get(windows) {
            return Ok(set.clone());
        }
        let set = self.build_pipelines(windows, vk::PipelineCache::null())?;
        sets.insert(*windows, set.clone());
        Ok(set)
    }

    pub(super) fn set_layout(&self) -> vk::DescriptorSetLayout {
        self.set_layout
    }

    /// [`TangentPipelines::record`] with limit overrides, fault injection and timestamps.
    ///
    /// # Safety
    /// As for [`TangentPipelines::record`]; `timestamps`, if given, is a pool of at least
    /// `first + 6` timestamp queries, reset before this command buffer runs.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn record_with(
        &self,
        command_buffer: vk::CommandBuffer,
        scratch: &mut Scratch,
        algorithm: Algorithm,
        input: &MeshInput,
        output: &MeshOutput,
        overrides: &LimitOverrides,
        timestamps: Option<(vk::QueryPool, u32)>,
    ) -> Result<Recorded> {
        let vertices = input.vertex_count as u64;
        let faces = input.triangle_count as u64;
        if vertices == 0 || faces == 0 {
            return Err(Error::Usage("a mesh needs at least one triangle".into()));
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
                "these pipelines were built without {}",
                algorithm.name()
            )));
        }
        if algorithm == Algorithm::Mikktspace && 3 * faces > crate::mikktspace::GROUP_ID as u64 {
            return Err(Error::Usage(format!(
                "mikktspace handles at most {} corners per mesh",
                crate::mikktspace::GROUP_ID
            )));
        }
        let layout = ScratchLayout::new(algorithm, vertices, faces);
        if !std::ptr::eq(Arc::as_ptr(&scratch.shared), self) {
            return Err(Error::Usage(
                "the scratch was made by other pipelines".into(),
            ));
        }
        if scratch.pending {
            return Err(Error::Usage(
                "the scratch is still pending: retire it once its command buffer has completed"
                    .into(),
            ));
        }
        if layout.vertex_words > scratch.vertex_words || layout.face_words > scratch.face_words {
            return Err(Error::Usage(format!(
                "the scratch holds {} + {} words, this mesh needs {} + {}",
                scratch.vertex_words, scratch.face_words, layout.vertex_words, layout.face_words
            )));
        }
        let vertex_scratch = BufferRange {
            buffer: scratch.buffer,
            offset: 0,
            size: 4 * layout.vertex_words,
        };
        let face_scratch = BufferRange {
            buffer: scratch.buffer,
            offset: scratch.face_offset,
            size: 4 * layout.face_words,
        };

        // Each binding: a range, the word offset of its data inside the bound range, and the
        // bytes that must be reachable.
        let stream_end =
            |s: &VertexStream, words: u64| s.offset + (vertices - 1) * s.stride + 4 * words;
        let sizes = output_sizes(algorithm, input.vertex_count, input.triangle_count);
        let index_bytes = match input.index_type {
            IndexType::U32 => 12 * faces,
            IndexType::U16 => (6 * faces).div_ceil(4) * 4,
        };
        let bindings: [(Binding, BufferRange, u64, &str); BINDINGS] = [
            (Binding::IndexIn, input.indices, index_bytes, "indices"),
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
                    "vertex stream offsets and strides must be non-zero multiples of 4".into(),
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
        let mut window_counts: WindowCounts = USUAL;
        window_counts[BINDINGS] = if input.uvs_v_down { FLAG_UV_V_DOWN } else { 0 }
            | match input.index_type {
                IndexType::U32 => 0,
                IndexType::U16 => FLAG_INDICES_U16,
            };
        let mut windows_needed = 1;
        for (binding, range, needed, name) in bindings {
            if range.offset % 4 != 0 || range.size < needed {
                return Err(Error::Usage(format!(
                    "the {name} range holds {} bytes at offset {}, {needed} needed (offsets multiples of 4)",
                    range.size, range.offset
                )));
            }
            if range.buffer == vk::Buffer::null() {
                return Err(Error::Usage(format!("the {name} buffer is null")));
            }
            // SAFETY: the buffer is a valid buffer of this device (caller's contract).
            let held = unsafe { self.device.get_buffer_memory_requirements(range.buffer) }.size;
            if range
                .offset
                .checked_add(needed)
                .is_none_or(|end| end > held)
            {
                return Err(Error::Usage(format!(
                    "the {name} range ends past its buffer ({needed} bytes at offset {}, the buffer holds at most {held})",
                    range.offset
                )));
            }
            // Bind from the aligned offset below the range; the data starts `lead` bytes in.
            let bind_offset = range.offset / alignment * alignment;
            let lead = range.offset - bind_offset;
            let reach = lead + needed;
            let windows = reach.div_ceil(window_bytes);
            if windows > PARTS as u64 {
                return Err(Error::Unsupported(format!(
                    "the {name} binding needs {windows} windows of maxStorageBufferRange ({window_bytes} bytes), more than {PARTS}"
                )));
            }
            windows_needed = windows_needed.max(windows as u32);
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

        let final_plan = match &output.vertices {
            Some(vertices) => Some(FinalPlan::new(
                input,
                output,
                vertices,
                &vertex_scratch,
                // The most output vertices the algorithm can make.
                sizes.tangents / 16,
                alignment,
                window_bytes,
            )?),
            None => None,
        };
        let pipelines = self.pipelines_for(&window_counts)?;

        let device = &self.device;
        let set = scratch.set;
        if let Some(plan) = &final_plan {
            // SAFETY: the scratch's own sets of the final pass's layout, not in use (the scratch
            // is not pending); the buffers are valid (caller's contract).
            unsafe {
                self.final_pass
                    .write_sets(device, plan, &scratch.final_sets)
            };
        }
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
        // SAFETY: the set is the scratch's and not in use (it is not pending); the buffers are
        // valid (caller's contract).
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
        // SAFETY: recording into the caller's command buffer with its buffers and the scratch,
        // which stay alive until the commands complete (caller's contract); every barrier
        // states its hazard.
        unsafe {
            // Barrier: earlier work on the scratch has completed (it was retired), but the fill
            // below must land before the passes accumulate into the zeroed counters.
            device.cmd_fill_buffer(
                command_buffer,
                vertex_scratch.buffer,
                0,
                vertex_scratch.size,
                0,
            );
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
            // No barrier after the last pass (or the final vertices): the caller's barrier follows
            // (see the contract).
            dispatches += self.dispatch(
                command_buffer,
                pipelines[last.0 as usize],
                last.1,
                max_groups,
                params,
            );
            if let Some(plan) = &final_plan {
                dispatches += self.final_pass.record(
                    device,
                    command_buffer,
                    plan,
                    &scratch.final_sets,
                    max_groups,
                );
            }
            timestamp(5);
        }
        scratch.pending = true;
        Ok(Recorded {
            dispatches,
            windows: windows_needed,
        })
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
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
            self.device
                .cmd_bind_pipeline(command_buffer, vk::PipelineBindPoint::COMPUTE, pipeline);
            dispatch_in_chunks(
                &self.device,
                command_buffer,
                self.pipeline_layout,
                items,
                max_groups,
                |base, count| Params {
                    base,
                    count,
                    ..params
                },
            )
        }
    }

    pub(super) fn memory_type(
        &self,
        type_bits: u32,
        flags: vk::MemoryPropertyFlags,
    ) -> Option<u32> {
        (0..self.memory_properties.memory_type_count).find(|&i| {
            type_bits & (1 << i) != 0
                && self.memory_properties.memory_types[i as usize]
                    .property_flags
                    .contains(flags)
        })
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

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: these objects were created by `TangentPipelines::new` (or `pipelines_for`)
        // on this device. `Shared` goes only when the pipelines and every scratch are gone; a
        // scratch dropped while pending leaks its reference, so no pending command uses them.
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
        self.final_pass.destroy(&self.device);
    }
}

/// One buffer with its memory, optionally persistently mapped.
#[derive(Clone, Copy)]
pub(super) struct Allocation {
    pub(super) buffer: vk::Buffer,
    pub(super) memory: vk::DeviceMemory,
    pub(super) size: u64,
    pub(super) mapped: *mut u8,
}
