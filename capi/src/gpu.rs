//! The GPU core for C and C++ engines: created from the engine's `VkInstance`,
//! `VkPhysicalDevice`, `VkDevice` and `vkGetInstanceProcAddr`, recording into the engine's
//! command buffers with a scratch object the engine keeps. The contract is the Rust core's
//! (`tbn::gpu::core`, docs/architecture.md): barriers before and after, `STORAGE_BUFFER` usage,
//! the scratch retired only after its command buffer completed.

use crate::{algorithm, check_flags, guard, problem_status, tbn_status, Failure};
use crate::{TBN_INDICES_U16, TBN_SINGLE_THREAD, TBN_UV_V_DOWN};
use ash::vk::{self, Handle};
use std::ffi::{c_char, c_void};
use tbn_core::gpu::{
    BufferRange, FinalVertices, IndexType, InfoHeader, MeshInput, MeshOutput, PipelineOptions,
    Scratch, ScratchCapacity, TangentPipelines, VertexCopy, VertexStream, INFO_WORDS,
};

/// Words of the info buffer's header; the split sources follow.
pub const TBN_INFO_WORDS: u32 = 12;
const _: () = assert!(TBN_INFO_WORDS as usize == INFO_WORDS);

/// The compiled pipelines on one device (opaque). Thread-safe.
pub struct tbn_gpu {
    pipelines: TangentPipelines,
}

/// Scratch memory for one recorded mesh at a time (opaque).
pub struct tbn_scratch {
    scratch: Scratch,
}

/// `vkGetInstanceProcAddr`, as the loader (or volk, or the layer chain) gives it.
pub type tbn_get_instance_proc_addr =
    Option<unsafe extern "system" fn(instance: *mut c_void, name: *const c_char) -> *mut c_void>;

/// A range of a `VkBuffer` (the handle as `uint64_t`); offset and size multiples of 4.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_buffer_range {
    /// The `VkBuffer`.
    pub buffer: u64,
    /// Start, in bytes.
    pub offset: u64,
    /// Length, in bytes.
    pub size: u64,
}

/// One vertex attribute of floats: `offset` bytes into `range`, `stride` bytes per vertex.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_vertex_stream {
    /// The range holding the stream.
    pub range: tbn_buffer_range,
    /// Bytes from the range's start to the first vertex's value (a multiple of 4).
    pub offset: u64,
    /// Bytes from one vertex to the next (a non-zero multiple of 4).
    pub stride: u64,
}

/// What `tbn_gpu_record` reads: indices (32-bit, or 16-bit with `TBN_INDICES_U16`), `vec3`
/// positions, `vec2` uvs (v-down with `TBN_UV_V_DOWN`) and `vec3` normals.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_mesh_input {
    /// Vertices `V`.
    pub vertex_count: u32,
    /// Triangles `F`.
    pub triangle_count: u32,
    /// `3 F` indices.
    pub indices: tbn_buffer_range,
    /// Positions.
    pub positions: tbn_vertex_stream,
    /// Texture coordinates.
    pub uvs: tbn_vertex_stream,
    /// Normals.
    pub normals: tbn_vertex_stream,
}

/// What `tbn_gpu_record` writes; sizes from `tbn_gpu_output_sizes`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_mesh_output {
    /// `vec4` tangents: the input vertices, then the split copies.
    pub tangents: tbn_buffer_range,
    /// `3 F` `uint32_t` indices into the output vertices.
    pub indices: tbn_buffer_range,
    /// `TBN_INFO_WORDS` header words, then the source vertex of each split copy.
    pub info: tbn_buffer_range,
    /// NULL, or the engine's final vertex buffer and indirect draw to write on the GPU.
    pub vertices: *const tbn_final_vertices,
}

/// Most engine streams a `tbn_final_vertices` copies.
pub const TBN_MAX_VERTEX_COPIES: u32 = 8;
const _: () = assert!(TBN_MAX_VERTEX_COPIES as usize == tbn_core::gpu::MAX_VERTEX_COPIES);

