//! tbn for C and C++: `include/tbn.h` (generated from this crate by cbindgen, checked by
//! `tests/header.rs`), `libtbn.a` and `libtbn.so`.
//!
//! Every entry point returns a `tbn_status` (`TBN_OK` is 0) and never unwinds into C: a
//! failure, a panic included, becomes a status and a one-line message that
//! `tbn_last_error` returns on the same thread. Being an FFI layer, every function that
//! reads a caller's pointer is `unsafe`; each block says what the C contract guarantees.

#![allow(non_camel_case_types)]

mod cpu;
mod gpu;

pub use cpu::*;
pub use gpu::*;

use std::cell::RefCell;
use std::ffi::{c_char, CString};
use tbn_core::{Error, MeshProblem};

/// What an entry point did. `TBN_OK` is 0; every other value is a failure, described by
/// `tbn_last_error`. The same problem gives the same status on the CPU and the GPU paths:
///
/// | status | returned when |
/// |---|---|
/// | `TBN_OK` | the call did what it says |
/// | `TBN_ERROR_NULL_POINTER` | a required pointer argument is NULL, or (`tbn_gpu_record`) a buffer handle in a range is 0 |
/// | `TBN_ERROR_INVALID_ARGUMENT` | unknown bits or an unknown `TBN_ALGORITHM_*` value in `flags` (also in `tbn_final_vertices.flags`); a stride smaller than its attribute (CPU) or not a non-zero multiple of 4 (GPU); an index count that is not a multiple of 3; more than 2^32 - 1 vertices or indices; `TBN_INDICES_U16` on a CPU entry point; a capacity too small (`tbn_generate_tangents_split`, which then sets `*result_vertex_count` to what it needs); a buffer range smaller than what it must hold or not a multiple of 4, a scratch too small for the mesh (`tbn_gpu_record`); an unknown `TBN_TANGENT_*` format |
/// | `TBN_ERROR_INDEX_OUT_OF_RANGE` | an index is not below the vertex count (CPU at the call; GPU in `tbn_info.problem`) |
/// | `TBN_ERROR_NON_FINITE` | a position, uv or normal is NaN or infinite (CPU at the call; GPU in `tbn_info.problem`) |
/// | `TBN_ERROR_EMPTY_MESH` | no triangles, or no vertices (CPU and `tbn_gpu_record`) |
/// | `TBN_ERROR_OUT_OF_MEMORY` | host memory refused (checked before the work starts), device memory ran out, or a mesh larger than the algorithm handles (2^30 - 1 corners for MikkTSpace) |
/// | `TBN_ERROR_UNSUPPORTED` | `tbn_gpu_create` on a device without what tbn needs |
/// | `TBN_ERROR_DEVICE_LOST` | a Vulkan call reported the device lost |
/// | `TBN_ERROR_VULKAN` | another Vulkan call failed, or a Vulkan function tbn needs could not be loaded through the caller's proc-address function |
/// | `TBN_ERROR_USAGE` | a call out of order or on the wrong object: a pending scratch recorded again, a scratch of another `tbn_gpu`, pipelines without the algorithm asked for |
/// | `TBN_ERROR_INTERNAL` | a bug in tbn (a panic), caught at the boundary |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum tbn_status {
    /// Success.
    TBN_OK = 0,
    /// A required pointer was NULL.
    TBN_ERROR_NULL_POINTER = 1,
    /// An argument is out of its range (see the table above).
    TBN_ERROR_INVALID_ARGUMENT = 2,
    /// An index is not below the vertex count.
    TBN_ERROR_INDEX_OUT_OF_RANGE = 3,
    /// A position, uv or normal is NaN or infinite.
    TBN_ERROR_NON_FINITE = 4,
    /// The mesh has no triangles.
    TBN_ERROR_EMPTY_MESH = 5,
    /// Host or device memory ran out.
    TBN_ERROR_OUT_OF_MEMORY = 6,
    /// The device lacks a version, limit or memory type tbn needs.
    TBN_ERROR_UNSUPPORTED = 7,
    /// The device was lost.
    TBN_ERROR_DEVICE_LOST = 8,
    /// Another Vulkan call failed.
    TBN_ERROR_VULKAN = 9,
    /// A call out of order: a pending scratch recorded again, a scratch of other pipelines.
    TBN_ERROR_USAGE = 10,
    /// A bug in tbn (a panic), caught at the boundary.
    TBN_ERROR_INTERNAL = 11,
}

/// `flags & TBN_ALGORITHM_MASK` names the algorithm: MikkTSpace (the default, 0).
pub const TBN_ALGORITHM_MIKKTSPACE: u32 = 0;
/// `flags & TBN_ALGORITHM_MASK` names the algorithm: Lengyel's method.
pub const TBN_ALGORITHM_LENGYEL: u32 = 1;
/// The low bits of `flags` that hold a `TBN_ALGORITHM_*` value (room for 256).
pub const TBN_ALGORITHM_MASK: u32 = 0xFF;
/// The uvs' v axis points down, as glTF stores it.
pub const TBN_UV_V_DOWN: u32 = 0x100;
/// GPU input only: 16-bit indices.
pub const TBN_INDICES_U16: u32 = 0x200;
/// CPU entry points only: the call runs on the calling thread and starts no thread (without
/// it, the work is spread over a pool of worker threads started by the first call large enough
/// to gain from them; MikkTSpace meshes below 131,072 corners run on the calling thread either
/// way).
pub const TBN_SINGLE_THREAD: u32 = 0x400;

const KNOWN_FLAGS: u32 = TBN_ALGORITHM_MASK | TBN_UV_V_DOWN | TBN_INDICES_U16 | TBN_SINGLE_THREAD;

