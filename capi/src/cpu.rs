//! The CPU entry points, shaped like meshoptimizer's `meshopt_generateTangents`: strided
//! attribute pointers (strides in bytes), optional indices, per-corner output; and a variant
//! that returns tbn's vertex split. Both read the caller's buffers where they lie, through a
//! borrowed `MeshView` (no copy of the vertices; NULL indices become the identity list).

use crate::{algorithm, check_flags, guard, tbn_status, Failure};
use crate::{TBN_INDICES_U16, TBN_SINGLE_THREAD, TBN_UV_V_DOWN};
use std::borrow::Cow;
use tbn_core::packing::TangentFormat;
use tbn_core::{MeshView, Strided, Tangents, Uvs};

/// `count` items of `N` floats, `stride` bytes apart, borrowed from a C pointer.
///
/// # Safety
/// `data` points at `count` items `stride` bytes apart (each `N` floats), readable for `'a`.
unsafe fn strided<'a, const N: usize>(
    data: *const f32,
    count: usize,
    stride: usize,
    attribute: &'static str,
) -> Result<Strided<'a, N>, Failure> {
    if data.is_null() {
        return Err(Failure::null(attribute));
    }
    // The bytes from the first item to the end of the last; Strided::new checks the stride.
    let span = match count.checked_sub(1) {
        None => Some(0),
        Some(last) => last.checked_mul(stride).and_then(|b| b.checked_add(4 * N)),
    }
    .filter(|&bytes| bytes <= isize::MAX as usize)
    .ok_or_else(|| {
        Failure::invalid(format!(
            "{attribute}: {count} items of {stride} bytes overflow"
        ))
    })?;
    // SAFETY: the caller guarantees `span` readable bytes from `data` (the last item ends
    // there) for 'a; the span fits in isize (checked).
    let bytes = unsafe { std::slice::from_raw_parts(data as *const u8, span) };
    Ok(Strided::new(attribute, bytes, stride, count)?)
}

/// The indices the C arguments give: the caller's, borrowed, or for NULL the identity (corner
/// `i` is vertex `i`).
///
/// # Safety
/// A non-NULL `indices` holds `index_count` readable u32s for `'a`.
unsafe fn indices_from<'a>(indices: *const u32, index_count: usize) -> Cow<'a, [u32]> {
    if indices.is_null() {
        Cow::Owned((0..index_count as u32).collect())
    } else {
        // SAFETY: the caller's contract.
        Cow::Borrowed(unsafe { std::slice::from_raw_parts(indices, index_count) })
    }
}

/// Checks the arguments every CPU entry point takes and computes the tangents of the mesh they
/// describe, read where it lies (no copy of the vertices).
///
/// # Safety
/// As for `tbn_generate_tangents`.
#[allow(clippy::too_many_arguments)]
unsafe fn compute(
    indices: *const u32,
    index_count: usize,
    positions: *const f32,
    vertex_count: usize,
    positions_stride: usize,
    normals: *const f32,
    normals_stride: usize,
    uvs: *const f32,
    uvs_stride: usize,
    flags: u32,
) -> Result<Tangents, Failure> {
    check_flags(flags)?;
    if flags & TBN_INDICES_U16 != 0 {
        return Err(Failure::invalid(
            "TBN_INDICES_U16 is for GPU input; the CPU entry points take 32-bit indices",
        ));
    }
    if index_count % 3 != 0 {
        return Err(Failure::invalid(format!(
            "index count {index_count} is not a multiple of 3"
        )));
    }
    if u32::try_from(vertex_count).is_err() || u32::try_from(index_count).is_err() {
        return Err(Failure::invalid("more than 2^32 - 1 vertices or indices"));
    }
    // SAFETY (all four): the caller's contract, each pointer holds its attribute for every
    // vertex (or the indices), readable for this call.
    let positions = unsafe { strided(positions, vertex_count, positions_stride, "positions")? };
    let uvs = unsafe { strided(uvs, vertex_count, uvs_stride, "uvs")? };
    let normals = if normals.is_null() {
        None
    } else {
        Some(unsafe { strided(normals, vertex_count, normals_stride, "normals")? })
    };
    let indices = unsafe { indices_from(indices, index_count) };
    let mesh = MeshView {
        positions,
        uvs: Uvs {
            values: uvs,
            // As tbn's glTF loader reads them.
            v_down: flags & TBN_UV_V_DOWN != 0,
        },
        normals,
        indices: &indices,
    };
    let threads = if flags & TBN_SINGLE_THREAD != 0 {
        tbn_core::Threads::Calling
    } else {
        tbn_core::Threads::CurrentPool
    };
    let options = tbn_core::CpuOptions::new(algorithm(flags)?).on(threads);
    Ok(tbn_core::compute(mesh, &options, "mesh")?)
}