/// `tbn_final_vertices.flags`: write the tangents.
pub const TBN_FINAL_TANGENTS: u32 = 1;
/// `tbn_final_vertices.flags`: write the normals tbn replaced.
pub const TBN_FINAL_NORMALS: u32 = 2;
/// `tbn_final_vertices.flags`: write the `VkDrawIndexedIndirectCommand`.
pub const TBN_FINAL_DRAW: u32 = 4;

/// One engine stream copied for every output vertex from its source vertex.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_vertex_copy {
    /// The engine's input stream.
    pub source: tbn_buffer_range,
    /// Bytes between input vertices.
    pub source_stride: u64,
    /// Where the output vertices go (room for the most output vertices).
    pub destination: tbn_buffer_range,
    /// Bytes between output vertices.
    pub destination_stride: u64,
    /// Words per vertex copied.
    pub words: u32,
}

/// The final vertex buffer, written on the GPU after the passes: copies first, then the
/// tangents and the normals tbn replaced over them, and the indirect draw.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_final_vertices {
    /// Used entries of `copies`.
    pub copy_count: u32,
    /// The engine's streams.
    pub copies: [tbn_vertex_copy; TBN_MAX_VERTEX_COPIES as usize],
    /// Where the tangents go (with `TBN_FINAL_TANGENTS`), stored as `tangent_format` says.
    pub tangents: tbn_vertex_stream,
    /// Where replaced normals go (with `TBN_FINAL_NORMALS`).
    pub normals: tbn_vertex_stream,
    /// A 20-byte `VkDrawIndexedIndirectCommand` (with `TBN_FINAL_DRAW`).
    pub draw: tbn_buffer_range,
    /// `TBN_FINAL_*` bits.
    pub flags: u32,
    /// How the tangents are stored: a `TBN_TANGENT_*` value (0, `TBN_TANGENT_FLOAT`, is four
    /// floats; the others are `tbn_pack_tangents`'s bits).
    pub tangent_format: u32,
}

fn final_vertices(f: &tbn_final_vertices) -> Result<FinalVertices, Failure> {
    if f.copy_count > TBN_MAX_VERTEX_COPIES {
        return Err(Failure::invalid(format!(
            "copy_count {} is more than {TBN_MAX_VERTEX_COPIES}",
            f.copy_count
        )));
    }
    let mut out = FinalVertices::default();
    for (slot, c) in out
        .copies
        .iter_mut()
        .zip(&f.copies[..f.copy_count as usize])
    {
        *slot = Some(VertexCopy {
            source: range(&c.source),
            source_stride: c.source_stride,
            destination: range(&c.destination),
            destination_stride: c.destination_stride,
            words: c.words,
        });
    }
    let known = TBN_FINAL_TANGENTS | TBN_FINAL_NORMALS | TBN_FINAL_DRAW;
    if f.flags & !known != 0 {
        return Err(Failure::invalid(format!(
            "unknown tbn_final_vertices.flags {:#x}",
            f.flags & !known
        )));
    }
    out.tangents = (f.flags & TBN_FINAL_TANGENTS != 0).then(|| stream(&f.tangents));
    out.tangent_format = crate::cpu::tangent_format(f.tangent_format)?;
    out.normals = (f.flags & TBN_FINAL_NORMALS != 0).then(|| stream(&f.normals));
    out.draw = (f.flags & TBN_FINAL_DRAW != 0).then(|| range(&f.draw));
    Ok(out)
}

/// [`check_flags`], and no flag that only the CPU entry points take.
fn check_gpu_flags(flags: u32) -> Result<(), Failure> {
    check_flags(flags)?;
    if flags & TBN_SINGLE_THREAD != 0 {
        return Err(Failure::invalid(
            "TBN_SINGLE_THREAD is for the CPU entry points; the GPU core starts no thread",
        ));
    }
    Ok(())
}

