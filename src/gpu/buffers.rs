//! The engine's buffers as [`super::TangentPipelines::record`] reads and writes them, and the
//! output sizes.

use super::final_vertices::FinalVertices;
use super::info::INFO_WORDS;
use crate::Algorithm;
use ash::vk;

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

/// What [`TangentPipelines::record`](super::TangentPipelines::record) reads: indices (3 per triangle), `vec3` positions,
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

/// What [`TangentPipelines::record`](super::TangentPipelines::record) writes (sizes from [`output_sizes`](super::output_sizes)): glTF `TANGENT`s
/// (`vec4`), the new `u32` index buffer, and the info words (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshOutput {
    /// `vec4` tangents: the `V` input vertices, then the split copies (at most `2 V` with
    /// lengyel, `V + 3 F` with mikktspace).
    pub tangents: BufferRange,
    /// `3 F` `u32` indices into the output vertices.
    pub indices: BufferRange,
    /// [`INFO_WORDS`](super::INFO_WORDS) header words ([`InfoHeader`](super::InfoHeader)), then the source vertex of each split copy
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

/// The output sizes a mesh of `vertices` and `triangles` needs: room for the most output
/// vertices the algorithm makes ([`Algorithm::max_output_vertices`]: `2 V` with lengyel,
/// `V + 3 F` with mikktspace, where each corner can start a group of its own).
pub fn output_sizes(algorithm: Algorithm, vertices: u32, triangles: u32) -> OutputSizes {
    let extra = algorithm.extra_output_vertices(vertices as u64, 3 * triangles as u64);
    OutputSizes {
        tangents: (vertices as u64 + extra) * 16,
        indices: 3 * triangles as u64 * 4,
        info: (INFO_WORDS as u64 + extra) * 4,
    }
}