/// Tangents per corner: `result` receives `index_count * 4` floats, the tangent xyz and w
/// (glTF's sign) of each corner, MikkTSpace by default or Lengyel's method with
/// `TBN_ALGORITHM_LENGYEL`. Strides are in bytes and at least the attribute's size. `indices` may be
/// NULL (corner `i` is vertex `i`); `normals` may be NULL (tbn computes angle-weighted smooth ones).
/// With `TBN_UV_V_DOWN` the uvs are read as glTF stores them.
///
/// Returns `TBN_OK`, or a status with `tbn_last_error` set: NULL pointers, strides
/// smaller than the attribute, an index count that is not a multiple of 3, indices out of
/// range, non-finite input, out of memory.
///
/// # Safety
/// Each non-NULL pointer holds what its count and stride say, readable; `result` holds
/// `index_count * 4` writable floats.
#[no_mangle]
pub unsafe extern "C" fn tbn_generate_tangents(
    result: *mut f32,
    indices: *const u32,
    index_count: usize,
    positions: *const f32,
    vertex_count: usize,
    positions_stride: usize,
    normals: *const f32,
    normals_stride: usize,
    uvs: *const f32,
    uvs_stride: usize,
    flags: u32,
) -> tbn_status {
    guard(|| {
        if result.is_null() {
            return Err(Failure::null("result"));
        }
        // SAFETY: the caller's contract (see above).
        let tangents = unsafe {
            compute(
                indices,
                index_count,
                positions,
                vertex_count,
                positions_stride,
                normals,
                normals_stride,
                uvs,
                uvs_stride,
                flags,
            )?
        };
        // SAFETY: `result` holds index_count * 4 writable floats (caller's contract).
        let out = unsafe { std::slice::from_raw_parts_mut(result, 4 * index_count) };
        for (corner, &vertex) in out.chunks_exact_mut(4).zip(&tangents.indices) {
            corner.copy_from_slice(&tangents.tangents[vertex as usize]);
        }
        Ok(())
    })
}

/// The most output vertices `tbn_generate_tangents_split` can make for a mesh:
/// `2 V` with `TBN_ALGORITHM_LENGYEL`, `V + index_count` with MikkTSpace.
#[no_mangle]
pub extern "C" fn tbn_max_output_vertices(
    index_count: usize,
    vertex_count: usize,
    flags: u32,
) -> usize {
    algorithm(flags).map_or(0, |a| a.max_output_vertices(index_count, vertex_count))
}

/// Tangents per vertex after tbn's split at mirrored-UV seams: `result_tangents` receives 4
/// floats per output vertex, `result_indices` the `index_count` new indices, `result_sources`
/// the input vertex each output vertex copies (the first `vertex_count` are the input's own),
/// and `*result_vertex_count` the output vertex count. `capacity` is the room (in vertices) of
/// `result_tangents` and `result_sources`: `tbn_max_output_vertices` is always enough; with
/// less, a mesh that needs more fails with `TBN_ERROR_INVALID_ARGUMENT` and
/// `*result_vertex_count` says how many it needs. The inputs are as for
/// `tbn_generate_tangents`.
///
/// # Safety
/// As for `tbn_generate_tangents`; `result_tangents` holds `capacity * 4` writable floats,
/// `result_sources` `capacity` and `result_indices` `index_count` writable `uint32_t`, and
/// `result_vertex_count` one `size_t`.
#[no_mangle]
pub unsafe extern "C" fn tbn_generate_tangents_split(
    result_tangents: *mut f32,
    result_indices: *mut u32,
    result_sources: *mut u32,
    capacity: usize,
    result_vertex_count: *mut usize,
    indices: *const u32,
    index_count: usize,
    positions: *const f32,
    vertex_count: usize,
    positions_stride: usize,
    normals: *const f32,
    normals_stride: usize,
    uvs: *const f32,
    uvs_stride: usize,
    flags: u32,
) -> tbn_status {
    guard(|| {
        for (pointer, name) in [
            (result_tangents as *const u8, "result_tangents"),
            (result_indices as *const u8, "result_indices"),
            (result_sources as *const u8, "result_sources"),
            (result_vertex_count as *const u8, "result_vertex_count"),
        ] {
            if pointer.is_null() {
                return Err(Failure::null(name));
            }
        }
        // SAFETY: the caller's contract (see above).
        let tangents = unsafe {
            compute(
                indices,
                index_count,
                positions,
                vertex_count,
                positions_stride,
                normals,
                normals_stride,
                uvs,
                uvs_stride,
                flags,
            )?
        };
        let count = tangents.tangents.len();
        // SAFETY: one writable size_t (caller's contract).
        unsafe { result_vertex_count.write(count) };
        if count > capacity {
            return Err(Failure::invalid(format!(
                "the split needs {count} vertices, the capacity is {capacity}"
            )));
        }
        // SAFETY: the outputs hold capacity (>= count) vertices and index_count indices.
        unsafe {
            std::slice::from_raw_parts_mut(result_tangents, 4 * count)
                .copy_from_slice(tangents.tangents.as_flattened());
            std::slice::from_raw_parts_mut(result_sources, count).copy_from_slice(&tangents.source);
            std::slice::from_raw_parts_mut(result_indices, index_count)
                .copy_from_slice(&tangents.indices);
        }
        Ok(())
    })
}