/// Byte sizes of the three output ranges.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_output_sizes {
    /// Tangents.
    pub tangents: u64,
    /// Indices.
    pub indices: u64,
    /// Info words.
    pub info: u64,
}

/// The info header, decoded by `tbn_decode_info`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tbn_info {
    /// Vertices added at splits; output vertex `V + k` copies input vertex
    /// `info[TBN_INFO_WORDS + k]`.
    pub split_vertices: u32,
    /// Output vertices with the fallback tangent.
    pub fallback_vertices: u32,
    /// Faces with no usable tangent.
    pub degenerate_faces: u32,
    /// Faces with mirrored uvs.
    pub mirrored_faces: u32,
    /// `TBN_OK`, or the status the CPU entry points give for the same input
    /// (`TBN_ERROR_INDEX_OUT_OF_RANGE`, `TBN_ERROR_NON_FINITE`).
    pub problem: tbn_status,
}

/// Builds the pipelines of both algorithms on the engine's device, after checking it (Vulkan
/// 1.0, 27 storage buffers per stage). `pipeline_cache` is a `VkPipelineCache` or 0.
///
/// # Safety
/// The handles are valid and related (the device made from the physical device of the
/// instance), `get_instance_proc_addr` is the loader's, and the device outlives the result and
/// every scratch made from it. `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn tbn_gpu_create(
    get_instance_proc_addr: tbn_get_instance_proc_addr,
    instance: *mut c_void,
    physical_device: *mut c_void,
    device: *mut c_void,
    pipeline_cache: u64,
    out: *mut *mut tbn_gpu,
) -> tbn_status {
    guard(|| {
        if out.is_null() {
            return Err(Failure::null("out"));
        }
        let Some(get_instance_proc_addr) = get_instance_proc_addr else {
            return Err(Failure::null("get_instance_proc_addr"));
        };
        for (handle, name) in [
            (instance, "instance"),
            (physical_device, "physical_device"),
            (device, "device"),
        ] {
            if handle.is_null() {
                return Err(Failure::null(name));
            }
        }
        // SAFETY: both are `extern "system"` functions of two pointer-sized arguments that
        // return a pointer-sized value: VkInstance is a pointer, PFN_vkVoidFunction a nullable
        // function pointer.
        let get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr =
            unsafe { std::mem::transmute(get_instance_proc_addr) };
        // SAFETY: the caller's contract (see above).
        let pipelines = unsafe {
            TangentPipelines::from_raw(
                get_instance_proc_addr,
                vk::Instance::from_raw(instance as u64),
                vk::PhysicalDevice::from_raw(physical_device as u64),
                vk::Device::from_raw(device as u64),
                &PipelineOptions {
                    pipeline_cache: vk::PipelineCache::from_raw(pipeline_cache),
                    ..Default::default()
                },
            )?
        };
        // SAFETY: `out` is writable (checked non-NULL; caller's contract).
        unsafe { out.write(Box::into_raw(Box::new(tbn_gpu { pipelines }))) };
        Ok(())
    })
}

/// Destroys the pipelines (NULL: nothing). Scratch objects still alive keep what they need.
///
/// # Safety
/// `gpu` came from `tbn_gpu_create` and is not used again.
#[no_mangle]
pub unsafe extern "C" fn tbn_gpu_destroy(gpu: *mut tbn_gpu) {
    if !gpu.is_null() {
        // SAFETY: made by Box::into_raw in tbn_gpu_create (caller's contract).
        drop(unsafe { Box::from_raw(gpu) });
    }
}

/// The output sizes a mesh needs (`TBN_ALGORITHM_LENGYEL` in `flags` for Lengyel's method).
#[no_mangle]
pub extern "C" fn tbn_gpu_output_sizes(
    flags: u32,
    vertex_count: u32,
    triangle_count: u32,
) -> tbn_output_sizes {
    let Ok(algorithm) = algorithm(flags) else {
        return tbn_output_sizes {
            tangents: 0,
            indices: 0,
            info: 0,
        };
    };
    let sizes = tbn_core::gpu::output_sizes(algorithm, vertex_count, triangle_count);
    tbn_output_sizes {
        tangents: sizes.tangents,
        indices: sizes.indices,
        info: sizes.info,
    }
}

