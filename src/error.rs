//! The library's error type: every failure names the mesh, the element and the problem, or the
//! Vulkan call and its result. Files are the `tbn-formats` crate's, with its own error.

/// What is wrong with a mesh, found by [`crate::Mesh::validate`] before any math runs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshProblem {
    #[error("the mesh has no triangles")]
    /// The mesh has no triangles.
    NoTriangles,
    #[error("index count {0} is not a multiple of 3")]
    /// The index count is not a multiple of 3.
    IndexCountNotMultipleOf3(usize),
    #[error("index {position} is {value}, but there are only {vertex_count} vertices")]
    /// An index names a vertex that does not exist.
    IndexOutOfRange {
        /// Position of the index in the index buffer.
        position: usize,
        /// The index value.
        value: u32,
        /// Vertices the mesh has.
        vertex_count: usize,
    },
    #[error("{attribute} of vertex {vertex} is not finite ({value})")]
    /// A NaN or infinite coordinate.
    NonFinite {
        /// `POSITION`, `TEXCOORD` or `NORMAL`.
        attribute: &'static str,
        /// The vertex it belongs to.
        vertex: usize,
        /// The offending value.
        value: f32,
    },
    #[error("{attribute} has {found} elements but POSITION has {expected}")]
    /// An attribute has a different element count than POSITION.
    CountMismatch {
        /// The attribute's name.
        attribute: String,
        /// POSITION's count.
        expected: usize,
        /// The attribute's count.
        found: usize,
    },
    #[error("{count} elements exceed the limit of {limit}")]
    /// More elements than the configured limit.
    TooLarge {
        /// The element count.
        count: usize,
        /// The limit.
        limit: usize,
    },
    #[error("{attribute}: stride {stride} is smaller than the attribute ({size} bytes)")]
    /// A borrowed attribute's items overlap ([`crate::view::Strided::new`]).
    StrideTooSmall {
        /// The attribute's name.
        attribute: &'static str,
        /// The stride in bytes.
        stride: usize,
        /// The attribute's size in bytes.
        size: usize,
    },
    #[error("{attribute}: the buffer has {found} bytes, its items need {needed}")]
    /// A borrowed attribute's buffer ends before its last item ([`crate::view::Strided::new`]).
    BufferTooSmall {
        /// The attribute's name.
        attribute: &'static str,
        /// Bytes the items span.
        needed: usize,
        /// Bytes the buffer has.
        found: usize,
    },
}

/// Every error tbn reports. The `Display` form is one line with its context.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A mesh failed validation; `context` names the file and primitive.
    #[error("{context}: {problem}")]
    InvalidMesh {
        /// The file and primitive.
        context: String,
        /// What is wrong.
        problem: MeshProblem,
    },
    /// A Vulkan call failed; `result` is what it returned (`ERROR_DEVICE_LOST`,
    /// `ERROR_OUT_OF_DEVICE_MEMORY`, ...).
    #[cfg(feature = "gpu")]
    #[error("Vulkan: {call}: {result}")]
    Vulkan {
        /// The call (with what it was asked for, where that helps).
        call: String,
        /// Its result.
        result: ash::vk::Result,
    },
    /// The device lacks a version, limit, feature or memory type tbn needs.
    #[error("Vulkan: unsupported: {0}")]
    Unsupported(String),
    /// No Vulkan loader or device could be used, or another GPU failure with no `VkResult`.
    #[error("Vulkan: {0}")]
    Gpu(String),
    /// The device (or the driver's host side) ran out of memory.
    #[error("Vulkan: out of memory: {0}")]
    GpuOutOfMemory(String),
    /// The system refused the memory a step needs (an address-space limit, or no memory left).
    #[error("out of memory: {0}")]
    OutOfMemory(String),
    /// An argument is out of its range: a buffer range too small for what it must hold, a
    /// stride that is not a non-zero multiple of 4, a scratch too small for the mesh.
    #[error("{0}")]
    InvalidArgument(String),
    /// A required handle or buffer is null (named).
    #[error("the {0} is null")]
    NullHandle(String),
    /// A call out of order or on the wrong object (a pending scratch recorded again, a scratch
    /// of other pipelines), or something the caller asked for that is not possible (a bad flag
    /// combination, the same input and output).
    #[error("{0}")]
    Usage(String),
}

impl Error {
    /// Whether the device or the driver's host side ran out of memory (an
    /// [`Error::GpuOutOfMemory`], or a Vulkan call that returned an out-of-memory result).
    pub fn is_gpu_out_of_memory(&self) -> bool {
        match self {
            Error::GpuOutOfMemory(_) => true,
            #[cfg(feature = "gpu")]
            Error::Vulkan { result, .. } => matches!(
                *result,
                ash::vk::Result::ERROR_OUT_OF_DEVICE_MEMORY
                    | ash::vk::Result::ERROR_OUT_OF_HOST_MEMORY
            ),
            _ => false,
        }
    }
}

/// Shorthand for results with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