/// `tbn_pack_tangents` and `tbn_final_vertices.tangent_format`: four 32-bit floats.
pub const TBN_TANGENT_FLOAT: u32 = 0;
/// Normalized 16-bit integers ×4 (xyzw): 2 words.
pub const TBN_TANGENT_SNORM16: u32 = 1;
/// Normalized 8-bit integers ×4 (xyzw): 1 word.
pub const TBN_TANGENT_SNORM8: u32 = 2;
/// The direction octahedral in two snorm16 halves, the sign of w in the lowest bit: 1 word.
pub const TBN_TANGENT_OCTAHEDRAL16: u32 = 3;
/// The frame as a unit quaternion, snorm16 ×4, the sign of its w the bitangent sign: 2 words.
pub const TBN_TANGENT_QTANGENT16: u32 = 4;

/// The format a `TBN_TANGENT_*` value names.
pub(crate) fn tangent_format(value: u32) -> Result<TangentFormat, Failure> {
    match value {
        TBN_TANGENT_FLOAT => Ok(TangentFormat::Float),
        TBN_TANGENT_SNORM16 => Ok(TangentFormat::Snorm16),
        TBN_TANGENT_SNORM8 => Ok(TangentFormat::Snorm8),
        TBN_TANGENT_OCTAHEDRAL16 => Ok(TangentFormat::Octahedral16),
        TBN_TANGENT_QTANGENT16 => Ok(TangentFormat::QTangent16),
        _ => Err(Failure::invalid(format!("unknown tangent format {value}"))),
    }
}

/// 32-bit words per tangent stored in `format` (a `TBN_TANGENT_*` value): 4, 2, 1, 1, 2; 0 for
/// an unknown value.
#[no_mangle]
pub extern "C" fn tbn_tangent_format_words(format: u32) -> u32 {
    tangent_format(format).map_or(0, |f| f.words() as u32)
}

/// Packs `count` tangents (4 floats each: xyz and w, as `tbn_generate_tangents` gives them)
/// into `result`, `tbn_tangent_format_words` words each, with the bits the GPU's final vertex
/// pass writes. `normals` (3 floats each, `normals_stride` bytes apart, normalised as tbn's
/// passes normalise them) are needed by `TBN_TANGENT_QTANGENT16` only and may be NULL
/// otherwise; a normal that cannot be normalised (zero or not finite) is refused.
///
/// # Safety
/// `tangents` holds `4 * count` readable floats, `result` `words * count` writable words, and a
/// non-NULL `normals` `count` normals `normals_stride` bytes apart.
#[no_mangle]
pub unsafe extern "C" fn tbn_pack_tangents(
    result: *mut u32,
    format: u32,
    tangents: *const f32,
    normals: *const f32,
    normals_stride: usize,
    count: usize,
) -> tbn_status {
    guard(|| {
        let format = tangent_format(format)?;
        if result.is_null() {
            return Err(Failure::null("result"));
        }
        if tangents.is_null() {
            return Err(Failure::null("tangents"));
        }
        let normals = if format == TangentFormat::QTangent16 || !normals.is_null() {
            // SAFETY: the caller's contract: `count` normals `normals_stride` bytes apart.
            Some(unsafe { strided::<3>(normals, count, normals_stride, "normals")? })
        } else {
            None
        };
        let words = format.words();
        if count
            .checked_mul(4 * words)
            .is_none_or(|b| b > isize::MAX as usize)
        {
            return Err(Failure::invalid(format!("{count} tangents overflow")));
        }
        // SAFETY: `4 * count` readable floats and `words * count` writable words (caller's
        // contract; the sizes fit in isize, checked above).
        let (tangents, out) = unsafe {
            (
                std::slice::from_raw_parts(tangents, 4 * count),
                std::slice::from_raw_parts_mut(result, words * count),
            )
        };
        for (i, (tangent, slot)) in tangents
            .chunks_exact(4)
            .zip(out.chunks_exact_mut(words))
            .enumerate()
        {
            let normal = match &normals {
                Some(normals) => tbn_core::math::normalized(normals.get(i).into())
                    .ok_or_else(|| {
                        Failure::new(
                            tbn_status::TBN_ERROR_NON_FINITE,
                            format!("normal {i} cannot be normalised"),
                        )
                    })?
                    .to_array(),
                None => [0.0, 0.0, 1.0],
            };
            let tangent = [tangent[0], tangent[1], tangent[2], tangent[3]];
            slot.copy_from_slice(&format.encode(tangent, normal)[..words]);
        }
        Ok(())
    })
}