/// A scratch object for meshes of at most `max_vertices` and `max_triangles` (one device
/// allocation, one descriptor pool), for the algorithm `flags` names.
///
/// # Safety
/// `gpu` came from `tbn_gpu_create`; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn tbn_scratch_create(
    gpu: *const tbn_gpu,
    flags: u32,
    max_vertices: u32,
    max_triangles: u32,
    out: *mut *mut tbn_scratch,
) -> tbn_status {
    guard(|| {
        check_gpu_flags(flags)?;
        if out.is_null() {
            return Err(Failure::null("out"));
        }
        // SAFETY: a live tbn_gpu (caller's contract).
        let gpu = unsafe { gpu.as_ref() }.ok_or_else(|| Failure::null("gpu"))?;
        let scratch = gpu.pipelines.create_scratch(ScratchCapacity {
            algorithm: algorithm(flags)?,
            vertices: max_vertices,
            triangles: max_triangles,
        })?;
        // SAFETY: `out` is writable (checked non-NULL; caller's contract).
        unsafe { out.write(Box::into_raw(Box::new(tbn_scratch { scratch }))) };
        Ok(())
    })
}

/// Marks the scratch free for the next recording.
///
/// # Safety
/// Every command buffer recorded with it since it was last retired has completed (or will
/// never run); `scratch` came from `tbn_scratch_create`.
#[no_mangle]
pub unsafe extern "C" fn tbn_scratch_retire(scratch: *mut tbn_scratch) -> tbn_status {
    guard(|| {
        // SAFETY: a live tbn_scratch (caller's contract).
        let scratch = unsafe { scratch.as_mut() }.ok_or_else(|| Failure::null("scratch"))?;
        // SAFETY: the caller states that its command buffers have completed.
        unsafe { scratch.scratch.retire() };
        Ok(())
    })
}

/// Frees the scratch (NULL: nothing); a pending one is leaked instead, with the pipelines it
/// uses, so that nothing the GPU may still use is destroyed.
///
/// # Safety
/// `scratch` came from `tbn_scratch_create` and is not used again.
#[no_mangle]
pub unsafe extern "C" fn tbn_scratch_destroy(scratch: *mut tbn_scratch) {
    if !scratch.is_null() {
        // SAFETY: made by Box::into_raw in tbn_scratch_create (caller's contract).
        drop(unsafe { Box::from_raw(scratch) });
    }
}

fn range(r: &tbn_buffer_range) -> BufferRange {
    BufferRange {
        buffer: vk::Buffer::from_raw(r.buffer),
        offset: r.offset,
        size: r.size,
    }
}

fn stream(s: &tbn_vertex_stream) -> VertexStream {
    VertexStream {
        range: range(&s.range),
        offset: s.offset,
        stride: s.stride,
    }
}

