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
//! `Adjacency` operation for operation. On lavapipe lengyel is bit-identical to the
//! CPU reference; mikktspace agrees in every split and `w`, and within 0.001 degrees (the GPU's
//! `acos` is not Rust's).
//!
//! # Contract of [`TangentPipelines::record`](super::TangentPipelines::record)
//! The whole contract, in one place (the `# Safety` section of `record` lists what the caller
//! must guarantee; everything else tbn checks and refuses with an error before recording):
//! - **Device:** Vulkan 1.0 or later with at least 27 storage buffers per compute stage
//!   ([`REQUIREMENTS`], checked by [`TangentPipelines::new`]); no extension or feature. The
//!   command buffer's queue family supports compute.
//! - **Buffers:** every input and output buffer was created with `STORAGE_BUFFER` usage.
//!   Ranges, offsets and strides are multiples of 4; outputs overlap neither each other nor
//!   the inputs. Sizes come from [`output_sizes`](super::output_sizes).
//! - **Input:** [`MeshInput`]: `u32` or `u16` indices, `vec3` positions, `vec2` uvs (v-up, or
//!   v-down as glTF stores them with [`MeshInput::uvs_v_down`]), `vec3` normals. Bad values
//!   are safe: an index at or past `vertex_count` reads as vertex 0 and a non-finite vector as
//!   zero, nothing is read or written out of bounds, and the info header reports the first
//!   problem as the CPU's validation would ([`InfoHeader::decode`](super::InfoHeader::decode)).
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
//!   [`output_sizes`](super::output_sizes)). The info buffer starts with [`INFO_WORDS`](super::INFO_WORDS) header words
//!   ([`InfoHeader`](super::InfoHeader)); the output vertex count is `V + s` with `s` its split count, and vertex
//!   `V + k` copies input vertex `info[INFO_WORDS + k]` (copy its other attributes from
//!   there). Every output index is below `V + s`. Engines that want no split keep the old
//!   index buffer and the first `V` tangents.
//! - **Lifetime:** recording makes the [`Scratch`] pending until the engine retires it
//!   ([`Scratch::retire`], after the command buffer completed); keep it, the buffers and the
//!   device alive until then. Dropping a pending scratch leaks it instead of freeing memory the
//!   GPU may use. Everything is `Send` and `Sync`.

use super::bindings::Params;
use super::buffers::{MeshInput, MeshOutput};
use super::final_vertices::FinalPass;
use super::scratch::Scratch;
use super::scratch::ScratchCapacity;
use super::scratch::ScratchLayout;
use super::shared::{Recorded, Shared};
use super::testing::{Faults, LimitOverrides};
use super::vulkan::{compute_layouts, BINDINGS, PARTS, USUAL, WORKGROUP_SIZE};
use crate::error::{Error, Result};
use crate::Algorithm;
use ash::vk;
use std::collections::HashMap;
use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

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
pub(crate) fn check_support(properties: &vk::PhysicalDeviceProperties) -> Result<()> {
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

/// What [`TangentPipelines::new`] builds.
#[derive(Debug, Clone, Copy)]
pub struct PipelineOptions<'a> {
    /// The algorithms to build pipelines for: fewer pipelines compile faster (on lavapipe,
    /// compiling is most of a small mesh's time). Recording another algorithm is an error.
    pub algorithms: &'a [Algorithm],
    /// The engine's pipeline cache, used while `new` compiles (null: none). tbn neither keeps
    /// nor destroys it.
    pub pipeline_cache: vk::PipelineCache,
    /// 0 (the default): the device's own division and square root. `N`: a test hook that moves
    /// every division and square-root result of the shaders by a deterministic pseudo-random
    /// amount of up to `N` ULP, as a conformant device may round them (Vulkan allows 2.5 ULP
    /// for a division; a square root is `1 / inversesqrt`), so that a software device shows
    /// which results and decisions such rounding moves (`TBN_SIMULATE_GPU_ULPS` of the CLI).
    pub simulated_gpu_ulps: u32,
}

impl Default for PipelineOptions<'_> {
    fn default() -> Self {
        PipelineOptions {
            algorithms: &Algorithm::ALL,
            pipeline_cache: vk::PipelineCache::null(),
            simulated_gpu_ulps: 0,
        }
    }
}

/// The compiled pipelines. Create once per device, record any number of meshes, each with a
/// [`Scratch`]. `Send` and `Sync`: one value can serve every loader thread.
pub struct TangentPipelines {
    pub(super) shared: Arc<Shared>,
}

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
            simulated_gpu_ulps: options.simulated_gpu_ulps,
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
        shared.final_pass =
            FinalPass::new(device, options.pipeline_cache, options.simulated_gpu_ulps)?;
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
        let address =
            |f: vk::PFN_vkVoidFunction| f.map_or(std::ptr::null(), |f| f as *const c_void);
        // A NULL address would become ash's stub, which panics when called: inside a C caller's
        // `extern "C"` frame, an abort. Every Vulkan 1.0 command must resolve first.
        // SAFETY: the caller's `vkGetInstanceProcAddr` with its instance (caller's contract);
        // asking for an address calls nothing.
        let missing = first_null(
            |load| ash::InstanceFnV1_0::load(load),
            |name| address(unsafe { get_instance_proc_addr(instance, name.as_ptr()) }),
        );
        check_loaded(missing, "instance")?;
        // SAFETY: as above; every 1.0 instance command resolved, vkGetDeviceProcAddr included.
        let instance = unsafe { ash::Instance::load(&static_fn, instance) };
        let get_device_proc_addr = instance.fp_v1_0().get_device_proc_addr;
        // SAFETY: the instance's vkGetDeviceProcAddr with the caller's device.
        let missing = first_null(
            |load| ash::DeviceFnV1_0::load(load),
            |name| address(unsafe { get_device_proc_addr(device, name.as_ptr()) }),
        );
        check_loaded(missing, "device")?;
        // SAFETY: guaranteed by the caller (see above); loading function pointers does not
        // take ownership of the handles, and every 1.0 command resolved.
        unsafe {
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
    ///   values are safe (the GPU clamps and reports them, see [`InfoHeader`](super::InfoHeader)).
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

/// The first command `load` asks for whose `address` is NULL, if any.
fn first_null<T>(
    load: impl FnOnce(&mut dyn FnMut(&CStr) -> *const c_void) -> T,
    mut address: impl FnMut(&CStr) -> *const c_void,
) -> Option<String> {
    let mut missing = None;
    load(&mut |name: &CStr| {
        let found = address(name);
        if found.is_null() && missing.is_none() {
            missing = Some(name.to_string_lossy().into_owned());
        }
        found
    });
    missing
}

/// An [`Error::Gpu`] naming the first `level` command the caller's proc-address function did
/// not give.
fn check_loaded(missing: Option<String>, level: &str) -> Result<()> {
    match missing {
        Some(name) => Err(Error::Gpu(format!(
            "the {level} proc-address function returns NULL for {name}, a Vulkan 1.0 command tbn calls"
        ))),
        None => Ok(()),
    }
}