/// The major version of this header (`tbn_version()` gives the library's).
pub const TBN_VERSION_MAJOR: u32 = 0;
/// The minor version of this header.
pub const TBN_VERSION_MINOR: u32 = 1;
/// The patch version of this header.
pub const TBN_VERSION_PATCH: u32 = 0;

/// The library's version, `"MAJOR.MINOR.PATCH"` (static; compare with the `TBN_VERSION_*` of
/// the header an engine was built with).
#[no_mangle]
pub extern "C" fn tbn_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// The one-line message of the last failure on this thread (empty before any), kept through
/// later successful calls. Valid until the next failing tbn call on this thread.
#[no_mangle]
pub extern "C" fn tbn_last_error() -> *const c_char {
    LAST_ERROR.with(|last| last.borrow().as_ptr())
}

/// A failure: its status and message.
pub(crate) struct Failure(tbn_status, String);

impl Failure {
    pub(crate) fn new(status: tbn_status, message: impl Into<String>) -> Self {
        Failure(status, message.into())
    }

    pub(crate) fn null(what: &str) -> Self {
        Failure::new(
            tbn_status::TBN_ERROR_NULL_POINTER,
            format!("{what} is NULL"),
        )
    }

    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Failure::new(tbn_status::TBN_ERROR_INVALID_ARGUMENT, message)
    }
}

/// The status of a mesh problem, as the CPU's validation or the GPU's info header gives it.
pub(crate) fn problem_status(problem: &MeshProblem) -> tbn_status {
    match problem {
        MeshProblem::IndexOutOfRange { .. } => tbn_status::TBN_ERROR_INDEX_OUT_OF_RANGE,
        MeshProblem::NonFinite { .. } => tbn_status::TBN_ERROR_NON_FINITE,
        MeshProblem::NoTriangles => tbn_status::TBN_ERROR_EMPTY_MESH,
        MeshProblem::TooLarge { .. } => tbn_status::TBN_ERROR_OUT_OF_MEMORY,
        MeshProblem::IndexCountNotMultipleOf3(_)
        | MeshProblem::CountMismatch { .. }
        | MeshProblem::StrideTooSmall { .. }
        | MeshProblem::BufferTooSmall { .. } => tbn_status::TBN_ERROR_INVALID_ARGUMENT,
    }
}

impl From<MeshProblem> for Failure {
    fn from(problem: MeshProblem) -> Self {
        Failure(problem_status(&problem), problem.to_string())
    }
}

impl From<Error> for Failure {
    fn from(error: Error) -> Self {
        use ash::vk::Result as R;
        let status = match &error {
            Error::InvalidMesh { problem, .. } => problem_status(problem),
            Error::Vulkan { result, .. } => match *result {
                R::ERROR_DEVICE_LOST => tbn_status::TBN_ERROR_DEVICE_LOST,
                R::ERROR_OUT_OF_DEVICE_MEMORY | R::ERROR_OUT_OF_HOST_MEMORY => {
                    tbn_status::TBN_ERROR_OUT_OF_MEMORY
                }
                R::ERROR_FEATURE_NOT_PRESENT
                | R::ERROR_EXTENSION_NOT_PRESENT
                | R::ERROR_INCOMPATIBLE_DRIVER => tbn_status::TBN_ERROR_UNSUPPORTED,
                _ => tbn_status::TBN_ERROR_VULKAN,
            },
            Error::Unsupported(_) => tbn_status::TBN_ERROR_UNSUPPORTED,
            Error::GpuOutOfMemory(_) | Error::OutOfMemory(_) => tbn_status::TBN_ERROR_OUT_OF_MEMORY,
            Error::InvalidArgument(_) => tbn_status::TBN_ERROR_INVALID_ARGUMENT,
            Error::NullHandle(_) => tbn_status::TBN_ERROR_NULL_POINTER,
            Error::Usage(_) => tbn_status::TBN_ERROR_USAGE,
            Error::Gpu(_) => tbn_status::TBN_ERROR_VULKAN,
            // Files and verification are not the C API's; a new variant is tbn's to map.
            _ => tbn_status::TBN_ERROR_INTERNAL,
        };
        Failure(status, error.to_string())
    }
}

/// Runs `body`, turning a failure or a panic into a status and this thread's last error.
pub(crate) fn guard(body: impl FnOnce() -> Result<(), Failure>) -> tbn_status {
    let outcome =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)).unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            Err(Failure::new(
                tbn_status::TBN_ERROR_INTERNAL,
                format!("internal error: {what}"),
            ))
        });
    match outcome {
        // The last failure's message stays until the next failure (what the header says).
        Ok(()) => tbn_status::TBN_OK,
        Err(Failure(status, message)) => {
            let message = CString::new(message.replace('\0', " ")).unwrap_or_default();
            LAST_ERROR.with(|last| *last.borrow_mut() = message);
            status
        }
    }
}

/// Flags known to this version naming a known algorithm, or an invalid-argument failure.
pub(crate) fn check_flags(flags: u32) -> Result<(), Failure> {
    if flags & !KNOWN_FLAGS != 0 {
        return Err(Failure::invalid(format!(
            "unknown flags {:#x}",
            flags & !KNOWN_FLAGS
        )));
    }
    algorithm(flags).map(|_| ())
}

/// The algorithm `flags` names, or an invalid-argument failure.
pub(crate) fn algorithm(flags: u32) -> Result<tbn_core::Algorithm, Failure> {
    let value = flags & TBN_ALGORITHM_MASK;
    tbn_core::Algorithm::ALL
        .get(value as usize)
        .copied()
        .ok_or_else(|| Failure::invalid(format!("unknown algorithm {value} (TBN_ALGORITHM_*)")))
}