/// Records every pass for one mesh into the engine's `command_buffer` (a `VkCommandBuffer` in
/// the recording state, on a queue with compute), with `scratch`, which becomes pending.
/// `flags`: a `TBN_ALGORITHM_*` value, `TBN_UV_V_DOWN`, `TBN_INDICES_U16`. Refuses (recording
/// nothing, with the status the table at `tbn_status` gives) a pending scratch, ranges smaller
/// than what they must hold, offsets and strides that are not multiples of 4. Bad index or
/// float values are not refused: the GPU reports them in the info header (`tbn_decode_info`)
/// and stays in bounds.
///
/// # Safety
/// The buffers are valid `STORAGE_BUFFER` buffers of the device, bound to memory, holding their
/// ranges (tbn cannot know a `VkBuffer`'s size: a range that runs past its buffer is the
/// caller's error, not refused), outputs overlapping nothing; they and `scratch` stay alive until the command buffer
/// completes, and the scratch is retired only then. `gpu`, `scratch`, `input` and `output` are
/// live objects of tbn or readable structs.
#[no_mangle]
pub unsafe extern "C" fn tbn_gpu_record(
    gpu: *const tbn_gpu,
    command_buffer: *mut c_void,
    scratch: *mut tbn_scratch,
    flags: u32,
    input: *const tbn_mesh_input,
    output: *const tbn_mesh_output,
) -> tbn_status {
    guard(|| {
        check_gpu_flags(flags)?;
        // SAFETY: live tbn objects and readable structs, or NULL (caller's contract).
        let (gpu, scratch, input, output) = unsafe {
            (
                gpu.as_ref().ok_or_else(|| Failure::null("gpu"))?,
                scratch.as_mut().ok_or_else(|| Failure::null("scratch"))?,
                input.as_ref().ok_or_else(|| Failure::null("input"))?,
                output.as_ref().ok_or_else(|| Failure::null("output"))?,
            )
        };
        if command_buffer.is_null() {
            return Err(Failure::null("command_buffer"));
        }
        let input = MeshInput {
            vertex_count: input.vertex_count,
            triangle_count: input.triangle_count,
            indices: range(&input.indices),
            index_type: if flags & TBN_INDICES_U16 != 0 {
                IndexType::U16
            } else {
                IndexType::U32
            },
            uvs_v_down: flags & TBN_UV_V_DOWN != 0,
            positions: stream(&input.positions),
            uvs: stream(&input.uvs),
            normals: stream(&input.normals),
        };
        // SAFETY: NULL or a readable struct (caller's contract).
        let vertices = match unsafe { output.vertices.as_ref() } {
            Some(f) => Some(final_vertices(f)?),
            None => None,
        };
        let output = MeshOutput {
            tangents: range(&output.tangents),
            indices: range(&output.indices),
            info: range(&output.info),
            vertices,
        };
        // SAFETY: the caller's contract (see above) is the Rust core's.
        unsafe {
            gpu.pipelines.record(
                vk::CommandBuffer::from_raw(command_buffer as u64),
                &mut scratch.scratch,
                algorithm(flags)?,
                &input,
                &output,
            )?
        };
        Ok(())
    })
}

/// Decodes the first `TBN_INFO_WORDS` words of an info buffer (read back by the engine) for a
/// mesh of `vertex_count` vertices into `out`. Returns `out->problem`: `TBN_OK`, or the status
/// of the first problem of the input, with `tbn_last_error` the message the CPU would
/// give.
///
/// # Safety
/// `words` holds `TBN_INFO_WORDS` readable words; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn tbn_decode_info(
    words: *const u32,
    vertex_count: u32,
    out: *mut tbn_info,
) -> tbn_status {
    guard(|| {
        if words.is_null() {
            return Err(Failure::null("words"));
        }
        if out.is_null() {
            return Err(Failure::null("out"));
        }
        // SAFETY: TBN_INFO_WORDS readable words (caller's contract).
        let words: &[u32; INFO_WORDS] = unsafe { &*(words as *const [u32; INFO_WORDS]) };
        let header = InfoHeader::decode(words, vertex_count);
        let problem = header
            .problem
            .as_ref()
            .map_or(tbn_status::TBN_OK, problem_status);
        // SAFETY: writable (checked non-NULL; caller's contract).
        unsafe {
            out.write(tbn_info {
                split_vertices: header.split_vertices,
                fallback_vertices: header.fallback_vertices,
                degenerate_faces: header.degenerate_faces,
                mirrored_faces: header.mirrored_faces,
                problem,
            })
        };
        match header.problem {
            Some(p) => Err(Failure::new(problem, format!("mesh: {p}"))),
            None => Ok(()),
        }
    })
}
