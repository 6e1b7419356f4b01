//! The description every algorithm gives of itself ([`Descriptor`]).

use crate::error::Result;
use crate::tangents::Tangents;
use crate::view::MeshView;

/// What an algorithm is and needs.
pub(crate) struct Descriptor {
    /// The name used on the command line and in reports.
    pub(crate) name: &'static str,
    /// One line on what it is, for help texts.
    pub(crate) summary: &'static str,
    /// The CPU backend's working memory, bytes per triangle and per vertex (the sum of its
    /// arrays, inputs excluded): an upper bound for the memory check.
    pub(crate) working_bytes: (usize, usize),
    /// Output vertices beyond the input's, at most: per input vertex and per corner.
    pub(crate) extra_vertices: (u64, u64),
    /// Meshes with fewer corners run every CPU step on the calling thread, also when a pool was
    /// offered: waking the workers for each step costs more than they save there (measured in
    /// `docs/performance.md`). Zero: the pool from the smallest mesh on.
    pub(crate) parallel_from_corners: usize,
    /// The CPU implementation.
    pub(crate) compute: for<'a> fn(MeshView<'a>, &str) -> Result<Tangents>,
    /// The Vulkan passes.
    #[cfg(feature = "gpu")]
    pub(crate) gpu: crate::gpu::Recipe,
}
