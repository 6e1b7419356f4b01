//! tbn for C and C++: `include/tbn.h` (generated from this crate by cbindgen, checked by
//! `tests/header.rs`), `libtbn.a` and `libtbn.so`.
//!
//! Every entry point returns a [`tbn_status`] (`TBN_OK` is 0) and never unwinds into C: a
//! failure, a panic included, becomes a status and a one-line message that
//! [`tbn_last_error`] returns on the same thread. Being an FFI layer, every function that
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
/// [`tbn_last_error`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum tbn_status {
    /// Success.
    TBN_OK = 0,
    /// A required pointer was NULL.
    TBN_ERROR_NULL_POINTER = 1,
    /// An argument is out of its range: a stride smaller than its attribute, an index count
    /// that is not a multiple of 3, a capacity too small, unknown flags.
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

/// With it: Lengyel's method. Without: MikkTSpace (the default).
pub const TBN_LENGYEL: u32 = 1;
/// The uvs' v axis points down, as glTF stores it.
pub const TBN_UV_V_DOWN: u32 = 2;
/// GPU input only: 16-bit indices.
pub const TBN_INDICES_U16: u32 = 4;

const KNOWN_FLAGS: u32 = TBN_LENGYEL | TBN_UV_V_DOWN | TBN_INDICES_U16;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// The one-line message of the last failure on this thread (empty before any). Valid until the
/// next tbn call on this thread.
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
            Error::Usage(_) => tbn_status::TBN_ERROR_USAGE,
            Error::Gpu(_) => tbn_status::TBN_ERROR_VULKAN,
            Error::Format { .. } | Error::Io { .. } | Error::Mismatch(_) => {
                tbn_status::TBN_ERROR_INTERNAL
            }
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
    let (status, message) = match outcome {
        Ok(()) => (tbn_status::TBN_OK, String::new()),
        Err(Failure(status, message)) => (status, message),
    };
    let message = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|last| *last.borrow_mut() = message);
    status
}

/// Flags known to this version, or an invalid-argument failure.
pub(crate) fn check_flags(flags: u32) -> Result<(), Failure> {
    if flags & !KNOWN_FLAGS != 0 {
        return Err(Failure::invalid(format!(
            "unknown flags {:#x}",
            flags & !KNOWN_FLAGS
        )));
    }
    Ok(())
}

/// The algorithm `flags` asks for.
pub(crate) fn algorithm(flags: u32) -> tbn_core::Algorithm {
    if flags & TBN_LENGYEL != 0 {
        tbn_core::Algorithm::Lengyel
    } else {
        tbn_core::Algorithm::Mikktspace
    }
}
