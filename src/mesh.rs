//! The mesh model (indexed triangles as plain buffers), its validation and the vertex-to-corner
//! adjacency that both backends gather over.

use crate::error::MeshProblem;
use crate::parallel::{for_each_part, part_bounds, parts, write_zeros};
use crate::view::{MeshView, Strided, Uvs};

/// An indexed triangle mesh, as plain buffers.
///
/// Texture coordinates are in the *v-up* convention (OBJ, OpenGL): the glTF loader converts its
/// v-down coordinates with `(u, 1 - v)` and the writer converts back. Normals are optional here;
/// [`Mesh::with_smooth_normals`] fills them in.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Texture coordinates, v-up.
    pub uvs: Vec<[f32; 2]>,
    /// Vertex normals, if the mesh has them.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Three per triangle, counter-clockwise.
    pub indices: Vec<u32>,
}

impl Mesh {
    /// Number of triangles (indices / 3).
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Checks everything the math relies on (see [`MeshView::validate`]).
    pub fn validate(&self) -> Result<(), MeshProblem> {
        MeshView::from(self).validate()
    }
}

impl<'a> From<&'a Mesh> for MeshView<'a> {
    fn from(mesh: &'a Mesh) -> Self {
        MeshView {
            positions: Strided::from_slice(&mesh.positions),
            uvs: Uvs::v_up(Strided::from_slice(&mesh.uvs)),
            normals: mesh.normals.as_deref().map(Strided::from_slice),
            indices: &mesh.indices,
        }
    }
}

/// Vertex-to-corner adjacency in compressed sparse rows: the corners of vertex `v` are
/// `corners[offsets[v]..offsets[v + 1]]`, each the corner's index-buffer position (face * 3 + k),
/// in ascending order. Built once by a counting sort, so the order never depends on threads.
///
/// GPU twin: the `adjacency_offsets` / `adjacency_corners` buffers of `shaders/vertex_frames.comp`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Adjacency {
    /// Start of each vertex's corners in `corners`; `vertex_count + 1` entries.
    pub offsets: Vec<u32>,
    /// Corner indices (face * 3 + k), grouped by vertex, ascending.
    pub corners: Vec<u32>,
}

impl Adjacency {
    /// Builds the adjacency for `vertex_count` vertices. Indices must be validated.
    pub(crate) fn build(indices: &[u32], vertex_count: usize) -> Self {
        Self::build_in_parts(indices, vertex_count, parts(indices.len()))
    }

    /// [`Adjacency::build`] in one pass over the indices, for a thread whose peers are busy with
    /// other work: each range of vertices scans every index, so ranges add work unless they run
    /// at once.
    pub(crate) fn build_in_one_part(indices: &[u32], vertex_count: usize) -> Self {
        Self::build_in_parts(indices, vertex_count, 1)
    }

    /// [`Adjacency::build`] over `parts` ranges of vertices (the result does not depend on it).
    fn build_in_parts(indices: &[u32], vertex_count: usize, parts: usize) -> Self {
        // Each part owns a range of vertices, scans every index and counts, then places, only
        // the corners of its own vertices: disjoint writes, the same result for any part count.
        let bounds = part_bounds(vertex_count, parts);
        let mut offsets = vec![0u32; vertex_count + 1];
        for_each_part(&mut offsets[1..], &bounds, |part, counts| {
            let first = bounds[part];
            write_zeros(counts);
            for &i in indices {
                if let Some(count) = (i as usize)
                    .checked_sub(first)
                    .and_then(|v| counts.get_mut(v))
                {
                    *count += 1;
                }
            }
        });
        for v in 0..vertex_count {
            offsets[v + 1] += offsets[v];
        }
        let mut corners = vec![0u32; indices.len()];
        let corner_bounds: Vec<usize> = bounds.iter().map(|&v| offsets[v] as usize).collect();
        for_each_part(&mut corners, &corner_bounds, |part, slots| {
            let start = corner_bounds[part];
            let (first, last) = (bounds[part], bounds[part + 1]);
            let mut cursor: Vec<u32> = offsets[first..last]
                .iter()
                .map(|&o| o - start as u32)
                .collect();
            for (corner, &i) in indices.iter().enumerate() {
                let v = i as usize;
                if (first..last).contains(&v) {
                    let slot = &mut cursor[v - first];
                    slots[*slot as usize] = corner as u32;
                    *slot += 1;
                }
            }
        });
        Adjacency { offsets, corners }
    }

    /// The corners (index-buffer positions) around vertex `v`.
    pub(crate) fn corners_of(&self, v: usize) -> &[u32] {
        &self.corners[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adjacency_rows_list_corners_in_order_whatever_the_part_count() {
        // Scattered indices and an unused vertex at each end.
        let vertex_count = 41;
        let indices: Vec<u32> = (0..300u32)
            .map(|k| 1 + (k * 7919 + k * k * 31) % 38 + u32::from((k * 13) % 38 >= 19))
            .collect();
        let expected: Vec<Vec<u32>> = (0..vertex_count as u32)
            .map(|v| {
                (0..indices.len() as u32)
                    .filter(|&c| indices[c as usize] == v)
                    .collect()
            })
            .collect();
        assert!(expected[0].is_empty() && expected[40].is_empty());
        for parts in 1..=6 {
            let adjacency = Adjacency::build_in_parts(&indices, vertex_count, parts);
            for (v, row) in expected.iter().enumerate() {
                assert_eq!(
                    adjacency.corners_of(v),
                    &row[..],
                    "vertex {v}, {parts} parts"
                );
            }
        }
    }
}
