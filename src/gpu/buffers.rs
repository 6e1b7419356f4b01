//! The engine's buffers as [`super::TangentPipelines::record`] reads and writes them, and the
//! output sizes.

use super::info::INFO_WORDS;
use crate::packing::TangentFormat;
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

/// Engine streams [`FinalVertices::copies`] can hold.
pub const MAX_VERTEX_COPIES: usize = 8;

/// One stream of the engine's vertex data, copied for every output vertex: `words` 32-bit
/// words per vertex, from the source vertex at `source_stride` bytes apart in `source` to the
/// output vertex at `destination_stride` bytes apart in `destination` (interleaved vertices:
/// one copy of the whole vertex; separate streams: one copy each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VertexCopy {
    /// The engine's input stream, from the range's start.
    pub source: BufferRange,
    /// Bytes from one input vertex to the next (a multiple of 4).
    pub source_stride: u64,
    /// Where the output vertices go, from the range's start; room for the output vertex count.
    pub destination: BufferRange,
    /// Bytes from one output vertex to the next (a multiple of 4).
    pub destination_stride: u64,
    /// Words per vertex to copy.
    pub words: u32,
}

/// What the final pass writes ([`MeshOutput::vertices`]). Output vertex `i` (of `V + s`, `s`
/// the split count in info word 0) is written at `i` times the strides. Every destination must
/// hold the most output vertices the algorithm can make for the mesh's sizes, the bound
/// [`crate::Algorithm::max_output_vertices`] states (`V + 3 F` mikktspace, `2 V` lengyel; for a
/// mesh whose indices name `R` of its vertices the split count is at most `3 F - R`
/// (mikktspace) or `R` (lengyel), so an engine that knows `R`, or `s` from an earlier run of the
/// same mesh, knows how many the pass will write). Each binding may be larger than
/// `maxStorageBufferRange`: it is bound as up to three windows, as the passes bind theirs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FinalVertices {
    /// The engine's streams, copied first.
    pub copies: [Option<VertexCopy>; MAX_VERTEX_COPIES],
    /// Where each output vertex's tangent goes (in a copy's destination, after the copy),
    /// stored as `tangent_format` says.
    pub tangents: Option<VertexStream>,
    /// How the tangents are stored: float4 by default, or packed ([`TangentFormat`]:
    /// snorm16x4, snorm8x4, octahedral, or a QTangent quaternion of the whole frame, made with
    /// the unit normal the passes used).
    pub tangent_format: TangentFormat,
    /// Where each output vertex's normal goes when tbn replaced its source's (the others keep
    /// what the copy wrote): usually the normal attribute of a copy's destination.
    pub normals: Option<VertexStream>,
    /// A `VkDrawIndexedIndirectCommand` (20 bytes): `3 F` indices, one instance.
    pub draw: Option<BufferRange>,
}
